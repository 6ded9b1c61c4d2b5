"""Start-up cost of every bundled scene: where the first seconds of a run go.

    python benchmarks/bench_startup.py [--scenes zajac_unstable,clover] [--warm-only]
                                       [--t-physics 1.0] [--full] [--suite]

For each scene in scenes/ (or --scenes), a fresh Python process measures, in
order:

- import:      `import taichirod`
- setup:       `load_scene` + `Simulation(scene)` (Taichi is initialised here)
- first step:  the first `advance_to` over one step (sim.dt): the kernels are
               compiled, or loaded from Taichi's offline cache, here
- physics:     the rest of a short run, `advance_to(min(t_end, --t-physics))`
               (default: 1 time unit of the scene, or its whole run if shorter)
- diagnostics: the first `sim.diagnostics()` (writhe kernels, NumPy)
- total:       the wall time of the whole process, seen from outside (it
               includes the interpreter's start)

Each scene is measured twice: "warm", with an existing Taichi offline kernel
cache (TAICHIROD_CACHE if set, else ~/.cache/taichirod-bench; the scene is run
once beforehand to fill it, untimed), and "cold", with a fresh empty
TAICHIROD_CACHE temp folder, as after a kernel edit or on a new machine.
--warm-only skips the cold rows (they take minutes: every process compiles
its kernels).

It also times the main job, `taichirod run scenes/zajac_unstable.toml --out
TMP` (warm and cold), as a user runs it. --full times `taichirod run` of
every selected scene to its end (warm): the bundled-scenes table of the
README. --suite also times `python -m pytest -q` (warm; off by default, it
takes many minutes).

Each number is one run, not a best of several. The machine (CPU model, cores)
and the git commit are printed first.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "scenes"
DEFAULT_WARM_CACHE = Path.home() / ".cache" / "taichirod-bench"

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import taichirod as tr
t1 = time.perf_counter()
scene = tr.load_scene(sys.argv[1])
sim = tr.Simulation(scene, arch="cpu")
t2 = time.perf_counter()
sim.advance_to(sim.dt)
t3 = time.perf_counter()
t_short = min(scene.run.t_end, float(sys.argv[2]))
sim.advance_to(t_short)
t4 = time.perf_counter()
d = sim.diagnostics()
t5 = time.perf_counter()
print("BENCH " + json.dumps({"import": t1 - t0, "setup": t2 - t1, "first_step": t3 - t2, "physics": t4 - t3,
                             "diagnostics": t5 - t4, "t_short": t_short, "steps": int(d["steps"]),
                             "integrator": scene.run.integrator, "dynamics": scene.model.dynamics}))
"""


def machine() -> str:
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    try:
        from importlib.metadata import version
        ti_version = version("taichi")
    except Exception:  # noqa: BLE001 - informational only
        ti_version = "?"
    return (f"{model}, {os.cpu_count()} cores ({usable} usable), {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}, taichi {ti_version}")


def commit() -> str:
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                               capture_output=True, text=True).stdout.strip()
        return rev + (" (with uncommitted changes)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"


def env_with_cache(cache: Path) -> dict:
    env = dict(os.environ)
    env["TAICHIROD_CACHE"] = str(cache)
    env.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")
    return env


def child(scene: Path, cache: Path, t_physics: float) -> dict:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", CHILD, str(scene), repr(t_physics)], cwd=ROOT,
                          env=env_with_cache(cache), capture_output=True, text=True)
    total = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{scene.name}: exit {proc.returncode}: {proc.stderr[-1500:]}")
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("BENCH ")][-1]
    out = json.loads(line[len("BENCH "):])
    out["total"] = total
    return out


def taichirod_run(scene: Path, cache: Path, extra=()) -> float:
    """Wall seconds of `taichirod run SCENE --out TMP --quiet` (as `python -m taichirod`)."""
    with tempfile.TemporaryDirectory(prefix="taichirod-bench-out-") as tmp:
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "taichirod", "run", str(scene), "--out", str(Path(tmp) / "out"),
                               "--quiet", *extra], cwd=ROOT, env=env_with_cache(cache), capture_output=True, text=True)
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"taichirod run {scene.name}: exit {proc.returncode}: {proc.stderr[-1500:]}")
    return wall


