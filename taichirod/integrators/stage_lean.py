"""The lean evaluation of the right-hand side (the implicit integrator's).

The same right-hand side as `stage.evaluate_stage`, arranged for speed: inverse
lengths and 1/h computed once and multiplied, no integer modulo for the
ring's neighbours, the tension matrix factored once per evaluation
(`factor_lean`), the edge-gradient scatter fused into the node loop and the
twist rates into the vertex loop. The implicit integrator projects every
stage's velocity itself, so the velocity projection here is skipped. RK4
keeps `evaluate_stage`, bit-for-bit.

`serial` (compile time): the caller runs these loops nested in a serial loop
(the k-evaluation benchmark kernel, one rod at a time in the implicit
integrator). Then each (rod, node) loop is written as two nested loops: the
flattened `ndrange` form, needed for a parallel loop at a kernel's top
level, costs an integer division per node. Same arithmetic either way.
"""

import taichi as ti

from .. import contact
from .. import curvature
from .. import layout
from .. import thermal
from ..grid import inv_mass, wrap
from ..tridiagonal import factor_lean, inv_mass_held, mobility, row_t, solve_lean
from .arrays import INT2, SCA2, SCA3, VEC2, VEC3
from .stage import drag_and_load, end_force, load_stage, obstacle_force

@ti.func
def _edge_lean(wv: ti.template(), ws: ti.template(), b, j, n, closed: ti.template()):
    """Edge j: l_j, 1/l_j, t_j stored; returns (e_j, l_j, 1/l_j, t_j)."""
    e = wv[b, wrap(j + 1, n, closed), layout.V_XS] - wv[b, j, layout.V_XS]
    le = e.norm()
    il = 1.0 / le
    t = e * il
    ws[b, j, layout.S_L] = le
    ws[b, j, layout.S_IL] = il
    wv[b, j, layout.V_T] = t
    return e, le, il, t


@ti.func
def compute_edges_lean(wv: ti.template(), ws: ti.template(), par: ti.template(), b0, b1, n, closed: ti.template(),
                       feats: ti.template(), serial: ti.template() = False):
    """l_j, 1/l_j, t_j; 1/h per rod; the constraint matrix factored."""
    ne = n if ti.static(closed) else n - 1
    if ti.static(serial):
        for b in range(b0, b1):
            for j in range(ne):
                _edge_lean(wv, ws, b, j, n, closed)
    else:
        for b, j in ti.ndrange((b0, b1), ne):
            _edge_lean(wv, ws, b, j, n, closed)
    for b in range(b0, b1):
        par[b, layout.P_IH] = 1.0 / par[b, layout.P_H]
        factor_lean(wv, ws, par, b, n, closed, feats)


@ti.func
def twist_rates_lean(ws: ti.template(), par: ti.template(), b, j, n, closed: ti.template(), feats: ti.template()):
    """(ṁ_j, ω̇_j). Inertial: as `twist_rates`. Overdamped: torque balance
    ζ_r m = ω_s (C = 1) and ω̇ = m_s + κB·Ṫ − rω, a diffusion equation (the
    neighbour's m is formed here again, the same arithmetic). The geometric
    rate κB·Ṫ is not formed here (0): the implicit integrator adds it exactly."""
    ne = n if ti.static(closed) else n - 1
    ih = par[b, layout.P_IH]
    km = 0.0
    if ti.static(closed) or j < ne:
        dw = (ws[b, wrap(j + 1, n, closed), layout.S_WS] - ws[b, j, layout.S_WS]) * ih
        if ti.static(feats & layout.F_CURVED and feats & layout.F_OVERDAMPED):
            dw += ws[b, j, layout.S_TQ]          # (inertial: the implicit integrator adds it explicitly)
        if ti.static(feats & layout.F_OVERDAMPED):
            km = dw / par[b, layout.P_ZROT]
        else:
            km = dw - par[b, layout.P_ETA2] * ws[b, j, layout.S_MS]
    kw = 0.0
    if ti.static(closed) or (j > 0 and j < n - 1):
        jm = wrap(j - 1, n, closed)
        geo = 0.0
        m = 0.0
        mm = 0.0
        if ti.static(feats & layout.F_OVERDAMPED):
            m = km                                                          # j < ne here
            dwm = (ws[b, j, layout.S_WS] - ws[b, jm, layout.S_WS]) * ih
            if ti.static(feats & layout.F_CURVED):
                dwm += ws[b, jm, layout.S_TQ]
            mm = dwm / par[b, layout.P_ZROT]   # m_{j−1}
        else:
            m = ws[b, j, layout.S_MS]
            mm = ws[b, jm, layout.S_MS]
        kw = (m - mm) * ih + geo - par[b, layout.P_R] * ws[b, j, layout.S_WS]
    return km, kw


