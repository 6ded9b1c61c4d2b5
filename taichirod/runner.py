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

from . import checkpoint as CK
from .errors import BlowUpError, SceneError, UserError
from .output import OutputWriter, read_diagnostics
from .scene import AUTO, Scene, contact_dt_limit, scene_from_toml, stable_dt_estimate
from .simulation import Simulation

# Blow-up bounds checked at every output time.
EDGE_ERROR_LIMIT = 1e-4      # relative edge-length error
ENERGY_GROWTH_LIMIT = 1e-3   # relative rise of the total energy above its running minimum (no growth)
GROWING_ENERGY_LIMIT = 100.0  # growing rod (growth.rate > 0 feeds energy in): rise over the previous frame
THERMAL_ENERGY_CAP = 50.0     # thermal runs: energy above the start's + this·N·kT is a blow-up
CONTACT_SHARE = 0.1          # contact energy above this share of the total: blame the contact
GROWTH_STEP_LIMIT = 0.05     # growth r·dt per step above this: blame growth.rate

DEFAULT_CHECKPOINT_EVERY = 10
CHUNK_WALL_S = 0.2           # wall time per kernel launch between signal / progress checks

# Resource bounds (the scene schema has no upper limits; a run past these would
# exhaust memory or never finish, so it is refused like any bad value).
MAX_NODES = 10_000_000
MAX_FRAMES = 1_000_000
MAX_STEPS = 10**12

LOCK_NAME = ".taichirod.lock"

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
    return max(1, math.ceil(scene.run.t_end / scene.run.output_interval - 1e-9))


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
    ckpt = CK.load_checkpoint(CK.checkpoint_path(out))
    scene_file = out / "scene.toml"
    if not scene_file.is_file():
        raise UserError(f"--resume: {scene_file} is missing")
    try:
        text = scene_file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError("", f"cannot read scene file {scene_file}: {exc}") from None
    scene = scene_from_toml(text, name=out.name, source=str(scene_file),
                            overrides={"run.t_end": t_end} if t_end is not None else None)
    check_resume_scene(scene, ckpt, scene_file)
    return scene


def check_resume_scene(scene: Scene, ckpt: CK.Checkpoint, where="the scene") -> None:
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
            or (out / CK.CHECKPOINT_NAME).is_file() or any(out.glob("*.pvd")))


def refuse_existing(out: Path, force: bool) -> None:
    """Raise (changing nothing) unless `out` is free to write or `force` may wipe it."""
    if out.exists() and not out.is_dir():
        raise UserError(f"output folder {out} exists and is not a folder")
    if not out.exists() or not _entries(out):
        return
    if not force:
        hint = (f" or --resume {out} to continue it" if (out / CK.CHECKPOINT_NAME).is_file() else "")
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


class _FolderLock:
    """An exclusive lock on an output folder (flock; a no-op where unsupported)."""

    def __init__(self, out: Path):
        self.path = Path(out) / LOCK_NAME
        self.fh = None
        try:
            import fcntl
        except ImportError:       # not POSIX
            return
        fh = open(self.path, "a+")
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise UserError(f"output folder {out} is being written by another taichirod process "
                            f"(lock {self.path})") from None
        self.fh = fh

    def release(self) -> None:
        if self.fh is not None:
            try:
                self.path.unlink()
            except OSError:
                pass
            self.fh.close()
            self.fh = None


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


