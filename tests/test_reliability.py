"""Runs survive crashes and signals, resume exactly, and stop cleanly on a blow-up.

* SIGKILL mid-run leaves a PVD listing only complete, readable frames and a
  diagnostics.csv whose rows all parse; `--resume` completes the run.
* A resumed run's diagnostics equal an uninterrupted run's (the kernels are
  serial and deterministic: bit-for-bit, checked to 1e-12), closed and open
  rods, interrupted at an output frame or between two.
* SIGINT/SIGTERM write a checkpoint and exit 130/143 with one line.
* A too-large run.dt stops with exit code 3, a message naming run.dt, the
  last good frame on disk and a checkpoint of its state.
"""

from __future__ import annotations

import csv
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import meshio
import numpy as np
import pytest

from taichirod import runner
from taichirod.checkpoint import BLOWUP, INTERRUPT, load_checkpoint
from taichirod.cli import main
from taichirod.diagnostics import COLUMNS
from taichirod.output import read_diagnostics, read_pvd
from taichirod.scene import load_scene
from taichirod.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
OPEN_SCENE = ROOT / "scenes" / "open_twisted_rod.toml"

CLOSED = """name = "ring"
[rod]
topology = "closed"
nodes = 24
perturbation = 0.01
[twist]
total = 2.0
[run]
t_end = {t_end}
output_interval = {interval}
"""

TOL = 1e-12


def write_scene(folder: Path, t_end=3.0, interval=0.1, name="ring.toml") -> Path:
    p = folder / name
    p.write_text(CLOSED.format(t_end=t_end, interval=interval))
    return p


def run_cli(capsys, argv):
    capsys.readouterr()
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def max_diff(a: dict, b: dict) -> float:
    """max |a - b| over every row and column (NaN must match NaN)."""
    assert list(a) == list(b)
    assert len(a["t"]) == len(b["t"]), (len(a["t"]), len(b["t"]))
    d = 0.0
    for k in a:
        x, y = a[k], b[k]
        assert np.array_equal(np.isnan(x), np.isnan(y)), k
        m = ~np.isnan(x)
        if m.any():
            d = max(d, float(np.max(np.where(x[m] == y[m], 0.0, np.abs(x[m] - y[m])))))
    return d


def assert_same_diagnostics(out: Path, ref: Path):
    a, b = read_diagnostics(out / "diagnostics.csv"), read_diagnostics(ref / "diagnostics.csv")
    d = max_diff(a, b)
    print(f"max |resumed - uninterrupted| over {len(a['t'])} rows x {len(a)} columns = {d:.3g}")
    assert d <= TOL
    return d


def assert_folder_consistent(out: Path, complete_frames: int | None = None):
    """PVD frames all exist and read; CSV rows all parse; no stray frames."""
    pvds = list(out.glob("*.pvd"))
    assert len(pvds) == 1
    entries = read_pvd(pvds[0])
    for t, f in entries:
        mesh = meshio.read(out / f)
        assert mesh.points.shape[1] == 3 and len(mesh.points) >= 4
        assert np.all(np.isfinite(mesh.points))
    rows = list(csv.reader((out / "diagnostics.csv").read_text().splitlines()))
    assert rows[0] == list(COLUMNS)
    for r in rows[1:]:
        assert len(r) == len(COLUMNS)
        [float(v) for v in r]
    if complete_frames is not None:
        assert len(entries) == complete_frames == len(rows) - 1
        listed = {Path(f).name for _, f in entries}
        on_disk = {p.name for p in (out / "frames").iterdir()}
        assert on_disk == listed, on_disk ^ listed
        assert not [p for p in out.iterdir() if ".tmp" in p.name]
    return entries, rows[1:]


