"""Symmetric positive-definite banded solves, serial per rod, O(N)
(the implicit systems of `integrators.imex`).

A symmetric matrix of bandwidth 2 (pentadiagonal; tridiagonal when its
second off-diagonal is zero) is given row by row in three scalar work slots:
`a` the diagonal A[i,i], `b` the first off-diagonal A[i,i+1], `c` the
second A[i,i+2]. `factor` computes A = L D Lᵀ (L unit lower triangular with
l1_i = L[i+1,i], l2_i = L[i+2,i]) without pivoting, which is stable for
SPD matrices:

    d_i  = a_i − l1_{i−1}² d_{i−1} − l2_{i−2}² d_{i−2}
    l1_i = (b_i − l1_{i−1} d_{i−1} l2_{i−1}) / d_i,   l2_i = c_i / d_i.

Cyclic matrices (closed rods: the stencil wraps around) are the band part B
plus corner entries in the rows and columns P = {0, 1, n−2, n−1}:
A = B + E C Eᵀ, E the columns e_p, p ∈ P, C the 4×4 corner block. By the
Woodbury identity, with y = B⁻¹r and Z = B⁻¹E (four band solves, once per
factorization),

    A⁻¹r = y − Z w,   (I + C Z_P) w = C y_P     (a 4×4 solve).

The band part of a cyclic SPD stencil matrix is itself SPD (a Toeplitz band
with a non-negative symbol plus a positive diagonal), so no pivoting is
needed. The corner block holds three numbers: A[n−1,0] (first off-diagonal
wrapping around), A[n−2,0] and A[n−1,1] (second off-diagonal); they sit in
three consecutive per-rod parameters starting at `pc`. Needs n ≥ 5 (the
corners must lie outside the band).

Right-hand sides live in any (rod, node, slot) work array, scalar (`ws`) or
vec3 (`wv`): the same code solves both (three components at once).
"""

import taichi as ti


@ti.func
def factor(ws: ti.template(), b, n, a: ti.template(), bs: ti.template(), cs: ti.template(),
           d: ti.template(), l1: ti.template(), l2: ti.template()):
    """L D Lᵀ of the band part of rows 0..n−1 of rod b (entries beyond the band,
    i.e. a cyclic matrix's wrap-around, are left out)."""
    for i in range(n):
        di = ws[b, i, a]
        if i >= 1:
            di -= ws[b, i - 1, l1] ** 2 * ws[b, i - 1, d]
        if i >= 2:
            di -= ws[b, i - 2, l2] ** 2 * ws[b, i - 2, d]
        ws[b, i, d] = di
        off1 = 0.0
        if i <= n - 2:
            off1 = ws[b, i, bs]
            if i >= 1:
                off1 -= ws[b, i - 1, l1] * ws[b, i - 1, d] * ws[b, i - 1, l2]
        ws[b, i, l1] = off1 / di
        off2 = 0.0
        if i <= n - 3:
            off2 = ws[b, i, cs]
        ws[b, i, l2] = off2 / di


@ti.func
def solve(ws: ti.template(), arr: ti.template(), s, b, n,
          d: ti.template(), l1: ti.template(), l2: ti.template()):
    """arr[b, :, s] ← B⁻¹ arr[b, :, s] with the factors of `factor` (in place;
    s a slot, fixed or chosen at run time)."""
    for i in range(1, n):
        y = arr[b, i, s] - ws[b, i - 1, l1] * arr[b, i - 1, s]
        if i >= 2:
            y -= ws[b, i - 2, l2] * arr[b, i - 2, s]
        arr[b, i, s] = y
    for i in range(n):
        arr[b, i, s] = arr[b, i, s] / ws[b, i, d]
    for k in range(1, n):
        i = n - 1 - k
        x = arr[b, i, s] - ws[b, i, l1] * arr[b, i + 1, s]
        if i <= n - 3:
            x -= ws[b, i, l2] * arr[b, i + 2, s]
        arr[b, i, s] = x


