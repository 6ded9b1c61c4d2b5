"""Run a scene to its end time, writing the output folder, with a progress bar.

The physics (`Simulation`) knows nothing of files; this module drives it
from output time to output time and hands snapshots to the writers.

Reliability:

* An existing non-empty output folder is refused (nothing in it changes)
  unless `force` (wipe it: only a folder that looks like a run's output) or
  `resume` (continue it from its checkpoint).
* At every output time the state is checked (NaN/inf, edge-length error,
  energy growth). On failure the run stops, the last good frame stays the
  last one listed, a checkpoint of the last good state is written and a
  `BlowUpError` names the time and the likely cause (exit code 3).
* A checkpoint (`checkpoint.npz`, see `checkpoint`) is written after frame 0,
  every `checkpoint_every` output frames, on SIGINT/SIGTERM (then
  `RunInterrupted`, exit code 128 + signal) and at the end. `resume=True`
  continues from it; the diagnostics equal an uninterrupted run's exactly.
* A lock file keeps two processes from writing one folder at once.
"""

from __future__ import annotations

import math
import shutil
import signal
import sys
import threading
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
from tqdm import tqdm

from .checkpoint import (BLOWUP, CHECKPOINT_NAME, FINAL, INITIAL, INTERRUPT, PERIODIC, Checkpoint,
                         checkpoint_path, load_checkpoint, save_checkpoint)
from .errors import BlowUpError, SceneError, UserError
from .health import (CONTACT_SHARE, EDGE_ERROR_LIMIT, ENERGY_GROWTH_LIMIT, GROWING_ENERGY_LIMIT,  # noqa: F401
                     GROWTH_STEP_LIMIT, THERMAL_ENERGY_CAP, check_health, energy_limit, likely_cause,
                     next_energy_reference)
from .integrators.step_size import contact_dt_limit, min_step, stable_dt_estimate  # noqa: F401
from .locks import LOCK_NAME, FolderLock
from .output import OutputWriter, read_diagnostics
from .scene import AUTO, Scene, scene_from_toml, t_end_overrides
from .simulation import Simulation

DEFAULT_CHECKPOINT_EVERY = 10
CHUNK_WALL_S = 0.2           # wall time per kernel launch between signal / progress checks
FIRST_CHUNK_STEPS = 16       # steps of the first launch (it also compiles the kernels: no rate from it)
CHUNK_GROWTH_MAX = 4.0       # a launch at most this many times the last one's steps
MAX_CHUNK_STEPS = 1_000_000  # steps per launch at most (a cheap rod still checks signals now and then)
FRAME_ROUNDING = 1e-9        # t_end / output_interval within this of an integer: that many frames, not one more

# Resource bounds (the scene schema has no upper limits; a run past these would
# exhaust memory or never finish, so it is refused like any bad value).
MAX_NODES = 10_000_000
MAX_FRAMES = 1_000_000
MAX_STEPS = 10**12

# what NaN/inf raise once they reach Python code (int(nan), math.log(inf) ...)
NUMERIC_ERRORS = (ArithmeticError, ValueError)


@dataclass
class RunResult:
    out_dir: Path
    frames: int
    steps: int
    wall_s: float
    last: dict
    resumed_from: float | None = None      # checkpoint time when resumed
    already_complete: bool = False         # resumed a run that had already reached run.t_end
    checkpoint: Path | None = None


class RunInterrupted(Exception):
    """SIGINT/SIGTERM stopped the run after writing a checkpoint."""

    def __init__(self, signum: int, t: float, out: Path, checkpoint: Path):
        self.signum = signum
        self.exit_code = 128 + int(signum)
        self.t = t
        self.checkpoint = checkpoint
        name = signal.Signals(signum).name
        super().__init__(f"{name} at t = {t:.6g}: checkpoint written to {checkpoint}; "
                         f"continue with `taichirod run --resume {out}`")


