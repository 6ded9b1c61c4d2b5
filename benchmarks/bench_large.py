"""Large rods: the cost of a simulated time unit against N, and of diagnostics().

    python benchmarks/bench_large.py [--nodes 1024,4096,8192,16384] [--t-end 1.0]

The writhing ring of `bench_pyelastica.py` (closed, Tw = 2 > √3, a 2 % mode-2 start, drag 1,
the implicit adaptive step) at each N: accepted and rejected steps, the step reached, wall
seconds per simulated time unit over t in [0, --t-end] (the kernels loaded beforehand at
N = 16), |ΔLk|, the largest edge error, and the wall time of one `diagnostics()` (the writhe
of large closed rods is the tree sum snapped to the exact value, `taichirod.writhe`). One run
per number. The machine and the git commit are printed first.
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_pyelastica import writhing_scene  # noqa: E402


def commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=Path(__file__).resolve().parents[1]).stdout.strip() or "unknown"
    except OSError:
        return "unknown"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--nodes", default="1024,4096,8192,16384")
    ap.add_argument("--t-end", type=float, default=1.0)
    args = ap.parse_args()
    import taichirod as tr
    from taichirod import layout

    print(f"- printed by `python benchmarks/bench_large.py --nodes {args.nodes} --t-end {args.t_end:g}`")
    print(f"- commit: {commit()}")
    print(f"- machine: {platform.machine()}, {platform.system()} {platform.release()}, Python {platform.python_version()}")
    print()
    print("| N | accepted steps | rejected | step at the end | s per time unit | steps per time unit "
          "| \\|ΔLk\\| | edge error | diagnostics() s |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    tr.Simulation(writhing_scene(16)).advance_to(0.05)          # kernels loaded (or compiled) here
    for n in (int(v) for v in args.nodes.split(",")):
        sim = tr.Simulation(writhing_scene(n))
        lk0 = sim.diagnostics()["Lk"]
        t0 = time.perf_counter()
        sim.advance_to(args.t_end)
        wall = time.perf_counter() - t0
        t1 = time.perf_counter()
        d = sim.diagnostics()
        diag = time.perf_counter() - t1
        p = sim._par_numpy()[0]
        x = sim.x.to_numpy()[0]
        e = np.linalg.norm(np.roll(x, -1, axis=0) - x, axis=1)
        print(f"| {n} | {int(p[layout.P_NACC])} | {int(p[layout.P_NREJ])} | {p[layout.P_DT_USE]:.3g} "
              f"| {wall / args.t_end:.3g} | {p[layout.P_NACC] / args.t_end:.0f} | {abs(d['Lk'] - lk0):.1e} "
              f"| {np.abs(e - sim.scene.h).max() / sim.scene.h:.1e} | {diag:.3f} |", flush=True)


if __name__ == "__main__":
    main()
