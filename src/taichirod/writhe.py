"""Exact writhe of a polygon and the Gauss linking number of two polygons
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

The kernel is parallel over rows (one segment i against all j); each row is
summed serially and the rows are added in NumPy, so results are
deterministic.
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


def _points(points, name: str) -> np.ndarray:
    p = np.ascontiguousarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2:
        raise ValueError(f"{name}: expected an (N, 3) array with N >= 2, got shape {p.shape}")
    return p


def writhe(points, closed: bool = True) -> float:
    """Exact writhe of the polygon through `points` ((N, 3) array).

    `closed=True` joins the last point to the first. For an open polyline
    this is the writhe of the open curve (not a topological quantity).
    """
    init_taichi()
    p = _points(points, "points")
    n = p.shape[0]
    if n < 4:
        return 0.0
    rows = np.zeros(n, dtype=np.float64)
    _writhe_rows(p, int(bool(closed)), rows)
    return math.fsum(rows) / (4.0 * math.pi)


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