# -- scene checks ------------------------------------------------------------
def output_frames(scene: Scene) -> int:
    """Number of output intervals (frames after frame 0)."""
    return max(1, math.ceil(scene.run.t_end / scene.run.output_interval - FRAME_ROUNDING))


def preflight(scene: Scene) -> None:
    """Refuse scenes that are valid but could not run: too many nodes, frames
    or steps, or an 'auto' step that underflows. Raises `SceneError`."""
    n = scene.rod.nodes
    if n > MAX_NODES:
        raise SceneError("rod.nodes", f"expected <= {MAX_NODES} (memory), got {n}")
    t_end, interval = scene.run.t_end, scene.run.output_interval
    frames = t_end / interval
    if not frames <= MAX_FRAMES:
        raise SceneError("run.output_interval", f"expected at most {MAX_FRAMES} output frames "
                                                f"(run.t_end / run.output_interval), got {frames:.3g}")
    implicit = getattr(scene.run, "integrator", "rk4") == "implicit"
    try:
        if scene.run.dt != AUTO:
            raw = float(scene.run.dt)
        elif implicit:            # adaptive: no step count to foresee, only the contact limit to compute
            raw = contact_dt_limit(scene)
            if not math.isfinite(raw):
                return
        else:
            raw = stable_dt_estimate(scene)
    except ArithmeticError as exc:    # e.g. a tiny contact.radius: 1/a² overflows
        contact = getattr(scene, "contact", None)
        key = "contact.radius" if contact is not None and getattr(contact, "enabled", False) else "run.dt"
        raise SceneError(key, f"the stable step estimate cannot be computed for these values ({exc})") from None
    what = f'"auto" (= {raw:.3g} from h = {scene.h:.3g})' if scene.run.dt == AUTO else f"{raw:.3g}"
    if not (raw > 0 and math.isfinite(raw) and math.isfinite(interval / raw)):
        raise SceneError("run.dt", f"expected a usable step, got {what}")
    steps = t_end / raw
    if not steps <= MAX_STEPS:
        raise SceneError("run.dt", f"expected at most {MAX_STEPS:.0e} steps (run.t_end / run.dt), "
                                   f"got {steps:.3g} with run.dt = {what}")


def _scene_diff(a: dict, b: dict, prefix: str = "") -> str | None:
    for k in sorted(set(a) | set(b)):
        p = f"{prefix}.{k}" if prefix else k
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            d = _scene_diff(va, vb, p)
            if d:
                return d
        elif va != vb:
            return f"{p} ({va!r} there, {vb!r} in the checkpoint)"
    return None


def load_resume_scene(out, t_end: float | None = None) -> Scene:
    """The scene of output folder `out` (its scene.toml) for `--resume`;
    `t_end` extends (or shortens, not below the checkpoint) run.t_end."""
    out = Path(out)
    if not out.is_dir():
        raise UserError(f"--resume: {out} is not a folder")
    ckpt = load_checkpoint(checkpoint_path(out))
    scene_file = out / "scene.toml"
    if not scene_file.is_file():
        raise UserError(f"--resume: {scene_file} is missing")
    try:
        text = scene_file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError("", f"cannot read scene file {scene_file}: {exc}") from None
    scene = scene_from_toml(text, name=out.name, source=str(scene_file),
                            overrides=t_end_overrides(t_end) if t_end is not None else None)
    check_resume_scene(scene, ckpt, scene_file)
    return scene


def check_resume_scene(scene: Scene, ckpt: Checkpoint, where="the scene") -> None:
    try:
        saved = scene_from_toml(ckpt.scene_toml, name=scene.name, source="checkpoint")
    except SceneError as exc:
        raise UserError(f"--resume: the checkpoint's scene is unreadable: {exc}") from None
    a, b = scene.as_dict(), saved.as_dict()
    a["run"].pop("t_end")
    b["run"].pop("t_end")
    diff = _scene_diff(a, b)
    if diff:
        raise UserError(f"--resume: {where} differs from the checkpoint at {diff}: "
                        f"a resumed run must continue the same scene (start afresh with --force)")
    if scene.run.t_end < ckpt.t - 1e-9 * max(1.0, ckpt.t):
        raise SceneError("run.t_end", f"expected >= {ckpt.t:.6g}, the checkpoint's time, got {scene.run.t_end}")


