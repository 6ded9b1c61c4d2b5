"""Diagnostics of one rod from a snapshot (NumPy, output times only).

The energy here is an independent NumPy implementation of the discrete
energy whose gradient the Taichi kernels compute (the tests compare them).

Columns (names fixed: tools read them):
t, Tw, Wr, Lk, energy, kinetic, spin, bending, twist, length, edge_error,
max_tension, contact_energy, min_distance, dt (the step in use), steps
(steps taken so far), rejected (attempts the adaptive step control rejected),
t_s, length_m (physical time in s and contour length in m of a scene in
physical units, NaN otherwise), end_force_{x,y,z}{0,1} (the force on the rod
at its start (0) and end (1): a held end's reaction, a free end's applied
load), end_moment0/1 (the twisting moment C(ω − ω0) at each end), extension
(end-to-end distance, between the clamp points of clamped ends); NaN on closed rods; kappa1, kappa2 (the mean
material-frame curvature components over the vertices) and rest_energy (what the rest curvature adds to the
bending energy, which is then taken about κ0), NaN and 0 on rods without a rest curvature; extension_force (the
end-to-end vector along the applied end force: a tether's extension; NaN without one). A [physical] scene adds the
same quantities in the units their names carry: t_us, energy_kT, bending_kT, twist_kT, contact_energy_kT,
end_force_*_pN, end_moment*_pNnm, extension_nm, extension_force_nm (NaN otherwise). With the start clamped, Wr is
Fuller's writhe relative to the start clamp's tangent, on the branch of the rod closed at
infinity along that tangent (`writhe.tether_writhe`), and Lk = Tw + Wr (a topological invariant
while the far end's tangent is held too).
"""

from __future__ import annotations

import math

import numpy as np

from .writhe import tether_writhe, writhe

COLUMNS = ("t", "Tw", "Wr", "Lk", "energy", "kinetic", "spin", "bending", "twist", "length", "edge_error",
           "max_tension", "contact_energy", "min_distance", "dt", "steps", "rejected", "t_s", "length_m",
           "end_force_x0", "end_force_y0", "end_force_z0", "end_force_x1", "end_force_y1", "end_force_z1",
           "end_moment0", "end_moment1", "extension", "kappa1", "kappa2", "rest_energy", "extension_force",
           # a [physical] scene's columns in the units their names carry (NaN otherwise)
           "t_us", "energy_kT", "bending_kT", "twist_kT", "contact_energy_kT",
           "end_force_x0_pN", "end_force_y0_pN", "end_force_z0_pN", "end_force_x1_pN", "end_force_y1_pN",
           "end_force_z1_pN", "end_moment0_pNnm", "end_moment1_pNnm", "extension_nm", "extension_force_nm")


def edges(x: np.ndarray, closed: bool) -> np.ndarray:
    return (np.roll(x, -1, axis=0) - x) if closed else np.diff(x, axis=0)


def curvature_binormal(x: np.ndarray, closed: bool) -> np.ndarray:
    """κb at every vertex (zero at an open rod's end nodes)."""
    e = edges(x, closed)
    if closed:
        e0, e1 = np.roll(e, 1, axis=0), e
    else:
        e0, e1 = e[:-1], e[1:]
    l0 = np.linalg.norm(e0, axis=1)
    l1 = np.linalg.norm(e1, axis=1)
    kb = 2.0 * np.cross(e0, e1) / (l0 * l1 + np.einsum("ij,ij->i", e0, e1))[:, None]
    if closed:
        return kb
    out = np.zeros_like(x)
    out[1:-1] = kb
    return out


def vertex_weights(n: int, closed: bool) -> np.ndarray:
    """Trapezoid weights: 1 per vertex, ½ at an open rod's ends."""
    w = np.ones(n)
    if not closed:
        w[0] = w[-1] = 0.5
    return w


def bending_energy(x, h, gamma, closed) -> float:
    kb = curvature_binormal(x, closed)
    return float(np.sum(np.einsum("ij,ij->i", kb, kb)) / (2.0 * gamma * h))


def twist_energy(omega, h, omega0, closed, weights=None) -> float:
    w = vertex_weights(len(omega), closed) if weights is None else weights
    return float(0.5 * h * np.sum(w * (omega - omega0) ** 2))


