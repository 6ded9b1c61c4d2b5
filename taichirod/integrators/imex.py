"""Implicit–explicit (IMEX) time stepping: the stiff linear parts implicit,
the rest explicit, with exact Lk and exact edge lengths at any step size.

Split of the right-hand side f(y) = E(y) + I(y), y = (x, v, ω, m)
(design notes, implicit.md §1, §7):

  I(y), linear, constant coefficients (implicit):
      ẋ = v,
      v̇ = −(A/h³)·DᵀD x / μ − η1 v         bending of a straight rod (the h² limit) and drag (the 1/η limit),
      ω̇_i = (m_i − m_{i−1})/h,  ṁ_j = (ω_{j+1} − ω_j)/h − η2 m_j    the twist waves (the h CFL);
  E(y) = f(y) − I(y) (explicit): the exact discrete bending force minus its
      linear part, the twist–bending coupling, contact, the tension (paper
      eqs. 17–18, from the full force balance) and the growth dilution −rω.
  The geometric twist (eq. 12) is neither: each implicit stage adds the exact
      reference-twist change of its motion (below).

DᵀD is the discrete ∂⁴ (D the second difference at every vertex; an open
rod's free ends give its natural boundary rows), μ the node masses. f is
the very right-hand side RK4 integrates (`stage.evaluate_stage`); I is
subtracted from it.

Scheme: ARS(2,2,2) (Ascher, Ruuth & Spiteri 1997), second order, L-stable
and stiffly accurate; γ = 1 − 1/√2, δ = 1 − 1/(2γ):

    Y2 = yₙ + γdt [E(yₙ) + I(Y2)],
    yₙ₊₁ = Y3 = yₙ + dt [δE(yₙ) + (1−δ)E(Y2) + (1−γ)I(Y2) + γI(Y3)].

Two evaluations of f per step. Each implicit stage Y = Y* + τI(Y) (τ = γdt)
is two banded SPD solves per rod (`banded`, cyclic for closed rods):

    [(1 + τη1) M + τ² (A/h³) DᵀD] v = M v* − τ (A/h³) DᵀD x*,  x = x* + τ v      (pentadiagonal, vec3),
    [I − c Δ_h] ω = ω* + c′ D⁻m*,  m = (m* + τ D⁺ω)/(1 + τη2),  c′ = τ/(1 + τη2), c = τc′   (tridiagonal),

with ω held at an open rod's free ends (ω = ω0, no moment). The factors are
kept while h and τ do not change (fixed steps without growth: once per run).

Constraints: after each stage the positions are put back on |e_j| = h by
Newton steps of the tension matrix and the velocity onto t_j·(v_{j+1} − v_j)
= r h (paper eq. 19): edges hold to round-off.

Exact Lk (implicit.md §3): in each implicit stage the motion is solved
first; the twist then gets the change of the reference twist from yₙ to the
stage's positions under time-parallel transport of the edges' directors
(`elastic.reference_twist_change`), and only then the twist waves are
solved. The twist solve keeps Σω on a closed rod, so Σ h ω changes by exactly
−2π ΔWr: Lk = Tw + Wr is conserved to round-off whatever the step, until
strands pass. (With growth the explicit dilution is made exact in total by a
uniform O(dt³) shift, `exact_total_twist`.)

Step control (run.dt = "auto"): the embedded first-order solution
ŷ = yₙ + dt[E(yₙ) + I(Y2)] gives the local error estimate
yₙ₊₁ − ŷ = dt[(1−δ)(E(Y2) − E(yₙ)) + γ(I(Y3) − I(Y2))]; on positions it is
γdt(v₃ − v₂). Measured relative to the step's own change (`error_estimate`),
it must be ≤ 1; otherwise the attempt is rejected and retried. The next step
is dt·clamp(0.9·err^(−1/2), 0.2, 2), at most P_DT_MAX. Stability of the
explicit part: on a damped rod without contact or growth the energy may not
rise (a rise rejects the attempt and lowers a learned ceiling on the step);
otherwise the step is held below measured limits (`stability_step`). Every
rod of a batch has its own step. A step never crosses the target time: the
last one is shortened to land on it (and does not shrink the step that
follows).

All functions work on rods b0..b1−1 with loops over (rod, node): at the top
level of a kernel they run in parallel (`begin_parallel`, `stage_parallel`,
`finish_parallel`), nested in a loop over rods they run serially
(`advance_serial`, `advance_rods`).
"""

import math

import taichi as ti

from .. import banded as BD
from .. import layout as L
from .. import thermal as TH
from ..grid import node_mass, valid_vertex, wrap
from ..elastic import canonical_director, curvature_binormal, parallel_transport, reference_twist, reference_twist_change_from
from ..tridiagonal import constraint_force, free_factor, inv_mass_held, is_held, solve_lean
from .stage import INT2, SCA2, SCA3, VEC2, VEC3, compute_edges_lean, evaluate_stage_lean

GAMMA = 1.0 - 1.0 / math.sqrt(2.0)
DELTA = 1.0 - 1.0 / (2.0 * GAMMA)
NEWTON_SWEEPS = 3            # position projection after each stage (quadratic convergence), at most
NEWTON_ROUNDOFF = 8 * 2.0 ** -52   # a serial projection stops at |l² − h²|/h² < this × max|x|/h (8 ulps)
GROW_MAX, SHRINK_MIN = 2.0, 0.2
SAFETY = 0.9
C_TWIST = 0.04               # stability constants, measured at η = 1 with margin 1.5 (README)
C_CURV = 0.05
C_TWIST_OD = 0.002          # overdamped analogues (measured, README), with SAFETY_OD
C_CURV_OD = 0.01
SAFETY_OD = 0.4
LADDER = 8                 # adaptive steps are dt_max·2^(−k/8): factorisations reused while k stays
CEIL_DROP = 0.7
CEIL_RELAX = 1.03           # per accepted step: back to a dropped ceiling in ≈ 12 steps


@ti.func
def _tau(par: ti.template(), b, feats: ti.template()):
    """τ of the implicit stage: γ·dt (ARS(2,2,2)); dt/2 for the thermal schemes."""
    c = GAMMA
    if ti.static(feats & L.F_THERMAL):
        c = 0.5
    return c * par[b, L.P_DT_TRY]




@ti.func
def linear_bending(wv: ti.template(), par: ti.template(), src: ti.template(), dst: ti.template(), b0, b1, n,
                   closed: ti.template(), feats: ti.template()):
    """wv[.., dst] = (A/h³)·DᵀD x / μ for x in wv[.., src] (an acceleration; 0 at a held node)."""
    for b, v in ti.ndrange((b0, b1), n):
        d = ti.Vector([0.0, 0.0, 0.0])
        if valid_vertex(v, n, closed):
            d = (wv[b, wrap(v - 1, n, closed), src] - 2.0 * wv[b, v, src] + wv[b, wrap(v + 1, n, closed), src])
        wv[b, v, L.V_D2] = d
    for b, i in ti.ndrange((b0, b1), n):
        h = par[b, L.P_H]
        s = -2.0 * wv[b, i, L.V_D2]
        if ti.static(closed) or i >= 1:
            s += wv[b, wrap(i - 1, n, closed), L.V_D2]
        if ti.static(closed) or i <= n - 2:
            s += wv[b, wrap(i + 1, n, closed), L.V_D2]
        wv[b, i, dst] = par[b, L.P_GINV] / (h * h * h) * s / node_mass(h, i, n, closed) * free_factor(par, b, i, n, feats)


@ti.func
def _dminus_spin(ws: ti.template(), par: ti.template(), b, i, n, h, slot: ti.template(), closed: ti.template(),
                 feats: ti.template()):
    """(m_i − m_{i−1})/h at vertex i (0 at an open rod's ends, where ω is held;
    next to a turned end the end edge's spin is the clamp's, Ω)."""
    r = 0.0
    if ti.static(closed) or (i >= 1 and i <= n - 2):
        r = (ws[b, i, slot] - ws[b, wrap(i - 1, n, closed), slot]) / h
    if ti.static(feats & L.F_ENDS):
        if i == 1 and par[b, L.P_TWC0] > 0.0:
            r = (ws[b, 1, slot] - par[b, L.P_DOM0]) / h
        if i == n - 2 and par[b, L.P_TWC1] > 0.0:
            r = (par[b, L.P_DOM1] - ws[b, n - 3, slot]) / h
    return r


