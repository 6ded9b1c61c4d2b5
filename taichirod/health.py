"""The health check at every output time: a blown-up state (NaN/inf, edge-length error, energy
growth) and the scene key most likely to blame."""

from __future__ import annotations

import math

import numpy as np

from .integrators.step_size import stable_dt_estimate
from .scene import AUTO, Scene

# Blow-up bounds checked at every output time.
EDGE_ERROR_LIMIT = 1e-4      # relative edge-length error
ENERGY_GROWTH_LIMIT = 1e-3   # relative rise of the total energy above its running minimum (no growth)
GROWING_ENERGY_LIMIT = 100.0  # growing rod (growth.rate > 0 feeds energy in): rise over the previous frame
THERMAL_ENERGY_CAP = 50.0     # thermal runs: energy above the start's + this·N·kT is a blow-up
CONTACT_SHARE = 0.1          # contact energy above this share of the total: blame the contact
GROWTH_STEP_LIMIT = 0.05     # growth r·dt per step above this: blame growth.rate


# -- health --------------------------------------------------------------------
def likely_cause(scene: Scene, dt: float, diag: dict | None = None, contact: bool = False) -> str:
    """One clause naming the scene key most likely responsible for a blow-up."""
    est = stable_dt_estimate(scene)
    growth = getattr(scene, "growth", None)
    rate = float(getattr(growth, "rate", 0.0) or 0.0) if growth is not None else 0.0
    if not rate * dt <= GROWTH_STEP_LIMIT:
        return (f"growth.rate = {rate:.3g} is likely too fast for the step (h grows by e^(r·dt) = "
                f"e^{rate * dt:.3g} per step): lower growth.rate or run.dt")
    if getattr(scene.run, "integrator", "rk4") == "implicit":
        if _kT(scene) > 0.0:
            fixman = "" if getattr(scene, "overdamped", False) and scene.thermal.fixman else ", the Fixman force"
            dt_part = (f"run.dt = {dt:.3g} is likely too large for the thermal scheme's explicit part (the "
                       f"curvature of a rough thermal chain{fixman}): lower run.dt, or use more rod.nodes if "
                       f"the rod bends tightly")
            if getattr(scene.thermal, "scheme", "midpoint") == "euler":
                dt_part += ', or use thermal.scheme = "midpoint" (steps 16–32× longer at the same bias)'
        elif scene.run.dt == AUTO:
            dt_part = (f'the adaptive step (run.dt = "auto", dt = {dt:.3g}, run.rtol = {scene.run.rtol:g}) could not '
                       f"follow the motion: lower run.rtol or set run.dt_max")
        else:
            dt_part = (f"run.dt = {dt:.3g} is likely too large for the explicit parts of the implicit integrator "
                       f'(twist–bending coupling, curvature, contact): lower run.dt or use run.dt = "auto"')
    elif scene.run.dt == AUTO:
        dt_part = (f'run.dt = "auto" (dt = {dt:.3g} from run.dt_safety = {scene.run.dt_safety:g}) is likely too '
                   f"large: lower run.dt_safety or set a smaller run.dt")
    else:
        dt_part = (f"run.dt = {dt:.3g} is likely too large ({dt / est:.2g}x the stability estimate {est:.3g} for "
                   f"h = {scene.h:.3g}, Γ = {scene.material.gamma:g}): lower run.dt or use run.dt = \"auto\"")
    if contact:
        sec = getattr(scene, "contact", None)
        key = "contact.strength" if sec is not None and hasattr(sec, "strength") else "[contact]"
        ce = float(diag.get("contact_energy", 0.0)) if diag else 0.0
        e = float(diag.get("energy", 0.0)) if diag else 0.0
        if not math.isfinite(ce) or (math.isfinite(e) and ce > CONTACT_SHARE * abs(e)):
            return f"the contact is likely too stiff for this step: lower {key} or run.dt ({dt_part})"
        return f"{dt_part}, or the contact is too stiff for it (lower {key})"
    return dt_part


def _kT(scene: Scene) -> float:
    th = getattr(scene, "thermal", None)
    return float(getattr(th, "kT", 0.0) or 0.0) if th is not None else 0.0


def _growing(scene: Scene) -> bool:
    growth = getattr(scene, "growth", None)
    return growth is not None and float(getattr(growth, "rate", 0.0) or 0.0) > 0


def energy_limit(scene: Scene) -> float:
    """Allowed relative rise of the energy over the reference `e_ref`: the
    viscous dynamics dissipate, so the reference is the running minimum and
    the bound tight; prescribed growth feeds energy in, so for a growing rod
    the reference is the previous frame and only a runaway (x100 within one
    output interval, as an unstable step gives) counts."""
    return GROWING_ENERGY_LIMIT if _growing(scene) else ENERGY_GROWTH_LIMIT


def next_energy_reference(scene: Scene, e_ref: float, energy: float) -> float:
    return energy if _growing(scene) else min(e_ref, energy)


def check_health(diag: dict, snap: dict, e_ref: float, scene: Scene, dt: float,
                 contact: bool = False) -> str | None:
    """Returns why the run looks blown up (with the likely cause), or None."""
    finite = all(np.all(np.isfinite(snap[k])) for k in ("x", "v", "omega", "spin")) and all(
        math.isfinite(diag[k]) for k in ("energy", "Tw", "edge_error"))
    if not finite:
        what = "non-finite state (NaN/inf)"
    elif diag["edge_error"] > EDGE_ERROR_LIMIT:
        what = f"edge-length error {diag['edge_error']:.2e} exceeds {EDGE_ERROR_LIMIT:g}"
    elif _kT(scene) > 0.0:
        # a heat bath: the energy fluctuates about ≈ 3N·kT/2; far above it is a blow-up
        cap = abs(e_ref) + THERMAL_ENERGY_CAP * scene.rod.nodes * _kT(scene)
        if diag["energy"] > cap:
            what = (f"energy {diag['energy']:.6g} is above {cap:.6g} ({THERMAL_ENERGY_CAP:g}·N·kT over the start; "
                    f"equipartition gives ≈ 3N·kT/2)")
        else:
            return None
    elif diag["energy"] > e_ref * (1.0 + energy_limit(scene)) + 1e-12 and not getattr(scene, "has_ends", False):
        # ([ends]: turned clamps and end loads work on the rod without bound; the state and
        # edge checks above and the integrator's own step failure still apply)
        what = f"energy rose from {e_ref:.6g} to {diag['energy']:.6g} (> {energy_limit(scene):g} relative)"
    else:
        return None
    return f"{what}; {likely_cause(scene, dt, diag, contact)}"
