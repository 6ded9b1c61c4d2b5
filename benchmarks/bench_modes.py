"""Linear stability from the spectrum against time stepping: the Zajac ring
(the zajac_unstable scene, Γ = 1, N = 64 by default).

1. `modes(scene, count=8)` at Tw = 1.8: wall time (first call, with kernel
   loading, and the best of three warm calls), the leading growth rate.
2. `threshold(scene, "twist.total", 1.6, 1.9, tol=1e-6)`: wall time and Tw_c.
3. The time-stepping sweep that finds the same threshold: one batch of rods
   (`Ensemble.sweep`, the implicit integrator at a fixed dt = 0.01) at
   Tw = 1.70 … 1.80 from a 1e-8 L mode-2 perturbation, each rate the log-slope
   of the out-of-plane amplitude over t ∈ [10, 40] (while below 1e-4 L), a
   quadratic fit of rate against Tw and its root.

    python benchmarks/bench_modes.py [N]
"""

import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

import taichirod as tr
from taichirod import modes as M

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "zajac_unstable.toml"


def out_of_plane(x):
    c = x - x.mean(axis=0)
    return np.linalg.svd(c, compute_uv=False)[-1] / math.sqrt(len(x))


def spectrum(n):
    sc = tr.load_scene(SCENE, {"rod.nodes": n, "twist.total": 1.8})
    t0 = time.perf_counter()
    res = M.modes(sc, count=8)
    first = time.perf_counter() - t0
    warm = []
    for _ in range(3):
        t0 = time.perf_counter()
        res = M.modes(sc, count=8)
        warm.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    th = M.threshold(sc, "twist.total", 1.6, 1.9, tol=1e-6)
    t_th = time.perf_counter() - t0
    return res, first, min(warm), th, t_th


def stepping(n, values=(1.70, 1.72, 1.74, 1.76, 1.78, 1.80), t_fit=(10.0, 40.0), dt=0.01, a_max=1e-4):
    sc = tr.load_scene(SCENE, {"rod.nodes": n, "rod.perturbation": 1e-8, "rod.perturbation_shape": "mode",
                               "run.dt": dt, "run.output_interval": 1.0, "run.t_end": t_fit[1]})
    t0 = time.perf_counter()
    ens = tr.Ensemble.sweep(sc, "twist.total", list(values))
    ts, amps = [], []
    for k in range(int(t_fit[0]), int(t_fit[1]) + 1):
        ens.advance_to(float(k))
        ts.append(ens.t)
        x = ens.x.to_numpy()
        amps.append([out_of_plane(x[b]) for b in range(len(values))])
    ts, amps = np.array(ts), np.array(amps)
    rates = []
    for b in range(len(values)):
        keep = amps[:, b] < a_max * sc.rod.length          # the linear regime only
        rates.append(np.polyfit(ts[keep], np.log(amps[keep, b]), 1)[0])
    rates = np.array(rates)
    coef = np.polyfit(values, rates, 2)
    roots = [r.real for r in np.roots(coef) if abs(r.imag) < 1e-12 and values[0] <= r.real <= values[-1]]
    wall = time.perf_counter() - t0
    return np.array(values), rates, (roots[0] if roots else float("nan")), wall


def main(n=64):
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"Python {platform.python_version()}, load {os.getloadavg()[0]:.1f}")
    res, first, warm, th, t_th = spectrum(n)
    values, rates, tc_step, t_step = stepping(n)
    lam = res.growth_rate
    spec = [M.modes(tr.load_scene(SCENE, {"rod.nodes": n, "twist.total": float(v)}), count=1).growth_rate
            for v in values]
    print(f"Zajac ring, Γ = 1, N = {n} (tangent space dim {res.tangent_dim}, {res.evaluations} evaluations)")
    print(f"{'':34} {'spectrum':>14} {'time stepping':>14}")
    print(f"{'threshold Tw_c':34} {th.value:14.7f} {tc_step:14.7f}")
    print(f"{'  evaluations / runs':34} {len(th.samples):14d} {len(rates):14d}")
    print(f"{'wall time, threshold [s]':34} {t_th:14.2f} {t_step:14.2f}")
    print(f"{'wall time, one spectrum (K = 8) [s]':34} {warm:14.2f}")
    print(f"{'  first call (kernel load) [s]':34} {first:14.2f}")
    print("growth rates (implicit, dt = 0.01, fit t ∈ [10, 40] while the amplitude < 1e-4 L):")
    for v, a, b in zip(values, spec, rates):
        print(f"  Tw = {v:.2f}: spectrum {a:+.6f}, time stepping {b:+.6f}")
    print(f"leading growth rate at Tw = 1.8: {lam:.6f} ({res.leading.description})")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:2]))