# -- the implicit systems ---------------------------------------------------------------

@ti.func
def _motion_coeffs(par: ti.template(), b, tau, h, feats: ti.template()):
    """(a, β) of the motion system a·M + β·DᵀD: inertial (1 + τη1, τ²A/h³),
    overdamped (ζ⊥, τA/h³)."""
    a = 1.0 + tau * par[b, L.P_ETA1]
    beta = tau * tau * par[b, L.P_GINV] / (h * h * h)
    if ti.static(feats & L.F_OVERDAMPED):
        a = par[b, L.P_ETA1]
        beta = tau * par[b, L.P_GINV] / (h * h * h)
    return a, beta


@ti.func
def _twist_coeffs(par: ti.template(), b, tau, h, feats: ti.template()):
    """(c, c′) of the twist system (I − cΔ_h)ω = ω* + c′D⁻m*: inertial
    c′ = τ/(1 + τη2), c = τc′/h²; overdamped (torque balance ζ_r m = ω_s)
    c = τ/(ζ_r h²), c′ = 0 (no spin state)."""
    c1 = tau / (1.0 + tau * par[b, L.P_ETA2])
    c = tau * c1 / (h * h)
    if ti.static(feats & L.F_OVERDAMPED):
        c1 = 0.0
        c = tau / (par[b, L.P_ZROT] * h * h)
    return c, c1


@ti.func
def _factor(ws: ti.template(), par: ti.template(), b, n, closed: ti.template(), d: ti.template(), l1: ti.template(),
            l2: ti.template(), z: ti.template(), pc: ti.template(), c1, c2a, c2b):
    """L D Lᵀ of the band matrix in S_BA, S_BB, S_BC into (d, l1, l2); a closed
    rod's corner entries (`banded`: A[n−1,0], A[n−2,0], A[n−1,1]) into
    par[pc..pc+2] and its Woodbury columns into z."""
    BD.factor(ws, b, n, L.S_BA, L.S_BB, L.S_BC, d, l1, l2)
    if ti.static(closed):
        par[b, pc] = c1
        par[b, pc + 1] = c2a
        par[b, pc + 2] = c2b
        BD.prepare_cyclic(ws, b, n, d, l1, l2, z)


@ti.func
def factor_systems(ws: ti.template(), par: ti.template(), b0, b1, n, closed: ti.template(), feats: ti.template()):
    """Factor both implicit matrices of every rod whose (τ, h) changed."""
    for b, i in ti.ndrange((b0, b1), n):
        tau = _tau(par, b, feats)
        h = par[b, L.P_H]
        if tau != par[b, L.P_FAC_TAU] or h != par[b, L.P_FAC_H]:
            a, beta = _motion_coeffs(par, b, tau, h, feats)
            # velocity system (1 + τη1)M + τ²(A/h³)DᵀD: Σ_v D_vi D_vj over the vertices v
            vm = ti.cast(valid_vertex(i - 1, n, closed), ti.f64)
            v0 = ti.cast(valid_vertex(i, n, closed), ti.f64)
            vp = ti.cast(valid_vertex(i + 1, n, closed), ti.f64)
            ws[b, i, L.S_BA] = a * node_mass(h, i, n, closed) + beta * (vm + 4.0 * v0 + vp)
            ws[b, i, L.S_BB] = -2.0 * beta * (v0 + vp)
            ws[b, i, L.S_BC] = beta * vp
            if ti.static(feats & L.F_ENDS):       # a held node: its row and column are the identity's
                if is_held(par, b, i, n):
                    ws[b, i, L.S_BA] = 1.0
                if is_held(par, b, i, n) or (i + 1 < n and is_held(par, b, i + 1, n)):
                    ws[b, i, L.S_BB] = 0.0
                if is_held(par, b, i, n) or (i + 2 < n and is_held(par, b, i + 2, n)):
                    ws[b, i, L.S_BC] = 0.0
    for b in range(b0, b1):
        tau = _tau(par, b, feats)
        h = par[b, L.P_H]
        if tau != par[b, L.P_FAC_TAU] or h != par[b, L.P_FAC_H]:
            _, beta = _motion_coeffs(par, b, tau, h, feats)
            _factor(ws, par, b, n, closed, L.S_XD, L.S_XL1, L.S_XL2, L.S_XZ, L.P_XC, -4.0 * beta, beta, beta)
    for b, i in ti.ndrange((b0, b1), n):
        tau = _tau(par, b, feats)
        h = par[b, L.P_H]
        if tau != par[b, L.P_FAC_TAU] or h != par[b, L.P_FAC_H]:
            c, _ = _twist_coeffs(par, b, tau, h, feats)
            held = False
            if ti.static(not closed):
                held = i == 0 or i == n - 1
            # twist system I − cΔ (closed: cyclic); an open rod's end rows are the identity
            diag = 1.0 + 2.0 * c
            off = -c
            if held:
                diag = 1.0
            if ti.static(not closed):
                if i == 0 or i >= n - 2:
                    off = 0.0
            if ti.static(feats & L.F_ENDS):
                # next to a turned end the flux through the end edge is the clamp's spin (on the
                # right-hand side): (1 + c)ω_1 − cω_2 = …; the end vertex is outside the rod (identity row)
                if (i == 1 and par[b, L.P_TWC0] > 0.0) or (i == n - 2 and par[b, L.P_TWC1] > 0.0):
                    diag = 1.0 + c
            ws[b, i, L.S_BA] = diag
            ws[b, i, L.S_BB] = off
            ws[b, i, L.S_BC] = 0.0
    for b in range(b0, b1):
        tau = _tau(par, b, feats)
        h = par[b, L.P_H]
        if tau != par[b, L.P_FAC_TAU] or h != par[b, L.P_FAC_H]:
            c, _ = _twist_coeffs(par, b, tau, h, feats)
            _factor(ws, par, b, n, closed, L.S_WD, L.S_WL1, L.S_WL2, L.S_WZ, L.P_WC, -c, 0.0, 0.0)
            par[b, L.P_FAC_TAU] = tau
            par[b, L.P_FAC_H] = h


@ti.func
def solve_motion(wv: ti.template(), ws: ti.template(), par: ti.template(), b0, b1, n, closed: ti.template(),
                 feats: ti.template()):
    """(x, v) = (x*, v*) + τ I(x, v): in x* (V_XS), v* (V_VS) and (A/h³)DᵀDx*/μ
    (V_KX2); out x, v in V_XS, V_VS. Overdamped: u = (x − x*)/τ solves
    (ζ⊥M + τ(A/h³)DᵀD)u = −(A/h³)DᵀDx* (V_VS holds u)."""
    factor_systems(ws, par, b0, b1, n, closed, feats)
    for b, i in ti.ndrange((b0, b1), n):
        tau = _tau(par, b, feats)
        mu = node_mass(par[b, L.P_H], i, n, closed)
        if ti.static(feats & L.F_OVERDAMPED):
            wv[b, i, L.V_B] = -mu * wv[b, i, L.V_KX2]
        else:
            wv[b, i, L.V_B] = mu * (wv[b, i, L.V_VS] - tau * wv[b, i, L.V_KX2])
        if ti.static(feats & L.F_ENDS):
            wv[b, i, L.V_B] *= free_factor(par, b, i, n, feats)
    for b in range(b0, b1):
        BD.solve(ws, wv, L.V_B, b, n, L.S_XD, L.S_XL1, L.S_XL2)
        if ti.static(closed):
            BD.correct_cyclic(ws, par, wv, L.V_B, b, n, L.S_XZ, L.P_XC)
    for b, i in ti.ndrange((b0, b1), n):
        tau = _tau(par, b, feats)
        wv[b, i, L.V_VS] = wv[b, i, L.V_B]
        wv[b, i, L.V_XS] += tau * wv[b, i, L.V_B]


