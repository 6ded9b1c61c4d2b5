"""The sweep plan as pure Python (no Dask, no kernels): `--vary` values expanded, combined (the
Cartesian product or zip), cases named, and finished cases recognised from their records."""

from __future__ import annotations

import json

import numpy as np
import pytest

from taichirod.checkpoint import Checkpoint, checkpoint_path, save_checkpoint
from taichirod.errors import SceneError, UserError
from taichirod.sweep import (DONE, STATE_DIR, case_name, case_state, combinations, parse_values, parse_vary,
                             plan_sweep, read_record, vary_map)

RING = """name = "ring"
[rod]
nodes = 16
[twist]
total = 1.5
[run]
t_end = 1.0
output_interval = 0.5
"""


@pytest.fixture
def scene(tmp_path):
    path = tmp_path / "ring.toml"
    path.write_text(RING)
    return path


def test_range_is_inclusive_with_exact_ends_and_clean_points():
    assert parse_values("twist.total", "1.6:2.0:5") == [1.6, 1.7, 1.8, 1.9, 2.0]
    vals = parse_values("twist.total", "0.1:0.3:3")
    assert vals == [0.1, 0.2, 0.3] and vals[0] == 0.1 and vals[-1] == 0.3       # 0.30000000000000004 cleaned
    assert parse_values("twist.total", "2:2:1") == [2.0]
    assert parse_values("rod.nodes", "16:32:3") == [16, 24, 32]                 # an int key gets ints


def test_lists_and_integer_ranges_take_the_keys_type():
    assert parse_values("twist.total", "1,1.5, 2") == [1.0, 1.5, 2.0]           # float key: 1 -> 1.0
    assert parse_values("rod.nodes", "16,32") == [16, 32]
    assert parse_values("thermal.seed", "0..3") == [0, 1, 2, 3]
    assert parse_values("twist.total", "0..2") == [0.0, 1.0, 2.0]
    assert parse_values("rod.topology", "closed,open") == ["closed", "open"]    # bare words are strings
    assert parse_vary("twist.total=1.5,1.6") == ("twist.total", [1.5, 1.6])


@pytest.mark.parametrize("key, text, words", [
    ("twist.total", "2:1.5", "A:B:N"),
    ("twist.total", "1:2:0", "count N"),
    ("twist.total", "1:2:1", "N = 1 needs A = B"),
    ("rod.nodes", "16:17:3", "takes integers"),
    ("rod.topology", "1:2:3", "numeric key"),
    ("twist.total", "1,,2", "empty item"),
    ("thermal.seed", "5..2", "A <= B"),
    ("twist.totl", "1,2", "did you mean 'twist.total'"),
])
def test_bad_values_are_one_line_user_errors(key, text, words):
    with pytest.raises(UserError) as exc:
        parse_values(key, text)
    assert words in str(exc.value) and "\n" not in str(exc.value)


def test_the_cartesian_product_varies_the_last_key_fastest():
    vmap = vary_map({"twist.total": [1.5, 2.0], "rod.nodes": "16,24,32"})
    assert list(vmap) == ["twist.total", "rod.nodes"]
    assert combinations(vmap) == [(1.5, 16), (1.5, 24), (1.5, 32), (2.0, 16), (2.0, 24), (2.0, 32)]


def test_zip_pairs_the_lists_and_needs_equal_lengths():
    vmap = vary_map({"twist.total": [1.5, 2.0], "thermal.seed": [0, 1]}, zip=True)
    assert combinations(vmap, zip=True) == [(1.5, 0), (2.0, 1)]
    with pytest.raises(UserError, match="same number of values"):
        combinations(vary_map({"twist.total": [1.5, 2.0], "thermal.seed": [0]}, zip=True), zip=True)
    with pytest.raises(UserError, match="appears twice"):
        combinations(vary_map({"twist.total": [1.5, 1.5], "thermal.seed": [0, 0]}, zip=True), zip=True)