@ti.func
def _vertex_grads(wv: ti.template(), ws: ti.template(), par: ti.template(), b, i, n, closed: ti.template(),
                  feats: ti.template()):
    """Vertex i: the bending + twist-coupling gradients (∂E/∂e_{i−1}, ∂E/∂e_i)
    (0 at an open rod's end vertices)."""
    g0 = ti.Vector([0.0, 0.0, 0.0])
    g1 = ti.Vector([0.0, 0.0, 0.0])
    if ti.static(closed) or (i > 0 and i < n - 1):
        im = wrap(i - 1, n, closed)
        xi = wv[b, i, layout.V_XS]
        e0 = xi - wv[b, im, layout.V_XS]                  # the edge vectors again (`_edge_lean`'s e)
        e1 = wv[b, wrap(i + 1, n, closed), layout.V_XS] - xi
        g0, g1 = _vertex_grads_from(wv, ws, par, b, i, e0, e1, ws[b, im, layout.S_L], ws[b, i, layout.S_L],
                                    ws[b, im, layout.S_IL], ws[b, i, layout.S_IL], feats)
    return g0, g1


@ti.func
def _vertex_grads_from(wv: ti.template(), ws: ti.template(), par: ti.template(), b, i, e0, e1, l0, l1, il0, il1,
                       feats: ti.template()):
    """`_vertex_grads` of an inner vertex from its edges (e, l, 1/l).
    F_CURVED: κb − c̄ in the bending part (`elastic.vertex_gradients`)."""
    ih = par[b, layout.P_IH]
    iden = 1.0 / (l0 * l1 + e0.dot(e1))
    kb = 2.0 * iden * e0.cross(e1)
    ke = kb
    if ti.static(feats & layout.F_CURVED):
        ke = kb - wv[b, i, layout.V_CB]
    k2 = kb.dot(ke)
    sc = par[b, layout.P_GINV] * ih * iden
    g0 = sc * (2.0 * e1.cross(ke) - k2 * ((l1 * il0) * e0 + e1))
    g1 = sc * (2.0 * ke.cross(e0) - k2 * ((l0 * il1) * e1 + e0))
    half = 0.5 * (ws[b, i, layout.S_WS] - par[b, layout.P_OMEGA0])
    g0 += (half * il0) * kb
    g1 += (half * il1) * kb
    return g0, g1


@ti.func
def _vertex_lean(wv: ti.template(), ws: ti.template(), par: ti.template(), b, i, n, closed: ti.template(),
                 feats: ti.template()):
    """Vertex i: G0, G1 (`_vertex_grads`) and the twist rates, stored."""
    g0, g1 = _vertex_grads(wv, ws, par, b, i, n, closed, feats)
    wv[b, i, layout.V_G0] = g0
    wv[b, i, layout.V_G1] = g1
    km, kw = twist_rates_lean(ws, par, b, i, n, closed, feats)
    ws[b, i, layout.S_KM] = km
    ws[b, i, layout.S_KW] = kw


