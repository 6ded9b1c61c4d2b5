"""`taichirod plot OUT`: matplotlib (Agg) figures of a run, from its output folder alone
(and of a sweep, from its sweep folder: `plot_sweep`).

Writes, inside OUT:

  energy.png        energy components vs t from diagnostics.csv (total, kinetic, spin, bending, twist and,
                    when non-zero, contact), linear scale above and log scale below;
  twist_writhe.png  (a) Lk (dashed) and Wr (solid) vs t, (b) Tw vs t, like the paper's Fig. 3;
  omega_st.png      heat map of the twist density ω(s, t), like the paper's Fig. 10; its axes span
                    exactly the run's arclength grid s = 0 .. max L and its output times t_first .. t_last,
                    and these extents are stored in the PNG as text chunks `s_min`, `s_max`, `t_min`,
                    `t_max` (repr of the float: read back exactly, e.g. PIL's `Image.open(p).text`);
  omega_st.npz      the heat map's data: `s` (M,), `t` (T,), `omega` (T, M), plus `length` (T,) and
                    `nodes` (T,) per frame, so it can be replotted.

ω(s, t): s is the arclength from node 0 computed from each frame's points (for a closed rod the
closing edge is included and ω(L) = ω(node 0)). Node counts and the length may change between
frames, so every frame is resampled (linear interpolation in its own s) onto ONE common grid of
absolute arclength s = 0 .. max_t L(t), with a spacing no coarser than the finest frame's edges
(at most 4097 points); grid points beyond a frame's own length L(t) are NaN (blank in the
picture), so a growing rod shows its growth. For an inextensible run this is simply s = 0 .. L.

With `--stats [--t-eq T]` (equilibrium statistics of a thermal run, `taichirod.stats`), instead:

  tangent_correlation.png  C_k = <t_i . t_{i+k}> over frames with t >= T (block-averaged error bars)
                           against s = k h on a log scale, the fitted exp(-s/Lp) and, in the title,
                           Lp ± its block error and the per-joint -h/ln<cos phi> (open rods: <R^2>);
  twist_writhe_hist.png    histograms of Tw and Wr over the diagnostics rows with t >= T, mean and
                           variance in the legends.

No matplotlib import at module import time (the CLI stays fast); figures are drawn on
`matplotlib.figure.Figure` with the Agg canvas directly, never touching pyplot's global state.
"""

from __future__ import annotations

import ast
import math
import os
from pathlib import Path

import numpy as np

from . import stats
from .errors import UserError
from .render.style import scene_units
from .results import load_diagnostics, load_run
from .sweep import read_sweep_toml, read_table

ENERGY_COLUMNS = ("energy", "kinetic", "spin", "bending", "twist", "contact_energy")
MAX_S_POINTS = 4097


def omega_st(out, run=None) -> dict[str, np.ndarray]:
    """ω(s, t) on a common absolute-arclength grid (see the module docstring)."""
    run = run or load_run(out)
    rows, nodes = [], []
    for f in run.frames(["twist_density"]):
        s = f.arclength()
        w = f.point_data["twist_density"].reshape(-1)
        if f.closed:
            w = np.concatenate([w, w[:1]])
        rows.append((f.t, s, w))
        nodes.append(len(f.points))
    lengths = np.array([s[-1] for _, s, _ in rows])
    l_max = float(lengths.max())
    ds = min(float(s[-1]) / (len(s) - 1) for _, s, _ in rows)
    m = MAX_S_POINTS if not ds > 0 else int(min(MAX_S_POINTS, max(2, math.ceil(l_max / ds) + 1)))
    grid = np.linspace(0.0, l_max, m)
    omega = np.full((len(rows), m), np.nan)
    for k, (_, s, w) in enumerate(rows):
        inside = grid <= s[-1] * (1 + 1e-6) + 1e-300
        omega[k, inside] = np.interp(np.minimum(grid[inside], s[-1]), s, w)
    return {
        "s": grid,
        "t": np.array([t for t, _, _ in rows]),
        "omega": omega,
        "length": lengths,
        "nodes": np.array(nodes),
    }


# --------------------------------------------------------------------------- figures


def _figure(w=7.0, h=5.0):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path, dpi: int, metadata: dict | None = None) -> Path:
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}.png")
    fig.savefig(tmp, dpi=dpi, format="png", metadata=metadata)
    os.replace(tmp, path)
    return path


