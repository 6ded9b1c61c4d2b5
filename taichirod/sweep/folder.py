"""The sweep folder: DIR/sweep.toml (the definition: scene, varied keys and values, one [[case]] per
case) and the checks that DIR may hold this sweep."""

from __future__ import annotations

import shutil
import tomllib
from pathlib import Path

from ..errors import UserError
from ..messages import one_line
from ..output import atomic_write_text
from ..scene import toml_key, toml_value
from .plan import Plan

SWEEP_TOML = "sweep.toml"
SWEEP_CSV = "sweep.csv"
STATE_DIR = ".sweep"


def sweep_toml_text(plan: Plan) -> str:
    lines = ["# taichirod sweep definition (written by `taichirod sweep`). Running the same sweep",
             "# into this folder again resumes it: finished cases are skipped.",
             "[sweep]",
             f"scene = {toml_value(plan.scene_path)}",
             f"keys = {toml_value(plan.keys)}",
             f"zip = {toml_value(plan.zip)}",
             f"cases = {len(plan.cases)}",
             "", "[sweep.vary]"]
    lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in plan.vary.items()]
    lines += ["", "[sweep.set]"]
    lines += [f"{toml_key(k)} = {toml_value(v)}" if v is not None else f"# {k}: removed (by --t-end)"
              for k, v in plan.sets.items()]
    if plan.base_toml is not None:
        base = tomllib.loads(plan.base_toml)
        lines += ["", "# the scene with the --set overrides (each case adds its varied values)", "[base]",
                  f"name = {toml_value(base.get('name'))}"]
        for sec, vals in base.items():
            if isinstance(vals, dict):
                lines += ["", f"[base.{sec}]"] + [f"{toml_key(k)} = {toml_value(v)}" for k, v in vals.items()]
    for c in plan.cases:
        lines += ["", "[[case]]", f"index = {c.index}", f"name = {toml_value(c.name)}",
                  f"values = {toml_value(c.values)}", f"scene_sha256 = {toml_value(c.sha)}"]
    return "\n".join(lines) + "\n"


def read_sweep_toml(out) -> dict:
    path = Path(out) / SWEEP_TOML
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise UserError(f"{path}: cannot read the sweep definition ({one_line(exc)})") from None


def check_folder(plan: Plan, force: bool) -> None:
    """Refuse (changing nothing) a DIR that is not a folder, is not empty and
    holds no sweep.toml, or (without `force`) holds another sweep."""
    out = plan.out
    if out.exists() and not out.is_dir():
        raise UserError(f"sweep folder {out} exists and is not a folder")
    existing = out / SWEEP_TOML
    if out.is_dir() and any(out.iterdir()):
        if not existing.is_file():
            raise UserError(f"sweep folder {out} exists, is not empty and holds no {SWEEP_TOML}: "
                            f"refusing to write into it (choose another --out)")
        if not force:
            old = read_sweep_toml(out)
            old_cases = [(c.get("name"), c.get("scene_sha256")) for c in old.get("case", [])]
            new_cases = [(c.name, c.sha) for c in plan.cases]
            if old_cases != new_cases:
                diff = _first_difference(old_cases, new_cases)
                raise UserError(f"sweep folder {out} holds a different sweep ({diff}): run it with the "
                                f"same scene and --vary/--set/--zip to resume it, pass --force to start "
                                f"afresh, or choose another --out")


def _prepare_folder(plan: Plan, force: bool) -> None:
    """Create DIR with sweep.toml (after `check_folder`; `force` empties it first)."""
    check_folder(plan, force)
    out = plan.out
    existing = out / SWEEP_TOML
    if force and existing.is_file():
        for p in out.iterdir():
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
    out.mkdir(parents=True, exist_ok=True)
    (out / STATE_DIR).mkdir(exist_ok=True)
    text = sweep_toml_text(plan)
    if not existing.is_file() or existing.read_text(encoding="utf-8") != text:
        atomic_write_text(existing, text)


def _first_difference(old, new) -> str:
    if len(old) != len(new):
        return f"{len(old)} cases there, {len(new)} now"
    for (a, sa), (b, sb) in zip(old, new):
        if a != b:
            return f"case {a} there, {b} now"
        if sa != sb:
            return f"case {a} has a different scene"
    return "different cases"


