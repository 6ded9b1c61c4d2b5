"""Linear stability from the spectrum (taichirod.modes): physical laws.

Each test states its tolerance; measured values are in the comments.
"""

import csv
import math

import numpy as np
import pytest

import taichirod as tr
from taichirod import cli
from taichirod import modes as M
from taichirod.plots import plot_spectrum
from taichirod.writhe import writhe

SQRT3 = math.sqrt(3.0)


def ring(n=48, tw=1.8, gamma=1.0, **over):
    raw = {"rod": {"nodes": n, "perturbation": 1e-3}, "twist": {"total": tw}, "material": {"gamma": gamma},
           "run": {"integrator": "rk4"}}
    for dotted, v in over.items():
        sec, key = dotted.split("__")
        raw.setdefault(sec, {})[key] = v
    if raw.get("model", {}).get("dynamics") == "overdamped":
        raw["run"]["integrator"] = "implicit"
    return tr.scene_from_dict(raw)


def rod(n=32, **over):
    raw = {"rod": {"topology": "open", "shape": "line", "nodes": n, "perturbation": 0.0}}
    for dotted, v in over.items():
        sec, key = dotted.split("__")
        raw.setdefault(sec, {})[key] = v
    return tr.scene_from_dict(raw)


def mismatch(a, b):
    """Largest distance between two lists of eigenvalues matched greedily
    (each of a to its nearest unused one of b): robust to the order of
    eigenvalues with equal real parts."""
    b = list(b)
    worst = 0.0
    for z in a:
        k = int(np.argmin([abs(z - w) for w in b]))
        worst = max(worst, abs(z - b.pop(k)))
    return worst


def nonneutral(res):
    return np.array([m.eigenvalue for m in res.modes if not m.neutral])


def out_of_plane(x):
    """RMS distance of the nodes from their best-fit plane."""
    c = x - x.mean(axis=0)
    return np.linalg.svd(c, compute_uv=False)[-1] / math.sqrt(len(x))


# --- Zajac threshold (paper section 6: Tw_c = √3/Γ) ----------------------------------------

@pytest.mark.parametrize("gamma", [1.0, 2.0], ids=["gamma1", "gamma2"])
def test_zajac_threshold_from_the_spectrum_converges_to_sqrt3_over_gamma(gamma):
    # The leading non-neutral growth rate of the uniformly twisted ring crosses 0
    # at the discrete threshold Tw_c(N); it converges as h² (error ratio 4 from
    # N = 48 to 96) and the Richardson extrapolation (4 Tw_c(96) − Tw_c(48))/3
    # is within 1e-4 of √3/Γ (measured, Γ = 1: Tw_c = 1.755705, 1.737934,
    # extrapolated 1.732011, error 4e-5).
    exact = SQRT3 / gamma
    tc = {}
    for n in (48, 96):
        th = M.threshold(ring(n, gamma=gamma), "twist.total", 0.97 * exact, 1.06 * exact, tol=1e-7)
        tc[n] = th.value
    rich = (4.0 * tc[96] - tc[48]) / 3.0
    ratio = (tc[48] - exact) / (tc[96] - exact)
    print(f"Γ = {gamma}: Tw_c(48) = {tc[48]:.7f}, Tw_c(96) = {tc[96]:.7f}, Richardson {rich:.7f} "
          f"(√3/Γ = {exact:.7f}, error {rich - exact:.1e}), error ratio {ratio:.2f}")
    assert abs(rich - exact) < 1e-4
    assert 3.5 < ratio < 4.5
    # the mode that goes unstable: the n = 2 writhing mode, a degenerate pair
    res = M.modes(ring(96, tw=1.02 * exact, gamma=gamma), count=4)
    lead = [m for m in res.modes if not m.neutral][:2]
    assert all(m.wavenumber == 2 and m.growth_rate > 0 for m in lead), [m.description for m in lead]
    assert abs(lead[0].growth_rate - lead[1].growth_rate) < 1e-6 * abs(lead[0].growth_rate)


