"""`taichirod sweep` on Dask: real clusters, real processes, exact results.

* A real `dask scheduler` and two `dask worker` subprocesses on localhost run
  a 6-case sweep sent with `--scheduler`; every case folder is byte for byte
  what `taichirod run SCENE --set ... --out` writes (diagnostics.csv, frames,
  PVD, scene.toml; the checkpoint's state arrays equal).
* The embedded LocalCluster (Python API, `batch=3`: three rods per Ensemble)
  writes the same folders; running the sweep again recomputes nothing.
* SIGKILL of a worker mid-case: the sweep finishes, the killed case resumes
  from its checkpoint on the other worker, every case exact.
* SIGKILL of the driver (with its embedded cluster) and a rerun: finished
  cases are not touched (mtimes), interrupted ones resume, the table equals
  an uninterrupted sweep's.
* Rerunning a finished sweep against a running cluster (scheduler + one
  worker) runs nothing and exits 0 at once.
* Bad input exits 2 with one line per problem, no traceback, nothing written.
* slow: the Zajac threshold Tw_c(Γ) = √3/Γ for five Γ from one sweep.
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import taichirod as tr
from taichirod import layout as L
from taichirod.checkpoint import load_checkpoint
from taichirod.cli import main
from taichirod.output import read_diagnostics
from taichirod.sweep import (RUN_COLUMNS, STATE_DIR, _diag_summary, _set_arg, parse_values, plan_sweep,
                             read_sweep_toml, read_table)

distributed = pytest.importorskip("distributed")

RING = """name = "ring"
[rod]
topology = "closed"
nodes = {nodes}
perturbation = 0.01
[twist]
total = 1.5
[run]
t_end = {t_end}
output_interval = {interval}
checkpoint_every = {ck}
"""

SMALL_VARY = ["twist.total=1.5:1.7:3", "material.gamma=0.5,1"]     # 3 × 2 = 6 cases


def write_ring(folder: Path, nodes=20, t_end=2.0, interval=0.25, ck=10, name="ring.toml") -> Path:
    p = folder / name
    p.write_text(RING.format(nodes=nodes, t_end=t_end, interval=interval, ck=ck))
    return p


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def kill_group(proc: subprocess.Popen, sig=signal.SIGKILL) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, sig)


def stop(procs) -> None:
    for p in procs:
        kill_group(p, signal.SIGTERM)
    deadline = time.time() + 10
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.time()))
        except subprocess.TimeoutExpired:
            kill_group(p, signal.SIGKILL)
            p.wait(timeout=10)


@contextlib.contextmanager
def dask_cluster(folder: Path, n_workers=2):
    """`dask scheduler` + n `dask worker` subprocesses (each in its own process
    group, killed at the end); yields (address, worker processes)."""
    port = free_port()
    addr = f"tcp://127.0.0.1:{port}"
    logs = folder / "dask-logs"
    logs.mkdir(exist_ok=True)
    procs = []
    try:
        procs.append(subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port",
                                       str(port), "--no-dashboard"], cwd=folder, start_new_session=True,
                                      stdout=subprocess.DEVNULL, stderr=open(logs / "scheduler.log", "w")))
        workers = []
        for i in range(n_workers):
            w = subprocess.Popen([sys.executable, "-m", "dask", "worker", addr, "--nthreads", "1", "--nworkers", "1",
                                  "--no-dashboard", "--death-timeout", "60"], cwd=folder, start_new_session=True,
                                 stdout=subprocess.DEVNULL, stderr=open(logs / f"worker{i}.log", "w"))
            procs.append(w)
            workers.append(w)
        client = None
        deadline = time.time() + 60
        while client is None:
            try:
                client = distributed.Client(addr, timeout="5s")
            except OSError:
                if time.time() > deadline:
                    raise
                time.sleep(0.3)
        try:
            client.wait_for_workers(n_workers, timeout=60)
        finally:
            client.close()
        yield addr, workers
    finally:
        stop(procs)


def sweep_cli(args, cwd, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "taichirod", "sweep", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=kw.pop("timeout", 300), **kw)


def spawn_sweep(args, cwd, log: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "taichirod", "sweep", *args], cwd=cwd, start_new_session=True,
                            stdout=open(log, "w"), stderr=subprocess.STDOUT, text=True)


def reference_runs(scene: Path, out: Path, rows_or_plan) -> dict:
    """`taichirod run SCENE --set k=v ... --out REF/<case>` for every case (in this process)."""
    plan = rows_or_plan
    refs = {}
    for c in plan.cases:
        argv = ["run", str(scene), "--out", str(out / c.name), "--quiet"]
        for k, v in c.values.items():
            argv += ["--set", f"{k}={_set_arg(v)}"]
        assert main(argv) == 0
        refs[c.name] = out / c.name
    return refs


def folder_files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def assert_case_equals_run(case: Path, ref: Path) -> None:
    """Byte-identical folder (the checkpoint, whose zip carries timestamps, by content)."""
    a, b = folder_files(case), folder_files(ref)
    assert sorted(a) == sorted(b), (case, sorted(set(a) ^ set(b)))
    assert a["diagnostics.csv"] == b["diagnostics.csv"], case
    for f in a:
        if f != "checkpoint.npz":
            assert a[f] == b[f], (case, f)
    ca, cb = load_checkpoint(case / "checkpoint.npz"), load_checkpoint(ref / "checkpoint.npz")
    assert sorted(ca.state) == sorted(cb.state)
    for k in ca.state:
        x, y = np.array(ca.state[k]), np.array(cb.state[k])
        if k == "par":     # the banded factors' "valid" flags: a resumed run (any `run --resume`) refactors
            for slot in ("P_FAC_TAU", "P_FAC_H"):
                if hasattr(L, slot):
                    x[..., getattr(L, slot)] = y[..., getattr(L, slot)] = 0.0
        assert np.array_equal(x, y), (case, k)
    assert (ca.frame, ca.writer, ca.e_ref, ca.scene_toml, ca.reason, ca.complete) == \
           (cb.frame, cb.writer, cb.e_ref, cb.scene_toml, cb.reason, cb.complete)


def table_without_run_columns(rows: list[dict]) -> list[dict]:
    """The rows without the columns that say how a case ran (wall time, worker, ...); NaN made
    comparable (None)."""
    def norm(v):
        return None if isinstance(v, float) and math.isnan(v) else v

    return [{k: norm(v) for k, v in r.items() if k not in RUN_COLUMNS} for r in rows]


def expected_table(plan, refs: dict) -> list[dict]:
    """The rows an uninterrupted sweep writes, built from the plain runs' folders."""
    rows = []
    for c in plan.cases:
        summary, frames = _diag_summary(refs[c.name])
        rows.append({"index": c.index, "case": c.name, **c.values, "status": "done", "exit_code": 0, "reason": "",
                     "frames": frames, **summary})
    return rows


