"""`taichirod run SCENE` (or `--resume OUT`): a scene into its output folder, optionally its movie."""

from __future__ import annotations

from pathlib import Path

from ..errors import UserError
from ..render import movie_requirements, render_movie
from ..runner import load_resume_scene, run_scene
from .args import load, nonneg_int, scene_args


def _scene_and_out(args):
    """The scene and the output folder: from OUT with --resume, else SCENE with --set/--t-end and --out."""
    if args.resume is not None:
        for flag, given in (("a scene file", args.scene is not None), ("--out", args.out is not None),
                            ("--force", args.force), ("--set", bool(args.set))):
            if given:
                raise UserError(f"--resume: takes the scene from OUT/scene.toml and writes to OUT; "
                                f"do not also pass {flag} (only --t-end may extend the run)")
        out = Path(args.resume)
        return load_resume_scene(out, args.t_end), out
    if args.scene is None:
        raise UserError("run: expected a scene file (or --resume OUT)")
    return load(args), (Path(args.out) if args.out else None)


def cmd_run(args) -> int:
    scene, out = _scene_and_out(args)
    if args.render:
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
        print(render_movie(out, progress=not args.quiet))
    return 0


def register(subparsers) -> None:
    r = subparsers.add_parser("run", help="run a scene and write VTU/PVD frames and diagnostics.csv",
                              description="Run a scene into an output folder: frames/*.vtu + <name>.pvd "
                                          "(ParaView), diagnostics.csv, scene.toml and checkpoint.npz. An existing "
                                          "non-empty folder is refused unless --force (overwrite) or --resume "
                                          "(continue).")
    scene_args(r, optional=True)
    r.add_argument("--out", default=None, help="output folder (default outputs/<name>/)")
    r.add_argument("--arch", default="cpu", choices=["cpu", "gpu", "auto"], help="Taichi backend")
    r.add_argument("--force", action="store_true", help="overwrite an existing output folder")
    r.add_argument("--resume", default=None, metavar="OUT",
                   help="continue the run in OUT from OUT/checkpoint.npz with OUT/scene.toml (frames and "
                        "rows after the checkpoint are dropped); --t-end may extend it")
    r.add_argument("--checkpoint-every", type=nonneg_int, default=None, metavar="K",
                   help="write OUT/checkpoint.npz every K output frames (0: only at frame 0, on "
                        "SIGINT/SIGTERM, on a blow-up and at the end); default: run.checkpoint_every (10)")
    r.add_argument("--render", action="store_true",
                   help="after a successful run, render OUT/movie.mp4 (as `taichirod render OUT`; needs pyvista)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_run)
