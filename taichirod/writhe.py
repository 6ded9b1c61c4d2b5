"""Writhe of a polygon and the Gauss linking number of two polygons
(paper eqs. 14–15).

Each pair of segments contributes its signed solid angle Ω/4π (Klenin &
Langowski 2000, method 1a): for p1→p2 and p3→p4 with r_ab = p_b − p_a, Ω is
the area of the geodesic quadrilateral r13 → r14 → r24 → r23 on the unit
sphere. Instead of their Σ asin(n_k·n_{k+1}) form, which loses half its
digits for close, nearly parallel segments, Ω is computed as two signed
triangles with the atan2 formula of Van Oosterom & Strackee (1983): exact
sign, coplanar pairs give exactly 0, no special cases.
Wr = Σ_{i≠j} Ω_ij / 4π over non-adjacent segments (for a closed polygon the
last and first segments are adjacent too). Coplanar pairs (triple product
at round-off level) count as exactly 0.

Four ways to the same sum (`writhe(..., method=...)`):

* "exact": the double sum in NumPy (each unordered pair once, in chunks of
  `_CHUNK_PAIRS`), O(N²); equal to the Taichi kernel to round-off.
* "tree": a hierarchical (Barnes–Hut) sum, O(N log N). The segments are
  grouped into contiguous runs along the curve (a binary tree over the
  segment index, leaves of `TREE_LEAF` segments); two runs A, B whose
  bounding spheres satisfy R_A + R_B < θ |c_A − c_B| interact through the
  Gauss integrand (Wr = (1/4π)∬ (t₁ × t₂)·(r₁ − r₂)/|r₁ − r₂|³ ds₁ ds₂)
  expanded to first order about the runs' centres: the chord E = Σ e_k and
  the dipole tensor D = Σ e_k ⊗ (m_k − c) of each run (e_k the segment
  vectors, m_k their midpoints) give
      Σ_{i∈A, j∈B} (e_i × e_j)·G(m_i − m_j) ≈ (E_A × E_B)·G(R)
          + ε_abc J_cd (D_A^ad E_B^b − E_A^a D_B^bd),
  G(R) = R/|R|³, J = ∇G, R = c_A − c_B; all other pairs (runs that are
  not well separated, down to the leaves) are summed exactly with Ω.
  An approximation: measured error at θ = 0.3 (N = 4096..16384) ≈ 1e-4
  on a writhing ring, 2e-3 on a random knot, 3e-2 on a trefoil, 2e-1 on a
  tight supercoil (the first-order expansion's relative error, ~θ², falls
  on the far pairs that carry the writhe); O(N log N). Its near field (the
  leaf pairs, most of the work) is summed in NumPy by "tree" and by a
  Taichi kernel (`_leaf_rows`, the same pairs) in "auto": 0.14 s against
  0.04 s at N = 16384 (`benchmarks/bench_diagnostics.py`).
* "auto" (the default), exact to round-off: "exact" up to
  `EXACT_MAX_NODES` nodes, the Taichi kernel above; on a closed curve from
  `TREE_MIN_NODES` nodes the tree sum made exact by Fuller's theorem
  (Fuller 1978; Aldinger, Klapper & Tabor 1995): the writhe of a closed
  curve is known modulo 2 from its tangent indicatrix alone,
      Wr ≡ A/2π − 1  (mod 2),
  A the signed area enclosed by the indicatrix (for a polygon: the geodesic
  polygon through the unit tangents, its area summed as triangles from a
  pole, O(N)). The tree sum picks the branch, so the result equals the
  double sum to round-off whenever the tree's error is below 1 (a
  disagreement above `_SNAP_TOLERANCE` falls back to the kernel).

The Taichi kernels (`method="taichi"`, and `linking_number`) are parallel
over rows (one segment i against all j); each row is summed serially and the
rows are added in NumPy, so results are deterministic.
"""

import math

