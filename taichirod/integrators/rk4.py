"""Classical RK4 time stepping of the viscous Kirchhoff rod (paper section 5):
the paper's method and the reference path, kept bit-for-bit.

Each of the four stages evaluates the full right-hand side (`stage`). After
the four stages the state is advanced, h ← h e^{r dt}, and positions (one
Newton step) and velocities are projected back onto the constraint.

Kernels come in two flavours: `advance_serial` runs n steps in one launch
with every loop serial (fastest on CPUs for small and medium rods: a parallel
loop costs ~0.1 ms to launch there); `stage_parallel` + `finish_parallel`
make one step in five launches with parallel loops over (rod, node) (GPUs,
very large rods).

Ends ([ends], compiled in only with `layout.F_ENDS`, so the default kernels
are unchanged): held nodes have inverse mass 0 in the tension solve, the
acceleration and both projections; the applied end forces are in q; the
twist keeps ω = ω0 + M/C at a free or pinned end and the clamp's spin Ω on a
clamped or turned end's edge. Each step uses the clamp's mean spin over the
step, (Θ(t + dt) − Θ(t))/dt, a constant that RK4 integrates exactly, so the
turns imposed are exact; the rod time P_T is kept for it.
"""

import taichi as ti

from .. import curvature
from .. import layout
from ..tridiagonal import is_held
from .arrays import INT2, SCA2, SCA3, VEC2, VEC3
from .stage import evaluate_stage, held_velocity, load_stage, project_state, set_clamp_spin, set_clamp_velocity


@ti.func
def rk4_stage(x: ti.template(), v: ti.template(), omega: ti.template(), spin: ti.template(), wv: ti.template(), ws: ti.template(), par: ti.template(), cells: ti.template(), dt, s, b0, b1, closed: ti.template(), feats: ti.template()):
    """Stage s (0..3) of classical RK4 for rods b0..b1−1:
    k_s = f(y + c_s dt k_{s−1}), acc += w_s k_s."""
    n = x.shape[1]
    c = 0.0
    w = 1.0 / 6.0
    if s == 1 or s == 2:
        c = 0.5
        w = 2.0 / 6.0
    elif s == 3:
        c = 1.0
    first = s == 0
    if ti.static(feats & layout.F_ENDS):
        if first:
            for b in range(b0, b1):
                set_clamp_spin(par, b, par[b, layout.P_T], dt)
                set_clamp_velocity(par, b, par[b, layout.P_T], dt)
            for b, i in ti.ndrange((b0, b1), n):       # a held node moves with its end (0: it stays)
                if is_held(par, b, i, n):
                    v[b, i] = held_velocity(par, b, i, n)
    if ti.static(feats & layout.F_CURVED):       # edge 0's material angle: θ_s = θₙ + c dt m_0 of the last stage
        for b in range(b0, b1):
            par[b, layout.P_THS] = 0.0 if first else c * dt * curvature.edge0_spin(ws, par, b, feats)
    load_stage(x, v, omega, spin, wv, ws, b0, b1, n, c * dt, first)
    evaluate_stage(wv, ws, par, cells, b0, b1, n, c * dt, closed, feats)
    if ti.static(feats & layout.F_CURVED):       # … and its step, Σ w_s dt m_0 of the stages
        for b in range(b0, b1):
            keep = 0.0 if first else 1.0
            par[b, layout.P_THA] = keep * par[b, layout.P_THA] + w * dt * curvature.edge0_spin(ws, par, b, feats)
    for b, i in ti.ndrange((b0, b1), n):
        keep = 0.0 if first else 1.0
        wv[b, i, layout.V_AX] = keep * wv[b, i, layout.V_AX] + w * wv[b, i, layout.V_KX]
        wv[b, i, layout.V_AV] = keep * wv[b, i, layout.V_AV] + w * wv[b, i, layout.V_KV]
        ws[b, i, layout.S_AW] = keep * ws[b, i, layout.S_AW] + w * ws[b, i, layout.S_KW]
        ws[b, i, layout.S_AM] = keep * ws[b, i, layout.S_AM] + w * ws[b, i, layout.S_KM]


