"""The command line refuses bad input with exit code 2 and one line on stderr
naming the offending key (or the file), never a traceback; and it never
overwrites an output folder without --force.

The property tests generate scenes from `scene.SCHEMA` itself (so they follow
new keys): unknown keys, wrong types, out-of-range values, broken cross-key
rules, sections that are not tables, TOML syntax errors, undecodable files
and bad --set overrides. `check` compiles no kernels, so thousands of cases
run in-process in seconds; `run` gets fewer, and a handful go through a real
subprocess.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taichirod.cli import main
from taichirod.integrators.step_size import stable_dt_estimate
from taichirod.scene import SCHEMA, scene_from_dict

CHECK_EXAMPLES = int(os.environ.get("TAICHIROD_FUZZ_CHECK", 2000))
RUN_EXAMPLES = int(os.environ.get("TAICHIROD_FUZZ_RUN", 300))
FREE_EXAMPLES = int(os.environ.get("TAICHIROD_FUZZ_FREE", 1000))
FILE = object()        # expected: the message names the scene file

SECTIONS = [s for s in SCHEMA if s]
KEYS = [(sec, k, spec) for sec in SCHEMA for k, spec in SCHEMA[sec].items()]


def dotted(sec: str, key: str) -> str:
    return f"{sec}.{key}" if sec else key


BASE_CLOSED = {"name": "fuzz", "rod": {"topology": "closed", "nodes": 16},
               "twist": {"total": 1.0}, "run": {"t_end": 1.0, "output_interval": 0.5}}
BASE_OPEN = {"name": "fuzz", "rod": {"topology": "open", "nodes": 16, "shape": "arc", "arc_angle": 1.0, "length": 3.0},
             "material": {"omega0": 2.0}, "run": {"t_end": 1.0, "output_interval": 0.5}}
for _b in (BASE_CLOSED, BASE_OPEN):
    scene_from_dict(_b)          # the bases themselves are valid


# -- a small TOML writer (any key text, any TOML value) ---------------------------
def toml_str(s: str) -> str:
    out = []
    for ch in s:
        o = ord(ch)
        if ch == "\\":
            out.append("\\\\")
        elif ch == '"':
            out.append('\\"')
        elif o < 0x20 or o == 0x7F:
            out.append({"\n": "\\n", "\t": "\\t", "\r": "\\r"}.get(ch, f"\\u{o:04X}"))
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return toml_str(v)
    if isinstance(v, (dt.datetime, dt.date, dt.time)):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_str(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def toml_doc(raw: dict) -> str:
    lines = [f"{toml_str(k)} = {toml_value(v)}" for k, v in raw.items() if not isinstance(v, dict)]
    for k, v in raw.items():
        if isinstance(v, dict):
            lines.append(f"[{toml_str(k)}]")
            lines += [f"{toml_str(kk)} = {toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


# -- strategies --------------------------------------------------------------------
scalars = st.one_of(st.integers(-10**6, 10**6), st.floats(allow_nan=True), st.text(max_size=8), st.booleans(),
                    st.datetimes(min_value=dt.datetime(1900, 1, 1), max_value=dt.datetime(2100, 1, 1)),
                    st.dates(min_value=dt.date(1900, 1, 1)))
values = st.one_of(scalars, st.lists(scalars, max_size=3),
                   st.dictionaries(st.text(min_size=1, max_size=5), scalars, max_size=2))
not_float = st.one_of(st.text(max_size=8), st.booleans(), st.lists(scalars, max_size=2),
                      st.dictionaries(st.text(min_size=1, max_size=4), scalars, min_size=1, max_size=2),
                      st.datetimes(min_value=dt.datetime(1900, 1, 1), max_value=dt.datetime(2100, 1, 1)))
WRONG = {
    "int": st.one_of(not_float, st.floats(allow_nan=False, allow_infinity=False)),
    "float": not_float,
    "float_or_auto": not_float.filter(lambda v: v != "auto"),
    "str": st.one_of(st.integers(), st.floats(allow_nan=False), st.booleans(), st.lists(scalars, max_size=2)),
    "bool": st.one_of(st.integers(), st.floats(allow_nan=False), st.text(max_size=6), st.lists(scalars, max_size=2)),
}
_CANDIDATES_F = [-1e300, -1e6, -3.0, -1.0, -1e-300, 0.0, 1e-300, 0.25, 0.5, 0.61, 0.7, 1.0, 1.5, 3.0, 7.0, 1e6, 1e300]
_CANDIDATES_I = [-10**12, -10**6, -5, -1, 0, 1, 2, 3, 5, 100, 10**6]


def _bad_numbers(spec) -> list:
    """Values of the right type that the key's range check refuses."""
    if spec.check is None:
        return []
    cands = _CANDIDATES_I if spec.kind == "int" else _CANDIDATES_F
    out = []
    for v in cands:
        try:
            if not spec.check(v):
                out.append(v)
        except Exception:        # noqa: BLE001 - a check that cannot take the value refuses it
            out.append(v)
    return out


