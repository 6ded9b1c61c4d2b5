"""The magnetic-tweezers experiment (scenes/dna_tweezers.toml) against its references: a table per
force of the thermal averages over each case's second half (extension along the force, the
twisting moment at the bead and from Tw, Tw, Wr) against

- zero turns: the exact discrete tether (`stats.discrete_force_extension` with the held start
  edge and the bead's alignment);
- before buckling: the stretched twisted chain (Moroz & Nelson 1997; `taichirod.tweezers`) at the
  measured moment, its mode sum exact in M, for the continuum and cut off at the grid's π/h;
- after buckling: Marko's two-phase model (2007) with its plectoneme twist persistence P set by
  the measured plateau moment; its slope dz/dn and onset against the measured ones.

    python benchmarks/bench_tweezers.py --sweep outputs/dna_tweezers_sweep [--sweep ...]
    python benchmarks/bench_tweezers.py --run --forces 1,2 --turns 0,2,4,6,8 --out DIR   # runs the sweeps

Standard errors are block errors of each case's late frames (5 blocks). Slow: one case is
≈ 1.2 M steps of 0.05 ns (≈ 7–9 minutes on one core of the 2-core machine)."""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
from scipy.integrate import quad

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import taichirod as tr  # noqa: E402
from taichirod import stats, tweezers  # noqa: E402
from taichirod.output import read_diagnostics  # noqa: E402
from taichirod.sweep.table import read_table  # noqa: E402

KB = 1.380649e-23


def mode_sums(M, f, A, kT, kmax=math.inf):
    """(Wr per length, 1 − z/L) of the stretched chain under a moment M, from the full two-sense mode
    sum F = kT ∫₀^kmax dk/2π Σ± ln(kT A k⁴ ± M k³ + f k²) (module docstring of `taichirod.tweezers`)."""
    B = kT * A
    wr, _ = quad(lambda k: (k ** 3 / (B * k ** 4 + f * k ** 2 - M * k ** 3) - k ** 3 / (B * k ** 4 + f * k ** 2 + M * k ** 3)),
                 0.0, kmax, limit=400)
    ez, _ = quad(lambda k: sum(k ** 2 / (B * k ** 4 + s * M * k ** 3 + f * k ** 2) for s in (-1, 1)), 0.0, kmax, limit=400)
    return kT * wr / (2 * math.pi) / (2 * math.pi), kT * ez / (2 * math.pi)


def case_stats(folder: Path):
    d = read_diagnostics(folder / "diagnostics.csv")
    t = d["t"]
    late = t >= 0.5 * t[-1]
    out = {}
    for k in ("extension_force_nm", "end_moment1_pNnm", "Tw", "Wr", "Lk", "end_force_x1_pN", "end_force_y1_pN",
              "end_force_z1_pN"):
        m, se = stats.block_mean(d[k][late], nblocks=5)
        out[k] = (m, se)
    out["t_us"] = float(d["t_us"][-1])
    return out


def physical(folder: Path):
    sc = tr.load_scene(folder / "scene.toml")
    u = sc.units
    nm = u.length_m * 1e9
    kT = KB * 298.15 * 1e21                                   # pN nm
    A = (1.0 / sc.material.gamma) / sc.thermal.kT * nm        # bending persistence, nm
    C = 1.0 / sc.thermal.kT * nm                              # twist persistence, nm
    return sc, nm, kT, A, C