def total_twist(omega, h, closed, weights=None) -> float:
    """Tw = (1/2π)∫ω ds (trapezoid on open rods; `weights`: a turned end's vertex left out)."""
    w = vertex_weights(len(omega), closed) if weights is None else weights
    return float(h * np.sum(w * omega) / (2.0 * math.pi))


def kinetic_energy(v, h, closed) -> float:
    w = vertex_weights(len(v), closed)
    return float(0.5 * h * np.sum(w * np.einsum("ij,ij->i", v, v)))


def spin_energy(spin, h) -> float:
    """½ Σ h m_j² over the edges (`spin` holds one value per edge)."""
    return float(0.5 * h * np.sum(spin * spin))


def curvature(x, closed) -> np.ndarray:
    """Scalar curvature κ_i = |κb_i| / h_Voronoi at each vertex."""
    e = edges(x, closed)
    le = np.linalg.norm(e, axis=1)
    kb = np.linalg.norm(curvature_binormal(x, closed), axis=1)
    if closed:
        vor = 0.5 * (le + np.roll(le, 1))
    else:
        vor = np.ones(len(x))
        vor[1:-1] = 0.5 * (le[:-1] + le[1:])
    return kb / vor


# Up to this many nodes `min_distance` compares all pairs.
_MIN_DISTANCE_BRUTE = 512
# Half of the 26 neighbour cells (and the cell itself): each unordered pair of cells once.
_HALF_CELLS = np.array([(dx, dy, dz) for dz in (-1, 0, 1) for dy in (-1, 0, 1) for dx in (-1, 0, 1)
                        if (dz, dy, dx) >= (0, 0, 0)])


