"""Physical / mathematical laws obeyed by `taichirod.writhe` and
`taichirod.linking_number` (paper eqs. 14-15).

Every test states its tolerance next to the assertion together with the value
measured when the test was written (Taichi 1.7.4, x64 CPU, f64), so a
regression shows up as a change of orders of magnitude, not of round-off.
"""

import math

import numpy as np
import pytest

import taichirod

TWO_PI = 2.0 * math.pi


# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------

def _random_rotation(rng):
    """A proper rotation matrix (det = +1) drawn from a seeded generator."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def _circle_param(n):
    return TWO_PI * np.arange(n) / n


# (2,3) torus knot = trefoil, with analytic derivative for the quadrature.
_R, _r = 1.0, 0.45


def trefoil(t):
    c3, s3, c2, s2 = np.cos(3 * t), np.sin(3 * t), np.cos(2 * t), np.sin(2 * t)
    return np.stack([(_R + _r * c3) * c2, (_R + _r * c3) * s2, _r * s3], axis=-1)


def trefoil_deriv(t):
    c3, s3, c2, s2 = np.cos(3 * t), np.sin(3 * t), np.cos(2 * t), np.sin(2 * t)
    return np.stack([-3 * _r * s3 * c2 - 2 * (_R + _r * c3) * s2,
                     -3 * _r * s3 * s2 + 2 * (_R + _r * c3) * c2,
                     3 * _r * c3], axis=-1)


def coiled_ring(t):
    """An unknotted, strongly non-planar ring: a (1,5) torus curve with an
    extra asymmetric wobble (so that its writhe is far from an integer)."""
    a = 0.2
    rho = 1.0 + a * np.cos(5 * t) + 0.1 * np.sin(2 * t)
    return np.stack([rho * np.cos(t), rho * np.sin(t),
                     a * np.sin(5 * t) + 0.15 * np.cos(3 * t)], axis=-1)


def gauss_writhe_quadrature(x_of_t, dx_of_t, m, a=0.0, b=TWO_PI, block=250):
    """Eq. 14 of the paper on the smooth curve X(t), t in [a, b]:

        Wr = 1/(4 pi) ∫∫ (X'(t') x X'(t)) . (X(t') - X(t)) / |X(t') - X(t)|^3 dt' dt

    (the integral is parametrisation invariant, so the analytic derivative
    replaces T ds). The integrand is continuous and -> 0 on the diagonal (it
    behaves like |t - t'| there), so the midpoint rule on an m x m grid with
    the diagonal set to 0 converges as O(h^2), both for a closed curve
    ([0, 2 pi), periodic) and for an open arc. Vectorised in row blocks of
    `block` x m."""
    h = (b - a) / m
    t = a + (np.arange(m) + 0.5) * h
    x, dx = x_of_t(t), dx_of_t(t)
    total = 0.0
    for lo in range(0, m, block):
        hi = min(m, lo + block)
        rows = np.arange(lo, hi)
        sep = x[None, :, :] - x[lo:hi, None, :]          # X(t') - X(t); t = row
        cr = np.cross(dx[None, :, :], dx[lo:hi, None, :])  # X'(t') x X'(t)
        num = np.einsum("ijk,ijk->ij", cr, sep)
        d2 = np.einsum("ijk,ijk->ij", sep, sep)
        d2[rows - lo, rows] = 1.0
        f = num / d2 ** 1.5
        f[rows - lo, rows] = 0.0
        total += math.fsum(f.sum(axis=1))
    return total * h * h / (4.0 * math.pi)


def _rodrigues(v, axis, c, s):
    """Rotate v about the unit vector `axis` by the angle with cos c, sin s."""
    return v * c + np.cross(axis, v) * s + axis * np.dot(axis, v) * (1.0 - c)


def _transport(t_prev, t_next, v):
    """Discrete parallel transport: the rotation taking t_prev to t_next
    (about t_prev x t_next) applied to v."""
    axis = np.cross(t_prev, t_next)
    s = np.linalg.norm(axis)
    if s == 0.0:
        return v.copy()
    return _rodrigues(v, axis / s, float(np.dot(t_prev, t_next)), s)


def parallel_frame(x):
    """Parallel-transported unit normals D_i (one per edge i = x_i -> x_{i+1}
    of the closed polygon), edge tangents T_i and the holonomy angle alpha:
    transporting D_{N-1} on to edge 0 gives D_0 rotated by alpha about T_0."""
    n = len(x)
    e = np.roll(x, -1, axis=0) - x
    tan = e / np.linalg.norm(e, axis=1)[:, None]
    a = np.array([0.3, -0.5, 0.8])
    d = np.empty_like(x)
    d[0] = a - tan[0] * np.dot(a, tan[0])
    d[0] /= np.linalg.norm(d[0])
    for i in range(1, n):
        d[i] = _transport(tan[i - 1], tan[i], d[i - 1])
    d_back = _transport(tan[n - 1], tan[0], d[n - 1])
    alpha = math.atan2(np.dot(np.cross(d[0], d_back), tan[0]), np.dot(d[0], d_back))
    return d, tan, alpha


# --------------------------------------------------------------------------
# 1. planar curves have zero writhe
# --------------------------------------------------------------------------

def _planar_cases():
    rng = np.random.default_rng(20240611)
    cases = {}
    t = _circle_param(200)
    cases["circle"] = (np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], -1), True)
    cases["ellipse"] = (np.stack([2.5 * np.cos(t), 0.7 * np.sin(t), np.zeros_like(t)], -1), True)
    # random smooth star-shaped closed curve r(theta) = 1 + small Fourier series
    t = _circle_param(300)
    rad = np.ones_like(t)
    for m in range(2, 7):
        a, b = rng.uniform(-0.06, 0.06, size=2)
        rad += a * np.cos(m * t) + b * np.sin(m * t)
    assert rad.min() > 0.5
    cases["random_smooth"] = (np.stack([rad * np.cos(t), rad * np.sin(t), np.zeros_like(t)], -1), True)
    # planar open random walk (segments may cross: still Wr = 0 in a plane)
    steps = rng.normal(size=(120, 2))
    walk = np.concatenate([np.zeros((1, 2)), np.cumsum(steps, axis=0)])
    cases["open_walk"] = (np.column_stack([walk, np.zeros(len(walk))]), False)
    return cases


@pytest.mark.parametrize("name", ["circle", "ellipse", "random_smooth", "open_walk"])
@pytest.mark.parametrize("tilted", [False, True], ids=["xy_plane", "tilted_plane"])
def test_planar_curves_have_zero_writhe(name, tilted):
    # Law: every pair of segments of a planar curve is coplanar, so each
    # Gauss-integral term of eq. 14 vanishes and Wr = 0 exactly.
    # In the tilted case the plane is a generic (rotated, shifted) plane, so
    # the triple products are round-off sized rather than exactly 0.
    # Tolerance 1e-12 (measured: exactly 0.0 in every case).
    pts, closed = _planar_cases()[name]
    if tilted:
        rot = _random_rotation(np.random.default_rng(7))
        pts = pts @ rot.T + np.array([0.3, -1.2, 2.0])
    wr = taichirod.writhe(pts, closed=closed)
    assert abs(wr) < 1e-12, wr


def test_almost_straight_open_polyline_has_zero_writhe():
    # Law: a straight line has Wr = 0. With 1e-15 round-off noise the segment
    # pairs are degenerate (cross products at round-off level); the solid
    # angle formula would produce O(1) garbage there, so the implementation
    # must count them as 0. Tolerance 1e-12 (measured: exactly 0.0).
    rng = np.random.default_rng(3)
    n = 200
    direction = np.array([0.48, -0.6, 0.64])
    direction /= np.linalg.norm(direction)
    pts = np.linspace(0.0, 2.0, n)[:, None] * direction + np.array([0.1, 0.2, 0.3])
    pts = pts + 1e-15 * rng.uniform(-1.0, 1.0, size=pts.shape)
    wr = taichirod.writhe(pts, closed=False)
    assert abs(wr) < 1e-12, wr


# --------------------------------------------------------------------------
# 2. trefoil: polygon writhe vs. quadrature of eq. 14
# --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def trefoil_quadrature():
    """Reference value of eq. 14 on the smooth trefoil, with a convergence
    check of the reference itself."""
    q_coarse = gauss_writhe_quadrature(trefoil, trefoil_deriv, 1000)
    q_fine = gauss_writhe_quadrature(trefoil, trefoil_deriv, 2000)
    # The quadrature is O(h^2) (kink of the integrand on the diagonal):
    # measured |q(1000) - q(2000)| = 2.1e-6, so q(2000) is within ~0.7e-6 of
    # the exact integral; require < 1e-4 so the reference is 10x better than
    # the 1e-3 tolerance it is used with.
    assert abs(q_coarse - q_fine) < 1e-4, (q_coarse, q_fine)
    return q_fine


def test_trefoil_writhe_matches_gauss_integral(trefoil_quadrature):
    # Law: the exact polygon writhe of an inscribed N-gon converges to eq. 14
    # of the smooth curve as O(h^2). Tolerance 1e-3 at N = 500
    # (measured: polygon -3.424866, quadrature -3.425065, error 1.98e-4).
    n = 500
    wr = taichirod.writhe(trefoil(_circle_param(n)))
    # Same orientation in both: same sign and a trefoil-sized |Wr| (~3.4).
    assert np.sign(wr) == np.sign(trefoil_quadrature)
    assert 3.0 < abs(wr) < 4.0, wr
    assert abs(wr - trefoil_quadrature) < 1e-3, (wr, trefoil_quadrature)


def test_trefoil_writhe_converges_second_order(trefoil_quadrature):
    # Law: polygon error is O(h^2), so halving h divides it by ~4.
    # Tolerance: ratio in [3.6, 4.4] (measured: errors 7.95e-4 at N = 250 and
    # 1.98e-4 at N = 500, ratio 4.007).
    err = [taichirod.writhe(trefoil(_circle_param(n))) - trefoil_quadrature for n in (250, 500)]
    ratio = err[0] / err[1]
    assert 3.6 < ratio < 4.4, (err, ratio)


def test_open_trefoil_arc_writhe_matches_gauss_integral():
    # Law: for an open curve eq. 14 is still well defined (no longer
    # topological); the inscribed open polyline converges to it as O(h^2).
    # Arc t in [0, 4 pi / 3] of the trefoil, N = 400 points including both
    # ends. Tolerance 1e-3 (measured: polyline -1.176718, quadrature
    # -1.176811 (M = 2000; M = 1000 differs by 5.7e-7), error 9.3e-5).
    # The same points read as a closed polygon give a different value
    # (measured +0.48), so this also checks that closed=False is honoured.
    a, b = 0.0, 2.0 * TWO_PI / 3.0
    q_coarse = gauss_writhe_quadrature(trefoil, trefoil_deriv, 1000, a, b)
    q_fine = gauss_writhe_quadrature(trefoil, trefoil_deriv, 2000, a, b)
    assert abs(q_coarse - q_fine) < 1e-4, (q_coarse, q_fine)
    pts = trefoil(np.linspace(a, b, 400))
    wr_open = taichirod.writhe(pts, closed=False)
    assert abs(wr_open - q_fine) < 1e-3, (wr_open, q_fine)
    assert abs(taichirod.writhe(pts, closed=True) - wr_open) > 0.5
    # Closing the polyline explicitly (repeating the first point) gives the
    # closed polygon's writhe: same segments, the extra vertex pair is
    # adjacent and contributes 0. Tolerance 1e-12 (measured exactly 0.0).
    closed_pts = trefoil(_circle_param(300))
    assert abs(taichirod.writhe(np.vstack([closed_pts, closed_pts[:1]]), closed=False)
               - taichirod.writhe(closed_pts)) < 1e-12


def test_writhe_mirror_and_reversal():
    # Laws: Wr is a pseudo-scalar, so a mirror image (z -> -z) flips its sign;
    # Wr does not depend on the orientation of the curve, so reversing the
    # point order leaves it unchanged. Tolerance 1e-12 for both
    # (measured: mirror sum exactly 0.0, reversal difference 8.9e-16).
    pts = trefoil(_circle_param(450))
    wr = taichirod.writhe(pts)
    mirrored = pts * np.array([1.0, 1.0, -1.0])
    assert abs(taichirod.writhe(mirrored) + wr) < 1e-12
    assert abs(taichirod.writhe(pts[::-1]) - wr) < 1e-12
    # Cyclic relabelling of the closed polygon is the same polygon.
    assert abs(taichirod.writhe(np.roll(pts, 37, axis=0)) - wr) < 1e-12
    # Sanity: the test is not vacuous (a mirror-symmetric value would be 0).
    assert abs(wr) > 3.0


def test_writhe_invariant_under_similarity():
    # Law: Wr is invariant under proper rigid motions and uniform scaling
    # (eq. 14 is scale free). Tolerance 1e-10 (measured: 1.3e-12; the shift
    # costs a few digits of relative precision in the point differences).
    rng = np.random.default_rng(11)
    pts = coiled_ring(_circle_param(300))
    wr = taichirod.writhe(pts)
    moved = 7.3 * pts @ _random_rotation(rng).T + np.array([3.0, -2.0, 5.0])
    assert abs(taichirod.writhe(moved) - wr) < 1e-10
    assert abs(wr) > 0.1  # non-trivial value


# --------------------------------------------------------------------------
# 3. Călugăreanu: Lk(X, X + eps V) = Tw + Wr
# --------------------------------------------------------------------------

def _ribbon(x, n_target, eps_rel):
    """Ribbon edge X + eps V with V the parallel-transported frame plus a
    uniform extra rotation about the tangent of total angle 2 pi k - alpha
    (alpha = holonomy), so that V closes after one circuit. Returns the
    second edge, Tw = (2 pi k - alpha) / 2 pi, Wr and the discrete
    Fuller defect Wr - alpha / 2 pi (an integer for a polygon)."""
    n = len(x)
    d, tan, alpha = parallel_frame(x)
    wr = taichirod.writhe(x)
    fuller = wr - alpha / TWO_PI       # Tw + Wr = k + fuller
    k = n_target - round(fuller)       # so that Tw + Wr = n_target
    total = TWO_PI * k - alpha
    theta = total * np.arange(n) / n
    v = np.cos(theta)[:, None] * d + np.sin(theta)[:, None] * np.cross(tan, d)
    size = np.max(np.linalg.norm(x - x.mean(axis=0), axis=1))
    return x + eps_rel * size * v, total / TWO_PI, wr, fuller


@pytest.mark.parametrize("curve,n_pts", [(trefoil, 400), (coiled_ring, 300)],
                         ids=["trefoil", "coiled_ring"])
@pytest.mark.parametrize("n_link", [0, 3, -2])
def test_calugareanu_ribbon_linking(curve, n_pts, n_link):
    x = curve(_circle_param(n_pts))
    y, tw, wr, fuller = _ribbon(x, n_link, 1e-3)
    # The curve must be genuinely non-planar for this to test anything:
    # Wr is far from an integer (trefoil -3.42, coiled ring -1.38).
    assert abs(wr - round(wr)) > 0.2, wr
    lk = taichirod.linking_number(x, y)
    # (a) Law: the Gauss linking integral of two disjoint closed curves is an
    # integer. Tolerance 1e-8 (measured: <= 1.2e-11 for these cases; the
    # asin-based solid angle loses ~half its digits for the nearly parallel
    # close pairs of a thin ribbon, so 1e-8 leaves a 1000x margin).
    assert abs(lk - round(lk)) < 1e-8, lk
    # (b) Law (eq. 15, Călugăreanu-White): Lk = Tw + Wr. For a polygon with
    # the discrete parallel-transport frame the relation is exact (discrete
    # Fuller: holonomy alpha = 2 pi Wr mod 2 pi), so the only error is
    # round-off. Tolerance 1e-8 on the Fuller defect and on Lk - (Tw + Wr)
    # (measured: |fuller - round(fuller)| <= 2e-12, |Lk - Tw - Wr| <= 1.1e-11).
    assert abs(fuller - round(fuller)) < 1e-8, fuller
    assert abs(lk - (tw + wr)) < 1e-8, (lk, tw, wr)
    assert round(lk) == n_link
    # Lk is topological: a 10x wider ribbon (still thin) links the same.
    y_wide, _, _, _ = _ribbon(x, n_link, 1e-2)
    assert abs(taichirod.linking_number(x, y_wide) - n_link) < 1e-8


def _circle(center, normal_axis, radius, n, phase=0.0):
    """Closed polygon on a circle; normal_axis 'z' -> xy plane, 'y' -> xz plane
    (oriented by t -> (cos t, sin t) in the first and second listed axes)."""
    t = _circle_param(n) + phase
    c, s, z = radius * np.cos(t), radius * np.sin(t), np.zeros_like(t)
    if normal_axis == "z":
        pts = np.stack([c, s, z], -1)
    else:  # xz plane
        pts = np.stack([c, z, s], -1)
    return pts + np.asarray(center, dtype=float)


@pytest.mark.parametrize("seed", [0, 1])
def test_linking_number_separated_circles_and_hopf_link(seed):
    rot = _random_rotation(np.random.default_rng(seed))
    shift = np.array([0.4, -0.7, 1.1])

    def place(p):
        return p @ rot.T + shift

    a = place(_circle([0, 0, 0], "z", 1.0, 64))
    # Law: unlinked (separated) curves have Lk = 0. Tolerance 1e-10
    # (measured 4.7e-13). The second circle is tilted so no pair is coplanar.
    b_far = place(_circle([3.0, 0.5, 0.2], "y", 1.0, 50, phase=0.3))
    assert abs(taichirod.linking_number(a, b_far)) < 1e-10
    assert abs(taichirod.linking_number(b_far, a)) < 1e-10
    # Law: a Hopf link has Lk = +-1. Circle B (xz plane, centred at (1,0,0))
    # passes through the disk of the counter-clockwise circle A at the origin
    # going in the -z direction, so with the Gauss/right-hand convention
    # Lk = -1 (a rotation preserves it). Tolerance 1e-10 (measured <= 1.8e-14).
    b_hopf = place(_circle([1.0, 0, 0], "y", 1.0, 50, phase=0.3))
    lk_ab = taichirod.linking_number(a, b_hopf)
    lk_ba = taichirod.linking_number(b_hopf, a)
    assert abs(lk_ab - (-1.0)) < 1e-10, lk_ab
    # Law: the Gauss linking integral is symmetric in its two curves.
    assert abs(lk_ab - lk_ba) < 1e-10
    # Law: reversing one curve flips the sign; mirroring flips it too.
    assert abs(taichirod.linking_number(a[::-1], b_hopf) - 1.0) < 1e-10
    assert abs(taichirod.linking_number(-a, -b_hopf) - 1.0) < 1e-10


# --------------------------------------------------------------------------
# 4. input validation
# --------------------------------------------------------------------------

@pytest.mark.parametrize("shape", [(10, 2), (10,), (3, 10), (1, 3), (0, 3), (4, 3, 1)])
def test_writhe_rejects_bad_shapes(shape):
    # Contract: anything that is not an (N, 3) array with N >= 2 is a
    # ValueError whose message names the expected shape and the one received.
    bad = np.zeros(shape)
    with pytest.raises(ValueError, match=r"expected an \(N, 3\) array") as info:
        taichirod.writhe(bad)
    assert str(shape).replace(" ", "") in str(info.value).replace(" ", "")


def test_linking_number_rejects_bad_shapes():
    good = _circle([0, 0, 0], "z", 1.0, 16)
    with pytest.raises(ValueError, match=r"curve_b: expected an \(N, 3\) array"):
        taichirod.linking_number(good, np.zeros((16, 2)))
    with pytest.raises(ValueError, match=r"curve_a: expected an \(N, 3\) array"):
        taichirod.linking_number(np.zeros(16), good)


def test_linking_number_of_very_thin_ribbon_is_integer():
    # The atan2 (Van Oosterom–Strackee) solid angle keeps full precision for
    # close, nearly parallel segments: a ribbon of width 1e-8 still links to an
    # integer within 1e-12 (the asin form lost ~1e-8 here).
    t = 2 * np.pi * np.arange(400) / 400
    x = np.stack([np.cos(t), np.sin(t), 0.3 * np.sin(3 * t)], -1)
    for eps in (1e-3, 1e-6, 1e-8):
        lk = taichirod.linking_number(x, x + eps * np.array([0.0, 0.0, 1.0]))
        assert abs(lk - round(lk)) < 1e-12, (eps, lk)


def _looped_tether(lift):
    """A straight rod along x with one loop of radius 1 (rising by 0.3 over the loop, so the
    strands cross 0.3 apart), its height along the loop 0.3·θ/2π + lift·sin θ: lift > 0.048 turns
    the loop's tangent at θ = π to pass below −x̂, lift < 0 above."""
    a = np.stack([np.linspace(-6, 0, 61), np.zeros(61), np.zeros(61)], 1)
    th = np.linspace(0, 2 * np.pi, 121)[1:]
    loop = np.stack([np.sin(th), 1 - np.cos(th), 0.3 * th / (2 * np.pi) + lift * np.sin(th)], 1)
    b = np.stack([np.linspace(0, 6, 61)[1:], np.zeros(60), np.full(60, 0.3)], 1)
    return np.concatenate([a, loop, b])


def test_tether_writhe_is_the_closed_branch_of_fullers():
    # A tether with one loop, held along x at both ends: Fuller's integral (relative to x) is the
    # writhe of the rod closed at infinity only modulo 2 (here it jumps to −1.0453 when the loop's
    # tangent passes below −x̂); `tether_writhe` picks the branch from the Gauss writhe with short
    # closing rays and equals the Gauss writhe with rays to 1e4 × the extent to 1e-6, either way.
    from taichirod.writhe import fuller_writhe, tether_writhe, writhe
    e = np.array([1.0, 0.0, 0.0])
    ray = np.geomspace(0.1, 1e4, 400)
    jumps = []
    for lift in (0.2, -0.2):
        x = _looped_tether(lift)
        ext = np.concatenate([x[0] - ray[::-1, None] * e, x, x[-1] + ray[:, None] * e])
        ref = writhe(ext, closed=False, method="exact")
        wt = tether_writhe(x, e)
        wf = fuller_writhe(x, e)
        print(f"lift {lift}: Fuller {wf:.6f}, tether {wt:.6f}, closed by long rays {ref:.6f}")
        assert abs(wt - ref) < 1e-6
        assert abs((wt - wf) / 2.0 - round((wt - wf) / 2.0)) < 1e-12
        jumps.append(round(wt - wf))
    assert jumps == [2, 0]