def assert_table(out: Path, plan, refs: dict) -> None:
    got = table_without_run_columns(read_table(out))
    want = expected_table(plan, refs)
    assert len(got) == len(want)
    for g, w in zip(got, want):
        for k, v in w.items():
            gv = g[k]
            if k == "reason":
                assert gv in ("", None), g
            elif isinstance(v, float) and math.isnan(v):
                assert gv is None, (k, gv)                   # NaN (made None by table_without_run_columns)
            else:
                assert gv == v, (g["case"], k, gv, v)


# ----------------------------------------------------------------------------- values and bad input
def test_values_syntax():
    assert parse_values("twist.total", "1.5,1.6,1.7") == [1.5, 1.6, 1.7]
    r = parse_values("twist.total", "1.5:2.0:11")                 # inclusive, 11 values
    assert len(r) == 11 and r[0] == 1.5 and r[-1] == 2.0 and r[1] == 1.55 and r[7] == 1.85
    assert np.allclose(r, np.linspace(1.5, 2.0, 11), rtol=0, atol=1e-12)
    assert parse_values("rod.seed", "0..99") == list(range(100))
    assert parse_values("rod.nodes", "16:32:3") == [16, 24, 32]
    assert parse_values("material.gamma", "1,2") == [1.0, 2.0]        # float keys get floats
    assert parse_values("run.integrator", "rk4,implicit") == ["rk4", "implicit"]
    assert parse_values("contact.enabled", "true,false") == [True, False]
    plan = plan_sweep(tr.scene_from_dict({"name": "x", "rod": {"nodes": 16}}),
                      {"twist.total": "1:2:2", "material.gamma": [0.5, 1.0, 2.0]}, out="unused")
    assert [c.values for c in plan.cases][:4] == [{"twist.total": 1.0, "material.gamma": 0.5},
                                                  {"twist.total": 1.0, "material.gamma": 1.0},
                                                  {"twist.total": 1.0, "material.gamma": 2.0},
                                                  {"twist.total": 2.0, "material.gamma": 0.5}]
    assert plan.cases[0].name == "00_twist.total=1.0_material.gamma=0.5"
    zipped = plan_sweep(tr.scene_from_dict({"name": "x", "rod": {"nodes": 16}}),
                        {"twist.total": [1.0, 2.0], "rod.seed": "3..4"}, zip=True, out="unused")
    assert [c.values for c in zipped.cases] == [{"twist.total": 1.0, "rod.seed": 3},
                                                {"twist.total": 2.0, "rod.seed": 4}]
    assert all(set(c.name) <= set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._=+-")
               for c in plan.cases + zipped.cases)


