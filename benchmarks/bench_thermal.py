"""The thermal scheme's bias against the step: an open filament L = 10 Lp
long (N = 32, h = Lp/3.1; inertial, η1 = η2 = 2, kT = 1, the set-up of
scenes/thermal_filament.toml), 8 rods sampled every 0.1 after t = 2.

Prints, per dt: 1 − ⟨cos φ⟩ of the joints over the exact value of the stiff
discrete chain, ⟨kinetic⟩ over its equipartition value (2N + 1)·kT/2, with
block-average standard errors, with and without the Fixman force, and the
wall time per simulated time unit of the 8-rod batch.

    python benchmarks/bench_thermal.py [--t-end 40] [--dts 1e-3,5e-4,2.5e-4,1.25e-4] [--no-off]
    python benchmarks/bench_thermal.py --overdamped [--t-end 22]
"""

import argparse
import time

import numpy as np

import taichirod as tr
from taichirod import stats


def run(dt, fixman, t_end, rods=8, nodes=32, kT=1.0, t_eq=2.0, every=0.1, model="inertial", length=10.0, eta=2.0):
    sc = tr.scene_from_dict({
        "rod": {"topology": "open", "length": length, "nodes": nodes, "perturbation": 0.0},
        "model": {"dynamics": model},
        "drag": {"eta1": eta, "eta2": eta},
        "thermal": {"kT": kT, "seed": 3, "fixman": fixman},
        "run": {"dt": dt, "t_end": 1e6, "output_interval": 1.0}})
    ens = tr.Ensemble([sc] * rods)
    h = sc.h
    mu = np.full(nodes, h)
    mu[0] = mu[-1] = 0.5 * h
    ens.advance_to(t_eq)
    cos, ke = [], []
    t = t_eq
    t0 = time.perf_counter()
    while t < t_end - 1e-12:
        t += every
        ens.advance_to(t)
        for s in ens.snapshots():
            e = np.diff(s["x"], axis=0)
            tt = e / np.linalg.norm(e, axis=1)[:, None]
            cos.append(np.mean(np.sum(tt[:-1] * tt[1:], 1)))
            ke.append(0.5 * np.sum(mu * np.sum(s["v"] ** 2, 1)))
    wall = (time.perf_counter() - t0) / (t_end - t_eq)
    c_ex = stats.discrete_joint_cos(sc.material.gamma ** -1 / kT, h)
    m, se = stats.block_mean(np.asarray(cos))
    k, kse = stats.block_mean(np.asarray(ke))
    want = (2 * nodes + 1) * kT / 2
    return (1 - m) / (1 - c_ex), se / (1 - c_ex), k / want, kse / want, wall, sc.h


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--t-end", type=float, default=40.0)
    ap.add_argument("--dts", default="1e-3,5e-4,2.5e-4,1.25e-4")
    ap.add_argument("--no-off", action="store_true", help="skip the runs without the Fixman force")
    ap.add_argument("--overdamped", action="store_true",
                    help="the overdamped model instead: L = 3, N = 16, ζ = 1, kT = 0.01 (Lp = 100, a smooth chain); "
                         "prints λ_max·dt, λ_max = 16A/(ζh⁴)")
    a = ap.parse_args(argv)
    if a.overdamped:
        print("| dt | λ_max·dt | 1 − ⟨cos φ⟩ / exact | wall s per time unit (8 rods) |")
        print("|---:|---:|---:|---:|")
        dts = a.dts if a.dts != ap.get_default("dts") else "4e-4,2e-4,1e-4,5e-5"
        for dt in (float(x) for x in dts.split(",")):
            c, cse, _, _, wall, h = run(dt, True, a.t_end, nodes=16, kT=0.01, model="overdamped", length=3.0, eta=1.0)
            print(f"| {dt:g} | {16.0 * dt / h ** 4:.3g} | {c:.3f} ± {cse:.3f} | {wall:.3g} |", flush=True)
        return
    print("| dt | 1 − ⟨cos φ⟩ / exact | ⟨kinetic⟩ / (2N+1)kT/2 | without Fixman: cos, kinetic | wall s per time unit (8 rods) |")
    print("|---:|---:|---:|---:|---:|")
    for dt in (float(x) for x in a.dts.split(",")):
        c, cse, k, kse, wall, _ = run(dt, True, a.t_end)
        off = "—"
        if not a.no_off:
            c0, c0se, k0, k0se, _, _ = run(dt, False, a.t_end)
            off = f"{c0:.3f} ± {c0se:.3f}, {k0:.3f} ± {k0se:.3f}"
        print(f"| {dt:g} | {c:.3f} ± {cse:.3f} | {k:.3f} ± {kse:.3f} | {off} | {wall:.3g} |", flush=True)


if __name__ == "__main__":
    main()
