"""Held, loaded and turned ends ([ends]) with the RK4 integrator (inertial
model; RK4 has no overdamped model): a pinned rod pulled at its free end, the
cantilever against the beam value and against the implicit integrator, a
clamped rod turned at one or both ends (Lk − Lk(0) = the turns imposed), end
moments, and the rules. The same physics as tests/test_ends.py, whose
implicit results these are compared with."""

import math

import numpy as np
import pytest

import taichirod as tr
from taichirod.errors import SceneError


def _open(nodes, length=1.0, integrator="rk4", **sections):
    d = {"rod": {"topology": "open", "nodes": nodes, "length": length, "perturbation": 1e-3},
         "run": {"integrator": integrator}}
    for k, v in sections.items():
        d.setdefault(k, {}).update(v)
    return tr.scene_from_dict(d)


def test_rk4_pinned_rod_pulled_at_its_free_end_aligns_and_reacts():
    # Pinned at s = 0 (free to turn), a force F in a general direction at the
    # free end, damped (η1 = 2): the rod comes to rest along F, the pin does not
    # move, and its reaction is −F within 1e-6·|F| (measured 1.4e-7 at N = 17, t = 16).
    force = np.array([0.3, -0.2, 0.5])
    sc = _open(17, drag={"eta1": 2.0}, ends={"start": "pinned", "end_force": force.tolist()},
               run={"t_end": 16.0, "output_interval": 1.0})
    sim = tr.Simulation(sc)
    x0 = sim.snapshot()["x"][0].copy()
    sim.advance_to(16.0)
    d = sim.diagnostics()
    x = sim.snapshot()["x"]
    reaction = np.array([d[f"end_force_{c}0"] for c in "xyz"])
    axis = (x[-1] - x[0]) / np.linalg.norm(x[-1] - x[0])
    print(f"rk4 pinned: reaction error {np.max(np.abs(reaction + force)) / np.linalg.norm(force):.2e}·|F|, "
          f"axis error {np.linalg.norm(axis - force / np.linalg.norm(force)):.2e}")
    assert np.array_equal(x[0], x0)                           # the held node does not move at all
    assert np.max(np.abs(reaction + force)) < 1e-6 * np.linalg.norm(force)
    assert np.linalg.norm(axis - force / np.linalg.norm(force)) < 1e-6
    assert [d[f"end_force_{c}1"] for c in "xyz"] == force.tolist()
    assert d["extension"] == pytest.approx(1.0, rel=1e-9)
    assert d["edge_error"] < 1e-12


def test_rk4_cantilever_matches_the_beam_and_the_implicit_integrator():
    # Clamped at s = 0, a small transverse tip load F (FL²/A = 0.01), damped
    # near critically (η1 = 7) and at rest by t = 8: the clamp's two nodes do not
    # move, its reaction is −F (1e-8), the tip deflection is FL³/(3A) within 1e-3
    # at N = 33 (measured 0.9997366, the implicit test's value), and the rod's
    # shape is the implicit integrator's (overdamped, as in tests/test_ends.py)
    # within 1e-6 of the deflection (measured 3e-12).
    f = 0.01
    sc = _open(33, drag={"eta1": 7.0}, ends={"start": "clamped", "end_force": [0.0, f, 0.0]},
               rod={"perturbation": 0.0}, run={"t_end": 8.0, "output_interval": 0.5})
    sim = tr.Simulation(sc)
    held = sim.snapshot()["x"][:2].copy()
    sim.advance_to(8.0)
    d = sim.diagnostics()
    x = sim.snapshot()["x"]
    tip = (x[-1, 1] - x[0, 1]) / (f / 3.0)
    reaction = np.array([d[f"end_force_{c}0"] for c in "xyz"])
    assert np.array_equal(x[:2], held)
    assert np.max(np.abs(reaction + np.array([0.0, f, 0.0]))) < 1e-8
    assert [d[f"end_force_{c}1"] for c in "xyz"] == [0.0, f, 0.0]
    assert abs(tip - 1.0) < 1e-3
    imp = _open(33, integrator="implicit", model={"dynamics": "overdamped"},
                ends={"start": "clamped", "end_force": [0.0, f, 0.0]}, rod={"perturbation": 0.0},
                run={"t_end": 5.0, "output_interval": 0.5, "dt": 0.003})
    isim = tr.Simulation(imp)
    isim.advance_to(5.0)
    xi = isim.snapshot()["x"]
    tip_i = (xi[-1, 1] - xi[0, 1]) / (f / 3.0)
    diff = np.max(np.abs(x - xi)) / (f / 3.0)
    print(f"rk4 cantilever: tip / (FL³/3A) {tip:.9f} (implicit {tip_i:.9f}), shape difference {diff:.1e}, "
          f"reaction error {np.max(np.abs(reaction + np.array([0.0, f, 0.0]))):.1e}")
    assert abs(tip - tip_i) < 1e-6
    assert diff < 1e-6


