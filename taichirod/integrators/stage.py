"""The right-hand side of the viscous Kirchhoff rod at one stage (paper
sections 3–5), shared by every integrator.

`evaluate_stage` does, in order:
  1. edges: e_j, l_j, t_j;
  2. tangential-velocity projection (paper eq. 19): the stage velocity is
     corrected so that t_j·(v_{j+1} − v_j) = r h exactly (one tridiagonal solve);
  3. elastic forces: bending + twist coupling at vertices (`elastic`), their
     scatter to nodes, drag −η1 μ v, contact (when on);
  4. tension (paper eqs. 17–18): t_j·(a_{j+1} − a_j) = (r² + ṙ)h − |ė⊥|²/l
     (one tridiagonal solve, cyclic for closed rods);
  5. twist (paper eq. 13 as a first-order system, numerics §2):
     ṁ_j = (ω_{j+1} − ω_j)/h − η2 m_j,
     ω̇_i = (m_i − m_{i−1})/h + κB·Ṫ (eq. 12) − r ω_i  (ω = ω0 at free ends).
Inputs are the stage state in V_XS, V_VS, S_WS, S_MS; outputs the stage
derivatives V_KX, V_KV, S_KW, S_KM (and tension, κb, geometric rate).

Every function works on rods b0..b1−1 with loops over (rod, node): called
at the top level of a kernel they run in parallel, nested in a loop they run
serially (see `rk4`).
"""

import taichi as ti

from .. import contact
from .. import curvature
from .. import layout
from ..elastic import curvature_binormal, geometric_twist_rate, vertex_gradients
from ..grid import node_mass
from ..tridiagonal import constraint_force, factor_lean, free_factor, node_tangent, solve_lean, solve_rod
from .arrays import INT2, SCA2, SCA3, VEC2, VEC3

TINY_STEP = 1e-300     # a step of length 0 divides by this instead (its clamp spin is then 0)


@ti.func
def stage_h(par: ti.template(), b, cdt):
    """Edge length at the stage time: h(t + c dt) = h(t) e^{r c dt}."""
    return par[b, layout.P_H] * ti.exp(par[b, layout.P_R] * cdt)


@ti.func
def compute_edges(wv: ti.template(), ws: ti.template(), b0, b1, n, closed: ti.template()):
    ne = n if ti.static(closed) else n - 1
    for b, j in ti.ndrange((b0, b1), ne):
        e = wv[b, (j + 1) % n, layout.V_XS] - wv[b, j, layout.V_XS]
        le = e.norm()
        ws[b, j, layout.S_L] = le
        wv[b, j, layout.V_T] = e / le


@ti.func
def solve_all(wv: ti.template(), ws: ti.template(), par: ti.template(), b0, b1, n, cdt, closed: ti.template()):
    for b in range(b0, b1):
        solve_rod(wv, ws, b, n, stage_h(par, b, cdt), closed)


@ti.func
def end_force(wv: ti.template(), ws: ti.template(), par: ti.template(), b, i, n):
    """The applied force on an end node of an open rod (P_EF0 at node 0, P_EF1
    at node n−1; [ends]), zero on the other nodes; a bead end's aligning force
    (`bead_alignment`) on its edge's two nodes."""
    f = ti.Vector([0.0, 0.0, 0.0])
    if i == 0:
        f = ti.Vector([par[b, layout.P_EF0], par[b, layout.P_EF0 + 1], par[b, layout.P_EF0 + 2]])
    if i == n - 1:
        f = ti.Vector([par[b, layout.P_EF1], par[b, layout.P_EF1 + 1], par[b, layout.P_EF1 + 2]])
    if i <= 1 and par[b, layout.P_KAL0] > 0.0:
        g = bead_alignment(wv, ws, par, b, 0, 0)
        f += g if i == 1 else -g
    if i >= n - 2 and par[b, layout.P_KAL1] > 0.0:
        g = bead_alignment(wv, ws, par, b, n - 2, 1)
        f += g if i == n - 1 else -g
    return f