def test_eigenvalues_do_not_depend_on_the_step():
    # Central differences at two steps (ε and 3ε, relative to L): the leading
    # growth rate agrees to 1e-6 relative, and the 8 leading non-neutral
    # eigenvalues to 1e-6 of the spectral scale (measured 3e-8 and ~1e-9).
    sc = ring(48, tw=1.8)
    a = M.modes(sc, count=8, eps=M.EPS)
    b = M.modes(sc, count=8, eps=3 * M.EPS)
    assert a.residual < 1e-10                      # the twisted circle is an equilibrium
    ra, rb = a.growth_rate, b.growth_rate
    print(f"leading rate {ra:.12f} vs {rb:.12f}: {abs(ra / rb - 1):.1e}")
    assert abs(ra / rb - 1.0) < 1e-6
    scale = np.abs(a.spectrum).max()
    assert mismatch(a.spectrum[:8], b.spectrum[:12]) < 1e-6 * scale


# --- overdamped free–free rod (numerics notes §4) ---------------------------------------------

def free_free_roots(count=4):
    """The first roots of cos kL cosh kL = 1 (kL = 4.7300, 7.8532, 10.9956, 14.1372)."""
    from scipy.optimize import brentq

    f = lambda z: math.cos(z) * math.cosh(z) - 1.0         # noqa: E731
    return [brentq(f, (k + 0.5) * math.pi - 0.5, (k + 0.5) * math.pi + 0.5) for k in range(1, count + 1)]


def test_overdamped_free_free_bending_rates_are_A_k4_over_zeta():
    # Straight free–free rod, overdamped, ζ⊥ = 2, ζ∥ = 1, A = 1, L = 2π, N = 96:
    # the four slowest bending relaxation rates are A k⁴/ζ⊥ with kL the roots of
    # cos kL cosh kL = 1, within 1 % (measured −0.09, −0.19, −0.36, −0.52 %),
    # each twice (the two transverse planes), with 2, 3, 4, 5 nodes; the twist
    # modes relax at (jπ/L)²/ζ_r (ω held at the free ends), within 1 %.
    L, zeta, zr = 2 * math.pi, 2.0, 1.0
    sc = rod(96, model__dynamics="overdamped", rod__length=L, drag__eta1=zeta, drag__tangential_ratio=0.5)
    res = M.modes(sc, count=16)
    bend = [m for m in res.modes if not m.neutral and m.kind == "bending"]
    twist = [m for m in res.modes if not m.neutral and m.kind == "twist"]
    assert len(res.neutral) == 5
    assert all(abs(m.frequency) < 1e-9 for m in bend + twist)
    for j, kl in enumerate(free_free_roots()):
        expect = (kl / L) ** 4 / zeta
        pair = bend[2 * j:2 * j + 2]
        errs = [-m.growth_rate / expect - 1.0 for m in pair]
        print(f"kL = {kl:.4f}: rate {-pair[0].growth_rate:.6f} vs A k⁴/ζ⊥ = {expect:.6f} ({errs[0]:+.2%})")
        assert max(abs(e) for e in errs) < 0.01
        assert [m.nodes for m in pair] == [j + 2, j + 2]
    for j in range(3):
        expect = ((j + 1) * math.pi / L) ** 2 / zr
        assert abs(-twist[j].growth_rate / expect - 1.0) < 0.01, (j, twist[j].growth_rate, expect)


# --- clamped ends: the cantilever, the column, Greenhill ---------------------------------------

CANTILEVER_BETA_L = (1.8751040687, 4.6940911330)      # roots of cos βL cosh βL = −1


