"""The step-size policy of the integrators: the fixed step RK4 takes (and
the first one the adaptive implicit step tries), the stability limits of a
scene's explicit terms, the adaptive step's ceiling and floor.

Pure arithmetic on a scene's values (no Taichi): `scene` validates a hand-set
run.dt against `stability_limit`, the runner and `taichirod check` report
them, the simulation steps with them (layer 1 of docs/architecture.md)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from ..scene.schema import AUTO

if TYPE_CHECKING:
    from ..scene.model import Scene

IMPLICIT_CONTACT_SAFETY = 0.7      # implicit step with explicit contact: dt ≤ 0.7/ω_c
OVERDAMPED_CONTACT_SAFETY = 1.0    # overdamped: dt ≤ 1.0·ζ⊥/ω_c²
# The adaptive step's floor, per output interval: a step 10¹² times below the
# output interval makes no progress (the state blew up): the run fails there.
MIN_STEP_FRACTION = 1e-12
FIRST_STEP_FRACTION = 0.01     # the first adaptive step, per output interval (the error control grows it)
WHOLE_STEPS_SLACK = 1e-9       # an output interval that is a whole number of steps up to round-off stays one


def min_step(scene: Scene) -> float:
    """The adaptive implicit step's floor: below it the run has failed."""
    return MIN_STEP_FRACTION * scene.run.output_interval


def resolve_dt(scene: Scene) -> float:
    """The fixed step: scene.run.dt, or (RK4) the stability estimate, shrunk so
    that the output interval is a whole number of steps. For the adaptive
    implicit integrator (dt = "auto") this is the first step it tries."""
    if scene.run.dt == AUTO:
        if scene.run.integrator == "implicit":
            return min(implicit_dt_max(scene), FIRST_STEP_FRACTION * scene.run.output_interval)
        dt = stable_dt_estimate(scene)
    else:
        dt = float(scene.run.dt)
    per = max(1, math.ceil(scene.run.output_interval / dt - WHOLE_STEPS_SLACK))
    return scene.run.output_interval / per


def adaptive(scene: Scene) -> bool:
    """Whether the scene's step is error-controlled (implicit, run.dt = "auto")."""
    return scene.run.integrator == "implicit" and scene.run.dt == AUTO


def stability_limit(scene: Scene) -> float:
    """The largest hand-set step accepted. RK4: 2.4× the default 'auto' step
    (bending: 0.6·h²√Γ; RK4 was seen to blow up at ≈ 0.7·h²√Γ). Implicit: the
    explicit contact's limit (none without contact; the other explicit terms
    depend on the state, see `integrators.imex_control.stability_step`)."""
    if scene.run.integrator == "rk4":
        return 2.4 * stable_dt_estimate(scene, safety=0.25)
    return 2.0 * contact_dt_limit(scene)


def contact_frequency(scene: Scene) -> float:
    """Frequency of a node pressed into contact near u = 1: ω_c² ≈ 5.5 k/a with
    k = strength·Γ⁻¹/a³ (0 without contact)."""
    if not scene.contact.enabled:
        return 0.0
    a = scene.contact_radius
    return math.sqrt(5.5 * scene.contact.strength / scene.material.gamma) / (a * a)


def contact_dt_limit(scene: Scene) -> float:
    """The implicit integrator's largest step with explicit contact; inf without
    contact. Inertial: 0.7/ω_c (measured on the clover: stable at 0.75/ω_c,
    marginal at 1.0/ω_c, unstable at 1.24/ω_c). Overdamped: a pressed node
    relaxes at rate ω_c²/ζ⊥ instead of oscillating at ω_c, and the explicit
    stages are stable for rate·dt below ~2: dt = OVERDAMPED_CONTACT_SAFETY·ζ⊥/ω_c²."""
    w = contact_frequency(scene)
    if not w > 0:
        return math.inf
    if scene.overdamped:
        return OVERDAMPED_CONTACT_SAFETY * scene.drag.eta1 / (w * w)
    return IMPLICIT_CONTACT_SAFETY / w


def implicit_dt_max(scene: Scene) -> float:
    """The largest adaptive step: run.dt_max, or the output interval. (With
    contact the step is also held below `contact_dt_limit` scaled by the
    closest pair's distance, in the kernel.)"""
    if scene.run.dt_max != AUTO:
        return float(scene.run.dt_max)
    return scene.run.output_interval


def stable_dt_estimate(scene: Scene, safety: float | None = None) -> float:
    """Explicit-RK4 step estimate ('auto'): bending waves (dt = safety·h²√Γ),
    twist waves (speed 1: dt ~ h), contact stiffness and drag (dt ~ 1/η)."""
    h = scene.h
    s = scene.run.dt_safety if safety is None else safety
    dt = s * h * h * math.sqrt(scene.material.gamma)
    dt = min(dt, 1.0 * h)
    if scene.contact.enabled:
        # contact stiffness per node near u = 1 (`contact_frequency`); RK4 needs
        # ω dt < 2.8; strands pressed to 0.8·2a are 14.5× stiffer (ω ×3.8), so
        # keep ω_c·dt ≤ 0.5
        dt = min(dt, 0.5 / contact_frequency(scene))
    eta = max(scene.drag.eta1, scene.drag.eta2)
    if eta > 0:
        dt = min(dt, 1.0 / eta)
    return dt