def _turned(ends, n=41, length=10.0, t_end=30.0):
    sc = _open(n, length=length, drag={"eta1": 5.0, "eta2": 0.6},
               ends={"start": "clamped", "end": "clamped", **ends}, run={"t_end": t_end, "output_interval": 1.0})
    return tr.Simulation(sc)


def test_rk4_twisting_a_held_rod_below_the_threshold():
    # Clamped at both ends (slack 1e-5 from the 1e-3 perturbation), the end
    # turned 0.5 turns over t = 2, then held (as the implicit test): Lk − Lk(0)
    # is the turns imposed at every output within 1e-10 (measured 3.4e-15: each
    # step uses the clamp's mean spin, a constant RK4 integrates exactly, and
    # the geometric twist rate's error is O(dt⁴) on a nearly straight rod), and
    # at t = 30 Tw = n within 1e-4 (measured 0.4999938), ω uniform = 2πn/L
    # within 0.2% (the twist waves ringing down; measured 0.15%, spread 6.3e-4),
    # and the end moment C(ω − ω0) is 2πn/L within 1e-3 (measured 3.6e-6).
    sim = _turned({"end_turns": 0.5, "end_turn_time": 2.0})
    lk0 = sim.diagnostics()["Lk"]
    assert abs(lk0) < 1e-12
    worst = 0.0
    for t in np.arange(1, 31) * 1.0:
        sim.advance_to(t)
        d = sim.diagnostics()
        worst = max(worst, abs(d["Lk"] - lk0 - 0.5 * min(t / 2.0, 1.0)))
        assert d["edge_error"] < 1e-12
    w = 2.0 * math.pi * 0.5 / 10.0
    om = sim.snapshot()["omega"][1:-1]           # the end vertices lie beyond the clamp points
    print(f"rk4 turned: Lk error {worst:.1e}, Tw {d['Tw']:.8f}, Wr {d['Wr']:.2e}, "
          f"ω spread {om.max() - om.min():.2e}, max |ω/ω_n − 1| {np.max(np.abs(om - w)) / w:.2e}")
    assert worst < 1e-10
    assert abs(d["Tw"] - 0.5) < 1e-4
    assert np.max(np.abs(om - w)) < 2e-3 * w
    assert d["end_moment1"] == pytest.approx(w, rel=1e-3)


def test_rk4_turns_are_exact_when_the_turning_stops_inside_a_step():
    # Both clamps turned: the end 0.5 turns over t = 1.99 (the stop falls inside
    # a step, whose mean spin is then the fraction turned in it) and the start at
    # a rate of −0.1 turns per time unit (ΔLk = +0.1 t: a start turned about its
    # tangent along s takes twist out): Lk − Lk(0) is 0.5 min(t/1.99, 1) + 0.1 t
    # within 1e-10 (measured 3e-15).
    sim = _turned({"end_turns": 0.5, "end_turn_time": 1.99, "start_turn_rate": -0.1}, t_end=4.0)
    dt = sim.dt
    assert abs(1.99 / dt - round(1.99 / dt)) > 0.1         # the stop is inside a step
    lk0 = sim.diagnostics()["Lk"]
    for t in (1.0, 2.0, 3.0, 4.0):
        sim.advance_to(t)
        d = sim.diagnostics()
        assert abs(d["Lk"] - lk0 - 0.5 * min(t / 1.99, 1.0) - 0.1 * t) < 1e-10


