"""Cost of one self-contact evaluation: spatial hash vs brute force.

    python benchmarks/bench_contact.py [--sizes 1000 10000 100000] [--brute-max 10000]
                                       [--repeats 5] [--arch cpu|gpu|auto]

Configuration: a compact random walk of N unit steps folded (reflected) into
a cube holding `--density` nodes per unit volume (0.05: a dense, self-crossing
chain), filament radius a = 2.5 steps, cutoff 1.5·2a, exclusion 15 nodes
(3·2a of arclength) — the scenes' contact settings in units of the edge
length. One evaluation is what every RK stage does: copy the stage positions,
rebuild the hash (a serial counting sort, O(N)) and sum the pair forces of
each node over the 27 neighbouring cells (parallel over nodes). Brute force
sums over all N nodes for each node (O(N²)).

The first call of a kernel compiles it: every timing is taken after one
warm-up call, over `--repeats` calls each ended by ti.sync(); the table gives
the median and, in brackets, the fastest call (on a shared or virtual
machine the median can wander by 2× between runs; the minimum is steadier).
Brute force is run up to --brute-max nodes; above that its time is
extrapolated as t(N_max)·(N/N_max)² and marked '~ (extrapolated)'. Where both
ran, the table also checks that they found the same pairs and forces.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np
import taichi as ti

from taichirod import contact
from taichirod import layout as L
from taichirod.runtime import init_taichi


def compact_walk(n, density, seed=0):
    rng = np.random.default_rng(seed)
    side = (n / density) ** (1.0 / 3.0)
    steps = rng.standard_normal((n, 3))
    steps /= np.linalg.norm(steps, axis=1, keepdims=True)
    x = np.cumsum(steps, axis=0) + 0.5 * side
    x = np.mod(x, 2.0 * side)
    return side - np.abs(x - side) - 0.5 * side


class Probe:
    """Preallocated Taichi arrays for repeated contact evaluations of one configuration."""

    def __init__(self, x, radius=2.5, cutoff=1.5, exclusion_nodes=15, strength=1.0):
        n = len(x)
        self.n = n
        par = np.zeros((1, L.NP))
        par[0, L.P_H] = 1.0
        par[0, L.P_CRAD] = radius
        par[0, L.P_CSTR] = strength / radius ** 3
        par[0, L.P_CEXCL] = exclusion_nodes
        par[0, L.P_CCUT] = cutoff * 2.0 * radius
        self.x = ti.Vector.ndarray(3, ti.f64, shape=(1, n))
        self.x.from_numpy(np.ascontiguousarray(x[None], dtype=np.float64))
        self.par = ti.ndarray(ti.f64, shape=(1, L.NP))
        self.par.from_numpy(par)
        self.wv = ti.Vector.ndarray(3, ti.f64, shape=(1, n, L.NV))
        self.cells = ti.ndarray(ti.i32, shape=(1, contact.cells_size(n)))
        self.force = ti.Vector.ndarray(3, ti.f64, shape=(1, n))
        self.energy = ti.ndarray(ti.f64, shape=(1, n))
        self.count = ti.ndarray(ti.i32, shape=(1, n))
        self.jsum = ti.ndarray(ti.i32, shape=(1, n))

    def __call__(self, use_hash: bool):
        contact.contact_probe(self.x, self.wv, self.par, self.cells, self.force, self.energy, self.count,
                              self.jsum, int(use_hash), True)
        ti.sync()

    def result(self):
        return {"force": self.force.to_numpy()[0], "count": self.count.to_numpy()[0],
                "jsum": self.jsum.to_numpy()[0]}

    def time(self, use_hash: bool, repeats: int):
        """(median, min) seconds of one evaluation, after a warm-up call."""
        self(use_hash)                       # warm-up: compiles on the first call
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            self(use_hash)
            ts.append(time.perf_counter() - t0)
        return statistics.median(ts), min(ts)


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return (f"{platform.platform()} | {cpu} | {os.cpu_count()} CPUs | Python {platform.python_version()} | "
            f"taichi {ti.__version__}")


def fmt_time(t: float) -> str:
    if t < 1e-3:
        return f"{t * 1e6:8.1f} µs"
    if t < 1.0:
        return f"{t * 1e3:8.2f} ms"
    return f"{t:8.2f} s "


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10_000, 100_000])
    ap.add_argument("--brute-max", type=int, default=10_000, help="largest N run by brute force")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--density", type=float, default=0.05, help="nodes per unit volume (unit steps)")
    ap.add_argument("--arch", default="cpu", choices=["cpu", "gpu", "auto"])
    args = ap.parse_args(argv)

    arch = init_taichi(args.arch)
    print(f"machine: {machine()}")
    print(f"taichi arch: {arch}; compact random walk, unit steps, density {args.density:g}/unit³, "
          f"a = 2.5, cutoff 1.5·2a, exclusion 15 nodes; median of {args.repeats} after a warm-up call")
    header = (f"{'N':>8} {'pairs/node':>10} {'hash median (min)':>22} {'hash/node':>11} {'brute median (min)':>24} "
              f"{'brute/node':>11} {'speed-up':>9}  check")
    print(header)
    print("-" * len(header))
    last_brute = None
    for n in args.sizes:
        x = compact_walk(n, args.density, seed=n)
        p = Probe(x)
        t_hash, m_hash = p.time(True, args.repeats)
        res_h = p.result()
        pairs = res_h["count"].mean()
        check = ""
        if n <= args.brute_max:
            t_brute, m_brute = p.time(False, args.repeats if n <= 10_000 else 1)
            res_b = p.result()
            same = (np.array_equal(res_h["count"], res_b["count"]) and np.array_equal(res_h["jsum"], res_b["jsum"]))
            scale = max(np.abs(res_b["force"]).max(), 1e-300)
            err = np.abs(res_h["force"] - res_b["force"]).max() / scale
            check = f"same pairs: {same}, max |Δf|/max|f| = {err:.1e}"
            brute = f"{fmt_time(t_brute)} ({fmt_time(m_brute).strip()})"
            last_brute = (n, t_brute)
        elif last_brute is not None:
            t_brute = last_brute[1] * (n / last_brute[0]) ** 2
            brute = f"~{fmt_time(t_brute).strip()} (extrapolated)"
            check = f"brute force extrapolated from N = {last_brute[0]} as N²"
        else:
            t_brute = float("nan")
            brute = "skipped"
        speed = t_brute / t_hash if t_brute == t_brute else float("nan")
        hashed = f"{fmt_time(t_hash)} ({fmt_time(m_hash).strip()})"
        print(f"{n:>8} {pairs:>10.1f} {hashed:>22} {t_hash / n * 1e9:>8.0f} ns {brute:>24} "
              f"{t_brute / n * 1e9:>8.0f} ns {speed:>9.1f}  {check}")


if __name__ == "__main__":
    main()