def test_inertial_cantilever_frequencies_are_beta_L_squared_with_the_drag_shift():
    # Clamped at s = 0, free at s = L = 1, inertial (μ = 1, A = 1, the scene's
    # default drag η1 = η2 = 1 per unit mass), N = 33: each bending pair is a
    # damped oscillator, λ = −η1/2 ± i√(ω² − η1²/4), ω = (βL)²√(A/μ)/L²; the
    # first two bending frequencies within 1 % (measured −0.016 %, −0.19 %),
    # each twice (the two transverse planes) with 0 and 1 nodes, Re λ = −η1/2 to
    # 1e-6; the twist modes (quarter waves, ω free at the free end) at
    # √(((2j−1)π/2L)² C/I − η2²/4) within 1 % (measured −0.008 %, −0.09 %).
    sc = rod(33, rod__length=1.0, ends__start="clamped")
    res = M.modes(sc, count=40)
    assert len(res.neutral) == 0 and res.residual < 1e-12
    bend = [m for m in res.modes if not m.neutral and m.kind == "bending" and m.frequency > 0]
    twist = [m for m in res.modes if not m.neutral and m.kind == "twist" and m.frequency > 0]
    eta = sc.drag.eta1
    for j, bl in enumerate(CANTILEVER_BETA_L):
        w = bl ** 2
        expect = math.sqrt(w * w - eta ** 2 / 4)
        pair = bend[2 * j:2 * j + 2]
        errs = [m.frequency / expect - 1.0 for m in pair]
        print(f"βL = {bl:.4f}: ω_d = {pair[0].frequency:.6f} vs {expect:.6f} ({errs[0]:+.3%})")
        assert max(abs(e) for e in errs) < 0.01
        assert all(abs(m.growth_rate + eta / 2) < 1e-6 for m in pair)
        assert [m.nodes for m in pair] == [j, j]
    for j in range(2):
        expect = math.sqrt(((2 * j + 1) * math.pi / 2) ** 2 - sc.drag.eta2 ** 2 / 4)
        print(f"twist {j}: {twist[j].frequency:.6f} vs {expect:.6f} ({twist[j].frequency / expect - 1:+.3%})")
        assert abs(twist[j].frequency / expect - 1.0) < 0.01


def test_clamped_free_column_threshold_is_euler_load():
    # Clamped at s = 0, a dead compressive load P along the rod at the free end
    # (ends.end_force = [−P, 0, 0], its x component varied as "ends.end_force.0"),
    # overdamped, L = 1: the leading growth rate crosses zero at P_c = π²A/(4L²)
    # within 0.5 % at N = 33 and 65 (measured −2.1e-4, −5.1e-5: ∝ h²), and the mode
    # that goes unstable is the first bending pair (0 nodes).
    pc = math.pi ** 2 / 4.0
    err = {}
    for n in (33, 65):
        sc = rod(n, rod__length=1.0, model__dynamics="overdamped", ends__start="clamped",
                 ends__end_force=[-pc, 0.0, 0.0])
        th = M.threshold(sc, "ends.end_force.0", -1.05 * pc, -0.95 * pc, tol=1e-7)
        err[n] = -th.value / pc - 1.0
        print(f"column N = {n}: P_c = {-th.value:.6f} (π²/4 = {pc:.6f}, {err[n]:+.1e}), {len(th.samples)} spectra")
        assert abs(err[n]) < 5e-3
    assert 3.0 < err[33] / err[65] < 5.0
    res = M.modes(M.with_values(sc, {"ends.end_force.0": -1.01 * pc}), count=2)
    assert res.growth_rate > 0 and [m.description for m in res.modes] == ["bending, 0 nodes"] * 2


def greenhill_rod(n, tension=1.0):
    """tests/test_ends.py's Greenhill rod: L = 1, pinned at s = 0, pulled by a dead load T along
    its axis at the free end, the twisting moment M at both ends and the matching uniform twist
    ω = M/C (Tw = M/2π), overdamped; M_c = 2A√((π/L)² + T/A)."""
    mc = 2.0 * math.sqrt(math.pi ** 2 + tension)
    sc = rod(n, rod__length=1.0, model__dynamics="overdamped", twist__total=mc / (2 * math.pi),
             ends__start="pinned", ends__start_moment=mc, ends__end_moment=mc, ends__end_force=[tension, 0.0, 0.0])
    return sc, mc


