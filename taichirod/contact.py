"""Self-contact (paper section 5): a stiff repulsive r⁻¹⁰ law between
discretization points that are not near neighbours along the rod.

Pair potential (force-shifted so force and energy are continuous at the
cutoff r_c), with u = r/(2a), a the filament radius:

    U(r) = k h² [φ(u) − φ(u_c) − (u − u_c) φ'(u_c)],  φ(u) = u^{-10}/10,
    force on i:  k h²/(2a) (u^{-11} − u_c^{-11}) r̂_ij,

"charge" h per node (a line density), k = strength·Γ⁻¹/a³ (the bending
energy density of curvature 1/a per unit length). Pairs fewer than
`exclusion` nodes apart along the rod are skipped.

Screened electrostatics (`[contact] debye_length`, `dh_strength`, or `[physical] salt`) add a
Debye–Hückel repulsion between the same pairs (`screened_pair`; the constants in
`taichirod.electrostatics`):

    U(r) = q h² φ(r) S(r),  φ(r) = e^{−r/λ}/r,  q = kT·l_B·ν²,

switched smoothly to zero (S) over [r_D − 2λ, r_D], r_D = dh_cutoff·λ. The hash's cell is then
the larger cutoff.

Neighbours come from a spatial hash rebuilt from the stage positions in
every RK stage: cell size r_c, a counting sort of the nodes into M = 2^k ≥ 2N
buckets (serial per rod, so bucket order is node order and the force sums
are deterministic), then each node visits the 27 cells around it and keeps
entries whose cell matches (hash collisions cost a check, never a double
count). Cost O(N) per stage.

`cells` (i32, (B, K)) holds per rod: bucket starts [0, M], then the sorted
node list [M+1, M+1+N), then each node's cell (3 ints) from M+1+N on.
"""

import numpy as np
import taichi as ti

from . import layout
from .runtime import init_taichi

HASH_P = (73856093, 19349663, 83492791)


def hash_buckets(n: int) -> int:
    m = 1
    while m < 2 * n:
        m *= 2
    return m


def cells_size(n: int) -> int:
    m = hash_buckets(n)
    return m + 1 + n + 3 * n


@ti.func
def pair_force(r, two_a, rc, kh2):
    """(force on the first point, pair energy) for separation vector r, |r| < r_c."""
    d = r.norm()
    u = d / two_a
    uc = rc / two_a
    inv_u10 = 1.0 / (u ** 10)
    inv_uc10 = 1.0 / (uc ** 10)
    energy = kh2 * (inv_u10 / 10.0 - inv_uc10 / 10.0 + (u - uc) * inv_uc10 / uc)
    fmag = kh2 / two_a * (inv_u10 / u - inv_uc10 / uc)
    return (fmag / d) * r, energy


@ti.func
def arc_separation(i, j, n, closed: ti.template()):
    d = ti.abs(i - j)
    if ti.static(closed):
        d = ti.min(d, n - d)
    return d


@ti.func
def cell_of(p, rc):
    return ti.Vector([ti.cast(ti.floor(p[0] / rc), ti.i32), ti.cast(ti.floor(p[1] / rc), ti.i32),
                      ti.cast(ti.floor(p[2] / rc), ti.i32)])


@ti.func
def bucket_of(c, m):
    hsh = (c[0] * HASH_P[0]) ^ (c[1] * HASH_P[1]) ^ (c[2] * HASH_P[2])
    return hsh & (m - 1)


@ti.func
def table_size(n):
    m = 1
    while m < 2 * n:
        m *= 2
    return m


@ti.func
def build_hash(wv: ti.template(), par: ti.template(), cells: ti.template(), b0, b1, n):
    """Counting sort of the stage positions V_XS into hash buckets (serial per rod)."""
    for b in range(b0, b1):
        m = table_size(n)
        rc = par[b, layout.P_CCUT]
        base_list = m + 1
        base_cell = m + 1 + n
        for k in range(m + 1):
            cells[b, k] = 0
        for i in range(n):
            c = cell_of(wv[b, i, layout.V_XS], rc)
            cells[b, base_cell + 3 * i] = c[0]
            cells[b, base_cell + 3 * i + 1] = c[1]
            cells[b, base_cell + 3 * i + 2] = c[2]
            cells[b, bucket_of(c, m) + 1] += 1
        for k in range(m):
            cells[b, k + 1] += cells[b, k]
        # fill in node order; use the list slots of each bucket as a cursor
        for i in range(n):
            c = ti.Vector([cells[b, base_cell + 3 * i], cells[b, base_cell + 3 * i + 1],
                           cells[b, base_cell + 3 * i + 2]])
            k = bucket_of(c, m)
            pos = cells[b, k]
            cells[b, k] += 1
            cells[b, base_list + pos] = i
        # the starts were advanced to the ends: shift back
        for kk in range(m):
            k = m - kk
            cells[b, k] = cells[b, k - 1]
        cells[b, 0] = 0