@ti.func
def _node_force_from(wv: ti.template(), ws: ti.template(), par: ti.template(), b, i, n, g1i, g0ip, g1im, g0i,
                     closed: ti.template(), feats: ti.template()):
    """Node i: the non-tension force q_i from the gradients G1_i, G0_{i+1} (edge i)
    and G1_{i−1}, G0_i (edge i−1), drag and loads; stored in V_Q and returned."""
    ne = n if ti.static(closed) else n - 1
    f = ti.Vector([0.0, 0.0, 0.0])
    if ti.static(closed) or i < ne:          # edge i: G1 of vertex i, G0 of vertex i+1
        f += g1i + g0ip
    if ti.static(closed) or i > 0:           # edge i−1
        f -= g1im + g0i
    mu = 1.0 / inv_mass(par[b, layout.P_IH], i, n, closed)
    if ti.static(feats & layout.F_OVERDAMPED):
        if ti.static(feats & layout.F_BODY):
            f += mu * ti.Vector([par[b, layout.P_FX], par[b, layout.P_FY], par[b, layout.P_FZ]])
    else:
        f += drag_and_load(wv, par, b, i, n, mu, wv[b, i, layout.V_VS], closed, feats)
    if ti.static(feats & layout.F_ENDS):          # applied end forces (free ends; [ends])
        f += end_force(wv, ws, par, b, i, n)
    if ti.static(feats & layout.F_OBSTACLES):     # a bead's sphere, a surface
        f += obstacle_force(wv, par, b, i, n)
    wv[b, i, layout.V_Q] = f
    return f


@ti.func
def _node_force_lean(wv: ti.template(), ws: ti.template(), par: ti.template(), b, i, n, closed: ti.template(),
                     feats: ti.template()):
    """Node i: q_i from the stored G0, G1 of vertices i−1, i, i+1."""
    _node_force_from(wv, ws, par, b, i, n, wv[b, i, layout.V_G1], wv[b, wrap(i + 1, n, closed), layout.V_G0],
                     wv[b, wrap(i - 1, n, closed), layout.V_G1], wv[b, i, layout.V_G0], closed, feats)


@ti.func
def _edge_back(wv: ti.template(), ws: ti.template(), b, j, n, closed: ti.template()):
    """Edge j as `_edge_lean` stored it (e: the same difference again)."""
    return (wv[b, wrap(j + 1, n, closed), layout.V_XS] - wv[b, j, layout.V_XS], ws[b, j, layout.S_L], ws[b, j, layout.S_IL],
            wv[b, j, layout.V_T])


@ti.func
def _forward(ws: ti.template(), b, j, y):
    """`solve_lean`'s forward sweep at row j (the factors of row j stored)."""
    yj = (ws[b, j, layout.S_RHS] - ws[b, j, layout.S_TA] * y) * ws[b, j, layout.S_TIM]
    ws[b, j, layout.S_SOL] = yj
    return yj


