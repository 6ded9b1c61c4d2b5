"""The implicit (IMEX) integrator: the physical laws RK4 is held to, at steps
set by the physics rather than by h², and its accuracy against RK4 at RK4's
small step. Every tolerance is stated; the numbers measured are in the README
(section "Integrators").
"""

import math
from pathlib import Path

import numpy as np
import pytest

import taichirod as tr

SCENES = Path(__file__).resolve().parents[1] / "scenes"


def ring(integrator="implicit", **over):
    raw = {"rod": {"nodes": 64, "perturbation": 1e-2}, "twist": {"total": 2.0},
           "run": {"t_end": 30.0, "output_interval": 0.1, "integrator": integrator}}
    for dotted, v in over.items():
        sec, key = dotted.split("__")
        raw.setdefault(sec, {})[key] = v
    return tr.scene_from_dict(raw)


def out_of_plane(x):
    c = x - x.mean(axis=0)
    return np.linalg.svd(c, compute_uv=False)[-1] / math.sqrt(len(x))


def min_nonlocal_distance(x, skip):
    n = len(x)
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2)
    i, j = np.indices((n, n))
    sep = np.abs(i - j)
    sep = np.minimum(sep, n - sep)
    return d[sep > skip].min()


# --- constraints and topology ---------------------------------------------------------

def test_link_exact_and_edges_held_through_buckling_and_passage():
    # Tw = 2 > √3 (N = 64, no contact), adaptive steps: edges within 1e-12 of h at
    # every output; Lk = Tw + Wr constant to < 1e-6 until strands first come close
    # (measured ~1e-12: the geometric twist of each stage is exact); after the
    # passage Lk has jumped by exactly ±2 (to 1e-6).
    sim = tr.Simulation(ring())
    lk0 = sim.diagnostics()["Lk"]
    drift, wr_tracked, jump, tracking = 0.0, 0.0, None, True
    for k in range(1, 301):
        sim.advance_to(0.1 * k)
        d = sim.diagnostics()
        assert d["edge_error"] < 1e-12, (sim.t, d["edge_error"])
        dlk = d["Lk"] - lk0
        if tracking:
            if abs(dlk) > 0.5:
                tracking, jump = False, dlk
            elif min_nonlocal_distance(sim.snapshot()["x"], 3) < 0.2 * sim.h:
                tracking = False
            else:
                drift = max(drift, abs(dlk))
                wr_tracked = max(wr_tracked, abs(d["Wr"]))
        elif jump is None and abs(dlk) > 0.5:
            jump = dlk
    print(f"implicit: Lk drift {drift:.2e} (|Wr| up to {wr_tracked:.2f}), jump {jump}, {sim.nsteps} steps")
    assert wr_tracked > 0.5, wr_tracked
    assert drift < 1e-6, drift
    assert jump is not None and abs(abs(jump) - 2.0) < 1e-6, jump


def test_energy_never_rises_with_damping():
    # η1 = η2 = 1, no forcing, no contact: E never rises between outputs beyond
    # 1e-10·E0 (each step is held to a rise ≤ 1e-12·E by the step control).
    sim = tr.Simulation(ring(twist__modulation=0.3, run__t_end=10.0))
    prev = e0 = sim.diagnostics()["energy"]
    worst = -math.inf
    for k in range(1, 101):
        sim.advance_to(0.1 * k)
        e = sim.diagnostics()["energy"]
        worst = max(worst, (e - prev) / e0)
        assert e <= prev + 1e-10 * e0, (sim.t, e - prev)
        prev = e
    print(f"largest relative energy rise between outputs: {worst:.2e}")
    assert prev < 0.9 * e0


def test_energy_never_rises_with_contact():
    # The clover start (contact on, η = 5) to t = 1: the energy falls from 166 to
    # ~123 and never rises between outputs (0.05 apart) by more than 1e-6·E0.
    sc = tr.load_scene(SCENES / "clover.toml", {"run.t_end": 1.0})
    sim = tr.Simulation(sc)
    prev = e0 = sim.diagnostics()["energy"]
    worst = -math.inf
    for k in range(1, 21):
        sim.advance_to(0.05 * k)
        e = sim.diagnostics()["energy"]
        worst = max(worst, (e - prev) / e0)
        prev = e
    print(f"clover: largest relative energy rise between outputs: {worst:.2e}")
    assert worst <= 1e-6, worst
    assert prev < 0.8 * e0


