"""`taichirod.stats` (equilibrium statistics of thermal runs) and `taichirod plot --stats`.

No Taichi run: every check uses a synthetic chain with a known answer. The exact discrete chain
(stiff ensemble) is sampled here independently of the library: joint angles by inverse CDF of
p(φ) ∝ exp(−β tan²(φ/2)) sin φ on a fine φ grid (β = 2A/(h kT)), uniform azimuths, fixed seeds.
Sampling tolerances are 4 standard errors (a fixed seed: the measured deviations are quoted).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from taichirod import stats
from taichirod.cli import main
from taichirod.errors import UserError
from taichirod.output import COLUMNS, OutputWriter

A_KT, H, N_EDGES, N_FRAMES = 5.0, 0.5, 60, 400     # Lp = A/kT = 5 = 10 edges; L = 30 = 6 Lp


# --------------------------------------------------------------------------- the exact discrete chain


def sample_joint_angles(a_over_kt: float, h: float, size, rng) -> np.ndarray:
    """Inverse-CDF samples of p(φ) ∝ exp(−(2A/(h kT)) tan²(φ/2)) sin φ on [0, π) (2^18-point grid)."""
    beta = 2.0 * a_over_kt / h
    phi = np.linspace(0.0, math.pi, 2 ** 18 + 1)
    with np.errstate(over="ignore"):
        p = np.exp(-beta * np.tan(0.5 * phi[:-1]) ** 2) * np.sin(phi[:-1])
    p = np.append(p, 0.0)  # φ = π: the weight vanishes
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]))])
    return np.interp(rng.random(size), cdf / cdf[-1], phi)


def sample_chains(n_frames: int, n_edges: int, a_over_kt: float, h: float, seed: int) -> np.ndarray:
    """(F, n_edges + 1, 3) node positions of independent open chains with independent joints."""
    rng = np.random.default_rng(seed)
    phi = sample_joint_angles(a_over_kt, h, (n_frames, n_edges - 1), rng)
    psi = rng.uniform(0.0, 2 * math.pi, (n_frames, n_edges - 1))
    t = np.zeros((n_frames, n_edges, 3))
    t[:, 0] = rng.normal(size=(n_frames, 3))
    t[:, 0] /= np.linalg.norm(t[:, 0], axis=1, keepdims=True)
    for j in range(n_edges - 1):
        a = t[:, j]
        ref = np.where(np.abs(a[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
        e1 = np.cross(a, ref)
        e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
        e2 = np.cross(a, e1)
        c, s = np.cos(phi[:, j])[:, None], np.sin(phi[:, j])[:, None]
        t[:, j + 1] = c * a + s * (np.cos(psi[:, j])[:, None] * e1 + np.sin(psi[:, j])[:, None] * e2)
    x = np.concatenate([np.zeros((n_frames, 1, 3)), np.cumsum(h * t, axis=1)], axis=1)
    return x


@pytest.fixture(scope="module")
def chains():
    return sample_chains(N_FRAMES, N_EDGES, A_KT, H, seed=12)


# --------------------------------------------------------------------------- a synthetic output folder


def write_output(out: Path, x: np.ndarray, closed: bool, times=None, seed: int = 3, tw_sd=0.3, wr_sd=0.2):
    """An output folder as `taichirod run` writes it (OutputWriter): frames of x, diagnostics rows with
    Gaussian Tw, Wr (means 0.5 and −0.1)."""
    f, n, _ = x.shape
    times = np.arange(f) * 0.25 if times is None else np.asarray(times)
    rng = np.random.default_rng(seed)
    w = OutputWriter(out, "synthetic", closed)
    w.write_scene(f'name = "synthetic"\n\n[rod]\ntopology = "{"closed" if closed else "open"}"\nnodes = {n}\n')
    ne = n if closed else n - 1
    for k in range(f):
        w.write_frame({"t": float(times[k]), "x": x[k], "omega": np.zeros(n), "v": np.zeros((n, 3)),
                       "tension": np.zeros(ne), "curvature": np.zeros(n), "spin": np.zeros(ne)})
        row = {c: 0.0 for c in COLUMNS}
        tw, wr = 0.5 + tw_sd * rng.normal(), -0.1 + wr_sd * rng.normal()
        row.update(t=float(times[k]), Tw=tw, Wr=wr, Lk=tw + wr, energy=1.0 + 0.1 * rng.random(),
                   bending=0.5, twist=0.5, length=H * ne)
        w.write_row(row)
    w.close()
    return out


def ring(n: int, f: int = 3, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    a = 2 * math.pi * np.arange(n) / n
    x = np.stack([np.cos(a), np.sin(a), np.zeros(n)], axis=1)
    rng = np.random.default_rng(seed)
    return x[None] + noise * rng.normal(size=(f, n, 3))


# --------------------------------------------------------------------------- references


@pytest.mark.parametrize("beta", [1e-4, 1e-2, 0.3, 1.0, 4.0, 20.0, 100.0])
def test_discrete_joint_cos_matches_the_exponential_integral_form(beta):
    """<cos φ> = 1/D − 1 − β, D = 1 − β e^β E1(β) (exact); the closed form loses ~β·eps itself."""
    from scipy import special        # in the `test` extra: this test runs, never skips
    d = 1.0 - beta * math.exp(beta) * special.exp1(beta)
    ref = 1.0 / d - 1.0 - beta
    got = stats.discrete_joint_cos(beta / 2.0, 1.0)   # β = 2 (A/kT) / h
    assert got == pytest.approx(ref, rel=1e-10, abs=1e-14)   # measured ≤ 3e-13 relative


def test_discrete_joint_cos_small_h_expansion():
    """<cos φ> = 1 − ε + 2ε² − 5.5ε³ + O(ε⁴), ε = h kT/A; the remainder scales as ε⁴ (measured ≈ 18 ε⁴)."""
    rem = []
    for eps in (1e-2, 5e-3, 2.5e-3):
        c = stats.discrete_joint_cos(1.0, eps)
        r = c - (1 - eps + 2 * eps ** 2 - 5.5 * eps ** 3)
        assert abs(r) < 50 * eps ** 4, (eps, r)
        rem.append(r / eps ** 4)
    assert rem[0] == pytest.approx(rem[-1], rel=0.05)       # the ε⁴ coefficient converges
    # the effective persistence length: −h/ln c = (A/kT)(1 + 1.5 ε + ...)
    eps = 1e-3
    assert stats.discrete_persistence_length(1.0, eps) == pytest.approx(1 + 1.5 * eps, abs=5 * eps ** 2)


def test_discrete_joint_cos_limits_and_domain():
    beta = 2e-7                                    # β → 0: an isotropic joint, <cos φ> ≈ β(−ln β − γ − 1)
    assert stats.discrete_joint_cos(beta / 2, 1.0) == pytest.approx(beta * (-math.log(beta) - 0.5772156649 - 1),
                                                                    rel=1e-5)
    assert stats.discrete_joint_cos(1e6, 1.0) == pytest.approx(1 - 1e-6, abs=1e-11)
    with pytest.raises(ValueError):
        stats.discrete_joint_cos(0.0, 1.0)


@pytest.mark.parametrize("a_over_kt,h", [(A_KT, H), (0.5, 1.0), (0.05, 1.0)])
def test_discrete_joint_cos_against_monte_carlo(a_over_kt, h):
    """The mean of 4e5 inverse-CDF samples within 4 standard errors (measured ≤ 1.02 s.e.)."""
    phi = sample_joint_angles(a_over_kt, h, 400_000, np.random.default_rng(7))
    c = np.cos(phi)
    se = c.std() / math.sqrt(c.size)
    assert abs(c.mean() - stats.discrete_joint_cos(a_over_kt, h)) < 4 * se


@pytest.mark.parametrize("a_over_kt,h", [(A_KT, H), (0.5, 1.0), (0.05, 1.0)])
def test_discrete_joint_energy_against_monte_carlo(a_over_kt, h):
    """<(2A/h) tan²(φ/2)>/kT of 4e5 inverse-CDF joint samples within 4 SE of
    `discrete_joint_energy`; its small-h limit 1 − ε + O(ε²) (two quadratic
    degrees of freedom, ε = h kT/A)."""
    phi = sample_joint_angles(a_over_kt, h, 400_000, np.random.default_rng(8))
    e = (2.0 * a_over_kt / h) * np.tan(phi / 2) ** 2
    se = e.std() / math.sqrt(e.size)
    assert abs(e.mean() - stats.discrete_joint_energy(a_over_kt, h)) < 4 * se
    for eps in (1e-3, 1e-2):
        assert abs(stats.discrete_joint_energy(1.0, eps) - (1 - eps)) < 3 * eps ** 2


def test_matched_bending_stiffness_root():
    """A_h solves <cos φ>(A_h/kT, h) = e^(−h/Lp) to round-off, scales with kT·Lp,
    and is refused for non-positive input."""
    for lp, h, kt in ((1.0, 1 / 3, 1.0), (2.0, 0.1, 0.5), (50.0, 5.0, 4.1)):
        a = stats.matched_bending_stiffness(lp, h, kt)
        assert stats.discrete_joint_cos(a / kt, h) == pytest.approx(math.exp(-h / lp), rel=1e-12)
        assert a < lp * kt
    assert stats.matched_bending_stiffness(2.0, 0.2, 3.0) == pytest.approx(
        3.0 * 2.0 * stats.matched_bending_stiffness(1.0, 0.1, 1.0), rel=1e-12)
    with pytest.raises(ValueError):
        stats.matched_bending_stiffness(1.0, 0.0, 1.0)


@pytest.mark.parametrize("n,c", [(1, 0.7), (2, 0.3), (7, -0.4), (50, 0.95), (40, 0.9995), (30, 1.0), (25, 0.0)])
def test_discrete_r2_against_the_double_sum(n, c):
    i = np.arange(n)
    brute = 0.3 ** 2 * np.sum(float(c) ** np.abs(i[:, None] - i[None, :]))
    assert stats.discrete_R2(n, 0.3, c) == pytest.approx(brute, rel=1e-12)


def test_discrete_r2_tends_to_kratky_porod():
    """c = exp(−h/Lp), h = L/n: h² Σ c^|i−j| → the continuum <R²>, second order in h: the excess is
    g·L h²/(6 Lp) with g from 1 (L ≫ Lp; coth(h/2Lp) = 2Lp/h + h/6Lp) to 2 (L ≪ Lp); measured g = 1.04
    (L/Lp = 27), 1.32 (3), 1.88 (1/4), 2.00 (1/100), the same at n = 1e3 and 1e4 to 4 digits."""
    for L, lp in ((3.0, 1.0), (0.5, 2.0), (40.0, 1.5), (0.01, 1.0)):
        for n in (1000, 10_000):
            h = L / n
            excess = stats.discrete_R2(n, h, math.exp(-h / lp)) - stats.kratky_porod_R2(L, lp)
            g = excess / (L * h * h / (6 * lp))
            assert 0.99 < g < 2.01, (L, lp, n, g)


def test_kratky_porod_limits():
    lp = 2.0
    assert stats.kratky_porod_R2(1e-6 * lp, lp) == pytest.approx((1e-6 * lp) ** 2, rel=1e-6)   # rod
    assert stats.kratky_porod_R2(1e-12 * lp, lp) == pytest.approx((1e-12 * lp) ** 2, rel=1e-9)  # no cancellation
    assert stats.kratky_porod_R2(1e7 * lp, lp) == pytest.approx(2 * lp * 1e7 * lp, rel=1e-6)   # coil
    assert stats.kratky_porod_R2(lp, lp) == pytest.approx(2 * lp ** 2 / math.e, rel=1e-14)      # y = 1: 2Lp²/e
    arr = stats.kratky_porod_R2(np.array([1e-4, 1e-3, 1e-2, 1.0]), 1.0)
    assert np.all(np.diff(arr) > 0) and arr.shape == (4,)


def test_marko_siggia_round_trip_and_limits():
    lp, kt = 1.7, 0.3
    z = np.concatenate([np.linspace(0.0, 0.99, 100), [0.999, 1 - 1e-6, 1 - 1e-9]])
    f = stats.marko_siggia_force(z, lp, kt)
    assert np.all(np.diff(f) > 0)
    back = stats.marko_siggia_extension(f, lp, kt)
    assert np.allclose(back, z, rtol=0, atol=1e-12)
    assert stats.marko_siggia_extension(0.0, lp, kt) == 0.0
    # low force: the linear (entropic spring) regime f = (3/2)(kT/Lp) z
    assert stats.marko_siggia_force(1e-6, lp, kt) == pytest.approx(1.5 * kt / lp * 1e-6, rel=1e-5)
    # high force: 1 − z ≈ (1/2) sqrt(kT/(f Lp))
    big = 1e8
    assert 1 - stats.marko_siggia_extension(big, lp, kt) == pytest.approx(0.5 * math.sqrt(kt / (big * lp)), rel=1e-3)
    with pytest.raises(ValueError):
        stats.marko_siggia_force(1.0, lp, kt)
    with pytest.raises(ValueError):
        stats.marko_siggia_extension(-1.0, lp, kt)


def test_twist_variance_open_formula_and_monte_carlo():
    n, h, kt, c = 21, 0.25, 0.7, 1.3
    disc, cont = stats.twist_variance_open(n, h, kt, c)
    assert disc == pytest.approx((n - 2) * h * kt / (4 * math.pi ** 2 * c), rel=1e-15)
    assert cont == pytest.approx((n - 1) * h * kt / (4 * math.pi ** 2 * c), rel=1e-15)
    # Tw = trapezoid ∫ω ds / 2π, ends held at ω0 = 0, interior ω ~ N(0, kT/(C h)): 1e5 samples, within
    # 2% (4 s.e. of a variance: 4 sqrt(2/1e5) = 1.8%)
    rng = np.random.default_rng(5)
    om = np.zeros((100_000, n))
    om[:, 1:-1] = rng.normal(0.0, math.sqrt(kt / (c * h)), (100_000, n - 2))
    tw = np.sum(0.5 * (om[:, 1:] + om[:, :-1]) * h, axis=1) / (2 * math.pi)
    assert tw.var() == pytest.approx(disc, rel=0.02)


def test_rod_block_mean_pools_independent_rods():
    """Eight independent AR(1) rods (ρ = 0.9, 20 000 samples each): the pooled
    block error over 5 blocks × 8 rods finds the true s.e. of the grand mean,
    σ/√(rods·n)·√((1+ρ)/(1−ρ)), within a factor 1.4 (40 block means: ±11%
    scatter); the mean is the plain mean of all samples."""
    rng = np.random.default_rng(4)
    n, rods, rho = 20_000, 8, 0.9
    e = rng.normal(size=(n, rods)) * math.sqrt(1 - rho ** 2)
    y = np.empty((n, rods))
    y[0] = rng.normal(size=rods)
    for i in range(1, n):
        y[i] = rho * y[i - 1] + e[i]
    true_se = 1.0 / math.sqrt(n * rods) * math.sqrt((1 + rho) / (1 - rho))
    mean, se = stats.rod_block_mean(y)
    assert mean == pytest.approx(y.mean(), rel=1e-12)
    assert true_se / 1.4 < se < 1.4 * true_se
    with pytest.raises(ValueError):
        stats.rod_block_mean(y[:3])


def test_block_mean_on_a_correlated_series():
    """AR(1), ρ = 0.9 (τ ≈ 10 samples): the block error finds the true s.e. of the mean,
    σ/√n·√((1+ρ)/(1−ρ)), within a factor 1.6 (10 blocks: ±24% scatter); the naive one is √19 too small."""
    rng = np.random.default_rng(9)
    n, rho = 100_000, 0.9
    e = rng.normal(size=n) * math.sqrt(1 - rho ** 2)
    y = np.empty(n)
    y[0] = rng.normal()
    for i in range(1, n):
        y[i] = rho * y[i - 1] + e[i]
    true_se = 1.0 / math.sqrt(n) * math.sqrt((1 + rho) / (1 - rho))
    mean, se = stats.block_mean(y, 10)
    assert mean == pytest.approx(y.mean(), rel=1e-12)
    assert true_se / 1.6 < se < 1.6 * true_se
    assert abs(mean) < 4 * true_se
    m2, se2 = stats.block_mean(np.stack([y, 2 * y], axis=1), 10)   # elementwise over further axes
    assert np.allclose(se2, [se, 2 * se]) and np.allclose(m2, [mean, 2 * mean])
    assert math.isnan(stats.block_mean([1.0], 10)[1])


# --------------------------------------------------------------------------- measured statistics


def test_tangent_correlation_recovers_c_to_the_k(chains):
    """The sampled chain has <t_i·t_{i+k}> = c^k exactly: every k ≤ 25 within 4 block s.e. (measured max
    1.0 s.e.), and the block s.e. of C_1 is the true σ/√(F(E−1)) within a factor 1.6."""
    k, c, se = stats.tangent_correlation(chains, closed=False)
    cj = stats.discrete_joint_cos(A_KT, H)
    assert k.tolist() == list(range(N_EDGES)) and c[0] == pytest.approx(1.0, abs=1e-14)
    dev = np.abs(c[1:26] - cj ** k[1:26]) / se[1:26]
    assert dev.max() < 4.0, dev.max()
    phi_sd = np.std(np.cos(sample_joint_angles(A_KT, H, 200_000, np.random.default_rng(1))))
    true_se1 = phi_sd / math.sqrt(N_FRAMES * (N_EDGES - 1))
    assert true_se1 / 1.6 < se[1] < 1.6 * true_se1


def test_persistence_length_recovers_the_discrete_lp(chains):
    """Fit and per-joint estimates equal Lp_eff = −h/ln c (5.688 here, A/kT = 5) within 4 block s.e.;
    the O(h) gap to A/kT is resolved (measured 7 s.e.)."""
    fit = stats.persistence_length(chains, closed=False)
    lp_eff = stats.discrete_persistence_length(A_KT, H)
    assert fit.h == pytest.approx(H, rel=1e-12)
    cj = stats.discrete_joint_cos(A_KT, H)
    assert fit.kmax == int(math.floor(math.log(0.2) / math.log(cj))) or abs(cj ** fit.kmax - 0.2) < 0.02
    assert 0 < fit.lp_err < 0.05 * lp_eff and 0 < fit.lp_joint_err < 0.05 * lp_eff
    assert abs(fit.lp - lp_eff) < 4 * fit.lp_err, (fit, lp_eff)
    assert abs(fit.lp_joint - lp_eff) < 4 * fit.lp_joint_err, (fit, lp_eff)
    assert abs(fit.lp - A_KT) > 5 * fit.lp_err            # the discrete reference matters at h = Lp/10
    f5 = stats.persistence_length(chains, closed=False, kmax=5)
    assert f5.kmax == 5 and abs(f5.lp - lp_eff) < 4 * f5.lp_err


def test_end_to_end_matches_the_discrete_chain(chains):
    """<R²> over 400 independent chains against h² Σ c^|i−j| within 4 block s.e. (measured 0.6 s.e.)."""
    r2 = stats.end_to_end_sq(chains)
    assert r2.shape == (N_FRAMES,)
    mean, se = stats.block_mean(r2)
    ref = stats.discrete_R2(N_EDGES, H, stats.discrete_joint_cos(A_KT, H))
    assert abs(mean - ref) < 4 * se, (mean, se, ref)
    with pytest.raises(UserError, match="open-rod statistic"):
        stats.end_to_end_sq(chains, closed=True)


def test_closed_ring_cyclic_correlation():
    """A regular N-gon: C_k = cos(2πk/N) for k = 0 .. N/2 (cyclic pairs, the closing edge included)."""
    x = ring(40, f=3)
    k, c, se = stats.tangent_correlation(x, closed=True)
    assert k.tolist() == list(range(21))
    assert np.allclose(c, np.cos(2 * math.pi * k / 40), atol=1e-13)
    assert np.all(se < 1e-13)
    assert stats.edge_tangents(x, closed=True).shape == (3, 40, 3)


def test_load_frames_open_closed_and_t_eq(tmp_path, chains):
    out = write_output(tmp_path / "open", chains[:20], closed=False)
    t, x, closed = stats.load_frames(out, t_eq=1.0)
    assert closed is False and x.dtype == np.float64
    assert t.tolist() == [0.25 * k for k in range(4, 20)]
    assert np.array_equal(x, chains[4:20])
    out2 = write_output(tmp_path / "closed", ring(24, f=5, noise=0.01), closed=True)
    t2, x2, closed2 = stats.load_frames(out2)
    assert closed2 is True and x2.shape == (5, 24, 3)
    with pytest.raises(stats.NoFramesError, match="t_eq = 100"):
        stats.load_frames(out2, t_eq=100)


def test_histograms_of_the_diagnostics(tmp_path, chains):
    out = write_output(tmp_path / "h", chains[:24], closed=False)
    from taichirod.output import read_diagnostics

    d = read_diagnostics(out / "diagnostics.csv")
    hs = stats.histograms(out, t_eq=5.0, bins=15)
    sel = d["t"] >= 5.0
    for col in ("Tw", "Wr"):
        edges, counts, mean, var = hs[col]
        assert len(edges) == 16 and counts.sum() == sel.sum() == 4
        assert mean == pytest.approx(d[col][sel].mean(), rel=1e-14)
        assert var == pytest.approx(d[col][sel].var(ddof=1), rel=1e-12)
    with pytest.raises(UserError, match="no 'nope' column"):
        stats.histograms(out, columns=("nope",))


# --------------------------------------------------------------------------- plots and the command line


def call(capsys, argv):
    capsys.readouterr()
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def assert_real_png(path: Path):
    from PIL import Image

    assert path.stat().st_size > 2000 and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(path) as im:
        grey = np.asarray(im.convert("L"), dtype=float)
    assert grey.shape[0] > 150 and grey.shape[1] > 200
    assert grey.std() > 10.0, grey.std()          # a blank figure has std 0
    assert (grey < 128).mean() > 0.005            # dark ink: text, points, bars


def test_plot_stats_writes_the_pngs(tmp_path, capsys, chains):
    """`plot OUT --stats` writes (only) the two statistics PNGs, with real pixels, and prints their paths."""
    out = write_output(tmp_path / "run", chains[:40], closed=False)
    code, printed, err = call(capsys, ["plot", str(out), "--stats", "--t-eq", "0.5", "--dpi", "50"])
    assert code == 0, err
    names = ("tangent_correlation.png", "twist_writhe_hist.png")
    assert printed.splitlines() == [str(out / n) for n in names]
    for n in names:
        assert_real_png(out / n)
    assert not (out / "energy.png").exists()


def test_make_stats_plots_closed_rod(tmp_path):
    from taichirod.plots import make_stats_plots

    out = write_output(tmp_path / "ring", ring(32, f=12, noise=0.02), closed=True)
    paths = make_stats_plots(out, t_eq=0.5, dpi=50)
    assert paths == [out / "tangent_correlation.png", out / "twist_writhe_hist.png"]
    for p in paths:
        assert_real_png(p)


def test_plot_stats_refuses_bad_input_in_one_line(tmp_path, capsys, chains):
    out = write_output(tmp_path / "run", chains[:8], closed=False)   # frames at t = 0 .. 1.75
    cases = [
        (["--stats", "--t-eq", "5"], "--t-eq 5: no frames"),
        (["--t-eq", "1"], "--t-eq 1: only with --stats"),
        (["--stats", "--t-eq", "nan"], "--t-eq nan"),
    ]
    for extra, needle in cases:
        code, printed, err = call(capsys, ["plot", str(out), *extra])
        assert code == 2 and printed == "" and len(err.splitlines()) == 1, (extra, err)
        assert needle in err and "Traceback" not in err
    assert not any((out / n).exists() for n in ("tangent_correlation.png", "twist_writhe_hist.png"))
    # a folder with diagnostics.csv but no frames (no PVD index)
    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / "diagnostics.csv").write_text((out / "diagnostics.csv").read_text())
    code, printed, err = call(capsys, ["plot", str(bare), "--stats"])
    assert code == 2 and len(err.splitlines()) == 1 and "--stats" in err and "no <name>.pvd" in err, err
    assert list(bare.iterdir()) == [bare / "diagnostics.csv"]


def test_discrete_force_extension_limits():
    """The transfer-matrix ⟨z⟩ of the discrete chain under an end force: the
    linear response f⟨R²⟩/(3kT) at small force (1e-4), converged quadrature
    (1e-8), ⟨z⟩ < L and → L at large force."""
    n, h, a = 15, 2.0 / 15, 1.0
    r2 = stats.discrete_R2(n, h, stats.discrete_joint_cos(a, h))
    z = stats.discrete_force_extension(n, h, a, 0.01)
    assert abs(z / (0.01 * r2 / 3.0) - 1.0) < 1e-4
    fine = stats.discrete_force_extension(n, h, a, 1.0, n_theta=240, n_psi=384)
    assert abs(stats.discrete_force_extension(n, h, a, 1.0) / fine - 1.0) < 1e-8
    zs = [stats.discrete_force_extension(n, h, a, f) for f in (0.1, 1.0, 10.0, 100.0)]
    assert all(np.diff(zs) > 0) and zs[-1] < n * h and zs[-1] > 0.95 * n * h


def test_discrete_tether_extension_limits():
    """The tweezers tether (a held edge along ẑ, then n free edges, the last one aligned by the
    bead's potential K): without force or bead, ⟨z⟩ from the held edge's midpoint is
    h/2 + h Σ_{k=1}^{n} ⟨cos φ⟩^k (the joints are independent, the tangent correlation from the
    held edge ⟨cos φ⟩^k), to 1e-6 at f = 1e-7; the bead's alignment and then the force lengthen
    it (below the contour length); the quadrature converged to 1e-8."""
    n, h, a = 12, 0.2, 1.0
    c = stats.discrete_joint_cos(a, h)
    z0 = stats.discrete_force_extension(n, h, a, 1e-7, clamped_start=True)
    want = h / 2 + h * sum(c ** k for k in range(1, n + 1))
    assert abs(z0 / want - 1.0) < 1e-6, (z0, want)
    zk = stats.discrete_force_extension(n, h, a, 1e-7, clamped_start=True, end_alignment_over_kT=1e4)
    zf = stats.discrete_force_extension(n, h, a, 1.0, clamped_start=True, end_alignment_over_kT=1e4)
    assert z0 < zk < zf < h / 2 + n * h
    fine = stats.discrete_force_extension(n, h, a, 1.0, n_theta=240, n_psi=384, clamped_start=True,
                                          end_alignment_over_kT=50.0)
    assert abs(stats.discrete_force_extension(n, h, a, 1.0, clamped_start=True, end_alignment_over_kT=50.0)
               / fine - 1.0) < 1e-8
