"""Writers: VTU frames + PVD index (ParaView), diagnostics CSV, resolved scene.

Every file is written to a temporary name in the same folder and renamed
into place, so a reader (or a crash) never sees a half-written file; the
PVD index lists only frames whose VTU is complete; the CSV is flushed after
every row.

VTU layout (one file per output time, `frames/<name>_<k:05d>.vtu`): the
centreline as VTK line cells (one per edge; meshio has no VTK_POLY_LINE);
point data `twist_density` (ω), `velocity`, `tension` (node average of the
adjacent edge tensions), `curvature` (|κb|/h); cell data `edge_tension`,
`spin_rate`. The node count may change between frames (regridding).
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from xml.sax.saxutils import quoteattr

import meshio
import numpy as np

from .diagnostics import COLUMNS


def atomic_write_text(path: Path, text: str) -> None:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def edge_cells(n: int, closed: bool) -> np.ndarray:
    i = np.arange(n if closed else n - 1)
    return np.stack([i, (i + 1) % n], axis=1)


def node_average(edge_values: np.ndarray, n: int, closed: bool) -> np.ndarray:
    """Average of the (one or two) edges meeting at each node."""
    if closed:
        return 0.5 * (edge_values + np.roll(edge_values, 1))
    out = np.empty(n)
    out[0] = edge_values[0]
    out[-1] = edge_values[-1]
    out[1:-1] = 0.5 * (edge_values[:-1] + edge_values[1:])
    return out


def snapshot_mesh(snap: dict, closed: bool) -> meshio.Mesh:
    x = snap["x"]
    n = len(x)
    point_data = {
        "twist_density": snap["omega"],
        "velocity": snap["v"],
        "tension": node_average(snap["tension"], n, closed),
        "curvature": snap["curvature"],
    }
    cell_data = {"edge_tension": [snap["tension"]], "spin_rate": [snap["spin"]]}
    return meshio.Mesh(x, [("line", edge_cells(n, closed))], point_data=point_data, cell_data=cell_data)


def write_vtu(path: Path, snap: dict, closed: bool) -> None:
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}.vtu")
    meshio.write(tmp, snapshot_mesh(snap, closed), file_format="vtu", binary=True)
    os.replace(tmp, path)


def pvd_text(entries: list[tuple[float, str]]) -> str:
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    for t, f in entries:
        lines.append(f'    <DataSet timestep="{t!r}" group="" part="0" file={quoteattr(f)}/>')
    lines += ["  </Collection>", "</VTKFile>", ""]
    return "\n".join(lines)


def read_pvd(path: Path) -> list[tuple[float, str]]:
    """(time, relative file) entries of a PVD index."""
    import xml.etree.ElementTree as ET

    root = ET.parse(path).getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]


class OutputWriter:
    """Writes one run's folder: <name>.pvd, frames/, diagnostics.csv, scene.toml."""

    def __init__(self, out_dir: Path, name: str, closed: bool, resume: bool = False):
        self.out = Path(out_dir)
        self.name = name
        self.closed = closed
        self.frames_dir = self.out / "frames"
        self.frames_dir.mkdir(parents=True, exist_ok=True)
        self.pvd_path = self.out / f"{name}.pvd"
        self.csv_path = self.out / "diagnostics.csv"
        self.entries: list[tuple[float, str]] = []
        if resume and self.pvd_path.exists():
            self.entries = read_pvd(self.pvd_path)
        new_csv = not (resume and self.csv_path.exists())
        self._csv_fh = open(self.csv_path, "w" if new_csv else "a", newline="", encoding="utf-8")
        self._csv = csv.writer(self._csv_fh)
        if new_csv:
            self._csv.writerow(COLUMNS)
            self._csv_fh.flush()

    @property
    def frame_count(self) -> int:
        return len(self.entries)

    def write_scene(self, toml_text: str) -> None:
        atomic_write_text(self.out / "scene.toml", toml_text)

    def write_frame(self, snap: dict) -> Path:
        k = len(self.entries)
        rel = f"frames/{self.name}_{k:05d}.vtu"
        write_vtu(self.out / rel, snap, self.closed)
        self.entries.append((float(snap["t"]), rel))
        atomic_write_text(self.pvd_path, pvd_text(self.entries))
        return self.out / rel

    def write_row(self, diag: dict) -> None:
        self._csv.writerow([_fmt(diag[c]) for c in COLUMNS])
        self._csv_fh.flush()

    def close(self) -> None:
        if not self._csv_fh.closed:
            self._csv_fh.close()


def _fmt(v) -> str:
    v = float(v)
    return repr(v) if math.isfinite(v) else str(v)


def read_diagnostics(path: Path) -> dict[str, np.ndarray]:
    """diagnostics.csv as a dict of column arrays."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    data = np.array([[float(v) for v in r] for r in body], dtype=float).reshape(len(body), len(header))
    return {k: data[:, i] for i, k in enumerate(header)}