def test_greenhill_threshold_from_the_spectrum():
    # The moment where the leading growth rate crosses zero (the two end moments and
    # the uniform twist varied together: a dict key of `threshold`) is M_c within 1 %
    # at N = 33 and 65 (test_ends.py's tolerance; measured 1.00338, 1.00084 M_c, the
    # time-stepped sweep there 1.00352, 1.00082) and their O(h²) extrapolation
    # within 1e-3 (measured 0.99999).
    est = {}
    for n in (33, 65):
        sc, mc = greenhill_rod(n)
        keys = {"ends.start_moment": 1.0, "ends.end_moment": 1.0, "twist.total": 1.0 / (2 * math.pi)}
        est[n] = M.threshold(sc, keys, 0.95 * mc, 1.05 * mc, tol=1e-7).value / mc
    rich = (4.0 * est[65] - est[33]) / 3.0
    print(f"Greenhill T = 1: M/M_c N=33 {est[33]:.5f}, N=65 {est[65]:.5f}, extrapolated {rich:.5f}")
    assert abs(est[33] - 1.0) < 1e-2 and abs(est[65] - 1.0) < 1e-2
    assert abs(rich - 1.0) < 1e-3


def tether_moment(tension, length, bend=1.0):
    """The critical twisting moment of a straight tether clamped at s = 0 and held by a magnetic
    bead at s = L (its tangent held along the pull, its position free), under a dead load T
    along the axis.

    Linearised about the straight rod (w = x + iy lateral, z along it): the bead's lateral force is
    0 and no load acts along the rod, so the shear force is 0 everywhere and the moment balance is
    A w‴ − iM w″ − T w′ = 0. The tangent u = w′ is held at both ends: u(0) = u(L) = 0, and
    u = c e^{iκ₁s} + d e^{iκ₂s} with Aκ² − Mκ + T = 0 needs e^{i(κ₁−κ₂)L} = 1, i.e.
    (κ₁ − κ₂)L = √(M² − 4AT)L/A = 2π:

        M_c = 2√(AT + π²A²/L²) = 2√(AT)·√(1 + π²/(L²T/A)),

    the long-rod limit 2√(AT) (Greenhill 1883; Thompson & Champneys 1996, Proc. R. Soc. A 452, 117) with a finite-length
    factor that is 1 + 2.0e-3 at L√(T/A) = 50. Lk is held by the bead's turns, but the twist
    change a writhe makes is of second order in w, so the turned tether buckles at the same
    moment."""
    return 2.0 * math.sqrt(bend * tension + (math.pi * bend / length) ** 2)


def _tether_threshold(n, length=10.0, tension=25.0):
    """M where the spectrum's leading growth rate crosses zero: twist.total varied (Tw = ML/2πC,
    C = 1), the bead holding the rotation it starts with, Γ = 1 (A = 1), overdamped."""
    sc = rod(n, rod__length=length, material__gamma=1.0, model__dynamics="overdamped", twist__total=1.0,
             ends__start="clamped", ends__end="bead", ends__end_force=[tension, 0.0, 0.0])
    mc = tether_moment(tension, length)
    return M.threshold(sc, {"twist.total": length / (2.0 * math.pi)}, 0.95 * mc, 1.1 * mc, tol=1e-7).value, mc


def test_magnetic_tweezers_tether_buckles_at_two_root_AT():
    # Clamped at s = 0, a bead end at s = L = 10 pulled by T = 25 (L√(T/A) = 50), N = 257: the
    # leading growth rate crosses zero at the finite-length M_c of `tether_moment` within 1 %
    # (measured 1.00484 M_c; the error is the grid's, O(h²)) and at the long rod's 2√(AT) within
    # 1 % (measured 1.00682).
    m, mc = _tether_threshold(257)
    print(f"tether N = 257: M* = {m:.6f}, {m / mc:.5f} M_c (finite), {m / (2.0 * math.sqrt(25.0)):.5f}·2√(AT)")
    assert abs(m / mc - 1.0) < 1e-2
    assert abs(m / (2.0 * math.sqrt(25.0)) - 1.0) < 1e-2