@ti.func
def _twist_rhs_ends(ws: ti.template(), par: ti.template(), b, i, n, tau, h, c, c1, rhs, feats: ti.template()):
    """The twist system's right-hand side next to an open rod's ends ([ends]):
    a held ω (free or pinned end: ω0 + M/C) is its row's value and moves to the
    neighbour's row. At a turned end the end edge's spin is the clamp's, Ω (the
    midpoint of a clamp's held edge is its clamp point), so vertex 1 gets
    ω_1 = ω*_1 + τ(m_1 − Ω_0)/h: (1 + c)ω_1 − cω_2 = ω*_1 + c′m*_1/h − τΩ_0/h
    (mirrored at s = L); the end vertex beyond it keeps its value."""
    r = rhs
    tw0 = par[b, L.P_TWC0] > 0.0
    tw1 = par[b, L.P_TWC1] > 0.0
    if i == 0:
        r = ws[b, 0, L.S_WS] if tw0 else par[b, L.P_WEND0]
    if i == n - 1:
        r = ws[b, n - 1, L.S_WS] if tw1 else par[b, L.P_WEND1]
    # (the interior rhs took c′(m*_1 − Ω_0)/h through `_dminus_spin`; the clamp's Ω is not a state)
    if i == 1 and tw0:
        r -= tau * par[b, L.P_DOM0] / h
        if ti.static(not (feats & L.F_OVERDAMPED)):
            r += c1 * par[b, L.P_DOM0] / h
    if i == n - 2 and tw1:
        r += tau * par[b, L.P_DOM1] / h
        if ti.static(not (feats & L.F_OVERDAMPED)):
            r -= c1 * par[b, L.P_DOM1] / h
    if i == 1 and not tw0:
        r += c * par[b, L.P_WEND0]
    if i == n - 2 and not tw1:
        r += c * par[b, L.P_WEND1]
    return r


@ti.func
def solve_twist(ws: ti.template(), par: ti.template(), b0, b1, n, closed: ti.template(), feats: ti.template()):
    """(ω, m) = (ω*, m*) + τ I(ω, m): in ω* (S_WS), m* (S_MS); out ω, m there.
    Uses the factors of `factor_systems` (called by `solve_motion`).
    Overdamped: ω only (m = 0 is stored)."""
    for b, i in ti.ndrange((b0, b1), n):
        tau = _tau(par, b, feats)
        h = par[b, L.P_H]
        c, c1 = _twist_coeffs(par, b, tau, h, feats)
        rhs = ws[b, i, L.S_WS]
        if ti.static(not (feats & L.F_OVERDAMPED)):
            if ti.static(closed) or (i >= 1 and i <= n - 2):
                rhs += c1 * _dminus_spin(ws, par, b, i, n, h, L.S_MS, closed, feats)
        if ti.static(not (feats & L.F_ENDS)):
            if ti.static(not closed):
                # the held end values move to the right-hand side of their neighbours' rows
                if i == 1:
                    rhs += c * ws[b, 0, L.S_WS]
                if i == n - 2:
                    rhs += c * ws[b, n - 1, L.S_WS]
        else:
            rhs = _twist_rhs_ends(ws, par, b, i, n, tau, h, c, c1, rhs, feats)
        ws[b, i, L.S_BR] = rhs
    for b in range(b0, b1):
        BD.solve(ws, ws, L.S_BR, b, n, L.S_WD, L.S_WL1, L.S_WL2)
        if ti.static(closed):
            BD.correct_cyclic(ws, par, ws, L.S_BR, b, n, L.S_WZ, L.P_WC)
    ne = n if ti.static(closed) else n - 1
    for b, i in ti.ndrange((b0, b1), n):
        tau = _tau(par, b, feats)
        m = 0.0
        if ti.static(not (feats & L.F_OVERDAMPED)):
            if ti.static(closed) or i < ne:
                dw = ws[b, wrap(i + 1, n, closed), L.S_BR] - ws[b, i, L.S_BR]
                m = (ws[b, i, L.S_MS] + tau * dw / par[b, L.P_H]) / (1.0 + tau * par[b, L.P_ETA2])
            if ti.static(feats & L.F_ENDS):         # a turned end's edge spins with its clamp
                if i == 0 and par[b, L.P_TWC0] > 0.0:
                    m = par[b, L.P_DOM0]
                if i == n - 2 and par[b, L.P_TWC1] > 0.0:
                    m = par[b, L.P_DOM1]
        ws[b, i, L.S_MS] = m
    for b, i in ti.ndrange((b0, b1), n):
        ws[b, i, L.S_WS] = ws[b, i, L.S_BR]


@ti.func
def start_frames(x: ti.template(), wv: ti.template(), ws: ti.template(), b0, b1, n, closed: ti.template()):
    """At an attempt's start yₙ: each edge's unit tangent and canonical
    director (V_T0, V_D0) and each vertex's reference twist (S_REF0), which
    both stages' `geometric_twist` measure their motion against."""
    ne = n if ti.static(closed) else n - 1
    for b, j in ti.ndrange((b0, b1), ne):
        t = (x[b, wrap(j + 1, n, closed)] - x[b, j]).normalized()
        wv[b, j, L.V_T0] = t
        wv[b, j, L.V_D0] = canonical_director(t)
    for b, i in ti.ndrange((b0, b1), n):
        if ti.static(closed) or (i >= 1 and i <= n - 2):
            im = wrap(i - 1, n, closed)
            ws[b, i, L.S_REF0] = reference_twist(wv[b, im, L.V_T0], wv[b, i, L.V_T0], wv[b, im, L.V_D0],
                                                 wv[b, i, L.V_D0])


@ti.func
def geometric_twist(x: ti.template(), wv: ti.template(), ws: ti.template(), par: ti.template(), b0, b1, n,
                    closed: ti.template()):
    """S_WS += (the reference-twist change from the step's start x to the stage
    positions, whose unit tangents are in V_T) / h: the geometric twist (paper
    eq. 12) of the motion so far, exactly (implicit.md §3). The start's
    tangents, directors and reference twist come from `start_frames`."""
    ne = n if ti.static(closed) else n - 1
    for b, j in ti.ndrange((b0, b1), ne):
        wv[b, j, L.V_DN] = parallel_transport(wv[b, j, L.V_T0], wv[b, j, L.V_T], wv[b, j, L.V_D0])
    for b, i in ti.ndrange((b0, b1), n):
        if ti.static(closed) or (i >= 1 and i <= n - 2):
            im = wrap(i - 1, n, closed)
            dm = reference_twist_change_from(ws[b, i, L.S_REF0], wv[b, im, L.V_T], wv[b, i, L.V_T],
                                             wv[b, im, L.V_DN], wv[b, i, L.V_DN])
            ws[b, i, L.S_GH] = dm
            ws[b, i, L.S_WS] += dm / par[b, L.P_H]


@ti.func
def exact_total_twist(omega: ti.template(), ws: ti.template(), par: ti.template(), b0, b1, n, s):
    """Closed growing rod: make Σ h ω at the step's end exactly Σ hₙωₙ + Σ Δm_ref
    (uniform shift, O(dt³)). The implicit twist solve keeps Σω and the geometric
    twist is exact; only the explicit dilution −rω is not, and it is fixed here."""
    for b in range(b0, b1):
        if s == 1 and par[b, L.P_R] > 0.0:
            before = 0.0
            geo = 0.0
            after = 0.0
            for i in range(n):
                before += omega[b, i]
                geo += ws[b, i, L.S_GH]
                after += ws[b, i, L.S_WS]
            target = (par[b, L.P_H0] * before + geo) / par[b, L.P_H]
            shift = (target - after) / n
            for i in range(n):
                ws[b, i, L.S_WS] += shift