def test_a_repeated_value_or_a_key_both_varied_and_set_is_refused():
    with pytest.raises(UserError, match="appears twice"):
        vary_map({"twist.total": [1.5, 1.5]})
    with pytest.raises(UserError, match="also varied"):
        vary_map({"twist.total": [1.5]}, sets={"twist.total": 2.0})
    with pytest.raises(UserError, match="cannot be varied"):
        vary_map({"name": ["a"]})


def test_case_names_are_indexed_safe_and_bounded():
    assert case_name(3, 2, {"twist.total": 1.5, "rod.topology": "open"}) == "03_twist.total=1.5_rod.topology=open"
    assert case_name(0, 3, {}) == "000"
    assert case_name(1, 2, {"model.dynamics": "a/b c"}) == "01_model.dynamics=a-b-c"
    long = case_name(1, 2, {"twist.total": 1.0, "rod.shape": "x" * 400})
    assert len(long) <= 160 and long.startswith("01_")


def test_plan_expands_names_and_resolves_every_case(scene, tmp_path):
    plan = plan_sweep(scene, {"twist.total": "1.6:2.0:5"}, out=tmp_path / "sw")
    assert [c.name for c in plan.cases] == [f"0{i}_twist.total={v}" for i, v in
                                            enumerate(["1.6", "1.7", "1.8", "1.9", "2.0"])]
    assert [c.values for c in plan.cases] == [{"twist.total": v} for v in (1.6, 1.7, 1.8, 1.9, 2.0)]
    assert all(f"total = {c.values['twist.total']!r}" in c.scene_toml for c in plan.cases)
    assert len({c.sha for c in plan.cases}) == 5
    assert plan.cases[0].run_command("ring.toml", "sw") == \
        "taichirod run ring.toml --set twist.total=1.6 --out sw/00_twist.total=1.6"
    assert plan_sweep(scene, {"twist.total": [1.5]}).out.as_posix() == "outputs/ring_sweep"


def test_plan_reports_every_bad_case_at_once(scene, tmp_path):
    with pytest.raises(SceneError) as exc:
        plan_sweep(scene, {"rod.nodes": [2, 3, 16]}, out=tmp_path / "sw")
    lines = str(exc.value).splitlines()
    assert len(lines) == 2 and all("rod.nodes" in line and "sweep case" in line for line in lines)


def _finish(out, case, status=DONE, complete=True):
    """A case folder as a finished case leaves it: its record and its checkpoint (state faked)."""
    folder = out / case["name"]
    folder.mkdir(parents=True)
    (folder / "diagnostics.csv").write_text("t\n0\n")
    save_checkpoint(checkpoint_path(folder), Checkpoint(
        state={"t": np.float64(1.0)}, frame=2, writer={"entries": []}, e_ref=0.0,
        scene_toml=case["scene_toml"], reason="final", complete=complete))
    (out / STATE_DIR).mkdir(exist_ok=True)
    (out / STATE_DIR / f"{case['name']}.json").write_text(json.dumps({"name": case["name"], "sha": case["sha"],
                                                                        "status": status}))


def test_finished_cases_are_recognised_from_their_records(scene, tmp_path):
    plan = plan_sweep(scene, {"twist.total": [1.5, 1.6, 1.7]}, out=tmp_path / "sw")
    a, b, c = (case.task() for case in plan.cases)
    _finish(plan.out, a)                                  # done: skipped when the sweep runs again
    _finish(plan.out, b, complete=False)                  # interrupted: resumed from its checkpoint
    assert case_state(plan.out, a)[0] == DONE and case_state(plan.out, a)[1]["status"] == DONE
    assert case_state(plan.out, b) == ("partial", None)
    assert case_state(plan.out, c) == ("fresh", None)
    # a record of another scene (its sha differs) is not this case's
    other = plan_sweep(scene, {"twist.total": [1.5]}, sets={"rod.nodes": 20}, out=tmp_path / "sw").cases[0].task()
    assert other["name"] == a["name"] and read_record(plan.out, other) is None
