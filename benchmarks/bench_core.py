"""Core engine speed for closed rings: steps per second of both integrators,
simulated time per wall second, and the writhe.

    python benchmarks/bench_core.py [--arch cpu|gpu] [--quick]

Prints Markdown tables with the machine it ran on. Compile time is excluded
(each kernel is warmed up first); each number is the best of 3 repeats to
damp the noise of a shared machine. RK4 runs at its automatic step
(0.25·h²); the implicit integrator at a fixed step 0.01 (its cost per step)
and adaptively (run.dt = "auto", the default) over t ∈ [0, 5] from the
perturbed start (its cost per simulated time unit).
"""

import argparse
import math
import os
import platform
import time

import numpy as np

import taichirod as tr
from taichirod.runtime import init_taichi


def ring_scene(n, integrator="rk4", dt="auto", t_end=1.0):
    return tr.scene_from_dict({"rod": {"nodes": n, "perturbation": 1e-3}, "twist": {"total": 1.5},
                               "run": {"t_end": t_end, "output_interval": 1.0, "integrator": integrator, "dt": dt}})


def bench_steps(n, arch, budget_s=1.5, integrator="rk4", dt="auto"):
    sim = tr.Simulation(ring_scene(n, integrator, dt), arch=arch)
    sim.step(2)  # compile / warm up
    k = 2
    while True:  # find a step count that takes ~budget/3
        t0 = time.perf_counter()
        sim.step(k)
        el = time.perf_counter() - t0
        if el > budget_s / 3 or k > 1_000_000:
            break
        k *= 4
    best = el
    for _ in range(2):
        t0 = time.perf_counter()
        sim.step(k)
        best = min(best, time.perf_counter() - t0)
    return k / best, sim.diagnostics()["edge_error"]


def bench_adaptive(n, arch, t_end=5.0):
    """Wall seconds per simulated time unit of the adaptive implicit integrator."""
    tr.Simulation(ring_scene(16, "implicit"), arch=arch).advance_to(0.1)       # compile / load
    best, steps = math.inf, 0
    for _ in range(3):
        sim = tr.Simulation(ring_scene(n, "implicit", t_end=t_end), arch=arch)
        t0 = time.perf_counter()
        sim.advance_to(t_end)
        best = min(best, (time.perf_counter() - t0) / t_end)
        steps = sim.nsteps
    return best, steps / t_end


def bench_writhe(n):
    th = 2 * math.pi * np.arange(n) / n
    x = np.stack([(2 + np.cos(3 * th)) * np.cos(2 * th), (2 + np.cos(3 * th)) * np.sin(2 * th), np.sin(3 * th)], 1)
    tr.writhe(x[:16])
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        tr.writhe(x)
        best = min(best, time.perf_counter() - t0)
    return best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--quick", action="store_true", help="only N = 64, 256 and the N = 1000 writhe")
    args = ap.parse_args()
    arch = init_taichi(args.arch)
    print(f"machine: {platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores, "
          f"{platform.system()} {platform.release()}, Python {platform.python_version()}, arch={arch}")
    print()
    print("| nodes N | RK4 steps/s | RK4 node-steps/s | RK4 dt | implicit steps/s (dt = 0.01) "
          "| implicit node-steps/s | RK4 s per time unit | implicit (adaptive) steps per time unit "
          "| implicit s per time unit | speed-up |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n in ([64, 256] if args.quick else [64, 256, 1024, 4096]):
        sps, _ = bench_steps(n, arch)
        dt = tr.Simulation(ring_scene(n), arch=arch).dt
        isps, _ = bench_steps(n, arch, integrator="implicit", dt=0.01)
        unit, per = bench_adaptive(n, arch)
        rk4_unit = 1.0 / (sps * dt)
        print(f"| {n} | {sps:,.0f} | {sps * n:,.3g} | {dt:.2g} | {isps:,.0f} | {isps * n:,.3g} | {rk4_unit:.3g} "
              f"| {per:.0f} | {unit:.3g} | {rk4_unit / unit:,.0f}x |", flush=True)
    print()
    print("| writhe N | seconds |")
    print("|---:|---:|")
    for n in ([1000] if args.quick else [1000, 4000]):
        print(f"| {n} | {bench_writhe(n):.4f} |")


if __name__ == "__main__":
    main()
