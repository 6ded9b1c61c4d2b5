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

import taichi as ti

from .. import curvature
from .. import layout
from .. import thermal
from .arrays import INT2, SCA2, SCA3, VEC2, VEC3
from .imex_control import begin_attempt, error_estimate, finish_attempt, stage_energy
from .imex_terms import (DELTA, GAMMA, dilution, dminus_spin, exact_total_twist, implicit_stage, linear_bending,
                         start_frames, twist_diffusion)
from .stage import held_velocity, load_stage
from .stage_lean import evaluate_stage_lean
from ..tridiagonal import is_held


@ti.func
def attempt_begin(x: ti.template(), v: ti.template(), omega: ti.template(), spin: ti.template(), wv: ti.template(),
                  ws: ti.template(), par: ti.template(), b0, b1, t_target, closed: ti.template(),
                  feats: ti.template()):
    """Start an ARS(2,2,2) attempt: choose its step, load yₙ into the stage slots."""
    n = x.shape[1]
    begin_attempt(x, v, omega, spin, par, b0, b1, t_target, closed, feats)
    start_frames(x, wv, ws, b0, b1, n, closed)
    if ti.static(feats & layout.F_THERMAL):
        thermal.draw_noise(wv, ws, par, b0, b1, n, closed, feats)
    for b, i in ti.ndrange((b0, b1), n):
        wv[b, i, layout.V_XS] = x[b, i]
        wv[b, i, layout.V_VS] = v[b, i]
        ws[b, i, layout.S_WS] = omega[b, i]
        ws[b, i, layout.S_MS] = spin[b, i]
        if ti.static(feats & layout.F_ENDS and not (feats & layout.F_OVERDAMPED)):
            if is_held(par, b, i, n):                    # a held node moves with its end (0: it stays)
                wv[b, i, layout.V_VS] = held_velocity(par, b, i, n)
    for b in range(b0, b1):
        if par[b, layout.P_ECHECK] > 0.0 and par[b, layout.P_RTOL] > 0.0:
            par[b, layout.P_E0] = stage_energy(wv, ws, par, b, n, closed, feats)
        if ti.static(feats & layout.F_CURVED):
            par[b, layout.P_THS] = 0.0


@ti.func
def edge0_angle(ws: ti.template(), par: ti.template(), b0, b1, s, explicit_weights: ti.template(),
                feats: ti.template()):
    """F_CURVED: edge 0's material angle θ̇_0 = m_0 by the explicit part of the
    step's scheme, from the spin of the stage just evaluated: the angle at the
    next stage (P_THS) and over the step (P_THA). ARS (`explicit_weights`
    False): Y2 at γdt, θ = dt[δ m(yₙ) + (1−δ) m(Y2)]; thermal: the midpoint's
    half step, or Euler's one."""
    for b in range(b0, b1):
        dt = par[b, layout.P_DT_TRY]
        m = curvature.edge0_spin(ws, par, b, feats)
        if ti.static(explicit_weights):
            if ti.static(feats & layout.F_TMID):
                if s == 0:
                    par[b, layout.P_THS] = 0.5 * dt * m
                else:
                    par[b, layout.P_THA] = dt * m
            else:
                par[b, layout.P_THA] = dt * m
        else:
            if s == 0:
                par[b, layout.P_THM] = m
                par[b, layout.P_THS] = GAMMA * dt * m
            else:
                par[b, layout.P_THA] = dt * (DELTA * par[b, layout.P_THM] + (1.0 - DELTA) * m)


