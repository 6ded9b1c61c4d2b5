"""DIR/sweep.csv: one row per case (the varied values, status, wall time, and the final value, minimum,
maximum and late-time mean of every diagnostics column), written and read back.

`<column>_mean` is the mean over the frames in the second half of the case's run (t ≥ t_last/2):
the equilibrium value of a run that settles by its half time, e.g. the thermal average of a
tweezers case held after its turns."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from ..diagnostics import COLUMNS
from ..errors import UserError
from ..output import atomic_write_text, read_diagnostics
from .folder import SWEEP_CSV
from .plan import Case, Plan
from .records import PENDING

# the columns of sweep.csv before the diagnostics
META_COLUMNS = ("status", "exit_code", "reason", "wall_s", "batch", "resumed_from", "worker", "frames")
# columns that describe how a case ran, not what it computed (they may differ between two runs of a sweep)
RUN_COLUMNS = ("wall_s", "batch", "resumed_from", "worker")


def _diag_summary(folder: Path) -> tuple[dict, int]:
    p = folder / "diagnostics.csv"
    try:
        d = read_diagnostics(p)
    except Exception:  # noqa: BLE001 - missing or empty: no values
        return {}, 0
    if not d or len(d.get("t", [])) == 0:
        return {}, 0
    out = {}
    t = np.asarray(d["t"], dtype=float)
    late = t >= 0.5 * t[-1]
    for k, v in d.items():
        out[k] = float(v[-1])
        if k != "t":
            out[f"{k}_min"] = float(np.min(v))
            out[f"{k}_max"] = float(np.max(v))
            out[f"{k}_mean"] = float(np.mean(np.asarray(v, dtype=float)[late]))
    return out, len(d["t"])


def _diag_columns(extra=()) -> list:
    names = list(COLUMNS) + [c for c in extra if c not in COLUMNS]
    cols = ["t"] if "t" in names else []
    for c in names:
        if c != "t":
            cols += [c, f"{c}_min", f"{c}_max", f"{c}_mean"]
    return cols


def case_row(plan: Plan, case: Case, rec: dict | None) -> dict:
    row = {"index": case.index, "case": case.name}
    row.update(case.values)
    summary, frames = _diag_summary(plan.out / case.name)
    if rec is None:
        status, code, reason = PENDING, None, ""
        rec = {}
    else:
        status, code, reason = rec.get("status"), rec.get("exit_code"), rec.get("reason", "")
    row.update({"status": status, "exit_code": code, "reason": reason, "wall_s": rec.get("wall_s"),
                "batch": rec.get("batch"), "resumed_from": rec.get("resumed_from"), "worker": rec.get("worker"),
                "frames": frames})
    row.update(summary)
    return row


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    return str(v)


def write_table(plan: Plan, rows: list) -> Path:
    extra = sorted({k[:-4] for r in rows for k in r if k.endswith("_min")})
    cols = ["index", "case"] + list(plan.keys) + list(META_COLUMNS) + _diag_columns(extra)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in cols])
    path = plan.out / SWEEP_CSV
    atomic_write_text(path, buf.getvalue())
    return path


def _parse_cell(s: str):
    if s == "":
        return None
    if s in ("true", "false"):
        return s == "true"
    try:
        return int(s)
    except ValueError:
        pass
    try:
        return float(s)
    except ValueError:
        return s


def read_table(out) -> list[dict]:
    """sweep.csv as a list of dicts (numbers parsed, empty cells None)."""
    path = Path(out) / SWEEP_CSV
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read ({exc})") from None
    rows = list(csv.DictReader(io.StringIO(text)))
    return [{k: (v if k in ("case", "reason", "worker", "status") else _parse_cell(v)) for k, v in r.items()}
            for r in rows]


def _as_table(rows: list):
    try:
        import pandas
    except ImportError:
        return rows
    return pandas.DataFrame(rows)
