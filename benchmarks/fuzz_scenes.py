"""Fuzz `taichirod.load_scene` with mutated bundled scenes: count the tracebacks (must be 0).

    python benchmarks/fuzz_scenes.py [--mutants 30000] [--seed 0] [--check 0] [--show 5]

Each mutant is one bundled scene (scenes/*.toml, the [physical] ones included) with 1 to 3 keys
set to a drawn value: extreme floats (±1e308, ±inf, nan, 0, -0.0, 1e-308, 5e-324), log-uniform
floats of either sign from 1e-320 to 1e308, integers up to 10**400, booleans, strings ("auto",
words, quantities with units and exponents such as "1e999999999 nm"), the key one of the scene's
own keys or any key of the schema. A mutant must load (a `Scene`) or raise the project's
`UserError` whose every line names a scene key; any other exception is a traceback, reported with
the mutation that caused it. `--check N` also sends the first N mutants through `taichirod check`
(in this process, `--set` overrides; exit 0 or 2, stderr lines naming a key).

Prints the number of mutants, loaded / refused / tracebacks, and the wall time; exit code 1 if
any traceback. The default suite's share of this (a deterministic single-key sweep over every
numeric key of every scene) is tests/test_cli.py::test_extreme_values_*.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import random
import sys
import time
import tomllib
import traceback
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

EXTREMES = [1e308, -1e308, math.inf, -math.inf, math.nan, 0, 0.0, -0.0, 1e-308, -1e-308, 5e-324, 1.7976931348623157e308,
            2**31, 2**53 + 1, 2**63 - 1, -2**63, 10**30, -10**30, 10**400, True, False]
UNITS = ["nm", "um", "µm", "m", "mm", "A", "bp", "s", "ms", "us", "ns", "ps", "K", "C", "°C", "Pa s", "mPa s", "cP",
         "J m", "pN nm^2", "kT nm", "", "furlong"]
WORDS = ["auto", "", "text", "closed", "open", "circle", "line", "arc", "implicit", "rk4", "inf", "nan", "1e308"]


def draw_value(rng: random.Random):
    r = rng.random()
    if r < 0.30:
        return rng.choice(EXTREMES)
    if r < 0.50:
        mag = 10 ** rng.uniform(-320, 308)
        return rng.choice((1, -1)) * mag
    if r < 0.62:
        return rng.choice((1, -1)) * rng.randrange(0, 10 ** rng.randrange(1, 40))
    if r < 0.70:
        return rng.choice(WORDS)
    if r < 0.95:                               # a quantity with a unit
        x = rng.choice(["1", "0", "-1", "1e308", "1e-308", "1e999999999", "-1e999999999", "1e-999999999", "2.5",
                        f"{rng.uniform(-5, 5):.3g}e{rng.randrange(-400, 400)}", "inf", "nan", ".5", "1e"])
        return f"{x} {rng.choice(UNITS)}".strip()
    return rng.uniform(-10, 10)


def scene_keys(raw: dict, schema: dict) -> tuple[list, list]:
    own = [(s, k) for s, t in raw.items() if isinstance(t, dict) for k in t]
    every = [(s, k) for s in schema if s for k in schema[s]]
    return own, every


def mutate(rng: random.Random, raw: dict, own: list, every: list) -> tuple[dict, list]:
    m = {s: (dict(t) if isinstance(t, dict) else t) for s, t in raw.items()}
    changes = []
    for _ in range(rng.randint(1, 3)):
        sec, key = rng.choice(own if own and rng.random() < 0.6 else every)
        old = m.get(sec, {}).get(key) if isinstance(m.get(sec), dict) else None
        if isinstance(old, (int, float)) and not isinstance(old, bool) and rng.random() < 0.3:
            v = type(old)(old * rng.uniform(0.3, 3.0)) if isinstance(old, float) else old + rng.randint(-3, 3)
        else:                              # (a mild change of the scene's own value: deeper checks run)
            v = draw_value(rng)
        m.setdefault(sec, {})
        if isinstance(m[sec], dict):
            m[sec][key] = v
        changes.append((f"{sec}.{key}", v))
    return m, changes


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mutants", type=int, default=30_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--check", type=int, default=0, help="also run the first N mutants through `taichirod check`")
    ap.add_argument("--show", type=int, default=5, help="tracebacks to print in full")
    args = ap.parse_args(argv)

    from taichirod.cli import main as cli_main
    from taichirod.errors import UserError
    from taichirod.scene import SCHEMA, scene_from_dict

    known = {f"{s}.{k}" if s else k for s in SCHEMA for k in SCHEMA[s]} | set(SCHEMA)
    scenes = sorted((ROOT / "scenes").glob("*.toml"))
    bases = []
    for p in scenes:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
        bases.append((p, raw, *scene_keys(raw, SCHEMA)))
    rng = random.Random(args.seed)
    counts, kinds, shown = Counter(), Counter(), 0
    t0 = time.perf_counter()
    for i in range(args.mutants):
        path, raw, own, every = bases[i % len(bases)]
        m, changes = mutate(rng, raw, own, every)
        failure = None
        try:
            scene_from_dict(m, name=path.stem, source=str(path))
            counts["loaded"] += 1
        except UserError as exc:
            counts["refused"] += 1
            bad = [line for line in str(exc).splitlines() if line.split(":")[0] not in known]
            if bad:
                failure = f"UserError naming no key: {bad[0][:200]}"
        except Exception as exc:  # noqa: BLE001 - what this script counts
            failure = "".join(traceback.format_exception(exc)[-3:])
        if failure is None and i < args.check:
            argv = ["check", str(path)]
            for k, v in changes:
                if isinstance(v, str):
                    text = '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
                elif isinstance(v, bool):
                    text = "true" if v else "false"
                elif isinstance(v, float):
                    text = "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
                else:
                    text = str(v)
                argv += ["--set", f"{k}={text}"]
            err = io.StringIO()
            try:
                with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
                    code = cli_main(argv)
                lines = err.getvalue().splitlines()
                if code not in (0, 2) or any(not ln.startswith("taichirod: ") for ln in lines):
                    failure = f"check exit {code}: {err.getvalue()[:300]}"
            except BaseException as exc:  # noqa: BLE001
                failure = "check: " + "".join(traceback.format_exception(exc)[-3:])
        if failure is not None:
            counts["tracebacks"] += 1
            kinds[failure.splitlines()[-1][:120]] += 1
            if shown < args.show:
                shown += 1
                print(f"--- {path.name}: {changes}\n{failure}", file=sys.stderr)
    wall = time.perf_counter() - t0
    print(f"{args.mutants} mutants of {len(scenes)} bundled scenes (seed {args.seed}): {counts['loaded']} loaded, "
          f"{counts['refused']} refused with a UserError, {counts['tracebacks']} tracebacks; "
          f"{min(args.check, args.mutants)} also through `taichirod check`; {wall:.1f} s")
    for k, n in kinds.most_common(10):
        print(f"  {n} x {k}")
    return 1 if counts["tracebacks"] else 0


if __name__ == "__main__":
    sys.exit(main())