def out_of_range(spec):
    """A strategy of values of the right type outside the key's range, or None."""
    if spec.kind == "str":
        if spec.choices:
            return st.text(max_size=10).filter(lambda v: v not in spec.choices)
        if spec.check is not None:
            return st.text(max_size=10).filter(lambda v: not spec.check(v))
        return None
    if spec.kind == "bool":
        return None
    nonfinite = [math.nan, math.inf, -math.inf] if spec.kind in ("float", "float_or_auto") else []
    bad = _bad_numbers(spec)
    if not bad and not nonfinite:
        return None
    opts = [st.sampled_from(bad + nonfinite)]
    if bad:
        # no subnormals: once Taichi has run in this process the CPU flushes them to zero, so
        # tomllib reads -1e-310 as -0.0 (which `>= 0` accepts); a fresh `taichirod` process does not
        num = (st.integers(-10**9, 10**9) if spec.kind == "int"
               else st.floats(allow_nan=False, allow_infinity=False, allow_subnormal=False))
        opts.append(num.filter(lambda v: not spec.check(v)))
    return st.one_of(*opts)


RANGE_KEYS = [(sec, k, spec, out_of_range(spec)) for sec, k, spec in KEYS if out_of_range(spec) is not None]
TYPE_KEYS = [(sec, k, spec) for sec, k, spec in KEYS if spec.kind in WRONG]
key_names = st.text(min_size=1, max_size=12)


@st.composite
def unknown_key(draw):
    sec = draw(st.sampled_from([""] + SECTIONS))
    taken = set(SCHEMA[sec]) | (set(SECTIONS) if sec == "" else set())
    name = draw(key_names.filter(lambda s: s not in taken))
    return ("set", sec, name, draw(values)), dotted(sec, name)


@st.composite
def wrong_type(draw):
    sec, k, spec = draw(st.sampled_from(TYPE_KEYS))
    return ("set", sec, k, draw(WRONG[spec.kind])), dotted(sec, k)


@st.composite
def bad_range(draw):
    sec, k, spec, strat = draw(st.sampled_from(RANGE_KEYS))
    return ("set", sec, k, draw(strat)), dotted(sec, k)


@st.composite
def not_a_table(draw):
    sec = draw(st.sampled_from(SECTIONS))
    v = draw(st.one_of(scalars, st.lists(scalars, max_size=2), st.just([{"nodes": 16}])))
    return ("table", sec, None, v), sec