@ti.func
def _elastic_rod_serial(wv: ti.template(), ws: ti.template(), par: ti.template(), b, n, closed: ti.template(),
                        feats: ti.template()):
    """Rod b, one serial sweep: edge i (`_edge_lean`: l, 1/l, t stored), vertex
    i's gradients and twist rates, row i−1 of the tension matrix factored
    (`factor_lean`'s loop), node i−1's force and, without contact (which adds
    to q later), edge i−2's tension right-hand side and its forward
    substitution (`solve_lean`'s). The edges i−1, i, the gradients of
    vertices i−2..i, the forces of nodes i−2, i−1 and the recurrences are
    carried in registers (V_G0, V_G1 not stored). A closed rod forms edges
    n−2, n−1, 0, 1, vertex n−1 (node 0 needs its G1) and matrix rows n−1 and
    0 first; the rows and right-hand sides that wrap round come after the
    loop. P_IH must be set.

    One function of ~120 lines on purpose: the sweep's state (the edges,
    gradients, forces and the factorisation's recurrences above) lives in
    registers carried from one iteration to the next; split into functions
    it would go through the work arrays, which is what this sweep avoids."""
    ne = n if ti.static(closed) else n - 1
    zero = ti.Vector([0.0, 0.0, 0.0])
    pp1 = zero                   # G1 of vertex i−2
    p0 = zero                    # G0, G1 of vertex i−1
    p1 = zero
    first0 = zero                # G0 of vertex 0
    qp = zero                    # q of node i−2
    q0 = zero                    # q of node 0
    em = zero                    # edge i−1: e, l, 1/l, t
    lm = 0.0
    ilm = 0.0
    tm = zero
    cp = 0.0                     # factorisation: cp_{j−1}, a_j, z_{j−1}
    a = 0.0
    z = 0.0
    y = 0.0                      # forward substitution
    a0 = 0.0
    d0 = 0.0
    gam = 0.0
    d_last = 0.0
    c_last = 0.0
    if ti.static(closed):
        ea, la, ila, _ta = _edge_lean(wv, ws, b, n - 2, n, closed)
        eb, lb, ilb, tb = _edge_lean(wv, ws, b, n - 1, n, closed)
        _e0, _l0, _il0, t0 = _edge_lean(wv, ws, b, 0, n, closed)
        _e1, _l1, _il1, t1 = _edge_lean(wv, ws, b, 1, n, closed)
        _g0, gl1 = _vertex_grads_from(wv, ws, par, b, n - 1, ea, eb, la, lb, ila, ilb, feats)
        pp1 = gl1
        em, lm, ilm, tm = eb, lb, ilb, tb
        d_last, c_last = row_t(wv, par, b, ne - 1, tb, t0, n, closed, feats)      # a_0 = c_{n−1}
        a0 = c_last
        d0, _c0 = row_t(wv, par, b, 0, t0, t1, n, closed, feats)
        gam = -d0
        a = a0
    for i in range(n):
        e1 = zero
        l1 = 0.0
        il1 = 0.0
        t1 = zero
        if ti.static(closed):
            if i >= 2 and i < n - 2:
                e1, l1, il1, t1 = _edge_lean(wv, ws, b, i, n, closed)
            else:
                e1, l1, il1, t1 = _edge_back(wv, ws, b, i, n, closed)
        else:
            if i < n - 1:
                e1, l1, il1, t1 = _edge_lean(wv, ws, b, i, n, closed)
        km, kw = twist_rates_lean(ws, par, b, i, n, closed, feats)
        ws[b, i, layout.S_KM] = km
        ws[b, i, layout.S_KW] = kw
        g0 = zero
        g1 = zero
        if ti.static(closed) or (i > 0 and i < n - 1):
            g0, g1 = _vertex_grads_from(wv, ws, par, b, i, em, e1, lm, l1, ilm, il1, feats)
        if i == 0:
            first0 = g0
        else:
            j = i - 1            # row j of the tension matrix (closed: not the last)
            d, c = row_t(wv, par, b, j, tm, t1, n, closed, feats)
            aj = a
            u = 0.0
            if ti.static(closed):
                if j == 0:
                    d = d0 - gam
                    aj = 0.0
                    u = gam
            im = 1.0 / (d - aj * cp)
            ws[b, j, layout.S_TA] = aj
            ws[b, j, layout.S_TIM] = im
            cp = c * im
            ws[b, j, layout.S_CP] = cp
            if ti.static(closed):
                z = (u - aj * z) * im
                ws[b, j, layout.S_Z] = z
            a = c
            q = _node_force_from(wv, ws, par, b, i - 1, n, p1, g0, pp1, p0, closed, feats)
            if i == 1:
                q0 = q
            elif ti.static(not (feats & (layout.F_CONTACT | layout.F_THERMAL))):    # (contact adds to q first)
                _tension_rhs_from(wv, ws, par, b, i - 2, n, qp, q, closed, feats)
                y = _forward(ws, b, i - 2, y)
            qp = q
            pp1 = p1
        p0 = g0
        p1 = g1
        em = e1
        lm = l1
        ilm = il1
        tm = t1
    q = _node_force_from(wv, ws, par, b, n - 1, n, p1, first0, pp1, p0, closed, feats)
    if ti.static(closed):        # the last row, then z's back substitution (`factor_lean`)
        d = d_last - a0 * c_last / gam
        im = 1.0 / (d - a * cp)
        ws[b, ne - 1, layout.S_TA] = a
        ws[b, ne - 1, layout.S_TIM] = im
        ws[b, ne - 1, layout.S_CP] = 0.0
        z = (c_last - a * z) * im
        ws[b, ne - 1, layout.S_Z] = z
        for k in range(1, ne):
            jj = ne - 1 - k
            z = ws[b, jj, layout.S_Z] - ws[b, jj, layout.S_CP] * z
            ws[b, jj, layout.S_Z] = z
        par[b, layout.P_TA0G] = a0 / gam
        par[b, layout.P_TDEN] = 1.0 + ws[b, 0, layout.S_Z] + a0 / gam * ws[b, ne - 1, layout.S_Z]
    if ti.static(not (feats & (layout.F_CONTACT | layout.F_THERMAL))):
        _tension_rhs_from(wv, ws, par, b, n - 2, n, qp, q, closed, feats)
        y = _forward(ws, b, n - 2, y)
        if ti.static(closed):
            _tension_rhs_from(wv, ws, par, b, n - 1, n, q, q0, closed, feats)
            y = _forward(ws, b, n - 1, y)