GAP_CUTOFF = 1.5        # the obstacles' gap law acts for gaps below 1.5 a
GAP_FLOOR = 0.2         # … and is evaluated at a gap of at least 0.2 a (a node through an obstacle: the step
#                         controller's energy check rejects the attempt)


@ti.func
def gap_law(d, a, k):
    """(−dU/dd, U) of the obstacles' r⁻¹⁰ gap law at gap d: U = k[φ(u) − φ(u_c) − (u − u_c)φ'(u_c)],
    φ = u⁻¹⁰/10, u = d/a, force-shifted at u_c = GAP_CUTOFF (0 beyond)."""
    fm = 0.0
    en = 0.0
    u = ti.max(d / a, GAP_FLOOR)
    if u < GAP_CUTOFF:
        uc = GAP_CUTOFF
        fm = k / a * (1.0 / u ** 11 - 1.0 / uc ** 11)
        en = k * (1.0 / (10.0 * u ** 10) - 1.0 / (10.0 * uc ** 10) + (u - uc) / uc ** 11)
    return fm, en


@ti.func
def _bead_frame(wv: ti.template(), par: ti.template(), b, n):
    """(the bead sphere's centre, the surface's point, its unit normal): the centre is the end node
    + R·â; the surface passes through the start clamp point (its first edge's midpoint) normal to
    that edge."""
    ax = ti.Vector([par[b, layout.P_AX1], par[b, layout.P_AX1 + 1], par[b, layout.P_AX1 + 2]])
    c = wv[b, n - 1, layout.V_XS] + par[b, layout.P_BEADR] * ax
    p = 0.5 * (wv[b, 0, layout.V_XS] + wv[b, 1, layout.V_XS])
    nrm = (wv[b, 1, layout.V_XS] - wv[b, 0, layout.V_XS]).normalized()
    return c, p, nrm


@ti.func
def _obstacle_skip(par: ti.template(), b):
    """Nodes within 2a of arclength from an obstacle's own end are not repelled by it."""
    return ti.cast(ti.ceil(2.0 * par[b, layout.P_WALLA] / par[b, layout.P_H]), ti.i32) + 1


@ti.func
def _node_obstacles(wv: ti.template(), par: ti.template(), b, j, n, c, p, nrm):
    """(force, energy) on node j from the bead sphere and the surface."""
    a = par[b, layout.P_WALLA]
    k = par[b, layout.P_WALLK]
    skip = _obstacle_skip(par, b)
    f = ti.Vector([0.0, 0.0, 0.0])
    en = 0.0
    x = wv[b, j, layout.V_XS]
    if par[b, layout.P_BEADR] > 0.0 and j < n - 1 - skip:
        r = x - c
        dist = r.norm()
        fm, e1 = gap_law(dist - par[b, layout.P_BEADR], a, k)
        f += (fm / ti.max(dist, 1e-300)) * r
        en += e1
    if par[b, layout.P_SURF] > 0.0 and j > skip:
        fm, e1 = gap_law((x - p).dot(nrm), a, k)
        f += fm * nrm
        en += e1
    return f, en


@ti.func
def obstacle_force(wv: ti.template(), par: ti.template(), b, i, n):
    """[ends] The tweezers' obstacles on node i: the bead sphere and the surface repel the rod's
    nodes (`_node_obstacles`); the end node carries the sphere's reaction (minus the sum of its
    forces on the nodes, the sphere moving with it) and the surface's push on the sphere."""
    c, p, nrm = _bead_frame(wv, par, b, n)
    f, _e = _node_obstacles(wv, par, b, i, n, c, p, nrm)
    if i == n - 1 and par[b, layout.P_BEADR] > 0.0:
        a = par[b, layout.P_WALLA]
        k = par[b, layout.P_WALLK]
        skip = _obstacle_skip(par, b)
        for j in range(n - 1 - skip):
            r = wv[b, j, layout.V_XS] - c
            dist = r.norm()
            fm, _e1 = gap_law(dist - par[b, layout.P_BEADR], a, k)
            f -= (fm / ti.max(dist, 1e-300)) * r
        if par[b, layout.P_SURF] > 0.0:
            fm, _e2 = gap_law((c - p).dot(nrm) - par[b, layout.P_BEADR], a, k)
            f += fm * nrm
    return f