@pytest.mark.slow
def test_tether_threshold_converges_to_the_finite_length_moment():
    # N = 129 and 257: the O(h²) extrapolation is the finite-length M_c within 3e-4 (measured
    # 1.01929 → 1.00484 → 1.00002), resolving its correction over 2√(AT) (2.0e-3 at L√(T/A) = 50).
    est = {n: _tether_threshold(n)[0] / tether_moment(25.0, 10.0) for n in (129, 257)}
    rich = (4.0 * est[257] - est[129]) / 3.0
    print(f"tether: M*/M_c N=129 {est[129]:.5f}, N=257 {est[257]:.5f}, extrapolated {rich:.6f}")
    assert 3.0 < (est[129] - 1.0) / (est[257] - 1.0) < 5.0
    assert abs(rich - 1.0) < 3e-4


def test_with_values_sets_a_vector_component_and_names_a_bad_one():
    sc = rod(8, ends__start="clamped", ends__end_force=[1.0, 2.0, 3.0])
    assert tuple(M.with_values(sc, {"ends.end_force.1": -5.0}).ends.end_force) == (1.0, -5.0, 3.0)
    for bad in ("ends.end_force.3", "ends.end_force.x", "ends.end_force.0.1"):
        with pytest.raises(tr.SceneError, match="end_force"):
            M.with_values(sc, {bad: 1.0})


# --- neutral modes ------------------------------------------------------------------------------

NEUTRAL_CASES = {
    # name: (scene, expected count of neutral modes)
    "free rod": (lambda: rod(32), 5),                             # 3 translations, 2 rotations (not about its axis)
    "free rod, overdamped": (lambda: rod(32, model__dynamics="overdamped"), 5),
    "free ring": (lambda: ring(32, tw=1.0), 6),                   # 3 translations, 3 rotations (one about the axis)
    "free ring, overdamped": (lambda: ring(32, tw=1.0, model__dynamics="overdamped"), 6),
    "free ring, no spin damping": (lambda: ring(32, tw=1.0, drag__eta2=0.0), 7),    # + a uniform spin rate
    "clamped rod": (lambda: rod(32, ends__start="clamped"), 0),
    # a dead load fixed in space: rotations about the pin are not symmetries (a pendulum under
    # tension), the one about the load's line moves nothing
    "pinned rod under tension": (lambda: rod(32, ends__start="pinned", ends__end_force=[1.0, 0.0, 0.0]), 0),
}


@pytest.mark.parametrize("case", list(NEUTRAL_CASES), ids=lambda c: c.replace(" ", "_").replace(",", ""))
def test_neutral_modes_are_the_symmetries(case):
    # The full tangent-space Jacobian (no symmetry removed) has exactly the
    # expected number of eigenvalues with |λ| < 1e-8 of the spectral scale
    # (measured ≤ 2e-11), and the next one is above 1e-5 of it (measured
    # ≥ 8e-5): a gap of ≥ 3 decades. The generators `modes` removes are as many,
    # their eigenvalues below the same 1e-8, and J annihilates them to the
    # finite-difference noise of single entries, 1e-6 of the scale (measured
    # ≤ 6e-8). The uniform twist shift is not in the tangent space of a ring
    # (it changes Lk): a free ring has no seventh neutral mode.
    make, expect = NEUTRAL_CASES[case]
    res = M.modes(make(), count=2, keep_jacobian=True)
    lam = np.sort(np.abs(np.linalg.eigvals(res.jacobian)))
    scale = lam[-1]
    small = int(np.sum(lam < 1e-8 * scale))
    print(f"{case}: {small} of {len(lam)} below 1e-8·scale; next {lam[small] / scale:.1e}; "
          f"neutral {[m.kind for m in res.neutral]}")
    assert small == expect
    assert lam[expect] > 1e-5 * scale
    assert len(res.neutral) == expect
    assert np.all(np.abs(res.neutral_eigenvalues) < 1e-8 * scale)
    k = expect
    assert np.abs(res.jacobian[:, :k]).max(initial=0.0) < 1e-6 * scale      # J S = 0 (block triangular)