# --- the step is set by the physics ---------------------------------------------------

def test_step_does_not_shrink_with_h():
    # The same ring at N = 64 and N = 256 (RK4's stable step shrinks 16x): the
    # adaptive implicit step count to t = 10 differs by less than 1.5x.
    counts = {}
    for n in (64, 256):
        sim = tr.Simulation(ring(rod__nodes=n, twist__total=1.0, run__t_end=10.0))
        sim.advance_to(10.0)
        counts[n] = sim.nsteps
    rk4_ratio = (256 / 64) ** 2
    print(f"steps to t = 10: {counts}; RK4 would need {rk4_ratio:.0f}x more at N = 256")
    assert counts[256] < 1.5 * counts[64], counts


def test_hand_set_step_is_used_and_output_times_are_exact():
    # run.dt = 0.02: every step is 0.02 (50 per unit time); with dt = "auto" the
    # steps never cross an output time: the rows' times are exactly k·interval.
    sim = tr.Simulation(ring(run__dt=0.02, twist__total=1.0))
    sim.advance_to(2.0)
    assert sim.nsteps == 100 and sim.dt == 0.02 and sim.t == 2.0
    auto = tr.Simulation(ring(twist__total=1.0))
    for k in range(1, 31):
        auto.advance_to(0.1 * k)
        assert auto.t == 0.1 * k, (auto.t, 0.1 * k)


def test_chunked_advance_equals_one_advance_bitwise():
    # The runner advances in chunks of attempts between its checks: the
    # trajectory does not depend on how the attempts are grouped.
    a = tr.Simulation(ring())
    a.advance_to(3.0)
    b = tr.Simulation(ring())
    while not b.reached(3.0):
        b.advance(3.0, 7)
    for key in ("x", "v", "omega", "spin"):
        assert np.array_equal(a.snapshot()[key], b.snapshot()[key]), key
    assert a.nsteps == b.nsteps


# --- accuracy -------------------------------------------------------------------------

def _observable(sc, t=2.0):
    sim = tr.Simulation(sc)
    sim.advance_to(t)
    return sim.diagnostics()["bending"]


def test_fixed_step_converges_at_second_order():
    # Bending energy at t = 2 of a perturbed, non-uniformly twisted ring at fixed
    # dt = 0.02, 0.01, 0.005: observed order log2(|O(dt) − O(dt/2)| / |O(dt/2) − O(dt/4)|)
    # between 1.8 and 2.6 (ARS(2,2,2) is second order).
    base = dict(rod__nodes=32, rod__perturbation=0.05, rod__perturbation_shape="mode", twist__total=1.2,
                twist__modulation=0.5, run__output_interval=0.5, run__t_end=2.0)
    vals = [_observable(ring(run__dt=dt, **base)) for dt in (0.02, 0.01, 0.005)]
    order = math.log2(abs(vals[0] - vals[1]) / abs(vals[1] - vals[2]))
    print(f"bending at t = 2: {vals}, order {order:.2f}")
    assert 1.8 <= order <= 2.6, (vals, order)


def test_rtol_controls_the_error():
    # The same observable with adaptive steps: the error against the fine
    # fixed-step reference falls as run.rtol falls (0.1 → 0.03 → 0.01), and is
    # below 1e-3 relative at the default 0.03.
    base = dict(rod__nodes=32, rod__perturbation=0.05, rod__perturbation_shape="mode", twist__total=1.2,
                twist__modulation=0.5, run__output_interval=0.5, run__t_end=2.0)
    ref = _observable(ring(run__dt=0.00125, **base))
    errs = [abs(_observable(ring(run__rtol=r, **base)) - ref) / ref for r in (0.1, 0.03, 0.01)]
    print(f"relative errors at rtol 0.1, 0.03, 0.01: {errs}")
    assert errs[0] > errs[1] > errs[2], errs
    assert errs[1] < 1e-3, errs