def _physical(d: dict) -> bool:
    """Whether the rows carry a [physical] scene's columns (t_us finite)."""
    return "t_us" in d and len(d["t_us"]) > 0 and bool(np.all(np.isfinite(d["t_us"])))


def _time_axis(d: dict):
    """(times, axis label): µs for a [physical] scene, else the model's time unit."""
    return (d["t_us"], "t (µs)") if _physical(d) else (d["t"], "t")


def plot_energy(d: dict, path: Path, dpi: int = 120) -> Path:
    t, t_label = _time_axis(d)
    cols = [c for c in ENERGY_COLUMNS if c in d and (c != "contact_energy" or np.any(np.abs(d[c]) > 0))]
    if not cols:
        raise UserError("diagnostics.csv has none of the energy columns " + ", ".join(ENERGY_COLUMNS))
    unit = ""
    if _physical(d) and all(f"{c}_kT" in d for c in cols if c in ("energy", "bending", "twist", "contact_energy")):
        d = {**d, **{c: d[f"{c}_kT"] for c in cols if f"{c}_kT" in d}}
        cols = [c for c in cols if f"{c}_kT" in d]
        unit = " (kT)"
    fig = _figure(7.0, 6.0)
    a, b = fig.subplots(2, 1, sharex=True)
    for c in cols:
        style = dict(lw=2.2, color="black") if c == "energy" else dict(lw=1.4)
        label = "total" if c == "energy" else c.replace("_energy", "")
        a.plot(t, d[c], label=label, **style)
        y = np.where(d[c] > 0, d[c], np.nan)
        if np.any(np.isfinite(y)):
            b.semilogy(t, y, label=label, **style)
    a.set_ylabel("energy" + unit)
    a.set_title("energy components")
    a.legend(fontsize="small", ncol=3)
    a.grid(alpha=0.3)
    b.set_ylabel(f"energy{unit} (log scale)")
    b.set_xlabel(t_label)
    b.grid(alpha=0.3, which="both")
    return _save(fig, path, dpi)


def plot_twist_writhe(d: dict, path: Path, dpi: int = 120) -> Path:
    for c in ("Lk", "Wr", "Tw"):
        if c not in d:
            raise UserError(f"diagnostics.csv has no {c!r} column")
    t, t_label = _time_axis(d)
    fig = _figure(7.0, 6.0)
    a, b = fig.subplots(2, 1, sharex=True)
    a.plot(t, d["Lk"], "k--", lw=1.6, label="Lk")
    a.plot(t, d["Wr"], "k-", lw=1.6, label="Wr")
    a.set_ylabel("Lk, Wr")
    a.set_title("(a) Lk (dashed) and Wr (solid) vs t")
    a.legend(fontsize="small")
    a.grid(alpha=0.3)
    b.plot(t, d["Tw"], "k-", lw=1.6)
    b.set_ylabel("Tw")
    b.set_xlabel(t_label)
    b.set_title("(b) Tw vs t")
    b.grid(alpha=0.3)
    return _save(fig, path, dpi)


