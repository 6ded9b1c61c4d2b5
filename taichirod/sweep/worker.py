"""On a Dask worker: `run_task` runs one task's cases into the sweep folder, alone (`runner.run_scene`)
or, fresh cases with one batch key, as the rods of one `Ensemble` through the same run loop
(`runner.run_frames`), each case folder written exactly as its own run would write it."""

from __future__ import annotations

import math
import shutil
import time
from pathlib import Path

import numpy as np

from ..checkpoint import CHECKPOINT_NAME, FINAL, INITIAL, PERIODIC, checkpoint_path, load_checkpoint, save_checkpoint
from ..errors import BlowUpError, UserError
from ..locks import CaseLock, FolderLock
from ..messages import one_line
from ..output import OutputWriter
from ..runner import NUMERIC_ERRORS, output_frames, preflight, rod_checkpoint, run_frames, run_scene, write_first_frames
from ..runtime import init_taichi
from ..scene import scene_from_toml
from ..simulation import Ensemble
from .folder import STATE_DIR, SWEEP_TOML
from .records import DONE, ERROR, BLOWUP, _make_record, _worker_name, _write_record, case_state


def _wipe(folder: Path) -> None:
    """Remove a case folder's leftovers (a run killed before its first checkpoint)."""
    if folder.is_dir() and not folder.is_symlink():
        shutil.rmtree(folder)
    elif folder.exists():
        folder.unlink()


def _scene_of(case: dict):
    """The case's scene, loaded as `taichirod run SCENE --set ...` loads it."""
    sc = scene_from_toml(case["source_text"], name=case["scene_name"], source=case["source"],
                         overrides=case["overrides"])
    if sc.to_toml() != case["scene_toml"]:
        raise UserError(f"sweep case {case['name']}: the scene resolves differently on this worker "
                        f"(another taichirod version?)")
    return sc


def _run_single(out: Path, case: dict, arch: str, checkpoint_every, batch: int = 1) -> dict:
    """One case through `runner.run_scene` (resuming its checkpoint if it has one)."""
    state, rec = case_state(out, case)
    if rec is not None:
        return rec
    if state == DONE:                   # complete on disk, its record lost (the worker died right after)
        rec = _make_record(case, DONE, 0, "", math.nan, batch)
        _write_record(out, rec)
        return rec
    folder = out / case["name"]
    resume = state == "partial"
    if not resume:
        _wipe(folder)
    wall = time.perf_counter()
    resumed_from, frames = None, None
    if resume:
        try:
            resumed_from = load_checkpoint(folder / CHECKPOINT_NAME).t
        except UserError:
            pass
    try:
        scene = _scene_of(case)
        ck = scene.run.checkpoint_every if checkpoint_every is None else int(checkpoint_every)
        res = run_scene(scene, folder, arch=arch, progress=False, resume=resume, checkpoint_every=ck)
        status, code, reason = DONE, 0, ""
        frames = res.frames
    except BlowUpError as exc:
        status, code, reason = BLOWUP, BlowUpError.exit_code, one_line(exc)
    except UserError as exc:
        status, code, reason = ERROR, exc.exit_code, one_line(exc)
    except Exception as exc:  # noqa: BLE001 - recorded, the other cases go on
        status, code, reason = ERROR, 1, f"{type(exc).__name__}: {one_line(exc)}"
    rec = _make_record(case, status, code, reason, time.perf_counter() - wall, batch, resumed_from, frames)
    _write_record(out, rec)
    return rec


class _BatchAbort(Exception):
    """The batch cannot go on as one Ensemble (a rod blew up, a step failed...):
    every case continues on its own from its last checkpoint."""


def _rod_state(state: dict, b: int, nrods: int) -> dict:
    """One rod's `state_dict` out of a batch's (arrays with a leading batch axis)."""
    return {k: (v[b] if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == nrods else v)
            for k, v in state.items()}


def _abort(t: float, why: str):
    raise _BatchAbort(f"t = {t:.6g}: {why}")