def _cross(base: dict, draw):
    """A rule between keys broken (values each valid on its own)."""
    closed = base["rod"]["topology"] == "closed"
    h = (base["rod"].get("length", 2 * math.pi)) / (16 if closed else 15)
    est = stable_dt_estimate(scene_from_dict({**base, "run": {**base["run"], "integrator": "rk4"}}))
    cases = [
        (("set", "run", "output_interval", draw(st.floats(1.01, 1e6))), "run.output_interval"),
        (("set", "rod", "perturbation_center", draw(st.floats(7.0, 1e6))), "rod.perturbation_center"),
        # RK4: a hand-set step far above the bending limit (the implicit integrator has none without contact)
        (("table", "run", None, {**base["run"], "integrator": "rk4", "dt": est * draw(st.floats(4.01, 1e6))}),
         "run.dt"),
        (("set", "rod", "shape", "line" if closed else "circle"), "rod.shape"),
    ]
    if closed:
        cases.append((("set", "rod", "arc_angle", draw(st.floats(0.1, 6.0))), "rod.arc_angle"))
        # the implicit integrator's cyclic solve needs 5 nodes on a closed rod
        cases.append((("set", "rod", "nodes", 4), "rod.nodes"))
    if "contact" in SCHEMA:
        if closed:   # 16 nodes: the default contact exclusion (8 nodes) leaves no pair
            cases.append((("set", "contact", "enabled", True), "rod.nodes"))
        else:        # a radius above L/4
            cases.append((("set", "contact", "radius", base["rod"]["length"] * draw(st.floats(0.26, 10.0))),
                          "contact.radius"))
    assert h > 0
    return draw(st.sampled_from(cases))


def apply(raw: dict, mutation) -> None:
    what, sec, k, v = mutation
    if what == "table":
        raw[sec] = v
    elif sec == "":
        raw[k] = v
    else:
        if not isinstance(raw.get(sec, {}), dict):
            raw[sec] = {}
        raw.setdefault(sec, {})[k] = v


@st.composite
def bad_scene(draw):
    """(TOML text or bytes, set of keys of which the message must name one, or FILE)."""
    base = draw(st.sampled_from([BASE_CLOSED, BASE_OPEN]))
    raw = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    kind = draw(st.sampled_from(["unknown", "type", "range", "cross", "table", "mixed", "syntax", "bytes"]))
    if kind in ("syntax", "bytes"):
        text = toml_doc(raw)
        if kind == "bytes":
            data = text.encode()
            i = draw(st.integers(0, len(data)))
            junk = draw(st.sampled_from([b"\xff", b"\xc3\x28", b"\xe2\x82", b"\xf0\x28\x8c\x28", b"\x80"]))
            return data[:i] + junk + data[i:], FILE
        return draw(broken_toml(text)), FILE
    one = {"unknown": unknown_key(), "type": wrong_type(), "range": bad_range(), "table": not_a_table()}
    if kind == "cross":
        mutations = [_cross(base, draw)]
    elif kind == "mixed":
        mutations = draw(st.lists(st.one_of(unknown_key(), wrong_type(), bad_range()), min_size=2, max_size=4))
        if draw(st.booleans()):
            mutations.append(draw(not_a_table()))
    else:
        mutations = [draw(one[kind])]
    for m, _ in mutations:
        apply(raw, m)
    return toml_doc(raw), {key for _, key in mutations}


BAD_LINES = ['[rod', 'nodes = ', '= 1', 'a = 1 2', 'x = "unterminated', '[[', 'nodes = 0x', 'n = [1, 2',
             '[run]\nt_end = 1\nt_end = 2', '[rod]\n[rod]', 'a.b = 1\na = 2', 'v = 1979-13-45', 'k = tru',
             'k = {a = 1', '"k = 1', "k = '''", 'k = 1__0', '[a..b]', 'k = +nan0']


@st.composite
def broken_toml(draw, text: str):
    lines = text.splitlines()
    if draw(st.booleans()):
        i = draw(st.integers(0, len(lines)))
        lines.insert(i, draw(st.sampled_from(BAD_LINES)))
        out = "\n".join(lines) + "\n"
    else:       # random character edits, kept only when the result is not TOML
        out = text
        for _ in range(draw(st.integers(1, 4))):
            i = draw(st.integers(0, len(out)))
            op = draw(st.sampled_from(["insert", "delete", "replace"]))
            ch = draw(st.sampled_from(list('[]="\'=#.,{}\n\\ ') + ["\x00", "é"]))
            if op == "insert":
                out = out[:i] + ch + out[i:]
            elif op == "delete":
                out = out[:i] + out[i + 1:]
            else:
                out = out[:i] + ch + out[i + 1:]
    try:
        tomllib.loads(out)
    except tomllib.TOMLDecodeError:
        return out
    return out + "\n[rod\n"


