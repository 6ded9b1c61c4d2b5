"""Self-contact (paper section 5): repulsive r⁻¹⁰ force between discretization
points that are not near neighbours along the rod.

Pair potential U(r) = ε h² (2a/r)^{10} / 10 (ε = strength, a = filament
radius, so the "charge" is a line density: h per node), force
−U'(r) r̂ = ε h² (2a)^{10} r^{-11} r̂. Pairs closer than `exclusion` nodes
along the rod are skipped. This module holds the brute-force O(N²) sum.
"""

import taichi as ti

from . import layout as L


@ti.func
def pair_force(r, a2, eps_h2):
    """(force on the first point, pair energy) for separation vector r."""
    d2 = r.dot(r)
    s2 = a2 / d2
    s10 = s2 * s2 * s2 * s2 * s2
    energy = eps_h2 * s10 / 10.0
    return (eps_h2 * s10 / d2) * r, energy


@ti.func
def arc_separation(i, j, n, closed: ti.template()):
    d = ti.abs(i - j)
    if ti.static(closed):
        d = ti.min(d, n - d)
    return d


@ti.func
def contact_forces(wv: ti.template(), ws: ti.template(), par: ti.template(), cells: ti.template(), B, n, closed: ti.template()):
    for b, i in ti.ndrange(B, n):
        a = par[b, L.P_CRAD]
        h = par[b, L.P_H]
        a2 = 4.0 * a * a
        eps_h2 = par[b, L.P_CSTR] * h * h
        excl = ti.cast(par[b, L.P_CEXCL], ti.i32)
        xi = wv[b, i, L.V_XS]
        f = ti.Vector([0.0, 0.0, 0.0])
        en = 0.0
        for j in range(n):
            if arc_separation(i, j, n, closed) > excl:
                df, de = pair_force(xi - wv[b, j, L.V_XS], a2, eps_h2)
                f += df
                en += 0.5 * de
        wv[b, i, L.V_FC] = f
        ws[b, i, L.S_DEN] = en