import numpy as np
import taichi as ti

from .runtime import init_taichi

PTS = ti.types.ndarray(dtype=ti.math.vec3, ndim=1)
ROW = ti.types.ndarray(dtype=ti.f64, ndim=1)

_EPS = 1e-12


@ti.func
def triangle_solid_angle(a, b, c):
    """Signed solid angle of the geodesic triangle (a, b, c) seen from the
    origin (Van Oosterom & Strackee 1983): robust atan2 form, exact sign."""
    la = a.norm()
    lb = b.norm()
    lc = c.norm()
    num = a.dot(b.cross(c))
    den = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la
    return 2.0 * ti.atan2(num, den)


@ti.func
def solid_angle(p1, p2, p3, p4):
    """Signed Ω of segment p1→p2 against p3→p4 (Gauss integral × 4π): the
    area of the geodesic quadrilateral r13 → r14 → r24 → r23 on the unit
    sphere, as two signed triangles."""
    r12 = p2 - p1
    r34 = p4 - p3
    r13 = p3 - p1
    r14 = p4 - p1
    r23 = p3 - p2
    r24 = p4 - p2
    out = 0.0
    # coplanar segments (to round-off) have Ω = 0 exactly; the triangles' atan2
    # would otherwise resolve their ±0 numerators into ±2π
    if ti.abs(r34.cross(r12).dot(r13)) > _EPS * r34.norm() * r12.norm() * r13.norm():
        out = -(triangle_solid_angle(r13, r14, r24) + triangle_solid_angle(r13, r24, r23))
    return out


@ti.kernel
def _writhe_rows(p: PTS, closed: ti.i32, rows: ROW):
    n = p.shape[0]
    ns = n if closed else n - 1
    for i in range(ns):
        acc = 0.0
        for j in range(ns):
            adjacent = ti.abs(i - j) <= 1
            if closed:
                adjacent = adjacent or ti.abs(i - j) == ns - 1
            if not adjacent:
                acc += solid_angle(p[i], p[(i + 1) % n], p[j], p[(j + 1) % n])
        rows[i] = acc


@ti.kernel
def _link_rows(p: PTS, q: PTS, rows: ROW):
    n = p.shape[0]
    m = q.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(m):
            acc += solid_angle(p[i], p[(i + 1) % n], q[j], q[(j + 1) % m])
        rows[i] = acc


IDX = ti.types.ndarray(dtype=ti.i32, ndim=1)


@ti.kernel
def _leaf_rows(a: PTS, b: PTS, lo_a: IDX, hi_a: IDX, lo_b: IDX, hi_b: IDX, closed: ti.i32, same: ti.i32, rows: ROW):
    """The tree sum's near field: row k = Σ Ω over the segment pairs of leaf
    pair k (segments a[i]→b[i]; i < j when `same`), adjacent pairs left out."""
    ns = a.shape[0]
    for k in range(lo_a.shape[0]):
        acc = 0.0
        for i in range(lo_a[k], hi_a[k]):
            j0 = lo_b[k]
            if same:
                j0 = ti.max(j0, i + 1)
            for j in range(j0, hi_b[k]):
                sep = ti.abs(i - j)
                ok = sep > 1
                if closed:
                    ok = ok and sep != ns - 1
                if ok:
                    acc += solid_angle(a[i], b[i], a[j], b[j])
        rows[k] = acc


# Method "auto": the NumPy double sum up to this many nodes (no kernel to
# compile on first use), the Taichi kernel above, and for closed curves
# from `TREE_MIN_NODES` on the tree sum snapped by Fuller's theorem.
EXACT_MAX_NODES = 256
TREE_MIN_NODES = 4096
# Opening parameter θ, leaf size and largest run of the tree sum.
TREE_THETA = 0.3
TREE_LEAF = 8
TREE_MAX_RUN = 1 << 30
# Segment pairs per NumPy chunk: ~30 temporaries of this many f64 (~60 MB).
_CHUNK_PAIRS = 1 << 18
# The tree sum and the branch Fuller's theorem picks (2 apart) may differ by
# this much before the exact sum is taken instead.
_SNAP_TOLERANCE = 0.5