@ti.func
def attempt_stage(x: ti.template(), v: ti.template(), omega: ti.template(), spin: ti.template(), wv: ti.template(),
                  ws: ti.template(), par: ti.template(), cells: ti.template(), b0, b1, s,
                  closed: ti.template(), feats: ti.template(), serial: ti.template() = False, evaluate_only=0):
    """Stage s of the attempt (s = 0: at yₙ, s = 1: at Y2): f there, E = f − I,
    the next stage's base Y*, and its implicit solve:
      s = 0:  Y* = yₙ + γdt E(yₙ)                                   → Y2,
      s = 1:  Y* = yₙ + dt[δE(yₙ) + (1−δ)E(Y2) + (1−γ)I(Y2)]        → Y3 = yₙ₊₁.
    E_x = 0 (ẋ = v is implicit) and E_m = 0 (the twist waves are); the
    geometric twist is not a rate here but the exact change of each implicit
    stage (`geometric_twist`), so the explicit twist rate left is the dilution −rω.
    Thermal runs (F_THERMAL) take the scheme of `thermal_stage` instead (one stage, or two with F_TMID).
    `evaluate_only` (serial loops only, a run-time value): f at the loaded
    state and nothing else (`Simulation.snapshots`' evaluation through the
    step's own kernel and the one inlined copy of the right-hand side)."""
    if ti.static(feats & layout.F_THERMAL):
        thermal_stage(x, v, omega, spin, wv, ws, par, cells, b0, b1, s, closed, feats, serial, evaluate_only)
    else:
        ars_stage(x, v, omega, spin, wv, ws, par, cells, b0, b1, s, closed, feats, serial, evaluate_only)


@ti.func
def thermal_stage(x: ti.template(), v: ti.template(), omega: ti.template(), spin: ti.template(), wv: ti.template(),
                  ws: ti.template(), par: ti.template(), cells: ti.template(), b0, b1, s, closed: ti.template(),
                  feats: ti.template(), serial: ti.template() = False, evaluate_only=0):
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
    evaluate_stage_lean(wv, ws, par, cells, b0, b1, x.shape[1], closed, feats, serial)
    if ti.static(serial):
        if evaluate_only == 0:
            _thermal_update(x, v, omega, spin, wv, ws, par, b0, b1, s, closed, feats, serial)
    else:
        _thermal_update(x, v, omega, spin, wv, ws, par, b0, b1, s, closed, feats, serial)


