"""`taichirod render OUT`: offscreen pyvista pictures of a run, from its output folder alone.

The rod is drawn as a tube around the centreline stored in the VTU frames,
coloured by one field:

    twist     -> point data `twist_density` (ω)
    tension   -> point data `tension`
    curvature -> point data `curvature`
    speed     -> |`velocity`|

The colour bar names the field and its unit: model units (rad/length unit,
...), or for a scene with a [physical] section SI units with a prefix
(twist density in rad/nm, tension in pN, ...), whose frames are labelled
with the physical time (t = 2.5 µs) instead of the model time.

What stays fixed over the whole run, so frames can be compared and a movie
does not flicker:
  * the colour range (min..max of the field over every frame; a signed field
    (twist, tension) whose negative and positive parts both reach 2% of its
    peak gets a symmetric range -M..M and a diverging map, else viridis),
  * the camera (framing the bounding box of every frame, grown by the tube
    radius; a fixed oblique, top or side view); `--camera follow` fits each
    frame to its own rod instead (a rod that shrinks into a tangle, like the
    plasmid, then fills the picture to the end),
  * the tube radius: `--radius`, else the filament radius `contact.radius`
    from OUT/scene.toml when that scene has a [contact] section with
    `enabled = true` ("auto" = 2.5 edge lengths at t = 0, as the scene
    resolves it), else 1% of the diagonal of the bounding box of all frames.

A closed rod's tube is one welded ring of rings (`closed_tube`): no seam at
node 0, where the rod closes. An open rod's tube is capped at both ends.

Outputs (defaults inside OUT): a movie (`--movie [FILE.mp4|FILE.gif]`, mp4
through imageio-ffmpeg/libx264, gif through imageio's pillow plugin), a
single frame (`--frame K` -> OUT/frame_KKKKK.png) and a panel of snapshots
at chosen times, the nearest frame to each (`--panel t1,t2,...` ->
OUT/panel.png, each panel labelled "t = ..."), like the paper's Figs. 4, 5
and 8; one warning line on stderr names the frame times used when two
requested times fall on the same frame or one has no frame within half a
frame interval. With none of these options a movie OUT/movie.mp4 is written.
`--output FILE.png` names the frame's or the panel's file. An existing
output file is refused (exit code 2, nothing written) unless `--force`, as
`taichirod run` refuses an existing output folder; files are written under
a temporary name and renamed, so a reader never sees half a file.

Progress bars on stderr (`--quiet` turns them off) end at 100% and stay. The
movie's bar is shown from its start; reading the frames (every one is read:
the camera and the colour range span the whole run) and a panel's snapshots
get a bar only once they have taken BAR_DELAY seconds, so a single frame or
a panel of a short run prints none.

Rendering is deterministic: no multisampling / FXAA / depth peeling, and one
fixed theme (not pyvista's global theme), so the same frame rendered twice
gives identical pixels (the tests check it).

Nothing here imports pyvista, imageio or meshio at module import time, so
`taichirod --help` stays fast; `load_run` (shared with `plots`) reads the
folder with meshio only.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import UserError

FIELDS = {
    # name: (VTU point array, colour-bar title, signed)
    "twist": ("twist_density", "twist density", True),
    "tension": ("tension", "tension", True),
    "curvature": ("curvature", "curvature", False),
    "speed": ("velocity", "speed", False),
}
# the colour bar's unit: in model units (the scene's length unit, C = 1 and its time unit), and the
# SI base unit of a [physical] scene (the values are shown converted, with a prefix chosen per run)
MODEL_UNITS = {"twist": "rad/length unit", "tension": "force unit", "curvature": "1/length unit",
               "speed": "length/time unit"}
SI_UNITS = {"twist": "rad/m", "tension": "N", "curvature": "1/m", "speed": "m/s"}
CAMERAS = ("run", "follow")
VIEWS = {
    # camera direction (from the focal point towards the eye) and view-up
    "oblique": ((0.5, -1.0, 0.8), (0.0, 0.0, 1.0)),
    "top": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    "side": ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
}
DEFAULT_SIZE = (800, 600)
DEFAULT_PANEL_SIZE = (560, 480)      # per panel: a 4-column panel is 2240 px wide
RADIUS_FRACTION = 0.01
BACKGROUND = "white"
FOREGROUND = "black"
VIEW_ANGLE = 30.0  # degrees (VTK's default)
SIGNED_FRACTION = 0.02  # a signed field gets a symmetric diverging map when both signs reach 2% of the peak
BAR_DELAY = 1.0  # s: quick work (reading a short run, a panel's few snapshots) shows no progress bar


# --------------------------------------------------------------------------- reading


@dataclass
class Frame:
    t: float
    points: np.ndarray          # (n, 3)
    closed: bool
    point_data: dict = field(default_factory=dict)

    def scalar(self, name: str) -> np.ndarray:
        """Point field for a FIELDS key (speed = |velocity|)."""
        array = FIELDS[name][0]
        v = self.point_data[array]
        return np.linalg.norm(v, axis=1) if name == "speed" else np.asarray(v, dtype=float).reshape(-1)

    def arclength(self) -> np.ndarray:
        """s at every node (from node 0), and for a closed rod one more entry: L, back at node 0."""
        x = self.points
        if self.closed:
            x = np.vstack([x, x[:1]])
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(x, axis=0), axis=1))])


@dataclass
class Run:
    out: Path
    pvd: Path
    times: np.ndarray
    files: list
    scene: dict

    def __len__(self) -> int:
        return len(self.files)

    def frame(self, k: int, arrays=None) -> Frame:
        return read_frame(self.out / self.files[k], self.times[k], arrays)

    def frames(self, arrays=None, indices=None):
        for k in (range(len(self)) if indices is None else indices):
            yield self.frame(k, arrays)


def load_run(out) -> Run:
    """Open an output folder: its PVD index (times + frame files) and scene.toml (optional).

    Raises UserError (one line) when OUT is not a readable output folder."""
    from .output import read_pvd

    out = Path(out)
    if not out.exists():
        raise UserError(f"{out}: no such output folder")
    if not out.is_dir():
        raise UserError(f"{out}: not a folder (expected a taichirod output folder)")
    scene = _read_scene(out)
    pvds = sorted(out.glob("*.pvd"))
    name = scene.get("name")
    if name and (out / f"{name}.pvd").exists():
        pvd = out / f"{name}.pvd"
    elif len(pvds) == 1:
        pvd = pvds[0]
    elif not pvds:
        raise UserError(f"{out}: not a taichirod output folder (no <name>.pvd index)")
    else:
        raise UserError(f"{out}: several .pvd indexes and no scene.toml name to choose one")
    try:
        entries = read_pvd(pvd)
    except Exception as exc:  # noqa: BLE001 - any parse failure is the user's broken folder
        raise UserError(f"{pvd}: cannot read the PVD index ({_one_line(exc)})") from None
    if not entries:
        raise UserError(f"{pvd}: the PVD index lists no frames")
    missing = [f for _, f in entries if not (out / f).is_file()]
    if missing:
        raise UserError(f"{out}: {len(missing)} frame file(s) listed in {pvd.name} are missing, e.g. {missing[0]}")
    times = np.array([t for t, _ in entries], dtype=float)
    return Run(out=out, pvd=pvd, times=times, files=[f for _, f in entries], scene=scene)


def read_frame(path: Path, t: float, arrays=None) -> Frame:
    import meshio

    try:
        mesh = meshio.read(path)
    except Exception as exc:  # noqa: BLE001
        raise UserError(f"{path}: cannot read the VTU frame ({_one_line(exc)})") from None
    points = np.asarray(mesh.points, dtype=float)
    if points.ndim != 2 or points.shape[0] < 2:
        raise UserError(f"{path}: a frame needs at least 2 points")
    n_lines = sum(len(c.data) for c in mesh.cells if c.type == "line")
    closed = n_lines == len(points) and len(points) > 2
    wanted = list(mesh.point_data) if arrays is None else list(arrays)
    pd = {}
    for a in wanted:
        if a not in mesh.point_data:
            raise UserError(f"{path}: point data {a!r} missing (has {', '.join(mesh.point_data) or 'none'})")
        pd[a] = np.asarray(mesh.point_data[a], dtype=float)
    return Frame(t=float(t), points=points, closed=closed, point_data=pd)


def _read_scene(out: Path) -> dict:
    p = out / "scene.toml"
    if not p.is_file():
        return {}
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"{p}: not valid TOML ({_one_line(exc)})") from None


def _one_line(exc: BaseException) -> str:
    s = str(exc).strip().splitlines()
    return (s[0] if s else type(exc).__name__)[:200]


def contact_radius(scene: dict, first: Frame | None = None) -> float | None:
    """The filament radius a of a scene with [contact] enabled = true, else None (read defensively).

    `radius = "auto"` means 2.5 edge lengths at t = 0 (as the scene resolves it): from [rod] length,
    nodes and topology, or else from the first frame's mean edge length."""
    c = scene.get("contact")
    if not isinstance(c, dict) or c.get("enabled") is not True:
        return None
    r = c.get("radius", "auto")
    if _positive(r):
        return float(r)
    if r != "auto":
        return None
    rod = scene.get("rod") if isinstance(scene.get("rod"), dict) else {}
    length, nodes = rod.get("length"), rod.get("nodes")
    if _positive(length) and isinstance(nodes, int) and nodes >= 2:
        n_edges = nodes if rod.get("topology") == "closed" else nodes - 1
        return 2.5 * float(length) / n_edges
    if first is not None:
        s = first.arclength()
        return 2.5 * float(s[-1]) / (len(s) - 1)
    return None


