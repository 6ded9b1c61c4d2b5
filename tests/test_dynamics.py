"""Physical laws of the closed- and open-rod dynamics (no contact, no growth).

Each test states its tolerance; the numbers measured are in the README.
"""

import math

import numpy as np
import pytest

import taichirod as tr


def ring(**over):
    """A closed ring; RK4 (the paper's scheme, the reference: tests/test_implicit.py checks the
    implicit integrator against the same laws)."""
    raw = {"rod": {"nodes": 32, "perturbation": 1e-3}, "twist": {"total": 1.0},
           "run": {"t_end": 10.0, "integrator": "rk4"}}
    for dotted, v in over.items():
        sec, key = dotted.split("__")
        raw.setdefault(sec, {})[key] = v
    return tr.scene_from_dict(raw)


def out_of_plane(x):
    """RMS distance of the nodes from their best-fit plane."""
    c = x - x.mean(axis=0)
    return np.linalg.svd(c, compute_uv=False)[-1] / math.sqrt(len(x))


def min_nonlocal_distance(x, skip):
    """Smallest distance between nodes more than `skip` apart along the ring."""
    n = len(x)
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2)
    i, j = np.indices((n, n))
    sep = np.abs(i - j)
    sep = np.minimum(sep, n - sep)
    return d[sep > skip].min()


# --- energy ---------------------------------------------------------------

def _undamped_energy_error(dt, t_end=2.0):
    sc = ring(drag__eta1=0.0, drag__eta2=0.0, rod__perturbation=0.05, rod__perturbation_shape="mode",
              twist__total=1.2, twist__modulation=0.5, run__dt=dt, run__output_interval=0.25)
    sim = tr.Simulation(sc)
    e0 = sim.diagnostics()["energy"]
    err = 0.0
    moved = 0.0
    for k in range(1, int(round(t_end / 0.25)) + 1):
        sim.advance_to(0.25 * k)
        d = sim.diagnostics()
        err = max(err, abs(d["energy"] - e0))
        moved = max(moved, d["kinetic"] + d["spin"])
    return err / e0, moved / e0


def test_energy_conserved_without_damping_rk4_order():
    # η1 = η2 = 0: E = kinetic + spin + bending + twist is conserved; RK4 error ∝ dt⁴
    # so halving dt must cut the error by ≥ 10× (ideal 16×).
    e1, moved = _undamped_energy_error(0.01)
    e2, _ = _undamped_energy_error(0.005)
    assert moved > 1e-3, "the test configuration must actually exchange energy"
    assert e1 < 1e-4, e1
    assert e1 / e2 >= 10.0, (e1, e2)


def test_energy_never_rises_with_damping():
    # η1 = η2 = 1 and no forcing: dE/dt = −η1∫|v|² − η2∫m² ≤ 0; allow round-off 1e-12·E0
    sc = ring(twist__total=2.0, twist__modulation=0.3, rod__perturbation=1e-2, run__output_interval=0.1)
    sim = tr.Simulation(sc)
    prev = sim.diagnostics()["energy"]
    e0 = prev
    for k in range(1, 101):
        sim.advance_to(0.1 * k)
        e = sim.diagnostics()["energy"]
        assert e <= prev + 1e-12 * e0, (sim.t, e - prev)
        prev = e
    assert prev < 0.99 * e0


# --- constraints and topology ---------------------------------------------

