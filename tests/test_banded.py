"""`banded`: the L D Lᵀ factorisation and solve of symmetric positive-definite
pentadiagonal and tridiagonal matrices, and the Woodbury correction of the
cyclic ones (closed rods), against a dense NumPy solve of the same matrix."""

import numpy as np
import pytest
import taichi as ti

from taichirod import banded

# slots of the work array: the band (a, b, c), the factors (d, l1, l2), the right-hand side, Z (4)
A, B, C, D, L1, L2, RHS, Z = 0, 1, 2, 3, 4, 5, 6, 7
SLOTS = Z + 4
CORNERS = 0          # par[0, 0..2]: A[n−1,0], A[n−2,0], A[n−1,1]
SIZES = (5, 6, 7, 9, 16, 33, 64, 200)


@ti.kernel
def band_solve(ws: ti.types.ndarray(dtype=ti.f64, ndim=3), par: ti.types.ndarray(dtype=ti.f64, ndim=2),
               n: ti.i32, cyclic: ti.template()):
    ti.loop_config(serialize=True)
    for rod in range(1):
        banded.factor(ws, rod, n, A, B, C, D, L1, L2)
        if ti.static(cyclic):
            banded.prepare_cyclic(ws, rod, n, D, L1, L2, Z)
        banded.solve(ws, ws, RHS, rod, n, D, L1, L2)
        if ti.static(cyclic):
            banded.correct_cyclic(ws, par, ws, RHS, rod, n, Z, CORNERS)


@ti.kernel
def band_solve_vec3(ws: ti.types.ndarray(dtype=ti.f64, ndim=3), wv: ti.types.ndarray(dtype=ti.math.vec3, ndim=3),
                    par: ti.types.ndarray(dtype=ti.f64, ndim=2), n: ti.i32, cyclic: ti.template()):
    ti.loop_config(serialize=True)
    for rod in range(1):
        banded.factor(ws, rod, n, A, B, C, D, L1, L2)
        if ti.static(cyclic):
            banded.prepare_cyclic(ws, rod, n, D, L1, L2, Z)
        banded.solve(ws, wv, 0, rod, n, D, L1, L2)
        if ti.static(cyclic):
            banded.correct_cyclic(ws, par, wv, 0, rod, n, Z, CORNERS)


def random_band(n, rng, pentadiagonal, cyclic):
    """Rows (a, b, c) of a random symmetric, strictly diagonally dominant (so SPD)
    band matrix, its corner entries (cyclic) and the dense matrix."""
    a = 6.0 + rng.random(n)
    b = rng.uniform(-1.0, 1.0, n)
    c = rng.uniform(-1.0, 1.0, n) if pentadiagonal else np.zeros(n)
    if not cyclic:
        b[n - 1:] = 0.0
        c[n - 2:] = 0.0
    dense = np.diag(a)
    for i in range(n):
        for off, val in ((1, b[i]), (2, c[i])):
            j = i + off
            if j < n:
                dense[i, j] = dense[j, i] = val
    corners = np.zeros(3)
    if cyclic:
        # the wrap-around of the stencil: A[n−1,0] = b_{n−1}, A[n−2,0] = c_{n−2}, A[n−1,1] = c_{n−1}
        corners[:] = b[n - 1], c[n - 2], c[n - 1]
        for (i, j), val in (((n - 1, 0), corners[0]), ((n - 2, 0), corners[1]), ((n - 1, 1), corners[2])):
            dense[i, j] = dense[j, i] = val
    return a, b, c, corners, dense


def arrays(n, a, b, c, corners):
    ws = np.zeros((1, n, SLOTS))
    ws[0, :, A], ws[0, :, B], ws[0, :, C] = a, b, c
    par = np.zeros((1, 3))
    par[0] = corners
    return ws, par


@pytest.mark.parametrize("pentadiagonal", [True, False], ids=["penta", "tri"])
@pytest.mark.parametrize("cyclic", [False, True], ids=["open", "cyclic"])
def test_band_solve_matches_dense(pentadiagonal, cyclic):
    rng = np.random.default_rng(7 + 2 * pentadiagonal + cyclic)
    for n in SIZES:
        a, b, c, corners, dense = random_band(n, rng, pentadiagonal, cyclic)
        assert np.linalg.eigvalsh(dense).min() > 0.0
        rhs = rng.standard_normal(n)
        ws, par = arrays(n, a, b, c, corners)
        ws[0, :, RHS] = rhs
        ws_t = ti.ndarray(ti.f64, shape=ws.shape)
        par_t = ti.ndarray(ti.f64, shape=par.shape)
        ws_t.from_numpy(ws)
        par_t.from_numpy(par)
        band_solve(ws_t, par_t, n, cyclic)
        got = ws_t.to_numpy()[0, :, RHS]
        want = np.linalg.solve(dense, rhs)
        err = np.linalg.norm(got - want) / np.linalg.norm(want)
        assert err <= 1e-10, (n, err)


@pytest.mark.parametrize("cyclic", [False, True], ids=["open", "cyclic"])
def test_vector_right_hand_sides(cyclic):
    # the same code solves three components at once (the velocity system's vec3 slots)
    rng = np.random.default_rng(11 + cyclic)
    for n in (5, 12, 200):
        a, b, c, corners, dense = random_band(n, rng, True, cyclic)
        rhs = rng.standard_normal((n, 3))
        ws, par = arrays(n, a, b, c, corners)
        ws_t = ti.ndarray(ti.f64, shape=ws.shape)
        par_t = ti.ndarray(ti.f64, shape=par.shape)
        wv_t = ti.Vector.ndarray(3, ti.f64, shape=(1, n, 1))
        ws_t.from_numpy(ws)
        par_t.from_numpy(par)
        wv_t.from_numpy(rhs[None, :, None, :])
        band_solve_vec3(ws_t, wv_t, par_t, n, cyclic)
        got = wv_t.to_numpy()[0, :, 0]
        want = np.linalg.solve(dense, rhs)
        assert np.linalg.norm(got - want) / np.linalg.norm(want) <= 1e-10, n