@ti.func
def obstacle_energy(wv: ti.template(), par: ti.template(), b, n):
    """[ends] The obstacles' energy at the stage positions (for the energy check; compiled with
    layout.F_OBSTACLES, 0 on a rod of the batch without them)."""
    en = 0.0
    c, p, nrm = _bead_frame(wv, par, b, n)
    for j in range(n):
        _f, e1 = _node_obstacles(wv, par, b, j, n, c, p, nrm)
        en += e1
    if par[b, layout.P_BEADR] > 0.0 and par[b, layout.P_SURF] > 0.0:
        _fm, e2 = gap_law((c - p).dot(nrm) - par[b, layout.P_BEADR], par[b, layout.P_WALLA],
                          par[b, layout.P_WALLK])
        en += e2
    return en


@ti.func
def bead_alignment(wv: ti.template(), ws: ti.template(), par: ti.template(), b, j, k):
    """[ends] A bead end's aligning force on the head node of its edge j (the
    tail node takes minus it): −∂U/∂e of U = K(1 − â·t), K(â − (â·t)t)/l (k = 0:
    the start's K and axis, 1: the end's)."""
    t = wv[b, j, layout.V_T]
    a = ti.Vector([par[b, layout.P_AX0 + 3 * k], par[b, layout.P_AX0 + 3 * k + 1], par[b, layout.P_AX0 + 3 * k + 2]])
    return par[b, layout.P_KAL0 + k] * (a - a.dot(t) * t) / ws[b, j, layout.S_L]


@ti.func
def set_clamp_spin(par: ti.template(), b, t, dt):
    """[ends] A turning clamp's mean spin over the step from t to t + dt, into
    P_DOM0, P_DOM1: (Θ(t + dt) − Θ(t))/dt with Θ(t) = rate·min(t, t_stop), a
    constant each integrator's step takes exactly, so that the turns it
    imposes are exact (a step of length 0 gives 0)."""
    for k in ti.static(range(2)):
        rate = par[b, layout.P_DRATE0 + k]
        stop = par[b, layout.P_DSTOP0 + k]
        par[b, layout.P_DOM0 + k] = rate * (ti.min(t + dt, stop) - ti.min(t, stop)) / ti.max(dt, TINY_STEP)


@ti.func
def set_clamp_velocity(par: ti.template(), b, t, dt):
    """[ends] A travelling held end's mean velocity over the step from t to
    t + dt, into P_VC0, P_VC1: V·(min(t + dt, t_stop) − min(t, t_stop))/dt, so
    that the displacement each step makes is exact (0 once it has arrived)."""
    for k in ti.static(range(2)):
        stop = par[b, layout.P_TRSTOP0 + k]
        f = (ti.min(t + dt, stop) - ti.min(t, stop)) / ti.max(dt, TINY_STEP)
        for c in ti.static(range(3)):
            par[b, layout.P_VC0 + 3 * k + c] = f * par[b, layout.P_TRV0 + 3 * k + c]


@ti.func
def held_velocity(par: ti.template(), b, i, n):
    """[ends] The velocity of held node i over the step (P_VC0 at the start's held
    nodes, P_VC1 at the end's; 0 at a free node)."""
    u = ti.Vector([0.0, 0.0, 0.0])
    if ti.cast(i, ti.f64) < par[b, layout.P_HOLD0]:
        u = ti.Vector([par[b, layout.P_VC0], par[b, layout.P_VC0 + 1], par[b, layout.P_VC0 + 2]])
    elif ti.cast(n - 1 - i, ti.f64) < par[b, layout.P_HOLD1]:
        u = ti.Vector([par[b, layout.P_VC1], par[b, layout.P_VC1 + 1], par[b, layout.P_VC1 + 2]])
    return u