def plot_omega_st(data: dict, path: Path, dpi: int = 120, units=None) -> Path:
    """The ω(s, t) heat map; the axes show exactly s[0]..s[-1] and t[0]..t[-1] (the edge cells of the
    nearest-sample shading are cut at those bounds), and the PNG records them (`omega_st_extents`).
    The axes stay in the model's units; with `units` (a [physical] run) their labels give ℓ and τ."""
    s, t, w = data["s"], data["t"], data["omega"]
    fig = _figure(7.0, 5.0)
    ax = fig.subplots()
    finite = w[np.isfinite(w)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (-1.0, 1.0)
    if lo < 0.0 < hi:
        m = max(-lo, hi)
        lo, hi, cmap = -m, m, "RdBu_r"
    else:
        cmap = "viridis"
    if not hi > lo:
        lo, hi = lo - 0.5, hi + 0.5
    masked = np.ma.masked_invalid(w)
    if len(t) >= 2 and len(s) >= 2:
        mesh = ax.pcolormesh(s, t, masked, shading="nearest", cmap=cmap, vmin=lo, vmax=hi, rasterized=True)
    else:  # a single frame: draw it as a band
        mesh = ax.pcolormesh(np.asarray(s), np.array([t[0] - 0.5, t[0] + 0.5]), masked[:1].repeat(2, axis=0),
                             shading="nearest", cmap=cmap, vmin=lo, vmax=hi)
    if units is not None:
        fig.colorbar(mesh, ax=ax, label=f"ω (rad per ℓ = {units.length_m * 1e9:.4g} nm)")
        ax.set_xlabel(f"arclength s (in ℓ = {units.length_m * 1e9:.4g} nm)")
        ax.set_ylabel(f"t (in τ = {units.time_s * 1e6:.4g} µs)")
    else:
        fig.colorbar(mesh, ax=ax, label="ω")
        ax.set_xlabel("arclength s")
        ax.set_ylabel("t")
    ax.set_title("twist density ω(s, t)")
    if len(s) >= 2 and s[-1] > s[0]:
        ax.set_xlim(float(s[0]), float(s[-1]))
    if len(t) >= 2 and t[-1] > t[0]:
        ax.set_ylim(float(t[0]), float(t[-1]))
    (s0, s1), (t0, t1) = ax.get_xlim(), ax.get_ylim()  # what the picture shows (a single frame: a band)
    meta = {"Title": "twist density omega(s, t)",
            "s_min": repr(float(s0)), "s_max": repr(float(s1)), "t_min": repr(float(t0)), "t_max": repr(float(t1))}
    return _save(fig, path, dpi, metadata=meta)


def omega_st_extents(path) -> dict[str, float]:
    """The extents `plot_omega_st` stored in an omega_st.png: s_min, s_max, t_min, t_max."""
    from PIL import Image

    with Image.open(path) as im:
        text = dict(getattr(im, "text", {}) or im.info)
    try:
        return {k: float(text[k]) for k in ("s_min", "s_max", "t_min", "t_max")}
    except (KeyError, ValueError):
        raise UserError(f"{path}: no s/t extents stored (not an omega_st.png of `taichirod plot`)") from None


def save_omega_npz(data: dict, path: Path) -> Path:
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}.npz")
    np.savez_compressed(tmp, **data)
    os.replace(tmp, path)
    return path


def make_plots(out, dpi: int = 120) -> list[Path]:
    out = Path(out)
    d = load_diagnostics(out)
    run = load_run(out)
    written = [plot_energy(d, out / "energy.png", dpi), plot_twist_writhe(d, out / "twist_writhe.png", dpi)]
    data = omega_st(out, run)
    written.append(plot_omega_st(data, out / "omega_st.png", dpi, scene_units(run.scene)))
    written.append(save_omega_npz(data, out / "omega_st.npz"))
    return written


# --------------------------------------------------------------------------- equilibrium statistics


def plot_tangent_correlation(k, c, se, fit, path: Path, dpi: int = 120, title: str = "",
                             r2: tuple | None = None) -> Path:
    """log C_k against s = k h with error bars, the fitted exp(-s/Lp), the fit range shaded."""
    h = fit.h
    kshow = int(min(len(k) - 1, max(3 * fit.kmax, 10)))
    ks, cs = np.asarray(k[: kshow + 1]), np.asarray(c[: kshow + 1])
    es = np.nan_to_num(np.asarray(se[: kshow + 1], dtype=float), nan=0.0)
    pos = cs > 0
    fig = _figure(7.0, 5.0)
    ax = fig.subplots()
    ax.errorbar(ks[pos] * h, cs[pos], yerr=np.minimum(es[pos], 0.999 * cs[pos]), fmt="o", ms=3.5, color="black",
                ecolor="0.4", capsize=2, lw=1.0, label="C_k (± block s.e.)")
    s = np.linspace(0.0, ks[-1] * h, 200)
    if math.isfinite(fit.lp) and fit.lp > 0:
        ax.plot(s, np.exp(-s / fit.lp), "-", color="tab:red", lw=1.6, label=f"exp(−s/Lp), Lp = {fit.lp:.4g}")
    ax.axvspan(0.0, fit.kmax * h, color="tab:red", alpha=0.08, label=f"fit range k ≤ {fit.kmax}")
    ax.set_yscale("log")
    ax.set_xlabel("s = k h (arclength separation)")
    ax.set_ylabel(r"$C_k = \langle \mathbf{t}_i \cdot \mathbf{t}_{i+k} \rangle$")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize="small")

    def pm(v, e):
        return f"{v:.4g} ± {e:.2g}" if math.isfinite(e) else f"{v:.4g} (± n/a)"

    lines = [f"Lp = {pm(fit.lp, fit.lp_err)} (fit), −h/ln⟨cos φ⟩ = {pm(fit.lp_joint, fit.lp_joint_err)}"]
    if r2 is not None:
        lines.append(f"⟨R²⟩ = {pm(*r2[:2])}, worm-like chain at this Lp: {r2[2]:.4g}")
    ax.set_title("\n".join(([title] if title else []) + lines), fontsize="medium")
    return _save(fig, path, dpi)


