"""The sweep plan: `--vary` values expanded (lists, ranges A:B:N, integers A..B), combined (the
Cartesian product, or `zip`), each case named and its scene loaded and preflighted on the driver.
Pure Python: nothing here compiles a kernel or touches the disk but to read the scene file."""

from __future__ import annotations

import difflib
import hashlib
import itertools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import SceneError, UserError
from ..runner import preflight
from ..scene import SCHEMA, Scene, parse_value, scene_from_toml, toml_value
from ..simulation import BATCH_SHARED, adaptive, resolve_dt

MAX_CASES = 100_000
MAX_NAME = 160                  # characters of a case folder name


# ---------------------------------------------------------------------------- values
_INT_RE = r"[+-]?\d+"
_SEEDS = re.compile(rf"^\s*({_INT_RE})\s*\.\.\s*({_INT_RE})\s*$")
_SAFE = re.compile(r"[^A-Za-z0-9._+=-]")


def check_key(key: str) -> str:
    """A dotted scene key that may be varied (section.key of the schema); raises `UserError`."""
    schema = SCHEMA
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
    return SCHEMA[sec][k].kind


def _clean_float(v: float) -> float:
    """A range point rounded to 12 significant digits (1.5499999999999998 → 1.55)."""
    return float(f"{v:.12g}")


def _normalise(key: str, v, what: str):
    """A value as the scene key's type: numbers for float keys become floats, so
    that the table and the folder name show what the run uses."""
    kind = _kind(key)
    if kind in ("vec3", "vec2") and isinstance(v, (list, tuple)):      # a vector value: floats (checked by the scene)
        return [float(c) if isinstance(c, int) and not isinstance(c, bool) else c for c in v]
    if kind in ("float", "float_or_auto") and isinstance(v, int) and not isinstance(v, bool):
        return float(v)
    if kind == "float" and isinstance(v, float) and not math.isfinite(v):
        raise UserError(f"--vary {key}: expected finite numbers, got {what}")
    return v


def _top_level_items(s: str) -> list[str]:
    """`s` split at the commas outside brackets and quotes (vector values: `[0,0,1],[0,0,2]`)."""
    items, depth, quote, start = [], 0, "", 0
    for i, c in enumerate(s):
        if quote:
            quote = "" if c == quote else quote
        elif c in "\"'":
            quote = c
        elif c == "[":
            depth += 1
        elif c == "]":
            depth -= 1
        elif c == "," and depth == 0:
            items.append(s[start:i])
            start = i + 1
    items.append(s[start:])
    return items


def parse_values(key: str, text: str) -> list:
    """VALUES of `--vary KEY=VALUES`: a list `1.5,1.6,1.7` (TOML values, bare
    words are strings), an inclusive range `A:B:N` (N values from A to B) or
    integers `A..B` (inclusive: seeds `0..99`). Raises `UserError`."""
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
    items = [p.strip() for p in _top_level_items(s)]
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
        if isinstance(v, tuple):
            v = list(v)
        if not isinstance(v, (bool, int, float, str)) and not (isinstance(v, list) and _kind(key) in ("vec3", "vec2")):
            raise UserError(f"vary[{key!r}]: expected numbers, strings or booleans (a list for a vector key), "
                            f"got {v!r}")
        out.append(_normalise(key, v, repr(v)))
    return out