# -- helpers -------------------------------------------------------------------------
def squash(s: str) -> str:
    """Without any whitespace (the CLI folds a message onto one line)."""
    return "".join(s.split())


def assert_one_line_naming(code, out, err, expected, path: Path):
    """Exit code 2, no traceback, one line per problem (at most one per broken
    key), each naming one of the keys broken (or the file)."""
    assert code == 2, (code, out, err)
    assert "Traceback" not in out + err
    lines = err.splitlines()
    if expected is FILE:
        assert len(lines) == 1, err
        assert lines[0].startswith("taichirod: scene error: ")
        assert str(path) in lines[0], lines[0]
        return
    assert 1 <= len(lines) <= len(expected), (err, expected)
    for msg in lines:
        assert any(squash(msg).startswith(squash(f"taichirod: scene error: {k}:")) for k in expected), (msg, expected)


def write(path: Path, doc) -> None:
    if isinstance(doc, bytes):
        path.write_bytes(doc)
    else:
        path.write_text(doc, encoding="utf-8")


def call(capsys, argv):
    capsys.readouterr()
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


FUZZ = dict(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                                 HealthCheck.filter_too_much], database=None)


# -- property tests --------------------------------------------------------------------
@settings(max_examples=CHECK_EXAMPLES, **FUZZ)
@given(case=bad_scene())
def test_check_refuses_bad_scenes(case, tmp_path_factory, capsys):
    doc, expected = case
    path = tmp_path_factory.getbasetemp() / "fuzz_check.toml"
    write(path, doc)
    code, out, err = call(capsys, ["check", str(path)])
    assert out == ""
    assert_one_line_naming(code, out, err, expected, path)


@settings(max_examples=RUN_EXAMPLES, **FUZZ)
@given(case=bad_scene())
def test_run_refuses_bad_scenes(case, tmp_path_factory, capsys):
    doc, expected = case
    base = tmp_path_factory.getbasetemp()
    path = base / "fuzz_run.toml"
    out_dir = base / "fuzz_run_out"
    write(path, doc)
    code, out, err = call(capsys, ["run", str(path), "--out", str(out_dir), "--quiet"])
    assert_one_line_naming(code, out, err, expected, path)
    assert not out_dir.exists()          # nothing written for a refused scene


override_keys = st.text(alphabet=st.characters(whitelist_categories=("Ll", "Lu", "Nd"), whitelist_characters="_"),
                        min_size=1, max_size=8)


@st.composite
def bad_override(draw):
    kind = draw(st.sampled_from(["unknown", "deep", "type", "range", "noeq"]))
    if kind == "noeq":
        return [draw(override_keys)], "--set"
    if kind == "unknown":
        sec = draw(st.sampled_from(SECTIONS))
        k = draw(override_keys.filter(lambda s: s not in SCHEMA[sec]))
        return [f"{sec}.{k}={draw(st.integers())}"], f"{sec}.{k}"
    if kind == "deep":
        parts = draw(st.lists(override_keys, min_size=3, max_size=4))
        return [".".join(parts) + "=1"], ".".join(parts)
    if kind == "type":
        sec, k, spec = draw(st.sampled_from([t for t in TYPE_KEYS if t[0]]))
        v = draw(st.sampled_from(['"text"', "[1, 2]", "{a = 1}", "true" if spec.kind != "bool" else "3",
                                  "word" if spec.kind != "str" else "7"]))
        return [f"{sec}.{k}={v}"], f"{sec}.{k}"
    sec, k, spec, _ = draw(st.sampled_from([r for r in RANGE_KEYS if r[0] and r[2].kind != "str"]))
    v = draw(st.sampled_from(_bad_numbers(spec) or [math.nan]))
    text = "nan" if isinstance(v, float) and math.isnan(v) else repr(v)
    return [f"{sec}.{k}={text}"], f"{sec}.{k}"