def plot_twist_writhe_hist(hists: dict, path: Path, dpi: int = 120, title: str = "") -> Path:
    """Side-by-side histograms (one per column) with mean and variance in each legend."""
    cols = list(hists)
    fig = _figure(4.0 * max(1, len(cols)) + 1.0, 4.2)
    axes = np.atleast_1d(fig.subplots(1, len(cols)))
    for ax, col in zip(axes, cols):
        hh = hists[col]
        ax.stairs(hh.counts, hh.edges, fill=True, color="0.75", edgecolor="black", lw=1.0,
                  label=f"{int(hh.counts.sum())} rows")
        ax.axvline(hh.mean, color="tab:red", lw=1.6, label=f"mean = {hh.mean:.4g}\nvar = {hh.var:.4g}")
        ax.set_xlabel(col)
        ax.set_ylabel("rows")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
        ax.set_title(f"{col} histogram")
    if title:
        fig.suptitle(title, fontsize="medium")
    return _save(fig, path, dpi)


def make_stats_plots(out, t_eq: float = 0.0, dpi: int = 120) -> list[Path]:
    """tangent_correlation.png and twist_writhe_hist.png of the frames / diagnostics rows with t >= t_eq
    (see the module docstring and `taichirod.stats`); every number is computed before anything is
    written, so bad input (no frames after t_eq, a changing node count) writes nothing."""
    out = Path(out)
    times, x, closed = stats.load_frames(out, t_eq)
    hists = stats.histograms(out, t_eq, columns=("Tw", "Wr"))
    if x.shape[1] < 3:
        raise UserError(f"{out}: a rod of {x.shape[1]} nodes has no joints: no tangent correlation")
    k, c, se = stats.tangent_correlation(x, closed)
    try:
        fit = stats.persistence_length(x, closed)
    except ValueError as exc:
        raise UserError(f"{out}: cannot fit a persistence length ({exc})") from None
    r2 = None
    if not closed:
        r2_mean, r2_se = stats.block_mean(stats.end_to_end_sq(x, closed))
        length = fit.h * (x.shape[1] - 1)
        r2 = (float(r2_mean), float(r2_se), stats.kratky_porod_R2(length, fit.lp) if fit.lp > 0 else math.nan)
    span = f"t ≥ {t_eq:g}: {len(times)} frame(s), t = {times[0]:g} .. {times[-1]:g}"
    kind = "closed" if closed else "open"
    return [
        plot_tangent_correlation(k, c, se, fit, out / "tangent_correlation.png", dpi,
                                 title=f"tangent correlation ({kind} rod, {x.shape[1]} nodes; {span})"
                                       + ("\nring closure: C_k is only roughly exponential" if closed else ""),
                                 r2=r2),
        plot_twist_writhe_hist(hists, out / "twist_writhe_hist.png", dpi,
                               title=f"diagnostics rows with t ≥ {t_eq:g}"),
    ]


# --------------------------------------------------------------------------- sweeps
SWEEP_DEFAULT_COLUMNS = ("Wr", "Tw", "Lk", "energy")


def _numeric(vals) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals)


def _axis(vals):
    """Positions and tick labels of one varied key's values (numbers: themselves, sorted;
    anything else: categories in order of appearance)."""
    uniq = list(dict.fromkeys(vals))
    if _numeric(uniq):
        uniq = sorted(uniq)
        return uniq, {v: float(v) for v in uniq}, None
    return uniq, {v: float(i) for i, v in enumerate(uniq)}, [str(v) for v in uniq]