def _zajac_rate(n, integrator, t_end=40, t_fit=10):
    sc = tr.scene_from_dict({"rod": {"nodes": n, "perturbation": 1e-6, "perturbation_shape": "mode",
                                     "perturbation_mode": 2}, "twist": {"total": 1.8},
                             "run": {"t_end": t_end, "output_interval": 1.0, "integrator": integrator}})
    sim = tr.Simulation(sc)
    ts, amps = [], []
    for k in range(1, t_end + 1):
        sim.advance_to(float(k))
        ts.append(sim.t)
        amps.append(out_of_plane(sim.snapshot()["x"]))
    ts, amps = np.array(ts), np.array(amps)
    sel = ts >= t_fit
    return np.polyfit(ts[sel], np.log(amps[sel]), 1)[0], sim.nsteps


@pytest.mark.parametrize("n", [64, pytest.param(256, marks=pytest.mark.slow)])
def test_zajac_growth_rate_matches_rk4(n):
    # Γ = 1, Tw = 1.80 (just above √3), mode-2 start of 1e-6: the growth rate
    # from the implicit integrator's adaptive steps within 2% of RK4's at its
    # stable step (measured: 7e-5 relative at N = 64).
    rate_rk4, steps_rk4 = _zajac_rate(n, "rk4")
    rate_imp, steps_imp = _zajac_rate(n, "implicit")
    print(f"N = {n}: rate RK4 {rate_rk4:.6f} ({steps_rk4} steps), implicit {rate_imp:.6f} ({steps_imp} steps)")
    assert rate_rk4 > 0
    assert abs(rate_imp / rate_rk4 - 1.0) < 0.02


def _elastic(d):
    return d["bending"] + d["twist"] + d["contact_energy"]


def test_clover_start_matches_rk4():
    # The clover start to t = 0.5 (writhing, contact engaging): elastic energy,
    # Wr and Lk of the two integrators within 0.5%, 0.5% and 1e-8.
    res = {}
    for integrator in ("rk4", "implicit"):
        sc = tr.load_scene(SCENES / "clover.toml", {"run.t_end": 0.5, "run.integrator": integrator})
        sim = tr.Simulation(sc)
        sim.advance_to(0.5)
        res[integrator] = sim.diagnostics()
    a, b = res["rk4"], res["implicit"]
    print(f"E_el {_elastic(a):.5f} vs {_elastic(b):.5f}, Wr {a['Wr']:.5f} vs {b['Wr']:.5f}, "
          f"steps {a['steps']} vs {b['steps']}")
    assert abs(_elastic(b) / _elastic(a) - 1.0) < 5e-3
    assert abs(b["Wr"] / a["Wr"] - 1.0) < 5e-3
    assert abs(b["Lk"] - a["Lk"]) < 1e-8


@pytest.mark.slow
@pytest.mark.parametrize("name", ["clover", "plectoneme", "three_lobes"])
def test_equilibrium_energies_match_rk4(name):
    # The three equilibria at rest: final elastic energy within 0.5% of RK4's,
    # the same shape class, Lk to 1e-8.
    from taichirod.shapes import classify

    res = {}
    for integrator in ("rk4", "implicit"):
        sc = tr.load_scene(SCENES / f"{name}.toml", {"run.integrator": integrator})
        sim = tr.Simulation(sc)
        sim.advance_to(sc.run.t_end)
        res[integrator] = (sim.diagnostics(), classify(sim.snapshot()["x"]))
    (a, sa), (b, sb) = res["rk4"], res["implicit"]
    print(f"{name}: E_el {_elastic(a):.4f} vs {_elastic(b):.4f}, steps {a['steps']} vs {b['steps']}")
    assert abs(_elastic(b) / _elastic(a) - 1.0) < 5e-3
    assert (sa.kind, sa.lobes) == (sb.kind, sb.lobes)
    assert abs(b["Lk"] - a["Lk"]) < 1e-8