@ti.func
def _newton_sweep(wv: ti.template(), ws: ti.template(), par: ti.template(), b0, b1, n, closed: ti.template(),
                  feats: ti.template(), serial: ti.template() = False):
    """One Newton step of |e_j| = h on the stage positions V_XS. `serial`
    (one rod): no step when every |l_j² − h²|/h² is at round-off already
    (below NEWTON_ROUNDOFF·max|x|/h: an edge vector is a difference of
    positions); returns whether it stepped."""
    ne = n if ti.static(closed) else n - 1
    compute_edges_lean(wv, ws, par, b0, b1, n, closed, feats & ~L.F_OVERDAMPED)
    worst = 0.0
    extent = 0.0
    for b, j in ti.ndrange((b0, b1), ne):
        h = par[b, L.P_H]
        le = ws[b, j, L.S_L]
        ws[b, j, L.S_RHS] = 0.5 * (h * h - le * le) * ws[b, j, L.S_IL]
        if ti.static(serial):
            worst = ti.max(worst, ti.abs(h * h - le * le))
            extent = ti.max(extent, ti.abs(wv[b, j, L.V_XS]).max())
    stepped = True
    if ti.static(serial):
        h = par[b0, L.P_H]
        stepped = worst >= NEWTON_ROUNDOFF * extent * h
    if stepped:
        for b in range(b0, b1):
            solve_lean(ws, par, b, n, closed)
        for b, i in ti.ndrange((b0, b1), n):
            wv[b, i, L.V_XS] += constraint_force(wv, ws, b, i, n, closed) * inv_mass_held(par, b, i, n, closed, feats)
    return stepped


@ti.func
def project_stage(wv: ti.template(), ws: ti.template(), par: ti.template(), b0, b1, n, closed: ti.template(),
                  feats: ti.template(), serial: ti.template() = False):
    """Stage positions V_XS onto |e_j| = h (Newton steps of the mass-weighted
    tension matrix), then (inertial) the stage velocity V_VS onto
    t_j·(v_{j+1} − v_j) = r h (paper eq. 19). Leaves the edges of the projected
    positions (V_T, S_L, S_IL). `serial` (the caller's loops are serial): the
    sweeps are a run-time loop, compiled once, that stops at round-off
    (NEWTON_ROUNDOFF); the parallel kernels unroll all NEWTON_SWEEPS (a loop
    at a kernel's top level would be the parallel one)."""
    ne = n if ti.static(closed) else n - 1
    if ti.static(serial):
        for _ in range(NEWTON_SWEEPS):
            if not _newton_sweep(wv, ws, par, b0, b1, n, closed, feats, True):
                break
    else:
        for _ in ti.static(range(NEWTON_SWEEPS)):
            _newton_sweep(wv, ws, par, b0, b1, n, closed, feats)
    compute_edges_lean(wv, ws, par, b0, b1, n, closed, feats & ~L.F_OVERDAMPED)
    if ti.static(not (feats & L.F_OVERDAMPED)):
        for b, j in ti.ndrange((b0, b1), ne):
            dv = wv[b, wrap(j + 1, n, closed), L.V_VS] - wv[b, j, L.V_VS]
            ws[b, j, L.S_RHS] = par[b, L.P_R] * par[b, L.P_H] - wv[b, j, L.V_T].dot(dv)
        for b in range(b0, b1):
            solve_lean(ws, par, b, n, closed)
        for b, i in ti.ndrange((b0, b1), n):
            wv[b, i, L.V_VS] += constraint_force(wv, ws, b, i, n, closed) * inv_mass_held(par, b, i, n, closed, feats)


# -- one attempted step -------------------------------------------------------------------

@ti.func
def _vertex_energy(e0, e1, h, ginv, w, omega0, weight):
    """Bending + twist energy of one vertex (numerics §2)."""
    kb = curvature_binormal(e0, e1)
    return ginv * kb.dot(kb) / (2.0 * h) + 0.5 * h * weight * (w - omega0) ** 2


@ti.func
def stage_energy(wv: ti.template(), ws: ti.template(), par: ti.template(), b, n, closed: ti.template(),
                 feats: ti.template()):
    """Kinetic + spin + bending + twist energy of rod b's stage slots (V_XS, V_VS,
    S_WS, S_MS; no contact)."""
    h = par[b, L.P_H]
    ne = n if ti.static(closed) else n - 1
    e = 0.0
    for i in range(n):
        if ti.static(not (feats & L.F_OVERDAMPED)):
            e += 0.5 * node_mass(h, i, n, closed) * wv[b, i, L.V_VS].dot(wv[b, i, L.V_VS])
            if i < ne:
                e += 0.5 * h * ws[b, i, L.S_MS] ** 2
        if ti.static(feats & L.F_BODY):          # the potential of the body force
            e -= node_mass(h, i, n, closed) * ti.Vector([par[b, L.P_FX], par[b, L.P_FY],
                                                         par[b, L.P_FZ]]).dot(wv[b, i, L.V_XS])
        if valid_vertex(i, n, closed):
            e += _vertex_energy(wv[b, i, L.V_XS] - wv[b, wrap(i - 1, n, closed), L.V_XS],
                                wv[b, wrap(i + 1, n, closed), L.V_XS] - wv[b, i, L.V_XS],
                                h, par[b, L.P_GINV], ws[b, i, L.S_WS], par[b, L.P_OMEGA0], 1.0)
        elif ti.static(not closed):
            w = 0.25 * h * (ws[b, i, L.S_WS] - par[b, L.P_OMEGA0]) ** 2
            if ti.static(feats & L.F_ENDS):      # a turned end's vertex is outside the rod (its clamp's)
                if (i == 0 and par[b, L.P_TWC0] > 0.0) or (i == n - 1 and par[b, L.P_TWC1] > 0.0):
                    w = 0.0
            e += w
    if ti.static(feats & L.F_ENDS):          # the potential of the applied end forces
        e -= ti.Vector([par[b, L.P_EF0], par[b, L.P_EF0 + 1], par[b, L.P_EF0 + 2]]).dot(wv[b, 0, L.V_XS])
        e -= ti.Vector([par[b, L.P_EF1], par[b, L.P_EF1 + 1], par[b, L.P_EF1 + 2]]).dot(wv[b, n - 1, L.V_XS])
    return e


@ti.func
def stability_step(x: ti.template(), omega: ti.template(), par: ti.template(), b, n, closed: ti.template(),
                   feats: ti.template()):
    """The largest step the explicit part is stable at, from the state (measured
    on uniform rings, see the README's Integrators section): the twist–bending
    coupling at the crossover wavenumber Γ|ω − ω0| gives dt ≤ C_TWIST/(Γ·W),
    curvature (the straight-rod ∂⁴ acts on the tangential motion of a curved
    rod, which the explicit part takes back) dt ≤ C_CURV·√Γ/K², with W and K
    the RMS twist excess and curvature over the vertices (the unstable modes
    span many vertices, so a short tight loop does not set the step alone)."""
    gam = 1.0 / par[b, L.P_GINV]
    w2 = 0.0
    k2 = 0.0
    count = 0
    h = par[b, L.P_H]
    for i in range(n):
        if valid_vertex(i, n, closed):
            w2 += (omega[b, i] - par[b, L.P_OMEGA0]) ** 2
            e0 = x[b, i] - x[b, wrap(i - 1, n, closed)]
            e1 = x[b, wrap(i + 1, n, closed)] - x[b, i]
            kb = curvature_binormal(e0, e1)
            k2 += kb.dot(kb) / (h * h)
            count += 1
    w2 /= ti.max(count, 1)
    k2 /= ti.max(count, 1)
    dt = 1.0 / ti.max(gam * ti.sqrt(w2) / C_TWIST, k2 / (C_CURV * ti.sqrt(gam)) + 1e-300)
    if ti.static(feats & L.F_OVERDAMPED):
        # overdamped, measured on uniform rings (README): curvature dt ≈ 0.01·ζ⊥Γ/κ⁴, twist–bending
        # coupling dt ≈ 0.002·ζ⊥/(Γ|ω − ω0|)²; their rates add
        rate = k2 * k2 / (C_CURV_OD * par[b, L.P_ETA1] * gam) + gam * gam * w2 / (C_TWIST_OD * par[b, L.P_ETA1])
        dt = SAFETY_OD / (rate + 1e-300)
    return dt