@ti.func
def _thermal_update(x: ti.template(), v: ti.template(), omega: ti.template(), spin: ti.template(), wv: ti.template(),
                    ws: ti.template(), par: ti.template(), b0, b1, s, closed: ti.template(), feats: ti.template(),
                    serial: ti.template()):
    """`thermal_stage` after its evaluation: the stage's base and its implicit solve."""
    n = x.shape[1]
    linear_bending(wv, par, layout.V_XS, layout.V_KX2, b0, b1, n, closed, feats)
    if ti.static(feats & layout.F_CURVED):
        edge0_angle(ws, par, b0, b1, s, True, feats)
    for b, i in ti.ndrange((b0, b1), n):         # I_ω (and the random twist), before S_WS, S_MS change
        if ti.static(feats & layout.F_OVERDAMPED):
            if s == 0:
                ws[b, i, layout.S_BR] = twist_diffusion(ws, par, b, i, n, closed, feats)
            ws[b, i, layout.S_E1W] = thermal.dminus_noise(ws, par, b, i, n, closed)
        else:
            if s == 0:
                ws[b, i, layout.S_BR] = dminus_spin(ws, par, b, i, n, par[b, layout.P_H], layout.S_MS, closed, feats)
            ws[b, i, layout.S_E1W] = 0.0
    for b, i in ti.ndrange((b0, b1), n):
        dt = par[b, layout.P_DT_TRY]
        ew = dilution(par, b, i, n, ws[b, i, layout.S_WS], closed) + ws[b, i, layout.S_E1W]
        tq = 0.0                    # the rest curvature's moment: explicit (inertial: in ṁ; overdamped: in ω̇)
        if ti.static(feats & layout.F_CURVED):
            if ti.static(feats & layout.F_OVERDAMPED):
                ew += curvature.overdamped_twist_rate(ws, par, b, i, n, closed)
            else:
                tq = ws[b, i, layout.S_TQ]
        # at yₙ keep I(yₙ) for the final stage (with minus signs: V_V2 = −I_x or −I_v):
        # S_E2W = I_ω(yₙ), S_M2 = I_m(yₙ)
        if s == 0:
            if ti.static(feats & layout.F_OVERDAMPED):
                wv[b, i, layout.V_V2] = wv[b, i, layout.V_KX2]                              # I_x = −V_KX2/ζ
            else:
                wv[b, i, layout.V_V2] = wv[b, i, layout.V_KX2] + par[b, layout.P_ETA1] * wv[b, i, layout.V_VS]
                ws[b, i, layout.S_M2] = ws[b, i, layout.S_KM]
            ws[b, i, layout.S_E2W] = ws[b, i, layout.S_BR]
        predictor = False
        if ti.static(feats & layout.F_TMID):
            predictor = s == 0
        if ti.static(feats & layout.F_OVERDAMPED):
            izeta = 1.0 / par[b, layout.P_ETA1]
            e = wv[b, i, layout.V_KX] + izeta * wv[b, i, layout.V_KX2]
            if predictor:               # Y* = yₙ + (dt/2) E(yₙ)
                wv[b, i, layout.V_XS] = x[b, i] + 0.5 * dt * e
                ws[b, i, layout.S_WS] = omega[b, i] + 0.5 * dt * ew
            else:                       # Y* = yₙ + dt E(Y) + (dt/2) I(yₙ), Y = yₙ (Euler) or Y2 (midpoint)
                wv[b, i, layout.V_XS] = x[b, i] + dt * e - 0.5 * dt * izeta * wv[b, i, layout.V_V2]
                ws[b, i, layout.S_WS] = omega[b, i] + dt * ew + 0.5 * dt * ws[b, i, layout.S_E2W]
        else:
            e = wv[b, i, layout.V_KV] + par[b, layout.P_ETA1] * wv[b, i, layout.V_VS] + wv[b, i, layout.V_KX2]
            if predictor:
                wv[b, i, layout.V_XS] = x[b, i]
                wv[b, i, layout.V_VS] = v[b, i] + 0.5 * dt * e
                ws[b, i, layout.S_WS] = omega[b, i] + 0.5 * dt * ew
                ws[b, i, layout.S_MS] = spin[b, i] + 0.5 * dt * (ws[b, i, layout.S_NZ] + tq)
            else:
                wv[b, i, layout.V_XS] = x[b, i] + 0.5 * dt * v[b, i]
                wv[b, i, layout.V_VS] = v[b, i] + dt * e - 0.5 * dt * wv[b, i, layout.V_V2]
                ws[b, i, layout.S_WS] = omega[b, i] + dt * ew + 0.5 * dt * ws[b, i, layout.S_E2W]
                ws[b, i, layout.S_MS] = spin[b, i] + dt * (ws[b, i, layout.S_NZ] + tq) + 0.5 * dt * ws[b, i, layout.S_M2]
    implicit_stage(x, wv, ws, par, b0, b1, n, closed, feats, serial)


@ti.func
def ars_stage(x: ti.template(), v: ti.template(), omega: ti.template(), spin: ti.template(), wv: ti.template(),
              ws: ti.template(), par: ti.template(), cells: ti.template(), b0, b1, s,
              closed: ti.template(), feats: ti.template(), serial: ti.template() = False, evaluate_only=0):
    """`attempt_stage` of ARS(2,2,2)."""
    n = x.shape[1]
    for b, i in ti.ndrange((b0, b1), n):
        if s == 1:
            ws[b, i, layout.S_M2] = ws[b, i, layout.S_MS]
    evaluate_stage_lean(wv, ws, par, cells, b0, b1, n, closed, feats, serial)   # serial: `stage.evaluate_stage_lean`
    if ti.static(serial):
        if evaluate_only == 0:
            _ars_update(x, v, omega, spin, wv, ws, par, b0, b1, s, closed, feats, serial)
    else:
        _ars_update(x, v, omega, spin, wv, ws, par, b0, b1, s, closed, feats, serial)


