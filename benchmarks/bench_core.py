"""Core engine speed: RK4 steps per second for closed rings, and writhe time.

    python benchmarks/bench_core.py [--arch cpu|gpu] [--quick]

Prints a Markdown table with the machine it ran on. Compile time is
excluded (each kernel is warmed up first); each row is the best of 3 repeats
to damp the noise of a shared machine.
"""

import argparse
import math
import os
import platform
import time

import numpy as np

import taichirod as tr
from taichirod.runtime import init_taichi


def ring_scene(n):
    return tr.scene_from_dict({"rod": {"nodes": n, "perturbation": 1e-3}, "twist": {"total": 1.5},
                               "run": {"t_end": 1.0, "output_interval": 1.0}})


def bench_steps(n, arch, budget_s=1.5):
    sim = tr.Simulation(ring_scene(n), arch=arch)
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
    print("| nodes N | RK4 steps/s | node-steps/s | edge error after |")
    print("|---:|---:|---:|---:|")
    for n in ([64, 256] if args.quick else [64, 256, 1024, 4096]):
        sps, err = bench_steps(n, arch)
        print(f"| {n} | {sps:,.0f} | {sps * n:,.3g} | {err:.1e} |")
    print()
    print("| writhe N | seconds |")
    print("|---:|---:|")
    for n in ([1000] if args.quick else [1000, 4000]):
        print(f"| {n} | {bench_writhe(n):.4f} |")


if __name__ == "__main__":
    main()