@ti.func
def rk4_finish(x: ti.template(), v: ti.template(), omega: ti.template(), spin: ti.template(), wv: ti.template(), ws: ti.template(), par: ti.template(), dt, b0, b1, closed: ti.template(),
               feats: ti.template() = 0):
    n = x.shape[1]
    for b, i in ti.ndrange((b0, b1), n):
        x[b, i] += dt * wv[b, i, layout.V_AX]
        v[b, i] += dt * wv[b, i, layout.V_AV]
        omega[b, i] += dt * ws[b, i, layout.S_AW]
        spin[b, i] += dt * ws[b, i, layout.S_AM]
    for b in range(b0, b1):
        par[b, layout.P_H] *= ti.exp(par[b, layout.P_R] * dt)
    if ti.static(feats & layout.F_ENDS and not closed):
        for b in range(b0, b1):
            par[b, layout.P_T] += dt
            # the ends' twist as the step held it: ω0 + M/C at a free or pinned end, the clamp's spin
            # on a clamped or turned end's edge
            if par[b, layout.P_TWC0] > 0.0:
                spin[b, 0] = par[b, layout.P_DOM0]
            else:
                omega[b, 0] = par[b, layout.P_WEND0]
            if par[b, layout.P_TWC1] > 0.0:
                spin[b, n - 2] = par[b, layout.P_DOM1]
            else:
                omega[b, n - 1] = par[b, layout.P_WEND1]
    project_state(x, v, omega, wv, ws, par, b0, b1, n, closed, feats)
    if ti.static(feats & layout.F_CURVED):
        for b in range(b0, b1):
            curvature.commit_edge0(x, par, b)


@ti.kernel
def advance_serial(x: VEC2, v: VEC2, omega: SCA2, spin: SCA2, wv: VEC3, ws: SCA3, par: SCA2, cells: INT2,
                   dt: ti.f64, nsteps: ti.i32, closed: ti.template(), feats: ti.template()):
    """n RK4 steps in one launch, every loop serial."""
    ti.loop_config(serialize=True)
    for _ in range(nsteps):
        for s in range(4):
            rk4_stage(x, v, omega, spin, wv, ws, par, cells, dt, s, 0, x.shape[0], closed, feats)
        rk4_finish(x, v, omega, spin, wv, ws, par, dt, 0, x.shape[0], closed, feats)


@ti.kernel
def advance_rods(x: VEC2, v: VEC2, omega: SCA2, spin: SCA2, wv: VEC3, ws: SCA3, par: SCA2, cells: INT2,
                 dt: ti.f64, nsteps: ti.i32, closed: ti.template(), feats: ti.template()):
    """n RK4 steps in one launch, rods in parallel (one thread per rod, every
    loop within a rod serial): ensembles on a multi-core CPU or a GPU."""
    for b in range(x.shape[0]):
        for _ in range(nsteps):
            for s in range(4):
                rk4_stage(x, v, omega, spin, wv, ws, par, cells, dt, s, b, b + 1, closed, feats)
            rk4_finish(x, v, omega, spin, wv, ws, par, dt, b, b + 1, closed, feats)


@ti.kernel
def stage_parallel(x: VEC2, v: VEC2, omega: SCA2, spin: SCA2, wv: VEC3, ws: SCA3, par: SCA2, cells: INT2,
                   dt: ti.f64, s: ti.i32, closed: ti.template(), feats: ti.template()):
    """One RK4 stage with parallel loops over (rod, node)."""
    rk4_stage(x, v, omega, spin, wv, ws, par, cells, dt, s, 0, x.shape[0], closed, feats)


@ti.kernel
def finish_parallel(x: VEC2, v: VEC2, omega: SCA2, spin: SCA2, wv: VEC3, ws: SCA3, par: SCA2, dt: ti.f64,
                    closed: ti.template(), feats: ti.template()):
    rk4_finish(x, v, omega, spin, wv, ws, par, dt, 0, x.shape[0], closed, feats)
