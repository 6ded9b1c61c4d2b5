"""`taichirod render`: real offscreen pyvista renders of a small run, checked on their pixels.

One small run per module (zajac_unstable, 32 nodes, t_end = 3: 7 frames) feeds every test.
"""

from __future__ import annotations

import re
import shutil
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")
iio = pytest.importorskip("imageio.v3")

from taichirod.cli import main  # noqa: E402
from taichirod.output import read_diagnostics  # noqa: E402
from taichirod.output import read_pvd  # noqa: E402
from taichirod.render import (Frame, RodRenderer, _progress, check_panel_times, closed_tube,  # noqa: E402
                              contact_radius, load_run, nearest_frames, panel_time_range, panel_warning, render_frame,
                              rod_tube, run_style)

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


def _no_stray_bar(err: str) -> bool:
    """No bar drawn at 0% (tqdm's "  0%|"), and every bar left in stderr ends at 100%.

    A bar's states are separated by carriage returns on its line; the last state is what stays."""
    if re.search(r"(?<![\d.])0%\|", err):
        return False
    return all("100%|" in line.split("\r")[-1] for line in err.split("\n") if "%|" in line)


def _mp4_frames(path: Path) -> int:
    import imageio.v2 as iio2

    reader = iio2.get_reader(path)
    try:
        return reader.count_frames()
    finally:
        reader.close()


def _rod_region(img: np.ndarray) -> np.ndarray:
    """The part of a frame left of the colour bar and the scale bar (x < 0.8 W) and below the time
    label (y > 0.12 H)."""
    h, w = img.shape[:2]
    return img[int(0.12 * h):, : int(0.80 * w)]


def test_frame_contains_the_rod(out, capsys):
    assert main(["render", str(out), "--frame", "-1", "--size", f"{W}x{H}"]) == 0
    path = out / f"frame_{N_FRAMES - 1:05d}.png"
    printed = capsys.readouterr()
    assert str(path) in printed.out
    # reading 7 frames takes well under BAR_DELAY: no bar (measured: stderr empty); the old
    # bar was left at "read frames:   0%|" in a captured stderr
    assert _no_stray_bar(printed.err), printed.err
    img = _png(path)
    assert img.shape == (H, W, 3)
    rod = _rod_region(img)
    fg = np.any(rod != 255, axis=2)  # the background is pure white
    frac = fg.mean()
    # a ring of diameter 2 seen obliquely, tube radius 1% of the bbox diagonal: a thin ellipse
    # (measured 4.1% at 320x240); an empty frame (0) or a filled one fails
    assert 0.015 < frac < 0.12, frac
    colours = np.unique(rod[fg].reshape(-1, 3), axis=0)
    # lit, smooth-shaded tube coloured by the field: many distinct colours (measured 1593);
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
    assert _has_bar(err) and "render p.gif" in err, err
    # one line: the movie's bar, left at 100% over its 3 frames (t = 0, 1.5, 3)
    lines = err.rstrip("\n").split("\n")  # (not splitlines: that also splits at the bar's \r)
    assert len(lines) == 1 and lines[0].split("\r")[-1].startswith("render p.gif: 100%|"), err
    assert "| 3/3 [" in lines[0].split("\r")[-1], err
    assert main(["render", str(out), "--movie", str(gif), "--size", "96x64", "--stride", "3", "--quiet",
                 "--force"]) == 0
    assert capsys.readouterr().err == ""


def test_slow_work_gets_a_bar_that_ends_at_100(capsys):
    """The delayed bar (reading frames, a panel's snapshots): none for quick work; for slow work it
    appears after the delay, at a count above 0, and stays at 100%; one item gets no bar."""
    def slow(n, dt):
        for i in range(n):
            time.sleep(dt)
            yield i

    assert list(_progress(range(5), True, "read frames", delay=0.5)) == list(range(5))
    assert capsys.readouterr().err == ""
    assert list(_progress(slow(6, 0.08), True, "read frames", total=6, delay=0.2)) == list(range(6))
    err = capsys.readouterr().err
    assert "read frames" in err and "6/6" in err and _no_stray_bar(err), err
    assert list(_progress([7], True, "render panel", delay=0.0)) == [7]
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
    assert _no_stray_bar(printed.err), printed.err  # measured: stderr empty (was two bars at 0%)
    img = _png(out / "panel.png")
    assert img.shape[1] == 2 * 200 and img.shape[0] >= 2 * 160  # 2x2 grid + a colour-bar strip below
    for r in range(2):
        for c in range(2):
            tile = img[r * 160:(r + 1) * 160, c * 200:(c + 1) * 200]
            assert 0.005 < np.any(tile != 255, axis=2).mean() < 0.5
    assert np.any(img[2 * 160:] != 255)  # the strip
    assert nearest_frames(np.array([0.0, 0.5, 1.0]), [0.74, 0.76, -3, 9]) == [1, 2, 0, 2]