def test_link_row_is_minus_the_writhe_gradient():
    # The tangent space of a ring keeps Lk = Tw + Wr: the x-part of its dLk row
    # is dWr/dx (discrete Călugăreanu, via the geometric twist rate), checked
    # against central differences of the exact polygon writhe on a non-planar
    # ring to 1e-6 relative (measured 3e-9).
    sc = ring(24, tw=1.0, rod__perturbation=0.05, rod__perturbation_shape="mode")
    sim = tr.Simulation(sc)
    rhs = M._Rhs(sim, batch=1)
    x = sim.x.to_numpy()[0]
    om = sim.omega.to_numpy()[0]
    y = rhs.pack(x, np.zeros_like(x), om, np.zeros_like(om))
    C = M.constraint_jacobian(rhs, y, sim._par_numpy()[0])
    row = C[-1]
    n = len(x)
    assert np.allclose(row[6 * n:7 * n], sc.h / (2 * math.pi))
    d = 1e-6
    grad = np.zeros(3 * n)
    for k in range(3 * n):
        xp, xm = x.copy(), x.copy()
        xp.flat[k] += d
        xm.flat[k] -= d
        grad[k] = (writhe(xp) - writhe(xm)) / (2 * d)
    err = np.abs(row[:3 * n] - grad).max() / np.abs(grad).max()
    print(f"max |dLk/dx − dWr/dx| / max |dWr/dx| = {err:.1e}")
    assert np.abs(grad).max() > 1e-3                 # the ring is non-planar enough to test anything
    assert err < 1e-6


def test_spectrum_invariant_under_a_rigid_rotation_of_the_state():
    # The spectrum of a Simulation's state does not depend on its orientation:
    # the twisted ring rotated by an arbitrary rotation gives the same 8 leading
    # eigenvalues to 1e-6 of the spectral scale.
    sc = M.base_scene(ring(32, tw=1.9))
    a = M.modes(tr.Simulation(sc), count=8)
    sim = tr.Simulation(sc)
    th = 0.7
    r1 = np.array([[1, 0, 0], [0, math.cos(th), -math.sin(th)], [0, math.sin(th), math.cos(th)]])
    r2 = np.array([[math.cos(1.1), 0, math.sin(1.1)], [0, 1, 0], [-math.sin(1.1), 0, math.cos(1.1)]])
    x = sim.x.to_numpy()[0] @ (r2 @ r1).T + np.array([0.3, -2.0, 1.0])
    sim.set_state(x=x, omega=sim.omega.to_numpy()[0], project=True)
    b = M.modes(sim, count=8)
    scale = np.abs(a.spectrum).max()
    assert a.growth_rate > 0
    assert abs(a.growth_rate - b.growth_rate) < 1e-6 * scale
    assert mismatch(nonneutral(a), b.spectrum[:12]) < 1e-6 * scale


# --- the spectrum against time stepping -----------------------------------------------------------

def test_growth_rate_matches_time_stepping_above_threshold():
    # Γ = 1, N = 48 (Tw_c(48) = 1.7557), Tw = 1.80: the leading growth rate from
    # the spectrum against the log-slope of the out-of-plane amplitude of an
    # RK4 run from the scene's own n = 2 perturbation (1e-6 L), fitted over
    # t ∈ [15, 30] (the other modes decay at ≥ η/2 = 0.5 faster than the
    # unstable pair grows): within 1 % (measured 3e-5).
    sc = ring(48, tw=1.80, rod__perturbation=1e-6, rod__perturbation_shape="mode", run__output_interval=0.5)
    lam = M.modes(sc, count=2).growth_rate
    sim = tr.Simulation(sc)
    ts, amps = [], []
    for k in range(30, 61):
        sim.advance_to(0.5 * k)
        ts.append(sim.t)
        amps.append(out_of_plane(sim.x.to_numpy()[0]))
    rate = np.polyfit(ts, np.log(amps), 1)[0]
    print(f"growth rate: spectrum {lam:.6f}, time-stepped {rate:.6f} ({rate / lam - 1:+.1e})")
    assert amps[-1] < 1e-3 * sc.rod.length          # still linear
    assert abs(rate / lam - 1.0) < 0.01