@ti.func
def screened_pair(r, d, lam, rc, qh2):
    """(force on the first point, pair energy) of the Debye–Hückel law at separation vector r,
    |r| = d < r_c: U = q h² φ(d) S(d), φ(r) = e^{−r/λ}/r, switched off smoothly over the last two
    Debye lengths (S = 1 − 10t³ + 15t⁴ − 6t⁵, t = (d − r_s)/(r_c − r_s), r_s = r_c − 2λ: force and
    its derivative continuous; a force shift would subtract φ(r_c) from every pair within r_c, an
    error that grows as r_c² for two crossing strands)."""
    phi = ti.exp(-d / lam) / d
    g = phi * (1.0 / d + 1.0 / lam)          # −φ'(d)
    sw = 1.0
    dsw = 0.0
    rs = rc - 2.0 * lam
    if d > rs:
        t = (d - rs) / (rc - rs)
        sw = 1.0 - t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
        dsw = -30.0 * t * t * (1.0 - t) * (1.0 - t) / (rc - rs)
    return (qh2 * (g * sw - phi * dsw) / d) * r, qh2 * phi * sw


@ti.func
def pair_term(wv: ti.template(), par: ti.template(), b, i, j, n, closed: ti.template()):
    """(force on i, pair energy, 1) from node j if the pair interacts (within the cutoff of the
    r⁻¹⁰ law or of the Debye–Hückel law), else zeros."""
    rc = par[b, layout.P_CCUT]
    df = ti.Vector([0.0, 0.0, 0.0])
    de = 0.0
    hit = 0
    if arc_separation(i, j, n, closed) > ti.cast(par[b, layout.P_CEXCL], ti.i32):
        r = wv[b, i, layout.V_XS] - wv[b, j, layout.V_XS]
        rr = r.dot(r)
        if rr < rc * rc:
            rc10 = par[b, layout.P_R10C]
            if rr < rc10 * rc10:
                kh2 = par[b, layout.P_CSTR] * par[b, layout.P_H] * par[b, layout.P_H]
                df, de = pair_force(r, 2.0 * par[b, layout.P_CRAD], rc10, kh2)
            q = par[b, layout.P_DHQ]
            if q > 0.0:
                rcd = par[b, layout.P_DHC]
                if rr < rcd * rcd:
                    dfs, des = screened_pair(r, ti.sqrt(rr), par[b, layout.P_DHL], rcd, q * par[b, layout.P_H] ** 2)
                    df += dfs
                    de += des
            hit = 1
    return df, de, hit


@ti.func
def hashed_node_contact(wv: ti.template(), par: ti.template(), cells: ti.template(), b, i, n,
                        closed: ti.template(), track: ti.template() = False):
    """(force, half pair energy, pair count, Σ j, closest interacting neighbour's
    distance) of node i from its hash neighbours; the distance only with
    `track` (else 1e300: the paper's path computes nothing more)."""
    m = table_size(n)
    base_list = m + 1
    base_cell = m + 1 + n
    ci = ti.Vector([cells[b, base_cell + 3 * i], cells[b, base_cell + 3 * i + 1], cells[b, base_cell + 3 * i + 2]])
    f = ti.Vector([0.0, 0.0, 0.0])
    en = 0.0
    count = 0
    jsum = 0
    dmin = 1e300
    for dx, dy, dz in ti.ndrange((-1, 2), (-1, 2), (-1, 2)):
        c = ci + ti.Vector([dx, dy, dz])
        k = bucket_of(c, m)
        for q in range(cells[b, k], cells[b, k + 1]):
            j = cells[b, base_list + q]
            same = (cells[b, base_cell + 3 * j] == c[0] and cells[b, base_cell + 3 * j + 1] == c[1]
                    and cells[b, base_cell + 3 * j + 2] == c[2])
            if same:
                df, de, hit = pair_term(wv, par, b, i, j, n, closed)
                f += df
                en += 0.5 * de
                count += hit
                jsum += hit * j
                if ti.static(track):
                    if hit > 0:
                        dmin = ti.min(dmin, (wv[b, i, layout.V_XS] - wv[b, j, layout.V_XS]).norm())
    return f, en, count, jsum, dmin


@ti.func
def brute_node_contact(wv: ti.template(), par: ti.template(), b, i, n, closed: ti.template()):
    """The same sum over all j (O(N) per node): the reference for the hash."""
    f = ti.Vector([0.0, 0.0, 0.0])
    en = 0.0
    count = 0
    jsum = 0
    for j in range(n):
        df, de, hit = pair_term(wv, par, b, i, j, n, closed)
        f += df
        en += 0.5 * de
        count += hit
        jsum += hit * j
    return f, en, count, jsum


