"""Parameter sweeps on Dask: `taichirod sweep SCENE --vary KEY=VALUES ...` and `taichirod.sweep(...)`.

A sweep is a list of *cases*: the scene with some keys set to one combination
of the varied values (the Cartesian product of the `--vary` lists, or with
`zip` the lists paired element by element). Every case is an ordinary run:
`DIR/<case>/` is exactly what `taichirod run SCENE --set k=v ... --out
DIR/<case>` writes (the same `runner.run_scene`), so `plot`, `render`,
`--resume` and ParaView work on any case. Next to the cases:

  DIR/sweep.toml   the sweep definition (scene, varied keys and values, one [[case]] per case)
  DIR/sweep.csv    one row per case: the varied values, status, wall time, the final value
                   and the minimum and maximum over the run of every diagnostics column
  DIR/.sweep/      one record per finished case (<case>.json) and the per-case locks

Engine: Dask distributed. By default an embedded `LocalCluster` (one process
per worker, one thread each); with `scheduler="tcp://HOST:PORT"` the same
tasks go to a running cluster (its workers must see DIR at the same path: a
shared filesystem). A task runs one case, or with `batch=K` up to K cases
that share array shapes in one `Ensemble` (one kernel launch advances all of
them; each rod's trajectory is bit-identical to its own run, and each case
folder is written exactly as its own run would write it).

Reliability:

* Every case's scene is validated (`load_scene` with the overrides,
  `runner.preflight`) on the driver before anything is submitted or compiled.
* A case that blows up or fails is recorded (status, exit code, reason) and
  the others go on.
* A case's state lives in its folder: a finished case (record + complete
  checkpoint) is skipped when the sweep is run again; an interrupted one
  (a checkpoint that is not complete) continues from it (`run_scene(...,
  resume=True)`, bit-identical to an uninterrupted run); one without a
  checkpoint starts afresh. A worker killed mid-case loses only that case's
  progress since its last checkpoint: Dask gives the task to another worker,
  which resumes it.
* A per-case lock (`DIR/.sweep/<case>.lock`, flock) keeps two tasks (say, an
  orphan of a killed driver still running on a remote worker, and its
  successor) from writing one case at once: the second waits, then finds the
  case finished or resumes it.
* sweep.toml, sweep.csv and the records are written to a temporary name and
  renamed.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import os
import re
import shutil
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import BlowUpError, SceneError, UserError

SWEEP_TOML = "sweep.toml"
SWEEP_CSV = "sweep.csv"
STATE_DIR = ".sweep"
MAX_CASES = 100_000
MAX_NAME = 160                  # characters of a case folder name
TABLE_EVERY_S = 1.0             # sweep.csv is rewritten at most this often while cases finish (and at the end)

DONE, BLOWUP, ERROR, PENDING = "done", "blowup", "error", "pending"
FINISHED = (DONE, BLOWUP)        # skipped when the sweep is run again (errors are retried)

# the columns of sweep.csv before the diagnostics
META_COLUMNS = ("status", "exit_code", "reason", "wall_s", "batch", "resumed_from", "worker", "frames")
# columns that describe how a case ran, not what it computed (they may differ between two runs of a sweep)
RUN_COLUMNS = ("wall_s", "batch", "resumed_from", "worker")


# ---------------------------------------------------------------------------- values
_INT_RE = r"[+-]?\d+"
_SEEDS = re.compile(rf"^\s*({_INT_RE})\s*\.\.\s*({_INT_RE})\s*$")
_SAFE = re.compile(r"[^A-Za-z0-9._+=-]")


def _schema():
    from .scene import SCHEMA

    return SCHEMA


def check_key(key: str) -> str:
    """A dotted scene key that may be varied (section.key of the schema); raises `UserError`."""
    import difflib

    schema = _schema()
    key = key.strip()
    if key == "name":
        raise UserError("--vary name: the run name cannot be varied (every case folder holds a run of "
                        "the scene's own name)")
    parts = key.split(".")
    valid = [f"{s}.{k}" for s in schema if s for k in schema[s]]
    if len(parts) != 2 or parts[0] not in schema or not parts[0] or parts[1] not in schema[parts[0]]:
        close = difflib.get_close_matches(key, valid, n=1, cutoff=0.6)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise UserError(f"--vary {key!r}: unknown scene key{hint}; expected section.key, e.g. twist.total")
    return key


def _kind(key: str) -> str:
    sec, k = key.split(".")
    return _schema()[sec][k].kind


def _clean_float(v: float) -> float:
    """A range point rounded to 12 significant digits (1.5499999999999998 → 1.55)."""
    return float(f"{v:.12g}")


def _normalise(key: str, v, what: str):
    """A value as the scene key's type: numbers for float keys become floats, so
    that the table and the folder name show what the run uses."""
    kind = _kind(key)
    if kind in ("float", "float_or_auto") and isinstance(v, int) and not isinstance(v, bool):
        return float(v)
    if kind == "float" and isinstance(v, float) and not math.isfinite(v):
        raise UserError(f"--vary {key}: expected finite numbers, got {what}")
    return v


def parse_values(key: str, text: str) -> list:
    """VALUES of `--vary KEY=VALUES`: a list `1.5,1.6,1.7` (TOML values, bare
    words are strings), an inclusive range `A:B:N` (N values from A to B) or
    integers `A..B` (inclusive: seeds `0..99`). Raises `UserError`."""
    from .scene import parse_value

    key = check_key(key)
    s = text.strip()
    kind = _kind(key)
    if not s:
        raise UserError(f"--vary {key}: expected values after '=' (a list 1.5,1.6, a range 1.5:2.0:11 "
                        f"or integers 0..99), got nothing")
    m = _SEEDS.match(s)
    if m:
        a, b = int(m.group(1)), int(m.group(2))
        if b < a:
            raise UserError(f"--vary {key}={s}: expected A..B with A <= B, got {a} > {b}")
        if b - a + 1 > MAX_CASES:
            raise UserError(f"--vary {key}={s}: {b - a + 1} values, expected at most {MAX_CASES}")
        if kind in ("float", "float_or_auto"):
            return [float(v) for v in range(a, b + 1)]
        return list(range(a, b + 1))
    if ":" in s and "," not in s:
        parts = [p.strip() for p in s.split(":")]
        if len(parts) != 3:
            raise UserError(f"--vary {key}={s}: expected a range A:B:N (e.g. 1.5:2.0:11), got {len(parts)} "
                            f"field(s)")
        try:
            a, b = float(parts[0]), float(parts[1])
        except ValueError:
            raise UserError(f"--vary {key}={s}: expected numbers A and B in the range A:B:N") from None
        try:
            n = int(parts[2])
        except ValueError:
            raise UserError(f"--vary {key}={s}: expected an integer count N in the range A:B:N, "
                            f"got {parts[2]!r}") from None
        if not (math.isfinite(a) and math.isfinite(b)):
            raise UserError(f"--vary {key}={s}: expected finite numbers A and B")
        if n < 1 or n > MAX_CASES:
            raise UserError(f"--vary {key}={s}: expected a count N in [1, {MAX_CASES}], got {n}")
        if n == 1 and a != b:
            raise UserError(f"--vary {key}={s}: a range with N = 1 needs A = B (the range is inclusive)")
        vals = [_clean_float(a + (b - a) * i / (n - 1)) for i in range(n)] if n > 1 else [a]
        if n > 1:
            vals[0], vals[-1] = a, b
        if kind == "int":
            if any(v != round(v) for v in vals):
                raise UserError(f"--vary {key}={s}: {key} takes integers, but the range gives "
                                f"{', '.join(f'{v:g}' for v in vals if v != round(v))[:80]}")
            return [int(round(v)) for v in vals]
        if kind not in ("float", "float_or_auto"):
            what = {"str": "strings", "bool": "true or false"}.get(kind, f"{kind} values")
            raise UserError(f"--vary {key}={s}: a range needs a numeric key, {key} takes {what}")
        return vals
    items = [p.strip() for p in s.split(",")]
    if any(not p for p in items):
        raise UserError(f"--vary {key}={s}: empty item in the list (expected e.g. 1.5,1.6,1.7)")
    if len(items) > MAX_CASES:
        raise UserError(f"--vary {key}: {len(items)} values, expected at most {MAX_CASES}")
    return [_normalise(key, parse_value(p), s) for p in items]


def parse_vary(item: str) -> tuple[str, list]:
    """`KEY=VALUES` → (key, values)."""
    if "=" not in item:
        raise UserError(f"--vary: expected KEY=VALUES (e.g. twist.total=1.5:2.0:11), got {item!r}")
    key, text = item.split("=", 1)
    if not key.strip():
        raise UserError(f"--vary: expected KEY=VALUES with a scene key before '=', got {item!r}")
    key = check_key(key)
    return key, parse_values(key, text)


def _value_list(key: str, values) -> list:
    """Python API: a VALUES string, or a sequence of values."""
    if isinstance(values, str):
        return parse_values(key, values)
    if isinstance(values, (int, float, bool)) or values is None:
        values = [values]
    try:
        vals = list(values)
    except TypeError:
        raise UserError(f"vary[{key!r}]: expected a list of values or a VALUES string, got {values!r}") from None
    if not vals:
        raise UserError(f"vary[{key!r}]: expected at least one value")
    out = []
    for v in vals:
        if isinstance(v, np.generic):
            v = v.item()
        if not isinstance(v, (bool, int, float, str)):
            raise UserError(f"vary[{key!r}]: expected numbers, strings or booleans, got {v!r}")
        out.append(_normalise(key, v, repr(v)))
    return out


def _fmt_value(v) -> str:
    """A value for a folder name and for the table: TOML-like, exact for floats."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _set_arg(v) -> str:
    """The value as `taichirod run --set key=VALUE` reads it back (exactly)."""
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return _fmt_value(v)


