"""Command line: `taichirod run|check ...` (also `python -m taichirod`).

Exit codes: 0 success, 2 user error (bad scene, bad arguments: one line on
stderr, no traceback), 3 the run blew up (the last good frame is kept).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import BlowUpError, SceneError, UserError


def _parse_sets(items: list[str]) -> dict:
    from .scene import parse_value

    out = {}
    for item in items or []:
        if "=" not in item:
            raise UserError(f"--set: expected key=value (e.g. twist.total=1.5), got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = parse_value(v.strip())
    return out


def _load(args) -> "object":
    from .scene import load_scene

    overrides = _parse_sets(getattr(args, "set", None))
    if getattr(args, "t_end", None) is not None:
        overrides["run.t_end"] = args.t_end
    return load_scene(args.scene, overrides)


def cmd_check(args) -> int:
    from .simulation import resolve_dt

    scene = _load(args)
    dt = resolve_dt(scene)
    print(scene.to_toml(), end="")
    print(f"# resolved: h = {scene.h:.6g}, dt = {dt:.6g}, steps = {round(scene.run.t_end / dt)}, "
          f"frames = {round(scene.run.t_end / scene.run.output_interval) + 1}")
    return 0


def cmd_run(args) -> int:
    from .runner import run_scene

    scene = _load(args)
    out = Path(args.out) if args.out else None
    res = run_scene(scene, out, arch=args.arch, force=args.force, progress=not args.quiet)
    d = res.last
    print(f"wrote {res.frames} frames to {res.out_dir} ({res.steps} steps, {res.wall_s:.1f} s): "
          f"t = {d['t']:.6g}, Tw = {d['Tw']:.6f}, Wr = {d['Wr']:.6f}, Lk = {d['Lk']:.6f}, E = {d['energy']:.6g}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="taichirod", description="Dynamics of twisted elastic rods (Klapper 1996).")
    sub = p.add_subparsers(dest="command", required=True)

    def scene_args(sp):
        sp.add_argument("scene", help="scene file (TOML)")
        sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scene key, e.g. --set twist.total=1.5 (repeatable)")
        sp.add_argument("--t-end", type=float, default=None, help="override run.t_end")

    r = sub.add_parser("run", help="run a scene and write VTU/PVD frames and diagnostics.csv")
    scene_args(r)
    r.add_argument("--out", default=None, help="output folder (default outputs/<name>/)")
    r.add_argument("--arch", default="cpu", choices=["cpu", "gpu", "auto"], help="Taichi backend")
    r.add_argument("--force", action="store_true", help="overwrite an existing output folder")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_run)

    c = sub.add_parser("check", help="validate a scene and print it fully resolved")
    scene_args(c)
    c.set_defaults(func=cmd_check)

    # commands that only read an output folder (rendering, plots) register themselves
    import importlib

    for mod in EXTRA_COMMANDS:
        try:
            module = importlib.import_module(f"taichirod.{mod}")
        except ImportError:
            continue
        module.register(sub)
    return p


# modules with a `register(subparsers)` adding their subcommand(s); each
# subcommand sets `func(args) -> int` like the ones above.
EXTRA_COMMANDS = ("plots", "render")


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except SceneError as exc:
        print(f"taichirod: scene error: {exc}", file=sys.stderr)
        return exc.exit_code
    except UserError as exc:
        print(f"taichirod: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except BlowUpError as exc:
        print(f"taichirod: blow-up: {exc}", file=sys.stderr)
        return BlowUpError.exit_code
    except KeyboardInterrupt:
        print("taichirod: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
