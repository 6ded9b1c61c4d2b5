"""Command line: `taichirod run|check|plot|render|sweep ...` (also `python -m taichirod`).

Exit codes: 0 success, 2 user error (bad scene, bad arguments, an output
folder that would be overwritten: one line on stderr, no traceback), 3 the
run blew up (the last good frame and a checkpoint of its state are kept),
130/143 interrupted by SIGINT/SIGTERM (a checkpoint was written; continue
with `taichirod run --resume OUT`).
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
    try:
        return load_scene(args.scene, overrides)
    except (ArithmeticError, ValueError) as exc:
        if isinstance(exc, UserError):
            raise
        # validation arithmetic on extreme values (e.g. a tiny contact.radius): still the scene's fault
        raise SceneError("", f"{args.scene}: values out of the representable range "
                             f"({type(exc).__name__}: {exc})") from None


def cmd_check(args) -> int:
    from .runner import output_frames, preflight
    from .simulation import resolve_dt

    from .scene import implicit_dt_max
    from .simulation import adaptive

    scene = _load(args)
    preflight(scene)
    dt = resolve_dt(scene)
    print(scene.to_toml(), end="")
    if adaptive(scene):
        step = (f"integrator = implicit, dt adaptive from rtol = {scene.run.rtol:g} "
                f"(first {dt:.3g}, at most {implicit_dt_max(scene):.3g})")
    else:
        step = f"integrator = {scene.run.integrator}, dt = {dt:.6g}, steps = {round(scene.run.t_end / dt)}"
    print(f"# resolved: h = {scene.h:.6g}, {step}, frames = {output_frames(scene) + 1}")
    return 0


def cmd_run(args) -> int:
    from .runner import load_resume_scene, run_scene

    if args.resume is not None:
        for flag, given in (("a scene file", args.scene is not None), ("--out", args.out is not None),
                            ("--force", args.force), ("--set", bool(args.set))):
            if given:
                raise UserError(f"--resume: takes the scene from OUT/scene.toml and writes to OUT; "
                                f"do not also pass {flag} (only --t-end may extend the run)")
        out = Path(args.resume)
        scene = load_resume_scene(out, args.t_end)
    else:
        if args.scene is None:
            raise UserError("run: expected a scene file (or --resume OUT)")
        scene = _load(args)
        out = Path(args.out) if args.out else None
    if args.render:
        from .render import movie_requirements

        movie_requirements()  # refuse before the run, not after it
    res = run_scene(scene, out, arch=args.arch, force=args.force, progress=not args.quiet,
                    resume=args.resume is not None,
                    checkpoint_every=(scene.run.checkpoint_every if args.checkpoint_every is None
                                      else args.checkpoint_every))
    d = res.last
    if res.already_complete:
        print(f"{res.out_dir} is already complete ({res.frames} frames, t = {d['t']:.6g}): "
              + ("rendering the movie only" if args.render else "nothing to do"))
        return _render_run(res.out_dir, args)
    how = f"resumed at t = {res.resumed_from:.6g}, " if res.resumed_from is not None else ""
    print(f"wrote {res.frames} frames to {res.out_dir} ({how}{res.steps} steps, {res.wall_s:.1f} s): "
          f"t = {d['t']:.6g}, Tw = {d['Tw']:.6f}, Wr = {d['Wr']:.6f}, Lk = {d['Lk']:.6f}, E = {d['energy']:.6g}")
    return _render_run(res.out_dir, args)


def _render_run(out: Path, args) -> int:
    """`run --render`: OUT/movie.mp4 of the finished run, as `taichirod render OUT` makes it."""
    if args.render:
        from .render import render_movie

        print(render_movie(out, progress=not args.quiet))
    return 0


def _nonneg_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {v}")
    return v


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (a `UserError`, exit code 2) instead of
    usage + message; `--help` still prints the full help."""

    def error(self, message):
        raise UserError(f"{message} (see `{self.prog} --help`)")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="taichirod", description="Dynamics of twisted elastic rods (Klapper 1996).",
                epilog="exit codes: 0 success, 2 user error (bad scene or arguments), 3 the run blew up, "
                       "130/143 interrupted by SIGINT/SIGTERM (a checkpoint was written)")
    from . import __version__

    p.add_argument("--version", action="version", version=f"taichirod {__version__}",
                   help="print the package version and exit")
    sub = p.add_subparsers(dest="command", required=True)

    def scene_args(sp, optional=False):
        sp.add_argument("scene", nargs="?" if optional else None, default=None, help="scene file (TOML)")
        sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scene key, e.g. --set twist.total=1.5 (repeatable)")
        sp.add_argument("--t-end", type=float, default=None, help="override run.t_end")

    r = sub.add_parser("run", help="run a scene and write VTU/PVD frames and diagnostics.csv",
                       description="Run a scene into an output folder: frames/*.vtu + <name>.pvd (ParaView), "
                                   "diagnostics.csv, scene.toml and checkpoint.npz. An existing non-empty "
                                   "folder is refused unless --force (overwrite) or --resume (continue).")
    scene_args(r, optional=True)
    r.add_argument("--out", default=None, help="output folder (default outputs/<name>/)")
    r.add_argument("--arch", default="cpu", choices=["cpu", "gpu", "auto"], help="Taichi backend")
    r.add_argument("--force", action="store_true", help="overwrite an existing output folder")
    r.add_argument("--resume", default=None, metavar="OUT",
                   help="continue the run in OUT from OUT/checkpoint.npz with OUT/scene.toml (frames and "
                        "rows after the checkpoint are dropped); --t-end may extend it")
    r.add_argument("--checkpoint-every", type=_nonneg_int, default=None, metavar="K",
                   help="write OUT/checkpoint.npz every K output frames (0: only at frame 0, on "
                        "SIGINT/SIGTERM, on a blow-up and at the end); default: run.checkpoint_every (10)")
    r.add_argument("--render", action="store_true",
                   help="after a successful run, render OUT/movie.mp4 (as `taichirod render OUT`; needs pyvista)")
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
# subcommand sets `func(args) -> int` like the ones above. `sweep` (parameter
# sweeps on Dask) imports Dask only when it runs.
EXTRA_COMMANDS = ("plots", "render", "sweep")


def main(argv=None) -> int:
    from .runner import RunInterrupted

    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        return int(args.func(args) or 0)
    except SystemExit as exc:             # --help / --version
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    except SceneError as exc:
        for err in exc.errors:            # every problem of the scene, one line each
            print(f"taichirod: scene error: {_one_line(err)}", file=sys.stderr)
        return exc.exit_code
    except UserError as exc:
        print(f"taichirod: error: {_one_line(exc)}", file=sys.stderr)
        return exc.exit_code
    except BlowUpError as exc:
        print(f"taichirod: blow-up: {_one_line(exc)}", file=sys.stderr)
        return BlowUpError.exit_code
    except RunInterrupted as exc:
        print(f"taichirod: interrupted: {_one_line(exc)}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("taichirod: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:                # disk full, permissions: not a bug, no traceback
        print(f"taichirod: error: {_one_line(exc)}", file=sys.stderr)
        return 2


def _one_line(exc) -> str:
    return " ".join(str(exc).split())


if __name__ == "__main__":
    sys.exit(main())
