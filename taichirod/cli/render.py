"""`taichirod render OUT`: movie, single frame or panel of snapshots of a run (`taichirod.render`)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from ..errors import UserError
from ..render import (CAMERAS, DEFAULT_PANEL_SIZE, DEFAULT_SIZE, FIELDS, RADIUS_FRACTION, VIEWS, Run, _load_all,
                      check_panel_times, frame_index, load_run, parse_size, parse_times, refuse_existing_file,
                      render_frame, render_movie, render_panel)
from ..render.style import positive_number


def cmd_render(args) -> int:
    run = load_run(args.out)
    field_name = args.field
    movie = args.movie
    if movie is None and args.panel is None and args.frame is None:
        movie = ""  # default product: the movie
    panel_times = parse_times(args.panel) if args.panel is not None else None
    if panel_times is not None:
        check_panel_times(run, panel_times)
    # check the arguments before reading every frame
    if args.size:
        parse_size(args.size)
    if movie and Path(movie).suffix.lower() not in (".mp4", ".gif"):
        raise UserError(f"--movie {movie}: the file must end in .mp4 or .gif")
    if args.stride < 1:
        raise UserError("--stride must be at least 1")
    if not args.fps > 0:
        raise UserError("--fps must be positive")
    if args.radius is not None and not positive_number(args.radius):
        raise UserError(f"--radius {args.radius}: expected a positive number")
    if args.cols is not None and args.cols < 1:
        raise UserError("--cols must be at least 1")
    frame_path, panel_path, movie_path = _output_paths(run, args, movie)
    for p in (frame_path, panel_path, movie_path):
        if p is not None:
            refuse_existing_file(p, args.force)  # before any frame is read or file written
    progress = not args.quiet
    frames = _load_all(run, field_name, progress)
    common = dict(field_name=field_name, radius=args.radius, view=args.view, camera=args.camera, run=run,
                  frames=frames, progress=progress)
    written = []
    if frame_path is not None:
        size = parse_size(args.size) if args.size else DEFAULT_SIZE
        written.append(render_frame(args.out, args.frame, size=size, path=frame_path, **common))
    if panel_path is not None:
        size = parse_size(args.size) if args.size else DEFAULT_PANEL_SIZE
        written.append(render_panel(args.out, panel_times, size=size, cols=args.cols, path=panel_path, **common))
    if movie_path is not None:
        size = parse_size(args.size) if args.size else DEFAULT_SIZE
        written.append(render_movie(args.out, movie_path, size=size, fps=args.fps, stride=args.stride,
                                    **common))
    for p in written:
        print(p)
    return 0


def _output_paths(run: Run, args, movie) -> tuple:
    """The files `render` will write: (frame, panel, movie), None where not asked for.

    --output names the one image asked for (--frame or --panel); a movie's file goes after --movie.
    --panel-out (older spelling, hidden) still names the panel's file."""
    frame_path = panel_path = movie_path = None
    images = [opt for opt, given in (("--frame", args.frame is not None), ("--panel", args.panel is not None))
              if given]
    output = args.output
    if output is not None:
        if not images:
            raise UserError("--output names the image of --frame or --panel; a movie's file goes after "
                            "--movie (e.g. --movie FILE.mp4)")
        if len(images) > 1:
            raise UserError("--output names one image: give it with --frame or --panel, not both")
        if Path(output).suffix.lower() != ".png":
            raise UserError(f"--output {output}: the file must end in .png")
        if args.panel_out is not None and images == ["--panel"]:
            raise UserError("give the panel's file once: --output or --panel-out, not both")
    if args.panel_out is not None and Path(args.panel_out).suffix.lower() != ".png":
        raise UserError(f"--panel-out {args.panel_out}: the file must end in .png")
    if args.frame is not None:
        k = frame_index(run, args.frame)
        frame_path = Path(output) if output is not None else run.out / f"frame_{k:05d}.png"
    if args.panel is not None:
        panel = output if output is not None and args.frame is None else args.panel_out
        panel_path = Path(panel) if panel is not None else run.out / "panel.png"
    if movie is not None:
        movie_path = Path(movie) if movie else run.out / "movie.mp4"
    if frame_path is not None and panel_path is not None and os.path.abspath(frame_path) == os.path.abspath(panel_path):
        raise UserError(f"--frame and --panel would both write {panel_path}")
    return frame_path, panel_path, movie_path


def register(subparsers) -> None:
    r = subparsers.add_parser(
        "render", help="render a run's frames with pyvista (offscreen): movie, single frame, panel of snapshots",
        description="Render an output folder offscreen with pyvista. The rod is a tube coloured by one field, "
                    "with a colour range and a camera fixed over the whole run. With none of --movie/--frame/"
                    "--panel, writes OUT/movie.mp4. An existing output file is refused unless --force.")
    r.add_argument("out", metavar="OUT", help="output folder of `taichirod run`")
    r.add_argument("--movie", nargs="?", const="", default=None, metavar="FILE",
                   help="write a movie, FILE.mp4 or FILE.gif (default OUT/movie.mp4)")
    r.add_argument("--frame", type=int, default=None, metavar="K",
                   help="write frame K (negative: from the end) to OUT/frame_KKKKK.png (or --output)")
    r.add_argument("--panel", default=None, metavar="T1,T2,...",
                   help="write a grid of snapshots at these times (nearest frame; within half an output "
                        "interval of the run's time range) to OUT/panel.png (or --output); warns, naming the "
                        "frame times used, when two times share a frame")
    r.add_argument("--output", default=None, metavar="FILE.png",
                   help="the image file of --frame or --panel (default inside OUT, see above)")
    r.add_argument("--panel-out", default=None, help=argparse.SUPPRESS)  # older spelling of --output for a panel
    r.add_argument("--force", action="store_true", help="overwrite existing output files (default: refuse them)")
    r.add_argument("--cols", type=int, default=None, help="panel columns (default ceil(sqrt(number of times)))")
    r.add_argument("--field", default="twist", choices=list(FIELDS),
                   help="colour by: twist (twist_density ω), tension, curvature, speed (|velocity|); default twist")
    r.add_argument("--size", default=None, metavar="WxH",
                   help=f"image size in pixels (default {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]}; "
                        f"for --panel the size of each panel, default {DEFAULT_PANEL_SIZE[0]}x{DEFAULT_PANEL_SIZE[1]})")
    r.add_argument("--radius", type=float, default=None,
                   help="tube radius (default: contact.radius when the scene's [contact] is enabled, 'auto' = 2.5 "
                        "edge lengths, else "
                        f"{RADIUS_FRACTION:g} x the diagonal of the bounding box of all frames)")
    r.add_argument("--view", default="oblique", choices=list(VIEWS), help="camera direction (default oblique)")
    r.add_argument("--camera", default="run", choices=list(CAMERAS),
                   help="framing: 'run' (default) one camera fitted to the bounding box of every frame (frames "
                        "compare, a movie holds still); 'follow' fits each frame (or panel) to its own rod, "
                        "e.g. a plasmid whose final tangle is small beside its starting circle")
    r.add_argument("--fps", type=float, default=20.0, help="movie frames per second (default 20)")
    r.add_argument("--stride", type=int, default=1, help="movie: use every N-th frame (default 1)")
    r.add_argument("--quiet", action="store_true", help="no progress bars")
    r.set_defaults(func=cmd_render)
