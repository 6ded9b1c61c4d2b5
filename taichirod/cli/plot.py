"""`taichirod plot OUT`: a run's figures (or a sweep folder's, or with --stats a thermal run's
equilibrium statistics), drawn by `taichirod.plots`."""

from __future__ import annotations

import math
from pathlib import Path

from ..errors import UserError
from ..plots import make_plots, make_stats_plots, make_sweep_plots
from ..stats import NoFramesError


def _stats_plots(args) -> list[Path]:
    """`--stats`: make_stats_plots with the errors worded for the command line."""
    t_eq = 0.0 if args.t_eq is None else args.t_eq
    try:
        return make_stats_plots(args.out, t_eq, dpi=args.dpi)
    except NoFramesError as exc:
        raise UserError(f"--t-eq {t_eq:g}: no {exc.where} at t >= {t_eq:g} ({exc.span})") from None
    except UserError as exc:
        raise UserError(f"--stats: {exc}") from None


def cmd_plot(args) -> int:
    if not 10 <= args.dpi <= 1200:
        raise UserError(f"--dpi {args.dpi}: expected 10..1200")
    columns = getattr(args, "column", None)
    stats = getattr(args, "stats", False)
    t_eq = getattr(args, "t_eq", None)
    if t_eq is not None and not stats:
        raise UserError(f"--t-eq {t_eq:g}: only with --stats")
    if t_eq is not None and not math.isfinite(t_eq):
        raise UserError(f"--t-eq {t_eq}: expected a finite time")
    if (Path(args.out) / "sweep.csv").is_file():          # a sweep folder: the sweep plot
        if stats:
            raise UserError(f"--stats: only for a run's output folder ({args.out} is a sweep folder)")
        paths = make_sweep_plots(args.out, columns, dpi=args.dpi, curves=getattr(args, "curves", False))
    else:
        if columns:
            raise UserError(f"--column: only for a sweep folder ({args.out} has no sweep.csv)")
        if getattr(args, "curves", False):
            raise UserError(f"--curves: only for a sweep folder ({args.out} has no sweep.csv)")
        paths = _stats_plots(args) if stats else make_plots(args.out, dpi=args.dpi)
    for p in paths:
        print(p)
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "plot", help="plot a run's diagnostics and ω(s,t) heat map (PNGs + omega_st.npz in OUT)",
        description="Write energy.png, twist_writhe.png (Lk, Wr, Tw vs t), omega_st.png (ω(s,t) heat map on a "
                    "common absolute arclength grid, NaN beyond each frame's length) and omega_st.npz "
                    "(s, t, omega, length, nodes) inside OUT, and print their paths. On a sweep folder (one "
                    "holding sweep.csv): sweep_<column>.png, the column's final value against the varied key "
                    "(one key) or a map (two keys; --curves: one curve per value of the second key). With --stats [--t-eq T]: instead, tangent_correlation.png and "
                    "twist_writhe_hist.png, the equilibrium statistics of the frames and rows with t >= T.")
    p.add_argument("out", metavar="OUT", help="output folder of `taichirod run`, or a sweep folder of "
                                              "`taichirod sweep` (then: sweep_<column>.png)")
    p.add_argument("--dpi", type=int, default=120, help="PNG resolution (default 120)")
    p.add_argument("--column", action="append", default=None, metavar="COL",
                   help="sweep folder only: the sweep.csv column to draw against the varied key(s) (repeatable; "
                        "default Wr, Tw, Lk, energy: their final values; e.g. Wr_max for the extreme, Wr_mean for the "
                        "mean over the run's second half)")
    p.add_argument("--curves", action="store_true",
                   help="sweep folder over two keys (a product): one curve against the first key for each value "
                        "of the second, instead of a map (e.g. a tweezers sweep: extension against turns, one "
                        "curve per force)")
    p.add_argument("--stats", action="store_true",
                   help="instead of the default plots, write the equilibrium statistics of a thermal run: "
                        "tangent_correlation.png (C_k vs s = k h with the fitted exp(-s/Lp), Lp ± block error) "
                        "and twist_writhe_hist.png (Tw, Wr histograms with mean and variance), from the frames "
                        "and diagnostics rows with t >= --t-eq")
    p.add_argument("--t-eq", type=float, default=None, metavar="T",
                   help="with --stats: discard frames and diagnostics rows before t = T (equilibration; default 0)")
    p.set_defaults(func=cmd_plot)
