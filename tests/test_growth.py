"""Prescribed growth (paper eqs. 10, 13, 18) and regridding (paper section 5)."""

import math

import numpy as np
import pytest

import taichirod as tr

from twist_reference import reference_twist


INTEGRATORS = ["rk4", "implicit"]


def grower(**over):
    raw = {"rod": {"topology": "open", "shape": "arc", "length": 2.0, "nodes": 17, "perturbation": 1e-2},
           "material": {"omega0": 2.0}, "drag": {"eta1": 1.0, "eta2": 1.0}, "growth": {"rate": 0.1},
           "run": {"t_end": 25.0, "output_interval": 0.5}}
    for dotted, v in over.items():
        sec, key = dotted.split("__")
        raw.setdefault(sec, {})[key] = v
    return tr.scene_from_dict(raw)


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_length_grows_exponentially_with_equal_edges_across_doublings(integrator):
    # L(t) = L0 e^{rt} to < 1e-6 relative and every edge = h(t) to < 1e-6, over
    # three doublings; each regrid takes an open rod from N to 2N − 1 nodes.
    sc = grower(run__integrator=integrator)
    sim = tr.Simulation(sc)
    counts = [sim.n]
    worst_len = worst_edge = 0.0
    for k in range(1, 51):
        sim.advance_to(0.5 * k)
        d = sim.diagnostics()
        worst_len = max(worst_len, abs(d["length"] / (2.0 * math.exp(0.1 * d["t"])) - 1.0))
        worst_edge = max(worst_edge, d["edge_error"])
        if sim.n != counts[-1]:
            counts.append(sim.n)
    assert worst_len < 1e-6, worst_len
    assert worst_edge < 1e-6, worst_edge
    assert counts == [17, 33, 65, 129], counts          # e^{2.5} ≈ 12.2: three doublings


def test_every_automatic_regrid_conserves_twist_exactly(monkeypatch):
    # The regrids that `step` triggers by itself (three doublings of an open rod
    # with ω0 ≠ 0 and a non-uniform twist): Tw just before and just after each
    # one agree to 1e-12 relative, and N → 2N − 1 each time.
    seen = []
    original = tr.Simulation.regrid

    def recording(self):
        n0, tw0 = self.n, self.diagnostics()["Tw"]
        original(self)
        seen.append((n0, self.n, tw0, self.diagnostics()["Tw"]))

    monkeypatch.setattr(tr.Simulation, "regrid", recording)
    sim = tr.Simulation(grower(twist__total=1.0, twist__modulation=0.5))
    sim.advance_to(22.0)
    assert [(a, b) for a, b, _, _ in seen] == [(17, 33), (33, 65), (65, 129)]
    for _, _, before, after in seen:
        assert abs(after - before) < 1e-12 * abs(before), (before, after)


def test_regrid_conserves_twist_exactly_and_keeps_energy_and_edges():
    # Across a regrid: total twist (trapezoid) conserved to 1e-12 relative; edges
    # exact (< 1e-12 relative); bending energy continuous (4-point midpoints:
    # < 5% change at N = 17 (measured 3.7%); first-order midpoints would double it);
    # the spin moment Σ h m conserved to 1e-12, spin energy within 2%.
    sc = grower(growth__rate=0.1)
    sim = tr.Simulation(sc)
    sim.advance_to(6.5)                                  # before the first doubling (t = ln2/r ≈ 6.93)
    n0 = sim.n
    before = sim.diagnostics()
    spin_moment = sim.h * np.sum(sim.snapshot()["spin"])
    spin_scale = sim.h * np.sum(np.abs(sim.snapshot()["spin"]))
    sim.regrid()
    after = sim.diagnostics()
    assert abs(sim.h * np.sum(sim.snapshot()["spin"]) - spin_moment) < 1e-12 * spin_scale
    assert sim.n == 2 * n0 - 1
    assert abs(after["Tw"] - before["Tw"]) < 1e-12 * abs(before["Tw"]), (before["Tw"], after["Tw"])
    assert after["edge_error"] < 1e-12, after["edge_error"]
    assert abs(after["length"] - before["length"]) < 1e-9 * before["length"]
    assert abs(after["bending"] / before["bending"] - 1.0) < 0.05, (before["bending"], after["bending"])
    assert abs(after["spin"] / before["spin"] - 1.0) < 0.02        # measured 0.9%


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_closed_ring_growing_keeps_twist_while_density_dilutes(integrator):
    # A perfect growing ring has no twist boundary and Wr = 0: Tw constant and
    # ω(t) = ω(0) e^{−rt}, both to < 1e-6 relative (across a regrid).
    sc = tr.scene_from_dict({"rod": {"nodes": 24, "perturbation": 0.0}, "twist": {"total": 1.0},
                             "growth": {"rate": 0.1},
                             "run": {"t_end": 8.0, "output_interval": 0.5, "integrator": integrator}})
    sim = tr.Simulation(sc)
    w0 = sim.snapshot()["omega"].copy()
    for k in range(1, 17):
        sim.advance_to(0.5 * k)
        d = sim.diagnostics()
        assert abs(d["Tw"] - 1.0) < 1e-6, d["Tw"]
        om = sim.snapshot()["omega"]
        assert np.max(np.abs(om / (w0[0] * math.exp(-0.1 * sim.t)) - 1.0)) < 1e-6
    assert sim.regrids == 1


def test_twist_deficit_of_a_growing_straight_rod_matches_wave_equation():
    # Straight open rod growing at r = 0.1 with ω(s,0) = ω0 = 2: stretching dilutes
    # ω in the middle below ω0 while the free ends stay at ω0 (paper Fig. 10).
    # Compare with an independent 1-D finite-difference solution (< 1e-3).
    sc = grower(rod__shape="line", rod__perturbation=0.0, rod__nodes=65)
    sim = tr.Simulation(sc)
    sim.advance_to(8.0)                                  # one regrid on the way
    om = sim.snapshot()["omega"]
    frac = np.linspace(0.0, 1.0, sim.n)
    ref_frac, ref = reference_twist(2.0, 2.0, 0.1, 1.0, sim.t)
    ref_at = np.interp(frac, ref_frac, ref)
    assert om[0] == 2.0 and om[-1] == 2.0
    assert om[sim.n // 2] < 2.0 * 0.9                    # a real deficit in the middle (measured 17%)
    assert np.max(np.abs(om - ref_at)) < 1e-3, np.max(np.abs(om - ref_at))
    assert sim.regrids == 1
