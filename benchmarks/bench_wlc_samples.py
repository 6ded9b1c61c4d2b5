"""Independent samples per second of a worm-like chain, taichirod against a NumPy bead–spring BD.

taichirod's thermal integrator is compared with a plain bead–spring Brownian
dynamics written in NumPy.

The chain: an open rod L = 5 Lp long with N = 16 nodes (h = Lp/3, the
roughness of scenes/thermal_filament.toml), A = C = 1, kT = 1, drag η per
unit length (node weights h, h/2 at the ends). Both methods start from exact
equilibrium shapes of the discrete chain (independent joints drawn from
p(φ) ∝ exp(−(2A/(h kT)) tan²(φ/2)) sin φ, uniform azimuths), so only the
velocities and the twist need to settle (t_eq).

  taichirod  an `Ensemble` of R copies of one scene (each its own noise
             stream, all rods in one kernel launch per chunk): the inertial
             model (mass h per node) with the Fixman force, fixed dt, thermal.scheme
             "midpoint" (the default) or "euler" per run.
  NumPy BD   M chains advanced together (arrays (M, N, 3)), Euler–Maruyama
             dx = −∇E dt/ζ_i + √(2kT dt/ζ_i)·ξ, ζ_i = η·(h, h/2 at the ends),
             E = Σ k_s(|b| − h)²/2 (stiff harmonic bonds, k_s = κ·kT/h²) +
             Σ_joints (2A/h)(1 − c)/(1 + c), c = t_j·t_{j+1} (the same bending
             energy (A/2h)|κb|² as taichirod's, so a stiff bond samples the same
             stiff-chain ensemble; bond fluctuations h/√κ stretch ⟨R²⟩ by
             ≈ 4/κ).

For each: R² = |x_N − x_1|² every Δ = 0.05 after t_eq, the integrated
autocorrelation time τ_int = Δ·(1 + 2 Σ_{k=1}^{W} ρ_k) from the chains' pooled
autocorrelation ρ_k (Sokal's window: the first W with W·Δ ≥ 5 τ_int), the
independent samples n = (chains × sampled time)/τ_int, samples/s = n / (wall
time of the sampled part), and ⟨R²⟩ ± √(Var R²/n) against the exact discrete
value `stats.discrete_R2` (the stiff ensemble's C_k = ⟨cos φ⟩^k).

    python benchmarks/bench_wlc_samples.py [--quick] [--ours 2:2e-3,2:4e-3,0.5:2e-3,2:6.25e-5:euler]
                                          [--eta 2] [--bd-dts 2e-5] [--kappa 1000]
"""

import argparse
import math
import time

import numpy as np

import taichirod as tr
from taichirod import stats

EVERY = 0.05


