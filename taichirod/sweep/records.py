"""A case's state: its record (DIR/.sweep/<case>.json: status, exit code, reason, wall time, worker)
and what its folder holds (finished, a checkpoint to resume from, or nothing)."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from ..checkpoint import BLOWUP as BLOWUP_REASON
from ..checkpoint import CHECKPOINT_NAME, load_checkpoint
from ..errors import UserError
from ..output import atomic_write_text
from .dask_api import distributed
from .folder import STATE_DIR

DONE, BLOWUP, ERROR, PENDING = "done", "blowup", "error", "pending"
FINISHED = (DONE, BLOWUP)        # skipped when the sweep is run again (errors are retried)


def _record_path(out: Path, name: str) -> Path:
    return out / STATE_DIR / f"{name}.json"


def read_record(out: Path, case: dict) -> dict | None:
    p = _record_path(out, case["name"])
    try:
        rec = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) and rec.get("sha") == case["sha"] else None


def _write_record(out: Path, rec: dict) -> None:
    atomic_write_text(_record_path(out, rec["name"]), json.dumps(rec, indent=1, allow_nan=True) + "\n")


def case_state(out: Path, case: dict) -> tuple[str, dict | None]:
    """What the case folder holds: "done" / "blowup" (finished: record and
    checkpoint agree), "partial" (a checkpoint to resume from) or "fresh"."""
    folder = out / case["name"]
    rec = read_record(out, case)
    ckpt = None
    if (folder / CHECKPOINT_NAME).is_file():
        try:
            ckpt = load_checkpoint(folder / CHECKPOINT_NAME)
        except UserError:
            ckpt = None
        if ckpt is not None and ckpt.scene_toml != case["scene_toml"]:
            ckpt = None                # another scene's run: start afresh
    if ckpt is not None and not (folder / "diagnostics.csv").is_file():
        ckpt = None
    if rec is not None and ckpt is not None:
        if rec.get("status") == DONE and ckpt.complete:
            return DONE, rec
        if rec.get("status") == BLOWUP and ckpt.reason == BLOWUP_REASON:
            return BLOWUP, rec
    if ckpt is not None:
        return (DONE if ckpt.complete else "partial"), None
    return "fresh", None


def _worker_name() -> str:
    try:
        return distributed().get_worker().address
    except (UserError, ValueError):       # no Dask, or not in a Dask worker
        return f"pid{os.getpid()}"


def _make_record(case, status, code, reason, wall, batch, resumed_from=None, frames=None) -> dict:
    return {"name": case["name"], "index": case["index"], "sha": case["sha"], "status": status,
            "exit_code": int(code), "reason": reason, "wall_s": float(wall), "batch": int(batch),
            "resumed_from": None if resumed_from is None else float(resumed_from), "worker": _worker_name(),
            "frames": frames, "finished_at": time.time()}
