"""Reading a run's output folder: its PVD index, VTU frames, scene.toml and diagnostics.csv.

`load_run(OUT)` → `Run` (frame times and files, the scene as a dict), whose frames are `Frame`s
(points, closed, point data); `load_diagnostics(OUT)` → the diagnostics.csv columns. Errors are
one-line `UserError`s naming the folder. Used by `stats`, `plots` and `render`.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import meshio
import numpy as np

from .errors import UserError
from .messages import first_line
from .output import read_diagnostics, read_pvd

FIELDS = {
    # a field shown by `render`: (VTU point array, colour-bar title, signed)
    "twist": ("twist_density", "twist density", True),
    "tension": ("tension", "tension", True),
    "curvature": ("curvature", "curvature", False),
    "speed": ("velocity", "speed", False),
}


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
    out = Path(out)
    if not out.exists():
        raise UserError(f"{out}: no such output folder")
    if not out.is_dir():
        raise UserError(f"{out}: not a folder (expected a taichirod output folder)")
    scene = read_scene(out)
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
        raise UserError(f"{pvd}: cannot read the PVD index ({first_line(exc)})") from None
    if not entries:
        raise UserError(f"{pvd}: the PVD index lists no frames")
    missing = [f for _, f in entries if not (out / f).is_file()]
    if missing:
        raise UserError(f"{out}: {len(missing)} frame file(s) listed in {pvd.name} are missing, e.g. {missing[0]}")
    times = np.array([t for t, _ in entries], dtype=float)
    return Run(out=out, pvd=pvd, times=times, files=[f for _, f in entries], scene=scene)


def read_frame(path: Path, t: float, arrays=None) -> Frame:
    try:
        mesh = meshio.read(path)
    except Exception as exc:  # noqa: BLE001
        raise UserError(f"{path}: cannot read the VTU frame ({first_line(exc)})") from None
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


def read_scene(out: Path) -> dict:
    p = out / "scene.toml"
    if not p.is_file():
        return {}
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"{p}: not valid TOML ({first_line(exc)})") from None


def load_diagnostics(out) -> dict[str, np.ndarray]:
    """The columns of OUT/diagnostics.csv (one-line `UserError` when it is missing, broken or empty)."""
    out = Path(out)
    if not out.is_dir():
        raise UserError(f"{out}: no such output folder" if not out.exists() else f"{out}: not a folder")
    path = out / "diagnostics.csv"
    if not path.is_file():
        raise UserError(f"{out}: not a taichirod output folder (no diagnostics.csv)")
    try:
        d = read_diagnostics(path)
    except Exception as exc:  # noqa: BLE001 - a broken file is the user's folder, report it in one line
        raise UserError(f"{path}: cannot read ({first_line(exc, limit=None)})") from None
    if "t" not in d:
        raise UserError(f"{path}: no 't' column")
    if len(d["t"]) == 0:
        raise UserError(f"{path}: no rows")
    return d
