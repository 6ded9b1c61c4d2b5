"""The thermal scheme's bias against the step: an open filament L = 10 Lp
long (N = 32, h = Lp/3.1; inertial, η1 = η2 = 2, kT = 1, the set-up of
scenes/thermal_filament.toml), 8 rods sampled every 0.1 after t = 2.

Prints, per scheme (thermal.scheme = "midpoint", the default, and "euler")
and dt: the mean bending energy per joint, ⟨(2A/h) tan²(φ/2)⟩, and 1 − ⟨cos φ⟩
over the exact values of the stiff discrete chain, ⟨kinetic⟩ over its
equipartition value (2N + 1)·kT/2, with block-average standard errors (with
--off also without the Fixman force), and the wall time per simulated time
unit of the 8-rod batch.

    python benchmarks/bench_thermal.py [--t-end 40] [--dts-midpoint 3.2e-2,...] [--dts 1e-3,...] [--off]
    python benchmarks/bench_thermal.py --overdamped [--t-end 22] [--scheme euler]
    python benchmarks/bench_thermal.py --ring [--t-end 20] [--scheme euler]
    python benchmarks/bench_thermal.py --short [--t-end 22] [--scheme euler]

--short: the step bias on a short rod, h = Lp/7 (N = 8, L = Lp = 1, kT = 1,
η = 2; 16 rods sampled every 0.02 after t = 2): 1 − ⟨cos φ⟩ and the kinetic
energy of a free rod against the exact values, and a rod pinned at s = 0 and
pulled by f ẑ at f·Lp/kT = 3 (16 rods every 0.05 after t = 3): ⟨z⟩ directly
and by the transverse estimator (f/kT)⟨(Δx² + Δy²)/2⟩, against the exact
discrete chain, at dt = 2e-3, 1e-3, 5e-4 (midpoint) or 5e-5, 2.5e-5, 1.25e-5 (euler).

--ring: Lk against dt on a noisy closed ring (N = 48, L = 2π, Tw = 1.2,
kT = 0.05, contact on, inertial and overdamped): the largest |Lk − Lk(0)|
over the run at every output (0.05 apart), and the variances of Tw and Wr
over the run (Tw + Wr = Lk exactly, so they must be equal).
"""

import argparse
import time

import numpy as np

import taichirod as tr
from taichirod import stats


def run(dt, fixman, t_end, rods=8, nodes=32, kT=1.0, t_eq=2.0, every=0.1, model="inertial", length=10.0, eta=2.0,
        scheme="midpoint", energy=False):
    sc = tr.scene_from_dict({
        "rod": {"topology": "open", "length": length, "nodes": nodes, "perturbation": 0.0},
        "model": {"dynamics": model},
        "drag": {"eta1": eta, "eta2": eta},
        "thermal": {"kT": kT, "seed": 3, "fixman": fixman, "scheme": scheme},
        "run": {"dt": dt, "t_end": 1e6, "output_interval": 1.0}})
    ens = tr.Ensemble([sc] * rods)
    h = sc.h
    mu = np.full(nodes, h)
    mu[0] = mu[-1] = 0.5 * h
    ens.advance_to(t_eq)
    cos, ke, eb = [], [], []
    a_h = sc.bending_stiffness
    t = t_eq
    t0 = time.perf_counter()
    while t < t_end - 1e-12:
        t += every
        ens.advance_to(t)
        for s in ens.snapshots():
            e = np.diff(s["x"], axis=0)
            tt = e / np.linalg.norm(e, axis=1)[:, None]
            c = np.sum(tt[:-1] * tt[1:], 1)
            cos.append(np.mean(c))
            eb.append(np.mean((2 * a_h / h) * (1 - c) / (1 + c)) / kT)      # (2A/h) tan²(φ/2) per joint
            ke.append(0.5 * np.sum(mu * np.sum(s["v"] ** 2, 1)))
    wall = (time.perf_counter() - t0) / (t_end - t_eq)
    c_ex = stats.discrete_joint_cos(a_h / kT, h)
    m, se = stats.block_mean(np.asarray(cos))
    k, kse = stats.block_mean(np.asarray(ke))
    want = (2 * nodes + 1) * kT / 2
    if energy:
        b, bse = stats.block_mean(np.asarray(eb))
        b_ex = stats.discrete_joint_energy(a_h / kT, h)
        return (1 - m) / (1 - c_ex), se / (1 - c_ex), k / want, kse / want, wall, sc.h, b / b_ex, bse / b_ex
    return (1 - m) / (1 - c_ex), se / (1 - c_ex), k / want, kse / want, wall, sc.h


