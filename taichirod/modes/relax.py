"""Driving a scene to rest (an equilibrium to linearise about)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import curvature
from .. import layout
from ..scene import Scene
from ..simulation import Simulation
from ..writhe import writhe
from .linearise import _linearise, _Rhs, base_scene, single_thread_blas, with_values


@dataclass
class Relaxed:
    """A state driven to rest. `x`, `omega`: the rest state; `residual`: the
    max-norm of the scene's own right-hand side there with zero velocities
    (inertial: the force per mass |F_i|/μ_i including tension, and the twist
    rates ṁ = ω_s, ω̇; overdamped: ẋ and ω̇); `force`: max |F_i|/μ_i alone
    (inertial) or ζ⊥|ẋ_i| (overdamped); `t`: the relaxation time used;
    `converged`: residual ≤ tol; `director`: a curved rod's edge-0 material
    director m1 at rest (None without a rest curvature)."""
    scene: Scene
    x: np.ndarray
    omega: np.ndarray
    residual: float
    force: float
    t: float
    converged: bool
    director: np.ndarray | None = None

    def simulation_of(self, scene: Scene | None = None):
        """A `Simulation` of `scene` (default the relaxed scene) at the rest state."""

        sim = Simulation(base_scene(scene or self.scene))
        sim.set_state(x=self.x, v=np.zeros_like(self.x), omega=self.omega, spin=np.zeros(len(self.omega)),
                      project=True)
        if self.director is not None:           # (after the state: it is taken ⊥ the state's tangent)
            set_director(sim, self.director)
        return sim


def director(sim) -> np.ndarray | None:
    """A curved rod's edge-0 material director (`curvature`), None without a rest curvature."""
    if not sim.feats & layout.F_CURVED:
        return None
    return sim._par_numpy()[0, layout.P_U0:layout.P_U0 + 3].copy()


def set_director(sim, u, theta: float = 0.0, x=None) -> None:
    """Set edge 0's material director to u turned by θ about the tangent of
    edge 0 of x (default the simulation's positions)."""
    p = sim._par_numpy().copy()
    x = sim.x.to_numpy()[0] if x is None else x
    t = (x[1] - x[0]) / np.linalg.norm(x[1] - x[0])
    p[:, layout.P_U0:layout.P_U0 + 3] = curvature.carried(u, t, t, theta)
    p[:, layout.P_T0N:layout.P_T0N + 3] = t
    sim._set_par(p)


def rest_residual(scene: Scene, x: np.ndarray, omega: np.ndarray, u=None) -> tuple[float, float]:
    """(residual, force) of `Relaxed` for the state (x, ω) (and a curved rod's
    director u) under `scene`'s dynamics."""
    sim = Relaxed(scene, x, omega, 0.0, 0.0, 0.0, False, u).simulation_of(scene)
    rhs = _Rhs(sim, batch=1)
    xs, oms = sim.x.to_numpy()[0], sim.omega.to_numpy()[0]
    f = rhs(rhs.pack(xs, np.zeros_like(xs), oms, np.zeros_like(oms)))[0]
    fx, fv, fw, fm = rhs.unpack(f)
    fa = abs(float(f[-1])) if rhs.curved else 0.0       # the material angle's rate
    if scene.overdamped:
        force = float(np.abs(fx).max()) * scene.drag.eta1
        return float(max(np.abs(fx).max(), np.abs(fw).max(), fa)), force
    force = float(np.linalg.norm(fv, axis=1).max())
    return float(max(force, np.abs(fw).max(), np.abs(fm).max())), force


def _linking(x: np.ndarray, omega: np.ndarray, scene: Scene) -> float:
    """Lk = Tw + Wr of a ring (Tw = Σ ω h / 2π, Wr the polygon's writhe)."""
    return float(np.sum(omega) * scene.h / (2.0 * math.pi) + writhe(x))