@ti.func
def _inv_mass_free(par: ti.template(), b, i, n, h, closed: ti.template(), feats: ti.template()):
    """[ends] (F_ENDS): 1/μ_i, 0 at a held node (pinned: the end node; clamped: it and its neighbour)."""
    return free_factor(par, b, i, n, feats) / node_mass(h, i, n, closed)


@ti.func
def _solve_held(wv: ti.template(), ws: ti.template(), par: ti.template(), b0, b1, n, cdt, closed: ti.template(),
                feats: ti.template()):
    """[ends] (F_ENDS): `solve_all` with the held nodes' inverse masses 0 (the
    tension matrix of `tridiagonal.factor_lean`; an edge inside a clamp is
    decoupled). Sets P_IH = 1/h at the stage."""
    for b in range(b0, b1):
        par[b, layout.P_IH] = 1.0 / stage_h(par, b, cdt)
        factor_lean(wv, ws, par, b, n, closed, feats & ~layout.F_OVERDAMPED)
        solve_lean(ws, par, b, n, closed)


@ti.func
def _solve_stage(wv: ti.template(), ws: ti.template(), par: ti.template(), b0, b1, n, cdt, closed: ti.template(),
                 feats: ti.template()):
    if ti.static(feats & layout.F_ENDS):
        _solve_held(wv, ws, par, b0, b1, n, cdt, closed, feats)
    else:
        solve_all(wv, ws, par, b0, b1, n, cdt, closed)


@ti.func
def project_stage_velocity(wv: ti.template(), ws: ti.template(), par: ti.template(), b0, b1, n, cdt, closed: ti.template(),
                           feats: ti.template() = 0):
    """Paper eq. 19: make t_j·(v_{j+1} − v_j) = r h exactly (slot V_VS).
    F_ENDS: held nodes do not move."""
    ne = n if ti.static(closed) else n - 1
    for b, j in ti.ndrange((b0, b1), ne):
        dv = wv[b, (j + 1) % n, layout.V_VS] - wv[b, j, layout.V_VS]
        ws[b, j, layout.S_RHS] = par[b, layout.P_R] * stage_h(par, b, cdt) - wv[b, j, layout.V_T].dot(dv)
    _solve_stage(wv, ws, par, b0, b1, n, cdt, closed, feats)
    for b, i in ti.ndrange((b0, b1), n):
        h = stage_h(par, b, cdt)
        if ti.static(feats & layout.F_ENDS):
            wv[b, i, layout.V_VS] += constraint_force(wv, ws, b, i, n, closed) * _inv_mass_free(par, b, i, n, h, closed,
                                                                                         feats)
        else:
            wv[b, i, layout.V_VS] += constraint_force(wv, ws, b, i, n, closed) / node_mass(h, i, n, closed)


@ti.func
def drag_and_load(wv: ti.template(), par: ti.template(), b, i, n, mu, vel, closed: ti.template(),
                  feats: ti.template()):
    """−η1 μ [v − (1 − ζ∥/ζ⊥)(n·v)n] (resistive-force drag, isotropic without
    F_ANISO) + μ f_body (F_BODY)."""
    f = -par[b, layout.P_ETA1] * mu * vel
    if ti.static(feats & layout.F_ANISO):
        nt = node_tangent(wv, b, i, n, closed)
        f += par[b, layout.P_ETA1] * mu * (1.0 - par[b, layout.P_TRATIO]) * nt.dot(vel) * nt
    if ti.static(feats & layout.F_BODY):
        f += mu * ti.Vector([par[b, layout.P_FX], par[b, layout.P_FY], par[b, layout.P_FZ]])
    return f