# -- output folder -------------------------------------------------------------
def default_out_dir(scene: Scene) -> Path:
    return Path("outputs") / scene.name


def _entries(out: Path) -> list[Path]:
    return [p for p in out.iterdir() if p.name != LOCK_NAME]


def looks_like_output(out: Path) -> bool:
    return ((out / "scene.toml").is_file() or (out / "diagnostics.csv").is_file()
            or (out / CHECKPOINT_NAME).is_file() or any(out.glob("*.pvd")))


def refuse_existing(out: Path, force: bool) -> None:
    """Raise (changing nothing) unless `out` is free to write or `force` may wipe it."""
    if out.exists() and not out.is_dir():
        raise UserError(f"output folder {out} exists and is not a folder")
    if not out.exists() or not _entries(out):
        return
    if not force:
        hint = (f" or --resume {out} to continue it" if (out / CHECKPOINT_NAME).is_file() else "")
        raise UserError(f"output folder {out} exists and is not empty: pass --force to overwrite it{hint}")
    if not looks_like_output(out):
        raise UserError(f"--force: {out} does not look like a taichirod output folder (no scene.toml, "
                        f"diagnostics.csv or .pvd): refusing to delete it")


def _clear(out: Path) -> None:
    for p in _entries(out):
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink()


_FolderLock = FolderLock      # the name tests/test_reliability.py uses


class _Signals:
    """SIGINT/SIGTERM set a flag the run loop checks between kernel launches;
    a second signal stops at once (KeyboardInterrupt)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signum: int | None = None
        self._old = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                old = signal.getsignal(s)
                if old is signal.SIG_IGN:         # e.g. a background job: keep ignoring
                    continue
                self._old[s] = old
                signal.signal(s, self._handle)
        return self

    def _handle(self, signum, frame):
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum

    def __exit__(self, *exc):
        for s, old in self._old.items():
            signal.signal(s, old)
        return False


# -- the run loop (one home: `run_scene` and a sweep's batches) ---------------------------------
def _finite_state(snaps) -> bool:
    return all(np.all(np.isfinite(s[k])) for s in snaps for k in ("x", "v", "omega"))


def write_first_frames(sim, writers) -> list[dict] | None:
    """Frame 0 and its diagnostics row of every rod of `sim` (a `Simulation` or an `Ensemble`, one
    writer per rod); None, writing nothing, when the initial state is not finite."""
    with np.errstate(all="ignore"):
        snaps = sim.snapshots()
        diags = [sim.diagnostics(s, rod=b) for b, s in enumerate(snaps)]
    if not _finite_state(snaps):
        return None
    for writer, snap, diag in zip(writers, snaps, diags):
        writer.write_frame(snap)
        writer.write_row(diag)
    return diags


def rod_checkpoint(state: dict, writer: OutputWriter, e_ref: float, scene_toml: str, reason: str, arch: str,
                   checkpoint_every: int, complete: bool = False) -> Checkpoint:
    """The checkpoint of one rod's folder: its state, its writer's position and its health reference."""
    return Checkpoint(state=state, frame=writer.frame_count - 1, writer=writer.state(), e_ref=e_ref,
                      scene_toml=scene_toml, reason=reason, complete=complete,
                      extra={"arch": arch, "checkpoint_every": checkpoint_every})


def _next_chunk(chunk: int, wall: float) -> int:
    """Steps of the next launch: about CHUNK_WALL_S of wall time at the last launch's rate."""
    target = CHUNK_WALL_S * chunk / max(wall, 1e-9)
    return int(min(max(1.0, target), CHUNK_GROWTH_MAX * chunk, MAX_CHUNK_STEPS))