def case_name(index: int, width: int, values: dict) -> str:
    """`<index>_<key>=<value>_...`, zero-padded index, safe characters only."""
    tail = "_".join(f"{k}={_SAFE.sub('-', _fmt_value(v))}" for k, v in values.items())
    name = f"{index:0{width}d}_{tail}" if tail else f"{index:0{width}d}"
    return name[:MAX_NAME].rstrip("._-")


# ---------------------------------------------------------------------------- the plan
@dataclass
class Case:
    index: int
    name: str
    values: dict                 # varied key → value
    scene_toml: str              # the resolved scene the case runs (`Scene.to_toml()`, as its scene.toml)
    scene_name: str
    batch_key: tuple | None      # cases with equal keys may share an Ensemble (None: never batched)
    source_text: str = ""        # the scene file's text: the worker loads it with `overrides`, as `run --set` does
    source: str = ""
    overrides: dict = field(default_factory=dict)

    @property
    def sha(self) -> str:
        return hashlib.sha256(self.scene_toml.encode()).hexdigest()

    def task(self) -> dict:
        return {"index": self.index, "name": self.name, "values": dict(self.values),
                "scene_toml": self.scene_toml, "scene_name": self.scene_name, "sha": self.sha,
                "source_text": self.source_text, "source": self.source, "overrides": dict(self.overrides)}

    def run_command(self, scene_path="SCENE", out="DIR") -> str:
        """The `taichirod run` command whose output folder this case's equals."""
        sets = " ".join(f"--set {k}={_set_arg(v)}" for k, v in self.values.items())
        return f"taichirod run {scene_path} {sets} --out {out}/{self.name}"


@dataclass
class Plan:
    scene_path: str
    out: Path
    keys: list
    vary: dict                   # key → values (expanded)
    zip: bool
    sets: dict
    cases: list
    base_toml: str | None = None
    checkpoint_every: int | None = None