# -- resume == uninterrupted (in-process) ---------------------------------------------------------
def _scene(kind: str, folder: Path):
    if kind == "closed":
        return load_scene(write_scene(folder, t_end=3.0, interval=0.1))
    if kind == "closed-rk4":
        return load_scene(write_scene(folder, t_end=3.0, interval=0.1), {"run.integrator": "rk4"})
    if kind == "growth":   # doublings at t = 0.69 and 1.39: regrids before and after the stop
        return load_scene(OPEN_SCENE, {"rod.nodes": 24, "run.t_end": 1.5, "run.output_interval": 0.1,
                                       "growth.rate": 1.0})
    return load_scene(OPEN_SCENE, {"rod.nodes": 24, "run.t_end": 1.5, "run.output_interval": 0.1})


@pytest.fixture(scope="module")
def references(tmp_path_factory):
    base = tmp_path_factory.mktemp("ref")
    out = {}
    for kind in ("closed", "closed-rk4", "open", "growth"):
        ref = base / kind
        runner.run_scene(_scene(kind, base), ref, progress=False)
        out[kind] = ref
    return out


# In-process interruptions use SIGTERM: SIGINT may be ignored (SIG_IGN) when the tests run as
# a background job, and the runner then rightly leaves it ignored.
class _SignalAfter(Simulation):
    """Sends SIGTERM to this process after the n-th `advance` call (the runner's
    chunks of steps: mid-interval)."""

    after = 0
    calls = 0

    def advance(self, t, max_steps):
        super().advance(t, max_steps)
        type(self).calls += 1
        if type(self).calls == type(self).after:
            os.kill(os.getpid(), signal.SIGTERM)


@pytest.mark.parametrize("kind", ["closed", "closed-rk4", "open", "growth"])
@pytest.mark.parametrize("where", ["frame", "mid-interval"])
def test_resume_equals_uninterrupted(kind, where, references, tmp_path, capsys, monkeypatch):
    scene = _scene(kind, tmp_path)
    out = tmp_path / "run"
    with monkeypatch.context() as m:
        if where == "frame":
            def on_frame(k, diag):
                if k == 7:
                    os.kill(os.getpid(), signal.SIGTERM)
            kw = dict(on_frame=on_frame)
        else:
            m.setattr(runner, "CHUNK_WALL_S", 1e-12)     # one step per launch: stop between frames
            m.setattr(_SignalAfter, "after", 27)
            m.setattr(_SignalAfter, "calls", 0)
            m.setattr(runner, "Simulation", _SignalAfter)
            kw = {}
        with pytest.raises(runner.RunInterrupted) as exc:
            runner.run_scene(scene, out, progress=False, checkpoint_every=3, **kw)
    assert exc.value.exit_code == 143
    ck = load_checkpoint(out / "checkpoint.npz")
    assert ck.reason == INTERRUPT and not ck.complete
    frames_at = round(ck.t / scene.run.output_interval, 9)
    if where == "frame":
        assert ck.frame == 7 and frames_at == 7
    else:
        assert frames_at != int(frames_at), ck.t          # between two frames
        assert ck.frame == int(frames_at)
    assert_folder_consistent(out, ck.frame + 1)
    code, stdout, err = run_cli(capsys, ["run", "--resume", str(out), "--quiet"])
    assert code == 0, err
    assert "resumed at t =" in stdout
    n = runner.output_frames(scene) + 1
    assert_folder_consistent(out, n)
    assert_same_diagnostics(out, references[kind])
    # the frames themselves match too
    last = read_pvd(out / f"{scene.name}.pvd")[-1][1]
    a, b = meshio.read(out / last), meshio.read(references[kind] / last)
    assert np.array_equal(a.points, b.points)
    if kind == "growth":
        assert len(a.points) == 93                    # 24 → 47 → 93: both regrids happened
    # and resuming a finished run changes nothing
    code, stdout, _ = run_cli(capsys, ["run", "--resume", str(out), "--quiet"])
    assert code == 0 and "already complete" in stdout