def _advance(sim, t_target: float, chunk: int, scene: Scene, contact: bool, fail) -> int:
    """One launch of at most `chunk` steps towards `t_target`; returns the next launch's steps."""
    wall = time.perf_counter()
    try:
        with np.errstate(all="ignore"):
            sim.advance(t_target, chunk)
    except NUMERIC_ERRORS as exc:     # NaN/inf reached Python code (e.g. regridding)
        fail(sim.t, f"the integration failed ({type(exc).__name__}: {exc}); "
                    f"{likely_cause(scene, sim.dt, None, contact)}")
    if sim.failed:
        fail(sim.t, f"the adaptive step fell below {min_step(scene):.3g} "
                    f"(rejected {sim.rejected} attempts); {likely_cause(scene, sim.dt, None, contact)}")
    return _next_chunk(chunk, time.perf_counter() - wall)


def _checked_frame(sim, scenes: list, e_refs: list, contact: bool, fail) -> tuple[list, list]:
    """Every rod's snapshot and diagnostics at an output time, each rod's health checked."""
    try:
        with np.errstate(all="ignore"):
            snaps = sim.snapshots()
            diags = [sim.diagnostics(s, rod=b) for b, s in enumerate(snaps)]
            whys = [check_health(diags[b], snaps[b], e_refs[b], scenes[b], snaps[b]["dt"], contact)
                    for b in range(len(snaps))]
    except NUMERIC_ERRORS as exc:
        whys = [f"the diagnostics failed ({type(exc).__name__}: {exc}); "
                f"{likely_cause(scenes[0], sim.dt, None, contact)}"]
    why = next((w for w in whys if w is not None), None)
    if why is not None:
        fail(sim.t, why)
    return snaps, diags


def run_frames(sim, scenes: list, writers: list, e_refs: list, first: int, last: int, fail,
               on_chunk: Callable[[bool], None] | None = None,
               on_frame: Callable[[int, list], None] | None = None) -> list | None:
    """The run loop: for output frames `first`..`last`, advance every rod of `sim` (a `Simulation`,
    or an `Ensemble` with one scene and writer per rod) to the frame's time in launches of about
    CHUNK_WALL_S wall seconds, check each rod's health and write each rod's frame and diagnostics
    row; `e_refs` (each rod's health reference) is updated in place.

    `fail(t, why)` must raise (a lone run: a `BlowUpError` with a checkpoint; a batch: it gives up).
    `on_chunk(first_launch)` runs after each launch (progress, signals), `on_frame(k, diags)` after
    frame k is written. Returns the last frame's diagnostics (None when no frame was due)."""
    scene = scenes[0]
    contact = bool(getattr(sim, "contact", False))
    chunk, first_launch, diags = FIRST_CHUNK_STEPS, True, None
    for k in range(first, last + 1):
        t_target = min(k * scene.run.output_interval, scene.run.t_end)
        while not sim.reached(t_target):
            chunk = _advance(sim, t_target, chunk, scene, contact, fail)
            if on_chunk is not None:
                on_chunk(first_launch)
            first_launch = False
        snaps, diags = _checked_frame(sim, scenes, e_refs, contact, fail)
        for b, (writer, snap, diag) in enumerate(zip(writers, snaps, diags)):
            e_refs[b] = next_energy_reference(scenes[b], e_refs[b], diag["energy"])
            writer.write_frame(snap)
            writer.write_row(diag)
        if on_frame is not None:
            on_frame(k, diags)
    return diags