@ti.func
def _ars_update(x: ti.template(), v: ti.template(), omega: ti.template(), spin: ti.template(), wv: ti.template(),
                ws: ti.template(), par: ti.template(), b0, b1, s, closed: ti.template(), feats: ti.template(),
                serial: ti.template()):
    """`ars_stage` after its evaluation: E = f − I, the next stage's base and its implicit solve."""
    n = x.shape[1]
    linear_bending(wv, par, layout.V_XS, layout.V_KX2, b0, b1, n, closed, feats)
    if ti.static(feats & layout.F_CURVED):
        edge0_angle(ws, par, b0, b1, s, False, feats)
    if ti.static(feats & layout.F_OVERDAMPED):
        for b, i in ti.ndrange((b0, b1), n):     # I_ω(Y2), before the loop below overwrites S_WS
            if s == 1:
                ws[b, i, layout.S_BR] = twist_diffusion(ws, par, b, i, n, closed, feats)
    for b, i in ti.ndrange((b0, b1), n):
        dt = par[b, layout.P_DT_TRY]
        vs = wv[b, i, layout.V_VS]
        ew = dilution(par, b, i, n, ws[b, i, layout.S_WS], closed)
        tq = 0.0                    # the rest curvature's moment: explicit (inertial: E_m; overdamped: in E_ω)
        if ti.static(feats & layout.F_CURVED):
            if ti.static(feats & layout.F_OVERDAMPED):
                ew += curvature.overdamped_twist_rate(ws, par, b, i, n, closed)
            else:
                tq = ws[b, i, layout.S_TQ]
        if ti.static(feats & layout.F_OVERDAMPED):
            # ẋ = f_x; I_x = −(A/h³)DᵀDx/(ζ⊥μ); I_ω = Δ_h ω/ζ_r
            izeta = 1.0 / par[b, layout.P_ETA1]
            e = wv[b, i, layout.V_KX] + izeta * wv[b, i, layout.V_KX2]
            if s == 0:
                wv[b, i, layout.V_E1] = e
                ws[b, i, layout.S_E1W] = ew
                wv[b, i, layout.V_XS] = x[b, i] + GAMMA * dt * e
                ws[b, i, layout.S_WS] = omega[b, i] + GAMMA * dt * ew
            else:
                i2 = -izeta * wv[b, i, layout.V_KX2]
                i2w = ws[b, i, layout.S_BR]
                # the error estimate's stage-2 part: (1−δ)(E2 − E1) − γI2
                wv[b, i, layout.V_V2] = (1.0 - DELTA) * (e - wv[b, i, layout.V_E1]) - GAMMA * i2
                ws[b, i, layout.S_E2W] = (1.0 - DELTA) * (ew - ws[b, i, layout.S_E1W]) - GAMMA * i2w
                wv[b, i, layout.V_XS] = x[b, i] + dt * (DELTA * wv[b, i, layout.V_E1] + (1.0 - DELTA) * e + (1.0 - GAMMA) * i2)
                ws[b, i, layout.S_WS] = omega[b, i] + dt * (DELTA * ws[b, i, layout.S_E1W] + (1.0 - DELTA) * ew
                                                        + (1.0 - GAMMA) * i2w)
        else:
            e = wv[b, i, layout.V_KV] + par[b, layout.P_ETA1] * vs + wv[b, i, layout.V_KX2]
            if s == 0:
                wv[b, i, layout.V_E1] = e
                ws[b, i, layout.S_E1W] = ew
                wv[b, i, layout.V_XS] = x[b, i]
                wv[b, i, layout.V_VS] = v[b, i] + GAMMA * dt * e
                ws[b, i, layout.S_WS] = omega[b, i] + GAMMA * dt * ew
                ws[b, i, layout.S_MS] = spin[b, i]
                if ti.static(feats & layout.F_CURVED):
                    ws[b, i, layout.S_E1M] = tq
                    ws[b, i, layout.S_MS] = spin[b, i] + GAMMA * dt * tq
            else:
                wv[b, i, layout.V_V2] = vs
                ws[b, i, layout.S_E2W] = ew
                i2 = -wv[b, i, layout.V_KX2] - par[b, layout.P_ETA1] * vs
                i2w = dminus_spin(ws, par, b, i, n, par[b, layout.P_H], layout.S_M2, closed, feats)
                wv[b, i, layout.V_XS] = x[b, i] + dt * (1.0 - GAMMA) * vs
                wv[b, i, layout.V_VS] = v[b, i] + dt * (DELTA * wv[b, i, layout.V_E1] + (1.0 - DELTA) * e
                                                   + (1.0 - GAMMA) * i2)
                ws[b, i, layout.S_WS] = omega[b, i] + dt * (DELTA * ws[b, i, layout.S_E1W] + (1.0 - DELTA) * ew
                                                        + (1.0 - GAMMA) * i2w)
                ws[b, i, layout.S_MS] = spin[b, i] + dt * (1.0 - GAMMA) * ws[b, i, layout.S_KM]     # I_m(Y2) = f_m(Y2)
                if ti.static(feats & layout.F_CURVED):
                    ws[b, i, layout.S_MS] += dt * (DELTA * ws[b, i, layout.S_E1M] + (1.0 - DELTA) * tq)
    for b in range(b0, b1):
        c = GAMMA if s == 0 else 1.0
        par[b, layout.P_H] = par[b, layout.P_H0] * ti.exp(par[b, layout.P_R] * c * par[b, layout.P_DT_TRY])
    implicit_stage(x, wv, ws, par, b0, b1, n, closed, feats, serial)
    if ti.static(closed):
        exact_total_twist(omega, ws, par, b0, b1, n, s)