def _newton(scene, rscene, sim, x, om, u, res, force, tol, steps):
    """Newton's method of `relax` (step 2) from (x, ω): the best state of at
    most `steps` iterations, stopping below tol or when the residual has grown
    a thousandfold over the best (diverging). Not monotone: near contact the
    residual is the steep contact force, a poor distance from rest, and it
    may rise for a step on the way in."""
    lk0 = _linking(x, om, rscene) if sim.closed else None
    best = (x, om, u, res, force)
    with single_thread_blas():
        for _ in range(steps):
            if res <= tol or res > 1e3 * best[3]:
                break
            sim.set_state(x=x, v=np.zeros_like(x), omega=om, spin=np.zeros(len(om)), project=True)
            if u is not None:
                set_director(sim, u)
            lin = _linearise(sim, batch=64)
            z = np.linalg.lstsq(lin.A, -(lin.Q.T @ lin.f0), rcond=1e-10)[0]
            y = lin.y0 + lin.Q @ z
            xn, _, omn, _ = lin.rhs.unpack(y)
            if u is not None:            # edge 0's director carried to the new tangent, turned by the step's θ
                t_old = (x[1] - x[0]) / np.linalg.norm(x[1] - x[0])
                t_new = (xn[1] - xn[0]) / np.linalg.norm(xn[1] - xn[0])
                set_director(sim, curvature.carried(director(sim), t_old, t_new), float(y[-1]), xn)
            sim.set_state(x=xn, v=np.zeros_like(xn), omega=omn, spin=np.zeros(len(omn)), project=True)
            x, om, u = sim.x.to_numpy()[0], sim.omega.to_numpy()[0], director(sim)
            if lk0 is not None:          # the step keeps Lk to first order only: restore it exactly
                om = om + 2.0 * math.pi * (lk0 - _linking(x, om, rscene)) / (len(om) * rscene.h)
            res, force = rest_residual(scene, x, om, u)
            if res < best[3]:
                best = (x, om, u, res, force)
    return best


def relax(scene: Scene, start: dict | None = None, tol: float = 1e-9, t_max: float = 500.0,
          newton: int = 12) -> Relaxed:
    """Drive a scene's state to rest, from its initial state with its
    perturbation (or `start`: a snapshot-like dict with x and omega).

    1. Time stepping: the overdamped model of the same rod (velocity =
       mobility × force, twist by torque balance: the same rest states as the
       inertial model, ω uniform along a ring, no inertial ringing) with the
       implicit integrator's adaptive steps (Lk exact), until the residual of
       `scene`'s own dynamics (`rest_residual`) stops falling, is below
       max(tol, 1e-4) (close enough for Newton), or t_max is reached; a state
       farther from rest than the start is not taken (Newton starts from the start). Near rest the adaptive step hovers
       at its stability ceiling, and the residual there stalls around 1e-8–1e-5
       and can creep up again, so the time stepping only brings the state
       close.
    2. Newton's method on f = 0 in the tangent space of the overdamped
       model's constraints (edge lengths, held ends, Lk): z = −(QᵀJQ)⁺Qᵀf
       (least squares: the neutral directions are singular), positions then
       projected back onto exact edge lengths and, on a ring, the twist
       shifted uniformly to restore Lk (the step keeps it to first order
       only; far from rest the second-order drift was 1e-3); at most `newton` steps, until
       the residual is below tol. From the nearby rest state it converges
       quadratically (to an unstable equilibrium as well, should the
       stepping have brought the state near one)."""

    over = {"model.dynamics": "overdamped", "run.integrator": "implicit", "run.dt": "auto", "thermal.kT": 0.0,
            "run.t_end": float(t_max)}
    rscene = with_values(scene, over)
    sim = Simulation(rscene)
    if start is not None:
        if start.get("director") is not None and sim.feats & layout.F_CURVED:
            d = np.asarray(start["director"], dtype=float)     # a snapshot's: one per edge, edge 0 first
            set_director(sim, d[0] if d.ndim == 2 else d, 0.0, np.asarray(start["x"]))
        sim.set_state(x=start["x"], omega=start["omega"], project=True)
    t, dt_check = 0.0, 1.0
    x, om, u = sim.x.to_numpy()[0], sim.omega.to_numpy()[0], director(sim)
    res, force = rest_residual(scene, x, om, u)
    best = res                          # stepping that leaves the state farther from rest is not taken
    while res > max(tol, 1e-4) and t < t_max:
        t = min(t + dt_check, t_max)
        sim.advance_to(t)
        xn, omn, un = sim.x.to_numpy()[0], sim.omega.to_numpy()[0], director(sim)
        rn, fn = rest_residual(scene, xn, omn, un)
        if rn >= best:                  # stalled: keep the best state so far
            break
        x, om, u, res, force, best = xn, omn, un, rn, fn, rn
        dt_check = min(2.0 * dt_check, 20.0)
    x, om, u, res, force = _newton(scene, rscene, sim, x, om, u, res, force, tol, newton)
    return Relaxed(scene, x, om, res, force, t, res <= tol, u)