@pytest.mark.parametrize("args, expect", [
    (["--vary", "twist.total"], "expected KEY=VALUES"),
    (["--vary", "twist.totl=1,2"], "did you mean 'twist.total'"),
    (["--vary", "rod=1,2"], "unknown scene key"),
    (["--vary", "twist.total="], "expected values"),
    (["--vary", "twist.total=1:2"], "A:B:N"),
    (["--vary", "twist.total=1:2:x"], "integer count"),
    (["--vary", "twist.total=1:2:0"], "count N"),
    (["--vary", "rod.seed=5..2"], "A <= B"),
    (["--vary", "twist.total=1,,2"], "empty item"),
    (["--vary", "rod.nodes=16:33:4"], "integers"),
    (["--vary", "rod.nodes=16.5,20"], "rod.nodes: expected an integer"),
    (["--vary", "material.gamma=-1,1"], "material.gamma: expected > 0, got -1.0"),
    (["--vary", "run.integrator=rk4,euler"], "run.integrator: expected one of"),
    (["--vary", "twist.total=1,1"], "appears twice"),
    (["--vary", "twist.total=1,2", "--vary", "twist.total=3"], "given twice"),
    (["--vary", "twist.total=1,2", "--vary", "material.gamma=1,2,3", "--zip"], "--zip: expected the same number"),
    (["--vary", "twist.total=1,2", "--set", "twist.total=3"], "also varied"),
    (["--vary", "name=a,b"], "cannot be varied"),
    (["--vary", "twist.total=1,2", "--scheduler", "localhost:1"], "tcp://HOST:PORT"),
    (["--vary", "twist.total=1,2", "--workers", "0"], "--workers"),
    (["--vary", "twist.total=1,2", "--batch", "0"], "--batch"),
    (["--vary", "twist.total=1,2", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "exclude each other"),
])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, args, expect):
    scene = write_ring(tmp_path)
    out = tmp_path / "sw"
    capsys.readouterr()
    code = main(["sweep", str(scene), "--out", str(out), "--quiet", *args])
    o, err = capsys.readouterr()
    assert code == 2, (code, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("taichirod: "), err
    assert expect in lines[0], lines[0]
    assert "Traceback" not in err and o == ""
    assert not out.exists()                         # validated before any folder, task or kernel


def test_every_case_is_validated_before_anything_runs(tmp_path, capsys):
    # one bad value among many: one line per distinct problem, naming the case; nothing written
    scene = write_ring(tmp_path)
    out = tmp_path / "sw"
    code = main(["sweep", str(scene), "--out", str(out), "--quiet", "--vary", "material.gamma=1,-1,0,2",
                 "--vary", "twist.total=1,2"])
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 2 and all("material.gamma: expected > 0" in ln and "sweep case" in ln for ln in lines)
    assert not out.exists()
    # a missing scene file, and a scheduler nobody listens on (exit 2, one line; the folder holds only sweep.toml)
    assert main(["sweep", str(tmp_path / "nope.toml"), "--vary", "twist.total=1,2", "--out", str(out)]) == 2
    assert "scene file not found" in capsys.readouterr().err
    code = main(["sweep", str(scene), "--vary", "twist.total=1,2", "--out", str(out), "--quiet",
                 "--scheduler", f"tcp://127.0.0.1:{free_port()}"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "cannot connect" in err, err


def test_a_different_sweep_in_the_same_folder_is_refused(tmp_path, capsys):
    scene = write_ring(tmp_path)
    out = tmp_path / "sw"
    plan = plan_sweep(scene, {"twist.total": [1.0, 2.0]}, out=out)
    from taichirod.sweep import _prepare_folder

    _prepare_folder(plan, force=False)
    toml = read_sweep_toml(out)
    assert toml["sweep"]["keys"] == ["twist.total"] and toml["sweep"]["vary"]["twist.total"] == [1.0, 2.0]
    assert [c["name"] for c in toml["case"]] == [c.name for c in plan.cases]
    code = main(["sweep", str(scene), "--vary", "twist.total=1,3", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "holds a different sweep" in err and len(err.strip().splitlines()) == 1
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "keep.txt").write_text("x")
    code = main(["sweep", str(scene), "--vary", "twist.total=1,3", "--out", str(tmp_path / "other"), "--quiet"])
    assert code == 2 and "holds no sweep.toml" in capsys.readouterr().err
    assert (tmp_path / "other" / "keep.txt").read_text() == "x"


# ----------------------------------------------------------------------------- real clusters
@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The 6-case sweep's scene, plan and plain `taichirod run` references."""
    folder = tmp_path_factory.mktemp("small")
    scene = write_ring(folder)
    plan = plan_sweep(scene, [v.split("=", 1) for v in SMALL_VARY], out=folder / "unused")
    refs = reference_runs(scene, folder / "ref", plan)
    return scene, plan, refs


def test_real_cluster_sweep_equals_plain_runs_bitwise(tmp_path, small, capsys):
    scene, plan, refs = small
    out = tmp_path / "sw"
    with dask_cluster(tmp_path) as (addr, _):
        t0 = time.perf_counter()
        r = sweep_cli([str(scene), "--vary", SMALL_VARY[0], "--vary", SMALL_VARY[1], "--scheduler", addr,
                       "--out", str(out), "--quiet"], cwd=tmp_path)
        wall = time.perf_counter() - t0
    print(f"6 cases on a scheduler + 2 workers: {wall:.1f} s (driver wall, workers warm)")
    assert r.returncode == 0, r.stderr
    assert "6 done" in r.stdout and r.stderr == ""
    rows = read_table(out)
    assert [row["case"] for row in rows] == [c.name for c in plan.cases]
    assert {row["status"] for row in rows} == {"done"}
    assert len({row["worker"] for row in rows}) == 2            # both workers took cases
    for c in plan.cases:
        assert_case_equals_run(out / c.name, refs[c.name])
    assert_table(out, plan, refs)
    assert rows[3]["twist.total"] == 1.6 and rows[3]["material.gamma"] == 1.0
    # the map plot of a two-key sweep
    capsys.readouterr()
    assert main(["plot", str(out), "--column", "Wr", "--column", "energy_max"]) == 0
    printed = capsys.readouterr().out.split()
    assert printed == [str(out / "sweep_Wr.png"), str(out / "sweep_energy_max.png")]
    from PIL import Image

    with Image.open(out / "sweep_Wr.png") as im:
        a = np.asarray(im.convert("RGB"))
    assert a.shape[0] > 200 and len(np.unique(a.reshape(-1, 3), axis=0)) > 50
    # --column is refused on a run folder; plot on a run folder still draws the run
    assert main(["plot", str(out / plan.cases[0].name), "--column", "Wr"]) == 2
    # <column>_mean: the mean over the frames of the run's second half; --curves: one curve per value of
    # the second key
    d = read_diagnostics(out / plan.cases[3].name / "diagnostics.csv")
    late = d["t"] >= 0.5 * d["t"][-1]
    assert 0 < late.sum() < len(late)
    assert rows[3]["Wr_mean"] == pytest.approx(float(np.mean(d["Wr"][late])), rel=1e-12, abs=1e-15)
    capsys.readouterr()
    assert main(["plot", str(out), "--column", "Wr_mean", "--curves"]) == 0
    with Image.open(out / "sweep_Wr_mean.png") as im:
        a = np.asarray(im.convert("RGB"))
    assert len(np.unique(a.reshape(-1, 3), axis=0)) > 50
    assert main(["plot", str(out / plan.cases[0].name), "--curves"]) == 2


def test_embedded_cluster_batches_equal_plain_runs_and_rerun_recomputes_nothing(tmp_path, small):
    scene, plan, refs = small
    out = tmp_path / "sw"
    t0 = time.perf_counter()
    table = tr.sweep(scene, dict(v.split("=", 1) for v in SMALL_VARY), out=out, workers=2, batch=3, progress=False)
    print(f"6 cases, embedded LocalCluster of 2, batch 3: {time.perf_counter() - t0:.1f} s (cluster start included)")
    rows = table.to_dict("records") if hasattr(table, "to_dict") else table
    assert [r["status"] for r in rows] == ["done"] * 6
    assert [r["batch"] for r in rows] == [3] * 6                # two Ensembles of three rods
    for c in plan.cases:
        assert_case_equals_run(out / c.name, refs[c.name])
    assert_table(out, plan, refs)
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.name != "sweep.csv"}
    t0 = time.perf_counter()
    again = tr.sweep(scene, dict(v.split("=", 1) for v in SMALL_VARY), out=out, workers=2, batch=3, progress=False)
    assert time.perf_counter() - t0 < 5.0                       # no cluster started: nothing to run
    again = again.to_dict("records") if hasattr(again, "to_dict") else again
    assert table_without_run_columns(again) == table_without_run_columns(rows)
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps


def test_default_workers_leave_a_core_to_the_driver(monkeypatch, capsys):
    import importlib

    from taichirod.cli import build_parser

    S = importlib.import_module("taichirod.sweep")      # the module (taichirod.sweep is also the function)

    # measured on 2 cores: 1 worker beat 2 (32-38 s vs 50-89 s for 5 cases); one core is left to the driver
    assert S.default_workers(5, cpus=2) == 1
    assert S.default_workers(5, cpus=1) == 1
    assert S.default_workers(20, cpus=8) == 7
    assert S.default_workers(3, cpus=16) == 3             # at most one per task
    assert S.default_workers(0, cpus=4) == 1
    assert 1 <= S.available_cpus() <= (os.cpu_count() or 1)
    # the embedded cluster gets that many workers when --workers is not given
    made = {}

    class FakeCluster:
        def __init__(self, n_workers, **kw):
            made["n"] = n_workers

    class FakeClient:
        def __init__(self, cluster):
            self.cluster = cluster

    monkeypatch.setattr(distributed, "LocalCluster", FakeCluster)
    monkeypatch.setattr(distributed, "Client", FakeClient)
    monkeypatch.setattr(S, "available_cpus", lambda: 2)
    S._connect(None, None, 5)
    assert made["n"] == 1
    monkeypatch.setattr(S, "available_cpus", lambda: 6)
    S._connect(None, None, 5)
    assert made["n"] == 5
    S._connect(3, None, 5)
    assert made["n"] == 3
    # and the help says so
    with pytest.raises(SystemExit):
        build_parser().parse_args(["sweep", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert "default: the CPU cores less one" in help_text and "1 worker" in help_text


def test_rerun_of_a_finished_sweep_on_a_running_cluster_skips_every_case(tmp_path):
    # a real `dask scheduler` and one `dask worker` on 127.0.0.1: a 2-case sweep sent with
    # --scheduler finishes; the same command again finds every case finished and runs nothing
    # (it used to wait for a worker without a client and fail: "no Dask worker joined", exit 2)
    scene = write_ring(tmp_path, nodes=16, t_end=0.5, interval=0.25)
    out = tmp_path / "sw"
    with dask_cluster(tmp_path, n_workers=1) as (addr, _):
        args = [str(scene), "--vary", "twist.total=1.5,1.6", "--set", 'run.integrator="rk4"',   # fewer kernels
                "--scheduler", addr, "--out", str(out), "--quiet"]
        r = sweep_cli(args, cwd=tmp_path, timeout=120)
        assert r.returncode == 0, r.stderr
        assert "2 done" in r.stdout, r.stdout
        stamps = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.name != "sweep.csv"}
        t0 = time.perf_counter()
        again = sweep_cli(args, cwd=tmp_path, timeout=120)
        wall = time.perf_counter() - t0
    assert again.returncode == 0, again.stderr
    assert "2 done, 2 already finished" in again.stdout, again.stdout
    assert again.stderr == ""
    assert wall < 30.0, wall                                   # no wait for workers (it was 120 s)
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps  # nothing recomputed
    assert [row["status"] for row in read_table(out)] == ["done", "done"]


def _rows(path: Path) -> int:
    try:
        return max(0, len(path.read_text().splitlines()) - 1)
    except OSError:
        return 0


@pytest.mark.slow          # 33 s: the default suite keeps the driver-killed rerun; this one joins the slow set
def test_worker_killed_mid_sweep_loses_only_that_cases_progress(tmp_path):
    # four cases of ~1.6 s (160 frames, a checkpoint every 10); SIGKILL one
    # worker while both run a case past its second checkpoint
    scene = write_ring(tmp_path, nodes=24, t_end=8.0, interval=0.05, ck=10)
    vary = "twist.total=1.5,1.6,1.7,1.8"
    plan = plan_sweep(scene, [vary.split("=", 1)], out=tmp_path / "unused")
    out = tmp_path / "sw"
    with dask_cluster(tmp_path) as (addr, workers):
        driver = spawn_sweep([str(scene), "--vary", vary, "--scheduler", addr, "--out", str(out), "--quiet"],
                             tmp_path, tmp_path / "driver.log")
        try:
            deadline = time.time() + 120
            while True:
                running = [c for c in plan.cases if _rows(out / c.name / "diagnostics.csv") > 25
                           and not (out / STATE_DIR / f"{c.name}.json").exists()]
                if len(running) >= 2:
                    break
                assert driver.poll() is None and time.time() < deadline, (tmp_path / "driver.log").read_text()
                time.sleep(0.05)
            progress = {c.name: _rows(out / c.name / "diagnostics.csv") for c in running}
            kill_group(workers[0])
            workers[0].wait(timeout=10)
            driver.wait(timeout=180)
        finally:
            kill_group(driver)
    log = (tmp_path / "driver.log").read_text()
    assert driver.returncode == 0, log
    rows = read_table(out)
    assert [r["status"] for r in rows] == ["done"] * 4, log
    resumed = [r for r in rows if r["resumed_from"] is not None]
    assert len(resumed) == 1, rows                              # the killed worker's case, and only it
    r = resumed[0]
    killed_at = 0.05 * (progress[r["case"]] - 1)
    print(f"killed at t ≈ {killed_at:.2f}, resumed from the checkpoint at t = {r['resumed_from']:.2f}")
    assert r["resumed_from"] >= 1.0                             # a periodic checkpoint, not the start
    assert killed_at - r["resumed_from"] <= 10 * 0.05 + 0.5     # lost at most one checkpoint interval (+ polling)
    assert len({row["worker"] for row in rows if row["case"] == r["case"]}) == 1
    refs = reference_runs(scene, tmp_path / "ref", plan)
    for c in plan.cases:
        assert_case_equals_run(out / c.name, refs[c.name])
    assert_table(out, plan, refs)
    assert main(["plot", str(out)]) == 0                      # the one-key curve
    assert (out / "sweep_Wr.png").stat().st_size > 10_000


def test_driver_killed_then_rerun_skips_finished_cases(tmp_path):
    # six cases of ~1 s on the embedded cluster (CLI); SIGKILL the driver's whole
    # process group (driver and its local workers) once two cases are finished
    # and another is under way, then run the same command again
    scene = write_ring(tmp_path, nodes=24, t_end=5.0, interval=0.05, ck=10)
    vary = ["--vary", "twist.total=1.5,1.6,1.7", "--vary", "drag.eta1=1,2"]
    plan = plan_sweep(scene, [("twist.total", "1.5,1.6,1.7"), ("drag.eta1", "1,2")], out=tmp_path / "unused")
    out = tmp_path / "sw"
    args = [str(scene), *vary, "--out", str(out), "--workers", "2"]
    driver = spawn_sweep(args + ["--quiet"], tmp_path, tmp_path / "driver1.log")
    try:
        deadline = time.time() + 120
        while True:
            done = [c for c in plan.cases if (out / STATE_DIR / f"{c.name}.json").exists()]
            partial = [c for c in plan.cases if c not in done and (out / c.name / "checkpoint.npz").exists()
                       and _rows(out / c.name / "diagnostics.csv") > 15]
            if len(done) >= 2 and partial:
                break
            assert driver.poll() is None and time.time() < deadline, (tmp_path / "driver1.log").read_text()
            time.sleep(0.02)
        kill_group(driver)
        driver.wait(timeout=10)
    finally:
        kill_group(driver)
    time.sleep(0.5)
    done = [c for c in plan.cases if (out / STATE_DIR / f"{c.name}.json").exists()]
    assert 2 <= len(done) < 6
    stamps = {p: p.stat().st_mtime_ns for c in done for p in [*(out / c.name).rglob("*"),
                                                              out / STATE_DIR / f"{c.name}.json"] if p.is_file()}
    r = sweep_cli(args, cwd=tmp_path)                 # the same command, with the progress bar
    assert r.returncode == 0, r.stderr
    assert f"{len(done)} already finished" in r.stdout
    assert "6/6" in r.stderr and "case" in r.stderr      # tqdm over cases: 100%, ETA
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps     # finished cases not recomputed
    rows = read_table(out)
    assert [row["status"] for row in rows] == ["done"] * 6
    assert any(row["resumed_from"] is not None for row in rows)    # an interrupted case continued
    refs = reference_runs(scene, tmp_path / "ref", plan)
    for c in plan.cases:
        assert_case_equals_run(out / c.name, refs[c.name])
    assert_table(out, plan, refs)                      # = the table of an uninterrupted sweep


def test_a_blown_up_case_is_recorded_and_the_others_finish(tmp_path):
    # RK4 with a hand-set step (allowed past its limit) 3.5x the stable one of Γ = 0.25: that
    # case blows up; Γ = 4 (bending 16x softer) runs the same step stably. With batch=2 both
    # start as one Ensemble; the blow-up ends the batch and each case goes on alone from its
    # last checkpoint: the blown-up case stops as its own run stops, the other completes.
    scene = write_ring(tmp_path, nodes=16, t_end=2.0, interval=0.25, ck=1)
    from taichirod.integrators.step_size import stable_dt_estimate

    dt = 3.5 * stable_dt_estimate(tr.load_scene(scene, {"run.integrator": "rk4", "material.gamma": 0.25}))
    sets = {"run.integrator": "rk4", "run.dt": dt, "run.allow_unstable_dt": True}
    out = tmp_path / "sw"
    rows = tr.sweep(scene, {"material.gamma": [0.25, 4.0]}, out=out, workers=1, batch=2, progress=False, sets=sets)
    rows = rows.to_dict("records") if hasattr(rows, "to_dict") else rows
    assert [r["status"] for r in rows] == ["blowup", "done"], rows
    assert rows[0]["exit_code"] == 3 and "run.dt" in rows[0]["reason"]
    assert rows[0]["t"] < 2.0 and rows[1]["t"] == 2.0
    assert rows[1]["resumed_from"] is not None          # went on alone after the batch stopped
    argv = ["--set", "run.integrator=rk4", "--set", f"run.dt={dt!r}", "--set", "run.allow_unstable_dt=true"]
    for r, code in zip(rows, (3, 0)):
        ref = tmp_path / "ref" / r["case"]
        assert main(["run", str(scene), *argv, "--set", f"material.gamma={r['material.gamma']!r}", "--out",
                     str(ref), "--quiet"]) == code
        assert (out / r["case"] / "diagnostics.csv").read_bytes() == (ref / "diagnostics.csv").read_bytes()
        if code == 0:
            assert_case_equals_run(out / r["case"], ref)
    # a blown-up case is finished: the rerun runs nothing (exit code 3: a case blew up)
    r = sweep_cli([str(scene), "--vary", "material.gamma=0.25,4.0", *argv, "--out", str(out), "--quiet"],
                  cwd=tmp_path, timeout=60)
    assert r.returncode == 3 and "2 already finished" in r.stdout and "blew up" in r.stdout, r
    assert "blowup: run stopped at t" in r.stderr


# ----------------------------------------------------------------------------- science (slow)
GAMMAS = (0.5, 2.0 / 3.0, 1.0, 1.5, 2.0)
REL_TW = (0.99, 1.0, 1.01, 1.02, 1.03)      # Tw / (√3/Γ)


def out_of_plane(x):
    c = x - x.mean(axis=0)
    return np.linalg.svd(c, compute_uv=False)[-1] / math.sqrt(len(x))


def growth_rate(folder: Path, t_fit=10.0) -> float:
    """Slope of log(out-of-plane amplitude) over t >= t_fit, from the case's VTU frames."""
    import meshio

    from taichirod.output import read_pvd

    pvd = next(folder.glob("*.pvd"))
    ts, amps = [], []
    for t, f in read_pvd(pvd):
        if t >= t_fit:
            ts.append(t)
            amps.append(out_of_plane(meshio.read(folder / f).points))
    return float(np.polyfit(ts, np.log(amps), 1)[0])


def zajac_thresholds(out: Path, rows: list[dict]) -> dict:
    """{(Γ, N): Tw_c} by linear interpolation of the growth rate's zero crossing."""
    res = {}
    for g in GAMMAS:
        for n in (48, 96):
            sel = sorted((r for r in rows if r["rod.nodes"] == n and abs(r["material.gamma"] - g) < 1e-12),
                         key=lambda r: r["twist.total"])
            tws = np.array([r["twist.total"] for r in sel])
            rates = np.array([growth_rate(out / r["case"]) for r in sel])
            assert np.all(np.diff(rates) > 0), (g, n, rates)          # the rate rises with twist
            j = int(np.where(np.diff(np.sign(rates)) > 0)[0][0])
            res[(g, n)] = tws[j] - rates[j] * (tws[j + 1] - tws[j]) / (rates[j + 1] - rates[j])
    return res


def plot_thresholds(res: dict, path: Path) -> Path:
    """(a) Tw_c(Γ) against √3/Γ; (b) the relative deviation Tw_c·Γ/√3 − 1 (log scale)."""
    from taichirod.plots import _figure, _save

    fig = _figure(8.0, 3.6)
    a, b = fig.subplots(1, 2)
    g = np.linspace(0.45, 2.1, 200)
    gs = np.array(GAMMAS)
    rich = {x: (4 * res[(x, 96)] - res[(x, 48)]) / 3 for x in GAMMAS}
    a.plot(g, math.sqrt(3) / g, "k-", lw=1.2, label="√3/Γ (Zajac)")
    series = ((lambda x: res[(x, 48)], "s", "C0", "N = 48"), (lambda x: res[(x, 96)], "^", "C1", "N = 96"),
              (lambda x: rich[x], "o", "C3", "Richardson 48/96"))
    for f, m, col, lab in series:
        a.plot(gs, [f(x) for x in GAMMAS], m, color=col, mfc="none" if m != "o" else col, ms=6, label=lab)
        b.semilogy(gs, [f(x) * x / math.sqrt(3) - 1 for x in GAMMAS], m + "-", color=col, lw=1,
                   mfc="none" if m != "o" else col, ms=6, label=lab)
    a.set_xlabel("Γ = C/A")
    a.set_ylabel("threshold twist Tw_c (turns)")
    a.set_title("(a) Tw_c(Γ) from one sweep (50 cases)")
    a.legend(fontsize="small")
    a.grid(alpha=0.3)
    b.set_xlabel("Γ = C/A")
    b.set_ylabel("Tw_c / (√3/Γ) − 1")
    b.set_title("(b) relative deviation from √3/Γ")
    b.grid(alpha=0.3, which="both")
    b.legend(fontsize="small")
    return _save(fig, path, dpi=90)


@pytest.mark.slow
def test_zajac_threshold_against_sqrt3_over_gamma_from_one_sweep(tmp_path):
    # One zipped sweep of 50 cases: Γ ∈ {1/2, 2/3, 1, 3/2, 2} × Tw = (√3/Γ)·{0.99 … 1.03}
    # × N ∈ {48, 96}, a mode-2 perturbation of 1e-6, t ≤ 30, implicit integrator with its
    # step capped at 0.02 (the adaptive step's absolute error floor, 1e-6·L, is the size of
    # the perturbation itself: uncapped, amplitudes decaying below it come out as noise).
    # The linear growth rate of the out-of-plane amplitude (from each case's VTU frames,
    # fitted over t ≥ 10) changes sign at Tw_c(Γ, N). Measured (relative to √3/Γ):
    # N = 48: +1.37e-2 … +1.39e-2, N = 96: +3.47e-3 … +3.67e-3 (order 1.93 … 1.98),
    # Richardson (4·Tw_c(96) − Tw_c(48))/3: +4.9e-5 (Γ = 2) … +2.5e-4 (Γ = 1/2).
    base = tr.scene_from_dict({"name": "zajac", "rod": {"perturbation": 1e-6, "perturbation_shape": "mode",
                                                        "perturbation_mode": 2},
                               "run": {"t_end": 30.0, "output_interval": 1.0, "dt_max": 0.02}})
    combos = [(g, round(math.sqrt(3) / g * s, 12), n) for n in (48, 96) for g in GAMMAS for s in REL_TW]
    out = tmp_path / "zajac"
    t0 = time.perf_counter()
    table = tr.sweep(base, {"material.gamma": [c[0] for c in combos], "twist.total": [c[1] for c in combos],
                            "rod.nodes": [c[2] for c in combos]}, zip=True, out=out, batch=5, progress=False)
    wall = time.perf_counter() - t0
    rows = table.to_dict("records") if hasattr(table, "to_dict") else table
    assert all(r["status"] == "done" for r in rows)
    res = zajac_thresholds(out, rows)
    print(f"\n50 cases in {wall:.1f} s")
    worst = 0.0
    for g in GAMMAS:
        exact = math.sqrt(3) / g
        rich = (4 * res[(g, 96)] - res[(g, 48)]) / 3
        worst = max(worst, abs(rich / exact - 1))
        print(f"Γ = {g:.4f}: Tw_c(48) = {res[(g, 48)]:.5f}, Tw_c(96) = {res[(g, 96)]:.5f}, Richardson "
              f"{rich:.5f}, √3/Γ = {exact:.5f}, rel. error {rich / exact - 1:+.2e}")
        assert res[(g, 48)] > res[(g, 96)] > exact                      # the O(h²) bias, from above
        order = math.log2((res[(g, 48)] - exact) / (res[(g, 96)] - exact))
        assert 1.8 < order < 2.2, (g, order)
        assert abs(res[(g, 96)] / exact - 1) < 5e-3
        assert abs(rich / exact - 1) < 1e-3, (g, rich, exact)
    print(f"worst relative error of the Richardson value: {worst:.2e}")
    fig = plot_thresholds(res, tmp_path / "zajac_threshold.png")
    if os.environ.get("TAICHIROD_WRITE_FIGURES"):      # the README figure: docs/images/zajac_threshold.png
        import shutil

        shutil.copy(fig, Path(__file__).resolve().parents[1] / "docs" / "images" / "zajac_threshold.png")


def test_table_means_are_the_second_half_of_each_run(tmp_path, capsys):
    """sweep.csv's `<column>_mean` is the mean of the column over the frames with t ≥ t_last/2 (the
    equilibrium value of a run that settles by its half time), next to the final value, minimum
    and maximum; checked on a real run's diagnostics.csv."""
    scene = write_ring(tmp_path, t_end=2.0, interval=0.25)
    assert main(["run", str(scene), "--out", str(tmp_path / "run"), "--quiet"]) == 0
    summary, frames = _diag_summary(tmp_path / "run")
    d = read_diagnostics(tmp_path / "run" / "diagnostics.csv")
    late = d["t"] >= 1.0
    assert frames == len(d["t"]) == 9 and late.sum() == 5
    for c in ("Wr", "Tw", "energy"):
        assert summary[f"{c}_mean"] == pytest.approx(float(np.mean(d[c][late])), rel=1e-14, abs=1e-300)
        assert summary[f"{c}_min"] <= summary[f"{c}_mean"] <= summary[f"{c}_max"]
