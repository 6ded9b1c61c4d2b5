"""Checkpoints: everything a run needs to continue bit-for-bit.

A checkpoint is one NPZ file, `<out>/checkpoint.npz`, written to a temporary
name, fsynced and renamed into place (a crash leaves either the previous
checkpoint or the new one, never half of one). It holds

* `state.<key>`: every entry of `Simulation.state_dict()` (x, v, ω, m, the
  parameter row, t0, nsteps, dt; whatever the simulation adds later travels
  too, since entries are stored generically);
* `meta`: a JSON text with the frame index (frames 0..frame are on disk),
  the writer's state (PVD entries, number of diagnostics rows and the byte
  size of diagnostics.csv after the last of them), the health checker's
  energy reference, the resolved scene (TOML), why the checkpoint was
  written and whether the run had reached its end.

`runner.run_scene(..., resume=True)` loads it, truncates frames and CSV rows
written after it, and continues: the kernels are serial and deterministic, so
the diagnostics after a resume equal those of an uninterrupted run.
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import UserError

CHECKPOINT_NAME = "checkpoint.npz"
FORMAT = "taichirod-checkpoint"
FORMAT_VERSION = 7          # 2: the implicit integrator's state in `par`, `t` stored; 3: [ends] slots in `par`; 4: [thermal] slots;
                            # 5: the rest curvature's frame and the travelling ends in `par`; 6: the step ceiling's streak (P_STREAK);
                            # 7: the Debye–Hückel law's slots

# why a checkpoint was written
PERIODIC, FINAL, INTERRUPT, BLOWUP, INITIAL = "periodic", "final", "interrupt", "blowup", "initial"


@dataclass
class Checkpoint:
    state: dict                     # Simulation.state_dict()
    frame: int                      # index of the last frame on disk (frames 0..frame)
    writer: dict                    # OutputWriter.state(): entries, csv_rows, csv_bytes
    e_ref: float                    # running energy minimum of the health check
    scene_toml: str                 # the resolved scene the state belongs to
    reason: str = PERIODIC
    complete: bool = False          # the run had reached run.t_end
    extra: dict = field(default_factory=dict)

    @property
    def t(self) -> float:
        if "t" in self.state:
            return float(self.state["t"])
        return float(self.state["t0"]) + int(self.state["nsteps"]) * float(self.state["dt"])


def checkpoint_path(out_dir) -> Path:
    return Path(out_dir) / CHECKPOINT_NAME


def save_checkpoint(path, ckpt: Checkpoint) -> Path:
    """Write `ckpt` atomically to `path` (temp file + fsync + rename)."""
    path = Path(path)
    meta = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "frame": int(ckpt.frame),
        "writer": _jsonable(ckpt.writer),
        "e_ref": float(ckpt.e_ref),
        "scene_toml": ckpt.scene_toml,
        "reason": ckpt.reason,
        "complete": bool(ckpt.complete),
        "t": ckpt.t,
        "state_keys": sorted(ckpt.state),
        "extra": _jsonable(ckpt.extra),
    }
    arrays = {f"state.{k}": np.asarray(v) for k, v in ckpt.state.items()}
    arrays["meta"] = np.array(json.dumps(meta))
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    _fsync_dir(path.parent)
    return path


def load_checkpoint(path) -> Checkpoint:
    """Read a checkpoint; a missing or unreadable file is a `UserError`."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"--resume: no checkpoint {path} (the folder holds no resumable run)")
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"][()]))
            if meta.get("format") != FORMAT:
                raise ValueError("not a taichirod checkpoint")
            if int(meta.get("version", -1)) > FORMAT_VERSION:
                raise ValueError(f"checkpoint format version {meta['version']} is newer than this "
                                 f"taichirod ({FORMAT_VERSION})")
            if int(meta.get("version", -1)) < FORMAT_VERSION:
                raise ValueError(f"checkpoint format version {meta.get('version')} is older than this "
                                 f"taichirod's ({FORMAT_VERSION}): its parameter layout differs; rerun without --resume")
            state = {k: z[f"state.{k}"][()] for k in meta["state_keys"]}
    except UserError:
        raise
    except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile, json.JSONDecodeError, EOFError) as exc:
        raise UserError(f"--resume: cannot read checkpoint {path}: {exc}") from None
    # 0-d arrays come back as NumPy scalars (np.float64, np.int64) as they went in
    writer = meta["writer"]
    writer["entries"] = [(float(t), str(f)) for t, f in writer["entries"]]
    return Checkpoint(state=state, frame=int(meta["frame"]), writer=writer, e_ref=float(meta["e_ref"]),
                      scene_toml=meta["scene_toml"], reason=meta.get("reason", PERIODIC),
                      complete=bool(meta.get("complete", False)), extra=meta.get("extra", {}))


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def _fsync_dir(path: Path) -> None:
    """Make a rename durable (best effort; not every platform can open a folder)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