@ti.func
def contact_forces(wv: ti.template(), ws: ti.template(), par: ti.template(), cells: ti.template(), b0, b1, n,
                   closed: ti.template(), track: ti.template() = False):
    """Contact force on every node from the stage positions (slot V_FC). With
    `track`, par[b, P_UMIN] = the closest interacting pair's distance / 2a
    (inf when no pair is within the cutoff): the implicit step's contact limit."""
    build_hash(wv, par, cells, b0, b1, n)
    for b, i in ti.ndrange((b0, b1), n):
        f, en, _c, _s, dmin = hashed_node_contact(wv, par, cells, b, i, n, closed, track)
        if ti.static(track):
            ws[b, i, layout.S_UMIN] = dmin
        wv[b, i, layout.V_FC] = f
        ws[b, i, layout.S_DEN] = en
    if ti.static(track):
        for b in range(b0, b1):
            dmin = 1e300
            for i in range(n):
                dmin = ti.min(dmin, ws[b, i, layout.S_UMIN])
            par[b, layout.P_UMIN] = dmin / (2.0 * par[b, layout.P_CRAD])


VEC2 = ti.types.ndarray(dtype=ti.math.vec3, ndim=2)
VEC3 = ti.types.ndarray(dtype=ti.math.vec3, ndim=3)
SCA2 = ti.types.ndarray(dtype=ti.f64, ndim=2)
INT2 = ti.types.ndarray(dtype=ti.i32, ndim=2)


@ti.kernel
def contact_probe(x: VEC2, wv: VEC3, par: SCA2, cells: INT2, force: VEC2, energy: SCA2, count: INT2,
                  jsum: INT2, use_hash: ti.i32, closed: ti.template()):
    """Contact forces, energies and the pairs found (count, Σ j per node) at
    positions x, by the hash or by brute force (tests and benchmarks)."""
    B = x.shape[0]
    n = x.shape[1]
    for b, i in ti.ndrange(B, n):
        wv[b, i, layout.V_XS] = x[b, i]
    if use_hash:
        build_hash(wv, par, cells, 0, B, n)
    for b, i in ti.ndrange(B, n):
        f = ti.Vector([0.0, 0.0, 0.0])
        en = 0.0
        c = 0
        s = 0
        if use_hash:
            f, en, c, s, _d = hashed_node_contact(wv, par, cells, b, i, n, closed)
        else:
            f, en, c, s = brute_node_contact(wv, par, b, i, n, closed)
        force[b, i] = f
        energy[b, i] = en
        count[b, i] = c
        jsum[b, i] = s


@ti.kernel
def min_distance_rows(x: VEC2, excl: ti.i32, rows: SCA2, closed: ti.template()):
    """rows[b, i] = min over j more than `excl` nodes away of |x_i − x_j|."""
    B = x.shape[0]
    n = x.shape[1]
    for b, i in ti.ndrange(B, n):
        best = 1e300
        for j in range(n):
            if arc_separation(i, j, n, closed) > excl:
                best = ti.min(best, (x[b, i] - x[b, j]).norm())
        rows[b, i] = best


def probe(x, radius: float, strength: float = 1.0, cutoff: float = 1.5, exclusion_nodes: int = 3, h: float = 1.0,
          gamma: float = 1.0, closed: bool = True, use_hash: bool = True, debye_length: float = 0.0,
          dh_strength: float = 0.0, dh_cutoff: float = 10.0):
    """Contact forces of one rod at NumPy positions x (N, 3), by the hash or
    by brute force: returns dict(force (N,3), energy (N,), count (N,), jsum (N,)).
    With `debye_length` > 0 and `dh_strength` q > 0 the Debye–Hückel law is added
    (cutoff `dh_cutoff` Debye lengths), as `[contact]` sets it."""
    init_taichi()
    x = np.ascontiguousarray(x, dtype=np.float64)
    n = len(x)
    par = np.zeros((1, layout.NP))
    par[0, layout.P_H] = h
    par[0, layout.P_CRAD] = radius
    par[0, layout.P_CSTR] = strength / (gamma * radius ** 3)
    par[0, layout.P_CEXCL] = exclusion_nodes
    par[0, layout.P_CCUT] = par[0, layout.P_R10C] = cutoff * 2.0 * radius
    if debye_length > 0.0 and dh_strength > 0.0:
        par[0, layout.P_DHQ] = dh_strength
        par[0, layout.P_DHL] = debye_length
        par[0, layout.P_DHC] = dh_cutoff * debye_length
        par[0, layout.P_CCUT] = max(par[0, layout.P_R10C], par[0, layout.P_DHC])
    wv = ti.Vector.ndarray(3, ti.f64, shape=(1, n, layout.NV))
    cells = np.zeros((1, cells_size(n)), dtype=np.int32)
    force = np.zeros((1, n, 3))
    energy = np.zeros((1, n))
    count = np.zeros((1, n), dtype=np.int32)
    jsum = np.zeros((1, n), dtype=np.int32)
    contact_probe(x[None], wv, par, cells, force, energy, count, jsum, int(use_hash), closed)
    return {"force": force[0], "energy": energy[0], "count": count[0], "jsum": jsum[0]}