# -- kernels ------------------------------------------------------------------------------

@ti.func
def attempts(x: ti.template(), v: ti.template(), omega: ti.template(), spin: ti.template(), wv: ti.template(),
             ws: ti.template(), par: ti.template(), cells: ti.template(), b, t_target, max_attempts,
             closed: ti.template(), feats: ti.template()):
    """Rod b to t_target (or max_attempts attempts), loops serial.

    max_attempts < 0: no step, the evaluation at the current state only (the
    state loaded into the stage slots, f there through the stage's own call
    of the right-hand side, ẋ into v: overdamped, the velocity field; inertial, v
    itself): what `Simulation.snapshots` reads, without a kernel of its own."""
    n = x.shape[1]
    k = 0
    evaluate_only = 0
    if max_attempts < 0:
        evaluate_only = 1
    while (par[b, layout.P_T] < t_target and k < max_attempts and par[b, layout.P_FAIL] == 0.0) \
            or (evaluate_only == 1 and k == 0):
        nst = 2
        if ti.static((feats & layout.F_THERMAL) and not (feats & layout.F_TMID)):
            nst = 1
        if evaluate_only == 1:
            load_stage(x, v, omega, spin, wv, ws, b, b + 1, n, 0.0, 1, True)
            nst = 1
        else:
            attempt_begin(x, v, omega, spin, wv, ws, par, b, b + 1, t_target, closed, feats)
        for s in range(nst):
            attempt_stage(x, v, omega, spin, wv, ws, par, cells, b, b + 1, s, closed, feats, True, evaluate_only)
        if evaluate_only == 0:
            error_estimate(x, omega, ws, wv, par, b, b + 1, n, closed, feats)
            finish_attempt(x, v, omega, spin, wv, ws, par, b, b + 1, t_target, feats)
        k += 1
    if evaluate_only == 1:
        for i in range(n):
            v[b, i] = wv[b, i, layout.V_KX]


@ti.func
def clock(par: ti.template()):
    """The batch's time (its rods' least t), or NaN once a rod failed (its
    step fell below P_DT_MIN): what `advance_serial` and `advance_rods` return."""
    t = par[0, layout.P_T]
    failed = False
    ti.loop_config(serialize=True)
    for b in range(par.shape[0]):
        t = ti.min(t, par[b, layout.P_T])
        if par[b, layout.P_FAIL] != 0.0:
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
        if par[b, layout.P_T] < t_target and par[b, layout.P_FAIL] == 0.0:
            left += 1
    return left