def _batch_key(scene) -> tuple | None:
    """Cases with the same key can run as rods of one Ensemble with trajectories
    bit-identical to their own runs: same shapes and kernels (the Ensemble's
    rule), the same step (RK4 / fixed steps use the batch's smallest), the same
    edge length and output times. Growing rods are not batched."""
    from .simulation import BATCH_SHARED, adaptive, resolve_dt

    if scene.growth.rate != 0.0:
        return None
    shared = tuple(getattr(getattr(scene, k.split(".")[0]), k.split(".")[1]) for k in BATCH_SHARED)
    return shared + (adaptive(scene), resolve_dt(scene), scene.h, scene.run.output_interval, scene.run.t_end,
                     scene.run.checkpoint_every)


def plan_sweep(scene, vary, zip: bool = False, sets: dict | None = None, out=None,
               checkpoint_every: int | None = None) -> Plan:
    """Expand and validate a sweep: every case's scene is loaded with its
    overrides and preflighted; all problems are raised at once (`SceneError`,
    one line each, naming the case) before anything runs."""
    from .runner import preflight
    from .scene import Scene, scene_from_toml

    sets = dict(sets or {})
    if isinstance(vary, dict):
        items = list(vary.items())
    else:
        try:
            items = [tuple(kv) for kv in vary]
        except TypeError:
            raise UserError("vary: expected a dict {key: values} or a list of (key, values)") from None
        if any(len(kv) != 2 for kv in items):
            raise UserError("vary: expected a dict {key: values} or a list of (key, values)")
    if not items:
        raise UserError("sweep: expected at least one --vary KEY=VALUES")
    vmap: dict[str, list] = {}
    for key, values in items:
        key = check_key(str(key))
        if key in vmap:
            raise UserError(f"--vary {key}: given twice (one --vary per key)")
        vals = _value_list(key, values)
        if not zip:
            dup = _first_duplicate(vals)
            if dup is not None:
                raise UserError(f"--vary {key}: value {_fmt_value(dup)} appears twice")
        vmap[key] = vals
    for key in sets:
        if key in vmap:
            raise UserError(f"--set {key}: the key is also varied (--vary {key})")
    keys = list(vmap)
    if zip:
        lens = {k: len(v) for k, v in vmap.items()}
        if len(set(lens.values())) > 1:
            raise UserError("--zip: expected the same number of values for every --vary, got "
                            + ", ".join(f"{k}: {n}" for k, n in lens.items()))
        combos = [tuple(vmap[k][i] for k in keys) for i in range(len(vmap[keys[0]]))]
        dup = _first_duplicate(combos)
        if dup is not None:
            raise UserError("--zip: the case " + " ".join(f"{k}={_fmt_value(v)}" for k, v in zip_(keys, dup))
                            + " appears twice")
    else:
        total = math.prod(len(v) for v in vmap.values())
        if total > MAX_CASES:
            raise UserError(f"sweep: {total} cases, expected at most {MAX_CASES}")
        combos = list(itertools.product(*(vmap[k] for k in keys)))

    if isinstance(scene, Scene):
        base_text, base_name, scene_path = scene.to_toml(), scene.name, scene.source or scene.name
    else:
        scene_path = str(scene)
        if not Path(scene_path).is_file():
            raise SceneError("", f"scene file not found: {scene_path}")
        try:
            base_text = Path(scene_path).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise SceneError("", f"cannot read scene file {scene_path}: {exc}") from None
        base_name = Path(scene_path).stem

    def load(over):
        # what `load_scene(path, over)` does, from the text read once (the workers get the same text)
        return scene_from_toml(base_text, name=base_name, source=scene_path, overrides=over)

    def load_checked(over):
        try:
            sc = load(over)
            preflight(sc)
            return sc
        except (ArithmeticError, ValueError) as exc:
            if isinstance(exc, UserError):
                raise
            raise SceneError("", f"{scene_path}: values out of the representable range "
                                 f"({type(exc).__name__}: {exc})") from None

    try:
        base = load_checked(sets)
        base_toml = base.to_toml()
    except SceneError:
        base_toml = None       # invalid on its own, maybe valid with every case's values (then not stored)

    width = max(2, len(str(len(combos) - 1)))
    cases, problems, seen, run_names = [], [], set(), []
    for i, combo in enumerate(combos):
        values = dict(zip_(keys, combo))
        label = " ".join(f"{k}={_fmt_value(v)}" for k, v in values.items())
        try:
            sc = load_checked({**sets, **values})
        except SceneError as exc:
            for e in exc.errors:
                msg = f"{e} (sweep case {label})"
                if str(e) not in seen:
                    seen.add(str(e))
                    problems.append(SceneError("", msg))
            continue
        cases.append(Case(i, case_name(i, width, values), values, sc.to_toml(), base_name, _batch_key(sc),
                          source_text=base_text, source=scene_path, overrides={**sets, **values}))
        run_names.append(sc.name)
    if problems:
        raise SceneError.combine(problems)
    if len({c.name for c in cases}) != len(cases):      # truncated names collide: index only
        for c in cases:
            c.name = f"{c.index:0{width}d}"
    if out is None:
        out = Path("outputs") / f"{run_names[0]}_sweep"      # like `taichirod run`: outputs/<name>
    return Plan(scene_path=scene_path, out=Path(out), keys=keys, vary=vmap, zip=bool(zip), sets=sets,
                cases=cases, base_toml=base_toml, checkpoint_every=checkpoint_every)


def zip_(*a):
    return zip(*a)


def _first_duplicate(items):
    seen = set()
    for it in items:
        key = tuple((type(v), v) for v in it) if isinstance(it, tuple) else (type(it), it)
        if key in seen:
            return it
        seen.add(key)
    return None


# ---------------------------------------------------------------------------- sweep.toml
def _toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def _toml_val(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_val(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_val(x)}" for k, x in v.items()) + " }"
    raise TypeError(v)


