"""`tridiagonal`: the tension matrix of paper eqs. 17–18, solved by
`solve_rod` (RK4's Thomas / Sherman–Morrison) and by `factor_lean` +
`solve_lean` (the implicit integrator's), open and closed, against a dense
solve of the same matrix assembled in NumPy from the tangents."""

import numpy as np
import pytest
import taichi as ti

from taichirod import layout, tridiagonal

VEC3 = ti.types.ndarray(dtype=ti.math.vec3, ndim=3)
SCA3 = ti.types.ndarray(dtype=ti.f64, ndim=3)
SCA2 = ti.types.ndarray(dtype=ti.f64, ndim=2)


@ti.kernel
def tension_solve(wv: VEC3, ws: SCA3, par: SCA2, n: ti.i32, h: ti.f64, closed: ti.template(), lean: ti.template()):
    ti.loop_config(serialize=True)
    for rod in range(1):
        if ti.static(lean):
            tridiagonal.factor_lean(wv, ws, par, rod, n, closed, 0)
            tridiagonal.solve_lean(ws, par, rod, n, closed)
        else:
            tridiagonal.solve_rod(wv, ws, rod, n, h, closed)


def tangents(n, closed, rng):
    """Unit edge tangents of a smooth random curve (a wavy circle or a wavy line)."""
    ne = n if closed else n - 1
    s = np.arange(ne) / ne
    if closed:
        angle = 2.0 * np.pi * s
        t = np.stack([-np.sin(angle), np.cos(angle), 0.3 * np.sin(3 * angle)], axis=1)
    else:
        t = np.stack([np.ones(ne), 0.5 * np.sin(5 * s), 0.5 * np.cos(3 * s)], axis=1)
    t += 0.2 * rng.standard_normal(t.shape)
    return t / np.linalg.norm(t, axis=1, keepdims=True)


def dense_tension_matrix(t, n, h, closed):
    """Row j: (t_j·t_{j−1}/μ_j) T_{j−1} − (1/μ_j + 1/μ_{j+1}) T_j + (t_j·t_{j+1}/μ_{j+1}) T_{j+1}."""
    ne = len(t)
    mu = np.full(n, h)
    if not closed:
        mu[0] = mu[-1] = 0.5 * h
    m = np.zeros((ne, ne))
    for j in range(ne):
        k = (j + 1) % n
        m[j, j] = -(1.0 / mu[j] + 1.0 / mu[k])
        if closed or j > 0:
            m[j, (j - 1) % ne] += t[j] @ t[(j - 1) % ne] / mu[j]
        if closed or j < ne - 1:
            m[j, (j + 1) % ne] += t[j] @ t[(j + 1) % ne] / mu[k]
    return m


@pytest.mark.parametrize("lean", [False, True], ids=["solve_rod", "factor_lean"])
@pytest.mark.parametrize("closed", [False, True], ids=["open", "closed"])
def test_tension_solve_matches_dense(closed, lean):
    rng = np.random.default_rng(3 + closed + 2 * lean)
    h = 0.1
    for n in (5, 8, 17, 64, 200):
        t = tangents(n, closed, rng)
        ne = len(t)
        rhs = rng.standard_normal(ne)
        wv = np.zeros((1, n, layout.NV, 3))
        wv[0, :ne, layout.V_T] = t
        ws = np.zeros((1, n, layout.NS))
        ws[0, :ne, layout.S_RHS] = rhs
        par = np.zeros((1, layout.NP))
        par[0, layout.P_IH] = 1.0 / h
        wv_t = ti.Vector.ndarray(3, ti.f64, shape=(1, n, layout.NV))
        ws_t = ti.ndarray(ti.f64, shape=ws.shape)
        par_t = ti.ndarray(ti.f64, shape=par.shape)
        wv_t.from_numpy(wv)
        ws_t.from_numpy(ws)
        par_t.from_numpy(par)
        tension_solve(wv_t, ws_t, par_t, n, h, closed, lean)
        got = ws_t.to_numpy()[0, :ne, layout.S_SOL]
        want = np.linalg.solve(dense_tension_matrix(t, n, h, closed), rhs)
        err = np.linalg.norm(got - want) / np.linalg.norm(want)
        assert err <= 1e-10, (n, err)