@ti.func
def elastic_forces(wv: ti.template(), ws: ti.template(), par: ti.template(), b0, b1, n, cdt, closed: ti.template(),
                   feats: ti.template()):
    """Vertex gradients → edge gradients → node forces q (no tension).
    F_CURVED: the rest curvature's frames, c̄ and moments first (`curvature`)."""
    ne = n if ti.static(closed) else n - 1
    if ti.static(feats & layout.F_CURVED):
        for b in range(b0, b1):
            curvature.rest_terms(wv, ws, par, b, n, stage_h(par, b, cdt), closed)
    for b, i in ti.ndrange((b0, b1), n):
        kb = ti.Vector([0.0, 0.0, 0.0])
        g0 = ti.Vector([0.0, 0.0, 0.0])
        g1 = ti.Vector([0.0, 0.0, 0.0])
        geo = 0.0
        if ti.static(closed) or (i > 0 and i < n - 1):
            im = (i - 1 + n) % n
            ip = (i + 1) % n
            h = stage_h(par, b, cdt)
            e0 = ws[b, im, layout.S_L] * wv[b, im, layout.V_T]
            e1 = ws[b, i, layout.S_L] * wv[b, i, layout.V_T]
            excess = ws[b, i, layout.S_WS] - par[b, layout.P_OMEGA0]
            cb = ti.Vector([0.0, 0.0, 0.0])
            if ti.static(feats & layout.F_CURVED):
                cb = wv[b, i, layout.V_CB]
            kb, g0, g1 = vertex_gradients(e0, e1, h, par[b, layout.P_GINV], excess, cb)
            de0 = wv[b, i, layout.V_VS] - wv[b, im, layout.V_VS]
            de1 = wv[b, ip, layout.V_VS] - wv[b, i, layout.V_VS]
            geo = geometric_twist_rate(kb, e0, e1, de0, de1, h)
        wv[b, i, layout.V_G0] = g0
        wv[b, i, layout.V_G1] = g1
        ws[b, i, layout.S_GEO] = geo
    for b, j in ti.ndrange((b0, b1), ne):
        wv[b, j, layout.V_DE] = wv[b, j, layout.V_G1] + wv[b, (j + 1) % n, layout.V_G0]
    for b, i in ti.ndrange((b0, b1), n):
        h = stage_h(par, b, cdt)
        f = ti.Vector([0.0, 0.0, 0.0])
        if ti.static(closed) or i < ne:
            f += wv[b, i, layout.V_DE]
        if ti.static(closed) or i > 0:
            f -= wv[b, (i - 1 + n) % n, layout.V_DE]
        if ti.static(feats & (layout.F_ANISO | layout.F_BODY)):
            f += drag_and_load(wv, par, b, i, n, node_mass(h, i, n, closed), wv[b, i, layout.V_VS], closed, feats)
        else:   # the paper's isotropic drag, exactly as it always was computed
            f -= par[b, layout.P_ETA1] * node_mass(h, i, n, closed) * wv[b, i, layout.V_VS]
        if ti.static(feats & layout.F_ENDS):          # applied end forces (free ends; [ends])
            f += end_force(wv, ws, par, b, i, n)
        if ti.static(feats & layout.F_OBSTACLES):     # a bead's sphere, a surface
            f += obstacle_force(wv, par, b, i, n)
        wv[b, i, layout.V_Q] = f


