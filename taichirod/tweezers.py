"""Reference values for magnetic-tweezers experiments on a twisted worm-like chain: the
stretched chain below buckling (the transverse fluctuations under a tension and a twisting
moment, Moroz & Nelson 1997) and the two-phase coexistence of a stretched and a plectonemic
phase after it (Marko 2007). Pure arithmetic; lengths in nm, forces in pN, moments in pN·nm,
kT in pN·nm (4.114 at 25 °C).

Stretched phase (leading order in kT/(A f), A and C the bending and twist persistence
lengths). A helical transverse mode of wavenumber k of a rod under tension f and twisting
moment M costs (kT A k⁴ ∓ M k³ + f k²)/2 per length; summing both senses to O(M²) is the
chain under the reduced tension f − M²/(4 kT A). Per length, the fluctuation free energy is
−f + √(kT f/A) at M = 0 (the extension 1 − ½√(kT/(A f))), its M² term
−kT M²/(8 (kT A)^{3/2} f^{1/2}), so that
    extension  z/L = 1 − ½·[A f/kT − (M/2kT)²]^{−1/2},
    writhe     Wr/Tw = (C/4A)·√(kT/(A f))   (Tw = L M/(2π kT C), the twist the moment holds),
and the linking number n = Tw + Wr gives M = kT C_s·2πn/L with the effective twist persistence
C_s = C/(1 + (C/4A)√(kT/(A f))) ≈ C[1 − (C/4A)√(kT/(A f))] (Moroz & Nelson 1997, PNAS 94:14418).

Two phases (Marko 2007, Phys. Rev. E 76:021926): free energies per length
    stretched  −g + kT C_s ω_s²/2,  g = f − √(kT f/A),
    plectoneme kT P ω_p²/2,          P the plectoneme's twist persistence (a parameter of the model),
with ω the linking number per length (×2π). At coexistence the moments are equal,
M* = kT C_s ω_s = kT P ω_p, and so are the Legendre transforms F − Mω, which gives
    M* = √(2 kT g P/(1 − P/C_s)),
and each further turn moves contour 2π/(ω_p − ω_s) into the plectoneme:
    dz/dn = −2π x_s/(ω_p − ω_s),  x_s = 1 − ½√(kT/(A f)),
from the turns n_s = L ω_s/2π at which the plectoneme starts (its end loop's cost left out)."""

from __future__ import annotations

import math
from dataclasses import dataclass


def _check(name: str, value: float) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name}: expected a positive finite number, got {value!r}")
    return float(value)


def writhe_fraction(A: float, C: float, f: float, kT: float) -> float:
    """Wr/Tw of the stretched chain below buckling: (C/4A)·√(kT/(A f))."""
    A, C, f, kT = (_check(n, v) for n, v in (("A", A), ("C", C), ("f", f), ("kT", kT)))
    return C / (4.0 * A) * math.sqrt(kT / (A * f))


def effective_twist_persistence(A: float, C: float, f: float, kT: float) -> float:
    """C_s = C/(1 + Wr/Tw): the twist persistence that relates the moment to the linking number."""
    return C / (1.0 + writhe_fraction(A, C, f, kT))


def stretched_moment(n: float, L: float, A: float, C: float, f: float, kT: float) -> float:
    """The twisting moment (pN·nm) of a stretched chain of length L turned n times."""
    return kT * effective_twist_persistence(A, C, f, kT) * 2.0 * math.pi * n / _check("L", L)


def stretched_extension(M: float, A: float, f: float, kT: float) -> float:
    """z/L of the stretched chain under the moment M: 1 − ½[A f/kT − (M/2kT)²]^{−1/2}
    (ValueError past Greenhill's moment 2√(kT A f), where the straight chain is unstable)."""
    A, f, kT = (_check(n, v) for n, v in (("A", A), ("f", f), ("kT", kT)))
    k2 = A * f / kT - (M / (2.0 * kT)) ** 2
    if k2 <= 0.0:
        raise ValueError(f"M = {M:g} pN nm: beyond Greenhill's moment {2.0 * math.sqrt(kT * A * f):g}")
    return 1.0 - 0.5 / math.sqrt(k2)


@dataclass(frozen=True)
class Coexistence:
    """The two-phase model's hat curve after buckling at one force."""
    moment: float          # M*, pN·nm: the plateau of the moment against the turns
    slope: float           # dz/dn, nm per turn (negative)
    turns_onset: float     # n_s: turns at which the plectoneme starts (end loop left out)
    omega_s: float         # linking number per length (×2π, 1/nm) of the stretched phase
    omega_p: float         # ... of the plectonemic phase
    g: float               # free energy per length of the stretched phase at M = 0, pN


def coexistence(L: float, A: float, C: float, P: float, f: float, kT: float) -> Coexistence:
    """Marko's two-phase coexistence (module docstring) for a chain of length L."""
    L, P = _check("L", L), _check("P", P)
    cs = effective_twist_persistence(A, C, f, kT)
    if P >= cs:
        raise ValueError(f"P = {P:g} nm: expected the plectoneme's twist persistence below the stretched "
                         f"phase's C_s = {cs:g} nm")
    g = f - math.sqrt(kT * f / A)
    m = math.sqrt(2.0 * kT * g * P / (1.0 - P / cs))
    ws, wp = m / (kT * cs), m / (kT * P)
    xs = 1.0 - 0.5 * math.sqrt(kT / (A * f))
    return Coexistence(moment=m, slope=-2.0 * math.pi * xs / (wp - ws), turns_onset=L * ws / (2.0 * math.pi),
                       omega_s=ws, omega_p=wp, g=g)


def plectoneme_persistence(moment: float, A: float, C: float, f: float, kT: float) -> float:
    """The P at which the two-phase model's plateau is `moment` (the inverse of `coexistence`'s M*)."""
    cs = effective_twist_persistence(A, C, f, kT)
    g = f - math.sqrt(kT * f / A)
    m2 = _check("moment", moment) ** 2
    return m2 / (2.0 * kT * g + m2 / cs)