# -- health --------------------------------------------------------------------
def likely_cause(scene: Scene, dt: float, diag: dict | None = None, contact: bool = False) -> str:
    """One clause naming the scene key most likely responsible for a blow-up."""
    est = stable_dt_estimate(scene)
    growth = getattr(scene, "growth", None)
    rate = float(getattr(growth, "rate", 0.0) or 0.0) if growth is not None else 0.0
    if not rate * dt <= GROWTH_STEP_LIMIT:
        return (f"growth.rate = {rate:.3g} is likely too fast for the step (h grows by e^(r·dt) = "
                f"e^{rate * dt:.3g} per step): lower growth.rate or run.dt")
    if getattr(scene.run, "integrator", "rk4") == "implicit":
        if _kT(scene) > 0.0:
            dt_part = (f"run.dt = {dt:.3g} is likely too large for the thermal scheme's explicit part (the "
                       f"curvature of a rough thermal chain, the Fixman force): lower run.dt")
            if getattr(scene.thermal, "scheme", "midpoint") == "euler":
                dt_part += ', or use thermal.scheme = "midpoint" (steps 16–32× longer at the same bias)'
        elif scene.run.dt == AUTO:
            dt_part = (f'the adaptive step (run.dt = "auto", dt = {dt:.3g}, run.rtol = {scene.run.rtol:g}) could not '
                       f"follow the motion: lower run.rtol or set run.dt_max")
        else:
            dt_part = (f"run.dt = {dt:.3g} is likely too large for the explicit parts of the implicit integrator "
                       f'(twist–bending coupling, curvature, contact): lower run.dt or use run.dt = "auto"')
    elif scene.run.dt == AUTO:
        dt_part = (f'run.dt = "auto" (dt = {dt:.3g} from run.dt_safety = {scene.run.dt_safety:g}) is likely too '
                   f"large: lower run.dt_safety or set a smaller run.dt")
    else:
        dt_part = (f"run.dt = {dt:.3g} is likely too large ({dt / est:.2g}x the stability estimate {est:.3g} for "
                   f"h = {scene.h:.3g}, Γ = {scene.material.gamma:g}): lower run.dt or use run.dt = \"auto\"")
    if contact:
        sec = getattr(scene, "contact", None)
        key = "contact.strength" if sec is not None and hasattr(sec, "strength") else "[contact]"
        ce = float(diag.get("contact_energy", 0.0)) if diag else 0.0
        e = float(diag.get("energy", 0.0)) if diag else 0.0
        if not math.isfinite(ce) or (math.isfinite(e) and ce > CONTACT_SHARE * abs(e)):
            return f"the contact is likely too stiff for this step: lower {key} or run.dt ({dt_part})"
        return f"{dt_part}, or the contact is too stiff for it (lower {key})"
    return dt_part


def _kT(scene: Scene) -> float:
    th = getattr(scene, "thermal", None)
    return float(getattr(th, "kT", 0.0) or 0.0) if th is not None else 0.0


def _growing(scene: Scene) -> bool:
    growth = getattr(scene, "growth", None)
    return growth is not None and float(getattr(growth, "rate", 0.0) or 0.0) > 0


def energy_limit(scene: Scene) -> float:
    """Allowed relative rise of the energy over the reference `e_ref`: the
    viscous dynamics dissipate, so the reference is the running minimum and
    the bound tight; prescribed growth feeds energy in, so for a growing rod
    the reference is the previous frame and only a runaway (x100 within one
    output interval, as an unstable step gives) counts."""
    return GROWING_ENERGY_LIMIT if _growing(scene) else ENERGY_GROWTH_LIMIT


def next_energy_reference(scene: Scene, e_ref: float, energy: float) -> float:
    return energy if _growing(scene) else min(e_ref, energy)


