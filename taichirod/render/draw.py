"""pyvista, offscreen: the tube drawn around a frame's centreline and the renderer that turns
frames into RGB images (one window reused for every frame)."""

from __future__ import annotations

import ctypes
import math
import os

import numpy as np

from ..errors import UserError
from ..results import Frame
from .style import (BACKGROUND, DEFAULT_SIZE, FOREGROUND, VIEW_ANGLE, VIEWS, Style, colorbar_title, frame_bounds,
                    scale_bar, time_label)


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
        self._bar_text = None
        self._bar = (0.0, 0.0, "")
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
        self._bar_text = self.plotter.add_text("", position=(self._bar_left(), 0.035), viewport=True,
                                               font_size=self.font_size, color=FOREGROUND, name="scale")

    def _bar_left(self) -> float:
        """The scale bar's left end, a fraction of the width: under the colour bar (bottom right), or
        bottom left without one."""
        return 0.81 if self._colorbar else 0.04

    def _pixels_per_unit(self) -> float:
        """Pixels per model length unit at the camera's focal plane (the perspective camera's
        visible height there is 2·d·tan(view angle/2))."""
        cam = self.plotter.camera
        d = float(np.linalg.norm(np.subtract(cam.position, cam.focal_point)))
        return self.size[1] / (2.0 * d * math.tan(math.radians(cam.view_angle / 2.0)))

    def _bar_geometry(self):
        """(x0, x1, y0, y1) pixel columns and rows of the scale bar (image rows down), just under its
        label."""
        w, h = self.size
        thick = max(2, round(h / 150))
        x0 = round(self._bar_left() * w)
        y1 = h - round(0.015 * h)
        return x0, x0 + max(1, round(self._bar[1])), y1 - thick, y1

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
        # a scale bar at the focal plane (the rod's centre of the run's bounds): a round length in
        # physical units (or model units), its label just above it
        self._bar = scale_bar(self._pixels_per_unit(), self.size[0], self.style.units)
        self._bar_text.SetInput(self._bar[2])
        # its font small enough for the label to fit between the bar's left end and the edge
        room = (0.99 - self._bar_left()) * self.size[0]
        fs = max(6, min(self.font_size, int(room / (0.62 * max(1, len(self._bar[2]))))))
        self._bar_text.GetTextProperty().SetFontSize(fs)
        self.plotter.render()
        img = np.array(self.plotter.screenshot(None, return_img=True, transparent_background=False))[..., :3]
        if self._bar[1] >= 1.0:
            x0, x1, y0, y1 = self._bar_geometry()
            img[y0:y1, x0:min(x1, img.shape[1] - 1)] = 0 if FOREGROUND == "black" else 255
        return np.ascontiguousarray(img, dtype=np.uint8)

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
        self.plotter = self._actor = self._text = self._bar_text = self.mesh = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