def sweep_toml_text(plan: Plan) -> str:
    lines = ["# taichirod sweep definition (written by `taichirod sweep`). Running the same sweep",
             "# into this folder again resumes it: finished cases are skipped.",
             "[sweep]",
             f"scene = {_toml_val(plan.scene_path)}",
             f"keys = {_toml_val(plan.keys)}",
             f"zip = {_toml_val(plan.zip)}",
             f"cases = {len(plan.cases)}",
             "", "[sweep.vary]"]
    lines += [f"{_toml_key(k)} = {_toml_val(v)}" for k, v in plan.vary.items()]
    lines += ["", "[sweep.set]"]
    lines += [f"{_toml_key(k)} = {_toml_val(v)}" for k, v in plan.sets.items()]
    if plan.base_toml is not None:
        base = tomllib.loads(plan.base_toml)
        lines += ["", "# the scene with the --set overrides (each case adds its varied values)", "[base]",
                  f"name = {_toml_val(base.get('name'))}"]
        for sec, vals in base.items():
            if isinstance(vals, dict):
                lines += ["", f"[base.{sec}]"] + [f"{_toml_key(k)} = {_toml_val(v)}" for k, v in vals.items()]
    for c in plan.cases:
        lines += ["", "[[case]]", f"index = {c.index}", f"name = {_toml_val(c.name)}",
                  f"values = {_toml_val(c.values)}", f"scene_sha256 = {_toml_val(c.sha)}"]
    return "\n".join(lines) + "\n"


def read_sweep_toml(out) -> dict:
    path = Path(out) / SWEEP_TOML
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise UserError(f"{path}: cannot read the sweep definition ({' '.join(str(exc).split())})") from None


def check_folder(plan: Plan, force: bool) -> None:
    """Refuse (changing nothing) a DIR that is not a folder, is not empty and
    holds no sweep.toml, or (without `force`) holds another sweep."""
    out = plan.out
    if out.exists() and not out.is_dir():
        raise UserError(f"sweep folder {out} exists and is not a folder")
    existing = out / SWEEP_TOML
    if out.is_dir() and any(out.iterdir()):
        if not existing.is_file():
            raise UserError(f"sweep folder {out} exists, is not empty and holds no {SWEEP_TOML}: "
                            f"refusing to write into it (choose another --out)")
        if not force:
            old = read_sweep_toml(out)
            old_cases = [(c.get("name"), c.get("scene_sha256")) for c in old.get("case", [])]
            new_cases = [(c.name, c.sha) for c in plan.cases]
            if old_cases != new_cases:
                diff = _first_difference(old_cases, new_cases)
                raise UserError(f"sweep folder {out} holds a different sweep ({diff}): run it with the "
                                f"same scene and --vary/--set/--zip to resume it, pass --force to start "
                                f"afresh, or choose another --out")


def _prepare_folder(plan: Plan, force: bool) -> None:
    """Create DIR with sweep.toml (after `check_folder`; `force` empties it first)."""
    from .output import atomic_write_text

    check_folder(plan, force)
    out = plan.out
    existing = out / SWEEP_TOML
    if force and existing.is_file():
        for p in out.iterdir():
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
    out.mkdir(parents=True, exist_ok=True)
    (out / STATE_DIR).mkdir(exist_ok=True)
    text = sweep_toml_text(plan)
    if not existing.is_file() or existing.read_text(encoding="utf-8") != text:
        atomic_write_text(existing, text)


def _first_difference(old, new) -> str:
    if len(old) != len(new):
        return f"{len(old)} cases there, {len(new)} now"
    for (a, sa), (b, sb) in zip(old, new):
        if a != b:
            return f"case {a} there, {b} now"
        if sa != sb:
            return f"case {a} has a different scene"
    return "different cases"


# ---------------------------------------------------------------------------- on the worker
class _CaseLock:
    """A blocking flock on DIR/.sweep/<case>.lock (a no-op where unsupported):
    one task at a time works on a case."""

    def __init__(self, out: Path, name: str):
        self.fh = None
        try:
            import fcntl
        except ImportError:
            return
        path = out / STATE_DIR / f"{name}.lock"
        path.parent.mkdir(exist_ok=True)
        self.fh = open(path, "a+")
        fcntl.flock(self.fh.fileno(), fcntl.LOCK_EX)

    def release(self) -> None:
        if self.fh is not None:
            self.fh.close()            # closing drops the flock; the file stays (unlinking it would race)
            self.fh = None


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
    from .output import atomic_write_text

    atomic_write_text(_record_path(out, rec["name"]), json.dumps(rec, indent=1, allow_nan=True) + "\n")


def case_state(out: Path, case: dict) -> tuple[str, dict | None]:
    """What the case folder holds: "done" / "blowup" (finished: record and
    checkpoint agree), "partial" (a checkpoint to resume from) or "fresh"."""
    from . import checkpoint as CK

    folder = out / case["name"]
    rec = read_record(out, case)
    ckpt = None
    if (folder / CK.CHECKPOINT_NAME).is_file():
        try:
            ckpt = CK.load_checkpoint(folder / CK.CHECKPOINT_NAME)
        except UserError:
            ckpt = None
        if ckpt is not None and ckpt.scene_toml != case["scene_toml"]:
            ckpt = None                # another scene's run: start afresh
    if ckpt is not None and not (folder / "diagnostics.csv").is_file():
        ckpt = None
    if rec is not None and ckpt is not None:
        if rec.get("status") == DONE and ckpt.complete:
            return DONE, rec
        if rec.get("status") == BLOWUP and ckpt.reason == CK.BLOWUP:
            return BLOWUP, rec
    if ckpt is not None:
        return (DONE if ckpt.complete else "partial"), None
    return "fresh", None


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"pid{os.getpid()}"


def _one_line(exc) -> str:
    return " ".join(str(exc).split())


def _wipe(folder: Path) -> None:
    """Remove a case folder's leftovers (a run killed before its first checkpoint)."""
    if folder.is_dir() and not folder.is_symlink():
        shutil.rmtree(folder)
    elif folder.exists():
        folder.unlink()