@pytest.mark.slow
def test_relaxed_clover_is_a_stable_equilibrium():
    # scenes/clover.toml (N = 128, contact on) relaxed from its perturbed start
    # (`taichirod modes scenes/clover.toml --relax`; ~4–8 min on 2 cores): at rest
    # (residual < 1e-8; measured 9e-10) in the four-leaf clover (Wr = 2.276, the
    # scene's run: 2.2765), the 6 rigid motions neutral (|λ| < 1e-8), every
    # other mode decaying: the leading rate −0.235 (an out-of-plane n = 4 mode),
    # below −0.05 (the gap: a tenth of the drag's −η/2 = −2.5 scale, and far
    # above the finite-difference noise).
    sc = tr.load_scene("scenes/clover.toml")
    res = M.modes(sc, count=4, relax=True)
    print(M.report(res))
    assert res.residual < 1e-8
    assert writhe(res.state["x"]) == pytest.approx(2.2765, abs=2e-3)
    assert len(res.neutral) == 6 and np.all(np.abs(res.neutral_eigenvalues) < 1e-8)
    assert res.growth_rate < -0.05


# --- relax and output ----------------------------------------------------------------------------

def test_relax_returns_a_perturbed_stable_ring_to_the_twisted_circle():
    # Below threshold (Tw = 1.2, Γ = 1) a ring perturbed by 1e-2 L relaxes to rest
    # (residual force < 1e-8; measured 6e-13), the planar circle (out of plane
    # < 1e-8), with its linking number kept: the relaxed twist is the initial
    # Tw + Wr to 1e-8. Its spectrum is then that of the exact circle at that
    # twist (8 leading eigenvalues to 1e-6 of the spectral scale), also when
    # relaxed from the run's state at t = 0.5 (`at` with `relax`).
    sc = ring(32, tw=1.2, rod__perturbation=1e-2)
    sim0 = tr.Simulation(sc)
    lk0 = sim0.diagnostics()["Lk"]
    rel = M.relax(sc, tol=1e-9)
    tw = np.sum(rel.omega) * sc.h / (2 * math.pi)
    print(f"relaxed at t = {rel.t}: residual {rel.residual:.1e}, force {rel.force:.1e}; Tw {tw:.9f}, Lk0 {lk0:.9f}")
    assert rel.converged and rel.force < 1e-8
    assert out_of_plane(rel.x) < 1e-8
    assert abs(tw - lk0) < 1e-8
    a = M.modes(sc, count=8, relax=True)
    b = M.modes(ring(32, tw=tw), count=8)
    scale = np.abs(b.spectrum).max()
    assert mismatch(nonneutral(a), b.spectrum[:12]) < 1e-6 * scale
    # `--at T --relax`: relaxed from the run's state at T, the same rest state and spectrum
    c = M.modes(sc, count=8, at=0.5, relax=True)
    assert c.residual < 1e-8
    assert mismatch(nonneutral(c), b.spectrum[:12]) < 1e-6 * scale


