"""taichirod next to PyElastica: a closed, twisted ring in one process.

    python benchmarks/bench_pyelastica.py [--quick] [--arch cpu|gpu] [--pe-cfl 0.5] [--slenderness 0.011]
        [--open] [--no-edge-scan] [--no-writhing]

Optional extra: needs PyElastica (`pip install pyelastica`, or `pip install -e .[bench]`);
without it this prints a one-line note and exits 0.

The same problem in both codes, in taichirod's units: a closed ring of length
L = 2π, mass per length μ = 1, bending stiffness A = 1/Γ = 1, twist
stiffness C = 1, Tw = 1 turn (below the Zajac threshold √3, so the ring stays
round), drag 1 on velocities and spin, started from the very same centreline
(taichirod's circle with its default 1e-3 perturbation), N = 64, 256, 1024
nodes (PyElastica: N elements of a `CosseratRod.ring_rod`, its rest curvature
set back to zero: PyElastica otherwise makes a ring stress-free, while
taichirod's rod is intrinsically straight and untwisted). --open (or a
PyElastica without ring_rod) compares an open straight rod with free ends
instead (`straight_rod`, N elements, Tw = 0).

PyElastica is an extensible, shearable Cosserat rod and needs a radius r:
r = slenderness·L (default 0.011·L, the slenderness of PyElastica's own
examples/RingRodCase), ρ = μ/(πr²), E = 4A/(πr⁴), G = E/2 (so GJ = C and
C/A = Γ = 1). It is stepped with PositionVerlet (the stepper the PyElastica
docs recommend) at dt = cfl·2/ω_max, cfl = --pe-cfl (default 0.5, a safety
factor like taichirod's own), where ω_max² = 4c²/dx² + 4·α_c·G/(ρr²): the
grid-scale stretch wave, c = √(E/ρ) = 2/r, which alone gives the docs' rule
dt = dx·√(ρ/E) at cfl = 1 (PyElastica docs, "Discretization"), plus the shear
mode of the cross-sections' rotary inertia, which the docs' rule misses and
which sets the limit once dx > r (at r = 0.0011·L, N = 64 the docs' rule at
cfl = 0.5 blows up). The docs' other heuristic, dt = 0.01·dx in SI units, is
dimensional and has no meaning in these units. taichirod uses its automatic
step (0.25·h²·√Γ, RK4).

A second workload, the writhing ring (Tw = 2 > √3 from a 2 % mode-2 start:
it buckles out of plane and writhes), is advanced frame by frame, every 0.1
and every 0.01, as a run that writes frames does; PyElastica's cost of a time
unit is the damped ring's at the same N (its step is set by the grid, not by
the state).

Per N it reports steps/s of each code and, the fairer number, the wall
seconds to simulate one time unit at each code's own step (extrapolated from
short runs: the cost of a step does not depend on the state). Compile / JIT
time is excluded (each code is warmed up first); each number is the best of
3 repeats, as in bench_core.py. It also runs both codes side by side to the
same times (N = 64) to show they simulate the same ring, and searches each
code's blow-up step with short runs (skip with --no-edge-scan). About a minute
on 2 cores (the first ever run also JIT-compiles PyElastica through numba).
"""

import argparse
import math
import os
import platform
import sys
import time

import numpy as np

L_RING = 2 * math.pi
TWIST_TURNS = 1          # integer: PyElastica's director frame has to close around the ring
DRAG = 1.0               # taichirod drag.eta1 = drag.eta2; PyElastica uniform_damping_constant
ALPHA_C = 27.0 / 28.0    # PyElastica's shear coefficient (rod/factory_function.py)


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--arch", default="cpu", help="taichirod arch (PyElastica always runs on the CPU)")
    ap.add_argument("--quick", action="store_true", help="only N = 64 and 256")
    ap.add_argument("--pe-cfl", type=float, default=0.5, help="PyElastica dt = PE_CFL·2/omega_max (1 = its linear stability limit; default 0.5)")
    ap.add_argument("--slenderness", type=float, default=0.011, help="PyElastica radius / length (default 0.011)")
    ap.add_argument("--budget", type=float, default=1.5, help="seconds per timing (3 repeats of budget/3)")
    ap.add_argument("--open", action="store_true",
                    help="an open straight rod with free ends instead of the ring (used automatically "
                         "when PyElastica has no CosseratRod.ring_rod)")
    ap.add_argument("--no-edge-scan", action="store_true",
                    help="skip the search for each code's blow-up step (about half the run time)")
    ap.add_argument("--no-writhing", action="store_true",
                    help="skip the writhing ring (Tw = 2 > √3, advanced frame by frame every 0.1 and 0.01)")
    return ap.parse_args(argv)