@ti.func
def begin_attempt(x: ti.template(), v: ti.template(), omega: ti.template(), spin: ti.template(),
                  par: ti.template(), b0, b1, t_target, closed: ti.template(), feats: ti.template()):
    """Choose the step of this attempt: never past t_target; a remainder below
    two steps is split evenly (adaptive) so that no tiny step is left; the
    adaptive step is held to the explicit part's stability (`stability_step`)."""
    n = x.shape[1]
    for b in range(b0, b1):
        t = par[b, L.P_T]
        rem = t_target - t
        dt = par[b, L.P_DT]
        adaptive = par[b, L.P_RTOL] > 0.0
        if adaptive:
            dt = ti.min(dt, par[b, L.P_DT_CEIL])
            if par[b, L.P_DT_CONTACT] > 0.0:
                # explicit contact: its stiffness grows as u⁻¹² as the closest pair (u = r/2a, at the last
                # evaluation) approaches; take 0.9·u (it may close in during the step), at most the cutoff
                u = 0.9 * ti.min(par[b, L.P_UMIN], par[b, L.P_CCUT] / (2.0 * par[b, L.P_CRAD]))
                dt = ti.min(dt, par[b, L.P_DT_CONTACT] * u ** par[b, L.P_CONTACT_P])
            if par[b, L.P_ECHECK] == 0.0:      # no energy check: hold the step below the measured limits
                dt = ti.min(dt, stability_step(x, omega, par, b, n, closed, feats))
            # down to the ladder dt_max·2^(−k/LADDER): the factorisations are reused while the rung stays
            rung = ti.ceil(LADDER * ti.log(par[b, L.P_DT_MAX] / dt) / ti.log(2.0) - 1e-9)
            dt = par[b, L.P_DT_MAX] * ti.exp(-ti.max(rung, 0.0) * ti.log(2.0) / LADDER)
        if rem > 0.0:
            par[b, L.P_DT_USE] = dt
        clip = 0.0
        if rem <= dt * (1.0 + 1e-9):
            dt = rem
            clip = 1.0
        elif adaptive and rem < 2.0 * dt:
            dt = 0.5 * rem
            clip = 1.0
        par[b, L.P_DT_TRY] = dt
        par[b, L.P_CLIP] = clip
        if ti.static(feats & L.F_ENDS):
            # a turning clamp: its mean spin over the attempt, (Θ(t + dt) − Θ(t))/dt with
            # Θ(t) = rate·min(t, t_stop), so that the turns it imposes are exact
            for k in ti.static(range(2)):
                rate = par[b, L.P_DRATE0 + k]
                stop = par[b, L.P_DSTOP0 + k]
                par[b, L.P_DOM0 + k] = rate * (ti.min(t + dt, stop) - ti.min(t, stop)) / ti.max(dt, 1e-300)
        par[b, L.P_H0] = par[b, L.P_H]
        par[b, L.P_ACTIVE] = 1.0 if rem > 0.0 and par[b, L.P_FAIL] == 0.0 else 0.0


@ti.func
def implicit_stage(x: ti.template(), wv: ti.template(), ws: ti.template(), par: ti.template(), b0, b1, n,
                   closed: ti.template(), feats: ti.template(), serial: ti.template() = False):
    """Y = Y* + τI(Y) with the geometric twist exact: motion first, projected onto
    the constraints, then the twist of the motion, then the twist waves
    (overdamped: the twist diffusion)."""
    linear_bending(wv, par, L.V_XS, L.V_KX2, b0, b1, n, closed, feats)
    solve_motion(wv, ws, par, b0, b1, n, closed, feats)
    project_stage(wv, ws, par, b0, b1, n, closed, feats, serial)
    geometric_twist(x, wv, ws, par, b0, b1, n, closed)
    solve_twist(ws, par, b0, b1, n, closed, feats)


@ti.func
def attempt_begin(x: ti.template(), v: ti.template(), omega: ti.template(), spin: ti.template(), wv: ti.template(),
                  ws: ti.template(), par: ti.template(), b0, b1, t_target, closed: ti.template(),
                  feats: ti.template()):
    """Start an ARS(2,2,2) attempt: choose its step, load yₙ into the stage slots."""
    n = x.shape[1]
    begin_attempt(x, v, omega, spin, par, b0, b1, t_target, closed, feats)
    start_frames(x, wv, ws, b0, b1, n, closed)
    if ti.static(feats & L.F_THERMAL):
        TH.draw_noise(wv, ws, par, b0, b1, n, closed, feats)
    for b, i in ti.ndrange((b0, b1), n):
        wv[b, i, L.V_XS] = x[b, i]
        wv[b, i, L.V_VS] = v[b, i]
        ws[b, i, L.S_WS] = omega[b, i]
        ws[b, i, L.S_MS] = spin[b, i]
    for b in range(b0, b1):
        if par[b, L.P_ECHECK] > 0.0 and par[b, L.P_RTOL] > 0.0:
            par[b, L.P_E0] = stage_energy(wv, ws, par, b, n, closed, feats)


@ti.func
def attempt_stage(x: ti.template(), v: ti.template(), omega: ti.template(), spin: ti.template(), wv: ti.template(),
                  ws: ti.template(), par: ti.template(), cells: ti.template(), b0, b1, s,
                  closed: ti.template(), feats: ti.template(), serial: ti.template() = False):
    """Stage s of the attempt (s = 0: at yₙ, s = 1: at Y2): f there, E = f − I,
    the next stage's base Y*, and its implicit solve:
      s = 0:  Y* = yₙ + γdt E(yₙ)                                   → Y2,
      s = 1:  Y* = yₙ + dt[δE(yₙ) + (1−δ)E(Y2) + (1−γ)I(Y2)]        → Y3 = yₙ₊₁.
    E_x = 0 (ẋ = v is implicit) and E_m = 0 (the twist waves are); the
    geometric twist is not a rate here but the exact change of each implicit
    stage (`geometric_twist`), so the explicit twist rate left is the dilution −rω.
    Thermal runs (F_THERMAL) take the scheme of `thermal_stage` instead (one stage, or two with F_TMID)."""
    if ti.static(feats & L.F_THERMAL):
        thermal_stage(x, v, omega, spin, wv, ws, par, cells, b0, b1, s, closed, feats, serial)
    else:
        ars_stage(x, v, omega, spin, wv, ws, par, cells, b0, b1, s, closed, feats, serial)