def test_edge_lengths_held_and_link_conserved_through_buckling():
    # A buckling ring (Tw = 2 > √3, N = 64): ≥ 10⁴ steps, edges within 1e-6
    # relative at every output. Lk = Tw + Wr constant (< 1e-6) until strands
    # first come close; after the passage (no contact) Lk has jumped by exactly
    # ±2 (to 1e-6).
    sc = ring(rod__nodes=64, twist__total=2.0, rod__perturbation=1e-2, run__output_interval=0.1,
              run__t_end=30.0)
    sim = tr.Simulation(sc)
    lk0 = sim.diagnostics()["Lk"]
    lk_drift = 0.0
    wr_tracked = 0.0
    tracking = True
    jump = None
    for k in range(1, 301):
        sim.advance_to(0.1 * k)
        d = sim.diagnostics()
        assert d["edge_error"] < 1e-6, (sim.t, d["edge_error"])
        dlk = d["Lk"] - lk0
        if tracking:
            if abs(dlk) > 0.5:              # passed between two outputs
                tracking, jump = False, dlk
            elif min_nonlocal_distance(sim.snapshot()["x"], 3) < 0.2 * sim.h:
                tracking = False            # near-crossing: strands may pass from here on
            else:
                lk_drift = max(lk_drift, abs(dlk))
                wr_tracked = max(wr_tracked, abs(d["Wr"]))
        elif jump is None and abs(dlk) > 0.5:
            jump = dlk
    assert sim.nsteps >= 10_000, sim.nsteps
    assert wr_tracked > 0.5, wr_tracked      # Lk was tracked well into the buckling (twist → writhe)
    assert lk_drift < 1e-6, lk_drift
    assert jump is not None, "the ring should pass through itself without contact"
    assert abs(abs(jump) - 2.0) < 1e-6, jump


# --- torsional waves --------------------------------------------------------

def test_torsional_pulse_travels_at_unit_speed():
    # Straight open rod, η2 = 0: ṁ = ω_s, ω̇ = m_s, so ω = f(s − t), m = −f(s − t)
    # moves right at speed 1 (nondimensional); measured speed within 2%.
    L, n = 10.0, 201
    sc = tr.scene_from_dict({"rod": {"topology": "open", "shape": "line", "length": L, "nodes": n,
                                     "perturbation": 0.0},
                             "drag": {"eta1": 1.0, "eta2": 0.0}, "run": {"dt": 1.5e-3, "output_interval": 0.5}})
    sim = tr.Simulation(sc)
    h = sc.h
    s = h * np.arange(n)
    se = s[:-1] + 0.5 * h                       # spin lives on edge midpoints
    f = lambda z: 0.5 * np.exp(-0.5 * ((z - 3.0) / 0.3) ** 2)  # noqa: E731
    omega = f(s)
    omega[0] = omega[-1] = 0.0
    spin = np.zeros(n)
    spin[:-1] = -f(se)
    snap = sim.snapshot()
    sim.set_state(snap["x"], v=np.zeros((n, 3)), omega=omega, spin=spin)

    def centre():
        w = sim.snapshot()["omega"] ** 2
        return float(np.sum(w * s) / np.sum(w))

    c0 = centre()
    sim.advance_to(4.0)
    speed = (centre() - c0) / sim.t
    assert abs(speed - 1.0) < 0.02, speed


# --- Zajac instability (paper section 6) -------------------------------------

def _growth(tw, t_end, n=32):
    sc = ring(twist__total=tw, rod__nodes=n, rod__perturbation=1e-3, run__output_interval=1.0, run__t_end=t_end)
    sim = tr.Simulation(sc)
    ts, amps = [0.0], [out_of_plane(sim.snapshot()["x"])]
    for k in range(1, int(t_end) + 1):
        sim.advance_to(float(k))
        ts.append(sim.t)
        amps.append(out_of_plane(sim.snapshot()["x"]))
    return np.array(ts), np.array(amps)


def test_zajac_stable_ring_returns_to_circle_and_unstable_buckles():
    # Γ = 1: the twisted ring is unstable above Tw_c = √3 ≈ 1.732 turns. From the
    # same seeded perturbation, Tw = 1.5 decays and Tw = 2.0 grows ≥ 10×.
    t, a_stable = _growth(1.5, 30)
    assert a_stable[-1] < 0.5 * a_stable[0], a_stable[[0, -1]]
    t, a_unstable = _growth(2.0, 30)
    assert a_unstable.max() >= 10.0 * a_unstable[0], a_unstable.max() / a_unstable[0]