# ---------------------------------------------------------------- taichirod

def tr_scene(n, dt="auto", closed=True, integrator="rk4", t_end=1.0):
    """n elements: a ring of n nodes, or an open straight rod of n + 1 nodes."""
    import taichirod as tr

    rod = {"topology": "closed", "nodes": n} if closed else {"topology": "open", "shape": "line", "nodes": n + 1}
    return tr.scene_from_dict({
        "rod": {**rod, "length": L_RING, "perturbation": 1e-3},
        "material": {"gamma": 1.0},
        "twist": {"total": float(TWIST_TURNS if closed else 0)},
        "drag": {"eta1": DRAG, "eta2": DRAG},
        "run": {"t_end": t_end, "output_interval": 1.0, "dt": dt, "integrator": integrator},
    })


class TaichiRod:
    name = "taichirod"

    def __init__(self, n, arch, dt="auto", closed=True, integrator="rk4", t_end=1.0):
        import taichirod as tr

        self.closed = closed
        self.sim = tr.Simulation(tr_scene(n, dt, closed, integrator, t_end), arch=arch)
        self.dt = self.sim.dt

    def initial_state(self):
        s = self.sim.snapshot()
        return s["x"], s["omega"]

    def step(self, k):
        self.sim.step(k)

    def state(self):
        """(time, max |edge strain|, shape deviation, max |v|)."""
        snap = self.sim.snapshot()
        d = self.sim.diagnostics(snap)
        return self.sim.t, d["edge_error"], shape_dev(snap["x"], self.closed), float(np.max(np.abs(snap["v"])))


# --------------------------------------------------------------- PyElastica

class ElasticaRod:
    name = "PyElastica"

    def __init__(self, ea, x, omega, slenderness, cfl, closed=True):
        """Rod through the nodes x (taichirod's initial centreline: a ring of N nodes
        in the xy-plane, or an open line of N + 1 nodes along x, bent in the xz-plane)
        with uniform twist density omega (TWIST_TURNS turns on the ring, 0 open)."""
        self.closed = closed
        n = len(x) if closed else len(x) - 1
        mu, bend, twist = 1.0, 1.0, 1.0                     # μ, A = 1/Γ, C (taichirod units)
        r = slenderness * L_RING
        rho = mu / (math.pi * r * r)
        E = 4.0 * bend / (math.pi * r ** 4)                 # E I = A,  I = π r⁴/4
        G = 2.0 * twist / (math.pi * r ** 4)                # G J = C,  J = π r⁴/2
        pos = np.ascontiguousarray(x.T, dtype=np.float64)   # (3, nodes)
        e = np.roll(pos, -1, axis=1) - pos if closed else np.diff(pos, axis=1)
        le = np.linalg.norm(e, axis=0)
        t = e / le                                          # element tangents = d3
        # material frame: the normal of the rod's plane (ring: z, open line: y) projected off each
        # tangent, rotated by the twist angle
        ax = np.array([0.0, 0.0, 1.0] if closed else [0.0, 1.0, 0.0])[:, None]
        n0 = ax - np.sum(ax * t, axis=0) * t
        n0 /= np.linalg.norm(n0, axis=0)
        b0 = np.cross(t.T, n0.T).T
        s_mid = np.cumsum(le) - 0.5 * le
        ang = float(np.mean(omega)) * s_mid
        d1 = np.cos(ang) * n0 + np.sin(ang) * b0
        d2 = np.cross(t.T, d1.T).T
        directors = np.ascontiguousarray(np.stack([d1, d2, t]))

        class RingSim(ea.BaseSystemCollection, ea.Constraints, ea.Damping):
            pass

        self.sim = RingSim()
        make = ea.CosseratRod.ring_rod if closed else ea.CosseratRod.straight_rod
        # (centre/start, direction and normal only shape the default geometry; ours is given)
        self.rod = make(n, pos[:, 0].copy(), np.array([1.0, 0.0, 0.0]), ax[:, 0].copy(), L_RING, r, rho,
                        youngs_modulus=E, shear_modulus=G, position=pos, directors=directors)
        self.sim.append(self.rod)
        dx = float(np.mean(le))
        # fastest modes of PositionVerlet (stable for ω·dt < 2): the grid-scale stretch wave
        # ω = 2c/dx, c = √(E/ρ), plus the shear mode of the cross-sections' rotary inertia,
        # ω² = α_c·G·A/(ρ·I) = 4·α_c·G/(ρ r²) (I = A r²/4), which dominates once dx > r;
        # dt = cfl·2/ω_max, so cfl = 1 is the linear stability limit
        self.dt = cfl / math.sqrt(E / (rho * dx * dx) + ALPHA_C * G / (rho * r * r))
        self.sim.dampen(self.rod).using(ea.AnalyticalLinearDamper, uniform_damping_constant=DRAG, time_step=self.dt)
        self.sim.finalize()
        # PyElastica makes a ring rod stress-free when its rest curvature is all zero at finalize
        # (rest κ := initial κ, memory_block_rod.py); taichirod's rod is intrinsically straight and
        # untwisted (ω0 = 0), so put the rest curvature and twist back to zero, ghosts included
        # (the simulator holds this one rod only).
        if closed:
            for block in self.sim.final_systems():
                block.rest_kappa[...] = 0.0
        self.stepper = ea.PositionVerlet()
        self.t = np.float64(0.0)
        self.radius = r

    def step(self, k):
        stepper, sim, t, dt = self.stepper, self.sim, self.t, np.float64(self.dt)
        for _ in range(k):
            t = stepper.step(sim, t, dt)
        self.t = t

    def state(self):
        x = self.rod.position_collection
        strain = float(np.max(np.abs(self.rod.dilatation - 1.0)))
        return float(self.t), strain, shape_dev(x.T, self.closed), float(np.max(np.abs(self.rod.velocity_collection)))