@ti.func
def corner_rows(n):
    return ti.Vector([0, 1, n - 2, n - 1])


@ti.func
def prepare_cyclic(ws: ti.template(), b, n, d: ti.template(), l1: ti.template(), l2: ti.template(),
                   z0: ti.template()):
    """Z = B⁻¹E into slots z0..z0+3 (once per factorization)."""
    p = corner_rows(n)
    for k in range(4):
        for i in range(n):
            ws[b, i, z0 + k] = 0.0
        ws[b, p[k], z0 + k] = 1.0
        solve(ws, ws, z0 + k, b, n, d, l1, l2)


@ti.func
def _inverse4(a):
    """Inverse of a 4×4 matrix by Gauss–Jordan with partial pivoting (run-time
    loops: compiles small, unlike the symbolic cofactor expansion)."""
    m = a
    inv = ti.Matrix.identity(ti.f64, 4)
    for c in range(4):
        piv = c
        for r in range(c + 1, 4):
            if ti.abs(m[r, c]) > ti.abs(m[piv, c]):
                piv = r
        for k in range(4):
            tmp = m[c, k]
            m[c, k] = m[piv, k]
            m[piv, k] = tmp
            tmp = inv[c, k]
            inv[c, k] = inv[piv, k]
            inv[piv, k] = tmp
        f = 1.0 / m[c, c]
        for k in range(4):
            m[c, k] *= f
            inv[c, k] *= f
        for r in range(4):
            if r != c:
                g = m[r, c]
                for k in range(4):
                    m[r, k] -= g * m[c, k]
                    inv[r, k] -= g * inv[c, k]
    return inv


@ti.func
def _corner_matrix(par: ti.template(), b, pc: ti.template()):
    c1 = par[b, pc]
    c2a = par[b, pc + 1]
    c2b = par[b, pc + 2]
    return ti.Matrix([[0.0, 0.0, c2a, c1],
                      [0.0, 0.0, 0.0, c2b],
                      [c2a, 0.0, 0.0, 0.0],
                      [c1, c2b, 0.0, 0.0]], ti.f64)


@ti.func
def correct_cyclic(ws: ti.template(), par: ti.template(), arr: ti.template(), s: ti.template(), b, n,
                   z0: ti.template(), pc: ti.template()):
    """After `solve` left y = B⁻¹r in arr[b, :, s]: arr ← y − Z w (Woodbury)."""
    p = corner_rows(n)
    c = _corner_matrix(par, b, pc)
    g = ti.Matrix.identity(ti.f64, 4)
    for k in range(4):
        for l in range(4):
            acc = 0.0
            for q in range(4):
                acc += c[k, q] * ws[b, p[q], z0 + l]
            g[k, l] += acc
    gi = _inverse4(g)
    m = ti.Matrix.zero(ti.f64, 4, 4)          # w = M y_P, M = G⁻¹C: run-time loops, not the unrolled `@`
    for k in range(4):
        for l in range(4):
            acc = 0.0
            for q in range(4):
                acc += gi[k, q] * c[q, l]
            m[k, l] = acc
    y0 = arr[b, p[0], s]
    y1 = arr[b, p[1], s]
    y2 = arr[b, p[2], s]
    y3 = arr[b, p[3], s]
    w0 = m[0, 0] * y0 + m[0, 1] * y1 + m[0, 2] * y2 + m[0, 3] * y3
    w1 = m[1, 0] * y0 + m[1, 1] * y1 + m[1, 2] * y2 + m[1, 3] * y3
    w2 = m[2, 0] * y0 + m[2, 1] * y1 + m[2, 2] * y2 + m[2, 3] * y3
    w3 = m[3, 0] * y0 + m[3, 1] * y1 + m[3, 2] * y2 + m[3, 3] * y3
    for i in range(n):
        arr[b, i, s] = arr[b, i, s] - (ws[b, i, z0] * w0 + ws[b, i, z0 + 1] * w1
                                       + ws[b, i, z0 + 2] * w2 + ws[b, i, z0 + 3] * w3)
