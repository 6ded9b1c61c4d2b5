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
import xml.etree.ElementTree as ElementTree
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .diagnostics import COLUMNS
from .errors import UserError


def atomic_write_text(path: Path, text: str, fsync: bool = True) -> None:
    """Write `text` to a temporary name in the same folder, (fsync,) rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            if fsync:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def fsync_path(path: Path) -> None:
    """fsync a file or (best effort: not every platform opens one) a folder."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        if Path(path).is_dir():
            return
        raise
    try:
        os.fsync(fd)
    except OSError:
        if not Path(path).is_dir():
            raise
    finally:
        os.close(fd)


def is_temp_name(name: str) -> bool:
    """A temporary file of the atomic writers (`.<name>.tmp<pid>[.vtu]`)."""
    return name.startswith(".") and ".tmp" in name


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


def snapshot_mesh(snap: dict, closed: bool) -> "meshio.Mesh":
    import meshio                      # here, not at import: ≈ 50 ms of every process that writes no frame

    x = snap["x"]
    n = len(x)
    point_data = {
        "twist_density": snap["omega"],
        "velocity": snap["v"],
        "tension": node_average(snap["tension"], n, closed),
        "curvature": snap["curvature"],
    }
    cell_data = {"edge_tension": [snap["tension"]], "spin_rate": [snap["spin"]]}
    if "kappa" in snap:          # a rest curvature: the material frame's data
        point_data["kappa1"] = snap["kappa"][:, 0]
        point_data["kappa2"] = snap["kappa"][:, 1]
        ang = snap["material_angle"]
        point_data["material_angle"] = np.arctan2(node_average(np.sin(ang), n, closed), node_average(np.cos(ang), n, closed))
        cell_data["director"] = [snap["director"]]
        cell_data["material_angle"] = [ang]
    return meshio.Mesh(x, [("line", edge_cells(n, closed))], point_data=point_data, cell_data=cell_data)


def write_vtu(path: Path, snap: dict, closed: bool, fsync: bool = True) -> None:
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}.vtu")
    try:
        import meshio

        meshio.write(tmp, snapshot_mesh(snap, closed), file_format="vtu", binary=True)
        if fsync:
            fsync_path(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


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
    root = ElementTree.parse(path).getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]