def _distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a − b| row by row, summed as the kernels do: sqrt((dx² + dy²) + dz²)."""
    d = a - b
    return np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2])


def _arc_separation(i, j, n: int, closed: bool):
    d = np.abs(i - j)
    return np.minimum(d, n - d) if closed else d


def min_distance(x, excl: int, closed: bool) -> float:
    """Smallest |x_i − x_j| over node pairs more than `excl` apart along the
    rod (|i − j|, or min(|i − j|, N − |i − j|) on a closed rod); inf when
    there is no such pair. The same value as `contact.min_distance_rows`,
    in NumPy (no kernel to compile): all pairs up to `_MIN_DISTANCE_BRUTE`
    nodes; above, the pairs k = excl + 1 apart give an upper bound d₀, and
    a grid of cells of side ≥ d₀ (sorted cell keys) yields every pair
    closer than d₀: O(N · nodes per cell)."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    n = len(x)
    k = excl + 1
    if n <= _MIN_DISTANCE_BRUTE or (k >= n if not closed else min(k, n - k) <= excl):
        best = math.inf
        idx = np.arange(n)
        step = max(1, (1 << 18) // max(n, 1))
        for lo in range(0, n, step):
            i = idx[lo:lo + step, None]
            ok = _arc_separation(i, idx[None, :], n, closed) > excl
            if ok.any():
                best = min(best, float(_distances(x[lo:lo + step, None, :], x[None, :, :])[ok].min()))
        return best
    bound = float(_distances(x[k:], x[:-k]).min())
    if closed:
        bound = min(bound, float(_distances(x[:k], x[n - k:]).min()))
    if bound == 0.0:
        return 0.0
    lo = x.min(axis=0)
    cell = max(bound, float(np.max(x.max(axis=0) - lo)) / 2.0 ** 20)    # ≤ 2^20 cells a side
    c = np.floor((x - lo) / cell).astype(np.int64) + 1
    key = c[:, 0] + (c[:, 1] << 21) + (c[:, 2] << 42)
    order = np.argsort(key, kind="stable")
    uniq, start, count = np.unique(key[order], return_index=True, return_counts=True)
    best = bound
    nodes = np.arange(n)
    for off in _HALF_CELLS:
        nk = key + (int(off[0]) + (int(off[1]) << 21) + (int(off[2]) << 42))
        pos = np.minimum(np.searchsorted(uniq, nk), len(uniq) - 1)
        cnt = np.where(uniq[pos] == nk, count[pos], 0)
        total = int(cnt.sum())
        if total == 0:
            continue
        i = np.repeat(nodes, cnt)
        first = np.repeat(start[pos], cnt)
        within = np.arange(total) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        j = order[first + within]
        ok = _arc_separation(i, j, n, closed) > excl
        if not off.any():
            ok &= i < j
        if ok.any():
            best = min(best, float(_distances(x[i[ok]], x[j[ok]]).min()))
    return best


def physical_columns(d: dict, units) -> dict:
    """The [physical] columns of a row `d` of model-unit columns (NaN without `units`)."""
    u = units
    energy = (u.energy_J / u.kT_J) if u is not None else math.nan       # kT per energy unit C/ℓ
    out = {"t_us": d["t"] * u.time_s * 1e6 if u is not None else math.nan}
    for c in ("energy", "bending", "twist", "contact_energy"):
        out[f"{c}_kT"] = d[c] * energy
    force = u.force_N * 1e12 if u is not None else math.nan
    for k in range(2):
        for c in "xyz":
            out[f"end_force_{c}{k}_pN"] = d[f"end_force_{c}{k}"] * force
        out[f"end_moment{k}_pNnm"] = d[f"end_moment{k}"] * (u.energy_J * 1e21 if u is not None else math.nan)
    nm = u.length_m * 1e9 if u is not None else math.nan
    out["extension_nm"] = d["extension"] * nm
    out["extension_force_nm"] = d["extension_force"] * nm
    return out


def compute(snap: dict, gamma: float, omega0: float, closed: bool, overdamped: bool = False, units=None) -> dict:
    """All diagnostics columns of a snapshot (see `Simulation.snapshot`).
    Overdamped rods have no kinetic or spin energy (0); `units` (a
    `units.Units`) fills the physical columns (NaN without)."""
    x, v, omega, spin = snap["x"], snap["v"], snap["omega"], snap["spin"]
    h = snap["h"]
    le = np.linalg.norm(edges(x, closed), axis=1)
    d = {"t": snap["t"]}
    tw_w = snap.get("twist_weights")
    d["Tw"] = total_twist(omega, h, closed, tw_w)
    d["Wr"] = tether_writhe(x, snap["writhe_axis"]) if "writhe_axis" in snap else writhe(x, closed=closed)
    d["Lk"] = d["Tw"] + d["Wr"]
    d["kinetic"] = 0.0 if overdamped else kinetic_energy(v, h, closed)
    d["spin"] = 0.0 if overdamped else spin_energy(spin, h)
    d["bending"] = snap["bending_rest"] if "bending_rest" in snap else bending_energy(x, h, gamma, closed)
    d["twist"] = twist_energy(omega, h, omega0, closed, tw_w)
    d["contact_energy"] = float(snap.get("contact_energy", 0.0))
    d["energy"] = d["kinetic"] + d["spin"] + d["bending"] + d["twist"] + d["contact_energy"]
    d["length"] = float(np.sum(le))
    d["edge_error"] = float(np.max(np.abs(le - h)) / h)
    tension = snap["tension"]
    d["max_tension"] = float(np.max(np.abs(tension))) if tension.size else 0.0
    d["min_distance"] = float(snap.get("min_distance", math.nan))
    d["dt"] = float(snap.get("dt", math.nan))
    d["steps"] = int(snap.get("steps", 0))
    d["rejected"] = int(snap.get("rejected", 0))
    d["t_s"] = d["t"] * units.time_s if units is not None else math.nan
    d["length_m"] = d["length"] * units.length_m if units is not None else math.nan
    force = snap.get("end_force", np.full((2, 3), math.nan))
    moment = snap.get("end_moment", np.full(2, math.nan))
    for k in range(2):
        for c, name in enumerate("xyz"):
            d[f"end_force_{name}{k}"] = float(force[k, c])
        d[f"end_moment{k}"] = float(moment[k])
    d["extension"] = float(snap.get("extension", math.nan))
    kappa = snap.get("kappa")
    inner = slice(None) if closed else slice(1, -1)
    d["kappa1"] = float(np.mean(kappa[inner, 0])) if kappa is not None else math.nan
    d["kappa2"] = float(np.mean(kappa[inner, 1])) if kappa is not None else math.nan
    d["rest_energy"] = float(snap.get("rest_energy", 0.0))
    d["extension_force"] = float(snap.get("extension_force", math.nan))
    d.update(physical_columns(d, units))
    return {k: d[k] for k in COLUMNS}