def test_write_modes_files_hold_the_modes(tmp_path):
    # modes.csv lists every mode with its rate and frequency; each VTU holds
    # the base state plus amplitude·L × the mode (its displacement as point
    # data); spectrum.png is an image.
    import meshio

    res = M.modes(ring(32, tw=1.9), count=4)
    paths = M.write_modes(res, tmp_path, amplitude=0.05)
    rows = list(csv.DictReader(open(paths["csv"])))
    assert len(rows) == len(res.modes) == len(paths["vtu"])
    for row, m, vtu in zip(rows, res.modes, paths["vtu"]):
        assert float(row["growth_rate"]) == pytest.approx(m.growth_rate, rel=1e-10, abs=1e-14)
        assert int(row["neutral"]) == int(m.neutral)
        mesh = meshio.read(vtu)
        dx = mesh.point_data["mode_displacement"]
        L = sc_len = 2 * math.pi
        assert np.allclose(mesh.points, res.state["x"] + 0.05 * sc_len * dx / np.abs(dx).max(), atol=1e-9 * L)
    assert rows[len(res.neutral)]["growth_rate"] and float(rows[len(res.neutral)]["growth_rate"]) > 0
    png = plot_spectrum(res, tmp_path / "spectrum.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_modes_command_prints_the_spectrum_writes_it_and_finds_the_threshold(tmp_path, capsys):
    # `taichirod modes`: the Zajac ring at Tw = 2 is unstable (leading growth rate > 0, the
    # printed table), --out writes the files, --threshold finds √3/Γ plus its O(h²) discretisation
    # error: Tw_c(N) ≈ √3 (1 + c/N²), c ≈ 31.5 from N = 48 (Tw_c = 1.75570, the Richardson test above)
    out = tmp_path / "modes"
    assert cli.main(["modes", "scenes/zajac_unstable.toml", "--set", "rod.nodes=32", "--count", "3",
                     "--out", str(out)]) == 0
    text = capsys.readouterr().out
    lead = [ln for ln in text.splitlines() if ln.startswith("leading:")]
    assert lead and float(lead[0].split()[1]) > 0 and "unstable" in lead[0]
    assert (out / "modes.csv").exists() and (out / "spectrum.png").exists() and list(out.glob("mode_*.vtu"))
    assert cli.main(["modes", "scenes/zajac_unstable.toml", "--set", "rod.nodes=32",
                     "--threshold", "twist.total=1.6:1.9"]) == 0
    value = float(capsys.readouterr().out.split("=")[1].split()[0])
    assert abs(value - math.sqrt(3) * (1 + 31.5 / 32**2)) < 2e-3, value


def test_modes_command_vary_prints_and_writes_the_stability_diagram(tmp_path, capsys):
    # `taichirod modes --vary KEY=A:B:K` at N = 24 (Tw_c(24) ≈ √3 (1 + 31.5/24²) = 1.827): the
    # table has K rows in order, the leading rate is < 0 below and > 0 above, the sign change
    # is named, and --out writes vary.csv (the same rows) and vary.png.
    out = tmp_path / "vary"
    assert cli.main(["modes", "scenes/zajac_stable.toml", "--set", "rod.nodes=24",
                     "--vary", "twist.total=1.5:2.1:4", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "stability changes between twist.total = 1.7 and 1.9" in text
    rows = list(csv.DictReader(open(out / "vary.csv")))
    assert list(rows[0]) == list(M.VARY_COLUMNS)
    assert [float(r["value"]) for r in rows] == pytest.approx([1.5, 1.7, 1.9, 2.1])
    rates = [float(r["growth_rate"]) for r in rows]
    assert rates[1] < 0 < rates[2] and rates == sorted(rates)
    assert all("n = 2" in r["description"] for r in rows)
    assert (out / "vary.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_threshold_spec_is_parsed_and_bad_specs_name_the_option():
    assert M.parse_threshold("twist.total=1.6:1.9") == ("twist.total", 1.6, 1.9)
    for bad in ("twist.total=1.9:1.6", "twist.total", "total=1:2", "twist.total=a:b"):
        with pytest.raises(tr.UserError, match="--threshold"):
            M.parse_threshold(bad)
    assert M.parse_vary("twist.total=1.5:2.0:11") == ("twist.total", 1.5, 2.0, 11)
    for bad in ("twist.total=1.5:2.0", "twist.total=2:1:5", "twist.total=1:2:1", "total=1:2:3", "twist.total=1:2:x"):
        with pytest.raises(tr.UserError, match="--vary"):
            M.parse_vary(bad)
