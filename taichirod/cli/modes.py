"""`taichirod modes SCENE`: the spectrum of the linearised rod (`taichirod.modes`)."""

from __future__ import annotations

from pathlib import Path

from ..modes import modes, parse_threshold, parse_vary, report, threshold, vary, vary_report, write_modes, write_vary
from ..plots import plot_spectrum, plot_stability_diagram
from .args import load, pos_int, scene_args


def cmd_modes(args) -> int:
    """Print the spectrum (and write it under --out), with --threshold the
    value of a key where the leading growth rate crosses zero, or with --vary
    the leading growth rate over a range of a key (a stability diagram)."""
    scene = load(args)
    if args.vary:
        key, lo, hi, k = parse_vary(args.vary)
        rows = vary(scene, key, lo, hi, k)
        print(vary_report(rows, key))
        if args.out is not None:
            csv_path = write_vary(rows, Path(args.out) / "vary.csv")
            png = plot_stability_diagram(rows, key, Path(args.out) / "vary.png")
            print(f"wrote {csv_path}, {png}")
        return 0
    if args.threshold:
        key, lo, hi = parse_threshold(args.threshold)
        th = threshold(scene, key, lo, hi)
        print(f"threshold {key} = {th.value:.8g} (leading growth rate crosses 0; {len(th.samples)} spectra)")
        return 0
    result = modes(scene, count=args.count, at=args.at, relax=args.relax)
    print(report(result))
    if args.out is not None:
        paths = write_modes(result, args.out)
        png = plot_spectrum(result, Path(args.out) / "spectrum.png")
        print(f"wrote {paths['csv']}, {len(paths['vtu'])} VTU files, {png}")
    return 0


def register(subparsers) -> None:
    c = subparsers.add_parser("modes", help="the spectrum of the linearised rod: growth rates, frequencies, "
                                            "neutral modes; --threshold finds where stability changes")
    scene_args(c)
    c.add_argument("--at", type=float, default=None, metavar="T",
                   help="linearise the state of the scene's run at time T (default: its initial state, "
                        "the perturbation removed)")
    c.add_argument("--count", type=pos_int, default=8, metavar="K", help="leading modes to report (default 8)")
    c.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="write modes.csv, one VTU per mode and spectrum.png here (with --vary: vary.csv, vary.png)")
    c.add_argument("--threshold", default=None, metavar="KEY=A:B",
                   help="the value of KEY in [A, B] where the leading growth rate crosses zero (a vector "
                        "key's component by its index: ends.end_force.0)")
    c.add_argument("--vary", default=None, metavar="KEY=A:B:K",
                   help="the leading growth rate at K equally spaced values of KEY in [A, B] (a stability "
                        "diagram; with --out: vary.csv and vary.png)")
    c.add_argument("--relax", action="store_true", help="drive the scene to rest first (an equilibrium)")
    c.set_defaults(func=cmd_modes)