@ti.func
def elastic_forces_lean(wv: ti.template(), ws: ti.template(), par: ti.template(), b0, b1, n, closed: ti.template(),
                        feats: ti.template(), serial: ti.template() = False):
    """`elastic_forces` with the inverse lengths and the fused scatter; no drag
    in the overdamped model (it is the mobility there). The geometric twist
    rate is not formed (S_GEO is not written): the implicit integrator adds the
    geometric twist of each stage exactly instead. The twist rates S_KM, S_KW
    (`twist_rates_lean`) are formed in the vertex loop. `serial`: one sweep per
    rod (`_elastic_rod_serial`, which also forms the edges; V_G0, V_G1 are
    not stored)."""
    if ti.static(serial):
        for b in range(b0, b1):
            _elastic_rod_serial(wv, ws, par, b, n, closed, feats)
    else:
        for b, i in ti.ndrange((b0, b1), n):
            _vertex_lean(wv, ws, par, b, i, n, closed, feats)
        for b, i in ti.ndrange((b0, b1), n):
            _node_force_lean(wv, ws, par, b, i, n, closed, feats)


@ti.func
def _tension_rhs_lean(wv: ti.template(), ws: ti.template(), par: ti.template(), b, j, n, closed: ti.template(),
                      feats: ti.template()):
    """`_tension_rhs_from` with q loaded here."""
    _tension_rhs_from(wv, ws, par, b, j, n, wv[b, j, layout.V_Q], wv[b, wrap(j + 1, n, closed), layout.V_Q], closed, feats)


@ti.func
def _tension_rhs_from(wv: ti.template(), ws: ti.template(), par: ti.template(), b, j, n, qj, qjp,
                      closed: ti.template(), feats: ti.template()):
    """Edge j's right-hand side of the tension system (S_RHS), from q_j, q_{j+1}."""
    r = par[b, layout.P_R]
    jp = wrap(j + 1, n, closed)
    t = wv[b, j, layout.V_T]
    dq = (mobility(wv, par, b, jp, n, qjp, closed, feats)
          - mobility(wv, par, b, j, n, qj, closed, feats))
    if ti.static(feats & layout.F_OVERDAMPED):
        ws[b, j, layout.S_RHS] = r * par[b, layout.P_H] - t.dot(dq)
    else:
        de = wv[b, jp, layout.V_VS] - wv[b, j, layout.V_VS]
        dperp = de - de.dot(t) * t
        g = r * r * par[b, layout.P_H] - dperp.dot(dperp) * ws[b, j, layout.S_IL]
        ws[b, j, layout.S_RHS] = g - t.dot(dq)


