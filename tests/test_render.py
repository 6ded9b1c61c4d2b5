"""`taichirod render`: real offscreen pyvista renders of a small run, checked on their pixels.

One small run per module (zajac_unstable, 32 nodes, t_end = 3: 7 frames) feeds every test.
"""

from __future__ import annotations

import shutil
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")
iio = pytest.importorskip("imageio.v3")

from taichirod.cli import main  # noqa: E402
from taichirod.output import read_diagnostics  # noqa: E402
from taichirod.output import read_pvd  # noqa: E402
from taichirod.render import (RodRenderer, check_panel_times, contact_radius, load_run,  # noqa: E402
                              nearest_frames, panel_time_range, render_frame, run_style)

ROOT = Path(__file__).resolve().parents[1]
SCENE = str(ROOT / "scenes" / "zajac_unstable.toml")
N_FRAMES = 7  # t = 0, 0.5, ..., 3
W, H = 320, 240


@pytest.fixture(scope="module")
def out(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("render") / "zu"
    rc = main(["run", SCENE, "--out", str(d), "--force", "--quiet",
               "--t-end", "3", "--set", "rod.nodes=32"])
    assert rc == 0
    return d


def _png(path: Path) -> np.ndarray:
    img = iio.imread(path)
    assert img.dtype == np.uint8 and img.ndim == 3
    return img[..., :3]


def _has_bar(err: str) -> bool:
    """A tqdm progress bar: "...%|####| 3/7 [00:00<00:00, 12.3frame/s]"."""
    return "%|" in err and "frame" in err


def _mp4_frames(path: Path) -> int:
    import imageio.v2 as iio2

    reader = iio2.get_reader(path)
    try:
        return reader.count_frames()
    finally:
        reader.close()


def _rod_region(img: np.ndarray) -> np.ndarray:
    """The part of a frame left of the colour bar (x < 0.8 W) and below the time label (y > 0.12 H)."""
    h, w = img.shape[:2]
    return img[int(0.12 * h):, : int(0.80 * w)]


def test_frame_contains_the_rod(out, capsys):
    assert main(["render", str(out), "--frame", "-1", "--size", f"{W}x{H}"]) == 0
    path = out / f"frame_{N_FRAMES - 1:05d}.png"
    printed = capsys.readouterr()
    assert str(path) in printed.out
    assert _has_bar(printed.err), printed.err  # reading every frame (camera, colour range) shows a bar
    img = _png(path)
    assert img.shape == (H, W, 3)
    rod = _rod_region(img)
    fg = np.any(rod != 255, axis=2)  # the background is pure white
    frac = fg.mean()
    # a ring of diameter 2 seen obliquely, tube radius 1% of the bbox diagonal: a thin ellipse
    # (measured 4.1% at 320x240); an empty frame (0) or a filled one fails
    assert 0.015 < frac < 0.12, frac
    colours = np.unique(rod[fg].reshape(-1, 3), axis=0)
    # lit, smooth-shaded tube coloured by the field: many distinct colours (measured 1587);
    # a flat-coloured or unlit line would give a handful
    assert len(colours) >= 200, len(colours)
    # the rod's pixels are spread over the frame (a ring, not a dot): rows and columns covered
    ys, xs = np.nonzero(fg)
    assert np.ptp(xs) > 0.4 * rod.shape[1] and np.ptp(ys) > 0.2 * rod.shape[0]
    # the colour bar and the time label are drawn too
    assert np.any(img[:, int(0.85 * W):] != 255)
    assert np.any(img[: int(0.12 * H), : int(0.3 * W)] != 255)


def test_same_frame_twice_gives_identical_pixels(out, tmp_path):
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    run = load_run(out)
    for p in (a, b):  # two independent renderers (two windows)
        render_frame(out, 3, size=(W, H), path=p, run=run)
    assert np.array_equal(_png(a), _png(b))
    # and twice through one window, with another frame in between
    frames = list(run.frames())
    with RodRenderer(run_style(frames, "twist", run.scene), (W, H)) as r:
        x = r.render(frames[3])
        y = r.render(frames[0])
        z = r.render(frames[3])
    assert np.array_equal(x, z)
    assert np.array_equal(x, _png(a))
    assert not np.array_equal(x, y)  # the time label at least differs


def test_colour_range_and_camera_fixed_over_the_run(out):
    run = load_run(out)
    frames = list(run.frames())
    style = run_style(frames, "curvature", run.scene)
    vals = np.concatenate([f.scalar("curvature") for f in frames])
    assert style.clim[0] <= vals.min() and style.clim[1] >= vals.max()
    lo = np.min([f.points.min(0) for f in frames], 0)
    hi = np.max([f.points.max(0) for f in frames], 0)
    assert np.all(style.bounds[:, 0] <= lo) and np.all(style.bounds[:, 1] >= hi)
    with RodRenderer(style, (W, H)) as r:
        first, last = r.render(frames[0]), r.render(frames[-1])
    bar = (slice(int(0.2 * H), H), slice(int(0.85 * W), W))  # the colour bar: identical in every frame
    assert np.array_equal(first[bar], last[bar])
    assert not np.array_equal(first[:, : int(0.8 * W)], last[:, : int(0.8 * W)])


def test_colour_follows_the_field(out):
    run = load_run(out)
    frames = list(run.frames())
    with RodRenderer(run_style(frames, "speed", run.scene), (W, H)) as r:
        still = _rod_region(r.render(frames[0]))  # speed 0 everywhere: the low end of viridis (dark purple)
    fg = np.any(still != 255, axis=2)
    mean = still[fg].astype(float).mean(axis=0)
    assert mean[2] > mean[1] + 10 and mean[0] > mean[1], mean  # purple: blue and red above green
    with RodRenderer(run_style(frames, "curvature", run.scene), (W, H)) as r:
        curv = _rod_region(r.render(frames[0]))
    assert not np.array_equal(curv, still)


def test_radius_from_contact_section(out, tmp_path):
    assert contact_radius({}) is None
    assert contact_radius({"contact": {"enabled": False, "radius": 0.2}}) is None
    assert contact_radius({"contact": {"enabled": True, "radius": 0.2}}) == 0.2
    assert contact_radius({"contact": {"enabled": True, "radius": "auto"},
                           "rod": {"length": 6.0, "nodes": 60, "topology": "closed"}}) == pytest.approx(0.25)
    thick = tmp_path / "thick"
    shutil.copytree(out, thick)
    scene = tomllib.loads((thick / "scene.toml").read_text(encoding="utf-8"))
    scene.setdefault("contact", {}).update(enabled=True, radius=0.1)  # the section may or may not exist
    (thick / "scene.toml").write_text(_toml(scene), encoding="utf-8")
    assert contact_radius(load_run(thick).scene) == 0.1
    thin_img = _png(Path(_render_frame(out, tmp_path / "thin.png")))
    thick_img = _png(Path(_render_frame(thick, tmp_path / "thick.png")))
    f_thin = np.any(_rod_region(thin_img) != 255, axis=2).mean()
    f_thick = np.any(_rod_region(thick_img) != 255, axis=2).mean()
    # radius 0.1 vs the default 0.01·diagonal (≈ 0.03): the tube covers at least twice the pixels
    assert f_thick > 2.0 * f_thin, (f_thin, f_thick)


def _toml(d: dict) -> str:
    def val(v):
        return ("true" if v else "false") if isinstance(v, bool) else (f'"{v}"' if isinstance(v, str) else repr(v))

    lines = [f"{k} = {val(v)}" for k, v in d.items() if not isinstance(v, dict)]
    for sec, body in d.items():
        if isinstance(body, dict):
            lines += ["", f"[{sec}]"] + [f"{k} = {val(v)}" for k, v in body.items()]
    return "\n".join(lines) + "\n"


def _render_frame(out, path):
    return render_frame(out, 0, size=(W, H), path=path)


def test_movie_mp4_and_gif(out, tmp_path, capsys):
    mp4 = tmp_path / "m.mp4"
    assert main(["render", str(out), "--movie", str(mp4), "--size", f"{W}x{H}", "--quiet"]) == 0
    assert capsys.readouterr().err == ""  # --quiet: no progress bar
    import imageio.v2 as iio2

    reader = iio2.get_reader(mp4)
    try:
        assert reader.count_frames() == N_FRAMES
        assert tuple(reader.get_meta_data()["size"]) == (W, H)
        frame0 = reader.get_data(0)
    finally:
        reader.close()
    assert frame0.shape[:2] == (H, W) and frame0.std() > 5
    gif = tmp_path / "m.gif"
    assert main(["render", str(out), "--movie", str(gif), "--size", f"{W}x{H}", "--stride", "2", "--quiet",
                 "--field", "speed"]) == 0
    frames = iio.imread(gif, index=None)
    assert frames.shape[0] == (N_FRAMES + 1) // 2 and frames.shape[1:3] == (H, W)
    assert all(f[..., :3].std() > 5 for f in frames)
    # the default product is OUT/movie.mp4
    assert main(["render", str(out), "--size", "160x120", "--quiet"]) == 0
    assert (out / "movie.mp4").stat().st_size > 1000
    assert capsys.readouterr().err == ""


def test_movie_shows_a_progress_bar_unless_quiet(out, tmp_path, capsys):
    gif = tmp_path / "p.gif"
    assert main(["render", str(out), "--movie", str(gif), "--size", "96x64", "--stride", "3"]) == 0
    err = capsys.readouterr().err
    assert _has_bar(err), err
    assert "read frames" in err and "render p.gif" in err  # both the reading and the rendering
    assert f"/{N_FRAMES} " in err or f"{N_FRAMES}/{N_FRAMES}" in err  # the reading bar counts every frame
    assert main(["render", str(out), "--movie", str(gif), "--size", "96x64", "--stride", "3", "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_run_render_writes_the_movie(tmp_path, capsys):
    """`run --render`: OUT/movie.mp4 with one movie frame per PVD frame, also after `--resume`."""
    d = tmp_path / "rr"
    assert main(["run", SCENE, "--out", str(d), "--quiet", "--t-end", "1", "--set", "rod.nodes=24",
                 "--render"]) == 0
    printed = capsys.readouterr()
    assert str(d / "movie.mp4") in printed.out.splitlines()
    assert printed.err == ""  # --quiet covers the render too
    n = len(read_pvd(d / "zajac_unstable.pvd"))
    assert n == 3  # t = 0, 0.5, 1
    assert _mp4_frames(d / "movie.mp4") == n
    assert main(["run", "--resume", str(d), "--t-end", "1.5", "--render", "--quiet"]) == 0
    assert str(d / "movie.mp4") in capsys.readouterr().out.splitlines()
    n = len(read_pvd(d / "zajac_unstable.pvd"))
    assert n == 4
    assert _mp4_frames(d / "movie.mp4") == n


def test_run_render_without_pyvista_exits_2_before_running(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyvista", None)  # `import pyvista` now fails, like a missing package
    d = tmp_path / "nopv"
    rc = main(["run", SCENE, "--out", str(d), "--quiet", "--t-end", "1", "--render"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("taichirod: error: --render: ") and "pyvista" in err and err.count("\n") == 1, err
    assert not d.exists()  # refused before the run


def test_panel_grid(out, capsys):
    assert main(["render", str(out), "--panel", "0,1,2.2,3", "--size", "200x160", "--field", "tension"]) == 0
    printed = capsys.readouterr()
    assert str(out / "panel.png") in printed.out
    assert _has_bar(printed.err) and "render panel" in printed.err, printed.err
    img = _png(out / "panel.png")
    assert img.shape[1] == 2 * 200 and img.shape[0] >= 2 * 160  # 2x2 grid + a colour-bar strip below
    for r in range(2):
        for c in range(2):
            tile = img[r * 160:(r + 1) * 160, c * 200:(c + 1) * 200]
            assert 0.005 < np.any(tile != 255, axis=2).mean() < 0.5
    assert np.any(img[2 * 160:] != 255)  # the strip
    assert nearest_frames(np.array([0.0, 0.5, 1.0]), [0.74, 0.76, -3, 9]) == [1, 2, 0, 2]


@pytest.mark.parametrize("times", ["0,4", "-0.3", "3.26,1", "1e9"])
def test_panel_times_outside_the_run_exit_2(out, tmp_path, capsys, times):
    target = tmp_path / "panel.png"
    rc = main(["render", str(out), "--panel", times, "--panel-out", str(target)])
    err = capsys.readouterr().err
    assert rc == 2
    # frames every 0.5 from 0 to 3: accepted -0.25..3.25; refused before reading the frames (no bar)
    assert err.startswith("taichirod: error: --panel ") and "-0.25..3.25" in err and err.count("\n") == 1, err
    assert not target.exists()


def test_panel_time_range_is_half_an_interval_beyond_the_frames(out):
    run = load_run(out)
    assert panel_time_range(run) == pytest.approx((-0.25, 3.25))
    check_panel_times(run, [-0.25, 0, 1.7, 3.25])  # the ends are inside
    run.scene = {}  # no scene.toml: the median frame spacing
    assert panel_time_range(run) == pytest.approx((-0.25, 3.25))


def test_pvd_reader_lists_the_diagnostics_times(out):
    run = load_run(out)
    reader = pv.get_reader(str(run.pvd))
    t_diag = read_diagnostics(out / "diagnostics.csv")["t"]
    assert len(reader.time_values) == len(t_diag) == N_FRAMES
    assert np.allclose(reader.time_values, t_diag, rtol=0, atol=1e-9)
    for t in (reader.time_values[0], reader.time_values[-1]):
        reader.set_active_time_value(t)
        data = reader.read()
        mesh = data[0] if isinstance(data, pv.MultiBlock) else data
        assert mesh.n_points == 32
        for name in ("twist_density", "velocity", "tension", "curvature"):
            assert name in mesh.point_data, name
        assert mesh.point_data["velocity"].shape == (32, 3)


@pytest.mark.parametrize("case", ["missing", "empty", "broken_pvd", "missing_frame", "bad_field_args"])
def test_bad_out_folder_exits_2_with_one_line(out, tmp_path, capsys, case):
    target = tmp_path / "bad"
    extra = []
    if case == "missing":
        pass
    elif case == "empty":
        target.mkdir()
    elif case == "broken_pvd":
        target.mkdir()
        (target / "x.pvd").write_text("<VTKFile><Collection><DataSet timestep='nope'")
    elif case == "missing_frame":
        shutil.copytree(out, target)
        (target / "frames" / "zajac_unstable_00002.vtu").unlink()
    else:
        target = out
        extra = ["--size", "12xfoo"]
    rc = main(["render", str(target), "--frame", "0", *extra])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("taichirod: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