# -- the run ---------------------------------------------------------------------
def _claim_folder(scene: Scene, out: Path, force: bool, resume: bool) -> Checkpoint | None:
    """Check that `out` may be written (changing nothing); the checkpoint to resume from, if resuming."""
    if not resume:
        refuse_existing(out, force)          # before anything changes
        return None
    if force:
        raise UserError("--resume and --force exclude each other")
    ckpt = load_checkpoint(checkpoint_path(out))
    check_resume_scene(scene, ckpt)
    return ckpt


def _make_simulation(scene: Scene, arch: str) -> Simulation:
    try:
        with np.errstate(all="ignore"):
            return Simulation(scene, arch=arch)
    except NUMERIC_ERRORS as exc:      # valid but absurd values (e.g. rod.length = 1e308)
        raise SceneError("", f"cannot set up the rod from these scene values "
                             f"({type(exc).__name__}: {exc})") from None


class _Run:
    """One `run_scene` in progress: its simulation, writer, health reference and checkpoints."""

    def __init__(self, scene: Scene, out: Path, arch: str, checkpoint_every: int, sig: "_Signals"):
        self.scene, self.out, self.sig, self.checkpoint_every = scene, out, sig, checkpoint_every
        self.sim = _make_simulation(scene, arch)
        self.ck_path = checkpoint_path(out)
        self.scene_toml = scene.to_toml()
        self.writer = None
        self.bar = None
        self.e_refs = [0.0]                 # the health check's energy reference (`run_frames` updates it)
        self.good_state = None

    def save(self, reason: str, state=None, complete: bool = False) -> None:
        state = self.sim.state_dict() if state is None else state
        save_checkpoint(self.ck_path, rod_checkpoint(state, self.writer, self.e_refs[0], self.scene_toml, reason,
                                                     self.sim.arch, self.checkpoint_every, complete))

    def blow_up(self, t_bad: float, why: str):
        self.save(BLOWUP, state=self.good_state)
        t_good, f_good = self.writer.entries[-1]
        raise BlowUpError(f"run stopped at t = {t_bad:.6g}: {why}; the last good frame is "
                          f"{self.out / f_good} (t = {t_good:.6g}), its state is in {self.ck_path}")

    def check_signal(self) -> None:
        if self.sig.signum is None:
            return
        if self.bar is not None:
            self.bar.close()
        self.save(INTERRUPT)
        raise RunInterrupted(self.sig.signum, self.sim.t, self.out, self.ck_path)

    def start(self, ckpt: Checkpoint | None) -> dict:
        """The writer opened, fresh (frame 0 written, the initial checkpoint) or at the checkpoint;
        returns the last diagnostics row."""
        scene = self.scene
        if ckpt is not None:
            self.sim.load_state_dict(ckpt.state)
            self.writer = OutputWriter(self.out, scene.name, scene.closed, resume_state=ckpt.writer)
            if scene.run.t_end != _ckpt_t_end(ckpt):
                self.writer.write_scene(self.scene_toml)
            self.e_refs[0] = ckpt.e_ref
            return _last_row(self.writer)
        self.writer = OutputWriter(self.out, scene.name, scene.closed)
        self.writer.write_scene(self.scene_toml)
        diags = write_first_frames(self.sim, [self.writer])
        if diags is None:
            self.writer.close()
            raise BlowUpError("the initial state (t = 0) is not finite (NaN/inf): check the [rod] and "
                              "[twist] values; no frame was written")
        self.e_refs[0] = diags[0]["energy"]
        self.save(INITIAL)
        return diags[0]

    def on_chunk(self, first_launch: bool) -> None:
        sim, bar = self.sim, self.bar
        if bar is not None:
            bar.n = round(sim.t, 10)
            if first_launch:       # the first launch compiled the kernels: no rate from it
                _restart_rate(bar)
            bar.set_postfix_str(f"t={sim.t:.4g} dt={sim.dt:.3g} steps={sim.nsteps}", refresh=False)
            bar.refresh()
        self.check_signal()

    def advance(self, first: int, last: int, progress: bool, on_frame) -> dict | None:
        """Frames `first`..`last` (a checkpoint every `checkpoint_every` frames, signals checked), then
        the final checkpoint; returns the last frame's diagnostics."""
        every = self.checkpoint_every

        def frame_written(k, diags):
            self.good_state = self.sim.state_dict()
            if on_frame is not None:
                on_frame(k, diags[0])
            if every and k % every == 0 and k < last:
                self.save(PERIODIC, state=self.good_state)
            self.check_signal()

        self.good_state = self.sim.state_dict()
        self.bar = _progress(self.scene.run.t_end, progress, self.sim.t)
        self.check_signal()
        diags = run_frames(self.sim, [self.scene], [self.writer], self.e_refs, first, last, self.blow_up,
                           on_chunk=self.on_chunk, on_frame=frame_written)
        self.save(FINAL, state=self.good_state, complete=True)
        return None if diags is None else diags[0]

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
        if self.writer is not None:
            self.writer.close()