def check_health(diag: dict, snap: dict, e_ref: float, scene: Scene, dt: float,
                 contact: bool = False) -> str | None:
    """Returns why the run looks blown up (with the likely cause), or None."""
    finite = all(np.all(np.isfinite(snap[k])) for k in ("x", "v", "omega", "spin")) and all(
        math.isfinite(diag[k]) for k in ("energy", "Tw", "edge_error"))
    if not finite:
        what = "non-finite state (NaN/inf)"
    elif diag["edge_error"] > EDGE_ERROR_LIMIT:
        what = f"edge-length error {diag['edge_error']:.2e} exceeds {EDGE_ERROR_LIMIT:g}"
    elif _kT(scene) > 0.0:
        # a heat bath: the energy fluctuates about ≈ 3N·kT/2; far above it is a blow-up
        cap = abs(e_ref) + THERMAL_ENERGY_CAP * scene.rod.nodes * _kT(scene)
        if diag["energy"] > cap:
            what = (f"energy {diag['energy']:.6g} is above {cap:.6g} ({THERMAL_ENERGY_CAP:g}·N·kT over the start; "
                    f"equipartition gives ≈ 3N·kT/2)")
        else:
            return None
    elif diag["energy"] > e_ref * (1.0 + energy_limit(scene)) + 1e-12 and not getattr(scene, "has_ends", False):
        # ([ends]: turned clamps and end loads work on the rod without bound; the state and
        # edge checks above and the integrator's own step failure still apply)
        what = f"energy rose from {e_ref:.6g} to {diag['energy']:.6g} (> {energy_limit(scene):g} relative)"
    else:
        return None
    return f"{what}; {likely_cause(scene, dt, diag, contact)}"