@settings(max_examples=400, **FUZZ)
@given(case=bad_override())
def test_bad_overrides_name_the_key(case, tmp_path_factory, capsys):
    sets, key = case
    path = tmp_path_factory.getbasetemp() / "fuzz_override.toml"
    write(path, toml_doc(BASE_CLOSED))
    argv = ["check", str(path)]
    for s in sets:
        argv += ["--set", s]
    code, out, err = call(capsys, argv)
    assert code == 2 and out == "" and "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert key in lines[0], (key, lines[0])


EXTREMES = [5e-324, 1e-310, 1e-200, 1e-100, 1e100, 1e200, 1e300, 1.7e308, 2**63 - 1, 10**30, True, False]


@st.composite
def free_scene(draw):
    """Any keys of the schema with values of any type (valid or not)."""
    base = draw(st.sampled_from([BASE_CLOSED, BASE_OPEN]))
    raw = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    for sec, k, spec in draw(st.lists(st.sampled_from(KEYS), max_size=5)):
        v = draw(st.one_of(values, st.floats(), st.integers(-10**20, 10**20), st.sampled_from(EXTREMES),
                           st.sampled_from(list(spec.choices) or ["auto"])))
        apply(raw, ("set", sec, k, v))
    return toml_doc(raw)


@settings(max_examples=FREE_EXAMPLES, **FUZZ)
@given(doc=free_scene())
def test_check_never_crashes(doc, tmp_path_factory, capsys):
    """Whatever the values: exit 0 with the resolved scene, or 2 with one line."""
    path = tmp_path_factory.getbasetemp() / "fuzz_free.toml"
    write(path, doc)
    code, out, err = call(capsys, ["check", str(path)])
    assert "Traceback" not in out + err
    assert code in (0, 2), (code, err)
    if code == 0:
        assert out.splitlines()[-1].startswith("# resolved:")
        tomllib.loads(out)                       # the printed scene is TOML ...
        path.write_text(out, encoding="utf-8")   # ... that `check` accepts again
        code2, _, err2 = call(capsys, ["check", str(path)])
        assert code2 == 0, err2
    else:
        assert err.splitlines() and all(line.startswith("taichirod: ") for line in err.splitlines())


# -- a handful through a real process -------------------------------------------------------
SUBPROCESS_CASES = [
    ("syntax", b'[rod\nnodes = 16\n', FILE),
    ("unknown", toml_doc({**BASE_CLOSED, "rod": {**BASE_CLOSED["rod"], "nodez": 16}}).encode(), {"rod.nodez"}),
    ("type", toml_doc({**BASE_CLOSED, "run": {**BASE_CLOSED["run"], "t_end": "long"}}).encode(), {"run.t_end"}),
    ("range", toml_doc({**BASE_CLOSED, "rod": {**BASE_CLOSED["rod"], "nodes": 2}}).encode(), {"rod.nodes"}),
    ("bytes", b"name = \"x\xff\"\n", FILE),
]


# every case through `check`; two through `run` (the in-process fuzz covers the rest)
SUBPROCESS_RUNS = [("check", *c) for c in SUBPROCESS_CASES] + [("run", *c) for c in SUBPROCESS_CASES
                                                             if c[0] in ("syntax", "range")]


@pytest.mark.parametrize("cmd,label,doc,expected", SUBPROCESS_RUNS, ids=[f"{c[0]}-{c[1]}" for c in SUBPROCESS_RUNS])
def test_subprocess_refuses_bad_scene(cmd, label, doc, expected, tmp_path):
    path = tmp_path / "scene.toml"
    write(path, doc)
    argv = [sys.executable, "-m", "taichirod", cmd, str(path)]
    if cmd == "run":
        argv += ["--out", str(tmp_path / "out"), "--quiet"]
    p = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert_one_line_naming(p.returncode, p.stdout, p.stderr, expected, path)
    assert not (tmp_path / "out").exists()


