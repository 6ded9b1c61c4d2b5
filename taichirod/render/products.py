"""The files `taichirod render` writes: a single frame, a panel of snapshots at chosen times and a
movie (mp4 or gif), each written under a temporary name and renamed; and their arguments' checks."""

from __future__ import annotations

import importlib.util
import math
import os
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..errors import UserError
from ..results import FIELDS, Frame, Run, load_run
from .draw import RodRenderer
from .style import BAR_DELAY, DEFAULT_PANEL_SIZE, DEFAULT_SIZE, positive_number, run_style


def nearest_frames(times: np.ndarray, wanted) -> list[int]:
    """Index of the frame nearest to each wanted time (ties -> the earlier frame)."""
    times = np.asarray(times, dtype=float)
    return [int(np.argmin(np.abs(times - float(t)))) for t in wanted]



def _arrays_for(field_name: str) -> list[str]:
    return [FIELDS[field_name][0]]


def _load_all(run: Run, field_name: str, progress: bool = False) -> list[Frame]:
    """Every frame of the run with the field's array (the camera and colour range span them all)."""
    return list(_progress(run.frames(_arrays_for(field_name)), progress, desc="read frames", total=len(run)))


def movie_requirements() -> None:
    """Raise UserError (one line) unless pyvista, imageio and imageio-ffmpeg can be imported.

    Only looks the packages up (nothing is imported), so `taichirod run --render` can refuse before
    it starts a run whose movie it could not make."""
    for mod, what in (("pyvista", "rendering needs pyvista"), ("imageio", "movies need imageio"),
                      ("imageio_ffmpeg", "mp4 movies need imageio-ffmpeg")):
        try:
            found = sys.modules[mod] is not None if mod in sys.modules else importlib.util.find_spec(mod) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            raise UserError(f"--render: {what}: pip install 'taichirod[render]' (or run without --render)")


def panel_time_range(run: Run) -> tuple[float, float]:
    """Times --panel accepts: from half an output interval before the first frame to half one after
    the last (the interval: run.output_interval of OUT/scene.toml, else the median frame spacing)."""
    half = 0.5 * panel_interval(run)
    return float(run.times[0]) - half, float(run.times[-1]) + half


def panel_interval(run: Run) -> float:
    """The run's frame interval: run.output_interval of OUT/scene.toml, else the median frame spacing."""
    times = run.times
    r = run.scene.get("run") if isinstance(run.scene.get("run"), dict) else {}
    dt = r.get("output_interval")
    if not positive_number(dt):
        dt = float(np.median(np.diff(times))) if len(times) > 1 else 0.0
    return float(dt)


def panel_warning(run: Run, times, idx) -> str | None:
    """One line saying which frames --panel uses, when the request is not what it gets: a requested
    time with no frame within half a frame interval, or two requested times on the same frame
    (e.g. --panel 0.4,0.55,0.75 on frames every 0.5: three panels of t = 0.5). None otherwise."""
    times = [float(t) for t in times]
    half = 0.5 * panel_interval(run)
    tol = 1e-9 * max(1.0, *(abs(t) for t in times))
    far = [t for t, k in zip(times, idx) if abs(float(run.times[k]) - t) > half + tol]
    groups: dict[int, list] = {}
    for t, k in zip(times, idx):
        groups.setdefault(k, []).append(t)
    shared = [ts for ts in groups.values() if len(ts) > 1]
    if not far and not shared:
        return None
    used = ", ".join(f"{t:g} -> {float(run.times[k]):.6g}" for t, k in zip(times, idx))
    why = []
    if far:
        why.append(f"no frame within half a frame interval ({half:g}) of t = {', '.join(f'{t:g}' for t in far)}")
    for ts in shared:
        why.append(f"t = {', '.join(f'{t:g}' for t in ts)} share one frame")
    return (f"taichirod: warning: --panel: {'; '.join(why)} (frames every {2 * half:g}); "
            f"frame times used: {used}")


def check_panel_times(run: Run, times) -> None:
    lo, hi = panel_time_range(run)
    tol = 1e-9 * max(1.0, abs(lo), abs(hi))
    bad = [t for t in times if not lo - tol <= float(t) <= hi + tol]
    if bad:
        raise UserError(f"--panel {bad[0]:g}: outside the run's time range; valid times are {lo:g}..{hi:g} "
                        f"(frames at t = {run.times[0]:g}..{run.times[-1]:g})")


def frame_index(run: Run, k: int) -> int:
    """--frame K as an index 0..n-1 (negative K counts from the end)."""
    n = len(run)
    if not -n <= k < n:
        raise UserError(f"--frame {k}: the run has {n} frames (0..{n - 1}, or negative from the end)")
    return k % n


def refuse_existing_file(path: Path, force: bool) -> None:
    """Raise (changing nothing) if an output file is already there, unless `force` lets it be replaced."""
    path = Path(path)
    if path.is_dir():
        raise UserError(f"output file {path} exists and is a folder")
    if os.path.lexists(path) and not force:
        raise UserError(f"output file {path} exists: pass --force to overwrite it")


def render_frame(out, k: int, field_name: str = "twist", size=DEFAULT_SIZE, path=None, radius=None,
                 view="oblique", run: Run | None = None, frames=None, progress: bool = True,
                 camera: str = "run") -> Path:
    run = run or load_run(out)
    k = frame_index(run, k)
    frames = frames if frames is not None else _load_all(run, field_name, progress)
    style = run_style(frames, field_name, run.scene, radius, view, camera)
    r = RodRenderer(style, size)
    try:
        img = r.render(frames[k])
    finally:
        r.close()
    path = Path(path) if path else run.out / f"frame_{k:05d}.png"
    _write_png(path, img)
    return path