def row(name: str, cache_kind: str, r: dict) -> str:
    return (f"| {name} | {cache_kind} | {r['integrator']}, {r['dynamics']} | {r['import']:.2f} | {r['setup']:.2f} "
            f"| {r['first_step']:.2f} | {r['physics']:.2f} ({r['t_short']:g} t.u., {r['steps']} steps) "
            f"| {r['diagnostics']:.2f} | {r['total']:.2f} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", default="", help="comma-separated scene names (default: every scenes/*.toml)")
    ap.add_argument("--warm-only", action="store_true", help="skip the cold-cache rows")
    ap.add_argument("--t-physics", type=float, default=1.0,
                    help="end time of the short run, in the scene's time units (default 1.0)")
    ap.add_argument("--full", action="store_true", help="also time `taichirod run` of every scene to its end (warm)")
    ap.add_argument("--suite", action="store_true", help="also time `python -m pytest -q` (warm cache)")
    args = ap.parse_args(argv)

    names = [s for s in args.scenes.split(",") if s] or sorted(p.stem for p in SCENES.glob("*.toml"))
    scenes = [SCENES / f"{n}.toml" for n in names]
    for p in scenes:
        if not p.exists():
            ap.error(f"no such scene: {p}")
    warm = Path(os.environ.get("TAICHIROD_CACHE") or DEFAULT_WARM_CACHE)
    warm.mkdir(parents=True, exist_ok=True)

    # header lines as a Markdown list: the output is included as it is in docs/perf/startup.txt
    cmd = " ".join(["python benchmarks/bench_startup.py", *(argv if argv is not None else sys.argv[1:])])
    print(f"- printed by `{cmd}`")
    print(f"- machine: {machine()}")
    print(f"- commit: {commit()}")
    print(f"- warm: an existing kernel cache ({warm}); cold: a fresh empty TAICHIROD_CACHE per process")
    print(f"- physics: `advance_to(min(t_end, {args.t_physics:g}))` after the first step; one run per number, "
          "seconds")
    print()
    print("| scene | cache | model | import | setup | first step | physics | first diagnostics | total |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|")
    for p in scenes:
        child(p, warm, args.t_physics)                      # fill the warm cache (untimed)
        print(row(p.stem, "warm", child(p, warm, args.t_physics)), flush=True)
        if not args.warm_only:
            with tempfile.TemporaryDirectory(prefix="taichirod-bench-cold-") as cold:
                print(row(p.stem, "cold", child(p, Path(cold), args.t_physics)), flush=True)

    main_job = SCENES / "zajac_unstable.toml"
    print()
    print("| main job | cache | wall s |")
    print("|---|---|---:|")
    taichirod_run(main_job, warm)                           # fill the cache for the CLI's own kernels
    print(f"| `taichirod run scenes/zajac_unstable.toml --out TMP` | warm | {taichirod_run(main_job, warm):.2f} |",
          flush=True)
    if not args.warm_only:
        with tempfile.TemporaryDirectory(prefix="taichirod-bench-cold-") as cold:
            print(f"| `taichirod run scenes/zajac_unstable.toml --out TMP` | cold | "
                  f"{taichirod_run(main_job, Path(cold)):.2f} |", flush=True)

    if args.full:
        print()
        print("| scene | `taichirod run SCENE --out TMP`, warm: wall s |")
        print("|---|---:|")
        for p in scenes:
            print(f"| `{p.name}` | {taichirod_run(p, warm):.1f} |", flush=True)

    if args.suite:
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "pytest", "-q"], cwd=ROOT, env=env_with_cache(warm),
                              capture_output=True, text=True)
        wall = time.perf_counter() - t0
        tail = (proc.stdout.strip().splitlines() or ["?"])[-1]
        print()
        print("| suite | cache | wall s | result |")
        print("|---|---|---:|---|")
        print(f"| `python -m pytest -q` | warm | {wall:.0f} | {tail} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
