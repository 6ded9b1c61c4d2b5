"""Localised helical buckling: taichirod and PyElastica on PyElastica's validation case.

    python benchmarks/bench_helical.py [--quick] [--arch cpu|gpu] [--nodes 129,257,513]
        [--pe-elements 100] [--pe-t-end 2000] [--no-pyelastica]

Optional extra: the PyElastica half needs PyElastica (`pip install pyelastica`,
or `pip install -e .[bench]`); without it (or with --no-pyelastica) only
taichirod runs.

The case (PyElastica's examples/HelicalBucklingCase; Gazzola et al. 2018,
R. Soc. Open Sci. 5, section 3.4.1): a rod of length L = 100, bending
stiffness B = 1.345, twist stiffness C = 0.789, mass per length 1, clamped at
both ends, D = 3 (3%) of end-to-end slack and the clamps turned 27 turns
against each other. At rest it is the localised helix of van der Heijden &
Thompson 2000 (tests/helical_reference.py): lateral distance from the clamps'
axis r(s) = (D/2) sech(β(s - L/2)/L), β = 21.76.

- taichirod (scenes/helical_buckling.toml, Γ = C/B in its units C = 1): an
  inextensible rod whose clamps are fixed, so the slack is built in (a planar
  bump whose amplitude is set per N to put the clamp points exactly 97 apart);
  the clamps turn -13.5 and +13.5 turns over t = 300; implicit integrator,
  drag 0.05 (velocities) and 0.02 (spin), run to t = 1200.
- PyElastica, set up as its example is (our own script): a straight extensible,
  shearable Cosserat rod of radius 0.35, E = 1e6, shear matrix 1e5·I, bend
  matrix diag(1.345, 1.345, 0.789), density 1/(πr²), its HelicalBucklingBC
  pulling the ends 1.5 in each and turning them ±13.5 turns over t = 500,
  AnalyticalLinearDamper with the example's damping constant 0.01,
  PositionVerlet at the example's dt = 1e-3·dx, a 1e-6 velocity kick at the
  middle node. The example runs to t = 10500 (about 20 minutes here at 100
  elements); it is at rest well before (kinetic energy 1e-7 of its peak by
  t = 1750), so this runs it to --pe-t-end (default 2000; --quick: 1250) and
  prints its shape every 250 time units.

Shape errors, both against the analytic helix with the buckle centred:
lateral = RMS over the nodes of r(s) - r_analytic(s) relative to r_max = D/2;
envelope = RMS of PyElastica's own measure (its helicalbuckling_postprocessing:
(cos φ - cos φ_max)/(1 - cos φ_max) against s, φ the tangent's angle to the
clamps' axis), whose analytic form is tanh²(β(s - L/2)/L). Lk: taichirod's
diagnostics (Tw + Fuller's writhe about the start clamp's tangent) minus its
initial value, against the 27 turns; for PyElastica the same sum from its
directors (the twist as the parallel-transport angle between consecutive
element frames) and taichirod's Fuller writhe of its nodes. Wall times exclude
the kernel compile / numba JIT (each code is warmed up first); one run each.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from helical_reference import (  # noqa: E402
    BEND, LENGTH, SLACK, TURNS, TWIST, Helix, shape_errors, taichirod_scene, taichirod_shape)

PE_RADIUS = 0.35
PE_E = 1e6
PE_SHEAR = 1e5               # the example's shear modulus E/(1 + 9), and its shear matrix 1e5·I
PE_DAMPING = 0.01            # the example's nu = 0.01/(density·area)
PE_TWIST_TIME = 500.0


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--arch", default="cpu", help="taichirod arch (PyElastica always runs on the CPU)")
    ap.add_argument("--quick", action="store_true",
                    help="taichirod N = 129, 257 only; PyElastica to t = 1250 (about 3 minutes in all)")
    ap.add_argument("--nodes", default=None, help="taichirod node counts, comma-separated (default 129,257,513)")
    ap.add_argument("--pe-elements", default="100", help="PyElastica element counts, comma-separated (default 100, "
                                                         "the example's)")
    ap.add_argument("--pe-t-end", type=float, default=None,
                    help="PyElastica end time (default 2000, --quick 1250; the example's is 10500)")
    ap.add_argument("--no-pyelastica", action="store_true", help="run taichirod only")
    return ap.parse_args(argv)


# ---------------------------------------------------------------- taichirod

def run_taichirod(nodes, arch):
    import taichirod as tr

    sc = taichirod_scene(nodes)
    sim = tr.Simulation(sc, arch=arch)
    d0 = sim.diagnostics()
    t0 = time.perf_counter()
    sim.advance_to(sc.run.t_end)
    wall = time.perf_counter() - t0
    d = sim.diagnostics()
    ref = Helix(sc.rod.length, SLACK, TURNS, sc.material.gamma)
    err = shape_errors(*taichirod_shape(sim), ref)
    return {"code": "taichirod", "n": f"{nodes} nodes", "t": sim.t, "steps": d["steps"], "wall": wall,
            **err, "r_ratio": err["r_max"] / ref.r_max, "Tw": d["Tw"], "Wr": d["Wr"],
            "dLk": d["Lk"] - d0["Lk"], "M": d["end_moment1"] / ref.moment, "T": -d["end_force_x0"] / ref.tension,
            "kinetic": d["kinetic"] / d["energy"], "extension": d0["extension"]}


def warm_up_taichirod(arch):
    """Compile / load the kernels of this scene's features (clamped, turned ends, implicit)."""
    import taichirod as tr
    from helical_reference import SCENE

    sim = tr.Simulation(tr.load_scene(SCENE, overrides={"rod.nodes": 33, "rod.perturbation": 0.13}), arch=arch)
    sim.advance_to(2.0)