@ti.func
def tension_and_acceleration(wv: ti.template(), ws: ti.template(), par: ti.template(), b0, b1, n, cdt, closed: ti.template(),
                             feats: ti.template() = 0):
    """Paper eq. 18: t_j·(a_{j+1} − a_j) = (r² + ṙ)h − |ė⊥|²/l (ṙ = 0).
    F_ENDS: a held node's inverse mass is 0 (it does not accelerate) and its
    total force q + tension forces (minus the support's reaction) goes to V_F."""
    ne = n if ti.static(closed) else n - 1
    for b, j in ti.ndrange((b0, b1), ne):
        h = stage_h(par, b, cdt)
        r = par[b, layout.P_R]
        jp = (j + 1) % n
        t = wv[b, j, layout.V_T]
        de = wv[b, jp, layout.V_VS] - wv[b, j, layout.V_VS]
        dperp = de - de.dot(t) * t
        g = r * r * h - dperp.dot(dperp) / ws[b, j, layout.S_L]
        if ti.static(feats & layout.F_ENDS):
            dq = (wv[b, jp, layout.V_Q] * _inv_mass_free(par, b, jp, n, h, closed, feats)
                  - wv[b, j, layout.V_Q] * _inv_mass_free(par, b, j, n, h, closed, feats))
            ws[b, j, layout.S_RHS] = g - t.dot(dq)
        else:
            dq = wv[b, jp, layout.V_Q] / node_mass(h, jp, n, closed) - wv[b, j, layout.V_Q] / node_mass(h, j, n, closed)
            ws[b, j, layout.S_RHS] = g - t.dot(dq)
    _solve_stage(wv, ws, par, b0, b1, n, cdt, closed, feats)
    for b, i in ti.ndrange((b0, b1), n):
        h = stage_h(par, b, cdt)
        ws[b, i, layout.S_TEN] = ws[b, i, layout.S_SOL]
        if ti.static(feats & layout.F_ENDS):
            f = wv[b, i, layout.V_Q] + constraint_force(wv, ws, b, i, n, closed)
            wv[b, i, layout.V_F] = f                  # at a held node: minus the support's reaction
            wv[b, i, layout.V_KV] = f * _inv_mass_free(par, b, i, n, h, closed, feats)
        else:
            wv[b, i, layout.V_KV] = (wv[b, i, layout.V_Q] + constraint_force(wv, ws, b, i, n, closed)) / node_mass(h, i, n, closed)
        wv[b, i, layout.V_KX] = wv[b, i, layout.V_VS]


@ti.func
def twist_rates(ws: ti.template(), par: ti.template(), b0, b1, n, cdt, closed: ti.template(), feats: ti.template() = 0):
    """ṁ_j, ω̇_i (ω held at an open rod's end vertices). F_ENDS (open rods): a
    free or pinned end holds ω = P_WEND (ω0 + M/C); a clamped or turned end's
    edge spins with its clamp, m = Ω (P_DOM, the clamp's mean spin over the
    step), so ω̇_1 = (m_1 − Ω_0)/h + κB·Ṫ (mirrored at s = L), and that edge's
    spin and the end vertex beyond the clamp point do not evolve."""
    ne = n if ti.static(closed) else n - 1
    for b, j in ti.ndrange((b0, b1), n):
        h = stage_h(par, b, cdt)
        km = 0.0
        if ti.static(feats & layout.F_ENDS and not closed):
            tw0 = par[b, layout.P_TWC0] > 0.0
            tw1 = par[b, layout.P_TWC1] > 0.0
            if j < ne:
                w0 = ws[b, j, layout.S_WS]
                w1 = ws[b, j + 1, layout.S_WS]
                if j == 0 and not tw0:
                    w0 = par[b, layout.P_WEND0]
                if j + 1 == n - 1 and not tw1:
                    w1 = par[b, layout.P_WEND1]
                km = (w1 - w0) / h - par[b, layout.P_ETA2] * ws[b, j, layout.S_MS]
                if ti.static(feats & layout.F_CURVED):
                    km += ws[b, j, layout.S_TQ]
                if (j == 0 and tw0) or (j == ne - 1 and tw1):
                    km = 0.0
        elif ti.static(closed) or j < ne:
            km = (ws[b, (j + 1) % n, layout.S_WS] - ws[b, j, layout.S_WS]) / h - par[b, layout.P_ETA2] * ws[b, j, layout.S_MS]
            if ti.static(feats & layout.F_CURVED):
                km += ws[b, j, layout.S_TQ]
        ws[b, j, layout.S_KM] = km
        kw = 0.0
        if ti.static(feats & layout.F_ENDS and not closed):
            if j > 0 and j < n - 1:
                m1 = ws[b, j, layout.S_MS]
                m0 = ws[b, j - 1, layout.S_MS]
                if j == 1 and par[b, layout.P_TWC0] > 0.0:
                    m0 = par[b, layout.P_DOM0]
                if j == n - 2 and par[b, layout.P_TWC1] > 0.0:
                    m1 = par[b, layout.P_DOM1]
                kw = (m1 - m0) / h + ws[b, j, layout.S_GEO] - par[b, layout.P_R] * ws[b, j, layout.S_WS]
        elif ti.static(closed) or (j > 0 and j < n - 1):
            jm = (j - 1 + n) % n
            kw = (ws[b, j, layout.S_MS] - ws[b, jm, layout.S_MS]) / h + ws[b, j, layout.S_GEO] - par[b, layout.P_R] * ws[b, j, layout.S_WS]
        ws[b, j, layout.S_KW] = kw


