"""Benchmark: render 200 frames of a 256-node rod into a movie (target: under a minute).

    python benchmarks/bench_render.py [--frames 200] [--nodes 256] [--size 800x600] [--gif]

The run is generated here, into a temporary folder (zajac_unstable with rod.nodes = N, output
every 0.01 time units), then `taichirod.render.render_movie` writes an mp4 (and with --gif a gif
as well). Prints the machine and the seconds of each stage.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--nodes", type=int, default=256)
    ap.add_argument("--size", default="800x600")
    ap.add_argument("--gif", action="store_true", help="also time a gif of the same frames")
    args = ap.parse_args(argv)

    from taichirod.render import _load_all, load_run, parse_size, render_movie
    from taichirod.runner import run_scene
    from taichirod.runtime import init_taichi
    from taichirod.scene import load_scene

    size = parse_size(args.size)
    dt_out = 0.01
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_render_") as tmp:
        out = Path(tmp) / "run"
        scene = load_scene(ROOT / "scenes" / "zajac_unstable.toml",
                           {"rod.nodes": args.nodes, "run.output_interval": dt_out,
                            "run.t_end": round((args.frames - 1) * dt_out, 10)})
        init_taichi("cpu")
        t0 = time.perf_counter()
        res = run_scene(scene, out, arch="cpu", force=True, progress=False)
        rows.append(("simulate (not rendering)", time.perf_counter() - t0))
        run = load_run(out)
        assert len(run) == args.frames, (len(run), args.frames)

        t0 = time.perf_counter()
        frames = _load_all(run, "twist")
        rows.append((f"read {len(frames)} VTU frames", time.perf_counter() - t0))

        t0 = time.perf_counter()
        mp4 = render_movie(out, out / "movie.mp4", size=size, progress=False, run=run, frames=frames)
        t_mp4 = time.perf_counter() - t0
        rows.append((f"render mp4 {size[0]}x{size[1]}", t_mp4))
        mp4_bytes = mp4.stat().st_size

        t0 = time.perf_counter()
        render_movie(out, out / "movie_cli.mp4", size=size, progress=False)  # what `taichirod render` does
        t_total = time.perf_counter() - t0
        rows.append(("read + render mp4 (as the CLI)", t_total))

        if args.gif:
            t0 = time.perf_counter()
            render_movie(out, out / "movie.gif", size=size, progress=False, run=run, frames=frames)
            rows.append((f"render gif {size[0]}x{size[1]}", time.perf_counter() - t0))

    print(f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs, python {platform.python_version()}")
    print(f"run: zajac_unstable, {args.nodes} nodes, {args.frames} frames ({res.steps} steps); "
          f"mp4 {mp4_bytes / 1e6:.2f} MB")
    w = max(len(r[0]) for r in rows)
    print(f"{'stage':<{w}}  {'seconds':>8}  {'ms/frame':>8}")
    for name, sec in rows:
        per = f"{1000 * sec / args.frames:8.1f}" if not name.startswith("simulate") else " " * 8
        print(f"{name:<{w}}  {sec:8.2f}  {per}")
    ok = t_total < 60.0
    print(f"target: 200-frame movie under 60 s -> {'OK' if ok else 'MISSED'} ({t_total:.1f} s)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
