"""`taichirod check SCENE`: validate a scene and print it fully resolved."""

from __future__ import annotations

import math

from ..integrators.step_size import implicit_dt_max
from ..runner import output_frames, preflight
from ..simulation import adaptive, resolve_dt
from .args import load, scene_args


def cmd_check(args) -> int:
    scene = load(args)
    preflight(scene)
    dt = resolve_dt(scene)
    print(scene.to_toml(), end="")
    if adaptive(scene):
        step = (f"integrator = implicit, dt adaptive from rtol = {scene.run.rtol:g} "
                f"(first {dt:.3g}, at most {implicit_dt_max(scene):.3g})")
    else:
        step = f"integrator = {scene.run.integrator}, dt = {dt:.6g}, steps = {round(scene.run.t_end / dt)}"
    print(f"# resolved: h = {scene.h:.6g}, {step}, frames = {output_frames(scene) + 1}")
    if scene.curved and scene.material.kappa0_table is None:
        k, w = math.hypot(*scene.material.kappa0), scene.material.omega0
        print(f"# rest shape: a helix of curvature |κ0| = {k:.6g} and torsion ω0 = {w:.6g}: radius "
              f"{k / (k * k + w * w):.6g}, pitch {2 * math.pi * w / (k * k + w * w):.6g}")
    u = scene.units
    if u is not None:
        print(f"# physical: {u.describe()}")
        print(f"# physical: t_end = {scene.run.t_end * u.time_s * 1e6:.6g} µs, first step = {dt * u.time_s * 1e9:.4g} ns, "
              f"h = {scene.h * u.length_m * 1e9:.4g} nm; a number in a dimensioned key is in these units, a quantity "
              "(\"1 pN\", \"20 ns\", \"2 pN nm\") is converted")
    return 0


def register(subparsers) -> None:
    c = subparsers.add_parser("check", help="validate a scene and print it fully resolved")
    scene_args(c)
    c.set_defaults(func=cmd_check)