# ------------------------------------------------------------------ timing

def steps_per_second(model, budget_s):
    """bench_core.py's protocol: warm up, grow k until k steps take budget/3, best of 3."""
    model.step(2)  # compile / JIT / warm up
    k = 2
    while True:
        t0 = time.perf_counter()
        model.step(k)
        el = time.perf_counter() - t0
        if el > budget_s / 3 or k > 1_000_000:
            break
        k *= 4
    best = el
    for _ in range(2):
        t0 = time.perf_counter()
        model.step(k)
        best = min(best, time.perf_counter() - t0)
    return k / best


T_IMPLICIT = 5.0      # the implicit run is timed over t in [0, T] from the perturbed start (adaptive steps)


def implicit_seconds_per_unit(n, arch, closed, budget_s):
    """Wall seconds per simulated time unit of the adaptive implicit integrator,
    from the same perturbed start over t in [0, T_IMPLICIT] (the steps grow as the
    ring relaxes, so the start, where they are smallest, is included); best of
    up to 3 repeats within the budget. Returns (s per time unit, steps, state)."""
    TaichiRod(16, arch, closed=closed, integrator="implicit").sim.advance_to(0.1)    # compile / load
    best, steps, state = math.inf, 0, None
    t_all = time.perf_counter()
    for _ in range(3):
        model = TaichiRod(n, arch, closed=closed, integrator="implicit", t_end=T_IMPLICIT)
        t0 = time.perf_counter()
        model.sim.advance_to(T_IMPLICIT)
        best = min(best, (time.perf_counter() - t0) / T_IMPLICIT)
        steps, state = model.sim.nsteps, model.state()
        if time.perf_counter() - t_all > budget_s:
            break
    return best, steps, state


T_WRITHE = 2.0        # the writhing ring is timed over t in [0, T_WRITHE] from its start
WRITHE_TURNS = 2.0    # above the Zajac threshold √3: the ring buckles and writhes
FRAME_INTERVALS = (0.1, 0.01)


def writhing_scene(n):
    """The writhing ring: closed, Tw = 2, a 2 % mode-2 start, drag 1, the implicit adaptive step."""
    import taichirod as tr

    return tr.scene_from_dict({
        "rod": {"topology": "closed", "nodes": n, "length": L_RING, "perturbation": 0.02,
                "perturbation_shape": "mode", "perturbation_mode": 2},
        "material": {"gamma": 1.0},
        "twist": {"total": WRITHE_TURNS},
        "drag": {"eta1": DRAG, "eta2": DRAG},
        "run": {"t_end": 2 * T_WRITHE, "output_interval": 0.1, "dt": "auto", "integrator": "implicit"},
    })