def _fmt_value(v) -> str:
    """A value for a folder name and for the table: TOML-like, exact for floats."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, list):                  # a vector value: its components joined by 'x'
        return "x".join(_fmt_value(c) for c in v)
    return str(v)


def _set_arg(v) -> str:
    """The value as `taichirod run --set key=VALUE` reads it back (exactly)."""
    return toml_value(v) if isinstance(v, (str, list)) else _fmt_value(v)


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
    if scene.growth.rate != 0.0:
        return None
    shared = tuple(getattr(getattr(scene, k.split(".")[0]), k.split(".")[1]) for k in BATCH_SHARED)
    return shared + (adaptive(scene), resolve_dt(scene), scene.h, scene.run.output_interval, scene.run.t_end,
                     scene.run.checkpoint_every)


def _vary_items(vary) -> list:
    """`vary` as (key, values) pairs: a dict or a list of pairs."""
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
    return items


def vary_map(vary, zip: bool = False, sets: dict | None = None) -> dict[str, list]:
    """{key: values}, every key checked, every value list expanded (`parse_values`) and, for a
    product, free of repeats; no key both varied and set."""
    vmap: dict[str, list] = {}
    for key, values in _vary_items(vary):
        key = check_key(str(key))
        if key in vmap:
            raise UserError(f"--vary {key}: given twice (one --vary per key)")
        vals = _value_list(key, values)
        if not zip:
            dup = _first_duplicate(vals)
            if dup is not None:
                raise UserError(f"--vary {key}: value {_fmt_value(dup)} appears twice")
        vmap[key] = vals
    for key in sets or {}:
        if key in vmap:
            raise UserError(f"--set {key}: the key is also varied (--vary {key})")
    return vmap


def combinations(vmap: dict[str, list], zip: bool = False) -> list[tuple]:
    """The cases' values, in the order of `vmap`'s keys: the Cartesian product (the last key
    varying fastest), or with `zip` the lists paired element by element."""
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
        return combos
    total = math.prod(len(v) for v in vmap.values())
    if total > MAX_CASES:
        raise UserError(f"sweep: {total} cases, expected at most {MAX_CASES}")
    return list(itertools.product(*(vmap[k] for k in keys)))


def _base_scene(scene) -> tuple[str, str, str]:
    """(TOML text, name, path) of the swept scene: a `Scene` or a scene file (read once: the
    workers get the same text)."""
    if isinstance(scene, Scene):
        return scene.to_toml(), scene.name, scene.source or scene.name
    scene_path = str(scene)
    if not Path(scene_path).is_file():
        raise SceneError("", f"scene file not found: {scene_path}")
    try:
        text = Path(scene_path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError("", f"cannot read scene file {scene_path}: {exc}") from None
    return text, Path(scene_path).stem, scene_path


def _load_checked(text: str, name: str, scene_path: str, overrides: dict) -> Scene:
    """What `load_scene(path, overrides)` and `runner.preflight` do, from the text read once."""
    try:
        sc = scene_from_toml(text, name=name, source=scene_path, overrides=overrides)
        preflight(sc)
        return sc
    except (ArithmeticError, ValueError) as exc:
        if isinstance(exc, UserError):
            raise
        raise SceneError("", f"{scene_path}: values out of the representable range "
                             f"({type(exc).__name__}: {exc})") from None


def _cases(combos: list, keys: list, sets: dict, text: str, name: str, scene_path: str) -> tuple[list, list]:
    """(cases, their run names); every case's scene problems raised at once, naming the case."""
    width = max(2, len(str(len(combos) - 1)))
    cases, problems, seen, run_names = [], [], set(), []
    for i, combo in enumerate(combos):
        values = dict(zip_(keys, combo))
        label = " ".join(f"{k}={_fmt_value(v)}" for k, v in values.items())
        try:
            sc = _load_checked(text, name, scene_path, {**sets, **values})
        except SceneError as exc:
            for e in exc.errors:
                if str(e) not in seen:
                    seen.add(str(e))
                    problems.append(SceneError("", f"{e} (sweep case {label})"))
            continue
        cases.append(Case(i, case_name(i, width, values), values, sc.to_toml(), name, _batch_key(sc),
                          source_text=text, source=scene_path, overrides={**sets, **values}))
        run_names.append(sc.name)
    if problems:
        raise SceneError.combine(problems)
    if len({c.name for c in cases}) != len(cases):      # truncated names collide: index only
        for c in cases:
            c.name = f"{c.index:0{width}d}"
    return cases, run_names


def plan_sweep(scene, vary, zip: bool = False, sets: dict | None = None, out=None,
               checkpoint_every: int | None = None) -> Plan:
    """Expand and validate a sweep: every case's scene is loaded with its
    overrides and preflighted; all problems are raised at once (`SceneError`,
    one line each, naming the case) before anything runs."""
    sets = dict(sets or {})
    vmap = vary_map(vary, zip, sets)
    keys = list(vmap)
    combos = combinations(vmap, zip)
    text, name, scene_path = _base_scene(scene)
    try:
        base_toml = _load_checked(text, name, scene_path, sets).to_toml()
    except SceneError:
        base_toml = None       # invalid on its own, maybe valid with every case's values (then not stored)
    cases, run_names = _cases(combos, keys, sets, text, name, scene_path)
    if out is None:
        out = Path("outputs") / f"{run_names[0]}_sweep"      # like `taichirod run`: outputs/<name>
    return Plan(scene_path=scene_path, out=Path(out), keys=keys, vary=vmap, zip=bool(zip), sets=sets,
                cases=cases, base_toml=base_toml, checkpoint_every=checkpoint_every)


def zip_(*a):
    return zip(*a)


def _hashable(v):
    return ("list",) + tuple(_hashable(c) for c in v) if isinstance(v, list) else (type(v), v)


def _first_duplicate(items):
    seen = set()
    for it in items:
        key = tuple(_hashable(v) for v in it) if isinstance(it, tuple) else _hashable(it)
        if key in seen:
            return it
        seen.add(key)
    return None