@ti.func
def _node_accel_lean(wv: ti.template(), ws: ti.template(), par: ti.template(), b, i, n, closed: ti.template(),
                     feats: ti.template()):
    """Node i's total force and rate (the parallel path's; as it always was)."""
    ne = n if ti.static(closed) else n - 1
    ws[b, i, layout.S_TEN] = ws[b, i, layout.S_SOL]
    f = wv[b, i, layout.V_Q]
    if ti.static(closed) or i < ne:
        f += ws[b, i, layout.S_SOL] * wv[b, i, layout.V_T]
    if ti.static(closed) or i > 0:
        im = wrap(i - 1, n, closed)
        f -= ws[b, im, layout.S_SOL] * wv[b, im, layout.V_T]
    if ti.static(feats & layout.F_ENDS):
        wv[b, i, layout.V_F] = f                  # at a held node: minus the support's reaction
    if ti.static(feats & layout.F_OVERDAMPED):
        wv[b, i, layout.V_KX] = mobility(wv, par, b, i, n, f, closed, feats)
    else:
        wv[b, i, layout.V_KV] = f * inv_mass_held(par, b, i, n, closed, feats)
        wv[b, i, layout.V_KX] = wv[b, i, layout.V_VS]


@ti.func
def _node_accel_from(wv: ti.template(), ws: ti.template(), par: ti.template(), b, i, n, sol, t, solm, tm,
                     closed: ti.template(), feats: ti.template()):
    """Node i's total force and rate from the tensions and tangents of edges i
    (sol, t) and i−1 (solm, tm); S_TEN_i = sol."""
    ne = n if ti.static(closed) else n - 1
    f = wv[b, i, layout.V_Q]
    if ti.static(closed) or i < ne:
        f += sol * t
    if ti.static(closed) or i > 0:
        f -= solm * tm
    # every load before the first store (a store makes the next access reload the arrays' pointers)
    if ti.static(feats & layout.F_OVERDAMPED):
        kx = mobility(wv, par, b, i, n, f, closed, feats)
        ws[b, i, layout.S_TEN] = sol
        if ti.static(feats & layout.F_ENDS):
            wv[b, i, layout.V_F] = f              # at a held node: minus the support's reaction
        wv[b, i, layout.V_KX] = kx
    else:
        kv = f * inv_mass_held(par, b, i, n, closed, feats)
        vs = wv[b, i, layout.V_VS]
        ws[b, i, layout.S_TEN] = sol
        if ti.static(feats & layout.F_ENDS):
            wv[b, i, layout.V_F] = f
        wv[b, i, layout.V_KV] = kv
        wv[b, i, layout.V_KX] = vs


@ti.func
def tension_and_acceleration_lean(wv: ti.template(), ws: ti.template(), par: ti.template(), b0, b1, n,
                                  closed: ti.template(), feats: ti.template(), serial: ti.template() = False):
    """`tension_and_acceleration` with the factored matrix. Overdamped: the
    tension makes the velocity ẋ = M(q + tension forces) meet the constraint
    t_j·(ẋ_{j+1} − ẋ_j) = r h, and V_KX holds ẋ (V_KV is unused)."""
    ne = n if ti.static(closed) else n - 1
    if ti.static(serial and not (feats & (layout.F_CONTACT | layout.F_THERMAL))):
        pass                                # S_RHS formed in `_elastic_rod_serial`
    elif ti.static(serial):
        for b in range(b0, b1):
            for j in range(ne):
                _tension_rhs_lean(wv, ws, par, b, j, n, closed, feats)
    else:
        for b, j in ti.ndrange((b0, b1), ne):
            _tension_rhs_lean(wv, ws, par, b, j, n, closed, feats)
    if ti.static(serial):
        for b in range(b0, b1):
            # factored (and, without contact, forward-substituted) in `_elastic_rod_serial`; the
            # solve's closed-rod correction applied here, tension and tangent of edge i−1 carried
            fac = solve_lean(ws, par, b, n, closed, False, ti.static(bool(feats & (layout.F_CONTACT | layout.F_THERMAL))))
            solm = 0.0
            tm = ti.Vector([0.0, 0.0, 0.0])
            if ti.static(closed):
                solm = ws[b, n - 1, layout.S_SOL] - fac * ws[b, n - 1, layout.S_Z]
                tm = wv[b, n - 1, layout.V_T]
            for i in range(n):
                sol = ws[b, i, layout.S_SOL]
                if ti.static(closed):
                    sol = sol - fac * ws[b, i, layout.S_Z]
                    ws[b, i, layout.S_SOL] = sol
                t = wv[b, i, layout.V_T]
                _node_accel_from(wv, ws, par, b, i, n, sol, t, solm, tm, closed, feats)
                solm = sol
                tm = t
    else:
        for b in range(b0, b1):
            solve_lean(ws, par, b, n, closed)
        for b, i in ti.ndrange((b0, b1), n):
            _node_accel_lean(wv, ws, par, b, i, n, closed, feats)


