"""`taichirod plot`: matplotlib PNGs and the ω(s,t) data of a small run.

One small run per module (zajac_unstable, 32 nodes, t_end = 3: 7 frames) feeds every test.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from taichirod.cli import main
from taichirod.output import read_diagnostics

iio = pytest.importorskip("imageio.v3")

ROOT = Path(__file__).resolve().parents[1]
T_END = 3.0
L = 2 * math.pi


@pytest.fixture(scope="module")
def out(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("plots") / "zu"
    rc = main(["run", str(ROOT / "scenes" / "zajac_unstable.toml"), "--out", str(d), "--force", "--quiet",
               "--t-end", str(T_END), "--set", "rod.nodes=32"])
    assert rc == 0
    return d


@pytest.fixture(scope="module")
def plotted(out):
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["plot", str(out), "--dpi", "60"])
    assert rc == 0
    return out, buf.getvalue().splitlines()


@pytest.mark.parametrize("name", ["energy.png", "twist_writhe.png", "omega_st.png"])
def test_png_outputs_are_valid_and_not_blank(plotted, name):
    out, printed = plotted
    path = out / name
    assert str(path) in printed
    assert path.stat().st_size > 2000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = iio.imread(path)
    assert img.ndim == 3 and img.shape[0] > 150 and img.shape[1] > 200
    grey = img[..., :3].astype(float).mean(axis=2)
    # axes, lines and labels on white: a blank figure has std 0; measured 30-60 here
    assert grey.std() > 10.0, grey.std()
    assert (grey < 128).mean() > 0.005  # some dark ink (text, curves)


def test_omega_st_npz_extents(plotted):
    out, printed = plotted
    path = out / "omega_st.npz"
    assert str(path) in printed
    with np.load(path) as z:
        s, t, omega = z["s"], z["t"], z["omega"]
        length, nodes = z["length"], z["nodes"]
    diag = read_diagnostics(out / "diagnostics.csv")
    assert s.ndim == 1 and t.ndim == 1 and omega.shape == (len(t), len(s))
    assert s[0] == 0.0 and s[-1] == pytest.approx(L, rel=1e-6)
    assert np.all(np.diff(s) > 0) and len(s) >= 33  # no coarser than the 32 edges of the ring
    assert t[0] == 0.0 and t[-1] == pytest.approx(T_END, abs=1e-9)
    assert np.allclose(t, diag["t"], atol=1e-9)
    assert np.allclose(length, diag["length"], rtol=1e-9)
    assert np.all(nodes == 32)
    # inextensible run: every grid point inside every frame; ω ≈ 2π·Tw/L = 2 (Tw = 2 turns, L = 2π)
    assert np.all(np.isfinite(omega))
    assert np.allclose(omega[0], 2.0, atol=1e-6)
    # trapezoid ∫ω ds / 2π on the grid reproduces the diagnostics' Tw
    tw = np.sum(0.5 * (omega[:, 1:] + omega[:, :-1]) * np.diff(s), axis=1) / (2 * np.pi)
    assert np.allclose(tw, diag["Tw"], atol=1e-3)


def test_omega_st_png_has_the_runs_extents(plotted):
    """omega_st.png: axes exactly s = 0..L and t = 0..t_end, recorded in the PNG's text chunks."""
    from PIL import Image

    from taichirod.plots import omega_st_extents

    out, _ = plotted
    with Image.open(out / "omega_st.png") as im:
        text = im.text
    ext = {k: float(text[k]) for k in ("s_min", "s_max", "t_min", "t_max")}
    assert ext == omega_st_extents(out / "omega_st.png")
    assert ext["s_min"] == 0.0 and ext["s_max"] == pytest.approx(L, rel=1e-6)
    assert ext["t_min"] == 0.0 and ext["t_max"] == pytest.approx(T_END, abs=1e-9)
    with np.load(out / "omega_st.npz") as z:  # the very grid the picture was drawn from
        s, t = z["s"], z["t"]
    assert (ext["s_min"], ext["s_max"], ext["t_min"], ext["t_max"]) == (s[0], s[-1], t[0], t[-1])


def test_omega_st_axes_limits_are_the_extents(out, tmp_path, monkeypatch):
    """The stored extents are the axes limits the figure used (read from the axes when saving)."""
    from matplotlib.figure import Figure

    from taichirod.plots import omega_st, omega_st_extents, plot_omega_st

    data = omega_st(out)
    used = []
    orig = Figure.savefig

    def spy(fig, *a, **kw):
        ax = fig.axes[0]
        used.append((*ax.get_xlim(), *ax.get_ylim()))
        return orig(fig, *a, **kw)

    monkeypatch.setattr(Figure, "savefig", spy)
    plot_omega_st(data, tmp_path / "w.png", dpi=40)
    monkeypatch.undo()
    ext = omega_st_extents(tmp_path / "w.png")
    assert used == [(ext["s_min"], ext["s_max"], ext["t_min"], ext["t_max"])]
    assert used[0] == (0.0, data["s"][-1], 0.0, data["t"][-1])


def test_omega_st_growing_length_masks_beyond_each_frame(out, tmp_path):
    """A common absolute-s grid: a frame shorter than the longest gets NaN beyond its own length."""
    import meshio

    from taichirod.plots import omega_st

    d = tmp_path / "grow"
    shutil.copytree(out, d)
    f = d / "frames" / "zajac_unstable_00000.vtu"
    m = meshio.read(f)
    m.points = m.points * 0.5  # the first frame: half as long
    meshio.write(f, m, file_format="vtu")
    data = omega_st(d)
    s, w = data["s"], data["omega"]
    assert s[-1] == pytest.approx(L, rel=1e-6)
    assert data["length"][0] == pytest.approx(L / 2, rel=1e-6)
    assert np.all(np.isfinite(w[0][s <= L / 2 * (1 - 1e-9)]))
    assert np.all(np.isnan(w[0][s > L / 2 * (1 + 1e-5)]))
    assert np.all(np.isfinite(w[1:]))


@pytest.mark.parametrize("case", ["missing", "empty", "no_frames"])
def test_bad_out_folder_exits_2_with_one_line(out, tmp_path, capsys, case):
    target = tmp_path / "bad"
    if case == "empty":
        target.mkdir()
    elif case == "no_frames":
        target.mkdir()
        shutil.copy(out / "diagnostics.csv", target / "diagnostics.csv")
    rc = main(["plot", str(target)])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("taichirod: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
