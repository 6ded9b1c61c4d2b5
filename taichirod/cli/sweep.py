"""`taichirod sweep SCENE --vary KEY=VALUES ...`: a parameter sweep on Dask (`taichirod.sweep`)."""

from __future__ import annotations

import sys

from ..errors import UserError
from ..sweep import BLOWUP, DONE, ERROR, FINISHED, PENDING, SWEEP_CSV, parse_vary, plan_sweep, read_record, run_plan
from .args import nonneg_int, overrides, pos_int


def cmd_sweep(args) -> int:
    sets = overrides(args)
    vary = [parse_vary(v) for v in args.vary]
    keys = [k for k, _ in vary]
    dup = {k for k in keys if keys.count(k) > 1}
    if dup:
        raise UserError(f"--vary {sorted(dup)[0]}: given twice (one --vary per key)")
    plan = plan_sweep(args.scene, vary, zip=args.zip, sets=sets, out=args.out,
                      checkpoint_every=args.checkpoint_every)
    try:
        rows, n = run_plan(plan, workers=args.workers, scheduler=args.scheduler, batch=args.batch,
                           arch=args.arch, force=args.force, progress=not args.quiet)
    except KeyboardInterrupt:
        done = sum(1 for c in plan.cases if (read_record(plan.out, c.task()) or {}).get("status") in FINISHED)
        print(f"taichirod: interrupted: {done} of {len(plan.cases)} cases finished ({plan.out / SWEEP_CSV}); "
              f"run the same command again to resume the sweep", file=sys.stderr)
        return 130
    failed = n[BLOWUP] + n[ERROR]
    parts = [f"{n[DONE]} done"]
    if n[BLOWUP]:
        parts.append(f"{n[BLOWUP]} blew up")
    if n[ERROR]:
        parts.append(f"{n[ERROR]} failed")
    if n[PENDING]:
        parts.append(f"{n[PENDING]} pending")
    skipped = f", {n['skipped']} already finished" if n["skipped"] else ""
    print(f"sweep of {n['cases']} cases in {plan.out}: {', '.join(parts)}{skipped} ({n['wall_s']:.1f} s); "
          f"table {plan.out / SWEEP_CSV}")
    for r in rows:
        if r["status"] in (BLOWUP, ERROR):
            print(f"  {r['case']}: {r['status']}: {r['reason']}", file=sys.stderr)
    return 3 if failed or n[PENDING] else 0


def register(subparsers) -> None:
    s = subparsers.add_parser(
        "sweep", help="run a parameter sweep (one run per case) on Dask",
        description="Run the scene once per combination of the varied values, each case an ordinary run in "
                    "DIR/<case>/ (as `taichirod run SCENE --set KEY=VALUE ... --out DIR/<case>` writes it), plus "
                    "DIR/sweep.csv (one row per case: values, status, wall time, final/min/max diagnostics) and "
                    "DIR/sweep.toml (the definition). Running the same sweep again resumes it: finished cases "
                    "are skipped, interrupted ones continue from their checkpoints.",
        epilog="VALUES: a list 1.5,1.6,1.7; an inclusive range A:B:N (N values from A to B); integers A..B "
               "(seeds: 0..99). Exit codes: 0 every case done, 2 bad input (nothing ran), 3 some case blew up "
               "or failed (see sweep.csv), 130/143 interrupted.")
    s.add_argument("scene", help="scene file (TOML)")
    s.add_argument("--vary", action="append", default=[], required=True, metavar="KEY=VALUES",
                   help="a varied scene key and its values (repeatable; several make the Cartesian product)")
    s.add_argument("--zip", action="store_true", help="pair the --vary lists element by element instead")
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a fixed override for every case, as for `taichirod run` (repeatable)")
    s.add_argument("--t-end", default=None, metavar="T",
                   help="override run.t_end for every case (a number, or a duration with a unit for [physical] scenes)")
    s.add_argument("--out", default=None, metavar="DIR", help="sweep folder (default outputs/<name>_sweep/)")
    s.add_argument("--workers", type=pos_int, default=None, metavar="N",
                   help="worker processes of the embedded local Dask cluster (default: the CPU cores "
                        "less one, for the driver; at least 1, at most one per task. Measured on 2 cores: "
                        "a 5-case sweep took 32-38 s with 1 worker, 50-89 s with 2, as each worker "
                        "process loads the kernels and competes with the driver)")
    s.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="send the cases to a running Dask cluster instead (its workers must see DIR)")
    s.add_argument("--batch", type=pos_int, default=1, metavar="K",
                   help="pack up to K cases of the same array shapes into one Ensemble per task (default 1)")
    s.add_argument("--arch", default="cpu", choices=["cpu", "gpu", "auto"], help="Taichi backend on the workers")
    s.add_argument("--checkpoint-every", type=nonneg_int, default=None, metavar="K",
                   help="checkpoint every K output frames (default: run.checkpoint_every)")
    s.add_argument("--force", action="store_true", help="start the sweep in DIR afresh (deletes its cases)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_sweep)