@ti.func
def thermal_stage(x: ti.template(), v: ti.template(), omega: ti.template(), spin: ti.template(), wv: ti.template(),
                  ws: ti.template(), par: ti.template(), cells: ti.template(), b0, b1, s, closed: ti.template(),
                  feats: ti.template(), serial: ti.template() = False):
    """The thermal step (F_THERMAL). The linear implicit part I takes the
    trapezoidal rule, E (with the step's noise, frozen over the step, and the
    Fixman force in it) explicit Euler or, with F_TMID, the explicit midpoint:

      Euler (one stage, s = 0):
          yₙ₊₁ = yₙ + dt E(yₙ) + (dt/2)[I(yₙ) + I(yₙ₊₁)];
      midpoint (two stages, an IMEX Runge–Kutta pair of second order: the
      explicit midpoint with the trapezoidal rule, both with c = (0, ½, 1)):
          s = 0:  Y2 = yₙ + (dt/2)[E(yₙ) + I(Y2)]                   (a half step, only to evaluate E there),
          s = 1:  yₙ₊₁ = yₙ + dt E(Y2) + (dt/2)[I(yₙ) + I(yₙ₊₁)].

    Each is Y = Y* + τI(Y) with τ = dt/2. For a linear SDE (E = the noise
    alone) both are the same map, yₙ₊₁ = (1 − τλ)⁻¹[(1 + τλ)yₙ + dt ξ], whose
    stationary covariance is the exact one at any step (the discrete Lyapunov
    equation of the Cayley transform is the continuous one): the stiff bending
    and twist modes get kT/2 each however large λ·dt is; an L-stable stage
    would under-sample them by ~2/(λdt). The explicit part decides the bias:
    Euler's amplification |1 + iωdt|² = 1 + (ωdt)² pumps energy into every
    mode E moves at first order in dt, the midpoint's 1 + (ωdt)⁴/4 at third."""
    n = x.shape[1]
    evaluate_stage_lean(wv, ws, par, cells, b0, b1, n, closed, feats, serial)
    linear_bending(wv, par, L.V_XS, L.V_KX2, b0, b1, n, closed, feats)
    for b, i in ti.ndrange((b0, b1), n):         # I_ω (and the random twist), before S_WS, S_MS change
        if ti.static(feats & L.F_OVERDAMPED):
            if s == 0:
                ws[b, i, L.S_BR] = _twist_diffusion(ws, par, b, i, n, closed, feats)
            ws[b, i, L.S_E1W] = TH.dminus_noise(ws, par, b, i, n, closed)
        else:
            if s == 0:
                ws[b, i, L.S_BR] = _dminus_spin(ws, par, b, i, n, par[b, L.P_H], L.S_MS, closed, feats)
            ws[b, i, L.S_E1W] = 0.0
    for b, i in ti.ndrange((b0, b1), n):
        dt = par[b, L.P_DT_TRY]
        ew = _dilution(par, b, i, n, ws[b, i, L.S_WS], closed) + ws[b, i, L.S_E1W]
        # at yₙ keep I(yₙ) for the final stage (with minus signs: V_V2 = −I_x or −I_v):
        # S_E2W = I_ω(yₙ), S_M2 = I_m(yₙ)
        if s == 0:
            if ti.static(feats & L.F_OVERDAMPED):
                wv[b, i, L.V_V2] = wv[b, i, L.V_KX2]                              # I_x = −V_KX2/ζ
            else:
                wv[b, i, L.V_V2] = wv[b, i, L.V_KX2] + par[b, L.P_ETA1] * wv[b, i, L.V_VS]
                ws[b, i, L.S_M2] = ws[b, i, L.S_KM]
            ws[b, i, L.S_E2W] = ws[b, i, L.S_BR]
        predictor = False
        if ti.static(feats & L.F_TMID):
            predictor = s == 0
        if ti.static(feats & L.F_OVERDAMPED):
            izeta = 1.0 / par[b, L.P_ETA1]
            e = wv[b, i, L.V_KX] + izeta * wv[b, i, L.V_KX2]
            if predictor:               # Y* = yₙ + (dt/2) E(yₙ)
                wv[b, i, L.V_XS] = x[b, i] + 0.5 * dt * e
                ws[b, i, L.S_WS] = omega[b, i] + 0.5 * dt * ew
            else:                       # Y* = yₙ + dt E(Y) + (dt/2) I(yₙ), Y = yₙ (Euler) or Y2 (midpoint)
                wv[b, i, L.V_XS] = x[b, i] + dt * e - 0.5 * dt * izeta * wv[b, i, L.V_V2]
                ws[b, i, L.S_WS] = omega[b, i] + dt * ew + 0.5 * dt * ws[b, i, L.S_E2W]
        else:
            e = wv[b, i, L.V_KV] + par[b, L.P_ETA1] * wv[b, i, L.V_VS] + wv[b, i, L.V_KX2]
            if predictor:
                wv[b, i, L.V_XS] = x[b, i]
                wv[b, i, L.V_VS] = v[b, i] + 0.5 * dt * e
                ws[b, i, L.S_WS] = omega[b, i] + 0.5 * dt * ew
                ws[b, i, L.S_MS] = spin[b, i] + 0.5 * dt * ws[b, i, L.S_NZ]
            else:
                wv[b, i, L.V_XS] = x[b, i] + 0.5 * dt * v[b, i]
                wv[b, i, L.V_VS] = v[b, i] + dt * e - 0.5 * dt * wv[b, i, L.V_V2]
                ws[b, i, L.S_WS] = omega[b, i] + dt * ew + 0.5 * dt * ws[b, i, L.S_E2W]
                ws[b, i, L.S_MS] = spin[b, i] + dt * ws[b, i, L.S_NZ] + 0.5 * dt * ws[b, i, L.S_M2]
    implicit_stage(x, wv, ws, par, b0, b1, n, closed, feats, serial)


@ti.func
def ars_stage(x: ti.template(), v: ti.template(), omega: ti.template(), spin: ti.template(), wv: ti.template(),
              ws: ti.template(), par: ti.template(), cells: ti.template(), b0, b1, s,
              closed: ti.template(), feats: ti.template(), serial: ti.template() = False):
    """`attempt_stage` of ARS(2,2,2)."""
    n = x.shape[1]
    for b, i in ti.ndrange((b0, b1), n):
        if s == 1:
            ws[b, i, L.S_M2] = ws[b, i, L.S_MS]
    evaluate_stage_lean(wv, ws, par, cells, b0, b1, n, closed, feats, serial)   # serial: `stage.evaluate_stage_lean`
    linear_bending(wv, par, L.V_XS, L.V_KX2, b0, b1, n, closed, feats)
    if ti.static(feats & L.F_OVERDAMPED):
        for b, i in ti.ndrange((b0, b1), n):     # I_ω(Y2), before the loop below overwrites S_WS
            if s == 1:
                ws[b, i, L.S_BR] = _twist_diffusion(ws, par, b, i, n, closed, feats)
    for b, i in ti.ndrange((b0, b1), n):
        dt = par[b, L.P_DT_TRY]
        vs = wv[b, i, L.V_VS]
        ew = _dilution(par, b, i, n, ws[b, i, L.S_WS], closed)
        if ti.static(feats & L.F_OVERDAMPED):
            # ẋ = f_x; I_x = −(A/h³)DᵀDx/(ζ⊥μ); I_ω = Δ_h ω/ζ_r
            izeta = 1.0 / par[b, L.P_ETA1]
            e = wv[b, i, L.V_KX] + izeta * wv[b, i, L.V_KX2]
            if s == 0:
                wv[b, i, L.V_E1] = e
                ws[b, i, L.S_E1W] = ew
                wv[b, i, L.V_XS] = x[b, i] + GAMMA * dt * e
                ws[b, i, L.S_WS] = omega[b, i] + GAMMA * dt * ew
            else:
                i2 = -izeta * wv[b, i, L.V_KX2]
                i2w = ws[b, i, L.S_BR]
                # the error estimate's stage-2 part: (1−δ)(E2 − E1) − γI2
                wv[b, i, L.V_V2] = (1.0 - DELTA) * (e - wv[b, i, L.V_E1]) - GAMMA * i2
                ws[b, i, L.S_E2W] = (1.0 - DELTA) * (ew - ws[b, i, L.S_E1W]) - GAMMA * i2w
                wv[b, i, L.V_XS] = x[b, i] + dt * (DELTA * wv[b, i, L.V_E1] + (1.0 - DELTA) * e + (1.0 - GAMMA) * i2)
                ws[b, i, L.S_WS] = omega[b, i] + dt * (DELTA * ws[b, i, L.S_E1W] + (1.0 - DELTA) * ew
                                                        + (1.0 - GAMMA) * i2w)
        else:
            e = wv[b, i, L.V_KV] + par[b, L.P_ETA1] * vs + wv[b, i, L.V_KX2]
            if s == 0:
                wv[b, i, L.V_E1] = e
                ws[b, i, L.S_E1W] = ew
                wv[b, i, L.V_XS] = x[b, i]
                wv[b, i, L.V_VS] = v[b, i] + GAMMA * dt * e
                ws[b, i, L.S_WS] = omega[b, i] + GAMMA * dt * ew
                ws[b, i, L.S_MS] = spin[b, i]
            else:
                wv[b, i, L.V_V2] = vs
                ws[b, i, L.S_E2W] = ew
                i2 = -wv[b, i, L.V_KX2] - par[b, L.P_ETA1] * vs
                i2w = _dminus_spin(ws, par, b, i, n, par[b, L.P_H], L.S_M2, closed, feats)
                wv[b, i, L.V_XS] = x[b, i] + dt * (1.0 - GAMMA) * vs
                wv[b, i, L.V_VS] = v[b, i] + dt * (DELTA * wv[b, i, L.V_E1] + (1.0 - DELTA) * e
                                                   + (1.0 - GAMMA) * i2)
                ws[b, i, L.S_WS] = omega[b, i] + dt * (DELTA * ws[b, i, L.S_E1W] + (1.0 - DELTA) * ew
                                                        + (1.0 - GAMMA) * i2w)
                ws[b, i, L.S_MS] = spin[b, i] + dt * (1.0 - GAMMA) * ws[b, i, L.S_KM]     # I_m(Y2) = f_m(Y2)
    for b in range(b0, b1):
        c = GAMMA if s == 0 else 1.0
        par[b, L.P_H] = par[b, L.P_H0] * ti.exp(par[b, L.P_R] * c * par[b, L.P_DT_TRY])
    implicit_stage(x, wv, ws, par, b0, b1, n, closed, feats, serial)
    if ti.static(closed):
        exact_total_twist(omega, ws, par, b0, b1, n, s)


