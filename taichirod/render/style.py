"""Run-wide render settings, fixed over every frame so that frames compare and a movie does not
flicker: the colour range and map, the tube radius, the camera's bounds, and the units shown (model
units, or SI with a prefix for a [physical] scene)."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from ..errors import UserError
from ..results import FIELDS, Frame
from ..scene.model import AUTO_CONTACT_RADIUS_EDGES
from ..units import convert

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


def contact_radius(scene: dict, first: Frame | None = None) -> float | None:
    """The filament radius a of a scene with [contact] enabled = true, else None (read defensively).

    `radius = "auto"` means 2.5 edge lengths at t = 0 (as the scene resolves it): from [rod] length,
    nodes and topology, or else from the first frame's mean edge length."""
    c = scene.get("contact")
    if not isinstance(c, dict) or c.get("enabled") is not True:
        return None
    r = c.get("radius", "auto")
    if positive_number(r):
        return float(r)
    if r != "auto":
        return None
    rod = scene.get("rod") if isinstance(scene.get("rod"), dict) else {}
    length, nodes = rod.get("length"), rod.get("nodes")
    if positive_number(length) and isinstance(nodes, int) and nodes >= 2:
        n_edges = nodes if rod.get("topology") == "closed" else nodes - 1
        return AUTO_CONTACT_RADIUS_EDGES * float(length) / n_edges
    if first is not None:
        s = first.arclength()
        return AUTO_CONTACT_RADIUS_EDGES * float(s[-1]) / (len(s) - 1)
    return None


def positive_number(v) -> bool:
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


def scene_units(scene: dict):
    """The `units.Units` of a run's scene.toml with a [physical] section, else None (read defensively:
    a scene.toml that does not convert draws in model units)."""
    if not isinstance(scene, dict) or not isinstance(scene.get("physical"), dict):
        return None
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


SCALE_BAR_FRACTION = 0.15    # the scale bar's longest length, a fraction of the image width


def scale_bar(pixels_per_unit: float, width_px: int, units=None) -> tuple[float, float, str]:
    """(length in model units, length in pixels, label) of a scale bar of at most SCALE_BAR_FRACTION of
    the image width (and at least 0.4 of it): a round length (1, 2 or 5 × 10^k) in metres with an SI prefix for a [physical] scene
    (`units`: "50 nm"), in the model's length unit otherwise ("0.5 length units"). `pixels_per_unit`:
    pixels per model length unit at the focal plane."""
    if not (math.isfinite(pixels_per_unit) and pixels_per_unit > 0):
        return 0.0, 0.0, ""
    target = SCALE_BAR_FRACTION * width_px / pixels_per_unit          # model units
    metres = units.length_m if units is not None else 1.0
    x = target * metres
    k = math.floor(math.log10(x))
    nice = max(m * 10.0 ** k for m in (1.0, 2.0, 5.0, 10.0) if m * 10.0 ** k <= x * (1 + 1e-12))
    length = nice / metres
    if units is None:
        label = f"{nice:g} length unit" + ("" if nice == 1 else "s")
    else:
        f, p = si_prefix(nice)
        label = f"{nice / f:g} {p}m"
    return length, length * pixels_per_unit, label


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
    if radius is not None and not positive_number(radius):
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



def colorbar_title(style: Style) -> str:
    """What the colour bar shows and its unit, e.g. "twist density (rad/length unit)"."""
    return style.title or field_display(style.field, style.units)[1]
