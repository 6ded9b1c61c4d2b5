"""Localised helical buckling of a clamped, twisted rod with end-to-end slack
(scenes/helical_buckling.toml; PyElastica's validation case
examples/HelicalBucklingCase) against the analytic localised helix of
van der Heijden & Thompson 2000 (tests/helical_reference.py)."""

import numpy as np
import pytest

import taichirod as tr

from helical_reference import SLACK, TURNS, Helix, shape_errors, taichirod_scene, taichirod_shape


def run_to_rest(nodes):
    """The scene at `nodes` nodes (slack exactly 3%), run to its t_end; Lk − Lk(0)
    checked at every output against the turns imposed so far."""
    sc = taichirod_scene(nodes)
    sim = tr.Simulation(sc)
    d0 = sim.diagnostics()
    assert abs(d0["extension"] - (sc.rod.length - SLACK)) < 1e-8
    lk0 = d0["Lk"]
    turn_time = sc.ends.end_turn_time
    worst = 0.0
    for t in np.arange(1, 13) * (sc.run.t_end / 12):
        sim.advance_to(t)
        d = sim.diagnostics()
        worst = max(worst, abs(d["Lk"] - lk0 - TURNS * min(t / turn_time, 1.0)))
    x, s, p0, p1 = taichirod_shape(sim)
    return sc, sim, d, lk0, worst, shape_errors(x, s, p0, p1, Helix(sc.rod.length, SLACK, TURNS, sc.material.gamma))


def test_twisted_clamped_rod_with_slack_buckles_into_the_localised_helix():
    # N = 257, the bundled scene: both clamps turned ∓13.5 turns over t = 300, at
    # rest by t = 1200. Against the analytic helix (slack 3%, 27 turns, Γ = 0.587):
    # lateral distance from the clamps' axis within 2.5% RMS of its maximum
    # (measured 1.4%), PyElastica's normalised envelope within 0.025 RMS (0.014),
    # the buckle centred (to one edge), its height D/2 within 3%; the end moment
    # M = C·ω within 0.2% (0.04%), the tension within 4% (2.4%), the writhe
    # within 5% (3%; Tw + Wr = 27 exactly, so Tw follows); Lk − Lk(0) equal to
    # the turns imposed to 1e-9 at every output (no strand passed: contact is off).
    sc, sim, d, lk0, worst, err = run_to_rest(257)
    ref = Helix(sc.rod.length, SLACK, TURNS, sc.material.gamma)
    print(f"N = 257: lateral RMS {err['lateral']:.4f} of r_max, envelope RMS {err['envelope']:.4f}, "
          f"r_max {err['r_max']:.4f} (analytic {ref.r_max:.4f}) at s = {err['centre']:.2f}; "
          f"M {d['end_moment1']:.5f} ({ref.moment:.5f}), T {-d['end_force_x0']:.5f} ({ref.tension:.5f}), "
          f"Tw {d['Tw']:.5f} ({ref.Tw:.5f}), Wr {d['Wr']:.5f} ({ref.Wr:.5f}), "
          f"Lk − Lk0 {d['Lk'] - lk0:.12f}, worst ΔLk error {worst:.1e}, steps {d['steps']}, "
          f"kinetic/energy {d['kinetic'] / d['energy']:.1e}")
    assert worst < 1e-9
    assert abs(d["Lk"] - lk0 - TURNS) < 1e-9
    assert d["edge_error"] < 1e-10
    assert d["kinetic"] < 1e-6 * d["energy"]                      # at rest
    assert err["lateral"] < 0.025
    assert err["envelope"] < 0.025
    assert abs(err["centre"] - 0.5 * sc.rod.length) <= sc.h
    assert abs(err["r_max"] / ref.r_max - 1.0) < 0.03
    # the clamps' loads: both ends carry the same moment and the tension pulls them together
    assert abs(d["end_moment0"] - d["end_moment1"]) < 1e-6 * ref.moment
    assert abs(d["end_moment1"] / ref.moment - 1.0) < 2e-3
    assert abs(-d["end_force_x0"] / ref.tension - 1.0) < 0.04
    assert abs(d["end_force_x0"] + d["end_force_x1"]) < 1e-6 * ref.tension
    assert abs(d["Wr"] / ref.Wr - 1.0) < 0.05
    # no self-contact in the final state: closest approach of strands well above a
    # filament diameter of PyElastica's radius 0.35
    assert d["min_distance"] > 2 * 0.35


@pytest.mark.slow
def test_localised_helix_converges_at_second_order():
    # N = 129, 257, 513: the lateral RMS error, the tension and the writhe
    # converge to the analytic helix at O(h²) (each error falls by more than 3
    # when h halves); N = 513 within 0.6% RMS; Richardson of the tension and the
    # writhe within 1e-3 and 2e-3 of the analytic values (measured: lateral 5.1%,
    # 1.4%, 0.39%; Richardson 6e-5 and 2e-4).
    rows = []
    for n in (129, 257, 513):
        sc, sim, d, lk0, worst, err = run_to_rest(n)
        ref = Helix(sc.rod.length, SLACK, TURNS, sc.material.gamma)
        assert worst < 1e-9
        rows.append((n, err["lateral"], -d["end_force_x0"], d["Wr"], ref))
        print(f"N = {n}: lateral {err['lateral']:.5f}, envelope {err['envelope']:.5f}, "
              f"T {-d['end_force_x0']:.5f} ({ref.tension:.5f}), Wr {d['Wr']:.5f} ({ref.Wr:.5f}), "
              f"steps {d['steps']}")
    ref = rows[-1][-1]
    lat = [r[1] for r in rows]
    ten = [abs(r[2] - ref.tension) for r in rows]
    wr = [abs(r[3] - ref.Wr) for r in rows]
    for e in (lat, ten, wr):
        assert e[0] / e[1] > 3.0 and e[1] / e[2] > 3.0
    assert lat[-1] < 6e-3
    t_rich = (4 * rows[2][2] - rows[1][2]) / 3
    wr_rich = (4 * rows[2][3] - rows[1][3]) / 3
    print(f"Richardson: T {t_rich:.5f} ({ref.tension:.5f}), Wr {wr_rich:.5f} ({ref.Wr:.5f})")
    assert abs(t_rich / ref.tension - 1.0) < 1e-3
    assert abs(wr_rich / ref.Wr - 1.0) < 2e-3
