"""Sweeps: `taichirod.sweep` on the embedded Dask cluster vs a shell loop of `taichirod run`.

    python benchmarks/bench_sweep.py [--cases 5] [--nodes 32] [--t-end 30] [--warmup]

The cases: scenes/zajac_unstable.toml with rod.nodes = 32, run.t_end = 30
(the scene's own end, 61 output frames) and twist.total varied over
1.5:2.0:N (N = --cases, default 5). Once the kernels are loaded, one case
takes about 1 s (stepping and writing its frames); loading the kernels (the
implicit step is one large kernel, loaded from Taichi's offline cache and
compiled to machine code by LLVM) takes about 17 s per process.

Measures, in the same run, the wall time of the same N cases:
  (a) the baseline: a loop of `taichirod run SCENE --set rod.nodes=32
      --set twist.total=V --t-end 30 --out DIR/<case> --quiet` subprocesses,
      one after another, as a shell script would run them (each process
      starts Python, initialises Taichi and loads the kernels);
  (b) `taichirod.sweep(SCENE, {"twist.total": "1.5:2.0:N"}, workers=W,
      batch=1, progress=False)` with W = 1 and W = 2: the embedded
      LocalCluster (one process per worker, each loads the kernels once),
      the cluster's start and close included.
Every sweep and the loop write into a fresh tempfile.mkdtemp() folder,
removed afterwards. Prints cases per minute, the ratio loop/sweep, and the
overhead per case of the sweep vs the loop, (sweep wall - loop wall)/cases
(negative: the sweep is cheaper per case), and checks that each case's final
Lk is the same in the sweep and in the loop.

The timings assume a warm Taichi offline cache (any earlier run of this
scene at these nodes); with --warmup one untimed `taichirod run` fills it
first. About 3 minutes on 2 cores with the defaults (the loop, ~20 s per case, is most of it).
"""

import argparse
import csv
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import taichirod as tr
from taichirod.sweep import parse_values

ROOT = Path(__file__).resolve().parents[1]
KEY = "twist.total"


def taichirod_cmd():
    exe = shutil.which("taichirod")
    return [exe] if exe else [sys.executable, "-m", "taichirod"]


def final_lk(case_dir):
    with open(Path(case_dir) / "diagnostics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return float(rows[-1]["Lk"])


def run_loop(scene, values, nodes, t_end):
    """The shell-loop baseline: one `taichirod run` process per case, one after another."""
    out = tempfile.mkdtemp(prefix="bench_sweep_loop_")
    try:
        lks = []
        t0 = time.perf_counter()
        for i, v in enumerate(values):
            d = Path(out) / f"{i:02d}_{KEY}={v!r}"
            cmd = taichirod_cmd() + ["run", str(scene), "--set", f"rod.nodes={nodes}", "--set", f"{KEY}={v!r}",
                                     "--t-end", repr(float(t_end)), "--out", str(d), "--quiet"]
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        for i, v in enumerate(values):
            lks.append(final_lk(Path(out) / f"{i:02d}_{KEY}={v!r}"))
        return wall, lks
    finally:
        shutil.rmtree(out, ignore_errors=True)


def run_sweep(scene, spec, nodes, t_end, workers):
    out = tempfile.mkdtemp(prefix=f"bench_sweep_w{workers}_")
    try:
        t0 = time.perf_counter()
        table = tr.sweep(str(scene), {KEY: spec}, out=out, workers=workers, batch=1, progress=False,
                         sets={"rod.nodes": nodes, "run.t_end": float(t_end)})
        wall = time.perf_counter() - t0
        rows = table.to_dict("records") if hasattr(table, "to_dict") else list(table)
        bad = [r for r in rows if r["status"] != "done"]
        if bad:
            raise SystemExit(f"sweep (workers={workers}): {len(bad)} case(s) not done: "
                             f"{bad[0]['case']}: {bad[0]['status']}: {bad[0]['reason']}")
        rows.sort(key=lambda r: r["index"])
        return wall, [float(r["Lk"]) for r in rows], [float(r["wall_s"]) for r in rows]
    finally:
        shutil.rmtree(out, ignore_errors=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "zajac_unstable.toml"))
    ap.add_argument("--cases", type=int, default=5, help="number of twist.total values in 1.5:2.0")
    ap.add_argument("--nodes", type=int, default=32)
    ap.add_argument("--t-end", type=float, default=30.0)
    ap.add_argument("--workers", default="1,2", help="local-cluster sizes to time (comma list)")
    ap.add_argument("--warmup", action="store_true", help="one untimed `taichirod run` first (fills the cache)")
    args = ap.parse_args()
    scene = Path(args.scene)
    spec = f"1.5:2.0:{args.cases}"
    values = parse_values(KEY, spec)
    n = len(values)
    workers = [int(w) for w in args.workers.split(",")]

    print(f"machine: {platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores, "
          f"{platform.system()} {platform.release()}, Python {platform.python_version()}, arch=cpu")
    print(f"{n} cases: {scene.name}, {KEY} = {spec} ({', '.join(f'{v:g}' for v in values)}), "
          f"rod.nodes = {args.nodes}, run.t_end = {args.t_end:g}, batch = 1")
    sys.stdout.flush()

    if args.warmup:
        d = tempfile.mkdtemp(prefix="bench_sweep_warm_")
        subprocess.run(taichirod_cmd() + ["run", str(scene), "--set", f"rod.nodes={args.nodes}", "--t-end", "0.5",
                                          "--out", str(Path(d) / "w"), "--quiet"], check=True,
                       stdout=subprocess.DEVNULL)
        shutil.rmtree(d, ignore_errors=True)

    sweeps = {}
    for w in workers:
        sweeps[w] = run_sweep(scene, spec, args.nodes, args.t_end, w)
    t_loop, lk_loop = run_loop(scene, values, args.nodes, args.t_end)

    print()
    print("| mode | workers | cases | wall s | cases/min | vs shell loop |")
    print("|---|---:|---:|---:|---:|---:|")
    print(f"| shell loop of `taichirod run` | 1 | {n} | {t_loop:.1f} | {60 * n / t_loop:.1f} | 1.00 |")
    for w, (t, _, _) in sweeps.items():
        print(f"| `taichirod.sweep` (local Dask) | {w} | {n} | {t:.1f} | {60 * n / t:.1f} | {t_loop / t:.2f} |")
    print()
    for w, (t, lks, case_walls) in sweeps.items():
        same = all(a == b or (math.isnan(a) and math.isnan(b)) for a, b in zip(lks, lk_loop))
        med = sorted(case_walls)[len(case_walls) // 2]
        slow = max(case_walls)
        print(f"workers={w}: overhead per case vs the loop (sweep wall - loop wall)/cases = "
              f"{(t - t_loop) / n:+.2f} s; loop/sweep = {t_loop / t:.2f}; loop per case = {t_loop / n:.2f} s; "
              f"case wall_s in sweep.csv: median {med:.2f} s, max {slow:.2f} s (a worker's first case: kernel load); "
              f"final Lk same as the loop: "
              f"{'yes' if same else 'NO'}")


if __name__ == "__main__":
    main()