def plot_sweep(out, column: str, path: Path | None = None, dpi: int = 120, curves: bool = False) -> Path:
    """A sweep's `column` (sweep.csv: a diagnostic's final value, or `<col>_min`/`_max`/`_mean`)
    against the varied key (one key: a curve), or as a map over two keys (a
    product sweep: a grid; a zipped one: coloured points); with `curves`, a
    product sweep over two keys draws one curve against the first key for each
    value of the second (the hat curves of a tweezers sweep over turns and
    forces). Cases that did not finish (blown up, failed, pending) are marked
    with red crosses."""
    out = Path(out)
    keys = list(read_sweep_toml(out).get("sweep", {}).get("keys", []))
    zipped = bool(read_sweep_toml(out).get("sweep", {}).get("zip", False))
    rows = read_table(out)
    if not rows:
        raise UserError(f"{out / 'sweep.csv'}: no cases")
    if column not in rows[0]:
        diag = [c[:-4] for c in rows[0] if c.endswith("_min")]
        raise UserError(f"--column {column!r}: not a column of {out / 'sweep.csv'} (a diagnostic's final value: "
                        f"{', '.join(diag[:6])}, ...; or <column>_min / _max)")
    if len(keys) not in (1, 2) or any(k not in rows[0] for k in keys):
        raise UserError(f"{out}: a sweep over {len(keys)} keys ({', '.join(keys)}): `plot` draws one key (a curve) "
                        f"or two (a map); read {out / 'sweep.csv'} for more")

    def value(r):
        v = r.get(column)
        return float(v) if r.get("status") == "done" and isinstance(v, (int, float)) else math.nan

    fig = _figure(7.0, 5.0)
    ax = fig.subplots()
    bad = [r for r in rows if r.get("status") != "done"]
    if curves and (len(keys) != 2 or zipped):
        raise UserError(f"--curves: needs a product sweep over two keys ({out} varies {len(keys)}"
                        f"{', zipped' if zipped else ''})")
    if curves:
        kx, kc = keys
        ux, px, lx = _axis([r[kx] for r in rows])
        for j, cv in enumerate(dict.fromkeys(_hashable(r[kc]) for r in rows)):
            sel = [r for r in rows if _hashable(r[kc]) == cv]
            pts = sorted((px[r[kx]], value(r)) for r in sel)
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", lw=1.4, ms=4, color=f"C{j % 10}",
                    label=f"{kc} = {_label(cv)}")
        if bad:
            ax.plot([px[r[kx]] for r in bad], [0.0] * len(bad), "x", color="red", ms=8, mew=2, label="not done")
        ax.legend(fontsize="small")
        _curve_axes(ax, kx, column, lx, len(rows))
    elif len(keys) == 1:
        k = keys[0]
        uniq, pos, labels = _axis([r[k] for r in rows])
        pts = sorted((pos[r[k]], value(r)) for r in rows)
        x, y = np.array([p[0] for p in pts]), np.array([p[1] for p in pts])
        ax.plot(x, y, "o-", color="black", lw=1.4, ms=4, label=column)
        if bad:
            y0 = float(np.nanmin(y)) if np.any(np.isfinite(y)) else 0.0
            ax.plot([pos[r[k]] for r in bad], [y0] * len(bad), "x", color="red", ms=8, mew=2,
                    label="not done (blew up, failed or pending)")
            ax.legend(fontsize="small")
        _curve_axes(ax, k, column, labels, len(rows))
    else:
        kx, ky = keys
        ux, px, lx = _axis([r[kx] for r in rows])
        uy, py, ly = _axis([r[ky] for r in rows])
        if not zipped:
            z = np.full((len(uy), len(ux)), np.nan)
            ix = {v: i for i, v in enumerate(ux)}
            iy = {v: i for i, v in enumerate(uy)}
            for r in rows:
                z[iy[r[ky]], ix[r[kx]]] = value(r)
            xs = np.array([px[v] for v in ux])
            ys = np.array([py[v] for v in uy])
            if len(xs) >= 2 and len(ys) >= 2:
                mesh = ax.pcolormesh(xs, ys, np.ma.masked_invalid(z), shading="nearest", cmap="viridis")
            else:
                mesh = ax.scatter(np.repeat(xs[None], len(ys), 0).ravel(), np.repeat(ys[:, None], len(xs), 1).ravel(),
                                  c=z.ravel(), s=200, marker="s", cmap="viridis")
        else:
            mesh = ax.scatter([px[r[kx]] for r in rows], [py[r[ky]] for r in rows], c=[value(r) for r in rows],
                              s=60, cmap="viridis", edgecolors="black", linewidths=0.5)
        fig.colorbar(mesh, ax=ax, label=column)
        if bad:
            ax.plot([px[r[kx]] for r in bad], [py[r[ky]] for r in bad], "x", color="red", ms=9, mew=2,
                    label="not done")
            ax.legend(fontsize="small")
        ax.set_xlabel(kx)
        ax.set_ylabel(ky)
        if lx is not None:
            ax.set_xticks(range(len(lx)), lx)
        if ly is not None:
            ax.set_yticks(range(len(ly)), ly)
        ax.set_title(f"{column} over {kx} × {ky} ({len(rows)} cases)")
    safe = "".join(ch if ch.isalnum() or ch in "._-" else "_" for ch in column)
    return _save(fig, Path(path) if path is not None else out / f"sweep_{safe}.png", dpi)