def analyse(sweeps: list[Path]) -> None:
    groups: dict[float, list] = {}
    for sw in sweeps:
        for r in read_table(sw):
            if r.get("status") != "done":
                print(f"{sw}/{r['case']}: {r.get('status')} ({r.get('reason', '')[:80]})")
                continue
            folder = sw / r["case"]
            sc, nm, kT, A, C = physical(folder)
            s = case_stats(folder)
            s["wall_s"] = r.get("wall_s")
            s["dt_ns"] = sc.run.dt * sc.units.time_s * 1e9
            f = round(float(np.linalg.norm([s[f"end_force_{c}1_pN"][0] for c in "xyz"])), 6)
            groups.setdefault(f, []).append((float(sc.ends.end_turns), s, sc, nm, kT, A, C))
    for f, rows in sorted(groups.items()):
        rows.sort(key=lambda r: r[0])
        _, _, sc, nm, kT, A, C = rows[0]
        L = sc.rod.length * nm
        h = sc.h * nm
        n_free = sc.rod.nodes - 2
        z_exact = stats.discrete_force_extension(n_free, h, A, f / kT, clamped_start=True,
                                                 end_alignment_over_kT=sc.ends.end_alignment * A / h)
        l_tw = L                                              # Tw's weights: the clamp point to the bead's last vertex
        print(f"\nF = {f:g} pN, L = {L:.1f} nm, h = {h:.2f} nm, A = {A:.1f} nm, C = {C:.1f} nm, kT = {kT:.3f} pN nm; "
              f"Greenhill 2√(kT A F) = {2 * math.sqrt(kT * A * f):.1f} pN nm; exact discrete tether at 0 turns "
              f"z = {z_exact:.1f} nm")
        print("| turns | dt ns, wall s | z nm | M bead pN nm | M = kT C 2π Tw/L pN nm | Tw | Wr | Lk − turns | "
              "Wr (MN continuum; π/h) | z (MN continuum; π/h) |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        _, km0 = mode_sums(0.0, f, A, kT, math.pi / h)
        pre, post = [], []
        for n, s, *_ in rows:
            z, zse = s["extension_force_nm"]
            mb, mbse = s["end_moment1_pNnm"]
            tw, twse = s["Tw"]
            wr, wrse = s["Wr"]
            m_tw = kT * C * 2 * math.pi * tw / l_tw
            col = ""
            wc, ec = mode_sums(m_tw, f, A, kT) if m_tw < 2 * math.sqrt(kT * A * f) else (math.inf, math.inf)
            buckled = wr > wc * L + 0.3           # a plectoneme: writhe beyond the stretched chain's by an end loop's
            if not buckled:
                wh, eh = mode_sums(m_tw, f, A, kT, math.pi / h)
                # the grid's extension: the exact discrete tether shifted by the mode sum's change with M
                col = f"{wc * L:.3f}; {wh * L:.3f} | {(1 - ec) * L:.1f}; {z_exact - (eh - km0) * L:.1f}"
            (post if buckled else pre).append((n, z, zse, m_tw, wr))
            print(f"| {n:g} | {s['dt_ns']:.2f}, {s['wall_s'] or float('nan'):.0f} | {z:.1f} ± {zse:.1f} | {mb:.1f} ± {mbse:.1f} | {m_tw:.1f} ± "
                  f"{kT * C * 2 * math.pi * twse / l_tw:.1f} | {tw:.3f} | {wr:.3f} ± {wrse:.3f} | {s['Lk'][0] - n:.1e} | "
                  f"{col or '— (buckled)'} |")
        # the two-phase regime: a plectoneme shorter than about 60 % of the tether (z > 0.35 L); beyond it the
        # stretched phase runs out and the extension saturates at the bead's and the end loop's size
        post = [p for p in post if p[1] > 0.35 * L]
        if len(post) >= 2:
            m_star = float(np.mean([p[3] for p in post]))
            P = tweezers.plectoneme_persistence(m_star, A, C, f, kT)
            co = tweezers.coexistence(L, A, C, P, f, kT)
            ns = np.array([p[0] for p in post])
            zs = np.array([p[1] for p in post])
            slope, icpt = np.polyfit(ns, zs, 1)
            last = max(pre, key=lambda p: p[0]) if pre else None       # the last unbuckled case
            onset = (icpt - last[1]) / -slope if last else math.nan
            print(f"after buckling ({', '.join(f'{n:g}' for n in ns)} turns, z > 0.35 L): plateau M* = {m_star:.1f} pN nm (from Tw) → "
                  f"the two-phase model's P = {P:.1f} nm; its slope {co.slope:.1f} nm/turn against the measured "
                  f"{slope:.1f}; its onset {co.turns_onset:.2f} turns (end loop left out) against the measured fit's "
                  f"{onset:.2f} (where it meets the extension of the last unbuckled case)")


def run(forces, turns, out: Path) -> list[Path]:
    sweeps = []
    for f in forces:
        folder = out / f"tweezers_{f:g}pN"
        cmd = [sys.executable, "-m", "taichirod", "sweep", str(ROOT / "scenes" / "dna_tweezers.toml"),
               "--vary", "ends.end_turns=" + ",".join(f"{t:g}" for t in turns),
               "--set", f'ends.end_force=["{f:g} pN",0,0]', "--workers", "1", "--out", str(folder), "--quiet"]
        print(" ".join(cmd), flush=True)
        subprocess.run(cmd, check=False)
        sweeps.append(folder)
    return sweeps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", action="append", default=[], type=Path, help="a finished dna_tweezers sweep folder")
    ap.add_argument("--run", action="store_true", help="run the sweeps first (slow)")
    ap.add_argument("--forces", default="1,2", help="pN, with --run")
    ap.add_argument("--turns", default="0,2,4,6,8", help="with --run")
    ap.add_argument("--out", default=str(ROOT / "outputs" / "bench_tweezers"), type=Path)
    args = ap.parse_args()
    sweeps = list(args.sweep)
    if args.run:
        sweeps += run([float(v) for v in args.forces.split(",")], [float(v) for v in args.turns.split(",")], args.out)
    if not sweeps:
        ap.error("give --sweep DIR (a finished sweep of scenes/dna_tweezers.toml) or --run")
    analyse(sweeps)


if __name__ == "__main__":
    main()