def _scene_of(case: dict):
    """The case's scene, loaded as `taichirod run SCENE --set ...` loads it."""
    from .scene import scene_from_toml

    sc = scene_from_toml(case["source_text"], name=case["scene_name"], source=case["source"],
                         overrides=case["overrides"])
    if sc.to_toml() != case["scene_toml"]:
        raise UserError(f"sweep case {case['name']}: the scene resolves differently on this worker "
                        f"(another taichirod version?)")
    return sc


def _make_record(case, status, code, reason, wall, batch, resumed_from=None, frames=None) -> dict:
    return {"name": case["name"], "index": case["index"], "sha": case["sha"], "status": status,
            "exit_code": int(code), "reason": reason, "wall_s": float(wall), "batch": int(batch),
            "resumed_from": None if resumed_from is None else float(resumed_from), "worker": _worker_name(),
            "frames": frames, "finished_at": time.time()}


def _run_single(out: Path, case: dict, arch: str, checkpoint_every, batch: int = 1) -> dict:
    """One case through `runner.run_scene` (resuming its checkpoint if it has one)."""
    from .runner import run_scene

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
        from . import checkpoint as CK

        try:
            resumed_from = CK.load_checkpoint(folder / CK.CHECKPOINT_NAME).t
        except UserError:
            pass
    try:
        scene = _scene_of(case)
        ck = scene.run.checkpoint_every if checkpoint_every is None else int(checkpoint_every)
        res = run_scene(scene, folder, arch=arch, progress=False, resume=resume, checkpoint_every=ck)
        status, code, reason = DONE, 0, ""
        frames = res.frames
    except BlowUpError as exc:
        status, code, reason = BLOWUP, BlowUpError.exit_code, _one_line(exc)
    except UserError as exc:
        status, code, reason = ERROR, exc.exit_code, _one_line(exc)
    except Exception as exc:  # noqa: BLE001 - recorded, the other cases go on
        status, code, reason = ERROR, 1, f"{type(exc).__name__}: {_one_line(exc)}"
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


def _run_ensemble(out: Path, cases: list, arch: str, checkpoint_every) -> list:
    """Fresh cases with one batch key as the rods of one Ensemble, each case
    folder written exactly as `run_scene` writes it (frames, PVD, CSV rows,
    checkpoints with that rod's state). Raises `_BatchAbort` on anything a
    lone run would have to handle (then the caller resumes each case alone)."""
    from . import checkpoint as CK
    from . import runner as R
    from .output import OutputWriter
    from .simulation import Ensemble

    scenes = [_scene_of(c) for c in cases]
    for sc in scenes:
        R.preflight(sc)
    sc0 = scenes[0]
    ck_every = sc0.run.checkpoint_every if checkpoint_every is None else int(checkpoint_every)
    folders = [out / c["name"] for c in cases]
    for f in folders:
        _wipe(f)
        f.mkdir(parents=True)
    lock_type = getattr(R, "_FolderLock", None)       # the runner's own folder lock, as a lone run takes it
    locks = [lock_type(f) for f in folders] if lock_type is not None else []
    writers = []
    B = len(cases)
    wall0 = time.perf_counter()
    try:
        try:
            with np.errstate(all="ignore"):
                ens = Ensemble(scenes, arch=arch)
        except R.NUMERIC_ERRORS as exc:
            raise _BatchAbort(f"setup: {exc}") from None
        tomls = [sc.to_toml() for sc in scenes]
        for f, sc, text in zip(folders, scenes, tomls):
            w = OutputWriter(f, sc.name, sc.closed)
            writers.append(w)
            w.write_scene(text)
        e_refs = [0.0] * B

        def save(b, reason, state, complete=False):
            w = writers[b]
            CK.save_checkpoint(CK.checkpoint_path(folders[b]), CK.Checkpoint(
                state=_rod_state(state, b, B), frame=w.frame_count - 1, writer=w.state(), e_ref=e_refs[b],
                scene_toml=tomls[b], reason=reason, complete=complete,
                extra={"arch": ens.arch, "checkpoint_every": ck_every}))

        with np.errstate(all="ignore"):
            snaps = ens.snapshots()
            diags = [ens.diagnostics(s, rod=b) for b, s in enumerate(snaps)]
        if not all(np.all(np.isfinite(s[k])) for s in snaps for k in ("x", "v", "omega")):
            raise _BatchAbort("initial state not finite")
        for b in range(B):
            writers[b].write_frame(snaps[b])
            writers[b].write_row(diags[b])
            e_refs[b] = diags[b]["energy"]
        state = ens.state_dict()
        for b in range(B):
            save(b, CK.INITIAL, state)
        n_out = R.output_frames(sc0)
        chunk = 16
        for k in range(1, n_out + 1):
            t_target = min(k * sc0.run.output_interval, sc0.run.t_end)
            while not ens.reached(t_target):
                w = time.perf_counter()
                try:
                    with np.errstate(all="ignore"):
                        ens.advance(t_target, chunk)
                except R.NUMERIC_ERRORS as exc:
                    raise _BatchAbort(f"advance: {exc}") from None
                if ens.failed:
                    raise _BatchAbort("step failed")
                w = time.perf_counter() - w
                chunk = int(min(max(1.0, R.CHUNK_WALL_S * chunk / max(w, 1e-9)), 4.0 * chunk, 1_000_000))
            try:
                with np.errstate(all="ignore"):
                    snaps = ens.snapshots()
                    diags = [ens.diagnostics(s, rod=b) for b, s in enumerate(snaps)]
                    whys = [R.check_health(diags[b], snaps[b], e_refs[b], scenes[b], snaps[b]["dt"],
                                           bool(ens.contact)) for b in range(B)]
            except R.NUMERIC_ERRORS as exc:
                raise _BatchAbort(f"diagnostics: {exc}") from None
            if any(why is not None for why in whys):
                raise _BatchAbort("a rod blew up")
            for b in range(B):
                e_refs[b] = R.next_energy_reference(scenes[b], e_refs[b], diags[b]["energy"])
                writers[b].write_frame(snaps[b])
                writers[b].write_row(diags[b])
            state = ens.state_dict()
            if ck_every and k % ck_every == 0 and k < n_out:
                for b in range(B):
                    save(b, CK.PERIODIC, state)
        for b in range(B):
            save(b, CK.FINAL, state, complete=True)
    finally:
        for w in writers:
            w.close()
        for lock in locks:
            lock.release()
    wall = time.perf_counter() - wall0
    recs = []
    for b, c in enumerate(cases):
        rec = _make_record(c, DONE, 0, "", wall, B, frames=writers[b].frame_count)
        _write_record(out, rec)
        recs.append(rec)
    return recs