def test_resume_truncates_what_came_after_the_checkpoint(references, tmp_path, capsys):
    """A crash after a checkpoint leaves later frames and rows: resuming drops and redoes them."""
    scene = _scene("closed", tmp_path)
    out = tmp_path / "run"

    def on_frame(k, diag):
        if k == 9:
            os.kill(os.getpid(), signal.SIGTERM)

    with pytest.raises(runner.RunInterrupted):
        runner.run_scene(scene, out, progress=False, on_frame=on_frame)
    old = tmp_path / "old_checkpoint.npz"
    shutil.copy(out / "checkpoint.npz", old)
    assert run_cli(capsys, ["run", "--resume", str(out), "--quiet"])[0] == 0
    shutil.copy(old, out / "checkpoint.npz")       # as if the run had died right after frame 9's checkpoint
    (out / "frames" / ".ring_00031.tmp999.vtu").write_bytes(b"half a frame")
    assert len(read_pvd(out / "ring.pvd")) == 31
    code, _, err = run_cli(capsys, ["run", "--resume", str(out), "--quiet"])
    assert code == 0, err
    assert_folder_consistent(out, 31)
    assert_same_diagnostics(out, references["closed"])


def test_resume_can_extend_t_end(tmp_path, capsys):
    scene = write_scene(tmp_path, t_end=1.0)
    a, b = tmp_path / "a", tmp_path / "b"
    assert run_cli(capsys, ["run", str(scene), "--out", str(a), "--quiet"])[0] == 0
    code, _, err = run_cli(capsys, ["run", "--resume", str(a), "--t-end", "2.0", "--quiet"])
    assert code == 0, err
    assert run_cli(capsys, ["run", str(scene), "--out", str(b), "--quiet", "--t-end", "2.0"])[0] == 0
    assert_same_diagnostics(a, b)
    assert (a / "scene.toml").read_text() == (b / "scene.toml").read_text()
    code, _, err = run_cli(capsys, ["run", "--resume", str(a), "--t-end", "0.5", "--quiet"])
    assert code == 2 and "run.t_end" in err and len(err.splitlines()) == 1


def test_a_folder_being_written_is_locked(tmp_path, capsys):
    scene = write_scene(tmp_path, t_end=0.3)
    out = tmp_path / "run"
    assert run_cli(capsys, ["run", str(scene), "--out", str(out), "--quiet"])[0] == 0
    lock = runner._FolderLock(out)
    try:
        code, _, err = run_cli(capsys, ["run", "--resume", str(out), "--t-end", "0.6", "--quiet"])
        assert code == 2 and "another taichirod process" in err
        code, _, err = run_cli(capsys, ["run", str(scene), "--out", str(out), "--quiet", "--force"])
        assert code == 2 and "another taichirod process" in err
    finally:
        lock.release()
    assert run_cli(capsys, ["run", "--resume", str(out), "--t-end", "0.6", "--quiet"])[0] == 0


# -- real processes: SIGKILL, SIGINT, SIGTERM ------------------------------------------------------
LONG = dict(t_end=20.0, interval=0.05)       # 401 frames of a 24-node ring: a few seconds


@pytest.fixture(scope="module")
def long_reference(tmp_path_factory):
    base = tmp_path_factory.mktemp("long")
    scene = write_scene(base, **LONG)
    ref = base / "ref"
    runner.run_scene(load_scene(scene), ref, progress=False)
    return scene, ref


def _start(scene: Path, out: Path, *extra) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "taichirod", "run", str(scene), "--out", str(out), "--quiet",
                             *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            # a background pytest may ignore SIGINT, and children inherit that
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _wait_frames(proc: subprocess.Popen, pvd: Path, n: int, timeout=120.0) -> int:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if pvd.exists():
            try:
                k = len(read_pvd(pvd))
            except Exception:       # noqa: BLE001 - never happens with atomic writes, but do not hang
                raise AssertionError("PVD unreadable while the run was writing it")
            if k >= n:
                return k
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.002)
    raise AssertionError("no frames appeared")


