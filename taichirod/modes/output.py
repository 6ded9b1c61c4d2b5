"""What `taichirod modes` writes and prints: modes.csv, each mode as a VTU,
the spectrum plot, the text report."""

from __future__ import annotations

import csv
from pathlib import Path

import meshio
import numpy as np

from .. import diagnostics
from ..errors import UserError
from ..output import snapshot_mesh
from ..scene import Scene
from .linearise import _edges
from .spectrum import Mode, ModeResult, modes, threshold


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
    data) and spectrum.png (the non-neutral spectrum in the complex plane, the
    reported modes marked). Returns {"csv", "vtu": [...], "png"} paths."""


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
    png = out / "spectrum.png"
    plot_spectrum(result, png)
    return {"csv": csv_path, "vtu": vtus, "png": png}


def plot_spectrum(result: ModeResult, path) -> None:
    """Re λ against Im λ (symlog axes: the spectrum spans decades), the reported modes
    marked, the leading one labelled."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lam = result.spectrum
    rep = np.array([m.eigenvalue for m in result.modes if not m.neutral])
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.scatter(lam.real, lam.imag, s=6, c="0.6", label="spectrum")
    ax.scatter(rep.real, rep.imag, s=22, c="tab:blue", label=f"{len(rep)} leading")
    if len(result.neutral_eigenvalues):
        ax.scatter([0.0] * len(result.neutral_eigenvalues), [0.0] * len(result.neutral_eigenvalues), s=40,
                   marker="x", c="k", label=f"{len(result.neutral_eigenvalues)} neutral")
    lead = result.leading
    ax.annotate(f"{lead.description}\nλ = {lead.growth_rate:.4g}{lead.frequency:+.4g}i",
                (lead.growth_rate, lead.frequency), textcoords="offset points", xytext=(8, 8), fontsize=8)
    ax.axvline(0.0, c="k", lw=0.6)
    ax.set_xscale("symlog", linthresh=max(1e-3, abs(lead.growth_rate) * 0.1))
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_xlabel("growth rate Re λ")
    ax.set_ylabel("frequency Im λ")
    ax.set_title(f"{result.scene.name}: {result.model}, N = {len(result.state['x'])}")
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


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


def command(scene: Scene, at: float | None = None, count: int = 8, out=None, threshold_spec: str | None = None,
            relax_first: bool = False, echo=print) -> int:
    """`taichirod modes SCENE [--set k=v] [--at T] [--count K] [--out DIR]
    [--threshold KEY=A:B] [--relax]`: print the spectrum (and write it under
    `out`), or with a threshold spec print the value where the leading
    growth rate crosses zero. Returns the exit code (0)."""
    if threshold_spec:
        key, lo, hi = parse_threshold(threshold_spec)
        th = threshold(scene, key, lo, hi)
        echo(f"threshold {key} = {th.value:.8g} (leading growth rate crosses 0; {len(th.samples)} spectra)")
        return 0
    res = modes(scene, count=count, at=at, relax=relax_first)
    echo(report(res))
    if out is not None:
        paths = write_modes(res, out)
        echo(f"wrote {paths['csv']}, {len(paths['vtu'])} VTU files, {paths['png']}")
    return 0