def run_task(out: str, cases: list, arch: str = "cpu", checkpoint_every=None) -> list:
    """The Dask task: run `cases` (dicts of `Case.task()`) into sweep folder
    `out` on this worker; returns one record per case. Never raises for a
    case's failure (it is recorded)."""
    from .runtime import init_taichi

    out = Path(out)
    if not (out / SWEEP_TOML).is_file():
        reason = (f"the sweep folder {out} is not visible on worker {_worker_name()}: the driver and the "
                  f"workers need a shared filesystem (the same path on every machine)")
        return [_make_record(c, ERROR, 2, reason, 0.0, len(cases)) for c in cases]
    locks = [_CaseLock(out, c["name"]) for c in sorted(cases, key=lambda c: c["name"])]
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


# ---------------------------------------------------------------------------- the table
def _diag_summary(folder: Path) -> tuple[dict, int]:
    from .output import read_diagnostics

    p = folder / "diagnostics.csv"
    try:
        d = read_diagnostics(p)
    except Exception:  # noqa: BLE001 - missing or empty: no values
        return {}, 0
    if not d or len(d.get("t", [])) == 0:
        return {}, 0
    out = {}
    for k, v in d.items():
        out[k] = float(v[-1])
        if k != "t":
            out[f"{k}_min"] = float(np.min(v))
            out[f"{k}_max"] = float(np.max(v))
    return out, len(d["t"])


def _diag_columns(extra=()) -> list:
    from .diagnostics import COLUMNS

    names = list(COLUMNS) + [c for c in extra if c not in COLUMNS]
    cols = ["t"] if "t" in names else []
    for c in names:
        if c != "t":
            cols += [c, f"{c}_min", f"{c}_max"]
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
    from .output import atomic_write_text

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
        import pandas as pd
    except ImportError:
        return rows
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------- the driver
def _tasks(plan: Plan, todo: list, batch: int) -> list[list]:
    """Cases to run, packed: fresh cases with one batch key in groups of up to
    `batch` (in index order), everything else alone."""
    if batch <= 1:
        return [[c] for c in todo]
    groups: dict = {}
    singles = []
    for c in todo:
        state, _ = case_state(plan.out, c.task())
        if c.batch_key is None or state != "fresh":
            singles.append([c])
        else:
            groups.setdefault(c.batch_key, []).append(c)
    packed = []
    for cs in groups.values():
        packed += [cs[i:i + batch] for i in range(0, len(cs), batch)]
    return sorted(packed + singles, key=lambda cs: cs[0].index)


def available_cpus() -> int:
    """The CPU cores this process may run on (its affinity mask where the OS has one, e.g. a container's
    share), else os.cpu_count()."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def default_workers(n_tasks: int, cpus: int | None = None) -> int:
    """Worker processes of the embedded LocalCluster when --workers is not given: one core left to the
    driver (the scheduler, the client, the table), at least 1, at most one per task. Each worker
    process loads the kernels (~17 s of LLVM on one core) and the driver is busy while cases finish:
    on 2 cores, 5 zajac_unstable cases (32 nodes, t_end 30) took 32 and 38 s with 1 worker and 50 and
    89 s with 2 (the README's table: 25.4 s vs 40.9 s)."""
    cpus = available_cpus() if cpus is None else int(cpus)
    return max(1, min(int(n_tasks), cpus - 1))


def _connect(workers: int | None, scheduler: str | None, n_tasks: int, client=None):
    """(client, cluster, owned): a Dask client to the running cluster at
    `scheduler`, or to a new embedded LocalCluster of `workers` processes."""
    import logging

    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise UserError("taichirod sweep needs Dask distributed: pip install 'taichirod[sweep]' "
                        "(or pip install 'dask[distributed]')") from None
    if client is not None:
        return client, None, False
    if scheduler is not None:
        m = re.fullmatch(r"tcp://\[?([^\]/]+?)\]?:(\d+)/?", scheduler)
        if m:                           # fail fast when nothing listens there (Dask would retry for 20 s)
            import socket

            try:
                socket.create_connection((m.group(1), int(m.group(2))), timeout=10).close()
            except OSError as exc:
                raise UserError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler "
                                f"({type(exc).__name__}: {_one_line(exc)})") from None
        try:
            c = Client(scheduler, timeout="20s")
        except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, ValueError...
            raise UserError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler "
                            f"({type(exc).__name__}: {_one_line(exc)})") from None
        return c, None, True
    n = workers if workers is not None else default_workers(n_tasks)
    # The worker processes start with SIGINT ignored (inherited): Ctrl-C in a terminal reaches the
    # whole process group, and only the driver should act on it (cancel, write sweep.csv, close the
    # cluster); the workers then stop with the cluster, their cases resumable from their checkpoints.
    import signal
    import threading

    old = None
    if threading.current_thread() is threading.main_thread():
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
    except RuntimeError as exc:
        main = sys.modules.get("__main__")
        if getattr(main, "__file__", None) and "failed to start" in str(exc):
            # the workers re-import the main module (multiprocessing spawn): a script calling
            # taichirod.sweep at its top level starts the sweep again in every worker, which fails
            raise UserError(f"sweep: the local Dask workers failed to start ({_one_line(exc)}); a script "
                            f"that calls taichirod.sweep must call it under "
                            f"if __name__ == \"__main__\": (Dask's worker processes import the script)") from None
        raise
    finally:
        if old is not None:
            signal.signal(signal.SIGINT, old)
    return Client(cluster), cluster, True