class _Batch:
    """Fresh cases as the rods of one Ensemble: their folders, writers and checkpoints."""

    def __init__(self, out: Path, cases: list, checkpoint_every):
        self.scenes = [_scene_of(c) for c in cases]
        for sc in self.scenes:
            preflight(sc)
        sc0 = self.scenes[0]
        self.every = sc0.run.checkpoint_every if checkpoint_every is None else int(checkpoint_every)
        self.folders = [out / c["name"] for c in cases]
        for f in self.folders:
            _wipe(f)
            f.mkdir(parents=True)
        self.locks = [FolderLock(f) for f in self.folders]      # the folder lock a lone run takes
        self.writers, self.tomls = [], [sc.to_toml() for sc in self.scenes]
        self.e_refs = [0.0] * len(cases)
        self.ens = None

    def save(self, reason: str, state: dict, complete: bool = False) -> None:
        nrods = len(self.scenes)
        for b, writer in enumerate(self.writers):
            save_checkpoint(checkpoint_path(self.folders[b]), rod_checkpoint(
                _rod_state(state, b, nrods), writer, self.e_refs[b], self.tomls[b], reason, self.ens.arch,
                self.every, complete))

    def run(self, arch: str) -> None:
        try:
            with np.errstate(all="ignore"):
                self.ens = Ensemble(self.scenes, arch=arch)
        except NUMERIC_ERRORS as exc:
            raise _BatchAbort(f"setup: {exc}") from None
        for f, sc, text in zip(self.folders, self.scenes, self.tomls):
            self.writers.append(OutputWriter(f, sc.name, sc.closed))
            self.writers[-1].write_scene(text)
        diags = write_first_frames(self.ens, self.writers)
        if diags is None:
            raise _BatchAbort("initial state not finite")
        self.e_refs[:] = [d["energy"] for d in diags]
        self.save(INITIAL, self.ens.state_dict())
        last = output_frames(self.scenes[0])

        def frame_written(k, _diags):
            if self.every and k % self.every == 0 and k < last:
                self.save(PERIODIC, self.ens.state_dict())

        run_frames(self.ens, self.scenes, self.writers, self.e_refs, 1, last, _abort, on_frame=frame_written)
        self.save(FINAL, self.ens.state_dict(), complete=True)

    def close(self) -> None:
        for w in self.writers:
            w.close()
        for lock in self.locks:
            lock.release()


def _run_ensemble(out: Path, cases: list, arch: str, checkpoint_every) -> list:
    """Fresh cases with one batch key as the rods of one Ensemble, each case
    folder written exactly as `run_scene` writes it (frames, PVD, CSV rows,
    checkpoints with that rod's state). Raises `_BatchAbort` on anything a
    lone run would have to handle (then the caller resumes each case alone)."""
    batch = _Batch(out, cases, checkpoint_every)
    wall0 = time.perf_counter()
    try:
        batch.run(arch)
    finally:
        batch.close()
    wall = time.perf_counter() - wall0
    recs = []
    for b, c in enumerate(cases):
        rec = _make_record(c, DONE, 0, "", wall, len(cases), frames=batch.writers[b].frame_count)
        _write_record(out, rec)
        recs.append(rec)
    return recs


def run_task(out: str, cases: list, arch: str = "cpu", checkpoint_every=None) -> list:
    """The Dask task: run `cases` (dicts of `Case.task()`) into sweep folder
    `out` on this worker; returns one record per case. Never raises for a
    case's failure (it is recorded)."""
    out = Path(out)
    if not (out / SWEEP_TOML).is_file():
        reason = (f"the sweep folder {out} is not visible on worker {_worker_name()}: the driver and the "
                  f"workers need a shared filesystem (the same path on every machine)")
        return [_make_record(c, ERROR, 2, reason, 0.0, len(cases)) for c in cases]
    locks = [CaseLock(out / STATE_DIR / f"{c['name']}.lock") for c in sorted(cases, key=lambda c: c["name"])]
    try:
        init_taichi(arch)              # once per worker process (a no-op after the first)
        recs = {}
        fresh = []
        for c in cases:
            state, rec = case_state(out, c)
            if rec is not None:
                recs[c["name"]] = rec
            elif state == "fresh":
                fresh.append(c)
        if len(fresh) >= 2:
            try:
                for rec in _run_ensemble(out, fresh, arch, checkpoint_every):
                    recs[rec["name"]] = rec
            except _BatchAbort:
                pass                    # each case goes on alone from its last checkpoint (below)
            except Exception:  # noqa: BLE001 - the lone runs below record what is wrong
                pass
        for c in cases:
            if c["name"] not in recs:
                recs[c["name"]] = _run_single(out, c, arch, checkpoint_every, batch=1)
        return [recs[c["name"]] for c in cases]
    finally:
        for lock in locks:
            lock.release()
