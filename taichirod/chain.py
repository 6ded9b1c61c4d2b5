"""The discrete worm-like chain's exact joint statistics (numpy only).

One joint of the rod's grid (edges of length h, bending energy (A/2h)|κb|² per vertex,
|κb| = 2 tan(φ/2)) in the stiff ensemble has the density ∝ exp(−β tan²(φ/2)) sin φ,
β = 2A/(h kT). Its moments come from two Laplace integrals by graded Gauss–Legendre panels.

Used by the scene (`thermal.match_persistence`: the grid's renormalised bending stiffness,
`Scene.bending_stiffness`) and by `stats` (the exact references of a thermal run), so it sits
in the configuration layer, below both.
"""

from __future__ import annotations

import functools
import math

import numpy as np

_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)


def graded_panels(beta: float):
    """Nodes v = βw and weights e^{-v}·dv of composite 24-point Gauss-Legendre on 80 geometrically
    graded panels in v from 1e-8 min(1, β) to v = 60 (the tail beyond is < 1e-26 of the integrals)
    and one panel [0, 1e-8 min(1, β)]: the quadrature of ∫_0^∞ e^{-βw} g(w) dw = ∫ e^{-v} g(v/β) dv/β."""
    s = min(1.0, beta)
    brk = np.concatenate([[0.0], np.geomspace(1e-8 * s, 60.0, 80)])
    a, b = brk[:-1, None], brk[1:, None]
    v = 0.5 * (b - a) * _GL_X[None] + 0.5 * (b + a)
    return v, np.exp(-v) * 0.5 * (b - a) * _GL_W[None]


def laplace_pair(beta: float):
    """β·(N, D), N = ∫_0^∞ e^{-βw} (1-w)/(1+w)^3 dw, D = ∫_0^∞ e^{-βw} /(1+w)^2 dw (`graded_panels`)."""
    v, ew = graded_panels(beta)
    w = v / beta
    n = float(np.sum(ew * (1 - w) / (1 + w) ** 3))
    d = float(np.sum(ew / (1 + w) ** 2))
    return n, d


def discrete_joint_cos(A_over_kT: float, h: float) -> float:
    """<cos phi> of one joint of the discrete chain in the stiff ensemble.

    With the joint energy (2A/h) tan^2(phi/2) and density ∝ exp(-β tan^2(phi/2)) sin(phi),
    β = 2 A / (h kT), the substitution w = tan^2(phi/2) (cos phi = (1-w)/(1+w),
    sin phi dphi = 2 dw/(1+w)^2) maps [0, pi) to [0, ∞) with a smooth integrand:

        <cos phi> = ∫ e^{-βw} (1-w)/(1+w)^3 dw / ∫ e^{-βw} /(1+w)^2 dw
                  = 1/D - 1 - β,   D = 1 - β e^β E_1(β),

    computed by composite Gauss-Legendre quadrature (relative accuracy ~1e-14; the phi -> pi end,
    where tan blows up and the weight vanishes, is w -> ∞ and needs no special care). Limits:
    β -> 0 gives 0 (isotropic joint); small h (ε = h kT / A -> 0)

        <cos phi> = 1 - ε + 2 ε^2 - 5.5 ε^3 + O(ε^4).
    """
    a, h = float(A_over_kT), float(h)
    if not (a > 0 and h > 0) or not math.isfinite(a / h):
        raise ValueError(f"discrete_joint_cos: expected A/kT > 0 and h > 0, got {a}, {h}")
    beta = 2.0 * a / h
    n, d = laplace_pair(beta)
    return n / d


def discrete_joint_energy(A_over_kT: float, h: float) -> float:
    """<E_joint>/kT of one joint of the discrete chain in the stiff ensemble, E_joint = (2A/h) tan^2(phi/2)
    (the bending energy (A/2h)|κb|^2 of one vertex): with β = 2A/(h kT) and w = tan^2(phi/2),

        <E_joint>/kT = β <w> = β ∫ w e^{-βw} /(1+w)^2 dw / ∫ e^{-βw} /(1+w)^2 dw,

    by the same graded Gauss–Legendre panels as `discrete_joint_cos`. Limits: 1 - ε + O(ε^2) with
    ε = h kT/A (two quadratic degrees of freedom, kT/2 each, as h -> 0); -> 0 like β ln(1/β) as β -> 0."""
    a, h = float(A_over_kT), float(h)
    if not (a > 0 and h > 0) or not math.isfinite(a / h):
        raise ValueError(f"discrete_joint_energy: expected A/kT > 0 and h > 0, got {a}, {h}")
    beta = 2.0 * a / h
    v, ew = graded_panels(beta)
    w = v / beta
    return float(np.sum(ew * v / (1 + w) ** 2) / np.sum(ew / (1 + w) ** 2))


def discrete_persistence_length(A_over_kT: float, h: float) -> float:
    """The discrete chain's effective persistence length Lp_eff = -h / ln<cos phi>, the decay length
    of C_k = <cos phi>^k in arclength s = k h; Lp_eff = (A/kT) (1 + 1.5 ε + O(ε^2)), ε = h kT/A."""
    c = discrete_joint_cos(A_over_kT, h)
    return -float(h) / math.log(c)


@functools.lru_cache(maxsize=256)         # a scene asks for it at every diagnostics row
def matched_bending_stiffness(lp: float, h: float, kT: float) -> float:
    """The grid's bending stiffness A_h that gives the discrete chain (stiff ensemble, edge h) the
    continuum worm-like chain's tangent correlation e^{-s/Lp} at every s = k h: the root of
    discrete_joint_cos(A_h/kT, h) = e^{-h/Lp} (the joints are independent, so C_k = <cos phi>^k).

    The discrete chain's own decay length is (A/kT)(1 + 1.5 h kT/A + ...), so A_h < A:
    A_h/A = 0.626, 0.751, 0.864, 0.929 at h = Lp/3, Lp/5, Lp/10, Lp/20, and -> 1 as h -> 0.
    This is the renormalisation of discrete worm-like-chain Brownian dynamics (the bending
    constant chosen to give the chain the persistence length, as in Vologodskii's and
    Klenin–Langowski's models). Bisection in log A_h to 1e-13 relative."""
    lp, h, kT = float(lp), float(h), float(kT)
    if not (lp > 0 and h > 0 and kT > 0) or not math.isfinite(lp / h):
        raise ValueError(f"matched_bending_stiffness: expected Lp > 0, h > 0, kT > 0, got {lp}, {h}, {kT}")
    target = math.exp(-h / lp)
    lo, hi = math.log(1e-8 * lp), math.log(lp)          # <cos phi>(A_h = Lp kT) > target: the root is below
    if discrete_joint_cos(math.exp(lo), h) > target:
        raise ValueError(f"matched_bending_stiffness: no grid stiffness gives <cos phi> = e^(-h/Lp) at "
                         f"h/Lp = {h / lp:.3g}")
    while hi - lo > 1e-13:
        mid = 0.5 * (lo + hi)
        if discrete_joint_cos(math.exp(mid), h) > target:
            hi = mid
        else:
            lo = mid
    return kT * math.exp(0.5 * (lo + hi))