@ti.func
def _twist_diffusion(ws: ti.template(), par: ti.template(), b, i, n, closed: ti.template(), feats: ti.template()):
    """Overdamped twist: (ω_{i+1} − 2ω_i + ω_{i−1})/(ζ_r h²) (0 at an open rod's held ends;
    at a clamped end the half cell's flux, as `_dminus_spin`, with m = ω_s/ζ_r)."""
    r = 0.0
    h = par[b, L.P_H]
    if ti.static(closed) or (i >= 1 and i <= n - 2):
        r = (ws[b, wrap(i + 1, n, closed), L.S_WS] - 2.0 * ws[b, i, L.S_WS]
             + ws[b, wrap(i - 1, n, closed), L.S_WS]) / (par[b, L.P_ZROT] * h * h)
    if ti.static(feats & L.F_ENDS):
        if i == 1 and par[b, L.P_TWC0] > 0.0:
            r = ((ws[b, 2, L.S_WS] - ws[b, 1, L.S_WS]) / (par[b, L.P_ZROT] * h) - par[b, L.P_DOM0]) / h
        if i == n - 2 and par[b, L.P_TWC1] > 0.0:
            r = (par[b, L.P_DOM1] - (ws[b, n - 2, L.S_WS] - ws[b, n - 3, L.S_WS]) / (par[b, L.P_ZROT] * h)) / h
    return r


@ti.func
def _dilution(par: ti.template(), b, i, n, w, closed: ti.template()):
    """−rω (growth thins the twist, paper eq. 13); 0 at an open rod's held ends."""
    r = 0.0
    if ti.static(closed) or (i >= 1 and i <= n - 2):
        r = -par[b, L.P_R] * w
    return r


@ti.func
def error_estimate(x: ti.template(), omega: ti.template(), ws: ti.template(), wv: ti.template(), par: ti.template(),
                   b0, b1, n, closed: ti.template(), feats: ti.template()):
    """The embedded error of the step relative to the step's own change, per rod
    (overdamped: dt[(1−δ)(E2 − E1) + γ(I3 − I2)] on positions and twist):
    err = max over (positions, twist) of RMS(error) / (rtol·RMS(change) + ATOL·scale),
    scale = L for positions and max|ω| + 2π/L for twist. For a mode changing at
    rate λ the ratio is about λ·dt/5, whatever its amplitude, so rtol bounds
    how far the fastest active motion may move within one step.
    Thermal runs have fixed steps: no estimate (err = 0)."""
    if ti.static(feats & L.F_THERMAL):
        for b in range(b0, b1):
            par[b, L.P_ERR] = 0.0
    else:
        _error_estimate(x, omega, ws, wv, par, b0, b1, n, closed, feats)


@ti.func
def _error_estimate(x: ti.template(), omega: ti.template(), ws: ti.template(), wv: ti.template(), par: ti.template(),
                    b0, b1, n, closed: ti.template(), feats: ti.template()):
    if ti.static(feats & L.F_OVERDAMPED):
        # the raw estimate holds I3 − I2 of the stiff ∂⁴, which amplifies grid-scale noise of the
        # positions by A/(ζh⁴); filter it through the stage matrix (Shampine's (I − τJ)⁻¹ filter):
        # the stiff, damped modes drop out and the resolved ones are kept
        linear_bending(wv, par, L.V_XS, L.V_KX2, b0, b1, n, closed, feats)        # I3 on positions
        for b, i in ti.ndrange((b0, b1), n):
            dt = par[b, L.P_DT_TRY]
            mu = node_mass(par[b, L.P_H], i, n, closed)
            ex = dt * (wv[b, i, L.V_V2] - GAMMA / par[b, L.P_ETA1] * wv[b, i, L.V_KX2])
            wv[b, i, L.V_B] = mu * par[b, L.P_ETA1] * ex
            ws[b, i, L.S_BR] = dt * (ws[b, i, L.S_E2W] + GAMMA * _twist_diffusion(ws, par, b, i, n, closed, feats))
        # …and without its part along the constraint: stretching the edges is what the position
        # projection removes, not an error of the motion (the mass-weighted velocity projection,
        # with the tangents and factored matrix `project_stage` left)
        ne = n if ti.static(closed) else n - 1
        for b, j in ti.ndrange((b0, b1), ne):
            de = wv[b, wrap(j + 1, n, closed), L.V_B] - wv[b, j, L.V_B]
            ws[b, j, L.S_RHS] = -wv[b, j, L.V_T].dot(de) * par[b, L.P_IH] / par[b, L.P_ETA1]
        for b in range(b0, b1):
            solve_lean(ws, par, b, n, closed)
        for b, i in ti.ndrange((b0, b1), n):
            wv[b, i, L.V_B] += constraint_force(wv, ws, b, i, n, closed) * par[b, L.P_ETA1]
            if ti.static(feats & L.F_ENDS):
                wv[b, i, L.V_B] *= free_factor(par, b, i, n, feats)      # a held node does not move
        for _ in ti.static(range(2)):      # twice: the embedded first-order solution is not L-stable
            for b in range(b0, b1):
                BD.solve(ws, wv, L.V_B, b, n, L.S_XD, L.S_XL1, L.S_XL2)
                BD.solve(ws, ws, L.S_BR, b, n, L.S_WD, L.S_WL1, L.S_WL2)
                if ti.static(closed):
                    BD.correct_cyclic(ws, par, wv, L.V_B, b, n, L.S_XZ, L.P_XC)
                    BD.correct_cyclic(ws, par, ws, L.S_BR, b, n, L.S_WZ, L.P_WC)
            if ti.static(_ == 0):
                for b, i in ti.ndrange((b0, b1), n):
                    wv[b, i, L.V_B] *= node_mass(par[b, L.P_H], i, n, closed) * par[b, L.P_ETA1]
    for b in range(b0, b1):
        dt = par[b, L.P_DT_TRY]
        h = par[b, L.P_H]
        sx = 0.0
        sw = 0.0
        dx = 0.0
        dw = 0.0
        wmax = 0.0
        for i in range(n):
            ex = ti.Vector([0.0, 0.0, 0.0])
            ew = 0.0
            if ti.static(feats & L.F_OVERDAMPED):
                ex = wv[b, i, L.V_B]
                ew = ws[b, i, L.S_BR]
            else:
                ex = GAMMA * dt * (wv[b, i, L.V_VS] - wv[b, i, L.V_V2])
                ew = dt * ((1.0 - DELTA) * (ws[b, i, L.S_E2W] - ws[b, i, L.S_E1W])
                           + GAMMA * (_dminus_spin(ws, par, b, i, n, h, L.S_MS, closed, feats)
                                      - _dminus_spin(ws, par, b, i, n, h, L.S_M2, closed, feats)))
            sx += ex.dot(ex)
            cx = wv[b, i, L.V_XS] - x[b, i]
            dx += cx.dot(cx)
            sw += ew * ew
            dw += (ws[b, i, L.S_WS] - omega[b, i]) ** 2
            wmax = ti.max(wmax, ti.abs(ws[b, i, L.S_WS]))
        ne = n if ti.static(closed) else n - 1
        length = ne * h
        rtol = par[b, L.P_RTOL]
        err = 0.0
        if rtol > 0.0:
            wscale = wmax + 2.0 * ti.math.pi / length
            ax = par[b, L.P_ATOL] * length * ti.sqrt(ti.cast(n, ti.f64))
            aw = par[b, L.P_ATOL] * wscale * ti.sqrt(ti.cast(n, ti.f64))
            err = ti.max(ti.sqrt(sx) / (rtol * ti.sqrt(dx) + ax), ti.sqrt(sw) / (rtol * ti.sqrt(dw) + aw))
            if par[b, L.P_ECHECK] > 0.0:
                par[b, L.P_E1] = stage_energy(wv, ws, par, b, n, closed, feats)
        par[b, L.P_ERR] = err