def _positive(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0


# --------------------------------------------------------------------------- run-wide settings


@dataclass
class Style:
    field: str
    clim: tuple
    cmap: str
    radius: float
    bounds: np.ndarray          # (3, 2) min/max per axis, tube radius included
    view: str = "oblique"
    n_sides: int = 20
    camera: str = "run"         # "run": framing every frame's bounding box; "follow": each frame's own
    scale: float = 1.0          # shown value = scale × the VTU field (a [physical] scene: SI with a prefix)
    title: str = ""             # the colour bar's title, with its unit
    units: object = None        # units.Units of a [physical] scene, or None
    time_unit: tuple = (1.0, "")  # (seconds per shown unit, its name) of a [physical] scene's time label

    def values(self, frame: "Frame") -> np.ndarray:
        v = frame.scalar(self.field)
        return v * self.scale if self.scale != 1.0 else v


def nearest_frames(times: np.ndarray, wanted) -> list[int]:
    """Index of the frame nearest to each wanted time (ties -> the earlier frame)."""
    times = np.asarray(times, dtype=float)
    return [int(np.argmin(np.abs(times - float(t)))) for t in wanted]


def scene_units(scene: dict):
    """The `units.Units` of a run's scene.toml with a [physical] section, else None (read defensively:
    a scene.toml that does not convert draws in model units)."""
    import copy

    if not isinstance(scene, dict) or not isinstance(scene.get("physical"), dict):
        return None
    from .units import convert

    try:
        return convert(copy.deepcopy(scene))
    except Exception:  # noqa: BLE001 - a broken or foreign scene.toml: model units
        return None


SI_PREFIXES = ((1e3, "k"), (1.0, ""), (1e-3, "m"), (1e-6, "µ"), (1e-9, "n"), (1e-12, "p"), (1e-15, "f"))


def si_prefix(x: float) -> tuple[float, str]:
    """(factor, prefix) with 1 <= |x|/factor < 1000 (k down to f; 1 for 0 or non-finite x)."""
    x = abs(float(x))
    if not (math.isfinite(x) and x > 0):
        return 1.0, ""
    for f, p in SI_PREFIXES:
        if x >= f * (1 - 1e-12):
            return f, p
    return SI_PREFIXES[-1]


def field_display(field_name: str, units, peak: float = 1.0) -> tuple[float, str]:
    """(scale, colour-bar title) of a field: the name and its unit; a [physical] scene's values in SI
    (twist density in rad/m, tension in N, curvature in 1/m, speed in m/s), the prefix chosen so that
    the run's peak |value| `peak` (in model units) reads 1..1000 (e.g. rad/nm is 1e9 rad/m: "rad/nm")."""
    name = FIELDS[field_name][1]
    if units is None:
        return 1.0, f"{name} ({MODEL_UNITS[field_name]})"
    ell, tau, c = units.length_m, units.time_s, units.energy_length_Jm
    si = {"twist": 1.0 / ell, "tension": c / ell ** 2, "curvature": 1.0 / ell, "speed": ell / tau}[field_name]
    unit = SI_UNITS[field_name]
    if field_name in ("twist", "curvature"):           # per length: the prefix goes on the length
        f, p = si_prefix(1.0 / (abs(peak) * si) if peak else ell)
        return si * f, f"{name} ({unit.replace('/m', f'/{p}m')})"
    f, p = si_prefix(abs(peak) * si if peak else si)
    return si / f, f"{name} ({p}{unit})"


def time_label(t: float, units=None, time_unit: tuple | None = None) -> str:
    """The time shown on a frame: model time `t = 1.5`; a [physical] scene (`units`) its physical
    time in seconds, `t = 2.5 µs` (time_unit = (seconds per shown unit, name): one unit for a whole
    run, so the label does not change prefix mid-movie; default from t itself)."""
    if units is None:
        return f"t = {t:.4g}"
    seconds = float(t) * units.time_s
    f, name = time_unit if time_unit is not None else (lambda fp: (fp[0], f"{fp[1]}s"))(si_prefix(seconds))
    return f"t = {seconds / f:.4g} {name}"


def run_style(frames: list[Frame], field_name: str, scene: dict, radius: float | None = None,
              view: str = "oblique", camera: str = "run") -> Style:
    lo = np.min([f.points.min(axis=0) for f in frames], axis=0)
    hi = np.max([f.points.max(axis=0) for f in frames], axis=0)
    if camera not in CAMERAS:
        raise UserError(f"--camera {camera}: expected one of {', '.join(CAMERAS)}")
    if radius is not None and not _positive(radius):
        raise UserError(f"--radius {radius}: expected a positive number")
    if radius is None:
        radius = contact_radius(scene, frames[0])
    if radius is None:
        diag = float(np.linalg.norm(hi - lo))
        radius = RADIUS_FRACTION * diag if diag > 0 else 0.01
    values = np.concatenate([f.scalar(field_name) for f in frames])
    values = values[np.isfinite(values)]
    vmin, vmax = (float(values.min()), float(values.max())) if values.size else (0.0, 1.0)
    signed = FIELDS[field_name][2]
    if signed and vmin < 0.0 < vmax and min(-vmin, vmax) >= SIGNED_FRACTION * max(-vmin, vmax):
        m = max(-vmin, vmax)
        vmin, vmax, cmap = -m, m, "coolwarm"
    else:
        cmap = "viridis"
    if not vmax > vmin:
        pad = max(abs(vmax), 1.0) * 1e-6
        vmin, vmax = vmin - pad, vmax + pad
    bounds = np.stack([lo - radius, hi + radius], axis=1)
    units = scene_units(scene)
    scale, title = field_display(field_name, units, max(abs(vmin), abs(vmax)))
    time_unit = (1.0, "")
    if units is not None:
        f, p = si_prefix(max(abs(f.t) for f in frames) * units.time_s)
        time_unit = (f, f"{p}s")
    return Style(field=field_name, clim=(vmin * scale, vmax * scale), cmap=cmap, radius=float(radius), bounds=bounds,
                 view=view, camera=camera, scale=scale, title=title, units=units, time_unit=time_unit)


def frame_bounds(frame: Frame, radius: float) -> np.ndarray:
    """(3, 2) min/max per axis of one frame, grown by the tube radius (`--camera follow`)."""
    return np.stack([frame.points.min(axis=0) - radius, frame.points.max(axis=0) + radius], axis=1)


# --------------------------------------------------------------------------- pyvista


def _pyvista():
    if not os.environ.get("DISPLAY") and "VTK_DEFAULT_OPENGL_WINDOW" not in os.environ and _has_egl():
        # headless: go straight to EGL instead of VTK trying (and warning about) X first; without
        # libEGL, VTK's own fallback chain (X, EGL, OSMesa) is left alone
        os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkEGLRenderWindow"
    try:
        import pyvista as pv
    except ImportError:
        raise UserError("rendering needs pyvista: pip install 'taichirod[render]'") from None
    pv.OFF_SCREEN = True
    return pv


def _has_egl() -> bool:
    import ctypes

    try:
        ctypes.CDLL("libEGL.so.1")
    except OSError:
        return False
    return True


def _theme(pv):
    theme = pv.themes.Theme()
    theme.background = BACKGROUND
    theme.font.color = FOREGROUND
    theme.font.family = "arial"
    theme.multi_samples = 0
    theme.anti_aliasing = None
    theme.smooth_shading = True
    theme.depth_peeling.enabled = False
    theme.show_scalar_bar = False
    return theme


def rod_tube(pv, frame: Frame, style: Style):
    """The tube surface drawn for a frame, with point data "value" (the field) active.

    An open rod: pyvista's tube filter, capped at both ends. A closed rod: `closed_tube`, a periodic
    surface with no boundary (the filter would treat node 0 as two open ends: a seam there)."""
    values = style.values(frame)
    if frame.closed:
        tube = closed_tube(pv, frame.points, values, style.radius, style.n_sides)
    else:
        n = len(frame.points)
        line = pv.PolyData(frame.points.copy(), lines=np.array([n] + list(range(n))))
        line.point_data["value"] = values
        tube = line.tube(radius=style.radius, n_sides=style.n_sides, capping=True, scalars=None)
    tube.set_active_scalars("value")
    return tube


def closed_tube(pv, x: np.ndarray, values: np.ndarray, radius: float, n_sides: int):
    """A tube around a closed centreline x (n, 3), welded into one ring of rings.

    Ring i has `n_sides` vertices in the plane normal to the tangent at node i, placed by a frame
    parallel-transported around the loop; the transport's holonomy (the angle by which the frame comes
    back rotated to node 0) is undone evenly along the arclength, so the frame is periodic and ring n-1
    joins ring 0 vertex for vertex. Quads join ring i to ring i+1 (mod n), facing outwards."""
    x = np.asarray(x, dtype=float)
    n, m = len(x), int(n_sides)
    t = np.roll(x, -1, axis=0) - np.roll(x, 1, axis=0)        # central differences: node tangents
    t = _unit_rows(t, np.roll(x, -1, axis=0) - x)
    # minimal rotations taking t_i to t_(i+1) (Rodrigues); for opposite tangents (a cusp) the
    # identity, since a vector normal to t_i is then normal to t_(i+1) too
    a, b = t, np.roll(t, -1, axis=0)
    v, c = np.cross(a, b), np.einsum("ij,ij->i", a, b)
    k = np.zeros((n, 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    k -= k.transpose(0, 2, 1)
    ok = 1.0 + c > 1e-12
    rot = np.where(ok[:, None, None], c[:, None, None] * np.eye(3) + k
                   + v[:, :, None] * v[:, None, :] / np.where(ok, 1.0 + c, 1.0)[:, None, None], np.eye(3))
    d = np.empty((n + 1, 3))
    d[0] = _normal_to(t[0])
    for i in range(n):                                         # sequential: each step rotates the last
        d[i + 1] = rot[i] @ d[i]
    tn = np.vstack([t, t[:1]])
    d -= tn * np.einsum("ij,ij->i", d, tn)[:, None]           # re-orthogonalise (rounding only)
    d /= np.linalg.norm(d, axis=1)[:, None]
    holonomy = math.atan2(float(t[0] @ np.cross(d[0], d[n])), float(d[0] @ d[n]))
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(np.vstack([x, x[:1]]), axis=0), axis=1))])
    beta = -holonomy * s[:n] / s[n] if s[n] > 0 else np.zeros(n)
    d1 = d[:n] * np.cos(beta)[:, None] + np.cross(t, d[:n]) * np.sin(beta)[:, None]
    d2 = np.cross(t, d1)
    theta = 2.0 * np.pi * np.arange(m) / m
    pts = (x[:, None, :] + radius * (np.cos(theta)[None, :, None] * d1[:, None, :]
                                     + np.sin(theta)[None, :, None] * d2[:, None, :])).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    i1, j1 = (i + 1) % n, (j + 1) % m
    # (i, j) -> (i, j+1) -> (i+1, j+1) -> (i+1, j): counter-clockwise seen from outside
    quads = np.stack([i * m + j, i * m + j1, i1 * m + j1, i1 * m + j], axis=-1).reshape(-1, 4)
    faces = np.hstack([np.full((len(quads), 1), 4), quads]).ravel()
    tube = pv.PolyData(pts, faces=faces)
    tube.point_data["value"] = np.repeat(np.asarray(values, dtype=float).reshape(-1), m)
    return tube