def render_panel(out, times, field_name: str = "twist", size=DEFAULT_PANEL_SIZE, cols: int | None = None,
                 path=None, radius=None, view="oblique", run: Run | None = None, frames=None,
                 progress: bool = True, camera: str = "run") -> Path:
    run = run or load_run(out)
    times = list(times)
    if not times:
        raise UserError("--panel: give at least one time, e.g. --panel 0,1,2.5")
    check_panel_times(run, times)
    idx = nearest_frames(run.times, times)
    warning = panel_warning(run, times, idx)
    if warning is not None:
        print(warning, file=sys.stderr)
    frames = frames if frames is not None else _load_all(run, field_name, progress)
    style = run_style(frames, field_name, run.scene, radius, view, camera)
    n = len(idx)
    cols = cols or math.ceil(math.sqrt(n))
    if cols < 1:
        raise UserError("--cols must be at least 1")
    rows = math.ceil(n / cols)
    w, h = size
    r = RodRenderer(style, size, colorbar=False)
    try:
        tiles = [r.render(frames[k]) for k in _progress(idx, progress, desc="render panel")]
        strip = r.colorbar_strip(cols * w, max(70, h // 4))
    finally:
        r.close()
    grid = np.full((rows * h, cols * w, 3), 255, np.uint8)
    for i, tile in enumerate(tiles):
        rr, cc = divmod(i, cols)
        grid[rr * h:(rr + 1) * h, cc * w:(cc + 1) * w] = tile
    # thin separators between panels
    for rr in range(1, rows):
        grid[rr * h, :] = 200
    for cc in range(1, cols):
        grid[:, cc * w] = 200
    img = np.vstack([grid, strip])
    path = Path(path) if path else run.out / "panel.png"
    _write_png(path, img)
    return path


def render_movie(out, path=None, field_name: str = "twist", size=DEFAULT_SIZE, fps: float = 20.0, stride: int = 1,
                 radius=None, view="oblique", progress: bool = True, run: Run | None = None, frames=None,
                 camera: str = "run") -> Path:
    run = run or load_run(out)
    path = Path(path) if path else run.out / "movie.mp4"
    ext = path.suffix.lower()
    if ext not in (".mp4", ".gif"):
        raise UserError(f"--movie {path}: the file must end in .mp4 or .gif")
    if stride < 1:
        raise UserError("--stride must be at least 1")
    if not fps > 0:
        raise UserError("--fps must be positive")
    if ext == ".mp4" and (size[0] % 2 or size[1] % 2):
        raise UserError(f"--size {size[0]}x{size[1]}: an mp4 (yuv420p) needs an even width and height")
    frames = frames if frames is not None else _load_all(run, field_name, progress)
    style = run_style(frames, field_name, run.scene, radius, view, camera)
    chosen = list(range(0, len(frames), stride))
    iio2, iio3 = _imageio()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    r = RodRenderer(style, size)
    try:
        if ext == ".mp4":
            try:
                import imageio_ffmpeg  # noqa: F401
            except ImportError:
                raise UserError("mp4 movies need imageio-ffmpeg: pip install imageio-ffmpeg (or use a .gif)") from None
            writer = iio2.get_writer(tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264", quality=8,
                                     pixelformat="yuv420p", macro_block_size=1,
                                     ffmpeg_log_level="error")
            write = writer.append_data
        else:
            writer = iio3.imopen(tmp, "w", plugin="pillow")
            duration = int(round(1000.0 / fps))

            def write(img):  # quantised per frame to 8-bit palette: a GIF frame holds 1 byte/pixel in memory
                writer.write(img, is_batch=False, duration=duration, loop=0, bits=8)
        try:
            for k in _progress(chosen, progress, desc=f"render {path.name}", delay=0.0):
                write(r.render(frames[k]))
        finally:
            writer.close()
        os.replace(tmp, path)
    finally:
        r.close()
        if tmp.exists():
            tmp.unlink()
    return path


def _progress(items, enabled: bool, desc: str, total: int | None = None, delay: float = BAR_DELAY):
    """A tqdm bar on stderr (looked up at call time, so redirections apply), or the items as they are.

    None for fewer than two items. The bar is left at 100% when done (leave=False only blanks it out,
    and a log file keeps every state drawn: just "0%" for work quicker than tqdm's refresh interval).
    With delay > 0 it is first drawn after that many seconds, at a count above 0, and quicker work
    prints nothing."""
    n = len(items) if total is None else total
    if not enabled or n < 2:
        return items
    return tqdm(items, desc=desc, unit="frame", file=sys.stderr, leave=True, total=n, delay=delay)


def _imageio():
    """imageio's v2 and v3 interfaces (imported on first use: `taichirod --help` stays fast)."""
    try:
        import imageio.v2 as iio2
        import imageio.v3 as iio3
    except ImportError:
        raise UserError("movies need imageio: pip install 'taichirod[render]'") from None
    return iio2, iio3


def _write_png(path: Path, img: np.ndarray) -> None:
    _, iio3 = _imageio()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}.png")
    iio3.imwrite(tmp, img, extension=".png")
    os.replace(tmp, path)


# --------------------------------------------------------------------------- CLI


def parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UserError(f"--size: expected WIDTHxHEIGHT, e.g. 800x600, got {text!r}") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise UserError(f"--size {text}: width and height must be within 16..8192 pixels")
    return w, h


def parse_times(text: str) -> list[float]:
    try:
        ts = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UserError(f"--panel: expected comma-separated times, e.g. 0,0.4,0.55, got {text!r}") from None
    if not ts or not all(math.isfinite(t) for t in ts):
        raise UserError(f"--panel: expected comma-separated times, e.g. 0,0.4,0.55, got {text!r}")
    return ts