def run_plan(plan: Plan, workers: int | None = None, scheduler: str | None = None, batch: int = 1,
             arch: str = "cpu", force: bool = False, progress: bool = True, client=None,
             wait_for_workers_s: float = 120.0) -> tuple[list, dict]:
    """Run a validated plan; returns (rows, counts)."""
    if workers is not None and (int(workers) < 1):
        raise UserError(f"--workers: expected an integer >= 1, got {workers}")
    if workers is not None and scheduler is not None:
        raise UserError("--workers and --scheduler exclude each other (the running cluster has its own workers)")
    if int(batch) < 1:
        raise UserError(f"--batch: expected an integer >= 1, got {batch}")
    if arch not in ("cpu", "gpu", "auto"):
        raise UserError(f"--arch: expected one of cpu, gpu, auto, got {arch!r}")
    if scheduler is not None and not re.fullmatch(r"(tcp|tls|ws|wss|inproc|ucx)://\S+", scheduler):
        raise UserError(f"--scheduler {scheduler!r}: expected an address like tcp://HOST:PORT")
    check_folder(plan, force)
    recs: dict[str, dict | None] = {}
    todo = []
    for c in plan.cases:
        state, rec = (("fresh", None) if force else case_state(plan.out, c.task()))
        if rec is not None:
            recs[c.name] = rec
        else:
            recs[c.name] = None
            todo.append(c)
    skipped = len(plan.cases) - len(todo)
    by_name = {c.name: c for c in plan.cases}
    wall0 = time.perf_counter()
    cl = cluster = None
    owned = False
    if todo:                            # connect first: an unreachable scheduler changes nothing on disk
        cl, cluster, owned = _connect(workers, scheduler, math.ceil(len(todo) / int(batch)), client)
    try:
        # wait for a worker only when there is something to run: with every case finished no client
        # was made (a rerun of a finished sweep must not fail, or wait, for want of workers)
        if cl is not None and scheduler is not None and client is None:
            try:
                cl.wait_for_workers(1, timeout=wait_for_workers_s)
            except TimeoutError:
                raise UserError(f"--scheduler {scheduler}: no Dask worker joined within "
                                f"{wait_for_workers_s:.0f} s") from None
            except Exception as exc:  # noqa: BLE001 - the scheduler went away (CommClosedError, ...)
                raise UserError(f"--scheduler {scheduler}: lost the connection to the Dask scheduler "
                                f"while waiting for a worker ({type(exc).__name__}: {_one_line(exc)})") from None
        _prepare_folder(plan, force)
    except BaseException:
        if owned:
            cl.close()
            if cluster is not None:
                cluster.close()
        raise
    out_abs = str(plan.out.resolve())
    rows = {c.name: case_row(plan, c, recs[c.name]) for c in plan.cases}

    def table():
        return [rows[c.name] for c in plan.cases]

    write_table(plan, table())
    last_write = time.perf_counter()
    if todo:
        tasks = _tasks(plan, todo, int(batch))
        bar = None
        futures = []
        try:
            from distributed import as_completed

            token = hashlib.sha256(f"{out_abs}{time.time_ns()}{os.getpid()}".encode()).hexdigest()[:10]
            for cs in tasks:
                fut = cl.submit(run_task, out_abs, [c.task() for c in cs], arch, plan.checkpoint_every,
                                key=f"taichirod-case-{cs[0].name[:60]}-{token}", pure=False)
                futures.append((fut, cs))
            fut_cases = {f.key: cs for f, cs in futures}
            if progress:
                from tqdm import tqdm

                bar = tqdm(total=len(plan.cases), initial=skipped, unit="case", file=sys.stderr,
                           dynamic_ncols=True, desc="sweep")
            for fut in as_completed([f for f, _ in futures]):
                cs = fut_cases[fut.key]
                try:
                    res = fut.result()
                except Exception as exc:  # noqa: BLE001 - KilledWorker, unpicklable, ...: recorded
                    reason = f"{type(exc).__name__}: {_one_line(exc)}"
                    res = [_make_record(c.task(), ERROR, 1, reason, math.nan, len(cs)) for c in cs]
                    for r in res:
                        r["worker"] = ""
                        _write_record(plan.out, r)
                for r in res:
                    c = by_name[r["name"]]
                    recs[c.name] = r
                    rows[c.name] = case_row(plan, c, r)
                if time.perf_counter() - last_write > TABLE_EVERY_S:     # a large sweep: not on every case
                    write_table(plan, table())
                    last_write = time.perf_counter()
                if bar is not None:
                    done = sum(1 for r in recs.values() if r is not None and r.get("status") == DONE)
                    bad = sum(1 for r in recs.values() if r is not None and r.get("status") in (BLOWUP, ERROR))
                    bar.set_postfix_str(f"{done} done, {bad} failed", refresh=False)
                    bar.update(len(res))
        except KeyboardInterrupt:
            for f, _ in futures:
                f.cancel()
            raise
        finally:
            if bar is not None:
                bar.close()
            write_table(plan, table())
            if owned:
                cl.close()
                if cluster is not None:
                    cluster.close()
    counts = {"cases": len(plan.cases), "skipped": skipped, "wall_s": time.perf_counter() - wall0}
    for s in (DONE, BLOWUP, ERROR, PENDING):
        counts[s] = sum(1 for r in rows.values() if r["status"] == s)
    return table(), counts