def _unit_rows(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Rows of v normalised; a zero row takes the fallback's direction (else the x axis)."""
    v = np.where((np.linalg.norm(v, axis=1) > 0)[:, None], v, fallback)
    v = np.where((np.linalg.norm(v, axis=1) > 0)[:, None], v, np.array([1.0, 0.0, 0.0]))
    return v / np.linalg.norm(v, axis=1)[:, None]


def _normal_to(t: np.ndarray) -> np.ndarray:
    """A unit vector normal to the unit vector t (from the axis least aligned with it)."""
    e = np.zeros(3)
    e[int(np.argmin(np.abs(t)))] = 1.0
    u = e - t * float(e @ t)
    return u / np.linalg.norm(u)


class RodRenderer:
    """One offscreen window reused for every frame (the tube's data is swapped in place)."""

    def __init__(self, style: Style, size=DEFAULT_SIZE, colorbar: bool = True, font_size: int | None = None):
        pv = _pyvista()
        self.pv = pv
        self.style = style
        self.size = (int(size[0]), int(size[1]))
        self.plotter = pv.Plotter(off_screen=True, window_size=list(self.size), theme=_theme(pv),
                                  lighting="light kit")
        self.mesh = pv.PolyData()
        self._actor = None
        self._colorbar = colorbar
        self.font_size = font_size or max(8, round(min(self.size) / 45))
        self._text = None
        self._set_camera()

    # camera framing the bounding box of all frames (its 8 corners), or with --camera follow the
    # frame's own, leaving room for the colour bar
    def _set_camera(self, bounds=None):
        st = self.style
        bounds = st.bounds if bounds is None else bounds
        lo, hi = bounds[:, 0], bounds[:, 1]
        centre = 0.5 * (lo + hi)
        size = max(float(np.linalg.norm(hi - lo)), 1e-12)
        d, up = VIEWS[st.view]
        d = np.asarray(d, float) / np.linalg.norm(d)          # focal point -> eye
        up = np.asarray(up, float)
        up = up - d * np.dot(up, d)
        up /= np.linalg.norm(up)
        right = np.cross(up, d)                                # screen right (the camera looks along -d)
        w, h = self.size
        usable = 0.80 if self._colorbar else 0.94             # fraction of the width for the rod
        margin = 0.90                                          # fraction of the height for the rod
        tv = math.tan(math.radians(VIEW_ANGLE / 2)) * margin
        th = math.tan(math.radians(VIEW_ANGLE / 2)) * (w / h) * usable
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        rel = corners - centre
        cu, cr, cd = rel @ up, rel @ right, rel @ d
        # centre the projected box (parallel estimate), then back off until every corner is inside
        mid = centre + up * 0.5 * (cu.max() + cu.min()) + right * 0.5 * (cr.max() + cr.min())
        rel = corners - mid
        cu, cr, cd = rel @ up, rel @ right, rel @ d
        dist = float(max(np.max(np.abs(cu) / tv + cd), np.max(np.abs(cr) / th + cd), 1e-3 * size))
        # the rod sits in the middle of the part left of the colour bar
        shift = (1.0 - usable) * dist * math.tan(math.radians(VIEW_ANGLE / 2)) * (w / h)
        focal = mid + right * shift
        self.plotter.camera_position = [tuple(focal + d * dist), tuple(focal), tuple(up)]
        cam = self.plotter.camera
        cam.view_angle = VIEW_ANGLE
        near = max(dist - size, 1e-4 * dist)
        cam.clipping_range = (near, dist + size)

    def _ensure_actor(self):
        if self._actor is not None:
            return
        st = self.style
        kw = {}
        if self._colorbar:
            # the title on two lines (the field, its unit), its font small enough for the longer line to
            # fit the strip right of the rod (about 0.23 of the width, centred on the bar)
            title = colorbar_title(st).replace(" (", "\n(", 1)
            longest = max(len(line) for line in title.splitlines())
            title_fs = max(6, min(round(1.6 * self.font_size), int(0.23 * self.size[0] / (0.58 * longest))))
            kw["scalar_bar_args"] = dict(title=title, vertical=True, position_x=0.85,
                                         position_y=0.10, width=0.07, height=0.72, n_labels=5, fmt="%.3g",
                                         color=FOREGROUND, title_font_size=title_fs,
                                         label_font_size=round(1.4 * self.font_size))
        self._actor = self.plotter.add_mesh(self.mesh, scalars="value", clim=st.clim, cmap=st.cmap,
                                            smooth_shading=True, show_scalar_bar=self._colorbar,
                                            nan_color="grey", **kw)
        self._text = self.plotter.add_text("", position=(0.02, 0.91), viewport=True, font_size=self.font_size,
                                           color=FOREGROUND, name="time")

    def render(self, frame: Frame, label: str | None = None) -> np.ndarray:
        """RGB image (H, W, 3) uint8 of one frame."""
        tube = rod_tube(self.pv, frame, self.style)
        self.mesh.copy_from(tube)
        self.mesh.set_active_scalars("value")
        self._ensure_actor()
        self._text.SetInput(label if label is not None else time_label(frame.t, self.style.units,
                                                                        self.style.time_unit))
        # pyvista may reset the camera on the first render; keep ours
        self._set_camera(frame_bounds(frame, self.style.radius) if self.style.camera == "follow" else None)
        self.plotter.render()
        img = self.plotter.screenshot(None, return_img=True, transparent_background=False)
        return np.ascontiguousarray(np.asarray(img)[..., :3], dtype=np.uint8)

    def colorbar_strip(self, width: int, height: int) -> np.ndarray:
        """A horizontal colour bar alone (for panels), same colours and range."""
        pv = self.pv
        p = pv.Plotter(off_screen=True, window_size=[int(width), int(height)], theme=_theme(pv))
        st = self.style
        ref = pv.PolyData(np.zeros((2, 3)) + st.bounds[:, 0])
        ref.point_data["value"] = np.array(st.clim, float)
        fs = max(9, round(height / 6))
        p.add_mesh(ref, scalars="value", clim=st.clim, cmap=st.cmap, show_scalar_bar=True, opacity=0.0,
                   scalar_bar_args=dict(title=" ", vertical=False, position_x=0.25,
                                        position_y=0.1, width=0.6, height=0.8, n_labels=5, fmt="%.3g",
                                        color=FOREGROUND, title_font_size=fs, label_font_size=fs))
        # the field's name left of the bar (a title above it would collide with the middle label)
        text = p.add_text(colorbar_title(st).replace(" (", "\n(", 1), position=(0.02, 0.2), viewport=True,
                          font_size=self.font_size, color=FOREGROUND)
        p.render()
        # a narrow strip (one column): the bar starts right of the text, not under it
        box = [0.0] * 4
        text.GetBoundingBox(p.renderer, box)
        left = box[1] / float(width) + 0.03
        if left > 0.25:
            for bar in p.scalar_bars.values():
                bar.SetPosition(min(left, 0.6), 0.1)
                bar.SetWidth(max(0.3, 0.95 - min(left, 0.6)))
            p.render()
        img = np.array(p.screenshot(None, return_img=True, transparent_background=False))[..., :3]
        p.close()
        p.deep_clean()
        return np.ascontiguousarray(img, dtype=np.uint8)

    def close(self):
        """Close the window and drop every VTK reference now (not at interpreter shutdown, where
        pyvista's destructors print ignored exceptions)."""
        if self.plotter is not None:
            self.plotter.close()
            self.plotter.deep_clean()
        self.plotter = self._actor = self._text = self.mesh = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def colorbar_title(style: Style) -> str:
    """What the colour bar shows and its unit, e.g. "twist density (rad/length unit)"."""
    return style.title or field_display(style.field, style.units)[1]


# --------------------------------------------------------------------------- outputs


def _arrays_for(field_name: str) -> list[str]:
    return [FIELDS[field_name][0]]


def _load_all(run: Run, field_name: str, progress: bool = False) -> list[Frame]:
    """Every frame of the run with the field's array (the camera and colour range span them all)."""
    return list(_progress(run.frames(_arrays_for(field_name)), progress, desc="read frames", total=len(run)))


def movie_requirements() -> None:
    """Raise UserError (one line) unless pyvista, imageio and imageio-ffmpeg can be imported.

    Only looks the packages up (nothing is imported), so `taichirod run --render` can refuse before
    it starts a run whose movie it could not make."""
    import importlib.util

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
    if not _positive(dt):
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
    try:
        import imageio.v2 as iio2
        import imageio.v3 as iio3
    except ImportError:
        raise UserError("movies need imageio: pip install 'taichirod[render]'") from None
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
    from tqdm import tqdm

    return tqdm(items, desc=desc, unit="frame", file=sys.stderr, leave=True, total=n, delay=delay)


def _write_png(path: Path, img: np.ndarray) -> None:
    import imageio.v3 as iio3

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


def cmd_render(args) -> int:
    run = load_run(args.out)
    field_name = args.field
    movie = args.movie
    if movie is None and args.panel is None and args.frame is None:
        movie = ""  # default product: the movie
    panel_times = parse_times(args.panel) if args.panel is not None else None
    if panel_times is not None:
        check_panel_times(run, panel_times)
    # check the arguments before reading every frame
    if args.size:
        parse_size(args.size)
    if movie and Path(movie).suffix.lower() not in (".mp4", ".gif"):
        raise UserError(f"--movie {movie}: the file must end in .mp4 or .gif")
    if args.stride < 1:
        raise UserError("--stride must be at least 1")
    if not args.fps > 0:
        raise UserError("--fps must be positive")
    if args.radius is not None and not _positive(args.radius):
        raise UserError(f"--radius {args.radius}: expected a positive number")
    if args.cols is not None and args.cols < 1:
        raise UserError("--cols must be at least 1")
    frame_path, panel_path, movie_path = _output_paths(run, args, movie)
    for p in (frame_path, panel_path, movie_path):
        if p is not None:
            refuse_existing_file(p, args.force)  # before any frame is read or file written
    progress = not args.quiet
    frames = _load_all(run, field_name, progress)
    common = dict(field_name=field_name, radius=args.radius, view=args.view, camera=args.camera, run=run,
                  frames=frames, progress=progress)
    written = []
    if frame_path is not None:
        size = parse_size(args.size) if args.size else DEFAULT_SIZE
        written.append(render_frame(args.out, args.frame, size=size, path=frame_path, **common))
    if panel_path is not None:
        size = parse_size(args.size) if args.size else DEFAULT_PANEL_SIZE
        written.append(render_panel(args.out, panel_times, size=size, cols=args.cols, path=panel_path, **common))
    if movie_path is not None:
        size = parse_size(args.size) if args.size else DEFAULT_SIZE
        written.append(render_movie(args.out, movie_path, size=size, fps=args.fps, stride=args.stride,
                                    **common))
    for p in written:
        print(p)
    return 0


def _output_paths(run: Run, args, movie) -> tuple:
    """The files `render` will write: (frame, panel, movie), None where not asked for.

    --output names the one image asked for (--frame or --panel); a movie's file goes after --movie.
    --panel-out (older spelling, hidden) still names the panel's file."""
    frame_path = panel_path = movie_path = None
    images = [opt for opt, given in (("--frame", args.frame is not None), ("--panel", args.panel is not None))
              if given]
    output = args.output
    if output is not None:
        if not images:
            raise UserError("--output names the image of --frame or --panel; a movie's file goes after "
                            "--movie (e.g. --movie FILE.mp4)")
        if len(images) > 1:
            raise UserError("--output names one image: give it with --frame or --panel, not both")
        if Path(output).suffix.lower() != ".png":
            raise UserError(f"--output {output}: the file must end in .png")
        if args.panel_out is not None and images == ["--panel"]:
            raise UserError("give the panel's file once: --output or --panel-out, not both")
    if args.panel_out is not None and Path(args.panel_out).suffix.lower() != ".png":
        raise UserError(f"--panel-out {args.panel_out}: the file must end in .png")
    if args.frame is not None:
        k = frame_index(run, args.frame)
        frame_path = Path(output) if output is not None else run.out / f"frame_{k:05d}.png"
    if args.panel is not None:
        panel = output if output is not None and args.frame is None else args.panel_out
        panel_path = Path(panel) if panel is not None else run.out / "panel.png"
    if movie is not None:
        movie_path = Path(movie) if movie else run.out / "movie.mp4"
    if frame_path is not None and panel_path is not None and os.path.abspath(frame_path) == os.path.abspath(panel_path):
        raise UserError(f"--frame and --panel would both write {panel_path}")
    return frame_path, panel_path, movie_path


def register(subparsers) -> None:
    r = subparsers.add_parser(
        "render", help="render a run's frames with pyvista (offscreen): movie, single frame, panel of snapshots",
        description="Render an output folder offscreen with pyvista. The rod is a tube coloured by one field, "
                    "with a colour range and a camera fixed over the whole run. With none of --movie/--frame/"
                    "--panel, writes OUT/movie.mp4. An existing output file is refused unless --force.")
    r.add_argument("out", metavar="OUT", help="output folder of `taichirod run`")
    r.add_argument("--movie", nargs="?", const="", default=None, metavar="FILE",
                   help="write a movie, FILE.mp4 or FILE.gif (default OUT/movie.mp4)")
    r.add_argument("--frame", type=int, default=None, metavar="K",
                   help="write frame K (negative: from the end) to OUT/frame_KKKKK.png (or --output)")
    r.add_argument("--panel", default=None, metavar="T1,T2,...",
                   help="write a grid of snapshots at these times (nearest frame; within half an output "
                        "interval of the run's time range) to OUT/panel.png (or --output); warns, naming the "
                        "frame times used, when two times share a frame")
    r.add_argument("--output", default=None, metavar="FILE.png",
                   help="the image file of --frame or --panel (default inside OUT, see above)")
    r.add_argument("--panel-out", default=None, help=argparse.SUPPRESS)  # older spelling of --output for a panel
    r.add_argument("--force", action="store_true", help="overwrite existing output files (default: refuse them)")
    r.add_argument("--cols", type=int, default=None, help="panel columns (default ceil(sqrt(number of times)))")
    r.add_argument("--field", default="twist", choices=list(FIELDS),
                   help="colour by: twist (twist_density ω), tension, curvature, speed (|velocity|); default twist")
    r.add_argument("--size", default=None, metavar="WxH",
                   help=f"image size in pixels (default {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]}; "
                        f"for --panel the size of each panel, default {DEFAULT_PANEL_SIZE[0]}x{DEFAULT_PANEL_SIZE[1]})")
    r.add_argument("--radius", type=float, default=None,
                   help="tube radius (default: contact.radius when the scene's [contact] is enabled, 'auto' = 2.5 "
                        "edge lengths, else "
                        f"{RADIUS_FRACTION:g} x the diagonal of the bounding box of all frames)")
    r.add_argument("--view", default="oblique", choices=list(VIEWS), help="camera direction (default oblique)")
    r.add_argument("--camera", default="run", choices=list(CAMERAS),
                   help="framing: 'run' (default) one camera fitted to the bounding box of every frame (frames "
                        "compare, a movie holds still); 'follow' fits each frame (or panel) to its own rod, "
                        "e.g. a plasmid whose final tangle is small beside its starting circle")
    r.add_argument("--fps", type=float, default=20.0, help="movie frames per second (default 20)")
    r.add_argument("--stride", type=int, default=1, help="movie: use every N-th frame (default 1)")
    r.add_argument("--quiet", action="store_true", help="no progress bars")
    r.set_defaults(func=cmd_render)
