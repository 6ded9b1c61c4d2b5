"""The GPU check: parallel path = serial path, then batch throughput, both integrators.

    python benchmarks/bench_gpu.py [--arch gpu|cpu] [--rods 4096] [--nodes 128] [--quick]

Runs as it is on a machine with a GPU (CUDA, Vulkan or Metal; `--arch gpu`,
the default, falls back to the CPU with a warning when there is none).

1. Correctness: a small batch (8 closed rings with contact, 8 growing open
   rods) advanced by the parallel (rod, node) kernels, one launch per stage,
   and by the one-thread-per-rod kernels; the largest difference of x, v, ω, m
   relative to the state's size must stay below 1e-10 (on the CPU the two are
   bit-identical; a GPU may fuse operations differently).
2. Throughput: a batch of `--rods` rings of `--nodes` nodes (default 4096 ×
   128): node-steps per second of RK4 (its stable step) and of the implicit
   integrator (fixed step 0.01, and adaptive from run.rtol: simulated time per
   wall second, all rods together), through the path `Ensemble` picks (one
   thread per rod for large batches) and through the parallel (rod, node)
   path. Compile time excluded; best of 3.
"""

import argparse
import math
import os
import platform
import sys
import time

import numpy as np

import taichirod as tr
import taichirod.simulation as S
from taichirod.runtime import init_taichi


def batch(kind, rods, nodes, integrator, **run):
    if kind == "ring":
        base = {"rod": {"nodes": nodes, "perturbation": 1e-2}, "twist": {"total": 1.5}}
    elif kind == "contact":
        base = {"rod": {"nodes": nodes, "length": math.pi, "perturbation": 0.05}, "twist": {"total": 5.0},
                "contact": {"enabled": True}, "drag": {"eta1": 5.0, "eta2": 5.0}}
    else:
        base = {"rod": {"topology": "open", "shape": "arc", "nodes": nodes, "perturbation": 0.01},
                "material": {"omega0": 4.0}, "growth": {"rate": 0.5}}
    base["run"] = {"integrator": integrator, "t_end": 10.0, "output_interval": 1.0, **run}
    sc = tr.scene_from_dict(base)
    return tr.Ensemble.sweep(sc, "rod.seed", list(range(rods)))


def compare_paths(arch, integrator, kind):
    def run(parallel):
        old = (S.PARALLEL_NODES_CPU, S.GPU_RODS_PER_THREAD)
        # parallel: one launch per stage, loops over (rod, node); else one thread per rod
        S.PARALLEL_NODES_CPU, S.GPU_RODS_PER_THREAD = (1, 10**9) if parallel else (10**12, 0)
        try:
            ens = batch(kind, 8, 48 if kind != "open" else 17, integrator)
            ens.advance_to(0.5)
            return [a.to_numpy() for a in (ens.x, ens.v, ens.omega, ens.spin)], ens.nsteps
        finally:
            S.PARALLEL_NODES_CPU, S.GPU_RODS_PER_THREAD = old
    a, na = run(False)
    b, nb = run(True)
    if any(x.shape != y.shape for x, y in zip(a, b)):
        return math.inf, na, nb
    rel = max(float(np.max(np.abs(x - y))) / (1.0 + float(np.max(np.abs(x)))) for x, y in zip(a, b))
    return rel, na, nb


def throughput(arch, rods, nodes, integrator, parallel, quick, **run):
    old = (S.PARALLEL_NODES_CPU, S.GPU_RODS_PER_THREAD)
    if parallel:
        S.PARALLEL_NODES_CPU, S.GPU_RODS_PER_THREAD = 1, 10**9
    try:
        ens = batch("ring", rods, nodes, integrator, **run)
        ens.step(2)                                      # compile / warm up
        adaptive = integrator == "implicit" and run.get("dt", "auto") == "auto"
        best = math.inf
        for _ in range(1 if quick else 3):
            t0, s0 = ens.t, ens.nsteps
            w = time.perf_counter()
            if adaptive:
                ens.advance_to(ens.t + (0.05 if quick else 0.25))
            else:
                ens.step(3 if quick else 10)
            w = time.perf_counter() - w
            work = (ens.t - t0) if adaptive else (ens.nsteps - s0)
            best = min(best, w / work)
        return best
    finally:
        S.PARALLEL_NODES_CPU, S.GPU_RODS_PER_THREAD = old


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--arch", default="gpu")
    ap.add_argument("--rods", type=int, default=4096)
    ap.add_argument("--nodes", type=int, default=128)
    ap.add_argument("--quick", action="store_true", help="one repeat, fewer steps (a smoke test)")
    args = ap.parse_args()
    arch = init_taichi(args.arch)
    import taichi as ti

    print(f"machine: {platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores, "
          f"{platform.system()} {platform.release()}, Python {platform.python_version()}, "
          f"taichi {'.'.join(map(str, ti.__version__))}, arch={arch} ({ti.lang.impl.current_cfg().arch})")
    print()
    print("Parallel (rod, node) path against the one-thread-per-rod path, 8 rods to t = 0.5:")
    print()
    print("| integrator | batch | max relative difference | steps |")
    print("|---|---|---:|---:|")
    ok = True
    for integrator in ("rk4", "implicit"):
        for kind in ("contact", "open"):
            rel, na, nb = compare_paths(arch, integrator, kind)
            ok &= rel <= 1e-10 and na == nb
            print(f"| {integrator} | {kind} | {rel:.1e} | {na} / {nb} |", flush=True)
    print()
    n = args.rods * args.nodes
    print(f"Throughput, {args.rods} rings × {args.nodes} nodes ({n:,} nodes), best of {1 if args.quick else 3}:")
    print()
    print("| integrator | path | node-steps/s | rod-time units/s |")
    print("|---|---|---:|---:|")
    for integrator, run in (("rk4", {}), ("implicit", {"dt": 0.01}), ("implicit", {})):
        label = integrator + (f" (dt = {run['dt']})" if run else (" (adaptive)" if integrator == "implicit" else ""))
        for parallel in (False, True):
            path = "parallel (rod, node)" if parallel else "Ensemble's choice"
            per = throughput(arch, args.rods, args.nodes, integrator, parallel, args.quick, **run)
            if integrator == "implicit" and not run:
                print(f"| {label} | {path} | | {args.rods / per:.3g} |", flush=True)
            else:
                print(f"| {label} | {path} | {n / per:.3g} | |", flush=True)
    print()
    print("parallel path = serial path:", "yes" if ok else "NO")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