@ti.func
def evaluate_stage_lean(wv: ti.template(), ws: ti.template(), par: ti.template(), cells: ti.template(), b0, b1, n,
                        closed: ti.template(), feats: ti.template(), serial: ti.template() = False):
    """The stage derivatives like `evaluate_stage` at h = P_H, for a stage
    velocity that is already on the constraint (it is not projected again),
    without the geometric twist rate (see `elastic_forces_lean`).
    Overdamped: V_KX = ẋ from the forces at V_XS, S_WS (V_VS is unused).
    `serial`: the caller's loop around this is serial (see above). Contact and
    thermal forces are added to q after the elastic sweep, so the tension's
    right-hand side is formed after them."""
    if ti.static(serial):             # the edges and the factorisation in the elastic sweep
        for b in range(b0, b1):
            par[b, layout.P_IH] = 1.0 / par[b, layout.P_H]
            if ti.static(feats & layout.F_CURVED):       # the frames need the tangents first
                for j in range(n if ti.static(closed) else n - 1):
                    _edge_lean(wv, ws, b, j, n, closed)
                curvature.rest_terms(wv, ws, par, b, n, par[b, layout.P_H], closed)
        elastic_forces_lean(wv, ws, par, b0, b1, n, closed, feats, serial)
    else:
        compute_edges_lean(wv, ws, par, b0, b1, n, closed, feats)
        if ti.static(feats & layout.F_CURVED):
            for b in range(b0, b1):
                curvature.rest_terms(wv, ws, par, b, n, par[b, layout.P_H], closed)
        elastic_forces_lean(wv, ws, par, b0, b1, n, closed, feats)
    if ti.static(feats & layout.F_THERMAL):          # the step's random forces and the Fixman force
        thermal.thermal_forces(wv, ws, par, b0, b1, n, closed, feats)
    if ti.static(feats & layout.F_CONTACT):
        contact.contact_forces(wv, ws, par, cells, b0, b1, n, closed, True)
        for b, i in ti.ndrange((b0, b1), n):
            wv[b, i, layout.V_Q] += wv[b, i, layout.V_FC]
    tension_and_acceleration_lean(wv, ws, par, b0, b1, n, closed, feats, serial)


@ti.kernel
def evaluate_overdamped(x: VEC2, v: VEC2, omega: SCA2, spin: SCA2, wv: VEC3, ws: SCA3, par: SCA2, cells: INT2,
                        closed: ti.template(), feats: ti.template()):
    """Forces, tension and the velocity ẋ (into v) of the overdamped model at the
    current state (no step)."""
    ti.loop_config(serialize=True)
    for _ in range(1):
        n = x.shape[1]
        load_stage(x, v, omega, spin, wv, ws, 0, x.shape[0], n, 0.0, 1, True)
        evaluate_stage_lean(wv, ws, par, cells, 0, x.shape[0], n, closed, feats, True)
        for b, i in ti.ndrange(x.shape[0], n):
            v[b, i] = wv[b, i, layout.V_KX]