@ti.func
def finish_attempt(x: ti.template(), v: ti.template(), omega: ti.template(), spin: ti.template(), wv: ti.template(),
                   ws: ti.template(), par: ti.template(), b0, b1, t_target, feats: ti.template()):
    """Accept (commit the state, advance t and h) or reject; choose the next step."""
    n = x.shape[1]
    for b in range(b0, b1):
        if par[b, L.P_ACTIVE] > 0.0:
            err = par[b, L.P_ERR]
            dt = par[b, L.P_DT_TRY]
            adaptive = par[b, L.P_RTOL] > 0.0
            ok = err <= 1.0                      # False for NaN
            rise = False
            if adaptive and par[b, L.P_ECHECK] > 0.0:
                e0 = par[b, L.P_E0]
                # a rise beyond round-off, or beyond rtol × what the last step dissipated (the
                # scheme is not exactly energy-monotone while the rod moves fast)
                allow = par[b, L.P_ERISE] * ti.abs(e0) + par[b, L.P_RTOL] * par[b, L.P_EDROP]
                rise = not (par[b, L.P_E1] <= e0 + allow + 1e-300)
            if rise:
                ok = False
                par[b, L.P_DT_CEIL] = CEIL_DROP * dt
            if not adaptive:
                ok = True
            par[b, L.P_ACCEPT] = 1.0 if ok else 0.0
            fac = SHRINK_MIN                     # a NaN or huge error: shrink hard
            if err <= 1e-30:
                fac = GROW_MAX
            elif err <= 1e30:
                fac = SAFETY / ti.sqrt(err)
            if ok:
                if par[b, L.P_CLIP] > 0.0:
                    par[b, L.P_T] = t_target if dt >= t_target - par[b, L.P_T] else par[b, L.P_T] + dt
                else:
                    par[b, L.P_T] = par[b, L.P_T] + dt
                # par[P_H] already holds h(t + dt)
                par[b, L.P_NACC] += 1.0
                par[b, L.P_EDROP] = ti.max(par[b, L.P_E0] - par[b, L.P_E1], 0.0)
                if adaptive:
                    par[b, L.P_DT_CEIL] = ti.min(par[b, L.P_DT_CEIL] * CEIL_RELAX, par[b, L.P_DT_MAX])
                    new = dt * ti.min(ti.max(fac, SHRINK_MIN), GROW_MAX)
                    if par[b, L.P_CLIP] > 0.0:
                        new = ti.max(new, par[b, L.P_DT])    # a shortened last step says nothing against the step
                    par[b, L.P_DT] = ti.min(new, par[b, L.P_DT_MAX])
            else:
                par[b, L.P_H] = par[b, L.P_H0]
                par[b, L.P_NREJ] += 1.0
                par[b, L.P_DT] = dt * ti.min(ti.max(fac, SHRINK_MIN), 0.5)
                if rise:
                    par[b, L.P_DT] = ti.min(par[b, L.P_DT], CEIL_DROP * dt)
                if par[b, L.P_DT] < par[b, L.P_DT_MIN]:
                    par[b, L.P_FAIL] = 1.0
        else:
            par[b, L.P_ACCEPT] = 0.0
            par[b, L.P_H] = par[b, L.P_H0]
    for b, i in ti.ndrange((b0, b1), n):
        if par[b, L.P_ACCEPT] > 0.0:
            if ti.static(feats & L.F_OVERDAMPED):        # no velocity state: keep the step's mean velocity
                v[b, i] = (wv[b, i, L.V_XS] - x[b, i]) / par[b, L.P_DT_TRY]
            else:
                v[b, i] = wv[b, i, L.V_VS]
            x[b, i] = wv[b, i, L.V_XS]
            omega[b, i] = ws[b, i, L.S_WS]
            spin[b, i] = ws[b, i, L.S_MS]


# -- kernels ------------------------------------------------------------------------------

@ti.func
def attempts(x: ti.template(), v: ti.template(), omega: ti.template(), spin: ti.template(), wv: ti.template(),
             ws: ti.template(), par: ti.template(), cells: ti.template(), b, t_target, max_attempts,
             closed: ti.template(), feats: ti.template()):
    """Rod b to t_target (or max_attempts attempts), loops serial."""
    k = 0
    while par[b, L.P_T] < t_target and k < max_attempts and par[b, L.P_FAIL] == 0.0:
        attempt_begin(x, v, omega, spin, wv, ws, par, b, b + 1, t_target, closed, feats)
        nst = 2
        if ti.static((feats & L.F_THERMAL) and not (feats & L.F_TMID)):
            nst = 1
        for s in range(nst):
            attempt_stage(x, v, omega, spin, wv, ws, par, cells, b, b + 1, s, closed, feats, True)
        error_estimate(x, omega, ws, wv, par, b, b + 1, x.shape[1], closed, feats)
        finish_attempt(x, v, omega, spin, wv, ws, par, b, b + 1, t_target, feats)
        k += 1


@ti.func
def clock(par: ti.template()):
    """The batch's time (its rods' least t), or NaN once a rod failed (its
    step fell below P_DT_MIN): what `advance_serial` and `advance_rods` return."""
    t = par[0, L.P_T]
    failed = False
    ti.loop_config(serialize=True)
    for b in range(par.shape[0]):
        t = ti.min(t, par[b, L.P_T])
        if par[b, L.P_FAIL] != 0.0:
            failed = True
    if failed:
        t = ti.math.nan
    return t


@ti.kernel
def advance_serial(x: VEC2, v: VEC2, omega: SCA2, spin: SCA2, wv: VEC3, ws: SCA3, par: SCA2, cells: INT2,
                   t_target: ti.f64, max_attempts: ti.i32, closed: ti.template(), feats: ti.template()) -> ti.f64:
    """Every rod to t_target (or max_attempts attempts each), every loop serial; returns `clock`."""
    ti.loop_config(serialize=True)
    for b in range(x.shape[0]):
        attempts(x, v, omega, spin, wv, ws, par, cells, b, t_target, max_attempts, closed, feats)
    return clock(par)


@ti.kernel
def advance_rods(x: VEC2, v: VEC2, omega: SCA2, spin: SCA2, wv: VEC3, ws: SCA3, par: SCA2, cells: INT2,
                 t_target: ti.f64, max_attempts: ti.i32, closed: ti.template(), feats: ti.template()) -> ti.f64:
    """The same with rods in parallel (one thread per rod, each with its own step)."""
    for b in range(x.shape[0]):
        attempts(x, v, omega, spin, wv, ws, par, cells, b, t_target, max_attempts, closed, feats)
    return clock(par)


@ti.kernel
def begin_parallel(x: VEC2, v: VEC2, omega: SCA2, spin: SCA2, wv: VEC3, ws: SCA3, par: SCA2, t_target: ti.f64,
                   closed: ti.template(), feats: ti.template()):
    """Parallel path (GPUs, very large rods): loops over (rod, node) in parallel,
    one banded solve per rod. An attempt is begin, stage 0, stage 1, finish."""
    attempt_begin(x, v, omega, spin, wv, ws, par, 0, x.shape[0], t_target, closed, feats)


@ti.kernel
def stage_parallel(x: VEC2, v: VEC2, omega: SCA2, spin: SCA2, wv: VEC3, ws: SCA3, par: SCA2, cells: INT2,
                   s: ti.i32, closed: ti.template(), feats: ti.template()):
    attempt_stage(x, v, omega, spin, wv, ws, par, cells, 0, x.shape[0], s, closed, feats)


@ti.kernel
def finish_parallel(x: VEC2, v: VEC2, omega: SCA2, spin: SCA2, wv: VEC3, ws: SCA3, par: SCA2,
                    t_target: ti.f64, closed: ti.template(), feats: ti.template()) -> ti.i32:
    """Estimate the error, commit the attempts; returns the number of rods still short of t_target."""
    error_estimate(x, omega, ws, wv, par, 0, x.shape[0], x.shape[1], closed, feats)
    finish_attempt(x, v, omega, spin, wv, ws, par, 0, x.shape[0], t_target, feats)
    left = 0
    for b in range(x.shape[0]):
        if par[b, L.P_T] < t_target and par[b, L.P_FAIL] == 0.0:
            left += 1
    return left