def writhing_seconds_per_unit(n, arch, every, budget_s):
    """Wall seconds per simulated time unit of the writhing ring advanced frame
    by frame (`advance_to` every `every`, as a run that writes frames does) over
    t in [0, T_WRITHE], best of up to 3 repeats within the budget. Returns
    (s per time unit, accepted steps per time unit, |ΔLk|, Wr at the end)."""
    import taichirod as tr

    tr.Simulation(writhing_scene(16), arch=arch).advance_to(0.1)      # compile / load
    best, steps, dlk, wr = math.inf, 0, 0.0, 0.0
    t_all = time.perf_counter()
    frames = int(round(T_WRITHE / every))
    for _ in range(3):
        sim = tr.Simulation(writhing_scene(n), arch=arch)
        lk0 = sim.diagnostics()["Lk"]
        t0 = time.perf_counter()
        for k in range(1, frames + 1):
            sim.advance_to(k * every)
        best = min(best, (time.perf_counter() - t0) / T_WRITHE)
        d = sim.diagnostics()
        steps, dlk, wr = sim.nsteps / T_WRITHE, abs(d["Lk"] - lk0), d["Wr"]
        if time.perf_counter() - t_all > budget_s:
            break
    return best, steps, dlk, wr


def writhing_table(arch, pe_units, budget_s):
    """The writhing ring next to PyElastica's cost of a time unit at the same N
    (its step is fixed by the grid, so its cost does not depend on the state)."""
    print()
    print(f"Writhing ring (Tw = {WRITHE_TURNS:g} > √3, 2 % mode-2 start, drag {DRAG:g}), advanced frame by frame "
          f"over t in [0, {T_WRITHE:g}]; PyElastica's s per time unit from the table above (same N, same step):")
    print()
    print("| N | frames every | implicit steps per time unit | implicit s per time unit "
          "| PyElastica s per time unit | PyElastica ÷ taichirod | \|ΔLk\| | Wr at the end |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n, pe_unit in pe_units:
        for every in FRAME_INTERVALS:
            unit, steps, dlk, wr = writhing_seconds_per_unit(n, arch, every, budget_s)
            print(f"| {n} | {every:g} | {steps:.0f} | {unit:.3g} | {pe_unit:.3g} | {pe_unit / unit:.1f}x "
                  f"| {dlk:.1e} | {wr:+.3f} |", flush=True)


def evaluation_times(ea, arch, slenderness, cfl, n=1600, reps=200):
    """One right-hand-side evaluation at N = n: taichirod's (edges, elastic
    forces, tension solve, twist rates; k evaluations in one kernel launch, so
    no launch cost), the implicit integrator's lean one and RK4's (which also
    projects the stage velocity), against PyElastica's internal forces and
    torques, and its whole PositionVerlet step (one force evaluation plus the
    kinematic updates and damping). Best of 3, microseconds."""
    from taichirod.integrators import probe
    from taichirod.runtime import lean_compile

    tri = TaichiRod(n, arch)
    sim = tri.sim
    args = (sim.x, sim.v, sim.omega, sim.spin, sim.wv, sim.ws, sim.par, sim.cells)
    with lean_compile():
        probe.evaluate_repeat(*args, 2, sim.closed, sim.contact, True)
    probe.evaluate_repeat(*args, 2, sim.closed, sim.contact, False)
    x, om = tri.initial_state()
    pe = ElasticaRod(ea, x, om, slenderness, cfl)
    block = list(pe.sim.final_systems())[0]
    block.compute_internal_forces_and_torques(np.float64(0.0))
    pe.step(2)
    out = {}
    for name, fn in (("implicit", lambda: probe.evaluate_repeat(*args, reps, sim.closed, sim.contact, True)),
                     ("rk4", lambda: probe.evaluate_repeat(*args, reps, sim.closed, sim.contact, False)),
                     ("pe_forces", lambda: [block.compute_internal_forces_and_torques(np.float64(0.0))
                                            for _ in range(reps)]),
                     ("pe_step", lambda: pe.step(reps))):
        best = math.inf
        for _ in range(3):
            t0 = time.perf_counter()
            fn()
            best = min(best, (time.perf_counter() - t0) / reps)
        out[name] = best * 1e6
    return out


def shape_dev(x, closed):
    """RMS distance of the nodes x (N,3) from their best-fit plane (ring) or line (open rod):
    0 for the round ring and the straight rod, the states the 1e-3 perturbation relaxes to."""
    y = np.asarray(x, dtype=np.float64)
    if not np.isfinite(y).all():
        return math.inf
    sv = np.linalg.svd(y - y.mean(axis=0), compute_uv=False)
    return float(math.sqrt(np.sum(sv[2:] ** 2 if closed else sv[1:] ** 2) / len(y)))


def sane(state):
    """Finite, unstretched (strain < 1e-2), still near the plane (< 0.1), not flying apart."""
    _, strain, flat, vmax = state
    return bool(np.isfinite([strain, flat, vmax]).all() and strain < 1e-2 and flat < 0.1 and vmax < 10.0)


def stable_for(model, steps, chunk=250):
    """Short-run stability check."""
    done = 0
    while done < steps:
        model.step(chunk)
        done += chunk
        if not sane(model.state()):
            return False
    return True


TR_EDGE_GRID = (0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)      # dt / h² (taichirod refuses > 4·0.25)
PE_EDGE_GRID = (0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2)  # dt / (2/ω_max)
EDGE_STEPS = 3000


def _largest_stable(grid, is_stable):
    """Largest grid value that stays stable, scanning upwards and stopping at the first blow-up."""
    best = None
    for f in grid:
        if not is_stable(f):
            break
        best = f
    return best


def edge_scan(ea, arch, slenderness, closed, rows):
    """Each code's blow-up step, and the time-per-unit ratio if both ran right at it."""
    print()
    print(f"At the blow-up edge (each code's largest stable step on a grid, {EDGE_STEPS}-step runs from "
          f"the benchmark's state; a short run, so an upper bound):")
    print()
    print("| N | taichirod edge dt/h² (auto: 0.25) | PyElastica edge cfl (used: --pe-cfl) "
          "| PyElastica s per time unit | taichirod s per time unit | taichirod ÷ PyElastica |")
    print("|---:|---:|---:|---:|---:|---:|")
    with np.errstate(all="ignore"):
        for n, pe_sps, tr_sps in rows:
            h = L_RING / n
            tr_f = _largest_stable(TR_EDGE_GRID, lambda f: _tr_stable(n, arch, f * h * h, closed))
            x, om = TaichiRod(n, arch, closed=closed).initial_state()
            pe_f = _largest_stable(PE_EDGE_GRID, lambda c: stable_for(
                ElasticaRod(ea, x, om, slenderness, c, closed), EDGE_STEPS))
            if tr_f is None or pe_f is None:
                print(f"| {n} | {tr_f or '< ' + str(TR_EDGE_GRID[0])} | {pe_f or '< ' + str(PE_EDGE_GRID[0])} "
                      f"| | | |")
                continue
            tr_dt = TaichiRod(n, arch, dt=tr_f * h * h, closed=closed).dt
            pe_dt = ElasticaRod(ea, x, om, slenderness, pe_f, closed).dt
            pe_unit, tr_unit = 1.0 / (pe_dt * pe_sps), 1.0 / (tr_dt * tr_sps)
            print(f"| {n} | {tr_f:g} | {pe_f:g} | {pe_unit:.3g} | {tr_unit:.3g} | {tr_unit / pe_unit:.3g} |",
                  flush=True)


def _tr_stable(n, arch, dt, closed):
    try:
        return stable_for(TaichiRod(n, arch, dt=dt, closed=closed), EDGE_STEPS, chunk=500)
    except Exception:  # noqa: BLE001 - a blow-up may raise inside the diagnostics
        return False


def cross_check(ea, arch, slenderness, cfl, closed, n=64, times=(1.0, 5.0, 20.0), max_steps=300_000):
    """Same problem? The three from the same state to the same times (N = 64, cheap)."""
    tri = TaichiRod(n, arch, closed=closed)
    imp = TaichiRod(n, arch, closed=closed, integrator="implicit", t_end=max(times))
    x, om = tri.initial_state()
    pe = ElasticaRod(ea, x, om, slenderness, cfl, closed)
    times = [t for t in times if t / pe.dt <= max_steps] or [max_steps * pe.dt]
    what = "ring" if closed else "straight rod"
    print()
    print(f"Same problem, N = {n}: all from the same perturbed {what} (shape deviation "
          f"{shape_dev(x, closed):.2e}) to the same times:")
    print()
    print("| t | PyElastica shape dev. | RK4 shape dev. | implicit shape dev. | PyElastica max \\|v\\| "
          "| RK4 max \\|v\\| | implicit max \\|v\\| |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    with np.errstate(all="ignore"):
        for t in times:
            pe.step(max(0, int(round((t - pe.t) / pe.dt))))
            tri.sim.advance_to(t)
            imp.sim.advance_to(t)
            p, q, r = pe.state(), tri.state(), imp.state()
            print(f"| {p[0]:.3g} | {p[2]:.2e} | {q[2]:.2e} | {r[2]:.2e} | {p[3]:.2e} | {q[3]:.2e} | {r[3]:.2e} |")


def main(argv=None):
    args = parse_args(argv)
    try:
        import elastica as ea
    except ImportError as exc:
        print(f"bench_pyelastica: PyElastica is not installed ({exc}); "
              f"`pip install pyelastica` (or `pip install -e .[bench]`) to run this optional comparison.")
        return 0
    import numba
    import taichi as ti

    from taichirod.runtime import init_taichi

    closed = not args.open
    fallback = closed and not hasattr(ea.CosseratRod, "ring_rod")
    if fallback:
        closed = False
    arch = init_taichi(args.arch)
    try:
        from importlib.metadata import version
        pe_version = version("pyelastica")
    except Exception:  # noqa: BLE001
        pe_version = "?"
    r = args.slenderness * L_RING
    print(f"machine: {platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores, "
          f"{platform.system()} {platform.release()}, Python {platform.python_version()}, "
          f"taichi {'.'.join(map(str, ti.__version__))} arch={arch}, "
          f"PyElastica {pe_version} (numba {numba.__version__}, CPU), numpy {np.__version__}")
    print()
    if fallback:
        print("This PyElastica has no CosseratRod.ring_rod: comparing an open straight rod with free ends instead.")
        print()
    shape = (f"Closed ring (N elements = N nodes), Tw = {TWIST_TURNS}" if closed
             else "Open straight rod with free ends (N elements, N + 1 nodes), Tw = 0")
    print(f"{shape}, L = 2π, μ = 1, A = 1/Γ = 1, C = 1, drag {DRAG:g}; "
          f"PyElastica radius r = {args.slenderness:g}·L = {r:.4g} (stretch wave speed c = 2/r = {2 / r:.3g}), "
          f"PositionVerlet at dt = {args.pe_cfl:g}·2/ω_max, ω_max² = 4c²/dx² + 4α_c·G/(ρr²) "
          f"(stretch wave + rotary-inertia shear mode); taichirod: RK4 at its auto dt = 0.25·h².")
    print()
    print("| N | PyElastica dt | PyElastica s per time unit | RK4 dt | RK4 s per time unit "
          "| implicit steps per time unit | implicit s per time unit | implicit ÷ PyElastica | RK4 ÷ PyElastica |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    after, rows, implicit_rows = [], [], []
    sizes = [64, 256] if args.quick else [64, 256, 1024, 4096]
    for n in sizes:
        tri = TaichiRod(n, arch, closed=closed)
        x, om = tri.initial_state()
        pe = ElasticaRod(ea, x, om, args.slenderness, args.pe_cfl, closed)
        with np.errstate(all="ignore"):
            pe_sps = steps_per_second(pe, args.budget)
            tr_sps = steps_per_second(tri, args.budget)
            imp_unit, imp_steps, imp_state = implicit_seconds_per_unit(n, arch, closed, 3 * args.budget)
        pe_unit = 1.0 / (pe.dt * pe_sps)
        tr_unit = 1.0 / (tri.dt * tr_sps)
        print(f"| {n} | {pe.dt:.3g} | {pe_unit:.3g} | {tri.dt:.3g} | {tr_unit:.3g} "
              f"| {imp_steps / T_IMPLICIT:.0f} | {imp_unit:.3g} | {imp_unit / pe_unit:.3g} | {tr_unit / pe_unit:.3g} |",
              flush=True)
        after.append((n, pe.state(), tri.state(), imp_state))
        rows.append((n, pe_sps, tr_sps))
        implicit_rows.append((n, imp_unit, pe_unit))
    big = [(n, u) for n, u, _ in implicit_rows if n >= 256]
    if len(big) >= 2:
        slope = np.polyfit(np.log([n for n, _ in big]), np.log([u for _, u in big]), 1)[0]
        print()
        print(f"Implicit cost of a simulated time unit ∝ N^{slope:.2f} from N = {big[0][0]} to {big[-1][0]} "
              f"(PyElastica's ∝ N^{np.polyfit(np.log([n for n, _, _ in implicit_rows if n >= 256]), np.log([p for n, _, p in implicit_rows if n >= 256]), 1)[0]:.2f}).")
    print()
    print("State after the timed runs (t reached; both must stay unstretched, and the 1e-3 perturbation "
          "decays in both; shape dev. = RMS distance from the best-fit " + ("plane" if closed else "line") + "):")
    print()
    print("| N | PyElastica t | max \\|stretch\\| | shape dev. | max \\|v\\| "
          "| RK4 t | edge error | shape dev. | implicit t | edge error | shape dev. |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n, pst, tst, ist in after:
        bad = "" if (sane(pst) and sane(tst) and sane(ist)) else " UNSTABLE"
        print(f"| {n} | {pst[0]:.3g} | {pst[1]:.1e} | {pst[2]:.1e} | {pst[3]:.1e} "
              f"| {tst[0]:.3g} | {tst[1]:.1e} | {tst[2]:.1e} | {ist[0]:.3g} | {ist[1]:.1e} | {ist[2]:.1e} |{bad}")
    if closed and not args.no_writhing:
        writhing_table(arch, [(n, p) for n, _, p in implicit_rows], 3 * args.budget)
    ev = evaluation_times(ea, arch, args.slenderness, args.pe_cfl)
    print()
    print("One force evaluation at N = 1600 (µs, best of 3; taichirod's in one kernel launch):")
    print()
    print("| taichirod implicit (lean) | taichirod RK4 | PyElastica internal forces + torques "
          "| PyElastica PositionVerlet step | implicit speed-up vs PyElastica forces | vs its step |")
    print("|---:|---:|---:|---:|---:|---:|")
    print(f"| {ev['implicit']:.0f} | {ev['rk4']:.0f} | {ev['pe_forces']:.0f} | {ev['pe_step']:.0f} "
          f"| {ev['pe_forces'] / ev['implicit']:.2f}x | {ev['pe_step'] / ev['implicit']:.2f}x |")
    cross_check(ea, arch, args.slenderness, args.pe_cfl, closed)
    if not args.no_edge_scan:
        edge_scan(ea, arch, args.slenderness, closed, [r for r in rows if r[0] <= 1024])
    n_cross = L_RING / r
    print()
    print("Notes:")
    print("- A ratio > 1 means PyElastica simulates one time unit faster. Both codes run single-threaded here "
          "(numba kernels; taichirod's serial CPU kernel).")
    print("- PyElastica resolves shear/stretch (extensible Cosserat) waves and the rotary inertia of the "
          "cross-sections, so its step is tied to them: dt ≈ cfl·dx·r/2 while dx < r (stretch waves), "
          "dt ∝ r² once dx > r (shear mode). taichirod enforces inextensibility by the tension solve "
          "(no stretch or shear waves). Its RK4 step is limited by bending waves, dt ∝ h², independent of r; "
          "its implicit integrator (the default) takes bending, twist waves and drag implicitly and picks "
          "its step from an error estimate: dt is set by the motion, not by h or r.")
    print(f"- The implicit row is timed over t in [0, {T_IMPLICIT:g}] from the perturbed start (its steps are "
          f"smallest there and grow as the ring relaxes); RK4 and PyElastica are extrapolated from steps/s at "
          f"their fixed steps. PyElastica's time per time unit grows as 1/r to 1/r² for more slender rods "
          f"(--slenderness); taichirod's does not depend on r. At this slenderness N·r/L = 1 at N = {n_cross:.0f}.")
    print("- Per step, PositionVerlet evaluates the forces once; RK4 four times, the implicit integrator "
          "twice plus two banded solves, each evaluation with two tridiagonal solves (tension and velocity "
          "projection).")
    print(f"- The models differ: PyElastica's twist inertia is μr²/2 (twist waves at √2/r = {math.sqrt(2) / r:.3g} "
          f"vs taichirod's unit speed) and it has bending rotary inertia μr²/4; taichirod has neither "
          f"stretch nor shear, and it holds edges to round-off where PyElastica stretches by the tension "
          f"over EA. Damping rates match: η1 = η2 = {DRAG:g} ↔ uniform_damping_constant = {DRAG:g}.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