def _curve_axes(ax, key: str, column: str, labels, cases: int) -> None:
    """Labels, ticks (categories: their labels), grid and title of a sweep curve plot."""
    ax.set_xlabel(key)
    ax.set_ylabel(column)
    if labels is not None:
        ax.set_xticks(range(len(labels)), labels)
    ax.grid(alpha=0.3)
    ax.set_title(f"{column} vs {key} ({cases} cases)")


def _hashable(v):
    return tuple(v) if isinstance(v, list) else v


def _label(v) -> str:
    """A varied value for a legend: a vector whose other components are 0 by its one non-zero entry."""
    if isinstance(v, str) and v.startswith("["):          # a vector read back from sweep.csv
        try:
            v = tuple(ast.literal_eval(v))
        except (ValueError, SyntaxError):
            return v
    if isinstance(v, tuple):
        nz = [c for c in v if not (isinstance(c, (int, float)) and c == 0)]
        return str(nz[0]) if len(nz) == 1 else "[" + ", ".join(str(c) for c in v) + "]"
    return str(v)


def make_sweep_plots(out, columns=None, dpi: int = 120, curves: bool = False) -> list[Path]:
    return [plot_sweep(out, c, dpi=dpi, curves=curves) for c in (columns or SWEEP_DEFAULT_COLUMNS)]


def plot_spectrum(result, path) -> Path:
    """`taichirod modes`: Re λ against Im λ of a `modes.ModeResult` (symlog
    axes: the spectrum spans decades), the reported modes marked, the
    leading one labelled; written atomically to `path` (PNG)."""
    lam = result.spectrum
    rep = np.array([m.eigenvalue for m in result.modes if not m.neutral])
    fig = _figure(6.0, 4.5)
    ax = fig.add_subplot()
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
    return _save(fig, path, 120)


def plot_stability_diagram(rows, key: str, path) -> Path:
    """`taichirod modes --vary`: the leading growth rate (and its frequency, on
    a second axis) against the varied key's value from `modes.vary`'s rows,
    the stable and unstable values marked apart; written atomically to `path` (PNG)."""
    v = np.array([r["value"] for r in rows])
    g = np.array([r["growth_rate"] for r in rows])
    f = np.abs(np.array([r["frequency"] for r in rows]))
    fig = _figure(6.0, 4.5)
    ax = fig.add_subplot()
    ax.plot(v, g, c="tab:blue", lw=1.2, label="leading growth rate Re λ")
    ax.scatter(v[g <= 0], g[g <= 0], s=18, c="tab:blue", label="stable")
    ax.scatter(v[g > 0], g[g > 0], s=22, c="tab:red", label="unstable")
    ax.axhline(0.0, c="k", lw=0.6)
    ax.set_xlabel(key)
    ax.set_ylabel("growth rate Re λ")
    if np.any(f > 0):
        ax2 = ax.twinx()
        ax2.plot(v, f, c="0.5", lw=0.8, ls="--", label="|Im λ|")
        ax2.set_ylabel("frequency |Im λ|", color="0.4")
    ax.set_title(f"leading mode against {key}")
    ax.legend(fontsize=8, loc="best")
    return _save(fig, path, 120)