@pytest.mark.parametrize("kill_at", [pytest.param(12, marks=pytest.mark.slow), 33])   # (12: the same law, slow)
def test_sigkill_leaves_readable_output_and_resume_completes(kill_at, long_reference, tmp_path, capsys):
    scene, ref = long_reference
    out = tmp_path / "run"
    proc = _start(scene, out, "--checkpoint-every", "5")
    _wait_frames(proc, out / "ring.pvd", kill_at)
    assert proc.poll() is None, "the run finished before it could be killed: lengthen the scene"
    proc.kill()
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    entries, rows = assert_folder_consistent(out)
    assert kill_at <= len(entries) < 401
    assert len(entries) - 1 <= len(rows) <= len(entries)      # the row follows its frame
    ck = load_checkpoint(out / "checkpoint.npz")
    assert ck.frame + 1 <= len(entries)
    code, _, err = run_cli(capsys, ["run", "--resume", str(out), "--quiet"])
    assert code == 0, err
    assert_folder_consistent(out, 401)
    assert_same_diagnostics(out, ref)


@pytest.mark.parametrize("sig", [pytest.param(signal.SIGINT, marks=pytest.mark.slow), signal.SIGTERM],
                         ids=["SIGINT", "SIGTERM"])   # (SIGINT: the same path, slow)
def test_signal_writes_checkpoint_and_resume_finishes(sig, long_reference, tmp_path, capsys):
    scene, ref = long_reference
    out = tmp_path / "run"
    proc = _start(scene, out)
    _wait_frames(proc, out / "ring.pvd", 8)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, (proc.returncode, stderr)
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    assert signal.Signals(sig).name in lines[0] and "--resume" in lines[0] and "Traceback" not in stderr
    ck = load_checkpoint(out / "checkpoint.npz")
    assert ck.reason == INTERRUPT
    assert_folder_consistent(out, ck.frame + 1)
    code, _, err = run_cli(capsys, ["run", "--resume", str(out), "--quiet"])
    assert code == 0, err
    assert_folder_consistent(out, 401)
    assert_same_diagnostics(out, ref)


# -- blow-up ----------------------------------------------------------------------------------------
RK4 = ["--set", 'run.integrator="rk4"']


def test_unstable_dt_is_refused_unless_allowed(tmp_path, capsys):
    """RK4: a hand-set run.dt 10x the auto step is refused at validation (exit 2,
    naming run.dt, nothing written) unless run.allow_unstable_dt = true."""
    scene = write_scene(tmp_path, t_end=2.0, interval=0.1)
    est = runner.stable_dt_estimate(load_scene(scene, {"run.integrator": "rk4"}))
    out = tmp_path / "run"
    code, _, err = run_cli(capsys, ["run", str(scene), "--out", str(out), "--quiet", "--set", f"run.dt={10 * est}",
                                    *RK4])
    assert code == 2 and "run.dt" in err and "allow_unstable_dt" in err and len(err.splitlines()) == 1, err
    assert not out.exists()


@pytest.mark.parametrize("integrator", ["rk4", "implicit"])
def test_unstable_dt_stops_with_code_3(integrator, tmp_path, capsys):
    """A hand-set step far too large: RK4 at 10x its auto step (allowed by
    run.allow_unstable_dt), the implicit integrator at dt = 0.25 on this
    twisted ring (its explicit twist coupling is unstable above ~0.03). The
    run stops, keeps the last good frame and its state."""
    scene = write_scene(tmp_path, t_end=2.0, interval=0.1)
    if integrator == "rk4":
        est = runner.stable_dt_estimate(load_scene(scene, {"run.integrator": "rk4"}))
        extra = [*RK4, "--set", f"run.dt={10 * est}", "--set", "run.allow_unstable_dt=true"]
    else:
        extra = ["--set", "run.dt=0.25", "--set", "run.output_interval=0.5", "--set", "run.t_end=10"]
    out = tmp_path / "run"
    code, _, err = run_cli(capsys, ["run", str(scene), "--out", str(out), "--quiet", *extra])
    assert code == 3, err
    lines = err.splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    msg = lines[0]
    assert msg.startswith("taichirod: blow-up: run stopped at t = ") and "run.dt" in msg, msg
    t_bad = float(msg.split("run stopped at t = ")[1].split(":")[0])
    entries, rows = assert_folder_consistent(out, None)
    assert len(entries) == len(rows) >= 1
    t_good, last = entries[-1]
    assert t_good < t_bad and str(out / last) in msg
    mesh = meshio.read(out / last)
    assert np.all(np.isfinite(mesh.points))
    ck = load_checkpoint(out / "checkpoint.npz")
    assert ck.reason == BLOWUP and ck.frame == len(entries) - 1
    assert abs(ck.t - t_good) < 1e-12
    assert np.array_equal(ck.state["x"], mesh.points)
    assert_folder_consistent(out, len(entries))