class OutputWriter:
    """Writes one run's folder: <name>.pvd, frames/, diagnostics.csv, scene.toml.

    Per output time: the VTU (atomic), then the PVD listing it (atomic), then
    the diagnostics row (flushed). A crash of the process at any point leaves
    a PVD that lists only complete frames and a CSV whose rows are all
    complete. Frames are not fsynced one by one (that costs milliseconds
    each); `state()`, which a checkpoint records, fsyncs everything written
    since the last call first, so what a checkpoint lists is on disk.

    `resume_state` (an earlier `state()`, from a checkpoint) reopens the folder
    where that state left it: PVD entries and CSV rows after it, and frame
    files beyond it, are removed, then writing continues.
    """

    def __init__(self, out_dir: Path, name: str, closed: bool, resume_state: dict | None = None):
        self.out = Path(out_dir)
        self.name = name
        self.closed = closed
        self.frames_dir = self.out / "frames"
        self.frames_dir.mkdir(parents=True, exist_ok=True)
        self.pvd_path = self.out / f"{name}.pvd"
        self.csv_path = self.out / "diagnostics.csv"
        self.entries: list[tuple[float, str]] = []
        self.csv_rows = 0
        self._unsynced: list[Path] = []
        self.remove_temp_files()
        if resume_state is None:
            self._csv_fh = open(self.csv_path, "w", newline="", encoding="utf-8")
            self._csv = csv.writer(self._csv_fh)
            self._csv.writerow(COLUMNS)
            self._csv_fh.flush()
        else:
            self._restore(resume_state)
            self._csv_fh = open(self.csv_path, "a", newline="", encoding="utf-8")
            self._csv = csv.writer(self._csv_fh)

    # -- state (for checkpoints) ----------------------------------------------
    def state(self) -> dict:
        """What a checkpoint needs to reopen the folder exactly here."""
        self.sync()
        return {"entries": [(float(t), f) for t, f in self.entries], "csv_rows": self.csv_rows,
                "csv_bytes": self.csv_path.stat().st_size}

    def _restore(self, state: dict) -> None:
        entries = [(float(t), str(f)) for t, f in state["entries"]]
        missing = [f for _, f in entries if not (self.out / f).is_file()]
        if missing:
            raise UserError(f"--resume: {self.out} lacks frame {missing[0]} listed in the checkpoint: "
                            f"the folder was changed after the checkpoint; rerun with --force")
        nbytes, nrows = int(state["csv_bytes"]), int(state["csv_rows"])
        if not self.csv_path.is_file() or self.csv_path.stat().st_size < nbytes:
            raise UserError(f"--resume: {self.csv_path} is shorter than at the checkpoint "
                            f"({nbytes} bytes): the folder was changed after it; rerun with --force")
        # 1. the PVD lists exactly the checkpoint's frames (never a frame about to go)
        self.entries = entries
        atomic_write_text(self.pvd_path, pvd_text(self.entries))
        # 2. frames written after the checkpoint
        keep = {Path(f).name for _, f in entries}
        for f in self.frames_dir.iterdir():
            if f.name not in keep and f.name.startswith(f"{self.name}_") and f.suffix == ".vtu":
                f.unlink()
        # 3. CSV rows written after the checkpoint
        with open(self.csv_path, "r+b") as fh:
            fh.truncate(nbytes)
            fh.seek(0)
            lines = fh.read().decode("utf-8").splitlines()
            os.fsync(fh.fileno())
        if len(lines) != nrows + 1 or (lines and lines[0].split(",") != list(COLUMNS)):
            raise UserError(f"--resume: {self.csv_path} does not match the checkpoint ({len(lines) - 1} rows, "
                            f"expected {nrows}): the folder was changed after it; rerun with --force")
        self.csv_rows = nrows

    def sync(self) -> None:
        """fsync the frames, PVD and CSV written since the last call, and the folders."""
        for f in self._unsynced:
            if f.exists():
                fsync_path(f)
        self._unsynced.clear()
        if self.pvd_path.exists():
            fsync_path(self.pvd_path)
        if not self._csv_fh.closed:
            self._csv_fh.flush()
            os.fsync(self._csv_fh.fileno())
        fsync_path(self.frames_dir)
        fsync_path(self.out)

    def remove_temp_files(self) -> None:
        """Temporary files a killed writer left behind."""
        for folder in (self.out, self.frames_dir):
            for f in folder.iterdir():
                if f.is_file() and is_temp_name(f.name):
                    f.unlink()

    # -- writing ---------------------------------------------------------------
    @property
    def frame_count(self) -> int:
        return len(self.entries)

    def write_scene(self, toml_text: str) -> None:
        atomic_write_text(self.out / "scene.toml", toml_text)

    def write_frame(self, snap: dict) -> Path:
        k = len(self.entries)
        rel = f"frames/{self.name}_{k:05d}.vtu"
        write_vtu(self.out / rel, snap, self.closed, fsync=False)
        self._unsynced.append(self.out / rel)
        self.entries.append((float(snap["t"]), rel))
        atomic_write_text(self.pvd_path, pvd_text(self.entries), fsync=False)
        return self.out / rel

    def write_row(self, diag: dict) -> None:
        self._csv.writerow([_fmt(diag[c]) for c in COLUMNS])
        self._csv_fh.flush()
        self.csv_rows += 1

    def close(self) -> None:
        if not self._csv_fh.closed:
            self.sync()
            self._csv_fh.close()


def _fmt(v) -> str:
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
        return str(int(v))
    v = float(v)
    return repr(v) if math.isfinite(v) else str(v)


def read_diagnostics(path: Path) -> dict[str, np.ndarray]:
    """diagnostics.csv as a dict of column arrays (a last line without its
    line end, from a writer killed mid-row, is ignored)."""
    text = Path(path).read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = [r for r in csv.reader(text.splitlines()) if r]
    header, body = rows[0], rows[1:]
    data = np.array([[float(v) for v in r] for r in body], dtype=float).reshape(len(body), len(header))
    return {k: data[:, i] for i, k in enumerate(header)}
