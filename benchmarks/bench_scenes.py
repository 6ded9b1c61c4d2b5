"""The bundled scenes with both integrators: wall time and the physics they reach.

    python benchmarks/bench_scenes.py [--scenes clover,bsubtilis] [--arch cpu|gpu]

Each scene runs to its end with run.integrator = "rk4" (the paper's scheme at
its stable step) and "implicit" (the default, adaptive), in one process, with
the kernels compiled and loaded beforehand (a first short run of each), so the
wall times are the stepping alone (`Simulation.advance_to` through the output
times, diagnostics at every output as `taichirod run` computes them, no files).
Prints per scene: wall seconds, steps, the speed-up, and the quantities the
issue compares: the final elastic energy (bending + twist + contact), and for
B. subtilis the writhing onset (first output with |Wr| > 0.01) and the first
contact (min_distance < the contact cutoff 1.5·2a).
"""

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

import taichirod as tr
from taichirod.runtime import init_taichi

ROOT = Path(__file__).resolve().parents[1]


def run(name, integrator, arch, t_end=None):
    over = {"run.integrator": integrator}
    if t_end is not None:
        over["run.t_end"] = t_end
    sc = tr.load_scene(ROOT / "scenes" / f"{name}.toml", over)
    sim = tr.Simulation(sc, arch=arch)
    rows = []
    t0 = time.perf_counter()
    k = 0
    while True:
        k += 1
        t = min(k * sc.run.output_interval, sc.run.t_end)
        sim.advance_to(t)
        rows.append(sim.diagnostics())
        if t >= sc.run.t_end:
            break
    wall = time.perf_counter() - t0
    return sc, sim, rows, wall


def summary(sc, rows):
    d = rows[-1]
    out = {"E_el": d["bending"] + d["twist"] + d["contact_energy"], "Wr": d["Wr"], "Lk": d["Lk"],
           "steps": d["steps"]}
    wr = [r["t"] for r in rows if abs(r["Wr"]) > 0.01]
    out["onset"] = wr[0] if wr else math.nan
    if sc.contact.enabled:
        cut = sc.contact.cutoff * 2.0 * sc.contact_radius
        touch = [r["t"] for r in rows if r["min_distance"] < cut]
        out["contact"] = touch[0] if touch else math.nan
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", default="clover,bsubtilis")
    ap.add_argument("--arch", default="cpu")
    args = ap.parse_args()
    arch = init_taichi(args.arch)
    names = args.scenes.split(",")
    print(f"machine: {platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores, "
          f"{platform.system()} {platform.release()}, Python {platform.python_version()}, arch={arch}")
    print()
    for name in names:                      # compile / load every kernel variant first
        for integrator in ("rk4", "implicit"):
            sc = tr.load_scene(ROOT / "scenes" / f"{name}.toml")
            run(name, integrator, arch, t_end=2 * sc.run.output_interval)
    print("| scene | integrator | wall s | steps | speed-up | final E_el | Wr | Lk | |Wr| > 0.01 from t | contact from t |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name in names:
        res = {}
        for integrator in ("rk4", "implicit"):
            sc, sim, rows, wall = run(name, integrator, arch)
            res[integrator] = (wall, summary(sc, rows))
        for integrator in ("rk4", "implicit"):
            wall, s = res[integrator]
            speed = res["rk4"][0] / wall
            print(f"| {name} | {integrator} | {wall:.2f} | {s['steps']} | {speed:.1f}x | {s['E_el']:.4f} "
                  f"| {s['Wr']:.4f} | {s['Lk']:.6f} | {s['onset']:.2f} | {s.get('contact', math.nan):.2f} |",
                  flush=True)
        a, b = res["rk4"][1], res["implicit"][1]
        print(f"|  | implicit − rk4 | | | | {b['E_el'] / a['E_el'] - 1:+.2e} (rel.) | {b['Wr'] - a['Wr']:+.4f} "
              f"| {b['Lk'] - a['Lk']:+.1e} | {b['onset'] - a['onset']:+.2f} "
              f"| {b.get('contact', math.nan) - a.get('contact', math.nan):+.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