def run_scene(scene: Scene, out_dir: Path | None = None, arch: str = "cpu", force: bool = False,
              progress: bool = True, resume: bool = False, checkpoint_every: int = DEFAULT_CHECKPOINT_EVERY,
              on_frame: Callable[[int, dict], None] | None = None) -> RunResult:
    """Run `scene` into `out_dir` (default outputs/<name>/).

    `resume=True` continues the run in `out_dir` from its checkpoint (the
    scene must be that run's, see `load_resume_scene`). `on_frame(k, diag)`
    is called after frame k is written."""
    out = Path(out_dir) if out_dir is not None else default_out_dir(scene)
    preflight(scene)
    checkpoint_every = int(checkpoint_every)
    if checkpoint_every < 0:
        raise UserError(f"--checkpoint-every: expected an integer >= 0, got {checkpoint_every}")
    ckpt = _claim_folder(scene, out, force, resume)
    out.mkdir(parents=True, exist_ok=True)
    lock = FolderLock(out)
    try:
        if not resume:
            _clear(out)
        with _Signals() as sig:
            wall0 = time.perf_counter()
            run = _Run(scene, out, arch, checkpoint_every, sig)
            diag = run.start(ckpt)
            try:
                first, last = run.writer.frame_count, output_frames(scene)
                if resume and first > last:
                    run.save(FINAL, complete=True)
                    return RunResult(out, run.writer.frame_count, run.sim.nsteps, time.perf_counter() - wall0,
                                     diag, resumed_from=ckpt.t, already_complete=True, checkpoint=run.ck_path)
                diag = run.advance(first, last, progress, on_frame) or diag
            finally:
                run.close()
    finally:
        lock.release()
    return RunResult(out, run.writer.frame_count, run.sim.nsteps, time.perf_counter() - wall0, diag,
                     resumed_from=ckpt.t if ckpt is not None else None, checkpoint=run.ck_path)


def _ckpt_t_end(ckpt: Checkpoint) -> float:
    return float(tomllib.loads(ckpt.scene_toml)["run"]["t_end"])


def _last_row(writer: OutputWriter) -> dict:
    d = read_diagnostics(writer.csv_path)
    return {k: float(v[-1]) for k, v in d.items()}


def _progress(total: float, enabled: bool, start: float = 0.0):
    if not enabled:
        return None
    bar = tqdm(total=total, unit="t", unit_scale=False, file=sys.stderr, dynamic_ncols=True,
               bar_format="{l_bar}{bar}| t={n:.3g}/{total:.3g} [{elapsed}<{remaining}] {postfix}")
    bar.n = round(start, 10)
    bar.set_postfix_str("compiling kernels…", refresh=True)
    return bar


def _restart_rate(bar) -> None:
    """Measure the rate (and so the ETA) from now on: the first launch included
    the kernels' compilation, which says nothing about the time left."""
    bar.start_t = bar._time()
    bar.last_print_t = bar.start_t
    bar.initial = bar.n
    bar.last_print_n = bar.n
