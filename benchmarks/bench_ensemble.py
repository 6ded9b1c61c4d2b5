"""Ensembles: B rings of N nodes advanced together vs one after another.

    python benchmarks/bench_ensemble.py [--rods 64] [--nodes 64] [--steps 2000]

Compares, in the same run: (a) B separate `Simulation`s stepped one after
another (the baseline a script would write), (b) one `Ensemble` (one kernel
launch per chunk, one CPU thread per rod). Compile time excluded.
"""

import argparse
import os
import platform
import time

import taichirod as tr
from taichirod.runtime import init_taichi


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rods", type=int, default=64)
    ap.add_argument("--nodes", type=int, default=64)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--integrator", default="implicit", help="implicit (steps = attempts) | rk4")
    args = ap.parse_args()
    arch = init_taichi(args.arch)
    base = tr.scene_from_dict({"rod": {"nodes": args.nodes, "perturbation": 1e-3}, "twist": {"total": 1.5},
                               "run": {"integrator": args.integrator}})
    tws = [1.0 + 1.5 * k / max(1, args.rods - 1) for k in range(args.rods)]
    ens = tr.Ensemble.sweep(base, "twist.total", tws, arch=arch)
    sims = [tr.Simulation(sc, arch=arch) for sc in ens.scenes]
    ens.step(2)
    for s in sims:
        s.step(2)

    t0 = time.perf_counter()
    for s in sims:
        s.step(args.steps)
    t_sep = time.perf_counter() - t0
    t0 = time.perf_counter()
    ens.step(args.steps)
    t_ens = time.perf_counter() - t0
    rod_steps = args.rods * args.steps
    print(f"machine: {platform.machine()} {os.cpu_count()} cores, {platform.system()}, "
          f"Python {platform.python_version()}, arch={arch}")
    print(f"{args.rods} rings × {args.nodes} nodes × {args.steps} RK4 steps")
    print()
    print("| method | seconds | rod-steps/s | speed-up |")
    print("|---|---:|---:|---:|")
    print(f"| {args.rods} separate Simulations | {t_sep:.2f} | {rod_steps / t_sep:,.0f} | 1.00 |")
    print(f"| one Ensemble | {t_ens:.2f} | {rod_steps / t_ens:,.0f} | {t_sep / t_ens:.2f} |")


if __name__ == "__main__":
    main()