def test_rk4_end_moments_hold_the_twist():
    # A free–free rod with twisting moments M at both ends (ω = ω0 + M/C
    # there): at rest the twist is uniform, ω = ω0 + M (below Greenhill's
    # moment, no buckling), within 1e-6, and end_moment0/1 = M.
    m = 0.5
    sc = _open(17, drag={"eta1": 2.0, "eta2": 6.0}, material={"omega0": 0.2},
               ends={"start_moment": m, "end_moment": m}, run={"t_end": 12.0, "output_interval": 1.0})
    sim = tr.Simulation(sc)
    sim.advance_to(12.0)
    d = sim.diagnostics()
    om = sim.snapshot()["omega"]
    print(f"rk4 moments: max |ω − ω0 − M| {np.max(np.abs(om - 0.2 - m)):.1e}")
    assert np.max(np.abs(om - 0.2 - m)) < 1e-6
    assert d["end_moment0"] == pytest.approx(m, rel=1e-12) and d["end_moment1"] == pytest.approx(m, rel=1e-12)


def test_rk4_ends_rules():
    base = {"rod": {"topology": "open", "nodes": 16}, "run": {"integrator": "rk4"}}

    def make(**sec):
        raw = {k: dict(v) for k, v in base.items()}
        for k, v in sec.items():
            raw.setdefault(k, {}).update(v)
        return tr.scene_from_dict(raw)

    def err(**sec):
        with pytest.raises(SceneError) as e:
            make(**sec)
        return str(e.value)

    assert make(ends={"start": "clamped", "end_force": [0.0, 1.0, 0.0]}).run.integrator == "rk4"
    msg = err(growth={"rate": 0.1}, ends={"start": "clamped"})
    assert "ends.start" in msg and "growth.rate" in msg
    assert "ends.start" in err(rod={"topology": "closed"}, ends={"start": "clamped"})
    assert "ends.start_force" in err(ends={"start": "pinned", "start_force": [1.0, 0.0, 0.0]})
    assert "ends.end_turn_time" in err(ends={"end": "clamped", "end_turns": 2.0})
    assert "run.integrator" in err(model={"dynamics": "overdamped"}, ends={"start": "clamped"})


def test_rk4_ends_parallel_path_and_ensemble_equal_the_serial_path():
    # With held, loaded and turned ends, the parallel (rod, node) kernels give
    # the serial path's state to round-off (the same arithmetic in other loop
    # nests; measured bit for bit on the CPU) and an ensemble (one thread per
    # rod) gives it bit for bit.
    sc = _open(17, length=3.0, drag={"eta1": 1.0}, rod={"perturbation": 1e-2},
               ends={"start": "clamped", "start_turn_rate": 0.3, "end_force": [0.5, 0.2, 0.0], "end_turns": -0.2,
                     "end_turn_time": 0.37}, run={"t_end": 1.0, "output_interval": 0.5})
    a, b = tr.Simulation(sc), tr.Simulation(sc)
    b._parallel = lambda: True
    e = tr.Ensemble([sc, sc])
    for s in (a, b, e):
        s.step(100)
    for k in ("x", "v", "omega", "spin"):
        ref = getattr(a, k).to_numpy()[0]
        assert np.max(np.abs(getattr(b, k).to_numpy()[0] - ref)) <= 1e-12 * (1.0 + np.max(np.abs(ref)))
        assert np.array_equal(getattr(e, k).to_numpy()[1], ref)
