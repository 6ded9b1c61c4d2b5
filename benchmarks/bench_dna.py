"""The DNA minicircle in water (scenes/dna_minicircle.toml): wall time per
simulated physical microsecond, and the overdamped step against the step an
explicit scheme would need.

    python benchmarks/bench_dna.py [--t-end-us 5] [--arch cpu|gpu]

The scene runs in one process after its kernels are compiled (a first short
run), with the diagnostics at every output as `taichirod run` computes them
(no files). The explicit comparison: overdamped bending is a diffusion with
rate A·16/(ζ⊥ h⁴) at the grid scale (the largest eigenvalue of the discrete
∂⁴ is 16/h⁴), so an explicit step is held to 2.78/that (RK4's stability
interval on the negative real axis), and explicit contact to ζ⊥/ω_c².
"""

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

import taichirod as tr
from taichirod.runtime import init_taichi

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "dna_minicircle.toml"


def run(t_end_us, arch):
    sc = tr.load_scene(SCENE, {"physical.t_end": f"{t_end_us} us"})
    sim = tr.Simulation(sc, arch=arch)
    t0 = time.perf_counter()
    k = 0
    rows = []
    while True:
        k += 1
        t = min(k * sc.run.output_interval, sc.run.t_end)
        sim.advance_to(t)
        rows.append(sim.diagnostics())
        if t >= sc.run.t_end:
            break
    return sc, sim, rows, time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-end-us", type=float, default=5.0)
    ap.add_argument("--arch", default="cpu")
    args = ap.parse_args()
    arch = init_taichi(args.arch)
    print(f"machine: {platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores, "
          f"{platform.system()} {platform.release()}, Python {platform.python_version()}, arch={arch}")
    run(0.05, arch)                                   # compile / load
    sc, sim, rows, wall = run(args.t_end_us, arch)
    u = sc.units
    d = rows[-1]
    steps = d["steps"]
    mean_dt = sc.run.t_end / steps
    h = sc.h
    a_bend = 1.0 / sc.material.gamma
    explicit_bend = 2.78 * sc.drag.eta1 * h ** 4 / (16.0 * a_bend)
    from taichirod.integrators.step_size import contact_frequency

    w = contact_frequency(sc)
    explicit_contact = sc.drag.eta1 / (w * w) if w > 0 else math.inf
    print()
    print(f"{sc.rod.nodes} nodes, {u.describe()}")
    print()
    print("| simulated | wall s | s per simulated µs | steps | rejected | mean dt | mean dt (physical) "
          "| explicit bending limit | explicit contact limit | mean dt ÷ explicit |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    print(f"| {args.t_end_us:g} µs | {wall:.2f} | {wall / args.t_end_us:.2f} | {steps} | {d['rejected']} "
          f"| {mean_dt:.3g} | {mean_dt * u.time_s * 1e9:.3g} ns | {explicit_bend:.3g} | {explicit_contact:.3g} "
          f"| {mean_dt / min(explicit_bend, explicit_contact):.0f}× |")
    print()
    print(f"at {d['t_s'] * 1e6:.2f} µs: Wr = {d['Wr']:.3f}, Tw = {d['Tw']:.3f}, Lk = {d['Lk']:.6f} "
          f"(start {rows[0]['Lk']:.6f}), min distance / 2a = {d['min_distance'] / (2 * sc.contact_radius):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