def test_subprocess_missing_file_and_bad_args(tmp_path):
    p = subprocess.run([sys.executable, "-m", "taichirod", "check", str(tmp_path / "nope.toml")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and len(p.stderr.splitlines()) == 1 and "nope.toml" in p.stderr
    p = subprocess.run([sys.executable, "-m", "taichirod", "run", "--checkpoint-every", "-3"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and len(p.stderr.splitlines()) == 1 and "--checkpoint-every" in p.stderr
    assert "Traceback" not in p.stderr


@pytest.mark.parametrize("argv,needle", [
    (["frobnicate"], "frobnicate"),
    ([], "command"),
    (["run"], "scene file"),
    (["run", "s.toml", "--checkpoint-every", "x"], "--checkpoint-every"),
    (["run", "s.toml", "--arch", "tpu"], "--arch"),
    (["run", "--resume", "OUT", "s.toml"], "--resume"),
    (["run", "--resume", "OUT", "--force"], "--resume"),
    (["run", "--resume", "OUT", "--set", "rod.nodes=8"], "--resume"),
])
def test_argument_errors_are_one_line(argv, needle, capsys):
    code, out, err = call(capsys, argv)
    assert code == 2 and "Traceback" not in err
    assert len(err.splitlines()) == 1 and needle in err, err


def test_help_exits_zero(capsys):
    code, out, err = call(capsys, ["run", "--help"])
    assert code == 0 and "--resume" in out and "--checkpoint-every" in out


def test_version_prints_the_package_version_and_exits_zero(capsys):
    import taichirod

    pyproject = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
    assert taichirod.__version__ == pyproject["project"]["version"]
    code, out, err = call(capsys, ["--version"])
    assert code == 0 and err == ""
    assert out.strip() == f"taichirod {taichirod.__version__}"
    p = subprocess.run([sys.executable, "-m", "taichirod", "--version"], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0 and p.stdout.strip() == f"taichirod {taichirod.__version__}", p.stderr


# -- no overwriting -------------------------------------------------------------------------
SMALL = """name = "small"
[rod]
topology = "closed"
nodes = 16
[twist]
total = 1.0
[run]
t_end = 0.4
output_interval = 0.1
"""


def folder_hashes(folder: Path) -> dict:
    return {str(p.relative_to(folder)): (hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir")
            for p in sorted(folder.rglob("*"))}


def test_existing_output_is_not_overwritten_without_force(tmp_path, capsys):
    scene = tmp_path / "small.toml"
    scene.write_text(SMALL)
    out = tmp_path / "out"
    assert call(capsys, ["run", str(scene), "--out", str(out), "--quiet"])[0] == 0
    (out / "notes.txt").write_text("mine")
    (out / ".hidden").write_text("also mine")
    before = folder_hashes(out)
    stat_before = {p: (out / p).stat().st_mtime_ns for p in before}
    for argv in (["run", str(scene), "--out", str(out), "--quiet"],
                 ["run", str(scene), "--out", str(out), "--quiet", "--set", "rod.nodes=20"]):
        code, _, err = call(capsys, argv)
        assert code == 2 and len(err.splitlines()) == 1 and "--force" in err, err
        assert folder_hashes(out) == before
        assert {p: (out / p).stat().st_mtime_ns for p in before} == stat_before
    # --force overwrites: a fresh folder (our extra files are gone)
    code, _, err = call(capsys, ["run", str(scene), "--out", str(out), "--quiet", "--force", "--set", "rod.nodes=20"])
    assert code == 0, err
    assert not (out / "notes.txt").exists() and not (out / ".hidden").exists()
    assert "nodes = 20" in (out / "scene.toml").read_text()


def test_force_refuses_a_folder_that_is_not_an_output(tmp_path, capsys):
    scene = tmp_path / "small.toml"
    scene.write_text(SMALL)
    out = tmp_path / "precious"
    out.mkdir()
    (out / "thesis.tex").write_text("do not delete")
    before = folder_hashes(out)
    code, _, err = call(capsys, ["run", str(scene), "--out", str(out), "--quiet", "--force"])
    assert code == 2 and len(err.splitlines()) == 1 and "refusing" in err
    assert folder_hashes(out) == before


def test_empty_existing_folder_is_used(tmp_path, capsys):
    scene = tmp_path / "small.toml"
    scene.write_text(SMALL)
    out = tmp_path / "empty"
    out.mkdir()
    assert call(capsys, ["run", str(scene), "--out", str(out), "--quiet"])[0] == 0
    assert (out / "small.pvd").is_file() and (out / "checkpoint.npz").is_file()


def test_resume_errors_are_one_line(tmp_path, capsys):
    scene = tmp_path / "small.toml"
    scene.write_text(SMALL)
    out = tmp_path / "out"
    code, _, err = call(capsys, ["run", "--resume", str(out)])
    assert code == 2 and len(err.splitlines()) == 1 and "--resume" in err
    assert call(capsys, ["run", str(scene), "--out", str(out), "--quiet"])[0] == 0
    # an edited scene.toml is not a continuation
    text = (out / "scene.toml").read_text()
    (out / "scene.toml").write_text(text.replace("gamma = 1.0", "gamma = 2.0"))
    before = folder_hashes(out)
    code, _, err = call(capsys, ["run", "--resume", str(out), "--quiet"])
    assert code == 2 and len(err.splitlines()) == 1 and "material.gamma" in err, err
    assert folder_hashes(out) == before
    (out / "scene.toml").write_text(text)
    # a corrupt checkpoint
    (out / "checkpoint.npz").write_bytes(b"garbage")
    code, _, err = call(capsys, ["run", "--resume", str(out), "--quiet"])
    assert code == 2 and len(err.splitlines()) == 1 and "checkpoint" in err, err


def test_check_prints_a_scene_that_reloads(tmp_path, capsys):
    scene = tmp_path / "small.toml"
    scene.write_text(SMALL)
    code, out, _ = call(capsys, ["check", str(scene)])
    assert code == 0
    again = tmp_path / "again.toml"
    again.write_text(out)
    code, out2, err = call(capsys, ["check", str(again)])
    assert code == 0, err
    assert out2 == out


def test_every_scene_error_is_reported(tmp_path, capsys):
    # Two broken keys: both are named, one line each, exit code 2, no traceback.
    path = tmp_path / "two.toml"
    path.write_text("[rod]\nnodes = -5\n[material]\ngamma = -1.0\n")
    code, out, err = call(capsys, ["check", str(path)])
    assert code == 2 and out == "" and "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 2, err
    assert lines[0].startswith("taichirod: scene error: rod.nodes:")
    assert lines[1].startswith("taichirod: scene error: material.gamma:")


def test_integer_keys_take_integers_only(tmp_path, capsys):
    # nodes = 64.0 is refused like 64.5: an integer key takes a TOML integer.
    for text in ("64.0", "64.5"):
        path = tmp_path / "f.toml"
        path.write_text(f"[rod]\nnodes = {text}\n")
        code, _, err = call(capsys, ["check", str(path)])
        assert code == 2 and err.strip() == f"taichirod: scene error: rod.nodes: expected an integer, got {text}"


def test_progress_bar_says_compiling_until_the_first_chunk(tmp_path, capsys):
    # The first kernel launch compiles (or loads) the kernels: the bar says so
    # instead of an ETA from that launch, then shows the time and the step, and
    # ends at the end time.
    path = tmp_path / "ring.toml"
    path.write_text('[rod]\nnodes = 16\n[twist]\ntotal = 1.0\n[run]\nt_end = 2.0\noutput_interval = 0.5\n')
    code, _, err = call(capsys, ["run", str(path), "--out", str(tmp_path / "out")])
    assert code == 0, err
    assert "compiling kernels" in err
    assert "dt=" in err and "t=2/2" in err


# -- extreme values in every bundled scene ------------------------------------------------------
# Every numeric key of every bundled scene (those the file sets and every numeric key of the schema,
# [physical] quantities included) set to extreme floats, huge integers, booleans and strings, through
# `load_scene` (all of them) and `taichirod check --set` (a deterministic share): a valid scene or a
# UserError whose every line names a scene key, never another exception. benchmarks/fuzz_scenes.py
# runs tens of thousands of random combinations of such mutations.
SCENES = sorted((Path(__file__).resolve().parents[1] / "scenes").glob("*.toml"))
EXTREME_VALUES = [1e308, -1e308, math.inf, -math.inf, math.nan, 0, -0.0, 1e-308, 5e-324, 10**30, -2**63,
                  10**400, True, False, "text", "1e308 nm", "1e-308 nm", "1e999999999 nm"]
NUMERIC_KINDS = ("int", "float", "float_or_auto", "quantity")
KNOWN_KEYS = {dotted(s, k) for s in SCHEMA for k in SCHEMA[s]} | set(SCHEMA)


def numeric_keys(path: Path) -> list[str]:
    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    keys = {dotted(s, k) for s, t in raw.items() if isinstance(t, dict) for k, v in t.items()
            if isinstance(v, (int, float, str)) and not isinstance(v, bool)}
    keys |= {dotted(s, k) for s in SCHEMA if s for k, sp in SCHEMA[s].items() if sp.kind in NUMERIC_KINDS}
    return sorted(keys)


def assert_names_keys(exc: Exception) -> None:
    from taichirod.errors import UserError

    assert isinstance(exc, UserError), repr(exc)
    for line in str(exc).splitlines():
        assert line.split(":")[0] in KNOWN_KEYS, line


def test_extreme_values_in_every_bundled_scene_give_a_scene_or_a_user_error():
    from taichirod.errors import UserError
    from taichirod.scene import load_scene

    assert len(SCENES) >= 10 and any("[physical]" in p.read_text() for p in SCENES)
    tried = refused = 0
    for path in SCENES:
        for key in numeric_keys(path):
            for v in EXTREME_VALUES:
                tried += 1
                try:
                    load_scene(path, {key: v})
                except UserError as exc:
                    refused += 1
                    assert_names_keys(exc)
                except Exception as exc:  # noqa: BLE001 - the failure reported below
                    pytest.fail(f"{path.name}: {key} = {v!r}: {type(exc).__name__}: {exc}")
    assert tried > 10_000 and refused > tried // 2, (tried, refused)


@pytest.mark.parametrize("name,key,value", [
    ("clover", "contact.exclusion", 1e308), ("plectoneme", "contact.exclusion", 1e308),
    ("bsubtilis", "contact.exclusion", 1e308), ("dna_minicircle", "rod.length", math.inf),
    ("dna_minicircle", "rod.length", -math.inf), ("dna_minicircle", "rod.length", 1e308),
    ("dna_minicircle", "rod.length", False), ("dna_minicircle", "rod.length", 1e-308),
    ("dna_minicircle", "physical.contour_length", "1e308 nm"), ("clover", "rod.length", 5e-324),
    ("dna_minicircle", "physical.twist_persistence", "1e-308 nm"), ("clover", "material.gamma", 10**400),
])
def test_reported_extreme_values_name_their_key(name, key, value):
    from taichirod.errors import UserError
    from taichirod.scene import load_scene

    path = next(p for p in SCENES if p.stem == name)
    with pytest.raises(UserError) as info:
        load_scene(path, {key: value})
    assert str(info.value).startswith(f"{key}: expected"), str(info.value)


def _set_text(v) -> str:
    if isinstance(v, str):
        return toml_str(v)
    return toml_value(v) if not isinstance(v, int) or isinstance(v, bool) or abs(v) < 2**63 else str(v)


def test_check_with_extreme_values_never_crashes(capsys):
    values = [v for v in EXTREME_VALUES if not (isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 2**63)]
    i = 0
    for path in SCENES:
        physical = "[physical]" in path.read_text(encoding="utf-8")
        for key in numeric_keys(path):
            # every value for a [physical] scene's own keys, a rotating one for the rest
            chosen = values if physical and key.split(".")[0] in ("rod", "physical", "contact") else \
                [values[i % len(values)]]
            i += 1
            for v in chosen:
                code, out, err = call(capsys, ["check", str(path), "--set", f"{key}={_set_text(v)}"])
                assert "Traceback" not in err and code in (0, 2), (path.name, key, v, code, err)
                if code == 2:
                    for line in err.splitlines():
                        assert line.startswith("taichirod: scene error: "), line
                        assert line[len("taichirod: scene error: "):].split(":")[0] in KNOWN_KEYS, (key, v, line)
