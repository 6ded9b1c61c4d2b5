"""The magnetic-tweezers reference values (`taichirod.tweezers`): the stretched chain's writhe
and extension under a twisting moment against the mode sum they come from, and the two-phase
coexistence against its own conditions. (The simulated tether against them:
benchmarks/bench_tweezers.py and the slow test in tests/test_ends.py.)"""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from taichirod import tweezers as tz

KT = 4.114          # pN nm at 25 °C
A, C = 50.0, 100.0  # nm


def _mode_free_energy(M, f):
    """kT·Σ over both helical senses ∫₀^∞ dk/2π [ln(B k⁴ ∓ M k³ + f k²) − ln(B k⁴ + f k²)], B = kT A:
    the transverse fluctuations' free energy per length relative to M = 0 (w = x + iy: one complex
    mode per wavenumber k of either sign, kT ln λ_k each; the sign of k is the helix's sense)."""
    B = KT * A

    def integrand(k):
        a = B * k ** 4 + f * k ** 2
        return math.log1p(-M * k ** 3 / a) + math.log1p(M * k ** 3 / a)

    val, _ = quad(integrand, 0.0, math.inf, limit=400)
    return KT * val / (2.0 * math.pi)


@pytest.mark.parametrize("f", [0.5, 1.0, 2.0])
def test_writhe_fraction_is_the_mode_sums_second_order_term(f):
    """−∂F/∂M at small M from the two-sense mode sum, numerically, equals the writhe per length
    2π·Wr/L = M kT/(4(kT A)^{3/2} f^{1/2}) behind Wr/Tw = (C/4A)√(kT/(A f)), to 1e-3 (the O(M⁴)
    terms are of relative size (M/M_Greenhill)² = 1e-4 here)."""
    m_g = 2.0 * math.sqrt(KT * A * f)
    M = 0.01 * m_g
    d = 1e-3 * M
    dF = (_mode_free_energy(M + d, f) - _mode_free_energy(M - d, f)) / (2 * d)
    wr_per_len = -dF / (2.0 * math.pi)
    tw_per_len = M / (2.0 * math.pi * KT * C)
    assert wr_per_len / tw_per_len == pytest.approx(tz.writhe_fraction(A, C, f, KT), rel=1e-3)
    assert tz.writhe_fraction(A, C, 1.0, KT) == pytest.approx(0.5 * math.sqrt(KT / 50.0), rel=1e-12)


def test_extension_under_a_moment_is_the_reduced_tension():
    """z/L = −∂F/∂f + 1 with F the full mode free energy: the moment lowers the extension as the
    reduced tension f − M²/(4kT A) would (checked numerically at M = 0.3 M_Greenhill, 1e-3), and
    vanishes past Greenhill's moment with a clear error."""
    f = 1.0
    B = KT * A
    m = 0.3 * 2.0 * math.sqrt(KT * A * f)

    def dF_df(M):       # ∂F/∂f of the full (both senses) transverse free energy, per length
        val, _ = quad(lambda k: sum(k ** 2 / (B * k ** 4 + s * M * k ** 3 + f * k ** 2) for s in (-1, 1)),
                      0.0, math.inf, limit=400)
        return KT * val / (2.0 * math.pi)

    z_num = 1.0 - dF_df(m)
    assert z_num == pytest.approx(tz.stretched_extension(m, A, f, KT), rel=1e-3)
    assert tz.stretched_extension(0.0, A, f, KT) == pytest.approx(1.0 - 0.5 * math.sqrt(KT / (A * f)), rel=1e-12)
    with pytest.raises(ValueError, match="Greenhill"):
        tz.stretched_extension(1.01 * 2.0 * math.sqrt(KT * A * f), A, f, KT)


@pytest.mark.parametrize("f", [0.5, 1.0, 2.0])
def test_coexistence_holds_its_two_conditions(f):
    """The plateau moment and the two phases' linking densities: equal moments
    kT C_s ω_s = kT P ω_p = M*, equal Legendre transforms F − Mω, to round-off; the slope is the
    stretched phase's extension lost per turn; P is recovered from M*."""
    L, P = 1000.0, 24.0
    co = tz.coexistence(L, A, C, P, f, KT)
    cs = tz.effective_twist_persistence(A, C, f, KT)
    assert KT * cs * co.omega_s == pytest.approx(co.moment, rel=1e-13)
    assert KT * P * co.omega_p == pytest.approx(co.moment, rel=1e-13)
    fs = -co.g + 0.5 * KT * cs * co.omega_s ** 2 - co.moment * co.omega_s
    fp = 0.5 * KT * P * co.omega_p ** 2 - co.moment * co.omega_p
    assert fs == pytest.approx(fp, rel=1e-12, abs=1e-12)
    xs = 1.0 - 0.5 * math.sqrt(KT / (A * f))
    dn = 2.0 * math.pi / (co.omega_p - co.omega_s) / L       # one turn moves this fraction of L
    assert co.slope == pytest.approx(-xs * dn * L, rel=1e-13)
    assert co.turns_onset == pytest.approx(co.moment * L / (2 * math.pi * KT * cs), rel=1e-13)
    assert tz.plectoneme_persistence(co.moment, A, C, f, KT) == pytest.approx(P, rel=1e-12)
    with pytest.raises(ValueError, match="P"):
        tz.coexistence(L, A, C, 2 * cs, f, KT)
    with pytest.raises(ValueError, match="f"):
        tz.writhe_fraction(A, C, -1.0, KT)
    assert np.isfinite(co.moment) and co.slope < 0
