"""Benchmark: the Fig. 8 growing-filament run (scenes/bsubtilis.toml) on the CPU.

    python benchmarks/bench_bsubtilis.py [--t-end 70] [--nodes 33] [--scene scenes/bsubtilis.toml]

Drives `Simulation` directly (no output files), one output interval at a
time, and prints per segment between regrids: node count, steps, wall time
and microseconds per step and per node-step; then the total, and the
diagnostics at the end (Tw, Wr, contact energy, min_distance / 2a).
Measured on the 2-core development machine with --integrator rk4: 47 s of stepping for
t = 0..70 at N0 = 33 (N = 33, 65, 129, 257: 73, 159, 371, 1035 µs per step; contact makes
the last the costliest); the implicit integrator (the scene's): about 6 s.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "bsubtilis.toml"))
    ap.add_argument("--t-end", type=float, default=None, help="override run.t_end")
    ap.add_argument("--nodes", type=int, default=None, help="override rod.nodes (initial N)")
    ap.add_argument("--integrator", default=None, help="override run.integrator (implicit | rk4)")
    args = ap.parse_args(argv)

    import taichirod as tr

    over = {}
    if args.t_end is not None:
        over["run.t_end"] = args.t_end
    if args.nodes is not None:
        over["rod.nodes"] = args.nodes
    if args.integrator is not None:
        over["run.integrator"] = args.integrator
    sc = tr.load_scene(args.scene, over)
    print(f"# {platform.processor() or platform.machine()}, python {platform.python_version()}; "
          f"scene {args.scene} N0 = {sc.rod.nodes}, r = {sc.growth.rate}, t_end = {sc.run.t_end}")
    t_setup = time.perf_counter()
    sim = tr.Simulation(sc)
    sim.step(1)                                        # compile the kernels
    print(f"setup + compile: {time.perf_counter() - t_setup:.2f} s, dt = {sim.dt:.4g}")

    n_out = int(round(sc.run.t_end / sc.run.output_interval))
    seg = {"n": sim.n, "steps": sim.nsteps, "wall": 0.0, "t0": sim.t}
    total = 0.0
    rows = []

    def close(seg, t):
        steps = sim.nsteps - seg["steps"]
        if steps:
            rows.append((seg["n"], seg["t0"], t, steps, seg["wall"]))

    for k in range(1, n_out + 1):
        w = time.perf_counter()
        sim.advance_to(k * sc.run.output_interval)
        w = time.perf_counter() - w
        total += w
        if sim.n != seg["n"]:
            close(seg, sim.t)
            seg = {"n": sim.n, "steps": sim.nsteps, "wall": 0.0, "t0": sim.t}
        seg["wall"] += w
    close(seg, sim.t)
    print(f"{'N':>5} {'t from':>7} {'t to':>7} {'steps':>8} {'wall s':>8} {'us/step':>9} {'ns/node-step':>13}")
    for n, t0, t1, steps, wall in rows:
        print(f"{n:5d} {t0:7.2f} {t1:7.2f} {steps:8d} {wall:8.2f} {1e6 * wall / steps:9.1f} "
              f"{1e9 * wall / (steps * n):13.0f}")
    d = sim.diagnostics()
    print(f"total stepping: {total:.1f} s for {sim.nsteps} steps; final N = {sim.n}, regrids = {sim.regrids}")
    print(f"t = {d['t']:.4g}: Tw = {d['Tw']:.4f}, Wr = {d['Wr']:.4f}, contact_energy = {d['contact_energy']:.4g}, "
          f"min_distance = {d['min_distance'] / (2 * sc.contact_radius):.3f}·2a")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
