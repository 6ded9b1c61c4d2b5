"""Paper section 7, Figs. 8–10: a growing, intrinsically twisted open filament
(B. subtilis) straightens, builds a twist deficit in its middle, writhes into a
helix-like shape and forms two plectonemic side branches with self-contact.

The shipped scene is scenes/bsubtilis.toml (r = 4 ln2/70: four doublings in
70 time units; scenes/bsubtilis_r001.toml has the paper's literal r = 0.01,
which does not buckle within 70 time units). The default test runs its first
20 time units (one regrid, ~6 s); the slow one runs all 70 (~50 s, 2 cores).

Both drive `Simulation` directly, frame by frame at the scene's output
interval, and read the same diagnostics the runner writes; a short runner
test covers the `taichirod run` path (its blow-up check with growth).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import taichirod as tr

from twist_reference import reference_twist

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "bsubtilis.toml"
SCENE_R001 = SCENE.with_name("bsubtilis_r001.toml")


def _run(overrides: dict | None = None, keep=()):
    """Run the scene; every output time gives a diagnostics row plus ω at the
    middle and the ends; full snapshots are kept at the times in `keep`."""
    sc = tr.load_scene(SCENE, overrides or {})
    sim = tr.Simulation(sc)
    n_out = int(round(sc.run.t_end / sc.run.output_interval))
    rows, snaps = [], {}
    for k in range(n_out + 1):
        sim.advance_to(k * sc.run.output_interval)
        snap = sim.snapshot()
        d = sim.diagnostics(snap)
        om = snap["omega"]
        d["omega_mid"] = float(om[len(om) // 2])
        d["omega_end0"], d["omega_end1"] = float(om[0]), float(om[-1])
        d["nodes"] = sim.n
        rows.append(d)
        for tk in keep:
            if abs(snap["t"] - tk) < 1e-9:
                snaps[tk] = snap
    cols = {c: np.array([r[c] for r in rows]) for c in rows[0]}
    return sc, sim, cols, snaps


def _exact_growth_checks(sc, d):
    """Length = L0 e^{rt} and every edge = h0 e^{rt}/2^k, both to 1e-6 relative."""
    length_err = np.max(np.abs(d["length"] / (sc.rod.length * np.exp(sc.growth.rate * d["t"])) - 1.0))
    assert length_err < 1e-6, length_err                       # measured ~1e-13
    assert np.max(d["edge_error"]) < 1e-6, np.max(d["edge_error"])   # measured ~1e-14


def _branch_contacts(sc, snap):
    """Antiparallel self-contacts (a plectoneme's two strands run opposite ways):
    node pairs within the contact cutoff, further apart along the rod than the
    exclusion, with tangents at more than 120°. A plectoneme whose tip is at s_c
    touches itself at pairs (s_c − u, s_c + u), so (s_i + s_j)/2 is its tip.
    Returns the tips as fractions of L."""
    x = snap["x"]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(x, axis=0), axis=1))])
    a = sc.contact_radius
    dist = np.linalg.norm(x[:, None] - x[None], axis=2)
    i, j = np.nonzero((dist < sc.contact.cutoff * 2 * a) & (s[None] - s[:, None] > sc.contact.exclusion * 2 * a))
    tan = np.gradient(x, axis=0)
    tan /= np.linalg.norm(tan, axis=1)[:, None]
    anti = np.einsum("ij,ij->i", tan[i], tan[j]) < -0.5
    return 0.5 * (s[i] + s[j])[anti] / s[-1]


def test_shipped_scenes_are_the_papers_parameters():
    # Γ = 1, η1 = η2 = 20, ω0 = 8, L0 = π/2, slightly bent, ω(s,0) = ω0, contact on;
    # the two readings differ only in r (and the name).
    for path, rate in ((SCENE, 4 * math.log(2) / 70), (SCENE_R001, 0.01)):
        sc = tr.load_scene(path)
        assert sc.material.gamma == 1.0 and sc.material.omega0 == 8.0
        assert sc.drag.eta1 == 20.0 and sc.drag.eta2 == 20.0
        assert sc.rod.topology == "open" and sc.rod.shape == "arc" and sc.rod.length == pytest.approx(math.pi / 2)
        assert sc.twist.total is None and sc.contact.enabled and sc.growth.regrid
        assert sc.growth.rate == pytest.approx(rate, rel=2e-3)
        assert sc.run.t_end == 70.0
        assert 2.0 <= sc.contact_radius / sc.h <= 3.0          # the paper's "2–3 discretization lengths"
    a = tr.load_scene(SCENE).as_dict()
    b = tr.load_scene(SCENE_R001).as_dict()
    for d in (a, b):
        d.pop("name")
        d["growth"].pop("rate")
    assert a == b


def test_bsubtilis_first_20_time_units_straighten_and_build_a_twist_deficit():
    # The first 20 time units (one doubling at t = ln2/r ≈ 17.5, N 33 → 65):
    # * the bent filament straightens in the viscous medium: bending energy falls
    #   by > 1e6 by t = 10 (measured 1e-20 of its start) and stays there, |Wr| < 1e-6;
    # * the free ends keep ω = ω0 exactly while stretching dilutes ω in the middle:
    #   ω_mid decreases monotonically, to < 0.7 ω0 at t = 20 (measured 4.87 = 0.61 ω0),
    #   and ω(s, 20) agrees with an independent 1-D twist solution to 0.01
    #   (measured 2.8e-3; the reference itself is converged to 2e-4);
    # * twist enters through the ends: Tw rises from ω0 L0/2π = 2 turns;
    # * length = L0 e^{rt} and edges equal to 1e-6; no contact, min_distance > 0.8·2a.
    sc, sim, d, snaps = _run({"run.t_end": 20.0, "run.output_interval": 0.5}, keep=(20.0,))
    om0 = sc.material.omega0
    a = sc.contact_radius

    _exact_growth_checks(sc, d)
    assert d["nodes"][0] == 33 and d["nodes"][-1] == 65 and sim.regrids == 1
    assert np.all(d["omega_end0"] == om0) and np.all(d["omega_end1"] == om0)
    assert np.all(np.diff(d["omega_mid"]) < 0), d["omega_mid"]
    assert d["omega_mid"][-1] < 0.7 * om0, d["omega_mid"][-1]
    late = d["t"] >= 10.0
    assert np.all(d["bending"][late] < 1e-6 * d["bending"][0]), d["bending"][late].max()
    assert np.all(np.abs(d["Wr"][d["t"] >= 5.0]) < 1e-6), np.abs(d["Wr"][d["t"] >= 5.0]).max()
    assert d["Tw"][0] == pytest.approx(om0 * sc.rod.length / (2 * math.pi), rel=1e-12)
    assert np.all(np.diff(d["Tw"]) > 0) and d["Tw"][-1] > 1.4 * d["Tw"][0]       # measured 3.19 / 2
    assert np.all(d["contact_energy"] == 0.0)
    assert np.min(d["min_distance"]) > 0.8 * 2 * a

    om = snaps[20.0]["omega"]
    frac = np.linspace(0.0, 1.0, len(om))
    ref_frac, ref = reference_twist(sc.rod.length, om0, sc.growth.rate, sc.drag.eta2, 20.0, m_nodes=201, dt=1e-3)
    err = np.max(np.abs(om - np.interp(frac, ref_frac, ref)))
    assert err < 1e-2, err
    assert np.argmin(om) in (len(om) // 2 - 1, len(om) // 2, len(om) // 2 + 1)   # the deficit is central


def test_bsubtilis_scene_runs_through_the_runner(tmp_path):
    # `taichirod run scenes/bsubtilis.toml` path: the energy rises 50× above its
    # minimum by t = 5 (the growing twist deficit), which the runner's blow-up
    # check must accept for a growing rod; the CSV rows follow L0 e^{rt}.
    from taichirod.output import read_diagnostics
    from taichirod.runner import run_scene

    sc = tr.load_scene(SCENE, {"run.t_end": 5.0})
    res = run_scene(sc, tmp_path / "out", progress=False)
    assert res.frames == 21
    d = read_diagnostics(tmp_path / "out" / "diagnostics.csv")
    assert d["energy"][-1] > 30 * d["energy"].min()
    _exact_growth_checks(sc, d)


@pytest.mark.slow
def test_bsubtilis_fig8_writhes_into_two_plectonemic_side_branches():
    # The whole Fig. 8 run (t = 0 .. 70, four doublings minus 0.02, N 33 → 257):
    # 1. straight until the twist deficit is large: |Wr| < 1e-3 for t <= 30;
    #    writhing starts (|Wr| > 0.01) in 30 <= t <= 42 (measured 35.5);
    # 2. writhing relieves the deficit for a while: ω_mid rises by > 0.3 between
    #    t = 35 and t = 42 (measured 3.20 → 3.94);
    # 3. self-contact engages (contact_energy > 0) in 42 <= t <= 54 (measured 47.75);
    # 4. two plectonemic side branches: at t = 60 and 70, >= 20 antiparallel contact
    #    pairs with their tip in each of (0.1, 0.45) L and (0.55, 0.9) L (measured
    #    72 and 72, 105 and 105), and the rod has folded up: end-to-end < 0.3 L
    #    (measured 0.07 L);
    # 5. the writhe has the sign of the twist deficit (ω − ω0 < 0): Wr(70) < −4
    #    (measured −8.9);
    # 6. the rate of gain of twist changes at plectoneme formation: the Tw slope
    #    over [t_c + 8, t_c + 16] is > 1.3× that over [t_c − 8, t_c] (measured
    #    0.38 vs 0.22, 1.7×);
    # 7. no strand passage: min_distance > 0.8·2a at every frame (measured >= 1.23·2a);
    # 8. ends at ω0, the middle depleted: min ω < 0.5 ω0 at t = 70 (measured 0.33 ω0);
    # 9. length = L0 e^{rt} and edges equal to 1e-6 throughout.
    sc, sim, d, snaps = _run(keep=(60.0, 70.0))
    t = d["t"]
    a = sc.contact_radius
    om0 = sc.material.omega0

    _exact_growth_checks(sc, d)
    assert list(np.unique(d["nodes"])) == [33, 65, 129, 257] and sim.regrids == 3

    assert np.all(np.abs(d["Wr"][t <= 30.0]) < 1e-3)
    t_w = t[np.argmax(np.abs(d["Wr"]) > 0.01)]
    assert 30.0 <= t_w <= 42.0, t_w

    w35, w42 = d["omega_mid"][np.argmin(np.abs(t - 35.0))], d["omega_mid"][np.argmin(np.abs(t - 42.0))]
    assert w42 > w35 + 0.3, (w35, w42)

    touching = d["contact_energy"] > 0
    assert touching.any()
    t_c = t[np.argmax(touching)]
    assert 42.0 <= t_c <= 54.0, t_c
    assert np.all(d["contact_energy"][t < t_c] == 0.0)

    for tk in (60.0, 70.0):
        tips = _branch_contacts(sc, snaps[tk])
        left = np.sum((tips > 0.1) & (tips < 0.45))
        right = np.sum((tips > 0.55) & (tips < 0.9))
        assert left >= 20 and right >= 20, (tk, left, right)
    x70 = snaps[70.0]["x"]
    assert np.linalg.norm(x70[-1] - x70[0]) < 0.3 * d["length"][-1]

    assert d["Wr"][-1] < -4.0, d["Wr"][-1]

    def slope(t0, t1):
        m = (t >= t0) & (t <= t1)
        return np.polyfit(t[m], d["Tw"][m], 1)[0]

    before, after = slope(t_c - 8.0, t_c), slope(t_c + 8.0, t_c + 16.0)
    assert after > 1.3 * before, (before, after)

    assert np.min(d["min_distance"]) > 0.8 * 2 * a, np.min(d["min_distance"]) / (2 * a)

    om = snaps[70.0]["omega"]
    assert om[0] == om0 and om[-1] == om0
    assert np.all(d["omega_end0"] == om0) and np.all(d["omega_end1"] == om0)
    assert om.min() < 0.5 * om0, om.min()


@pytest.mark.slow
def test_bsubtilis_literal_r001_does_not_buckle_within_70_time_units():
    # The other reading, r = 0.01: the 70 time units of Fig. 8 are one doubling
    # (L 1.571 → 3.163, one regrid at t ≈ 69.3), the rod straightens and stays
    # straight (|Wr| < 1e-6 after t = 5, measured 0), no contact, and the twist
    # deficit stays mild (ω_mid(70) > 0.75 ω0, measured 6.68 = 0.83 ω0), unlike
    # the shipped r = 4 ln2/70, whose ω_mid is down to 0.4 ω0 by t = 35.
    sc = tr.load_scene(SCENE_R001, {"run.output_interval": 1.0})
    sim = tr.Simulation(sc)
    rows = []
    for k in range(1, 71):
        sim.advance_to(float(k))
        snap = sim.snapshot()
        d = sim.diagnostics(snap)
        d["omega_mid"] = float(snap["omega"][len(snap["omega"]) // 2])
        rows.append(d)
    d = {c: np.array([r[c] for r in rows]) for c in rows[0]}
    _exact_growth_checks(sc, d)
    assert sim.regrids == 1 and sim.n == 65
    assert np.all(np.abs(d["Wr"][d["t"] >= 5.0]) < 1e-6)
    assert np.all(d["contact_energy"] == 0.0)
    assert d["omega_mid"][-1] > 0.75 * sc.material.omega0, d["omega_mid"][-1]


@pytest.mark.slow
def test_bsubtilis_implicit_matches_rk4_onset_and_contact():
    # The implicit integrator (the default, adaptive) against RK4 at its stable
    # step on the whole Fig. 8 run: writhing onset (first output with |Wr| > 0.01)
    # and first contact (contact energy > 0) within 0.5 time units (measured: the
    # same output, 35.5 and 47.75), final Tw within 1%.
    res = {}
    for integrator in ("rk4", "implicit"):
        sc, sim, d, _ = _run({"run.integrator": integrator})
        t = d["t"]
        res[integrator] = (t[np.argmax(np.abs(d["Wr"]) > 0.01)], t[np.argmax(d["contact_energy"] > 0)], d["Tw"][-1])
    (w_a, c_a, tw_a), (w_b, c_b, tw_b) = res["rk4"], res["implicit"]
    print(f"onset {w_a} vs {w_b}, contact {c_a} vs {c_b}, Tw(70) {tw_a:.4f} vs {tw_b:.4f}")
    assert abs(w_b - w_a) <= 0.5 and abs(c_b - c_a) <= 0.5
    assert abs(tw_b / tw_a - 1.0) < 0.01