# --------------------------------------------------------------- PyElastica

class ElasticaHelix:
    """PyElastica's helical-buckling case, built as its example builds it."""

    def __init__(self, ea, n_elem):
        class Simulator(ea.BaseSystemCollection, ea.Constraints, ea.Damping):
            pass

        self.ea, self.n = ea, n_elem
        area = math.pi * PE_RADIUS ** 2
        self.sim = Simulator()
        self.rod = ea.CosseratRod.straight_rod(
            n_elem, np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0]), LENGTH, PE_RADIUS,
            1.0 / area, youngs_modulus=PE_E, shear_modulus=PE_SHEAR)
        # the example overwrites the stiffness matrices: shear 1e5·I, bending B, B, twist C
        self.rod.shear_matrix[...] = (PE_SHEAR * np.identity(3))[:, :, None]
        self.rod.bend_matrix[...] = np.diag([BEND, BEND, TWIST])[:, :, None]
        self.sim.append(self.rod)
        self.dt = 1e-3 * LENGTH / n_elem
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)   # the example's (deprecated) damping_constant
            warnings.simplefilter("ignore", UserWarning)
            self.sim.dampen(self.rod).using(ea.AnalyticalLinearDamper, damping_constant=PE_DAMPING,
                                            time_step=self.dt)
        self.sim.constrain(self.rod).using(
            ea.HelicalBucklingBC, constrained_position_idx=(0, -1), constrained_director_idx=(0, -1),
            twisting_time=PE_TWIST_TIME, slack=SLACK, number_of_rotations=TURNS)
        self.sim.finalize()
        self.rod.velocity_collection[..., n_elem // 2] += np.array([0.0, 1e-6, 0.0])
        self.stepper = ea.PositionVerlet()
        self.t = np.float64(0.0)
        self.steps = 0

    def advance_to(self, t_end):
        k = int(round((t_end - float(self.t)) / self.dt))
        stepper, sim, t, dt = self.stepper, self.sim, self.t, np.float64(self.dt)
        for _ in range(k):
            t = stepper.step(sim, t, dt)
        self.t, self.steps = t, self.steps + k

    def shape(self):
        x = np.ascontiguousarray(self.rod.position_collection.T)
        s = np.r_[0.0, np.cumsum(self.rod.rest_lengths)]
        return x, s, x[0].copy(), x[-1].copy()

    def link(self):
        """(Tw, Wr): the parallel-transport twist between consecutive element frames,
        and Fuller's writhe of the nodes about the start clamp's tangent."""
        from taichirod.writhe import fuller_writhe

        q = self.rod.director_collection            # (3 directors, 3 components, elements)
        d1, t = q[0].T, q[2].T
        a, b = t[:-1], t[1:]
        c = np.cross(a, b)
        # d1 carried along the minimal rotation from a to b: R v = v + c×v + c×(c×v)/(1 + a·b)
        v = d1[:-1]
        cv = np.cross(c, v)
        v = v + cv + np.cross(c, cv) / (1.0 + np.sum(a * b, axis=1))[:, None]
        w = d1[1:]
        ang = np.arctan2(np.sum(np.cross(v, w) * b, axis=1), np.sum(v * w, axis=1))
        x = self.shape()[0]
        return float(np.sum(ang) / (2 * math.pi)), float(fuller_writhe(x, t[0]))

    def kinetic(self):
        return float(0.5 * np.sum(self.rod.mass * np.sum(self.rod.velocity_collection ** 2, axis=0)))


def run_pyelastica(ea, n_elem, t_end, ref):
    ElasticaHelix(ea, 8).advance_to(0.05)         # numba JIT
    pe = ElasticaHelix(ea, n_elem)
    progress = []
    wall = 0.0
    checkpoints = list(np.arange(250.0, t_end, 250.0)) + [t_end]
    for tc in checkpoints:
        t0 = time.perf_counter()
        pe.advance_to(tc)
        wall += time.perf_counter() - t0
        err = shape_errors(*pe.shape(), ref)
        progress.append((float(pe.t), wall, err["lateral"], err["envelope"], err["r_max"], err["centre"],
                         pe.kinetic()))
    tw, wr = pe.link()
    row = {"code": "PyElastica", "n": f"{n_elem} elements", "t": float(pe.t), "steps": pe.steps, "wall": wall,
           **err, "r_ratio": err["r_max"] / ref.r_max, "Tw": tw, "Wr": wr, "dLk": tw + wr,
           "M": math.nan, "T": math.nan, "kinetic": math.nan, "extension": math.nan}
    return row, progress


# ------------------------------------------------------------------ report

def main(argv=None):
    args = parse_args(argv)
    import taichi as ti

    from taichirod.runtime import init_taichi

    arch = init_taichi(args.arch)
    nodes = [int(v) for v in args.nodes.split(",")] if args.nodes else ([129, 257] if args.quick else [129, 257, 513])
    pe_elems = [int(v) for v in args.pe_elements.split(",") if v]
    pe_t_end = args.pe_t_end if args.pe_t_end is not None else (1250.0 if args.quick else 2000.0)
    ea = None
    pe_note = ""
    if not args.no_pyelastica:
        try:
            import elastica as ea
        except ImportError as exc:
            pe_note = (f"PyElastica is not installed ({exc}); `pip install pyelastica` (or `pip install -e .[bench]`) "
                       f"for its half of the comparison.")
    try:
        from importlib.metadata import version
        pe_version = version("pyelastica") if ea is not None else "-"
    except Exception:  # noqa: BLE001
        pe_version = "?"
    print(f"machine: {platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores, "
          f"{platform.system()} {platform.release()}, Python {platform.python_version()}, "
          f"taichi {'.'.join(map(str, ti.__version__))} arch={arch}, PyElastica {pe_version}, numpy {np.__version__}")
    ref = Helix(LENGTH, SLACK, TURNS, TWIST / BEND, bend=BEND)
    print()
    print(f"Analytic localised helix (L = {LENGTH:g}, D = {SLACK:g}, R = {TURNS:g} turns, C/B = {TWIST}/{BEND}): "
          f"m = ML/B = {ref.m:.6f}, τ = TL²/B = {ref.tau:.4f}, β = {ref.beta:.4f}, r_max = D/2 = {ref.r_max:g}, "
          f"Tw = {ref.Tw:.5f}, Wr = {ref.Wr:.5f}, M = {ref.moment:.5f}, T = {ref.tension:.5f} "
          f"(PyElastica's units; taichirod's C = 1: M = {ref.m * ref.gamma ** -1 / LENGTH:.5f}, "
          f"T = {ref.tau / ref.gamma / LENGTH ** 2:.5f}).")
    if pe_note:
        print()
        print(pe_note)
    rows = []
    warm_up_taichirod(arch)
    for n in nodes:
        rows.append(run_taichirod(n, arch))
        r = rows[-1]
        print(f"  taichirod N = {n}: {r['wall']:.1f} s, lateral {r['lateral']:.4f}", flush=True)
    progress = {}
    if ea is not None:
        for n in pe_elems:
            row, prog = run_pyelastica(ea, n, pe_t_end, ref)
            rows.append(row)
            progress[n] = prog
            print(f"  PyElastica {n} elements: {row['wall']:.1f} s, lateral {row['lateral']:.4f}", flush=True)
    print()
    print("| code | N | simulated t | steps | wall s | lateral RMS / r_max | envelope RMS | r_max / (D/2) "
          "| Tw | Wr | ΔLk (27 imposed) | M / M_analytic | T / T_analytic |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        mt = "" if math.isnan(r["M"]) else f"{r['M']:.4f}"
        tt = "" if math.isnan(r["T"]) else f"{r['T']:.4f}"
        lk = f"{r['dLk']:.12f}" if r["code"] == "taichirod" else f"{r['dLk']:.6f}"
        print(f"| {r['code']} | {r['n']} | {r['t']:g} | {r['steps']} | {r['wall']:.1f} | {r['lateral']:.4f} "
              f"| {r['envelope']:.4f} | {r['r_ratio']:.4f} | {r['Tw']:.4f} | {r['Wr']:.4f} | {lk} | {mt} | {tt} |")
    print(f"| analytic | | | | | | | 1 | {ref.Tw:.4f} | {ref.Wr:.4f} | 27 | 1 | 1 |")
    for n, prog in progress.items():
        print()
        print(f"PyElastica, {n} elements, on its way to rest (the clamps turn until t = {PE_TWIST_TIME:g}):")
        print()
        print("| t | wall s | lateral RMS / r_max | envelope RMS | r_max | buckle centre s | kinetic energy |")
        print("|---:|---:|---:|---:|---:|---:|---:|")
        for t, w, lat, env, rm, c, ke in prog:
            print(f"| {t:g} | {w:.1f} | {lat:.4f} | {env:.4f} | {rm:.4f} | {c:.2f} | {ke:.2e} |")
    tr_rows = [r for r in rows if r["code"] == "taichirod"]
    print()
    print("Notes:")
    print(f"- taichirod: the slack is built into the initial shape (extension between the clamp points "
          f"{tr_rows[0]['extension']:.9f}), the clamps turn ∓13.5 turns over t = 300 and the run ends at rest "
          f"(kinetic / total energy {max(r['kinetic'] for r in tr_rows):.1e} or less). Its ΔLk is exact: the "
          f"geometric twist is the parallel-transport holonomy of the motion.")
    if ea is not None:
        print("- PyElastica turns its clamps the other way (ΔLk = -27: the mirror-image helix, the same profile r(s)); "
              "its Tw is the parallel-transport angle between consecutive element frames and Wr Fuller's writhe "
              "of its nodes about the start clamp's tangent (measured: their sum is -27 to 3e-6 at 100 elements).")
        print("- PyElastica resolves stretch and shear waves of the radius-0.35 rod (dt = 1e-3·dx, at ~0.6 of its "
              "stretch-wave limit); taichirod's adaptive step (inextensible: no stretch or shear waves) settles "
              "at dt ≈ 0.04 once the rod is twisted, at N = 129 to 513 alike.")
    print("- Both errors fall as O(h²) in taichirod (tests/test_helical.py; Richardson of the tension and the "
          "writhe match the analytic values to 6e-5 and 2e-4).")
    return 0


if __name__ == "__main__":
    sys.exit(main())
