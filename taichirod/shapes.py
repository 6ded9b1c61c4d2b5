"""A small shape classifier for closed rod centrelines (NumPy only).

It tells apart the equilibria of a twisted ring with self-contact (paper
section 6): the round ring, lobed states (the four-leaf "clover", the
three-lobed state) and the interwound ("plectonemic") state. Three measures,
each computed in the principal-axis frame of the curve resampled uniformly
in arclength (centroid removed, axes from the SVD, made right-handed;
`sigma` are the RMS extents along them, largest first):

lobes
    The curve is resampled uniformly in arclength and projected onto the
    best-fit plane (the two widest principal axes). r(s) is the distance of
    the projected point from the centroid; it is low-pass filtered (Fourier
    modes ≤ `modes`, default 12) and its cyclic local maxima are counted whose
    prominence (height above the higher of the two lowest points reached on
    either side before a higher maximum) is at least `prominence`·mean(r).
    A lobe (leaf, loop, petal, the end loop of a plectoneme) is where the
    curve goes out and comes back, so this is the number of leaves: 4 for a
    clover, 3 for a three-lobed state, 2 for an ellipse or a plectoneme, and
    0 for a circle (r constant to within the prominence). Counting along the
    arclength rather than by polar angle makes it indifferent to loops that
    fold back on themselves and to crossings at the centre.

crossings
    Proper crossings of the polygon projected onto the best-fit plane
    (pairs of non-adjacent segments whose projections intersect). Reported,
    not used to decide: for an interwound shape the best-fit plane is
    ill-defined (its two short axes are almost equal), so the count in that
    one projection depends on how the plectoneme happens to be turned.

strand half-turns (the interwound measure)
    Let u be the coordinate along the longest axis. The curve is cut at its
    extreme points in u into two strands; if the low-pass filtered u(s) has
    exactly one maximum and one minimum (prominence 0.1 of the span), each
    strand runs from one end to the other and both are sampled at the same u
    on the central part of the range (`end_fraction` = 0.1 of the span is
    dropped at each end). The transverse separation d(u) = strand₂(u) −
    strand₁(u) (its components on the two short axes) turns about the axis
    as the strands wind around each other; its unwrapped angle change
    divided by π is the number of half-turns over that central part, i.e.
    about the number of crossings the two strands show in a generic side
    view, whatever the viewing direction. It is 0 for a flat elongated loop
    however thin, and it needs no rod radius. The frame is right-handed, so
    the sign is the hand of the interwinding: > 0 right-handed (then Wr < 0),
    < 0 left-handed (Wr > 0). The mean |d| over the span measures how tightly
    the strands are paired.

Decision (`classify`): "interwound" if aspect σ₁/σ₂ ≥ `min_aspect` (2.5),
the curve is two-stranded, |half-turns| ≥ `min_half_turns` (1.0: at least
one full crossing of the strands between the end loops) and mean |d| ≤
`max_separation`·span (0.3); otherwise "circle" if it has no lobe, otherwise
"lobed" with its lobe count. Every measure is taken on the curve resampled
uniformly in arclength, so node spacing does not matter, and none depends on
the direction of travel, the starting node, position, rotation or scale.

Measured on the scenes at rest (N = 128, a = 2.5 h): clover 4 lobes,
aspect 1.29; three-lobed state 3 lobes, aspect 1.01; plectoneme 2 lobes,
aspect 5.97, −2.30 half-turns (left-handed, Wr = +2.04), mean |d|/span 0.13.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ShapeInfo", "classify", "principal_frame", "resample_closed", "lobe_count",
           "projected_crossings", "strand_half_turns"]


@dataclass(frozen=True)
class ShapeInfo:
    kind: str            # "circle" | "lobed" | "interwound"
    lobes: int           # maxima of the in-plane distance from the centroid
    crossings: int       # crossings of the projection onto the best-fit plane
    aspect: float        # σ1/σ2 (longest over middle principal extent)
    flatness: float      # σ3/σ1 (0 for a planar curve)
    two_strands: bool    # u(s) along the long axis has one maximum and one minimum
    half_turns: float    # signed half-turns of the two strands about the long axis (0 if not two-stranded)
    separation: float    # mean strand separation / span along the long axis (inf if not two-stranded)

    @property
    def interwound(self) -> bool:
        return self.kind == "interwound"


def _as_points(x) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] < 4:
        raise ValueError(f"expected an (N >= 4, 3) array of closed-curve points, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("curve points must be finite")
    return x


def principal_frame(x):
    """(centroid (3,), axes (3, 3) as rows, longest first, sigma (3,) RMS extents)."""
    x = _as_points(x)
    c = x.mean(axis=0)
    _, s, vt = np.linalg.svd(x - c, full_matrices=False)
    if np.linalg.det(vt) < 0:          # right-handed, so that signed half-turns give the chirality
        vt[2] = -vt[2]
    return c, vt, s / math.sqrt(len(x))


def resample_closed(x, m: int | None = None) -> np.ndarray:
    """m points equally spaced in arclength along the closed polygon x."""
    x = _as_points(x)
    m = max(256, 2 * len(x)) if m is None else int(m)
    closed = np.vstack([x, x[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        raise ValueError("curve has zero length")
    t = np.linspace(0.0, s[-1], m, endpoint=False)
    return np.column_stack([np.interp(t, s, closed[:, k]) for k in range(3)])


def _lowpass(f: np.ndarray, modes: int) -> np.ndarray:
    spec = np.fft.rfft(f)
    spec[modes + 1:] = 0.0
    return np.fft.irfft(spec, len(f))


def _prominent_maxima(f: np.ndarray, min_prominence: float) -> list[int]:
    """Indices of the cyclic local maxima of f with prominence >= min_prominence."""
    n = len(f)
    nxt = np.roll(f, -1)
    prv = np.roll(f, 1)
    cand = np.nonzero((f > prv) & (f >= nxt))[0]
    out = []
    for i in cand:
        lows = []
        for step in (-1, 1):
            low = f[i]
            for k in range(1, n):
                v = f[(i + step * k) % n]
                if v > f[i]:
                    break
                low = min(low, v)
            lows.append(low)
        if f[i] - max(lows) >= min_prominence:
            out.append(int(i))
    return out


def lobe_count(x, modes: int = 12, prominence: float = 0.1) -> int:
    """Number of lobes: prominent maxima of the in-plane distance from the centroid."""
    p = resample_closed(x)
    c, axes, _ = principal_frame(p)
    q = (p - c) @ axes[:2].T
    r = _lowpass(np.hypot(q[:, 0], q[:, 1]), modes)
    return len(_prominent_maxima(r, prominence * float(np.mean(r))))


def projected_crossings(x) -> int:
    """Crossings of the polygon projected onto its best-fit plane."""
    x = _as_points(x)
    c, axes, _ = principal_frame(resample_closed(x))
    q = (x - c) @ axes[:2].T
    a = q
    b = np.roll(q, -1, axis=0)
    n = len(q)

    def orient(p, r, s):
        return (r[..., 0] - p[..., 0]) * (s[..., 1] - p[..., 1]) - (r[..., 1] - p[..., 1]) * (s[..., 0] - p[..., 0])

    count = 0
    for i in range(n - 2):
        j = np.arange(i + 2, n)
        if i == 0:
            j = j[:-1]          # the last segment is adjacent to the first
        if j.size == 0:
            continue
        d1 = orient(a[i], b[i], a[j])
        d2 = orient(a[i], b[i], b[j])
        d3 = orient(a[j], b[j], a[i])
        d4 = orient(a[j], b[j], b[i])
        count += int(np.count_nonzero((d1 * d2 < 0) & (d3 * d4 < 0)))
    return count


def strand_half_turns(x, modes: int = 12, end_fraction: float = 0.1, samples: int = 200):
    """(two_strands, signed half-turns, mean separation / span) of the two
    strands about the long axis (see the module docstring)."""
    p = resample_closed(x)
    c, axes, _ = principal_frame(p)
    q = (p - c) @ axes.T
    u = _lowpass(q[:, 0], modes)
    span = float(u.max() - u.min())
    if span <= 0:
        return False, 0.0, math.inf
    if len(_prominent_maxima(u, 0.1 * span)) != 1 or len(_prominent_maxima(-u, 0.1 * span)) != 1:
        return False, 0.0, math.inf
    m = len(p)
    i_hi = int(np.argmax(u))
    i_lo = int(np.argmin(u))
    one = (i_lo + np.arange((i_hi - i_lo) % m + 1)) % m      # low end → high end
    two = (i_hi + np.arange((i_lo - i_hi) % m + 1)) % m      # high end → low end
    two = two[::-1]                                          # low end → high end
    grid = np.linspace(u.min() + end_fraction * span, u.max() - end_fraction * span, samples)

    def along(idx):
        uu = np.maximum.accumulate(u[idx])                   # monotone for interpolation
        return np.column_stack([np.interp(grid, uu, q[idx, k]) for k in (1, 2)])

    d = along(two) - along(one)
    phi = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    half_turns = float((phi[-1] - phi[0]) / math.pi)
    sep = float(np.mean(np.hypot(d[:, 0], d[:, 1])) / span)
    return True, half_turns, sep


def classify(x, min_aspect: float = 2.5, min_half_turns: float = 1.0, max_separation: float = 0.3,
             prominence: float = 0.1) -> ShapeInfo:
    """Classify a closed centreline (N, 3) as 'circle', 'lobed' or 'interwound'."""
    x = _as_points(x)
    _, _, sig = principal_frame(resample_closed(x))
    aspect = float(sig[0] / sig[1]) if sig[1] > 0 else math.inf
    flat = float(sig[2] / sig[0]) if sig[0] > 0 else 0.0
    lobes = lobe_count(x, prominence=prominence)
    crossings = projected_crossings(x)
    two, turns, sep = strand_half_turns(x)
    if two and aspect >= min_aspect and abs(turns) >= min_half_turns and sep <= max_separation:
        kind = "interwound"
    elif lobes == 0:
        kind = "circle"
    else:
        kind = "lobed"
    return ShapeInfo(kind=kind, lobes=lobes, crossings=crossings, aspect=aspect, flatness=flat,
                     two_strands=two, half_turns=turns, separation=sep)
