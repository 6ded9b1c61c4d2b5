"""Run a scene to its end time, writing the output folder, with a progress bar.

The physics (`Simulation`) knows nothing of files; this module drives it
from output time to output time and hands snapshots to the writers.
"""

from __future__ import annotations

import math
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import BlowUpError, UserError
from .output import OutputWriter
from .scene import Scene, stable_dt_estimate
from .simulation import Simulation

# Blow-up bounds checked at every output time.
EDGE_ERROR_LIMIT = 1e-4      # relative edge-length error
ENERGY_GROWTH_LIMIT = 1e-3   # relative rise of the total energy above its running minimum (no growth)


@dataclass
class RunResult:
    out_dir: Path
    frames: int
    steps: int
    wall_s: float
    last: dict


def default_out_dir(scene: Scene) -> Path:
    return Path("outputs") / scene.name


def prepare_out_dir(out: Path, force: bool) -> None:
    if out.exists() and any(out.iterdir()):
        if not force:
            raise UserError(f"output folder {out} exists and is not empty: pass --force to overwrite it")
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)


def check_health(diag: dict, snap: dict, e_ref: float, scene: Scene, dt: float) -> str | None:
    """Returns why the run looks blown up, or None."""
    finite = all(np.all(np.isfinite(snap[k])) for k in ("x", "v", "omega", "spin")) and all(
        math.isfinite(diag[k]) for k in ("energy", "Tw", "edge_error"))
    hint = (f"run.dt = {dt:.3g} is likely too large (the stability estimate for h = {scene.h:.3g}, "
            f"Γ = {scene.material.gamma:g} is {stable_dt_estimate(scene):.3g}); lower run.dt or use dt = \"auto\"")
    if not finite:
        return f"non-finite state (NaN/inf): {hint}"
    if diag["edge_error"] > EDGE_ERROR_LIMIT:
        return f"edge-length error {diag['edge_error']:.2e} exceeds {EDGE_ERROR_LIMIT:g}: {hint}"
    if diag["energy"] > e_ref * (1.0 + ENERGY_GROWTH_LIMIT) + 1e-12:
        return f"energy rose from {e_ref:.6g} to {diag['energy']:.6g} (> {ENERGY_GROWTH_LIMIT:g} relative): {hint}"
    return None


def run_scene(scene: Scene, out_dir: Path | None = None, arch: str = "cpu", force: bool = False,
              progress: bool = True) -> RunResult:
    out = Path(out_dir) if out_dir is not None else default_out_dir(scene)
    prepare_out_dir(out, force)
    wall0 = time.perf_counter()
    sim = Simulation(scene, arch=arch)
    writer = OutputWriter(out, scene.name, scene.closed)
    writer.write_scene(scene.to_toml())
    try:
        snap = sim.snapshot()
        diag = sim.diagnostics(snap)
        writer.write_frame(snap)
        writer.write_row(diag)
        e_ref = diag["energy"]
        n_out = int(round(scene.run.t_end / scene.run.output_interval))
        bar = _progress(scene.run.t_end, progress)
        for k in range(1, n_out + 1):
            t_target = min(k * scene.run.output_interval, scene.run.t_end)
            remaining = sim.steps_until(t_target)
            chunk = max(1, min(remaining, 500))
            while remaining > 0:
                m = min(chunk, remaining)
                sim.step(m)
                remaining -= m
                if bar is not None:
                    bar.n = round(sim.t, 10)
                    bar.set_postfix_str(f"t={sim.t:.4g} steps={sim.nsteps}", refresh=False)
                    bar.refresh()
            snap = sim.snapshot()
            diag = sim.diagnostics(snap)
            why = check_health(diag, snap, e_ref, scene, sim.dt)
            if why is not None:
                raise BlowUpError(f"run stopped at t = {sim.t:.6g}: {why}; the last good frame is "
                                  f"{writer.entries[-1][1]} (t = {writer.entries[-1][0]:.6g})")
            e_ref = min(e_ref, diag["energy"])
            writer.write_frame(snap)
            writer.write_row(diag)
        if bar is not None:
            bar.close()
    finally:
        writer.close()
    return RunResult(out, writer.frame_count, sim.nsteps, time.perf_counter() - wall0, diag)


def _progress(total: float, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="t", unit_scale=False, file=sys.stderr, dynamic_ncols=True,
                bar_format="{l_bar}{bar}| t={n:.3g}/{total:.3g} [{elapsed}<{remaining}] {postfix}")