def tether(dt, force, t_end, rods=16, t_eq=3.0, every=0.05, scheme="midpoint"):
    """⟨z⟩ of a rod pinned at s = 0 and pulled by f ẑ (N = 8, L = Lp = 1), direct and
    transverse, over the exact discrete chain's: (direct, SE, transverse, SE)."""
    n = 8
    sc = tr.scene_from_dict({
        "rod": {"topology": "open", "nodes": n, "length": 1.0, "perturbation": 0.0},
        "drag": {"eta1": 2.0, "eta2": 2.0}, "thermal": {"kT": 1.0, "seed": 11, "scheme": scheme},
        "ends": {"start": "pinned", "end_force": [0.0, 0.0, force]},
        "run": {"dt": dt, "t_end": 1e6, "output_interval": 1.0}})
    x = tr.Ensemble([sc] * rods).sample_positions(t_eq, t_end, every)
    d = x[:, :, -1] - x[:, :, 0]
    exact = stats.discrete_force_extension(n - 1, sc.h, 1.0, force)

    def blocks(y):                        # per-rod contiguous blocks, SE over blocks × rods
        m, se = stats.rod_block_mean(y)
        return m / exact, se / exact

    return (*blocks(d[:, :, 2]), *blocks(0.5 * force * (d[:, :, 0] ** 2 + d[:, :, 1] ** 2)))