_METHODS = ("auto", "exact", "tree", "taichi")


def _points(points, name: str) -> np.ndarray:
    p = np.ascontiguousarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2:
        raise ValueError(f"{name}: expected an (N, 3) array with N >= 2, got shape {p.shape}")
    return p


# -- NumPy solid angles (the same formula as the kernels' `solid_angle`) -----
# Vectors are tuples (x, y, z) of broadcastable arrays.

def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _norm(a):
    return np.sqrt(_dot(a, a))


def _triangles(a, b, c, la, lb, lc):
    """Signed solid angle of the geodesic triangle (a, b, c) (Van Oosterom & Strackee 1983)."""
    num = _dot(a, _cross(b, c))
    den = la * lb * lc + _dot(a, b) * lc + _dot(a, c) * lb + _dot(b, c) * la
    return 2.0 * np.arctan2(num, den)


def _solid_angles(p1, p2, p3, p4):
    """Signed Ω of the segments p1→p2 against p3→p4 (elementwise; see `solid_angle`)."""
    r12, r34 = _sub(p2, p1), _sub(p4, p3)
    r13, r14, r23, r24 = _sub(p3, p1), _sub(p4, p1), _sub(p3, p2), _sub(p4, p2)
    l13, l14, l23, l24 = _norm(r13), _norm(r14), _norm(r23), _norm(r24)
    om = -(_triangles(r13, r14, r24, l13, l14, l24) + _triangles(r13, r24, r23, l13, l24, l23))
    planar = np.abs(_dot(_cross(r34, r12), r13)) <= _EPS * _norm(r34) * _norm(r12) * l13
    return np.where(planar, 0.0, om)


def _segments(p: np.ndarray, closed: bool):
    """Start and end points of the segments, as (3, ns) arrays (rows x, y, z)."""
    a = p if closed else p[:-1]
    b = np.roll(p, -1, axis=0) if closed else p[1:]
    return np.ascontiguousarray(a.T), np.ascontiguousarray(b.T)


