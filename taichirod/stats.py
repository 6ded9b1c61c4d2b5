"""Equilibrium statistics of thermal runs, from a run's output folder alone.

Everything here is numpy (f64); the references are exact for the discrete chain the
integrators sample, not only for its continuum limit.

Measured quantities
-------------------
  load_frames(out, t_eq)           centrelines x_i(t) of the frames with t >= t_eq, shape (F, N, 3),
                                   and whether the rod is closed;
  tangent_correlation(frames, c)   C_k = <t_i . t_{i+k}> over edges i and frames, with a block-averaged
                                   standard error;
  persistence_length(frames, c)    Lp from C_k = exp(-k h / Lp), and the per-joint -h / ln<cos phi>;
  end_to_end_sq(frames)            R^2 = |x_{N-1} - x_0|^2 per frame (open rods);
  histograms(out, t_eq)            histograms, means and variances of diagnostics.csv columns (Tw, Wr);
  block_mean(series, nblocks)      mean and block-averaged standard error of a correlated time series.

Exact references (discrete chain, "stiff" ensemble)
---------------------------------------------------
The rod has edges of length h and bending energy, per interior vertex, (A / 2h) |kb|^2 with
|kb| = 2 tan(phi / 2), phi the turning angle between consecutive edges. In the *stiff* ensemble
(the edge-length constraints act like infinitely stiff springs, so the edge directions carry
their full solid-angle measure) the joints of an open rod with free ends are independent and
each angle has the density

    p(phi) ∝ exp(-(2A / (h kT)) tan^2(phi/2)) sin(phi),   0 <= phi < pi.

The chain is then a Markov chain of unit tangents with isotropic steps, so exactly

    <t_i . t_{i+k}> = c^k,   c = <cos phi> = discrete_joint_cos(A/kT, h),

and the tangent correlation decays with the *effective* persistence length
Lp_eff = -h / ln c = A/kT (1 + 3h/(2 A/kT) + ...), not A/kT itself (see discrete_persistence_length).

  discrete_joint_cos(A_over_kT, h)     <cos phi> by quadrature;
  discrete_persistence_length(A/kT, h) -h / ln<cos phi>;
  discrete_R2(n_edges, h, c)           <R^2> = h^2 sum_{i,j} c^|i-j|, closed form;
  kratky_porod_R2(L, Lp)               continuum worm-like chain <R^2>;
  twist_variance_open(n_nodes, h, kT)  Var(Tw) of an open rod with held end vertices;
  marko_siggia_force / _extension      the worm-like chain force-extension interpolation and its inverse.

Closed rods: tangents, C_k (cyclic separations k <= n/2) and Tw/Wr histograms are measured the
same way, but the ring closure couples the joints, so the references above (and the exponential
fit) are only approximate there (good for Lp << L); R^2 is refused.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .chain import (discrete_joint_cos, discrete_joint_energy, discrete_persistence_length,  # noqa: F401 - re-exported
                    matched_bending_stiffness)
from .errors import UserError
from .results import load_diagnostics, load_run

__all__ = [
    "NoFramesError", "load_frames", "edge_tangents", "tangent_correlation", "persistence_length",
    "PersistenceFit", "end_to_end_sq", "block_mean", "histograms", "Histogram",
    "discrete_joint_cos", "discrete_persistence_length", "discrete_R2", "kratky_porod_R2",
    "twist_variance_open", "marko_siggia_force", "marko_siggia_extension",
]

DEFAULT_NBLOCKS = 10
FIT_THRESHOLD = 0.2


# --------------------------------------------------------------------------- reading


class NoFramesError(UserError):
    """No frame (or diagnostics row) at t >= t_eq; `t_eq`, `where` and `span` let a caller (the
    CLI) reword the message for its own option name."""

    def __init__(self, t_eq: float, where: str, span: str):
        self.t_eq, self.where, self.span = t_eq, where, span
        super().__init__(f"t_eq = {t_eq:g}: no {where} at t >= {t_eq:g} ({span})")


def load_frames(out, t_eq: float = 0.0):
    """(times (F,), positions (F, N, 3) f64, closed) of the frames of OUT's VTU series with t >= t_eq.

    `closed` comes from the frames' VTK line cells (a closed rod has as many edges as nodes, the
    closing edge N-1 -> 0 included; an open one N - 1) and is checked against `rod.topology` of
    OUT/scene.toml when the folder has one. Raises UserError (one line) when OUT is not an output
    folder, no frame has t >= t_eq, or the node count changes between the frames (a growing or
    regridded rod: these statistics need one fixed discretisation)."""
    t_eq = float(t_eq)
    if math.isnan(t_eq):
        raise UserError("t_eq: expected a number, got nan")
    run = load_run(out)
    idx = [k for k, t in enumerate(run.times) if t >= t_eq]
    if not idx:
        raise NoFramesError(t_eq, f"frames in {run.out}",
                            f"its {len(run)} frame(s) span t = {run.times[0]:g} .. {run.times[-1]:g}")
    times, xs, closed = [], [], None
    for f in run.frames(arrays=[], indices=idx):
        if closed is None:
            closed = f.closed
        elif f.closed != closed:
            raise UserError(f"{run.out}: frame at t = {f.t:g} is {'closed' if f.closed else 'open'}, "
                            f"the first frame is not")
        if xs and len(f.points) != len(xs[0]):
            raise UserError(f"{run.out}: the node count changes between frames ({len(xs[0])} -> {len(f.points)} "
                            f"at t = {f.t:g}; a growing or regridded rod): these statistics need a fixed "
                            f"node count (choose t_eq after the last change)")
        times.append(f.t)
        xs.append(np.asarray(f.points, dtype=np.float64))
    topo = (run.scene.get("rod") or {}).get("topology") if isinstance(run.scene.get("rod"), dict) else None
    if topo in ("open", "closed") and (topo == "closed") != closed:
        raise UserError(f"{run.out}: scene.toml says rod.topology = {topo!r} but the frames are "
                        f"{'closed' if closed else 'open'}")
    return np.asarray(times, dtype=np.float64), np.stack(xs), bool(closed)


def _frames(frames) -> np.ndarray:
    x = np.asarray(frames, dtype=np.float64)
    if x.ndim == 2:
        x = x[None]
    if x.ndim != 3 or x.shape[2] != 3 or x.shape[1] < 2:
        raise ValueError(f"frames: expected positions of shape (F, N, 3) with N >= 2, got {x.shape}")
    return x


def edge_tangents(frames, closed: bool) -> np.ndarray:
    """Unit edge tangents t_i = (x_{i+1} - x_i) / |x_{i+1} - x_i|, shape (F, E, 3):
    E = N - 1 for an open rod, E = N for a closed one (edge N-1 -> 0 last)."""
    x = _frames(frames)
    e = (np.roll(x, -1, axis=1) - x) if closed else np.diff(x, axis=1)
    return e / np.linalg.norm(e, axis=2, keepdims=True)


def _edge_length(frames, closed: bool) -> float:
    x = _frames(frames)
    e = (np.roll(x, -1, axis=1) - x) if closed else np.diff(x, axis=1)
    return float(np.linalg.norm(e, axis=2).mean())


# --------------------------------------------------------------------------- time series


def block_mean(series, nblocks: int = DEFAULT_NBLOCKS):
    """(mean, standard error) of a time series whose samples are correlated in time.

    The series (axis 0 is time; further axes are handled elementwise) is cut into `nblocks`
    contiguous blocks of m = F // nblocks samples (the first F mod nblocks samples only enter the
    mean), and

        mean = (1/F) sum_f y_f,     SE = std(block means, ddof=1) / sqrt(nblocks).

    The block means are nearly independent once a block is much longer than the correlation time
    of y, so SE is then honest even though neighbouring samples are not independent (with
    independent samples it is the ordinary sigma/sqrt(F) estimate, noisier). Check that SE does
    not grow when nblocks is lowered. nblocks is clipped to F; with F < 2 the SE is NaN."""
    y = np.asarray(series, dtype=np.float64)
    if y.ndim == 0 or y.shape[0] == 0:
        raise ValueError("block_mean: empty series")
    f = y.shape[0]
    mean = y.mean(axis=0)
    nb = min(int(nblocks), f)
    if nb < 2:
        return mean, np.full_like(mean, np.nan) if np.ndim(mean) else math.nan
    m = f // nb
    blocks = y[f - nb * m:].reshape((nb, m) + y.shape[1:]).mean(axis=1)
    se = blocks.std(axis=0, ddof=1) / math.sqrt(nb)
    return mean, se


def rod_block_mean(series, nblocks: int = 5):
    """(mean, standard error) of per-rod time series y (time, rods) from rods
    with independent noise streams: each rod's series is cut into `nblocks`
    contiguous blocks (the first F mod nblocks samples only enter the mean),
    and SE = std(all rods' block means, ddof=1)/sqrt(nblocks·rods)."""
    y = np.asarray(series, dtype=np.float64)
    if y.ndim != 2 or y.shape[0] < nblocks:
        raise ValueError("rod_block_mean: expected a (time, rods) series with at least nblocks samples")
    m = y.shape[0] // nblocks
    b = y[y.shape[0] - nblocks * m:].reshape(nblocks, m, -1).mean(axis=1).ravel()
    return float(y.mean()), float(b.std(ddof=1) / math.sqrt(b.size))


def _per_block(y: np.ndarray, nblocks: int) -> np.ndarray:
    """The block means of block_mean (nb, ...), or y itself when it has fewer than 2 samples."""
    f = y.shape[0]
    nb = min(int(nblocks), f)
    if nb < 2:
        return y.mean(axis=0, keepdims=True)
    m = f // nb
    return y[f - nb * m:].reshape((nb, m) + y.shape[1:]).mean(axis=1)


# --------------------------------------------------------------------------- tangent correlations


def _frame_correlations(frames, closed: bool) -> np.ndarray:
    """Per-frame C_k (F, K): the mean over edge pairs i, i+k of t_i . t_{i+k}."""
    t = edge_tangents(frames, closed)
    f, e, _ = t.shape
    if closed:
        kmax = e // 2
        return np.stack([np.einsum("fid,fid->f", t, np.roll(t, -k, axis=1)) / e for k in range(kmax + 1)], axis=1)
    return np.stack([np.einsum("fid,fid->f", t[:, : e - k], t[:, k:]) / (e - k) for k in range(e)], axis=1)


def tangent_correlation(frames, closed: bool, nblocks: int = DEFAULT_NBLOCKS):
    """(k, C_k, SE_k): the tangent correlation C_k = <t_i . t_{i+k}> at separations of k edges.

    Per frame f the correlation is averaged over every pair of edges k apart,

        C_k(f) = (1 / P_k) sum_i t_i . t_{i+k},

    with i = 0 .. E-1-k (P_k = E - k pairs) for an open rod, k = 0 .. E-1, and cyclically
    (i + k mod E, P_k = E pairs) for a closed rod, k = 0 .. E//2. C_k is the mean of C_k(f) over the
    frames; as consecutive frames of a run are correlated in time, its standard error is the
    block-averaging estimate of `block_mean` over the frame axis (nblocks contiguous blocks; NaN for
    a single frame). Large k of an open rod rest on few pairs and are noisy."""
    cf = _frame_correlations(frames, closed)
    c, se = block_mean(cf, nblocks)
    return np.arange(cf.shape[1]), c, se


class PersistenceFit(NamedTuple):
    lp: float           # fitted Lp (least squares on ln C_k = -k h / Lp, k = 1 .. kmax)
    lp_err: float       # block standard error of lp (NaN for one frame)
    lp_joint: float     # per-joint estimate -h / ln C_1 = -h / ln<cos phi>
    lp_joint_err: float
    kmax: int           # largest separation used in the fit
    h: float            # edge length used


def _fit_slope(c: np.ndarray, kmax: int) -> float:
    """Least-squares slope b of ln C_k = -b k through the origin (C_0 = 1), k = 1 .. kmax."""
    k = np.arange(1, kmax + 1, dtype=np.float64)
    y = np.log(c[1: kmax + 1])
    return float(-(k @ y) / (k @ k))


def persistence_length(frames, closed: bool, h: float | None = None, kmax: int | None = None,
                       nblocks: int = DEFAULT_NBLOCKS) -> PersistenceFit:
    """Persistence length from the tangent correlation (see `tangent_correlation`).

    Fit: C_k = exp(-k h / Lp), i.e. ln C_k = -(h/Lp) k, by least squares through the origin
    (the model has C_0 = 1 exactly) over k = 1 .. kmax:

        h / Lp = -sum_k k ln C_k / sum_k k^2.

    Default kmax: the last k before C_k first drops to 0.2 or below (at least 1), which keeps the
    fit on well-measured points. Per-joint estimate: Lp_joint = -h / ln C_1 = -h / ln<cos phi>.
    Both equal the discrete chain's Lp_eff = -h / ln c exactly in the open stiff ensemble (where
    C_k = c^k), which differs from A/kT by O(h) (see discrete_persistence_length).

    Errors: the same fit (with the same kmax) is made on each block's mean C_k (block averaging
    over frames, nblocks blocks) and the standard error is std(block values, ddof=1)/sqrt(nblocks).
    h defaults to the mean edge length over all frames."""
    x = _frames(frames)
    h = _edge_length(x, closed) if h is None else float(h)
    cf = _frame_correlations(x, closed)
    c = cf.mean(axis=0)
    if len(c) < 2:
        raise ValueError("persistence_length: needs at least 2 edges")
    if kmax is None:
        low = np.nonzero(c[1:] <= FIT_THRESHOLD)[0]
        kmax = int(low[0]) if low.size else len(c) - 1
        kmax = max(kmax, 1)
    kmax = int(kmax)
    if not 1 <= kmax < len(c):
        raise ValueError(f"persistence_length: kmax = {kmax} outside 1 .. {len(c) - 1}")
    if np.any(c[1: kmax + 1] <= 0):
        raise ValueError(f"persistence_length: C_k <= 0 for some k <= kmax = {kmax}; lower kmax")

    def lp_of(cc):
        with np.errstate(divide="ignore", invalid="ignore"):
            b = _fit_slope(cc, kmax) if np.all(cc[1: kmax + 1] > 0) else math.nan
            j = -math.log(cc[1]) if cc[1] > 0 else math.nan
        return (h / b if b > 0 else math.nan), (h / j if j > 0 else math.nan)

    lp, lpj = lp_of(c)
    blocks = _per_block(cf, nblocks)
    if len(blocks) >= 2:
        vals = np.array([lp_of(b) for b in blocks])
        err = vals.std(axis=0, ddof=1) / math.sqrt(len(blocks))
        lp_err, lpj_err = float(err[0]), float(err[1])
    else:
        lp_err = lpj_err = math.nan
    return PersistenceFit(lp, lp_err, lpj, lpj_err, kmax, h)


def end_to_end_sq(frames, closed: bool = False) -> np.ndarray:
    """R^2 = |x_{N-1} - x_0|^2 per frame, shape (F,). Open rods only: for a closed rod (closed=True,
    as load_frames reports it) a UserError is raised."""
    if closed:
        raise UserError("end-to-end distance R^2: an open-rod statistic, and this rod is closed")
    x = _frames(frames)
    d = x[:, -1] - x[:, 0]
    return np.einsum("fd,fd->f", d, d)


# --------------------------------------------------------------------------- diagnostics histograms


class Histogram(NamedTuple):
    edges: np.ndarray   # (bins + 1,)
    counts: np.ndarray  # (bins,)
    mean: float
    var: float          # sample variance (ddof = 1; 0 for one row)


def histograms(out, t_eq: float = 0.0, columns=("Tw", "Wr"), bins: int = 40) -> dict[str, Histogram]:
    """{column: Histogram(edges, counts, mean, var)} of diagnostics.csv rows with t >= t_eq.

    mean = (1/n) sum y, var = (1/(n-1)) sum (y - mean)^2 over the n rows (non-finite values are
    skipped). Rows are correlated in time: use block_mean for the error of the mean. Raises
    UserError when the folder has no diagnostics.csv, a column is missing, or no row has t >= t_eq."""
    d = load_diagnostics(out)
    t_eq = float(t_eq)
    sel = d["t"] >= t_eq
    if not np.any(sel):
        raise NoFramesError(t_eq, f"rows in {Path(out) / 'diagnostics.csv'}",
                            f"its {len(d['t'])} row(s) span t = {d['t'][0]:g} .. {d['t'][-1]:g}")
    res = {}
    for col in columns:
        if col not in d:
            raise UserError(f"{Path(out) / 'diagnostics.csv'}: no {col!r} column")
        y = d[col][sel]
        y = y[np.isfinite(y)]
        if y.size == 0:
            raise UserError(f"{Path(out) / 'diagnostics.csv'}: column {col!r} has no finite values at t >= {t_eq:g}")
        counts, edges = np.histogram(y, bins=bins)
        var = float(y.var(ddof=1)) if y.size > 1 else 0.0
        res[col] = Histogram(edges, counts, float(y.mean()), var)
    return res


# --------------------------------------------------------------------------- exact references
# (one joint's <cos phi>, <E>, the matched stiffness: `taichirod.chain`, re-exported here)


def discrete_R2(n_edges: int, h: float, c: float) -> float:
    """<R^2> = h^2 sum_{i,j=0}^{n-1} c^|i-j| of a chain of n edges whose tangents have
    <t_i . t_j> = c^|i-j| (|c| <= 1), in closed form:

        <R^2> = h^2 [ n (1+c)/(1-c) - 2c (1 - c^n)/(1-c)^2 ]      (c != 1),   h^2 n^2 (c = 1).

    Near c = 1 the closed form cancels, so there the exact finite sum
    h^2 [n + 2 sum_{k=1}^{n-1} (n-k) c^k] is used instead."""
    n, h, c = int(n_edges), float(h), float(c)
    if n < 1 or not -1.0 <= c <= 1.0:
        raise ValueError(f"discrete_R2: expected n_edges >= 1 and -1 <= c <= 1, got {n}, {c}")
    if 1.0 - c < 1e-3:
        k = np.arange(1, n, dtype=np.float64)
        return h * h * float(n + 2.0 * np.sum((n - k) * c ** k))
    return h * h * (n * (1 + c) / (1 - c) - 2 * c * (1 - c ** n) / (1 - c) ** 2)


def kratky_porod_R2(L, Lp):
    """Worm-like chain <R^2> = 2 Lp L [1 - (Lp/L)(1 - e^{-L/Lp})] = 2 Lp^2 (y - 1 + e^{-y}), y = L/Lp.

    Limits: L << Lp gives L^2 (a rod), L >> Lp gives 2 Lp L (a random coil). Evaluated without
    cancellation (expm1, and the series y^2/2 - y^3/6 + ... for small y). Arrays broadcast."""
    L = np.asarray(L, dtype=np.float64)
    Lp = np.asarray(Lp, dtype=np.float64)
    y = L / Lp
    with np.errstate(over="ignore", invalid="ignore"):
        g = np.where(y < 1e-3, y * y * (0.5 - y / 6 + y * y / 24 - y ** 3 / 120), y + np.expm1(-y))
    r = 2 * Lp * Lp * g
    return float(r) if r.ndim == 0 else r


def twist_variance_open(n_nodes: int, h: float, kT: float, C: float = 1.0):
    """(discrete, continuum) equilibrium Var(Tw) of an open rod.

    Tw = (1/2π) Σ h ω_i over the interior vertices (the trapezoid rule's end terms h ω/2 are held,
    ω = ω0 at free ends); with twist energy Σ h C (ω_i - ω0)^2 / 2 each interior ω_i is Gaussian
    with variance kT/(C h), independent of the others and of the shape, so

        Var(Tw) = (n_nodes - 2) h kT / (4 π^2 C),     continuum: L kT / (4 π^2 C),  L = (n_nodes - 1) h.
    """
    n, h, kT, C = int(n_nodes), float(h), float(kT), float(C)
    if n < 2 or not (h > 0 and kT >= 0 and C > 0):
        raise ValueError(f"twist_variance_open: expected n_nodes >= 2, h > 0, kT >= 0, C > 0, got {n}, {h}, {kT}, {C}")
    k = kT / (4 * math.pi ** 2 * C)
    return (n - 2) * h * k, (n - 1) * h * k


def marko_siggia_force(z_over_L, Lp, kT):
    """Marko-Siggia interpolation of the worm-like chain's force at relative extension z/L in [0, 1):

        f = (kT / Lp) [ 1 / (4 (1 - z/L)^2) - 1/4 + z/L ].

    Arrays broadcast; z/L outside [0, 1) raises ValueError."""
    z = np.asarray(z_over_L, dtype=np.float64)
    if np.any(~(z >= 0)) or np.any(~(z < 1)):
        raise ValueError("marko_siggia_force: z/L must lie in [0, 1)")
    f = (np.asarray(kT, dtype=np.float64) / np.asarray(Lp, dtype=np.float64)) * (0.25 / (1 - z) ** 2 - 0.25 + z)
    return float(f) if f.ndim == 0 else f


def marko_siggia_extension(f, Lp, kT):
    """Inverse of marko_siggia_force: z/L in [0, 1) at force f >= 0 (arrays broadcast).

    Solves g(z) = 1/(4(1-z)^2) - 1/4 + z - f Lp/kT = 0, which increases monotonically on [0, 1), by
    bisection in q = 1 - z on a logarithmic scale (exact to a few ulps even when 1 - z ~ 1e-12),
    then one Newton step."""
    phi = np.asarray(f, dtype=np.float64) * np.asarray(Lp, dtype=np.float64) / np.asarray(kT, dtype=np.float64)
    if np.any(~(phi >= 0)) or np.any(~np.isfinite(phi)):
        raise ValueError("marko_siggia_extension: expected finite f >= 0 (and Lp, kT > 0)")
    g = lambda q: 0.25 / (q * q) - 0.25 + (1 - q) - phi  # noqa: E731  decreasing in q = 1 - z
    lo = np.full(phi.shape, -60.0)     # ln q: q = e^-60 → g huge and positive
    hi = np.zeros(phi.shape)           # q = 1 (z = 0): g = -phi <= 0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        pos = g(np.exp(mid)) > 0
        lo = np.where(pos, mid, lo)
        hi = np.where(pos, hi, mid)
    q = np.exp(0.5 * (lo + hi))
    dq = -0.5 / q ** 3 - 1.0
    q = np.clip(q - g(q) / dq, np.exp(lo), np.exp(hi))
    z = np.where(phi == 0, 0.0, 1 - q)
    return float(z) if z.ndim == 0 else z


def discrete_force_extension(n_edges: int, h: float, A_over_kT: float, f_over_kT: float,
                             n_theta: int = 160, n_psi: int = 256, clamped_start: bool = False,
                             end_alignment_over_kT: float = 0.0) -> float:
    """⟨z⟩ = ⟨Σ_i h t_i·ẑ⟩ of the discrete chain (stiff ensemble) with one end
    held and the force f ẑ on the other: edge directions t_1..t_n with the
    weight exp(a Σ cos θ_i − β Σ_joints (1 − c)/(1 + c)), a = f h/kT,
    β = 2A/(h kT), c = t_i·t_{i+1} (the joint energy (A/2h)|κb|², |κb|² = 4 tan²(φ/2)).

    Transfer matrix in u = cos θ (Gauss–Legendre, `n_theta` points): the force
    weight depends on θ only, so the joint kernel enters through its average
    over the relative azimuth ψ (trapezoid, `n_psi` points). ⟨z⟩ = h ∂ln Z/∂a
    by a central difference. Exact for the discrete model up to the quadrature
    (checked against the linear response f⟨R²⟩/(3kT) and f → ∞).

    A magnetic-tweezers tether (`clamped_start`): a held edge along ẑ before the
    `n_edges` free ones, joined to the first by the same joint (its kernel at the
    pole, exp(−β(1 − u)/(1 + u))), and with `end_alignment_over_kT` = K/kT the last
    free edge weighted by the bead's aligning potential exp(−K(1 − u)/kT); ⟨z⟩ is
    then measured from the held edge's midpoint, h/2 + ⟨Σ h u_i⟩ (the clamp point
    of `extension_force`)."""
    n, h, beta = int(n_edges), float(h), 2.0 * float(A_over_kT) / float(h)
    if n < 1 or not (h > 0 and A_over_kT > 0):
        raise ValueError(f"discrete_force_extension: expected n_edges >= 1, h > 0, A/kT > 0, got {n}, {h}, {A_over_kT}")
    u, w = np.polynomial.legendre.leggauss(n_theta)
    s = np.sqrt(1.0 - u * u)
    psi = 2.0 * math.pi * np.arange(n_psi) / n_psi
    c = u[:, None, None] * u[None, :, None] + s[:, None, None] * s[None, :, None] * np.cos(psi)[None, None, :]
    c = np.clip(c, -1.0 + 1e-15, 1.0)
    k0 = np.exp(-beta * (1.0 - c) / (1.0 + c)).mean(axis=2)      # ∝ ∫ dψ, constant factors drop out

    pole = np.exp(-beta * (1.0 - u) / (1.0 + u)) if clamped_start else 1.0
    align = np.exp(-float(end_alignment_over_kT) * (1.0 - u))

    def log_z(a):
        g = np.exp(a * (u - 1.0))                                 # e^{a cos θ} scaled by e^{−a}: no overflow
        v = g * w * pole
        lz = 0.0
        for _ in range(n - 1):
            v = g * (k0 @ v) * w
            m = v.max()
            lz += math.log(m)
            v = v / m
        return lz + math.log((v * align).sum()) + n * a

    a = float(f_over_kT) * h
    da = 1e-4 * max(1.0, abs(a))
    return h * (log_z(a + da) - log_z(a - da)) / (2.0 * da) + (0.5 * h if clamped_start else 0.0)