@ti.func
def evaluate_stage(wv: ti.template(), ws: ti.template(), par: ti.template(), cells: ti.template(), b0, b1, n, cdt, closed: ti.template(), feats: ti.template()):
    """All stage derivatives from the stage inputs in V_XS, V_VS, S_WS, S_MS."""
    compute_edges(wv, ws, b0, b1, n, closed)
    project_stage_velocity(wv, ws, par, b0, b1, n, cdt, closed, feats)
    elastic_forces(wv, ws, par, b0, b1, n, cdt, closed, feats)
    if ti.static(feats & layout.F_CONTACT):
        contact.contact_forces(wv, ws, par, cells, b0, b1, n, closed)
        for b, i in ti.ndrange((b0, b1), n):
            wv[b, i, layout.V_Q] += wv[b, i, layout.V_FC]
    tension_and_acceleration(wv, ws, par, b0, b1, n, cdt, closed, feats)
    twist_rates(ws, par, b0, b1, n, cdt, closed, feats)


@ti.func
def _load_node(x: ti.template(), v: ti.template(), omega: ti.template(), spin: ti.template(), wv: ti.template(),
               ws: ti.template(), b, i, cdt, first):
    if first:
        wv[b, i, layout.V_XS] = x[b, i]
        wv[b, i, layout.V_VS] = v[b, i]
        ws[b, i, layout.S_WS] = omega[b, i]
        ws[b, i, layout.S_MS] = spin[b, i]
    else:
        wv[b, i, layout.V_XS] = x[b, i] + cdt * wv[b, i, layout.V_KX]
        wv[b, i, layout.V_VS] = v[b, i] + cdt * wv[b, i, layout.V_KV]
        ws[b, i, layout.S_WS] = omega[b, i] + cdt * ws[b, i, layout.S_KW]
        ws[b, i, layout.S_MS] = spin[b, i] + cdt * ws[b, i, layout.S_KM]


@ti.func
def load_stage(x: ti.template(), v: ti.template(), omega: ti.template(), spin: ti.template(), wv: ti.template(), ws: ti.template(), b0, b1, n, cdt, first,
               serial: ti.template() = False):
    """The stage inputs V_XS, V_VS, S_WS, S_MS from the state (`first`) or the
    state plus cdt × the last stage derivatives. `serial`: see the lean evaluation."""
    if ti.static(serial):
        for b in range(b0, b1):
            for i in range(n):
                _load_node(x, v, omega, spin, wv, ws, b, i, cdt, first)
    else:
        for b, i in ti.ndrange((b0, b1), n):
            _load_node(x, v, omega, spin, wv, ws, b, i, cdt, first)


