"""The NumPy writhe paths and the NumPy min_distance against the Taichi
kernels they replace in the diagnostics, and physical checks.

Tolerances are stated next to each assertion with the value measured when
the test was written (x64 CPU, f64)."""

import math
import sys

import numpy as np
import pytest

import taichirod.writhe  # noqa: F401 - the module (the package exports the function under the same name)
from taichirod.contact import min_distance_rows
from taichirod.diagnostics import min_distance
from taichirod.runtime import init_taichi

W = sys.modules["taichirod.writhe"]


def _t(n):
    return 2.0 * np.pi * np.arange(n) / n


def writhing_ring(n):
    t = _t(n)
    r = 1.0 + 0.1 * np.cos(2 * t)
    return np.stack([r * np.cos(t), r * np.sin(t), 0.3 * np.sin(2 * t) + 0.05 * np.cos(3 * t)], -1)


def supercoil(n, length=4.0, w=0.25, turns=6):
    """A plectoneme-like closed curve: a thin ellipse twisted about its long axis."""
    t = _t(n)
    u, v = length * np.cos(t), w * np.sin(t)
    phi = 2 * np.pi * turns * u / (2 * length)
    return np.stack([u, v * np.cos(phi), v * np.sin(phi)], -1)


def random_knot(n, seed=1):
    rng = np.random.default_rng(seed)
    t = _t(n)
    x = np.zeros((n, 3))
    for m in range(1, 6):
        x += np.cos(m * t)[:, None] * (rng.normal(size=3) / m) + np.sin(m * t)[:, None] * (rng.normal(size=3) / m)
    return x


def trefoil(n):
    t = _t(n)
    return np.stack([(1 + 0.45 * np.cos(3 * t)) * np.cos(2 * t), (1 + 0.45 * np.cos(3 * t)) * np.sin(2 * t),
                     0.45 * np.sin(3 * t)], -1)


CURVES = {"writhing_ring": writhing_ring, "supercoil": supercoil, "random_knot": random_knot, "trefoil": trefoil}


@pytest.mark.parametrize("name", CURVES)
@pytest.mark.parametrize("closed", [True, False], ids=["closed", "open"])
def test_numpy_exact_equals_taichi_kernel(name, closed):
    # Same formula, other summation order: |Δ| ≤ 1e-10 (measured ≤ 1e-14).
    x = CURVES[name](300)
    if not closed:
        x = x[:250]
    a = W.writhe(x, closed=closed, method="exact")
    b = W.writhe(x, closed=closed, method="taichi")
    assert abs(a - b) < 1e-10, (a, b)


@pytest.mark.parametrize("name", CURVES)
def test_fuller_mod2_and_snapped_tree_equal_exact(name):
    # Fuller: Wr ≡ A/2π − 1 (mod 2) from the tangent indicatrix alone; the tree
    # estimate picks the branch. Closed curves, N = 4096 (method "auto"):
    # |Δ| ≤ 1e-10 against the kernel (measured ≤ 1e-12); the tree alone at
    # θ = 0.3 is an approximation: |Δ| < 0.5 required (measured 1e-4 ring,
    # 2e-3 knot, 3e-2 trefoil, 0.2 supercoil).
    x = CURVES[name](4096)
    exact = W.writhe(x, method="taichi")
    r = (W.closed_writhe_mod2(x) - exact) / 2.0
    assert abs(r - round(r)) < 1e-10, r
    assert abs(W.writhe(x, method="tree") - exact) < 0.5
    assert abs(W.writhe(x) - exact) < 1e-10


@pytest.mark.parametrize("tilt", [False, True])
def test_planar_circle_has_zero_writhe(tilt):
    # Every segment pair of a plane curve is coplanar: Wr = 0; exact and tree
    # paths |Wr| ≤ 1e-12 (measured 0 and ≤ 1e-14), auto at N = 4096 too.
    t = _t(4096)
    x = np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], -1)
    if tilt:
        q, _ = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))
        x = x @ q.T + 0.3
    assert abs(W.writhe(x[::16], method="exact")) < 1e-12
    assert abs(W.writhe(x, method="tree")) < 1e-12
    assert abs(W.writhe(x)) < 1e-12


def test_torus_curve_writhe_converges_to_gauss_integral():
    # The inscribed N-gon of the trefoil tends to the smooth curve's Gauss
    # integral -3.425065 (test_writhe.py's quadrature) as O(h²): at N = 256
    # |Δ| ≤ 1e-3 (measured 6e-4 with the exact NumPy sum).
    assert abs(W.writhe(trefoil(256), method="exact") - (-3.425065)) < 1e-3


@pytest.mark.parametrize("name", CURVES)
@pytest.mark.parametrize("closed", [True, False], ids=["closed", "open"])
@pytest.mark.parametrize("n", [40, 700, 3000])
def test_min_distance_equals_kernel(name, closed, n):
    # The same pairs, the same formula: exactly equal (measured: equal) for
    # exclusions 0, 3, 8, 40, noisy curves, open and closed rods.
    init_taichi()
    rng = np.random.default_rng(n)
    x = CURVES[name](n) + 1e-3 * rng.normal(size=(n, 3))
    if not closed:
        x = x[: int(0.8 * n)]
    for excl in (0, 3, 8, 40):
        rows = np.zeros((1, len(x)))
        min_distance_rows(np.ascontiguousarray(x[None]), excl, rows, closed)
        ref = float(rows.min())
        ref = math.inf if ref >= 1e299 else ref
        assert min_distance(x, excl, closed) == ref, (excl, min_distance(x, excl, closed), ref)


@pytest.mark.parametrize("name", CURVES)
def test_tree_near_field_kernel_equals_numpy(name):
    # The "auto" tree sum takes its near field (the leaf pairs) from the `_leaf_rows` kernel, "tree" from
    # NumPy: the same pairs in another order, |Δ| ≤ 1e-10 (measured ≤ 1e-14); the whole tree sum against the
    # exact double sum within the tree's own error at θ = 0.3 (< 0.5, the snapping tolerance).
    init_taichi()
    x = CURVES[name](1200)
    a = W._tree_sum(x, True, W.TREE_THETA, W.TREE_LEAF, kernel=False)
    b = W._tree_sum(x, True, W.TREE_THETA, W.TREE_LEAF, kernel=True)
    assert abs(a - b) < 1e-10, (a, b)
    assert abs(b - W.writhe(x, method="exact")) < 0.5