def test_check_health_names_the_likely_cause(tmp_path):
    scene = load_scene(write_scene(tmp_path), {"run.dt": 0.02})
    snap = {k: np.zeros(4) for k in ("omega", "spin")}
    snap.update(x=np.full((4, 3), np.nan), v=np.zeros((4, 3)))
    diag = {"energy": 1.0, "Tw": 0.0, "edge_error": 0.0, "contact_energy": 0.0}
    why = runner.check_health(diag, snap, 1.0, scene, 0.02)
    assert "NaN" in why and "run.dt = 0.02" in why
    snap["x"] = np.zeros((4, 3))
    assert runner.check_health(diag, snap, 1.0, scene, 0.02) is None
    assert "edge-length" in runner.check_health({**diag, "edge_error": 1e-2}, snap, 1.0, scene, 0.02)
    assert "energy rose" in runner.check_health({**diag, "energy": 2.0}, snap, 1.0, scene, 0.02)
    auto = load_scene(write_scene(tmp_path), {"run.integrator": "rk4"})
    assert "run.dt_safety" in runner.check_health({**diag, "energy": 2.0}, snap, 1.0, auto, 0.01)
    adaptive = load_scene(write_scene(tmp_path))          # the implicit integrator's adaptive step
    assert "run.rtol" in runner.check_health({**diag, "energy": 2.0}, snap, 1.0, adaptive, 0.01)
    # with contact on and the contact energy dominating, the contact is blamed first
    why = runner.check_health({**diag, "energy": 2.0, "contact_energy": 1.5}, snap, 1.0, scene, 0.02, contact=True)
    assert why.split("; ", 1)[1].startswith("the contact is likely too stiff") and "contact.strength" in why
    why = runner.check_health({**diag, "energy": 2.0, "contact_energy": 0.0}, snap, 1.0, scene, 0.02, contact=True)
    assert "run.dt = 0.02" in why and "contact.strength" in why


def test_growing_rods_may_gain_energy_but_not_run_away(tmp_path):
    from taichirod.scene import SCHEMA

    if "growth" not in SCHEMA:
        pytest.skip("no [growth] section")
    scene = load_scene(write_scene(tmp_path), {"growth.rate": 0.5})
    snap = {k: np.zeros(4) for k in ("omega", "spin")}
    snap.update(x=np.zeros((4, 3)), v=np.zeros((4, 3)))
    diag = {"energy": 5.0, "Tw": 0.0, "edge_error": 0.0, "contact_energy": 0.0}
    assert runner.check_health(diag, snap, 1.0, scene, 0.01) is None          # growth feeds energy in
    assert runner.next_energy_reference(scene, 1.0, 5.0) == 5.0               # reference: the last frame
    assert "energy rose" in runner.check_health({**diag, "energy": 500.0}, snap, 1.0, scene, 0.01)
    assert "growth.rate" in runner.likely_cause(load_scene(write_scene(tmp_path), {"growth.rate": 100.0}), 0.01)