# -- the run ---------------------------------------------------------------------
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
    ckpt = None
    if resume:
        if force:
            raise UserError("--resume and --force exclude each other")
        ckpt = CK.load_checkpoint(CK.checkpoint_path(out))
        check_resume_scene(scene, ckpt)
    else:
        refuse_existing(out, force)          # before anything changes
    out.mkdir(parents=True, exist_ok=True)
    lock = _FolderLock(out)
    bar = None
    try:
        if not resume:
            _clear(out)
        with _Signals() as sig:
            wall0 = time.perf_counter()
            try:
                with np.errstate(all="ignore"):
                    sim = Simulation(scene, arch=arch)
            except NUMERIC_ERRORS as exc:      # valid but absurd values (e.g. rod.length = 1e308)
                raise SceneError("", f"cannot set up the rod from these scene values "
                                     f"({type(exc).__name__}: {exc})") from None
            ck_path = CK.checkpoint_path(out)
            scene_toml = scene.to_toml()

            def save(reason, state=None, complete=False):
                CK.save_checkpoint(ck_path, CK.Checkpoint(
                    state=sim.state_dict() if state is None else state, frame=writer.frame_count - 1,
                    writer=writer.state(), e_ref=e_ref, scene_toml=scene_toml, reason=reason, complete=complete,
                    extra={"arch": sim.arch, "checkpoint_every": checkpoint_every}))

            def blow_up(t_bad, why):
                save(CK.BLOWUP, state=good_state)
                t_good, f_good = writer.entries[-1]
                raise BlowUpError(f"run stopped at t = {t_bad:.6g}: {why}; the last good frame is "
                                  f"{out / f_good} (t = {t_good:.6g}), its state is in {ck_path}")

            def interrupted():
                if sig.signum is None:
                    return
                if bar is not None:
                    bar.close()
                save(CK.INTERRUPT)
                raise RunInterrupted(sig.signum, sim.t, out, ck_path)

            if resume:
                sim.load_state_dict(ckpt.state)
                writer = OutputWriter(out, scene.name, scene.closed, resume_state=ckpt.writer)
                if scene.run.t_end != _ckpt_t_end(ckpt):
                    writer.write_scene(scene_toml)
                e_ref = ckpt.e_ref
                diag = _last_row(writer)
            else:
                writer = OutputWriter(out, scene.name, scene.closed)
                writer.write_scene(scene_toml)
                with np.errstate(all="ignore"):
                    snap = sim.snapshot()
                    diag = sim.diagnostics(snap)
                if not all(np.all(np.isfinite(snap[k])) for k in ("x", "v", "omega")):
                    writer.close()
                    raise BlowUpError("the initial state (t = 0) is not finite (NaN/inf): check the [rod] and "
                                      "[twist] values; no frame was written")
                writer.write_frame(snap)
                writer.write_row(diag)
                e_ref = diag["energy"]
                save(CK.INITIAL)
            try:
                k0 = writer.frame_count
                n_out = output_frames(scene)
                if resume and k0 > n_out:
                    save(CK.FINAL, complete=True)
                    return RunResult(out, writer.frame_count, sim.nsteps, time.perf_counter() - wall0, diag,
                                     resumed_from=ckpt.t, already_complete=True, checkpoint=ck_path)
                good_state = sim.state_dict()
                bar = _progress(scene.run.t_end, progress, sim.t)
                chunk = 16
                first_chunk = True
                interrupted()
                for k in range(k0, n_out + 1):
                    t_target = min(k * scene.run.output_interval, scene.run.t_end)
                    while not sim.reached(t_target):
                        m = chunk
                        w = time.perf_counter()
                        try:
                            with np.errstate(all="ignore"):
                                sim.advance(t_target, m)
                        except NUMERIC_ERRORS as exc:     # NaN/inf reached Python code (e.g. regridding)
                            blow_up(sim.t, f"the integration failed ({type(exc).__name__}: {exc}); "
                                           f"{likely_cause(scene, sim.dt, None, bool(getattr(sim, 'contact', False)))}")
                        if sim.failed:
                            blow_up(sim.t, f"the adaptive step fell below {1e-12 * scene.run.output_interval:.3g} "
                                           f"(rejected {sim.rejected} attempts); "
                                           f"{likely_cause(scene, sim.dt, None, bool(getattr(sim, 'contact', False)))}")
                        w = time.perf_counter() - w
                        # about CHUNK_WALL_S per launch (growing at most 4x at a time)
                        target = CHUNK_WALL_S * m / max(w, 1e-9)
                        chunk = int(min(max(1.0, target), 4.0 * chunk, 1_000_000))
                        if bar is not None:
                            bar.n = round(sim.t, 10)
                            if first_chunk:       # the first launch compiled the kernels: no rate from it
                                _restart_rate(bar)
                            bar.set_postfix_str(f"t={sim.t:.4g} dt={sim.dt:.3g} steps={sim.nsteps}", refresh=False)
                            bar.refresh()
                        first_chunk = False
                        interrupted()
                    try:
                        with np.errstate(all="ignore"):
                            snap = sim.snapshot()
                            diag = sim.diagnostics(snap)
                            why = check_health(diag, snap, e_ref, scene, sim.dt,
                                               bool(getattr(sim, "contact", False)))
                    except NUMERIC_ERRORS as exc:
                        why = (f"the diagnostics failed ({type(exc).__name__}: {exc}); "
                               f"{likely_cause(scene, sim.dt, None, bool(getattr(sim, 'contact', False)))}")
                    if why is not None:
                        blow_up(sim.t, why)
                    e_ref = next_energy_reference(scene, e_ref, diag["energy"])
                    writer.write_frame(snap)
                    writer.write_row(diag)
                    good_state = sim.state_dict()
                    if on_frame is not None:
                        on_frame(k, diag)
                    if checkpoint_every and k % checkpoint_every == 0 and k < n_out:
                        save(CK.PERIODIC, state=good_state)
                    interrupted()
                save(CK.FINAL, state=good_state, complete=True)
            finally:
                if bar is not None:
                    bar.close()
                    bar = None
                writer.close()
    finally:
        lock.release()
    return RunResult(out, writer.frame_count, sim.nsteps, time.perf_counter() - wall0, diag,
                     resumed_from=ckpt.t if ckpt is not None else None, checkpoint=ck_path)


def _ckpt_t_end(ckpt: CK.Checkpoint) -> float:
    return float(tomllib.loads(ckpt.scene_toml)["run"]["t_end"])


def _last_row(writer: OutputWriter) -> dict:
    d = read_diagnostics(writer.csv_path)
    return {k: float(v[-1]) for k, v in d.items()}


def _progress(total: float, enabled: bool, start: float = 0.0):
    if not enabled:
        return None
    from tqdm import tqdm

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