def sweep(scene, vary, *, zip: bool = False, out=None, workers: int | None = None, scheduler: str | None = None,
          client=None, batch: int = 1, arch: str = "cpu", sets: dict | None = None,
          checkpoint_every: int | None = None, force: bool = False, progress: bool = True):
    """Run a parameter sweep on Dask; returns the sweep table (DIR/sweep.csv) as a
    pandas DataFrame if pandas is installed, else a list of dicts.

    `scene`: a scene file or a `Scene`. `vary`: {key: values}, values a list or
    a VALUES string (`"1.5,1.6"`, `"1.5:2.0:11"`, `"0..99"`); several keys make
    the Cartesian product, `zip=True` pairs them. `sets`: fixed overrides.
    `out`: the sweep folder (default outputs/<name>_sweep). `workers`: size of
    the embedded LocalCluster (default `default_workers`: the CPU cores less
    one for the driver, at least 1, at most the number of tasks);
    `scheduler`: address of a running cluster; `client`: an existing
    distributed.Client. `batch`: up to this many cases of the same shapes per
    task, as one Ensemble. Running the same sweep again resumes it."""
    plan = plan_sweep(scene, vary, zip=zip, sets=sets, out=out, checkpoint_every=checkpoint_every)
    rows, _ = run_plan(plan, workers=workers, scheduler=scheduler, batch=batch, arch=arch, force=force,
                       progress=progress, client=client)
    return _as_table(rows)


# ---------------------------------------------------------------------------- CLI
def cmd_sweep(args) -> int:
    from .cli import _parse_sets

    sets = _parse_sets(getattr(args, "set", None))
    if args.t_end is not None:
        sets["run.t_end"] = args.t_end
    vary = [parse_vary(v) for v in args.vary]
    keys = [k for k, _ in vary]
    dup = {k for k in keys if keys.count(k) > 1}
    if dup:
        raise UserError(f"--vary {sorted(dup)[0]}: given twice (one --vary per key)")
    plan = plan_sweep(args.scene, vary, zip=args.zip, sets=sets, out=args.out,
                      checkpoint_every=args.checkpoint_every)
    try:
        rows, n = run_plan(plan, workers=args.workers, scheduler=args.scheduler, batch=args.batch,
                           arch=args.arch, force=args.force, progress=not args.quiet)
    except KeyboardInterrupt:
        done = sum(1 for c in plan.cases if (read_record(plan.out, c.task()) or {}).get("status") in FINISHED)
        print(f"taichirod: interrupted: {done} of {len(plan.cases)} cases finished ({plan.out / SWEEP_CSV}); "
              f"run the same command again to resume the sweep", file=sys.stderr)
        return 130
    failed = n[BLOWUP] + n[ERROR]
    parts = [f"{n[DONE]} done"]
    if n[BLOWUP]:
        parts.append(f"{n[BLOWUP]} blew up")
    if n[ERROR]:
        parts.append(f"{n[ERROR]} failed")
    if n[PENDING]:
        parts.append(f"{n[PENDING]} pending")
    skipped = f", {n['skipped']} already finished" if n["skipped"] else ""
    print(f"sweep of {n['cases']} cases in {plan.out}: {', '.join(parts)}{skipped} ({n['wall_s']:.1f} s); "
          f"table {plan.out / SWEEP_CSV}")
    for r in rows:
        if r["status"] in (BLOWUP, ERROR):
            print(f"  {r['case']}: {r['status']}: {r['reason']}", file=sys.stderr)
    return 3 if failed or n[PENDING] else 0


def register(subparsers) -> None:
    from .cli import _nonneg_int

    def pos_int(text):
        import argparse

        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
        if v < 1:
            raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {v}")
        return v

    s = subparsers.add_parser(
        "sweep", help="run a parameter sweep (one run per case) on Dask",
        description="Run the scene once per combination of the varied values, each case an ordinary run in "
                    "DIR/<case>/ (as `taichirod run SCENE --set KEY=VALUE ... --out DIR/<case>` writes it), plus "
                    "DIR/sweep.csv (one row per case: values, status, wall time, final/min/max diagnostics) and "
                    "DIR/sweep.toml (the definition). Running the same sweep again resumes it: finished cases "
                    "are skipped, interrupted ones continue from their checkpoints.",
        epilog="VALUES: a list 1.5,1.6,1.7; an inclusive range A:B:N (N values from A to B); integers A..B "
               "(seeds: 0..99). Exit codes: 0 every case done, 2 bad input (nothing ran), 3 some case blew up "
               "or failed (see sweep.csv), 130/143 interrupted.")
    s.add_argument("scene", help="scene file (TOML)")
    s.add_argument("--vary", action="append", default=[], required=True, metavar="KEY=VALUES",
                   help="a varied scene key and its values (repeatable; several make the Cartesian product)")
    s.add_argument("--zip", action="store_true", help="pair the --vary lists element by element instead")
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a fixed override for every case, as for `taichirod run` (repeatable)")
    s.add_argument("--t-end", type=float, default=None, help="override run.t_end for every case")
    s.add_argument("--out", default=None, metavar="DIR", help="sweep folder (default outputs/<name>_sweep/)")
    s.add_argument("--workers", type=pos_int, default=None, metavar="N",
                   help="worker processes of the embedded local Dask cluster (default: the CPU cores "
                        "less one, for the driver; at least 1, at most one per task. Measured on 2 cores: "
                        "a 5-case sweep took 32-38 s with 1 worker, 50-89 s with 2, as each worker "
                        "process loads the kernels and competes with the driver)")
    s.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="send the cases to a running Dask cluster instead (its workers must see DIR)")
    s.add_argument("--batch", type=pos_int, default=1, metavar="K",
                   help="pack up to K cases of the same array shapes into one Ensemble per task (default 1)")
    s.add_argument("--arch", default="cpu", choices=["cpu", "gpu", "auto"], help="Taichi backend on the workers")
    s.add_argument("--checkpoint-every", type=_nonneg_int, default=None, metavar="K",
                   help="checkpoint every K output frames (default: run.checkpoint_every)")
    s.add_argument("--force", action="store_true", help="start the sweep in DIR afresh (deletes its cases)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_sweep)
