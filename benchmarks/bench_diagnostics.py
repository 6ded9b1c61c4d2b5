"""Cost of the diagnostics' writhe and min_distance, old (Taichi kernels) and
new (NumPy), and of Simulation.diagnostics(), on a writhing ring (the
zajac_unstable scene, rod.nodes overridden, a mode-2 perturbation).

    PYTHONPATH=src python benchmarks/bench_diagnostics.py [N ...]
"""

import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import taichirod as tr
import taichirod.writhe  # noqa: F401
from taichirod.contact import min_distance_rows
from taichirod.diagnostics import min_distance

W = sys.modules["taichirod.writhe"]
SCENE = Path(__file__).resolve().parents[1] / "scenes" / "zajac_unstable.toml"


def ring(n):
    return tr.load_scene(SCENE, {"rod.nodes": n, "rod.perturbation": 0.05, "rod.perturbation_shape": "mode"})


def best(f, reps=3):
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        f()
        out.append(time.perf_counter() - t0)
    return min(out)


def first_call_seconds(n=64):
    code = ("import time, taichirod as tr; from pathlib import Path; "
            f"sim = tr.Simulation(tr.load_scene(Path({str(SCENE)!r}), {{'rod.nodes': {n}}})); sim.snapshot(); "
            "t0 = time.perf_counter(); sim.diagnostics(); print(time.perf_counter() - t0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=os.environ, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main(sizes):
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, {platform.python_version()}")
    print(f"{'N':>6} {'Wr kernel':>10} {'Wr numpy':>9} {'Wr auto':>8} {'md kernel':>10} {'md numpy':>9} {'diag()':>8}")
    for n in sizes:
        sim = tr.Simulation(ring(n))
        x = sim.x.to_numpy()
        sim.diagnostics()                                   # loads the evaluation kernel
        W.writhe(x[0, :64], method="taichi")                 # and the old kernels
        rows = np.zeros((1, n))
        min_distance_rows(x, 8, rows, True)
        wk = best(lambda: W.writhe(x[0], method="taichi"), 1)
        we = best(lambda: W.writhe(x[0], method="exact"), 1) if n <= 4096 else float("nan")
        wa = best(lambda: W.writhe(x[0]))
        mk = best(lambda: min_distance_rows(x, 8, rows, True))
        mn = best(lambda: min_distance(x[0], 8, True))
        dg = best(sim.diagnostics)
        print(f"{n:>6} {wk:>10.4f} {we:>9.4f} {wa:>8.4f} {mk:>10.4f} {mn:>9.4f} {dg:>8.4f}")
    print(f"first diagnostics() of a process after one snapshot (N = 64): {first_call_seconds():.4f} s")


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [64, 1024, 4096, 16384])