def test_zajac_threshold_bracketed_by_growth_rate():
    # Near Tw_c the growth rate → 0: measure the slope of log(amplitude) over
    # t ∈ [10, 40]; it must be negative at 1.65 and positive at 1.80.
    rates = {}
    for tw in (1.65, 1.80):
        t, a = _growth(tw, 40)
        sel = t >= 10
        rates[tw] = np.polyfit(t[sel], np.log(a[sel]), 1)[0]
    assert rates[1.65] < 0.0 < rates[1.80], rates


# --- convergence in h ---------------------------------------------------------

def test_convergence_second_order_in_h():
    # A smooth observable (bending energy at t = 1 of a perturbed, non-uniformly
    # twisted ring) at N, 2N, 4N: observed order log2(|O_N − O_2N|/|O_2N − O_4N|) ≥ 1.8.
    vals = []
    for n in (16, 32, 64):
        sc = ring(rod__nodes=n, rod__perturbation=0.05, rod__perturbation_shape="mode", twist__total=1.2,
                  twist__modulation=0.5, run__output_interval=0.5, run__dt_safety=0.1)
        sim = tr.Simulation(sc)
        sim.advance_to(1.0)
        vals.append(sim.diagnostics()["bending"])
    order = math.log2(abs(vals[0] - vals[1]) / abs(vals[1] - vals[2]))
    assert order >= 1.8, (vals, order)


# --- several simulations side by side ---------------------------------------

def test_simulations_side_by_side_are_independent():
    # Interleaved stepping of two simulations gives bit-identical states to
    # running each alone (no shared state between objects).
    a1, b1 = tr.Simulation(ring(twist__total=1.5)), tr.Simulation(ring(twist__total=2.0))
    for _ in range(5):
        a1.step(20)
        b1.step(20)
    a2 = tr.Simulation(ring(twist__total=1.5))
    a2.step(100)
    b2 = tr.Simulation(ring(twist__total=2.0))
    b2.step(100)
    assert np.array_equal(a1.snapshot()["x"], a2.snapshot()["x"])
    assert np.array_equal(b1.snapshot()["x"], b2.snapshot()["x"])
    assert not np.array_equal(a1.snapshot()["x"], b1.snapshot()["x"])


@pytest.mark.parametrize("topology", ["closed", "open"])
def test_deterministic(topology):
    raw = {"rod": {"topology": topology, "nodes": 24, "perturbation": 0.01, "seed": 7},
           "material": {"omega0": 1.0}, "twist": {"total": 1.0}}
    x = [tr.Simulation(tr.scene_from_dict(raw)) for _ in range(2)]
    for s in x:
        s.step(300)
    assert np.array_equal(x[0].snapshot()["x"], x[1].snapshot()["x"])


@pytest.mark.parametrize("name", ["zajac_stable", "zajac_unstable"])
def test_shipped_zajac_scenes(name):
    # The bundled scenes themselves (N = 64, Γ = 1): Tw = 1.5 decays back to the
    # circle (out-of-plane amplitude < 1e-3 of its start by t = 30; measured
    # 5e-8), Tw = 2.0 grows ≥ 10× (measured 44×) before it passes through itself.
    from pathlib import Path

    sc = tr.load_scene(Path(__file__).resolve().parents[1] / "scenes" / f"{name}.toml")
    sim = tr.Simulation(sc)
    a0 = out_of_plane(sim.snapshot()["x"])
    amps = []
    for k in range(1, 31):
        sim.advance_to(float(k))
        amps.append(out_of_plane(sim.snapshot()["x"]))
    if name == "zajac_stable":
        assert amps[-1] < 1e-3 * a0, amps[-1] / a0
    else:
        assert max(amps) >= 10.0 * a0, max(amps) / a0