def equilibrium_chains(m, n, h, a_over_kt, rng):
    """(m, n, 3) node positions of m independent equilibrium shapes of the open
    stiff chain: the first edge uniform on the sphere, each joint angle from
    p(φ) (w = tan²(φ/2) ~ e^{−βw}/(1+w)² dw, β = 2A/(h kT): an exponential
    proposal accepted with probability 1/(1+w)²), the azimuth uniform."""
    beta = 2.0 * a_over_kt / h
    ne = n - 1
    w = np.empty((m, ne - 1))
    todo = np.ones_like(w, dtype=bool)
    while todo.any():
        k = int(todo.sum())
        prop = rng.exponential(1.0 / beta, k)
        ok = rng.random(k) < 1.0 / (1.0 + prop) ** 2
        idx = np.flatnonzero(todo)[ok]
        w.flat[idx] = prop[ok]
        todo.flat[idx] = False
    cphi = (1 - w) / (1 + w)
    sphi = np.sqrt(np.clip(1 - cphi ** 2, 0, None))
    psi = rng.uniform(0, 2 * math.pi, w.shape)
    t = np.empty((m, ne, 3))
    v = rng.standard_normal((m, 3))
    t[:, 0] = v / np.linalg.norm(v, axis=1, keepdims=True)
    for j in range(1, ne):
        u = t[:, j - 1]
        a = np.where(np.abs(u[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
        e1 = np.cross(u, a)
        e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
        e2 = np.cross(u, e1)
        t[:, j] = (cphi[:, j - 1, None] * u + sphi[:, j - 1, None]
                   * (np.cos(psi[:, j - 1, None]) * e1 + np.sin(psi[:, j - 1, None]) * e2))
    x = np.zeros((m, n, 3))
    x[:, 1:] = h * np.cumsum(t, axis=1)
    return x


def tau_int(y, every=EVERY, c=5.0):
    """(τ_int, Var): y (time, chains); pooled autocorrelation over the chains,
    Sokal's automatic window."""
    y = y - y.mean()
    var = float(np.mean(y * y))
    f = y.shape[0]
    tau = every
    for k in range(1, f - 1):
        rho = float(np.mean(y[:-k] * y[k:])) / var
        tau += 2 * every * rho
        if k * every >= c * tau:
            return tau, var
    return math.nan, var        # the run is too short for the window


def summary(name, n, dt, wall, r2, exact, extra=""):
    chains = r2.shape[1]
    t_sim = r2.shape[0] * EVERY * chains
    tau, var = tau_int(r2)
    ns = t_sim / tau
    m, se = float(r2.mean()), math.sqrt(var / ns)
    print(f"| {name} | {n} | {dt:g} | {wall:.1f} | {t_sim:.0f} ({chains} × {r2.shape[0] * EVERY:g}) | "
          f"{tau:.2f} | {ns / wall:.1f} | {m / exact:.3f} ± {se / exact:.3f}{extra} |", flush=True)
    return ns / wall


def run_taichirod(dt, rods, t_eq, t_run, length, nodes, eta, seed=11, scheme="midpoint"):
    sc = tr.scene_from_dict({
        "rod": {"topology": "open", "length": length, "nodes": nodes, "perturbation": 0.0},
        "model": {"dynamics": "inertial"}, "drag": {"eta1": eta, "eta2": eta},
        "thermal": {"kT": 1.0, "seed": seed, "scheme": scheme},
        "run": {"dt": dt, "t_end": 1e6, "output_interval": 1.0}})
    ens = tr.Ensemble([sc] * rods)
    ens.set_state(x=equilibrium_chains(rods, nodes, sc.h, 1.0, np.random.default_rng(seed)), project=True)
    ens.advance_to(t_eq)             # compiles the kernels, settles v, ω, spin
    r2 = []
    t0 = time.perf_counter()
    for k in range(1, int(round(t_run / EVERY)) + 1):      # counted, so that t_run/EVERY samples are taken
        ens.advance_to(t_eq + k * EVERY)
        x = ens.x.to_numpy()
        d = x[:, -1] - x[:, 0]
        r2.append(np.einsum("bd,bd->b", d, d))
    wall = time.perf_counter() - t0
    if not np.all(np.isfinite(r2)):
        return wall, None
    return wall, np.asarray(r2)


def bd_forces(x, h, a, ks):
    """−∇E of the bead–spring chain (bonds + bending (2A/h)(1−c)/(1+c))."""
    b = x[:, 1:] - x[:, :-1]
    ln = np.sqrt(np.einsum("mjd,mjd->mj", b, b))
    u = b / ln[..., None]
    c = np.einsum("mjd,mjd->mj", u[:, :-1], u[:, 1:])
    dedc = -4.0 * a / (h * (1.0 + c) ** 2)                       # d/dc of (2A/h)(1−c)/(1+c)
    g = np.zeros_like(u)                                         # ∂E/∂u_j
    g[:, :-1] += dedc[..., None] * u[:, 1:]
    g[:, 1:] += dedc[..., None] * u[:, :-1]
    gb = (g - np.einsum("mjd,mjd->mj", g, u)[..., None] * u) / ln[..., None]   # ∂E/∂b_j (bending)
    gb += (ks * (ln - h))[..., None] * u                          # + bonds
    f = np.zeros_like(x)
    f[:, :-1] += gb
    f[:, 1:] -= gb
    return f


def run_bd(dt, chains, t_eq, t_run, length, nodes, eta, kappa, seed=12):
    h = length / (nodes - 1)
    a, kt = 1.0, 1.0
    ks = kappa * kt / h ** 2
    rng = np.random.default_rng(seed)
    x = equilibrium_chains(chains, nodes, h, a / kt, rng)
    zeta = np.full(nodes, eta * h)
    zeta[0] = zeta[-1] = 0.5 * eta * h
    mob = (dt / zeta)[None, :, None]
    amp = np.sqrt(2 * kt * dt / zeta)[None, :, None]
    per = int(round(EVERY / dt))
    assert abs(per * dt - EVERY) < 1e-9 * EVERY, "dt must divide 0.05"
    for _ in range(int(round(t_eq / EVERY)) * per):
        x += mob * bd_forces(x, h, a, ks) + amp * rng.standard_normal(x.shape)
    r2 = []
    t0 = time.perf_counter()
    for _ in range(int(round(t_run / EVERY))):
        for _ in range(per):
            x += mob * bd_forces(x, h, a, ks) + amp * rng.standard_normal(x.shape)
        d = x[:, -1] - x[:, 0]
        r2.append(np.einsum("md,md->m", d, d))
    wall = time.perf_counter() - t0
    r2 = np.asarray(r2)
    if not np.all(np.isfinite(r2)) or r2.max() > (length * 1.5) ** 2:
        return wall, None
    return wall, r2


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs (noisier τ_int and ⟨R²⟩)")
    ap.add_argument("--length", type=float, default=5.0, help="L in units of Lp (default 5)")
    ap.add_argument("--nodes", type=int, default=16)
    ap.add_argument("--eta", type=float, default=2.0, help="the BD's drag per unit length")
    ap.add_argument("--ours", default="2:2e-3,2:4e-3,0.5:2e-3,2:6.25e-5:euler",
                    help="taichirod runs as η:dt[:scheme] (scheme midpoint, the default, or euler; '' for none); "
                         "the BD's samples/s does not depend on η (its τ_int and its stable dt both scale with η), "
                         "taichirod's dt limit does not")
    ap.add_argument("--rods", type=int, default=None, help="taichirod: rods in the ensemble (default 16; quick 8)")
    ap.add_argument("--bd-dts", default="2e-5", help="bead–spring steps (must divide 0.05; '' for none)")
    ap.add_argument("--bd-chains", type=int, default=None, help="bead–spring chains (default 16; quick 8)")
    ap.add_argument("--kappa", type=float, default=1000.0, help="bond stiffness k_s = κ kT/h²")
    ap.add_argument("--t-run", type=float, default=None, help="sampled time per chain, both methods (default 25; quick "
                    "20); the midpoint rows sample 4× as long")
    a = ap.parse_args(argv)
    t_run = a.t_run or (20.0 if a.quick else 25.0)
    a.rods = a.rods or (8 if a.quick else 16)
    a.bd_chains = a.bd_chains or (8 if a.quick else 16)
    t_eq = 2.0
    h = a.length / (a.nodes - 1)
    exact = stats.discrete_R2(a.nodes - 1, h, stats.discrete_joint_cos(1.0, h))
    print(f"L = {a.length:g} Lp, N = {a.nodes}, h = Lp/{1 / h:.3g}, kT = 1; exact discrete ⟨R²⟩ = {exact:.4f} "
          f"(continuum worm-like chain {stats.kratky_porod_R2(a.length, 1.0):.4f})")
    print("| method | N | dt | wall s | sim time (chains × t) | τ_int | samples/s | ⟨R²⟩ / exact ± SE |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for spec in (p for p in a.ours.split(",") if p):
        parts = spec.split(":")
        eta_ours, dt = float(parts[0]), float(parts[1])
        scheme = parts[2] if len(parts) > 2 else "midpoint"
        name = f"taichirod Ensemble ({a.rods} rods, inertial, η = {eta_ours:g}, {scheme})"
        # the midpoint rows are cheap: they sample 4× longer, so that their ⟨R²⟩ error is a fair one
        # (τ_int from 25 time units is itself noisy)
        t_row = t_run * (4 if scheme == "midpoint" else 1)
        wall, r2 = run_taichirod(dt, a.rods, t_eq, t_row, a.length, a.nodes, eta_ours, scheme=scheme)
        if r2 is None:
            print(f"| {name} | {a.nodes} | {dt:g} | {wall:.1f} | — | — | — | unstable |")
            continue
        summary(name, a.nodes, dt, wall, r2, exact)
    for dt in (float(s) for s in a.bd_dts.split(",") if s):
        wall, r2 = run_bd(dt, a.bd_chains, t_eq, t_run, a.length, a.nodes, a.eta, a.kappa)
        name = f"NumPy bead–spring BD ({a.bd_chains} chains, κ = {a.kappa:g}, η = {a.eta:g})"
        if r2 is None:
            print(f"| {name} | {a.nodes} | {dt:g} | {wall:.1f} | — | — | — | unstable |")
            continue
        summary(name, a.nodes, dt, wall, r2, exact)


if __name__ == "__main__":
    main()