def _exact_sum(p: np.ndarray, closed: bool) -> float:
    """Σ_{i≠j} Ω_ij / 4π over non-adjacent segments, each unordered pair once (×2), in chunks."""
    a, b = _segments(p, closed)
    ns = a.shape[1]
    total = 0.0
    lo = 0
    while lo < ns - 2:
        cols = ns - lo - 2
        hi = min(ns - 2, lo + max(1, _CHUNK_PAIRS // cols))
        i = np.arange(lo, hi)[:, None]
        j = np.arange(lo + 2, ns)[None, :]
        om = _solid_angles(tuple(r[lo:hi, None] for r in a), tuple(r[lo:hi, None] for r in b),
                           tuple(r[None, lo + 2:] for r in a), tuple(r[None, lo + 2:] for r in b))
        valid = j >= i + 2
        if closed:
            valid &= (j - i) != ns - 1
        total += float(np.sum(om, where=valid))
        lo = hi
    return 2.0 * total / (4.0 * math.pi)


# -- the tree sum -------------------------------------------------------------

def _tree_nodes(a, b, leaf):
    """The binary tree over contiguous runs of segments: per node its range
    [lo, hi), children (−1 at a leaf), centre c (mean midpoint), radius (of
    a sphere about c holding all its segments), chord E and dipole tensor D."""
    ns = a.shape[1]
    e = (b - a).T
    m = 0.5 * (a + b).T
    m = m - m.mean(axis=0)                      # translation invariant; keeps the prefix sums small
    half = 0.5 * np.sqrt(np.einsum("ij,ij->i", e, e))
    los, his, lefts, rights = [np.array([0])], [np.array([ns])], [], []
    base = 0
    while True:
        lo, hi = los[-1], his[-1]
        split = (hi - lo) > leaf
        nsplit = int(split.sum())
        first_child = base + len(lo)
        left = np.full(len(lo), -1)
        left[split] = first_child + 2 * np.arange(nsplit)
        lefts.append(left)
        rights.append(np.where(split, left + 1, -1))
        if nsplit == 0:
            break
        mid = (lo[split] + hi[split]) // 2
        los.append(np.stack([lo[split], mid], axis=1).ravel())
        his.append(np.stack([mid, hi[split]], axis=1).ravel())
        base = first_child
    lo, hi = np.concatenate(los), np.concatenate(his)
    cnt = hi - lo
    zero = np.zeros((1, 3))
    cm = np.concatenate([zero, np.cumsum(m, axis=0)])
    ce = np.concatenate([zero, np.cumsum(e, axis=0)])
    cem = np.concatenate([np.zeros((1, 3, 3)), np.cumsum(e[:, :, None] * m[:, None, :], axis=0)])
    c = (cm[hi] - cm[lo]) / cnt[:, None]
    E = ce[hi] - ce[lo]
    D = (cem[hi] - cem[lo]) - E[:, :, None] * c[:, None, :]
    # radius: per level (disjoint ranges), the farthest segment end from the centre
    rad = np.empty(len(lo))
    k0 = 0
    for lv_lo in los:
        k1 = k0 + len(lv_lo)
        n_lv = cnt[k0:k1]
        offs = np.concatenate([[0], np.cumsum(n_lv)[:-1]])
        node = np.repeat(np.arange(k0, k1), n_lv)
        idx = np.repeat(lo[k0:k1] - offs, n_lv) + np.arange(int(n_lv.sum()))
        dm = m[idx] - c[node]
        rad[k0:k1] = np.maximum.reduceat(np.sqrt(np.einsum("ij,ij->i", dm, dm)) + half[idx], offs)
        k0 = k1
    return {"lo": lo, "hi": hi, "left": np.concatenate(lefts), "right": np.concatenate(rights),
            "c": c, "rad": rad, "E": E, "D": D}


def _far_field(E_a, D_a, E_b, D_b, r):
    """Σ over far run pairs of Σ_{i∈A, j∈B} (e_i × e_j)·G(m_i − m_j), to first order about the centres."""
    d2 = np.einsum("ij,ij->i", r, r)
    inv3 = 1.0 / (d2 * np.sqrt(d2))
    g = r * inv3[:, None]
    t0 = np.einsum("ij,ij->", np.cross(E_a, E_b), g)
    jac = inv3[:, None, None] * (np.eye(3) - 3.0 * r[:, :, None] * r[:, None, :] / d2[:, None, None])
    x = np.matmul(D_a, jac)            # x_ac = Σ_d D_a^ad J_dc (J symmetric)
    y = np.matmul(D_b, jac)
    w = np.stack([x[:, 2, 1] - x[:, 1, 2], x[:, 0, 2] - x[:, 2, 0], x[:, 1, 0] - x[:, 0, 1]], axis=1)
    v = np.stack([y[:, 1, 2] - y[:, 2, 1], y[:, 2, 0] - y[:, 0, 2], y[:, 0, 1] - y[:, 1, 0]], axis=1)
    return t0 + np.einsum("ij,ij->", E_b, w) - np.einsum("ij,ij->", E_a, v)


def _leaf_pairs_sum(a, b, lo_a, hi_a, lo_b, hi_b, leaf, ns, closed, same):
    """Exact Σ Ω over the segment pairs of leaf pairs (A, B) (i < j when `same`, A = B)."""
    total = 0.0
    step = max(1, _CHUNK_PAIRS // (leaf * leaf))
    k = np.arange(leaf)
    for s in range(0, len(lo_a), step):
        ia = lo_a[s:s + step, None] + k
        ib = lo_b[s:s + step, None] + k
        valid = ((ia < hi_a[s:s + step, None])[:, :, None] & (ib < hi_b[s:s + step, None])[:, None, :])
        sep = np.abs(ia[:, :, None] - ib[:, None, :])
        valid &= sep > 1
        if closed:
            valid &= sep != ns - 1
        if same:
            valid &= ia[:, :, None] < ib[:, None, :]
        ia = np.minimum(ia, ns - 1)
        ib = np.minimum(ib, ns - 1)
        om = _solid_angles(tuple(r[ia][:, :, None] for r in a), tuple(r[ia][:, :, None] for r in b),
                           tuple(r[ib][:, None, :] for r in a), tuple(r[ib][:, None, :] for r in b))
        total += float(np.sum(om, where=valid))
    return total


def _leaf_pairs_kernel(a, b, lo_a, hi_a, lo_b, hi_b, closed, same):
    """`_leaf_pairs_sum` through the `_leaf_rows` kernel (rows added in NumPy: deterministic)."""
    init_taichi()
    if len(lo_a) == 0:
        return 0.0
    pa, pb = np.ascontiguousarray(a.T), np.ascontiguousarray(b.T)
    rows = np.zeros(len(lo_a), dtype=np.float64)
    idx = [np.ascontiguousarray(v, dtype=np.int32) for v in (lo_a, hi_a, lo_b, hi_b)]
    _leaf_rows(pa, pb, *idx, int(bool(closed)), int(bool(same)), rows)
    return float(np.sum(rows))


def _tree_sum(p: np.ndarray, closed: bool, theta: float, leaf: int, max_run: int | None = None,
              kernel: bool = False) -> float:
    """Barnes–Hut estimate of the writhe (see the module docstring). `kernel`:
    the near field through the `_leaf_rows` Taichi kernel (the same sum, ≈ 10×
    faster than NumPy at N = 16384), else in NumPy."""
    a, b = _segments(p, closed)
    ns = a.shape[1]
    t = _tree_nodes(a, b, leaf)
    lo, hi, left, right, c, rad = t["lo"], t["hi"], t["left"], t["right"], t["c"], t["rad"]
    small = (hi - lo) <= (TREE_MAX_RUN if max_run is None else max_run)
    internal = np.flatnonzero(left >= 0)
    pa, pb = left[internal], right[internal]          # sibling pairs: every cross pair descends from one
    far = 0.0
    near_a, near_b = [], []
    while len(pa):
        r = c[pa] - c[pb]
        ok = ((rad[pa] + rad[pb]) ** 2 < theta * theta * np.einsum("ij,ij->i", r, r)) & small[pa] & small[pb]
        if ok.any():
            far += _far_field(t["E"][pa[ok]], t["D"][pa[ok]], t["E"][pb[ok]], t["D"][pb[ok]], r[ok])
        pa, pb = pa[~ok], pb[~ok]
        leaf_a, leaf_b = left[pa] < 0, left[pb] < 0
        both = leaf_a & leaf_b
        near_a.append(pa[both])
        near_b.append(pb[both])
        pa, pb, leaf_a, leaf_b = pa[~both], pb[~both], leaf_a[~both], leaf_b[~both]
        sa = ~leaf_a & (leaf_b | (rad[pa] >= rad[pb]))
        xa, xb, ya, yb = pa[sa], pb[sa], pa[~sa], pb[~sa]
        pa = np.concatenate([left[xa], right[xa], ya, ya])
        pb = np.concatenate([xb, xb, left[yb], right[yb]])
    na, nb = np.concatenate(near_a), np.concatenate(near_b)
    leaves = np.flatnonzero(left < 0)
    if kernel:
        near = _leaf_pairs_kernel(a, b, lo[na], hi[na], lo[nb], hi[nb], closed, False)
        near += _leaf_pairs_kernel(a, b, lo[leaves], hi[leaves], lo[leaves], hi[leaves], closed, True)
    else:
        near = _leaf_pairs_sum(a, b, lo[na], hi[na], lo[nb], hi[nb], leaf, ns, closed, False)
        near += _leaf_pairs_sum(a, b, lo[leaves], hi[leaves], lo[leaves], hi[leaves], leaf, ns, closed, True)
    return 2.0 * (near + far) / (4.0 * math.pi)


# -- Fuller's theorem: the writhe of a closed curve modulo 2 -------------------

def _fibonacci_sphere(k: int) -> np.ndarray:
    z = 1.0 - (2.0 * np.arange(k) + 1.0) / k
    phi = math.pi * (3.0 - math.sqrt(5.0)) * np.arange(k)
    s = np.sqrt(1.0 - z * z)
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)


_POLES = _fibonacci_sphere(32)


def closed_writhe_mod2(points) -> float:
    """Wr mod 2 of the closed polygon through `points` from its tangent
    indicatrix alone (Fuller 1978): Wr ≡ A/2π − 1 (mod 2), A the signed area
    enclosed by the geodesic polygon t_0 → t_1 → … → t_0 of the unit
    tangents, summed as triangles from a pole e,
        A ≡ Σ_j Ω_j (mod 4π),  tan(Ω_j/2) = e·(t_j × t_{j+1}) / (1 + e·t_j + e·t_{j+1} + t_j·t_{j+1})
    (the pole is the one of a fixed set farthest from every −t_j). Any value
    returned plus an even integer; O(N)."""
    x = _points(points, "points")
    t = np.roll(x, -1, axis=0) - x
    t /= np.sqrt(np.einsum("ij,ij->i", t, t))[:, None]
    t1 = np.roll(t, -1, axis=0)
    e = _POLES[np.argmax((t @ _POLES.T).min(axis=0))]
    num = np.cross(t, t1) @ e
    den = 1.0 + t @ e + t1 @ e + np.einsum("ij,ij->i", t, t1)
    return float(np.sum(2.0 * np.arctan2(num, den)) / (2.0 * math.pi) - 1.0)


def _writhe_taichi(p: np.ndarray, closed: bool) -> float:
    init_taichi()
    rows = np.zeros(p.shape[0], dtype=np.float64)
    _writhe_rows(p, int(bool(closed)), rows)
    return math.fsum(rows) / (4.0 * math.pi)


def writhe(points, closed: bool = True, method: str = "auto", theta: float = TREE_THETA) -> float:
    """Writhe of the polygon through `points` ((N, 3) array):
    Wr = (1/4π) Σ_{i≠j} Ω_ij (paper eq. 14 on a polygon: the Gauss double
    integral Wr = (1/4π)∬ (t₁ × t₂)·(r₁ − r₂)/|r₁ − r₂|³ ds₁ ds₂, Ω_ij the
    signed solid angle of the segment pair i, j).

    `closed=True` joins the last point to the first. For an open polyline
    this is the writhe of the open curve (not a topological quantity).
    `method`: "auto" (exact to round-off: the NumPy sum up to
    `EXACT_MAX_NODES` nodes, the Taichi kernel above, and on closed curves
    from `TREE_MIN_NODES` nodes the tree sum snapped to the branch of
    Fuller's theorem), "exact" (the NumPy double sum), "tree" (the
    hierarchical estimate with opening parameter `theta`; an approximation,
    see the module docstring for its measured error), "taichi" (the double
    sum as a Taichi kernel, compiled on first use).
    """
    if method not in _METHODS:
        raise ValueError(f"writhe: method must be one of {', '.join(_METHODS)}, got {method!r}")
    p = _points(points, "points")
    n = p.shape[0]
    if n < 4:
        return 0.0
    if method == "exact" or (method == "auto" and n <= EXACT_MAX_NODES):
        return _exact_sum(p, closed)
    if method == "taichi" or (method == "auto" and (not closed or n < TREE_MIN_NODES)):
        return _writhe_taichi(p, closed)
    estimate = _tree_sum(p, closed, theta, TREE_LEAF, kernel=method == "auto")
    if method == "tree":
        return estimate
    mod2 = closed_writhe_mod2(p)
    snapped = mod2 + 2.0 * round((estimate - mod2) / 2.0)
    if abs(snapped - estimate) > _SNAP_TOLERANCE:
        return _writhe_taichi(p, closed)
    return snapped


def linking_number(curve_a, curve_b) -> float:
    """Gauss linking integral of two closed polygons (an integer for disjoint curves)."""
    init_taichi()
    p = _points(curve_a, "curve_a")
    q = _points(curve_b, "curve_b")
    rows = np.zeros(p.shape[0], dtype=np.float64)
    _link_rows(p, q, rows)
    return math.fsum(rows) / (4.0 * math.pi)


def fuller_writhe(points, axis) -> float:
    """Writhe of an open polygon relative to the straight line along `axis`
    (Fuller 1978): Wr = (1/2π)∫ (e × t)·ṫ/(1 + e·t) ds. Along each geodesic arc
    t_j → t_{j+1} of the tangent indicatrix the integral is exactly the
    signed area of the spherical triangle (e, t_j, t_{j+1}) (its other two
    sides lie on meridians through e, where the integrand vanishes), so

        Wr = (1/2π) Σ_j Ω_j,  tan(Ω_j/2) = e·(t_j × t_{j+1}) / (1 + e·t_j + e·t_{j+1} + t_j·t_{j+1}),

    valid while no tangent points along −e. For a rod whose two ends are
    clamped along e (the tangent indicatrix starts and ends at e) Tw + Wr
    is the linking number of the rod closed far away (Fuller's theorem): it
    changes only by the turns of the clamps."""
    x = _points(points, "points")
    e = np.asarray(axis, dtype=np.float64)
    e = e / np.linalg.norm(e)
    t = np.diff(x, axis=0)
    t /= np.linalg.norm(t, axis=1)[:, None]
    a, b = t[:-1], t[1:]
    num = np.cross(a, b) @ e
    den = 1.0 + a @ e + b @ e + np.einsum("ij,ij->i", a, b)
    return float(np.sum(2.0 * np.arctan2(num, den)) / (2.0 * math.pi))


TETHER_RAY_LENGTHS = 20          # the closing rays of `tether_writhe`: this many nodes each,
TETHER_RAY_REACH = 50.0          # out to this many times the curve's extent, geometrically spaced


def tether_writhe(points, axis) -> float:
    """Fuller's writhe of an open rod whose ends are held along `axis` (`fuller_writhe`), on the
    branch of the curve closed at infinity: Fuller's integral jumps by ±2 whenever a tangent
    passes through −axis (the end loop of a plectoneme does), so its value is the closed
    writhe only modulo 2. The branch is taken from the Gauss writhe of the rod extended by two
    straight rays along the axis (backwards from the first point, forwards from the last; each
    TETHER_RAY_LENGTHS nodes out to TETHER_RAY_REACH × the rod's extent, which fixes the writhe
    far better than the ±1 the choice needs)."""
    x = _points(points, "points")
    e = np.asarray(axis, dtype=np.float64)
    e = e / np.linalg.norm(e)
    wf = fuller_writhe(x, e)
    extent = max(float(np.max(np.linalg.norm(x - x[0], axis=1))), 1e-300)
    reach = extent * np.geomspace(0.05, TETHER_RAY_REACH, TETHER_RAY_LENGTHS)
    head = x[0] - reach[::-1, None] * e
    tail = x[-1] + reach[:, None] * e
    wg = writhe(np.concatenate([head, x, tail]), closed=False)
    return wf + 2.0 * round((wg - wf) / 2.0)
