"""`taichirod run` on a bundled scene: the PVD/VTU series read back by meshio
holds the simulated points, and diagnostics.csv has the fixed columns."""

import subprocess
import sys
from pathlib import Path

import meshio
import numpy as np
import pytest

import taichirod as tr
from taichirod.cli import main
from taichirod.diagnostics import COLUMNS
from taichirod.output import read_diagnostics, read_pvd

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def zajac_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "zu"
    rc = main(["run", str(ROOT / "scenes/zajac_unstable.toml"), "--out", str(out), "--t-end", "2",
               "--set", "rod.nodes=32", "--quiet"])
    assert rc == 0
    return out


def test_vtu_series_holds_the_simulated_points(zajac_run):
    # The same scene in-process reaches bit-identical states (deterministic
    # kernels); every frame read back by meshio equals them to 1e-12.
    entries = read_pvd(zajac_run / "zajac_unstable.pvd")
    assert len(entries) == 5                                  # t = 0, 0.5, …, 2
    scene = tr.load_scene(ROOT / "scenes/zajac_unstable.toml", {"rod.nodes": 32, "run.t_end": 2.0})
    sim = tr.Simulation(scene)
    for t, rel in entries:
        sim.advance_to(t)
        snap = sim.snapshot()
        mesh = meshio.read(zajac_run / rel)
        assert abs(sim.t - t) < 1e-12
        assert np.max(np.abs(mesh.points - snap["x"])) < 1e-12
        assert np.max(np.abs(mesh.point_data["twist_density"] - snap["omega"])) < 1e-12
        assert np.max(np.abs(mesh.point_data["velocity"] - snap["v"])) < 1e-12
        assert mesh.cells_dict["line"].shape == (32, 2)
        for name in ("tension", "curvature"):
            assert mesh.point_data[name].shape == (32,)


def test_diagnostics_csv_columns_and_times(zajac_run):
    d = read_diagnostics(zajac_run / "diagnostics.csv")
    assert tuple(d) == COLUMNS
    assert np.allclose(d["t"], [0.0, 0.5, 1.0, 1.5, 2.0], atol=1e-12)
    assert np.allclose(d["Lk"], d["Tw"] + d["Wr"], atol=1e-12)
    assert np.all(d["edge_error"] < 1e-12)
    times = [t for t, _ in read_pvd(zajac_run / "zajac_unstable.pvd")]
    assert np.allclose(times, d["t"], atol=1e-12)
    resolved = tr.load_scene(zajac_run / "scene.toml")
    assert resolved.rod.nodes == 32 and resolved.run.t_end == 2.0


def test_bad_scene_exits_2_with_one_line_naming_the_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[rod]\nnodes = "many"\n')
    proc = subprocess.run([sys.executable, "-m", "taichirod", "run", str(bad), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "rod.nodes" in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("scene", sorted(p.name for p in (ROOT / "scenes").glob("*.toml")))
def test_bundled_scenes_validate(scene, capsys):
    # every shipped scene passes `taichirod check`, which prints it resolved
    assert main(["check", str(ROOT / "scenes" / scene)]) == 0
    out = capsys.readouterr().out
    assert "[rod]" in out and "# resolved: h = " in out


def test_misspelled_key_suggests_the_nearest_valid_key(tmp_path, capsys):
    bad = tmp_path / "typo.toml"
    bad.write_text("[rod]\nnode = 32\n[materail]\ngamma = 1.0\n")
    assert main(["check", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    lines = err.splitlines()          # both misspellings, one line each
    assert len(lines) == 2, err
    assert "materail" in lines[0] and "did you mean 'material'?" in lines[0], err
    assert "rod.node" in lines[1] and "did you mean 'nodes'?" in lines[1], err
    bad.write_text("[rod]\nnode = 32\n")
    assert main(["check", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "rod.node" in err and "did you mean 'nodes'?" in err, err


def test_arch_gpu_without_gpu_falls_back_with_one_line_warning(tmp_path):
    probe = subprocess.run([sys.executable, "-c", "from taichirod.runtime import _has_gpu; print(_has_gpu())"],
                           capture_output=True, text=True, timeout=120)
    if probe.stdout.strip().endswith("True"):
        pytest.skip("this machine has a GPU")
    scene = tmp_path / "s.toml"
    scene.write_text("[rod]\nnodes = 16\n[run]\nt_end = 0.5\n")
    proc = subprocess.run([sys.executable, "-m", "taichirod", "run", str(scene), "--out", str(tmp_path / "o"),
                           "--arch", "gpu", "--quiet"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "warning" in lines[0] and "CPU" in lines[0], proc.stderr
