"""Scene files: TOML text or a file → a validated `Scene`, with dotted-key overrides (`--set`)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from ..errors import SceneError, UserError
from .model import Scene
from .toml import parse_value
from .validate import scene_from_dict


def apply_overrides(raw: dict, overrides: dict) -> None:
    """Set dotted keys of a raw scene dict; a value None removes the key (TOML has no None, so only
    the code's own overrides use it: `t_end_overrides`)."""
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        if len(parts) == 1:
            if value is None:
                raw.pop(parts[0], None)
            else:
                raw[parts[0]] = value
        elif len(parts) == 2:
            sec = raw.setdefault(parts[0], {})
            if not isinstance(sec, dict):
                raise SceneError(parts[0], f"expected a table, got {sec!r}")
            if value is None:
                sec.pop(parts[1], None)
            else:
                sec[parts[1]] = value
        else:
            raise SceneError(dotted, "expected an override key of the form section.key")


def t_end_overrides(t_end) -> dict:
    """The overrides of an end time: a number (the model's time unit) or a duration with a unit
    ("20 us", a [physical] scene). It replaces run.t_end and any physical.t_end."""
    if isinstance(t_end, str):
        try:
            t_end = float(t_end)
        except ValueError:
            pass                          # a quantity: converted with the scene's units (`units`)
    return {"run.t_end": t_end, "physical.t_end": None}


def load_scene(path, overrides: dict | None = None) -> Scene:
    """Read and validate a TOML scene file; `overrides` maps dotted keys to values."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SceneError("", f"scene file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError("", f"cannot read scene file {path}: {exc}") from None
    return scene_from_toml(text, name=path.stem, source=str(path), overrides=overrides)


def scene_from_toml(text: str, name: str = "scene", source: str = "", overrides: dict | None = None) -> Scene:
    """Validate a scene given as TOML text (e.g. `Scene.to_toml()`); errors name `source`."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError("", f"{source or 'scene'}: invalid TOML: {exc}") from None
    if overrides:
        apply_overrides(raw, overrides)
    return scene_from_dict(raw, name=name, source=source)


def parse_overrides(items) -> dict:
    """`KEY=VALUE` strings (`taichirod run --set`, a sweep's fixed `--set`) → {dotted key: value};
    values are TOML values, bare words strings. Raises `UserError`."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise UserError(f"--set: expected key=value (e.g. twist.total=1.5), got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = parse_value(v.strip())
    return out
