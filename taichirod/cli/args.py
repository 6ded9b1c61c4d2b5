"""Argument types and helpers shared by the commands: `--set`, `--t-end`, counts."""

from __future__ import annotations

import argparse

from ..errors import SceneError, UserError
from ..scene import Scene, load_scene, parse_overrides, t_end_overrides


def _int_at_least(text: str, least: int) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= {least}, got {text!r}") from None
    if v < least:
        raise argparse.ArgumentTypeError(f"expected an integer >= {least}, got {v}")
    return v


def nonneg_int(text: str) -> int:
    """argparse type: an integer >= 0 (e.g. --checkpoint-every)."""
    return _int_at_least(text, 0)


def pos_int(text: str) -> int:
    """argparse type: an integer >= 1 (e.g. --workers, --batch)."""
    return _int_at_least(text, 1)


def scene_args(sp, optional: bool = False) -> None:
    """SCENE, --set KEY=VALUE (repeatable) and --t-end, as `run` and `check` take them."""
    sp.add_argument("scene", nargs="?" if optional else None, default=None, help="scene file (TOML)")
    sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scene key, e.g. --set twist.total=1.5 (repeatable)")
    sp.add_argument("--t-end", default=None, metavar="T",
                    help="override run.t_end: a number (model time units) or, for a [physical] scene, a duration "
                         "with a unit (e.g. \"20 us\")")


def overrides(args) -> dict:
    """The scene overrides of --set and --t-end."""
    out = parse_overrides(getattr(args, "set", None))
    if getattr(args, "t_end", None) is not None:
        out.update(t_end_overrides(args.t_end))
    return out


def load(args) -> Scene:
    """The scene of `args.scene` with the overrides of --set and --t-end."""
    try:
        return load_scene(args.scene, overrides(args))
    except (ArithmeticError, ValueError) as exc:
        if isinstance(exc, UserError):
            raise
        # validation arithmetic on extreme values (e.g. a tiny contact.radius): still the scene's fault
        raise SceneError("", f"{args.scene}: values out of the representable range "
                             f"({type(exc).__name__}: {exc})") from None