def ring(dt, t_end, model="inertial", every=0.05, scheme="midpoint"):
    """(max |Lk − Lk0|, Var Tw, Var Wr, min distance / contact diameter, wall s) of a noisy twisted ring;
    (None, t, None, None, wall) if it blew up by time t."""
    sc = tr.scene_from_dict({
        "rod": {"topology": "closed", "nodes": 48, "length": 2 * np.pi, "perturbation": 0.0},
        "model": {"dynamics": model}, "drag": {"eta1": 2.0, "eta2": 2.0}, "twist": {"total": 1.2},
        "contact": {"enabled": True}, "thermal": {"kT": 0.05, "seed": 7, "scheme": scheme},
        "run": {"dt": dt, "t_end": t_end, "output_interval": every}})
    sim = tr.Simulation(sc)
    lk0 = sim.diagnostics()["Lk"]
    sim.advance_to(every)                 # compile outside the timing
    tw, wr, drift, closest = [], [], 0.0, np.inf
    t0 = time.perf_counter()
    for k in range(2, int(round(t_end / every)) + 1):
        try:
            sim.advance_to(k * every)
        except tr.BlowUpError:
            return None, k * every, None, None, time.perf_counter() - t0     # the step failed near t = k·every
        d = sim.diagnostics()
        if not np.isfinite(d["Tw"]):
            return None, k * every, None, None, time.perf_counter() - t0     # blew up near t = k·every
        drift = max(drift, abs(d["Lk"] - lk0))
        closest = min(closest, d["min_distance"] / (2.0 * sc.contact_radius))
        tw.append(d["Tw"])
        wr.append(d["Wr"])
    wall = time.perf_counter() - t0
    return drift, float(np.var(tw)), float(np.var(wr)), closest, wall


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--t-end", type=float, default=40.0)
    ap.add_argument("--dts", default="1e-3,5e-4,2.5e-4,1.25e-4", help="steps of the Euler scheme (thermal.scheme = "
                    "\"euler\"; '' for none); --overdamped: of the midpoint scheme")
    ap.add_argument("--dts-midpoint", default="3.2e-2,1.6e-2,8e-3,4e-3,2e-3,1e-3",
                    help="steps of the midpoint scheme (the default; '' for none)")
    ap.add_argument("--off", action="store_true", help="add the runs without the Fixman force")
    ap.add_argument("--overdamped", action="store_true",
                    help="the overdamped model instead: L = 3, N = 16, ζ = 1, kT = 0.01 (Lp = 100, a smooth chain); "
                         "prints λ_max·dt, λ_max = 16A/(ζh⁴)")
    ap.add_argument("--ring", action="store_true", help="Lk drift and Var(Tw) = Var(Wr) against dt on a noisy ring")
    ap.add_argument("--short", action="store_true", help="the step bias on a short rod (h = Lp/7), free and tethered")
    ap.add_argument("--scheme", default="midpoint", choices=("midpoint", "euler"),
                    help="the scheme of --short, --ring and --overdamped (the default table runs both)")
    a = ap.parse_args(argv)
    user_dts = a.dts if a.dts != ap.get_default("dts") else None
    if a.short:
        t_end = a.t_end if a.t_end != ap.get_default("t_end") else 22.0
        print("| dt | free rod: 1 − ⟨cos φ⟩ / exact | ⟨kinetic⟩ / (2N+1)kT/2 | tethered, f·Lp/kT = 3: direct ⟨z⟩ / exact | transverse / exact |")
        print("|---:|---:|---:|---:|---:|")
        dts = user_dts or ("2e-3,1e-3,5e-4" if a.scheme == "midpoint" else "5e-5,2.5e-5,1.25e-5")
        for dt in (float(x) for x in dts.split(",")):
            c, cse, k, kse, _, _ = run(dt, True, t_end, rods=16, nodes=8, kT=1.0, every=0.02, length=1.0,
                                       scheme=a.scheme)
            z, zse, q, qse = tether(dt, 3.0, t_end + 1.0, scheme=a.scheme)
            print(f"| {dt:g} | {c:.3f} ± {cse:.3f} | {k:.3f} ± {kse:.3f} | {z:.3f} ± {zse:.3f} | {q:.3f} ± {qse:.3f} |",
                  flush=True)
        return
    if a.ring:
        print("| model | dt | max \\|Lk − Lk(0)\\| | Var(Tw) | Var(Wr) | closest approach / 2a | wall s |")
        print("|---|---:|---:|---:|---:|---:|---:|")
        t_end = a.t_end if a.t_end != ap.get_default("t_end") else 20.0
        for model, dts in (("inertial", (8e-4, 4e-4, 2e-4, 1e-4)), ("overdamped", (1e-4, 5e-5, 2.5e-5))):
            for dt in dts:
                drift, vt, vw, closest, wall = ring(dt, t_end, model, scheme=a.scheme)
                if drift is None:
                    print(f"| {model} | {dt:g} | blew up by t = {vt:g} | — | — | — | {wall:.3g} |", flush=True)
                    continue
                print(f"| {model} | {dt:g} | {drift:.1e} | {vt:.4g} | {vw:.4g} | {closest:.3f} | {wall:.3g} |",
                      flush=True)
        return
    if a.overdamped:
        print("| dt | λ_max·dt | 1 − ⟨cos φ⟩ / exact | wall s per time unit (8 rods) |")
        print("|---:|---:|---:|---:|")
        dts = user_dts or "4e-4,2e-4,1e-4,5e-5"
        for dt in (float(x) for x in dts.split(",")):
            c, cse, _, _, wall, h = run(dt, True, a.t_end, nodes=16, kT=0.01, model="overdamped", length=3.0, eta=1.0,
                                        scheme=a.scheme)
            print(f"| {dt:g} | {16.0 * dt / h ** 4:.3g} | {c:.3f} ± {cse:.3f} | {wall:.3g} |", flush=True)
        return
    print("| scheme | dt | ⟨E_bend⟩ / exact | 1 − ⟨cos φ⟩ / exact | ⟨kinetic⟩ / (2N+1)kT/2 | without Fixman: "
          "cos, kinetic | wall s per time unit (8 rods) |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for scheme, dts in (("midpoint", a.dts_midpoint), ("euler", a.dts)):
        for dt in (float(x) for x in dts.split(",") if x):
            try:
                c, cse, k, kse, wall, _, b, bse = run(dt, True, a.t_end, scheme=scheme, energy=True)
            except Exception as exc:                 # a step beyond the scheme's stability
                print(f"| {scheme} | {dt:g} | failed: {str(exc).splitlines()[0][:80]} | | | | |", flush=True)
                continue
            off = "—"
            if a.off:
                c0, c0se, k0, k0se, _, _ = run(dt, False, a.t_end, scheme=scheme)
                off = f"{c0:.3f} ± {c0se:.3f}, {k0:.3f} ± {k0se:.3f}"
            print(f"| {scheme} | {dt:g} | {b:.3f} ± {bse:.3f} | {c:.3f} ± {cse:.3f} | {k:.3f} ± {kse:.3f} | {off} | "
                  f"{wall:.3g} |", flush=True)


if __name__ == "__main__":
    main()