def test_panel_warns_when_times_share_a_frame_or_have_none_near(out, tmp_path, capsys):
    # frames every 0.5: 0.4, 0.55 and 0.75 all get the frame at t = 0.5 (three identical panels)
    target = tmp_path / "panel.png"
    assert main(["render", str(out), "--panel", "0.4,0.55,0.75", "--size", "120x100", "--output", str(target),
                 "--quiet"]) == 0
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("taichirod: warning: --panel"), err
    assert "share one frame" in lines[0] and "0.4 -> 0.5, 0.55 -> 0.5, 0.75 -> 0.5" in lines[0], lines[0]
    assert target.is_file()
    # distinct frames near every time: no warning
    assert main(["render", str(out), "--panel", "0,1,2.2,3", "--size", "120x100", "--output",
                 str(tmp_path / "ok.png"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""
    # a time with no frame within half an interval (a gap in the frames)
    run = load_run(out)
    run.times = np.array([0.0, 0.5, 2.0, 2.5, 3.0])
    msg = panel_warning(run, [1.2, 2.5], nearest_frames(run.times, [1.2, 2.5]))
    assert msg is not None and "no frame within half a frame interval (0.25) of t = 1.2" in msg, msg
    assert "1.2 -> 0.5" in msg or "1.2 -> 2" in msg, msg
    assert panel_warning(run, [0.5, 2.4], nearest_frames(run.times, [0.5, 2.4])) is None


@pytest.mark.parametrize("times", ["0,4", "-0.3", "3.26,1", "1e9"])
def test_panel_times_outside_the_run_exit_2(out, tmp_path, capsys, times):
    target = tmp_path / "panel.png"
    rc = main(["render", str(out), "--panel", times, "--output", str(target)])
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


# --------------------------------------------------------------------------- the closed tube


def _rolled(f: Frame, k: int) -> Frame:
    """The same rod with its nodes renumbered: node 0 moves k places along the loop."""
    return Frame(t=f.t, points=np.roll(f.points, k, axis=0), closed=f.closed,
                 point_data={a: np.roll(v, k, axis=0) for a, v in f.point_data.items()})


def _boundary_edges(tube) -> int:
    return tube.extract_feature_edges(boundary_edges=True, feature_edges=False, manifold_edges=False,
                                      non_manifold_edges=False).n_cells


def test_closed_tube_is_welded_and_open_tube_capped(out):
    run = load_run(out)
    frames = list(run.frames())
    style = run_style(frames, "tension", run.scene)
    m = style.n_sides
    for f in frames:
        assert f.closed
        tube = rod_tube(pv, f, style)
        # one ring per node, no duplicated ring at node 0, and no boundary: the old tube-filter
        # surface had 33 rings and 40 boundary edges (a slit at node 0)
        assert tube.n_points == 32 * m and tube.n_cells == 32 * m
        assert _boundary_edges(tube) == 0 and tube.is_manifold
        # the field colours it: each ring carries its node's value
        assert np.array_equal(tube.point_data["value"].reshape(32, m), np.repeat(f.scalar("tension")[:, None], m, 1))
        # faces outwards (lighting): every cell normal points away from its ring's node
        nrm = tube.compute_normals(cell_normals=True, point_normals=False, consistent_normals=False)
        away = nrm.cell_centers().points - f.points[np.arange(tube.n_cells) // m]
        assert np.all(np.einsum("ij,ij->i", nrm.cell_data["Normals"], away) > 0)
    f = frames[3]
    arc = Frame(t=f.t, points=f.points[:20], closed=False, point_data={a: v[:20] for a, v in f.point_data.items()})
    tube = rod_tube(pv, arc, style)
    caps = [c for c in tube.cell if c.n_points == m]
    assert len(caps) == 2  # an open rod keeps its two end caps, centred on the end nodes
    assert np.allclose(sorted(np.linalg.norm(np.mean(c.points, 0) - arc.points[[0, -1]], axis=1).min()
                              for c in caps), 0, atol=1e-6)


def test_closed_tube_joins_up_on_a_writhed_loop():
    """A trefoil: the parallel-transported frame comes back rotated by 131°; undone along the loop,
    ring n-1 meets ring 0 like any two neighbours (an unfixed closure would jump by ~0.36)."""
    n, m, a = 200, 20, 0.2
    s = np.linspace(0, 2 * np.pi, n, endpoint=False)
    x = np.stack([np.sin(s) + 2 * np.sin(2 * s), np.cos(s) - 2 * np.cos(2 * s), -np.sin(3 * s)], axis=1)
    tube = closed_tube(pv, x, s, a, m)
    assert _boundary_edges(tube) == 0 and tube.is_manifold
    p = tube.points.reshape(n, m, 3)
    t = np.roll(x, -1, 0) - np.roll(x, 1, 0)
    t /= np.linalg.norm(t, axis=1)[:, None]
    assert np.allclose(np.linalg.norm(p - x[:, None], axis=2), a, atol=1e-12)      # rings of radius a
    assert np.abs(np.einsum("ijk,ik->ij", p - x[:, None], t)).max() < 1e-12        # normal to the tangent
    step = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=2).max(axis=1)           # ring i -> i+1, vertex by vertex
    assert step[-1] <= 1.01 * step[:-1].max(), (step[-1], step[:-1].max())       # measured 0.1906 vs 0.1907


def test_closed_rod_has_no_seam_at_node_0(out):
    """Renumbering the nodes (node 0 elsewhere on the loop) leaves the tube's pixels unchanged.

    Compared inside the tube (2 px away from the background), where the old tube's slit at node 0
    showed as a dark line: max difference 49-109 of 255 there; now at most 3."""
    run = load_run(out)
    frames = list(run.frames())
    style = run_style(frames, "twist", run.scene, radius=0.12)  # thick: the join covers many pixels

    def inside(img, r=2):
        fg = np.any(img != 255, axis=2)
        ok = fg.copy()
        for dy in range(-r, r + 1):
            for dx in range(-r, r + 1):
                ok &= np.roll(np.roll(fg, dy, 0), dx, 1)
        return ok

    with RodRenderer(style, (W, H)) as r:
        for k in (3, 6):
            a = r.render(frames[k])
            for shift in (5, 8):
                b = r.render(_rolled(frames[k], shift))
                both = inside(a) & inside(b)
                assert both.sum() > 2000  # the tube's inside, not an empty comparison
                diff = np.abs(a.astype(int) - b.astype(int)).max(axis=2)[both]
                assert diff.max() <= 8, (k, shift, diff.max())


# --------------------------------------------------------------------------- --output, --force


def _tmp_files(folder: Path) -> list:
    return [p.name for p in folder.iterdir() if ".tmp" in p.name]


def test_output_file_and_no_overwrite_without_force(out, tmp_path, capsys):
    f = tmp_path / "pics" / "last.png"
    args = ["render", str(out), "--frame", "-1", "--size", f"{W}x{H}", "--output", str(f)]
    assert main(args) == 0
    assert capsys.readouterr().out.splitlines() == [str(f)]
    last = _png(f)
    assert last.shape == (H, W, 3)
    render_frame(out, -1, size=(W, H), path=tmp_path / "ref.png")
    assert np.array_equal(last, _png(tmp_path / "ref.png"))  # the same picture as the default name gets
    before = f.read_bytes()
    # again: refused with one line, exit code 2, the file untouched
    args0 = ["render", str(out), "--frame", "0", "--size", f"{W}x{H}", "--output", str(f)]
    assert main(args0) == 2
    err = capsys.readouterr().err
    assert err == f"taichirod: error: output file {f} exists: pass --force to overwrite it\n", err
    assert f.read_bytes() == before
    # --force replaces it (frame 0 now), through a temporary name: nothing else left in the folder
    assert main(args0 + ["--force", "--quiet"]) == 0
    assert not np.array_equal(_png(f), last)
    assert sorted(p.name for p in f.parent.iterdir()) == ["last.png"]
    # a panel goes to --output too, and is refused the same way
    panel = tmp_path / "fig4.png"
    pargs = ["render", str(out), "--panel", "0,3", "--size", "160x120", "--output", str(panel)]
    assert main(pargs) == 0
    assert _png(panel).shape[1] == 2 * 160
    before = panel.read_bytes()
    assert main(pargs) == 2
    assert "fig4.png exists: pass --force" in capsys.readouterr().err
    assert panel.read_bytes() == before
    assert _tmp_files(tmp_path) == []


def test_default_outputs_are_not_overwritten_either(out, tmp_path, capsys):
    d = tmp_path / "copy"
    shutil.copytree(out, d)
    for p in list(d.glob("*.png")) + list(d.glob("*.mp4")):
        p.unlink()
    for args, name in ((["--frame", "2", "--size", "96x64"], "frame_00002.png"),
                       (["--panel", "0,1", "--size", "96x64"], "panel.png"),
                       (["--size", "96x64"], "movie.mp4"),
                       (["--movie", str(d / "m.gif"), "--size", "96x64"], "m.gif")):
        assert main(["render", str(d), "--quiet", *args]) == 0
        before = (d / name).read_bytes()
        assert main(["render", str(d), "--quiet", *args]) == 2, args
        err = capsys.readouterr().err
        assert err.endswith(f"taichirod: error: output file {d / name} exists: pass --force to overwrite it\n"), err
        assert err.count("\n") == 1 and (d / name).read_bytes() == before
        assert main(["render", str(d), "--quiet", "--force", *args]) == 0
    assert _tmp_files(d) == []


@pytest.mark.parametrize("args, message", [
    (["--frame", "0", "--output", "x.jpg"], "--output x.jpg: the file must end in .png"),
    (["--frame", "0", "--panel", "0,1", "--output", "x.png"], "--output names one image"),
    (["--output", "x.png"], "a movie's file goes after --movie"),
    (["--movie", "m.gif", "--output", "x.png"], "a movie's file goes after --movie"),
    (["--frame", "9", "--output", "x.png"], "--frame 9: the run has 7 frames"),
    (["--panel", "0,1", "--output", "a.png", "--panel-out", "b.png"], "--output or --panel-out, not both"),
])
def test_bad_output_arguments_exit_2(out, tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    assert main(["render", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("taichirod: error: ") and message in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []  # refused before anything is read or written


# --------------------------------------------------------------------------- camera, units, labels
def _shrinking_ring(folder: Path, scene_toml: str | None = None, name: str = "shrink") -> Path:
    """A synthetic run (no simulation): a ring of radius 1 at t = 0 shrinking to 0.15 at t = 1, like a
    plasmid collapsing into a tangle; frames every 0.25."""
    from taichirod.output import OutputWriter

    w = OutputWriter(folder, name, closed=True)
    if scene_toml is not None:
        w.write_scene(scene_toml)
    n = 48
    s = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    for k, t in enumerate(np.linspace(0.0, 1.0, 5)):
        r = 1.0 - 0.85 * t
        x = np.c_[r * np.cos(s), r * np.sin(s), 0.1 * r * np.sin(2 * s)]
        w.write_frame({"t": float(t), "x": x, "v": np.zeros((n, 3)), "omega": np.full(n, 1.0 + k),
                       "tension": np.linspace(-1.0, 1.0, n), "curvature": np.full(n, 1.0 / r),
                       "spin": np.zeros(n)})
    w.close()
    return folder


def _rod_box_fraction(img: np.ndarray) -> tuple[float, float]:
    """Width and height of the rod's non-background pixel box, as fractions of the rod region."""
    rod = _rod_region(img)
    ys, xs = np.nonzero(np.any(rod != 255, axis=2))
    return (np.ptp(xs) + 1) / rod.shape[1], (np.ptp(ys) + 1) / rod.shape[0]


def test_camera_follow_fits_the_last_frame_of_a_shrinking_rod(tmp_path, capsys):
    run_dir = _shrinking_ring(tmp_path / "run")
    fixed, follow = tmp_path / "fixed.png", tmp_path / "follow.png"
    assert main(["render", str(run_dir), "--frame", "-1", "--size", f"{W}x{H}", "--output", str(fixed),
                 "--quiet"]) == 0
    assert main(["render", str(run_dir), "--frame", "-1", "--size", f"{W}x{H}", "--output", str(follow),
                 "--camera", "follow", "--quiet"]) == 0
    wf, hf = _rod_box_fraction(_png(fixed))
    wt, ht = _rod_box_fraction(_png(follow))
    # the whole run's box (the t = 0 ring) makes the final ring small; following, it fills the frame
    assert max(wf, hf) < 0.4, (wf, hf)
    assert max(wt, ht) >= 0.4, (wt, ht)
    assert wt > 2.5 * wf, (wf, wt)
    # the first frame is the whole run's box: both cameras frame it alike
    run = load_run(run_dir)
    frames = list(run.frames())
    with RodRenderer(run_style(frames, "twist", run.scene, camera="follow"), (W, H)) as r:
        first_follow = r.render(frames[0])
    with RodRenderer(run_style(frames, "twist", run.scene), (W, H)) as r:
        first_fixed = r.render(frames[0])
    assert max(_rod_box_fraction(first_follow)) == pytest.approx(max(_rod_box_fraction(first_fixed)), abs=0.08)
    with pytest.raises(Exception):
        run_style(frames, "twist", run.scene, camera="orbit")
    assert main(["render", str(run_dir), "--frame", "0", "--camera", "orbit"]) == 2


def test_colour_bar_title_names_the_field_and_its_unit(tmp_path):
    from taichirod.render import colorbar_title, field_display

    run_dir = _shrinking_ring(tmp_path / "run")
    run = load_run(run_dir)
    frames = list(run.frames())
    titles = {f: colorbar_title(run_style(frames, f, run.scene)) for f in ("twist", "tension", "curvature", "speed")}
    assert titles == {"twist": "twist density (rad/length unit)", "tension": "tension (force unit)",
                      "curvature": "curvature (1/length unit)", "speed": "speed (length/time unit)"}
    # a [physical] scene (the DNA minicircle: ℓ = 18.2 nm): SI units with a prefix
    import taichirod as tr

    units = tr.load_scene(ROOT / "scenes" / "dna_minicircle.toml").units
    scale, title = field_display("twist", units, peak=1.0)
    assert title == "twist density (rad/nm)" and scale == pytest.approx(1e-9 / units.length_m)
    scale, title = field_display("tension", units, peak=1.0)
    assert title == "tension (pN)" and scale == pytest.approx(units.energy_length_Jm / units.length_m ** 2 * 1e12)
    assert field_display("curvature", units, peak=1.0)[1] == "curvature (1/nm)"
    assert field_display("speed", units, peak=1.0)[1] == "speed (mm/s)"


def test_physical_scene_frames_are_labelled_with_physical_time(tmp_path):
    import taichirod as tr
    from taichirod.render import colorbar_title, time_label

    scene = tr.load_scene(ROOT / "scenes" / "dna_minicircle.toml")
    units = scene.units
    tau = units.time_s                                     # 0.567 µs
    assert time_label(1.5) == "t = 1.5"                    # model units
    assert time_label(scene.run.t_end, units) == "t = 5 µs"
    assert time_label(0.5, units) == f"t = {0.5 * tau * 1e9:.4g} ns"           # 283.4 ns
    assert time_label(0.5, units, (1e-6, "µs")) == f"t = {0.5 * tau * 1e6:.4g} µs"
    # a run folder of that scene: the renderer's labels use one unit for the run, and the colour bar SI
    run_dir = _shrinking_ring(tmp_path / "run", scene.to_toml(), name=scene.name)
    run = load_run(run_dir)
    frames = list(run.frames())
    style = run_style(frames, "twist", run.scene)
    assert style.units is not None and style.units.time_s == pytest.approx(tau)
    assert style.time_unit[1] == "µs" or style.time_unit[1] == "ns"
    label = time_label(frames[-1].t, style.units, style.time_unit)
    assert label.endswith(" " + style.time_unit[1]) and label.startswith("t = ")
    assert colorbar_title(style) == "twist density (rad/nm)"
    # the colour range is shown in those units: peak 5 rad/ℓ = 5/18.2 rad/nm
    assert style.clim[1] == pytest.approx(5.0 * 1e-9 / units.length_m)
    with RodRenderer(style, (W, H)) as r:                    # and it renders
        img = r.render(frames[-1])
    assert np.any(_rod_region(img) != 255)


def test_default_panel_size_is_large_enough():
    from taichirod.render import DEFAULT_PANEL_SIZE

    assert DEFAULT_PANEL_SIZE[0] >= 500 and DEFAULT_PANEL_SIZE[1] >= 400


def _ring_run(folder: Path, scene_toml: str | None, radius: float = 1.0) -> Path:
    from taichirod.output import OutputWriter

    w = OutputWriter(folder, "ring", closed=True)
    if scene_toml is not None:
        w.write_scene(scene_toml)
    n = 96
    s = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    for t in (0.0, 1.0):
        x = np.c_[radius * np.cos(s), radius * np.sin(s), np.zeros(n)]
        w.write_frame({"t": t, "x": x, "v": np.zeros((n, 3)), "omega": np.ones(n), "tension": np.zeros(n),
                       "curvature": np.full(n, 1.0 / radius), "spin": np.zeros(n)})
    w.close()
    return folder


@pytest.mark.parametrize("physical", [False, True])
def test_scale_bar_measures_the_rod(tmp_path, physical):
    # A flat ring of radius 1 (model units) seen from the top: its drawn diameter 2(1 + r), r the
    # tube radius, against the scale bar's pixels and the length its label names, within 3 %. A
    # [physical] scene (the DNA minicircle's units, ℓ = 18.18 nm) labels the bar in nm; a
    # nondimensional one in length units.
    import taichirod as tr
    from taichirod.render import scale_bar

    toml = tr.load_scene(ROOT / "scenes" / "dna_minicircle.toml").to_toml() if physical else None
    run = load_run(_ring_run(tmp_path / "run", toml))
    frames = list(run.frames())
    style = run_style(frames, "twist", run.scene, view="top")
    size = (640, 480)
    with RodRenderer(style, size) as r:
        img = r.render(frames[-1])
        length, px, label = r._bar
        x0, x1, y0, y1 = r._bar_geometry()
        ppu = r._pixels_per_unit()
    assert label == scale_bar(ppu, size[0], style.units)[2]
    if physical:
        ell_nm = style.units.length_m * 1e9
        value, unit = label.split()
        assert unit == "nm" and float(value) == pytest.approx(length * ell_nm)
        assert float(value) in (1.0, 2.0, 5.0, 10.0, 20.0, 50.0)
    else:
        assert label.endswith("length units") or label.endswith("length unit")
    # the bar: black pixels along its row, as long as it says
    row = img[y1 - 1, :, :]
    dark = np.nonzero(np.all(row < 40, axis=1))[0]
    assert dark.min() == x0 and abs((dark.max() + 1 - x0) - px) <= 1.0
    assert 0.4 * 0.15 * size[0] <= px <= 0.15 * size[0] + 1      # a round length: 1, 2, 5 × 10^k
    # the ring's drawn diameter in bar lengths is its diameter in the bar's units (the ring ends
    # left of the colour bar's title)
    rod = img[int(0.12 * size[1]):, : int(0.76 * size[0])]
    xs = np.nonzero(np.any(np.any(rod != 255, axis=2), axis=0))[0]
    drawn = (np.ptp(xs) + 1) / px * length
    expect = 2.0 * (1.0 + style.radius)
    print(f"physical={physical}: bar {label} = {px:.1f} px; ring {drawn:.4f} against {expect:.4f} model units")
    assert abs(drawn / expect - 1.0) < 0.03
