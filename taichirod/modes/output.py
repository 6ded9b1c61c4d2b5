"""What `taichirod modes` writes and prints: modes.csv, each mode as a VTU,
the text report."""

from __future__ import annotations

import csv
from pathlib import Path

import meshio
import numpy as np

from .. import diagnostics
from ..errors import UserError
from ..output import snapshot_mesh
from .linearise import _edges
from .spectrum import Mode, ModeResult


CSV_COLUMNS = ("index", "growth_rate", "frequency", "neutral", "kind", "wavenumber", "nodes", "description", "file")


def mode_snapshot(result: ModeResult, mode: Mode, amplitude: float = 0.05) -> dict:
    """The base state plus amplitude·L × the mode (real part, max |dx| = 1, or
    max |dω| = 1 for a pure twist mode), as a snapshot dict for the VTU writer."""
    st = result.state
    x0 = st["x"]
    n = len(x0)
    length = float(np.sum(np.linalg.norm(_edges(x0, result.closed), axis=1)))
    dx = mode.dx.real
    scale = np.abs(dx).max()
    a = amplitude * length / scale if scale > 0 else amplitude / max(np.abs(mode.domega.real).max(), 1e-300)
    x = x0 + a * dx
    snap = {"x": x, "v": st["v"] + (a * mode.dv.real if mode.dv is not None else 0.0),
            "omega": st["omega"] + a * mode.domega.real,
            "spin": st["spin"] + (a * mode.dspin.real if mode.dspin is not None else 0.0),
            "tension": st["tension"], "curvature": diagnostics.curvature(x, result.closed),
            "mode_dx": dx, "mode_domega": mode.domega.real}
    assert snap["x"].shape == (n, 3)
    return snap


def write_modes(result: ModeResult, out_dir, amplitude: float = 0.05) -> dict:
    """Write modes.csv (one row per mode), mode_KK.vtu (the base state plus
    amplitude·L × each mode, with the mode's displacement and twist as point
    data; `plots.plot_spectrum` draws the spectrum). Returns {"csv", "vtu": [...]}
    paths."""

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    vtus = []
    rows = []
    for k, m in enumerate(result.modes):
        snap = mode_snapshot(result, m, amplitude)
        mesh = snapshot_mesh(snap, result.closed)
        mesh.point_data["mode_displacement"] = snap["mode_dx"]
        mesh.point_data["mode_twist"] = snap["mode_domega"]
        name = f"mode_{k:02d}.vtu"
        meshio.write(out / name, mesh, file_format="vtu", binary=True)
        vtus.append(out / name)
        rows.append((k, f"{m.growth_rate:.12g}", f"{m.frequency:.12g}", int(m.neutral), m.kind,
                     "" if m.wavenumber is None else m.wavenumber, "" if m.nodes is None else m.nodes,
                     m.description, name))
    csv_path = out / "modes.csv"
    with open(csv_path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        w.writerows(rows)
    return {"csv": csv_path, "vtu": vtus}


def parse_threshold(text: str) -> tuple[str, float, float]:
    """"twist.total=1.6:1.9" → ("twist.total", 1.6, 1.9)."""

    try:
        key, rng = text.split("=", 1)
        lo, hi = (float(v) for v in rng.split(":"))
    except ValueError:
        raise UserError(f"--threshold: expected KEY=LO:HI (e.g. twist.total=1.6:1.9), got {text!r}") from None
    if "." not in key or not lo < hi:
        raise UserError(f"--threshold: expected a dotted key and LO < HI, got {text!r}")
    return key.strip(), lo, hi


VARY_COLUMNS = ("value", "growth_rate", "frequency", "description")


def parse_vary(text: str) -> tuple[str, float, float, int]:
    """"twist.total=1.5:2.0:11" → ("twist.total", 1.5, 2.0, 11)."""
    try:
        key, rng = text.split("=", 1)
        lo, hi, k = rng.split(":")
        lo, hi, k = float(lo), float(hi), int(k)
    except ValueError:
        raise UserError(f"--vary: expected KEY=A:B:K (e.g. twist.total=1.5:2.0:11), got {text!r}") from None
    if "." not in key or not lo < hi or k < 2:
        raise UserError(f"--vary: expected a dotted key, A < B and K >= 2 values, got {text!r}")
    return key.strip(), lo, hi, k


def vary_report(rows: list[dict], key: str) -> str:
    """The stability diagram of `spectrum.vary` as a text table, with the
    first sign change of the leading growth rate (if any)."""
    lines = [f"{key:>16} {'growth rate':>14} {'frequency':>14}  description"]
    for r in rows:
        lines.append(f"{r['value']:16.8g} {r['growth_rate']:14.8g} {r['frequency']:14.8g}  {r['description']}")
    for a, b in zip(rows[:-1], rows[1:]):
        if a["growth_rate"] * b["growth_rate"] <= 0 and a["growth_rate"] != b["growth_rate"]:
            lines.append(f"stability changes between {key} = {a['value']:.8g} and {b['value']:.8g} "
                         f"(--threshold {key}={a['value']:.8g}:{b['value']:.8g} finds it)")
            break
    else:
        lines.append(f"{'unstable' if rows[0]['growth_rate'] > 0 else 'stable'} over the whole range")
    return "\n".join(lines)


def write_vary(rows: list[dict], path) -> Path:
    """vary.csv: one row per value (VARY_COLUMNS)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(VARY_COLUMNS)
        w.writerows((f"{r['value']:.12g}", f"{r['growth_rate']:.12g}", f"{r['frequency']:.12g}", r["description"])
                    for r in rows)
    return path


def report(result: ModeResult) -> str:
    """A text table of the modes (what `taichirod modes` prints)."""
    lines = [f"{result.scene.name}: {result.model}, N = {len(result.state['x'])}, tangent space {result.tangent_dim}, "
             f"residual {result.residual:.2e}" + ("" if result.residual < 1e-8 else " (not at rest: frozen linearisation)"),
             f"{'#':>3} {'growth rate':>14} {'frequency':>14}  description"]
    for k, m in enumerate(result.modes):
        lines.append(f"{k:3d} {m.growth_rate:14.8g} {m.frequency:14.8g}  {m.description}")
    lead = result.leading
    lines.append(f"leading: {lead.growth_rate:.8g} ({'unstable' if lead.growth_rate > 0 else 'stable'}; "
                 f"{lead.description})")
    return "\n".join(lines)