@ti.func
def project_state(x: ti.template(), v: ti.template(), omega: ti.template(), wv: ti.template(), ws: ti.template(), par: ti.template(), b0, b1, n, closed: ti.template(),
                  feats: ti.template() = 0):
    """After a step: one Newton step of |e_j| = h on positions (with the
    matching geometric twist change), then the velocity projection. F_ENDS
    (the RK4 step): held nodes do not move."""
    ne = n if ti.static(closed) else n - 1
    for b, i in ti.ndrange((b0, b1), n):
        wv[b, i, layout.V_XS] = x[b, i]
    compute_edges(wv, ws, b0, b1, n, closed)
    for b, j in ti.ndrange((b0, b1), ne):
        h = par[b, layout.P_H]
        le = ws[b, j, layout.S_L]
        ws[b, j, layout.S_RHS] = (h * h - le * le) / (2.0 * le)
    _solve_stage(wv, ws, par, b0, b1, n, 0.0, closed, feats)
    for b, i in ti.ndrange((b0, b1), n):
        if ti.static(feats & layout.F_ENDS):
            wv[b, i, layout.V_KX] = constraint_force(wv, ws, b, i, n, closed) * _inv_mass_free(par, b, i, n, par[b, layout.P_H],
                                                                                        closed, feats)
        else:
            wv[b, i, layout.V_KX] = constraint_force(wv, ws, b, i, n, closed) / node_mass(par[b, layout.P_H], i, n, closed)
    for b, i in ti.ndrange((b0, b1), n):
        if ti.static(closed) or (i > 0 and i < n - 1):
            im = (i - 1 + n) % n
            ip = (i + 1) % n
            e0 = ws[b, im, layout.S_L] * wv[b, im, layout.V_T]
            e1 = ws[b, i, layout.S_L] * wv[b, i, layout.V_T]
            kb = curvature_binormal(e0, e1)
            de0 = wv[b, i, layout.V_KX] - wv[b, im, layout.V_KX]
            de1 = wv[b, ip, layout.V_KX] - wv[b, i, layout.V_KX]
            omega[b, i] += geometric_twist_rate(kb, e0, e1, de0, de1, par[b, layout.P_H])
    for b, i in ti.ndrange((b0, b1), n):
        x[b, i] += wv[b, i, layout.V_KX]
        wv[b, i, layout.V_XS] = x[b, i]
        wv[b, i, layout.V_VS] = v[b, i]
    compute_edges(wv, ws, b0, b1, n, closed)
    project_stage_velocity(wv, ws, par, b0, b1, n, 0.0, closed, feats)
    for b, i in ti.ndrange((b0, b1), n):
        v[b, i] = wv[b, i, layout.V_VS]


# -- kernels every integrator shares ----------------------------------------------
@ti.kernel
def evaluate(x: VEC2, v: VEC2, omega: SCA2, spin: SCA2, wv: VEC3, ws: SCA3, par: SCA2, cells: INT2,
             closed: ti.template(), feats: ti.template()):
    """Stage derivatives, forces and tension at the current state (no step)."""
    ti.loop_config(serialize=True)
    for _ in range(1):
        n = x.shape[1]
        load_stage(x, v, omega, spin, wv, ws, 0, x.shape[0], n, 0.0, 1)
        evaluate_stage(wv, ws, par, cells, 0, x.shape[0], n, 0.0, closed, feats)


@ti.kernel
def project(x: VEC2, v: VEC2, omega: SCA2, wv: VEC3, ws: SCA3, par: SCA2, iterations: ti.i32,
            closed: ti.template()):
    """Project positions onto |e_j| = h (Newton) and velocities onto eq. 19."""
    ti.loop_config(serialize=True)
    for _ in range(iterations):
        project_state(x, v, omega, wv, ws, par, 0, x.shape[0], x.shape[1], closed)

