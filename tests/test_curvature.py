"""A rest curvature κ0 in the material frame (`taichirod.curvature`).

The reference energy here is NumPy written apart from the kernels: each edge
carries its material director, transported in time with its tangent (the
material angles held, Bergou et al. 2010), and

    E(x, θ) = Σ_i (A/2h) ½ Σ_{j ∈ {i−1, i}} |κ_i^j − h κ0_i|² + Σ_i h (ω_i − ω0)²/2,
    κ_i^j = (κb_i·m2^j, −κb_i·m1^j),   h ω_i = ∠_{t_i}(P(t_{i−1} → t_i) m1^{i−1}, m1^i).

Tolerances: forces and moments against central differences (step 1e-6 of the
scale) to 1e-6 of the largest; the free helix's radius and pitch within
0.5 % at N = 65 and their error falling as h² (ratio ≥ 3 for h halved); the
stress-free ring's shape to 1e-9; the tendril's Lk to 1e-10.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from taichirod import layout
from taichirod.diagnostics import curvature_binormal
from taichirod.scene import scene_from_dict
from taichirod.simulation import Simulation

FD_STEP = 1e-6


def _unit(a):
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def _transport(a, b, u):
    c = np.cross(a, b)
    return u + np.cross(c, u) + np.cross(c, np.cross(c, u)) / (1.0 + np.sum(a * b, axis=-1, keepdims=True))


def _angle(p, q, axis):
    return np.arctan2(np.sum(np.cross(p, q) * axis, axis=-1), np.sum(p * q, axis=-1))


def _edges(x, closed):
    return (np.roll(x, -1, axis=0) - x) if closed else np.diff(x, axis=0)


class Reference:
    """E(x, θ) about a base state (x⁰, ω⁰, the edge-0 director u0)."""

    def __init__(self, x, omega, u0, h, a, omega0, k0, closed):
        self.x0, self.h, self.a, self.omega0, self.k0, self.closed = x, h, a, omega0, k0, closed
        n = len(x)
        self.v = np.arange(n) if closed else np.arange(1, n - 1)
        self.ea = (self.v - 1) % n
        self.eb = self.v
        self.t0 = _unit(_edges(x, closed))
        m = np.empty_like(self.t0)
        m[0] = _unit(u0 - (u0 @ self.t0[0]) * self.t0[0])
        for j in range(1, len(m)):           # the twist turns the transported director
            p = _transport(self.t0[j - 1], self.t0[j], m[j - 1])
            ang = h * omega[j]
            m[j] = math.cos(ang) * p + math.sin(ang) * np.cross(self.t0[j], p)
        self.m0 = m
        self.w0 = omega[self.v]
        self.ang0 = self._angles(self.t0, m)

    def _angles(self, t, m):
        return _angle(_transport(t[self.ea], t[self.eb], m[self.ea]), m[self.eb], t[self.eb])

    def energy(self, x, dtheta=None):
        t = _unit(_edges(x, self.closed))
        m = _transport(self.t0, t, self.m0)
        if dtheta is not None:
            m = np.cos(dtheta)[:, None] * m + np.sin(dtheta)[:, None] * np.cross(t, m)
        d = (self._angles(t, m) - self.ang0 + np.pi) % (2 * np.pi) - np.pi
        w = self.w0 + d / self.h
        kb = curvature_binormal(x, self.closed)[self.v]
        m2 = np.cross(t, m)
        e = 0.0
        for ed in (self.ea, self.eb):
            ka = np.stack([np.sum(kb * m2[ed], axis=1), -np.sum(kb * m[ed], axis=1)], axis=1)
            e += 0.5 * np.sum((ka - self.h * self.k0[self.v]) ** 2)
        return self.a * e / (2 * self.h) + 0.5 * self.h * np.sum((w - self.omega0) ** 2)


def _state(n, h, closed, seed):
    """A smooth, bent and twisted configuration with edges of length h."""
    rng = np.random.default_rng(seed)
    s = np.arange(n if closed else n - 1)
    if closed:
        ph = 2 * np.pi * s / n
        t = np.stack([-np.sin(ph), np.cos(ph), 0.15 * np.sin(2 * ph + 0.3)], axis=1)
    else:
        t = np.stack([np.ones_like(s, dtype=float), 0.6 * np.sin(0.5 * s + 0.2), 0.4 * np.cos(0.35 * s)], axis=1)
    t = _unit(t + 0.05 * rng.standard_normal(t.shape))
    x = np.vstack([np.zeros(3), np.cumsum(h * t, axis=0)])
    x = x[:n]
    if closed:                      # close the ring: remove the gap along the curve, then renormalise
        e = _edges(x, True)
        e -= e.mean(axis=0)
        x = np.vstack([np.zeros(3), np.cumsum(h * _unit(e), axis=0)[:-1]])
    return x, rng


def _scene(closed, n, length, k0=None, table=None, overdamped=False, **extra):
    raw = {"rod": {"topology": "closed" if closed else "open", "length": length, "nodes": n,
                   "shape": "circle" if closed else "line", "perturbation": 0.0},
           "material": {"gamma": 0.8, "omega0": 0.7},
           "run": {"t_end": 1.0, "output_interval": 1.0}}
    if k0 is not None:
        raw["material"]["kappa0"] = k0
    if table is not None:
        raw["material"]["kappa0_table"] = table
    if overdamped:
        raw["model"] = {"dynamics": "overdamped"}
    for key, value in extra.items():
        sec, k = key.split("__")
        raw.setdefault(sec, {})[k] = value
    return scene_from_dict(raw)


CASES = [
    pytest.param(False, [1.3, -0.4], None, False, id="open-uniform-rk4path"),
    pytest.param(False, None, [[0.0, 0.5, 1.0], [0.4, -1.2, 0.3], [1.0, 2.0, -0.8]], False, id="open-varying-rk4path"),
    pytest.param(True, [1.1, 0.6], None, False, id="ring-uniform-rk4path"),
    pytest.param(True, None, [[0.0, 1.5, 0.0], [0.5, 0.2, 0.9], [1.0, 1.5, 0.0]], False, id="ring-varying-rk4path"),
    pytest.param(False, [1.3, -0.4], None, True, id="open-uniform-leanpath"),
    pytest.param(True, None, [[0.0, 1.5, 0.0], [0.5, 0.2, 0.9], [1.0, 1.5, 0.0]], True, id="ring-varying-leanpath"),
]


@pytest.mark.parametrize("closed, k0, table, overdamped", CASES)
def test_forces_and_moments_are_minus_the_gradient(closed, k0, table, overdamped):
    """q = −∂E/∂x at fixed material angles and the moment −∂E/∂θ_j on every
    edge (h·ṁ_j at rest inertial; h·ζ_r·m_j overdamped), central differences."""
    n, length = (16, 4.0) if closed else (12, 3.0)
    sc = _scene(closed, n, length, k0, table, overdamped)
    sim = Simulation(sc)
    h = sc.h
    x, rng = _state(n, h, closed, seed=3)
    omega = 0.7 + 0.8 * rng.standard_normal(n)
    if not closed:
        omega[0] = omega[-1] = 0.7           # a free end's ω is ω0 (no moment)
    sim.set_state(x=x, omega=omega)
    q = sim.forces()[0] if sim.B > 1 else sim.forces()
    ws = sim.ws.to_numpy()[0]
    par = sim._par_numpy()[0]
    u0 = par[layout.P_U0:layout.P_U0 + 3]
    k0v = np.stack([ws[:, layout.S_K1], ws[:, layout.S_K2]], axis=1)
    assert np.abs(k0v).max() > 0.1
    ref = Reference(x, omega, u0, h, sc.bending_stiffness, 0.7, k0v, closed)
    grad = np.zeros_like(x)
    for i in range(n):
        for c in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, c] += FD_STEP
            xm[i, c] -= FD_STEP
            grad[i, c] = (ref.energy(xp) - ref.energy(xm)) / (2 * FD_STEP)
    scale = np.abs(q).max()
    assert scale > 0.1
    assert np.abs(q + grad).max() / scale < 1e-6
    ne = n if closed else n - 1
    dth = np.zeros(ne)
    tq = np.zeros(ne)
    for j in range(ne):
        p, m = dth.copy(), dth.copy()
        p[j] += FD_STEP
        m[j] -= FD_STEP
        tq[j] = -(ref.energy(x, p) - ref.energy(x, m)) / (2 * FD_STEP)
    km = ws[:ne, layout.S_KM]
    moment = h * km * (sc.drag.rotational if overdamped else 1.0)
    assert np.abs(moment - tq).max() / np.abs(tq).max() < 1e-6
    # the rest curvature's own part is not small here (the test would not see a wrong sign otherwise)
    flat = Reference(x, omega, u0, h, sc.bending_stiffness, 0.7, 0.0 * k0v, closed)
    tq_flat = np.array([-(flat.energy(x, np.eye(ne)[j] * FD_STEP) - flat.energy(x, -np.eye(ne)[j] * FD_STEP))
                        / (2 * FD_STEP) for j in range(ne)])
    assert np.abs(tq - tq_flat).max() > 0.05 * np.abs(tq).max()


def _helix_measure(x, skip):
    """Radius and pitch of a helical centreline (its middle, `skip` nodes off each end):
    the axis from the Darboux vector, a circle fitted to the projection."""
    y = x[skip:len(x) - skip]
    e = np.diff(y, axis=0)
    t = _unit(e)
    kb = np.cross(t[:-1], t[1:])
    # the axis is ⊥ to every chord difference of a helix: the least singular vector of the t differences
    _, _, vt = np.linalg.svd(np.diff(t, axis=0))
    axis = vt[-1]
    if axis @ (y[-1] - y[0]) < 0:
        axis = -axis
    z = y @ axis
    p = y - np.outer(z, axis)
    b1 = _unit(np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0]))
    b2 = np.cross(axis, b1)
    u, w = p @ b1, p @ b2
    a_mat = np.stack([u, w, np.ones_like(u)], axis=1)          # Kåsa's algebraic circle fit
    sol = np.linalg.lstsq(a_mat, u * u + w * w, rcond=None)[0]
    cu, cw = sol[0] / 2, sol[1] / 2
    radius = math.sqrt(sol[2] + cu * cu + cw * cw)
    phi = np.unwrap(np.arctan2(w - cw, u - cu))
    slope = np.polyfit(phi, z, 1)[0]
    del kb
    return radius, abs(2 * math.pi * slope)


def _relaxed_helix(n, k, w0, length=4.0, integrator="implicit"):
    sc = _scene(False, n, length, k0=[k, 0.0], material__omega0=w0, material__gamma=1.0,
                drag__eta1=5.0, drag__eta2=5.0, run__integrator=integrator, run__t_end=60.0,
                run__output_interval=60.0)
    sim = Simulation(sc)
    sim.advance_to(60.0)
    return sim


@pytest.mark.parametrize("integrator", ["implicit", "rk4"])
def test_free_rod_relaxes_to_its_helix(integrator):
    """κ0 = (2, 0), ω0 = 1, L = 4: R = κ/(κ² + ω0²) = 0.4, pitch 2πω0/(κ² + ω0²) = 0.4π. At N = 65
    (h|κ0| = 0.125) the radius is 0.39 % large: the discrete rest state's vertices lie on a helix
    whose radius exceeds the continuum one by ≈ 0.245·(h|κ0|)² (measured at N = 33, 65, 129)."""
    k, w0 = 2.0, 1.0
    sim = _relaxed_helix(65, k, w0, integrator=integrator)
    radius, pitch = _helix_measure(sim.x.to_numpy()[0], skip=12)
    r_exact = k / (k * k + w0 * w0)
    p_exact = 2 * math.pi * w0 / (k * k + w0 * w0)
    assert abs(radius / r_exact - 1) < 5e-3
    assert abs(pitch / p_exact - 1) < 5e-3
    d = sim.diagnostics()
    assert abs(d["kappa1"] / k - 1) < 5e-3 and abs(d["kappa2"]) < 1e-6
    assert d["bending"] < 0.01 * (sim.scene.bending_stiffness * k * k * 6.0 / 2)   # near rest: E ≪ A κ0² L/2


def test_helix_converges_as_h_squared():
    """The radius and pitch errors at N = 33, 65 (same rod): measured ratios 3.97 and 4.7 (h²)."""
    k, w0 = 2.0, 1.0
    r_exact = k / (k * k + w0 * w0)
    p_exact = 2 * math.pi * w0 / (k * k + w0 * w0)
    errs = []
    for n in (33, 65):
        skip = (n - 1) // 5
        r, p = _helix_measure(_relaxed_helix(n, k, w0).x.to_numpy()[0], skip=skip)
        errs.append((abs(r / r_exact - 1), abs(p / p_exact - 1)))
    for c in range(2):
        assert errs[1][c] < errs[0][c] / 3.0, errs


def test_ring_at_its_rest_curvature_stays_a_circle():
    """A ring of radius R with κ0 = (1/R, 0), the material frame pointing to the
    centre (the default start frame on a curved start): no force, no moment,
    and after t = 10 still the same circle."""
    length, n = 2 * math.pi, 48
    h = length / n
    # the discrete ring's rest state: |κb| = 2 tan(π/n) at every vertex, so κ0 = 2 tan(π/n)/h is exact
    sc = _scene(True, n, length, k0=[2 * math.tan(math.pi / n) / h, 0.0], material__omega0=0.0,
                rod__perturbation=0.0, run__t_end=10.0)
    sim = Simulation(sc)
    q = sim.forces()
    assert np.abs(q).max() < 1e-10
    assert np.abs(sim.ws.to_numpy()[0, :, layout.S_TQ]).max() < 1e-10
    sim.advance_to(10.0)
    x = sim.x.to_numpy()[0]
    r = np.linalg.norm(x - x.mean(axis=0), axis=1)
    assert np.abs(r / r.mean() - 1).max() < 1e-6
    assert abs(np.ptp((x - x.mean(axis=0)) @ np.array([0.0, 0.0, 1.0]))) < 1e-6


def natural_ring_threshold(gamma: float) -> float:
    """K_c R of a planar ring of radius R with rest curvature K (κ0 = (K, 0), the frame's m1 pointing
    to the centre, untwisted): stable for 0 < K R < K_c R. Derived here: with the frame written as
    the circle's turned by a small rotation θ = (θ1, θ2, θ3) in (m1, m2, t) components, the
    Darboux vector is d0 − θ×d0 + ½θ×(θ×d0) + θ′ − ½θ×θ′ with d0 = (0, 1/R, 0); the ring carries
    the uniform moment A(1/R − K) and no force, so the second variation of
    ∫ A/2 [(κ1 − K)² + κ2²] + C/2 τ² over the out-of-plane modes θ1 = a cos ns, θ3 = b sin ns
    (closure: ∫θ1 = 0) is, with c = KR − 1 and Γ = C/A, positive iff
    (n² − 1)[Γ(n² − 1) − c² − (1 + Γ)c] > 0 (n = 1: the rigid rotations, neutral) and, for n = 0
    (the frame turned uniformly), K > 0. The n = 2 mode goes first:
    K_c R = 1 + [√((1 + Γ)² + 12Γ) − (1 + Γ)]/2 (= 2 at Γ = 1; 1 at Γ → 0). With K R = 1 it is
    Γ(n² − 1)² > 0: the stress-free ring is stable for every Γ."""
    return 1.0 + (math.sqrt((1 + gamma) ** 2 + 12 * gamma) - (1 + gamma)) / 2


def _natural_ring(n, k, gamma=1.0, **extra):
    extra = {"rod__perturbation": 0.0, **extra}
    return _scene(True, n, 2 * math.pi, k0=[k, 0.0], material__omega0=0.0, material__gamma=gamma, **extra)


@pytest.mark.parametrize("gamma", [1.0, pytest.param(2.0, marks=pytest.mark.slow), pytest.param(0.5, marks=pytest.mark.slow)])
def test_naturally_curved_ring_threshold_from_the_modes(gamma):
    """`taichirod modes` (its threshold search on material.kappa0.0) at N = 32 and 64, Richardson-
    extrapolated as h², against `natural_ring_threshold`: within 1e-3 (measured 2.0000 against 2 at
    Γ = 1; 2.3723 and 1.6861 against 2.3723 and 1.6861 at Γ = 2 and 0.5)."""
    from taichirod import modes as M
    vals = [M.threshold(_natural_ring(n, 1.0, gamma), "material.kappa0.0", 1.05, 3.5, tol=1e-9).value
            for n in (32, 64)]
    extrapolated = vals[1] + (vals[1] - vals[0]) / 3
    assert abs(extrapolated - natural_ring_threshold(gamma)) < 1e-3, (vals, extrapolated)


def test_naturally_curved_ring_modes_and_time_stepping_agree():
    """Above the threshold (K R = 3, Γ = 1, N = 32) the modes give one unstable out-of-plane n = 2
    pair (+0.859 per time unit, measured) and six neutral rigid motions (the rotations turning the
    frame with the body); RK4 from the n = 2 perturbation (1e-6 L) grows at that rate, fitted
    over t ∈ [3, 9], within 1 %. Below it (K R = 1.5) every non-neutral mode decays."""
    from taichirod import modes as M
    import taichirod as tr
    sc = _natural_ring(32, 3.0, rod__perturbation=1e-6, rod__perturbation_shape="mode", run__integrator="rk4",
                       run__t_end=10.0, run__output_interval=0.5)
    res = M.modes(sc, count=4)
    assert len(res.neutral) == 6
    lam = res.growth_rate
    assert lam > 0.5
    sim = tr.Simulation(sc)
    ts, amps = [], []
    for k in range(6, 19):
        sim.advance_to(0.5 * k)
        x = sim.x.to_numpy()[0]
        ts.append(sim.t)
        amps.append(np.abs(x[:, 2] - x[:, 2].mean()).max())
    rate = np.polyfit(ts, np.log(amps), 1)[0]
    assert amps[-1] < 1e-2 * sc.rod.length
    assert abs(rate / lam - 1.0) < 0.01, (rate, lam)
    assert M.modes(_natural_ring(32, 1.5), count=2).growth_rate < 0.0


def test_relax_finds_the_rest_helix_and_its_spectrum_is_stable():
    """`modes --relax` on a curved open rod (κ0 = (2, 0), ω0 = 1, N = 33): the relaxation reaches
    rest (residual < 1e-8) with the material frame carried along, the rest curvature |κ0| within
    1 %, and no mode grows."""
    from taichirod import modes as M
    sc = _scene(False, 33, 4.0, k0=[2.0, 0.0], material__omega0=1.0, material__gamma=1.0, drag__eta1=5.0,
                drag__eta2=5.0)
    res = M.modes(sc, count=4, relax=True)
    assert res.residual < 1e-8
    assert res.growth_rate < 1e-6
    k = np.linalg.norm(curvature_binormal(res.state["x"], False), axis=1)[8:-8] / sc.h
    assert abs(np.median(k) / 2.0 - 1) < 0.01


def _torsion(x, h):
    """Discrete torsion at the inner edges: the signed angle between consecutive binormals over h."""
    t = _unit(np.diff(x, axis=0))
    b = np.cross(t[:-1], t[1:])
    nb = np.linalg.norm(b, axis=1)
    return np.einsum("ij,ij->i", np.cross(b[:-1], b[1:]), t[1:-1]) / (nb[:-1] * nb[1:] * h)


def tendril_scene(nodes=81, t_end=800.0):
    """An intrinsically curved rod (κ0 = 2/length unit, ω0 = 0, L = 10) clamped at both ends,
    held nearly straight, then its end clamp brought in by half the length over t = 500."""
    return _scene(False, nodes, 10.0, k0=[0.0, 2.0], material__omega0=0.0, material__gamma=1.0,
                  rod__perturbation=0.01, rod__perturbation_shape="mode", rod__perturbation_mode=1,
                  ends__start="clamped", ends__end="clamped", ends__end_travel=[-5.0, 0.0, 0.0],
                  ends__end_travel_time=500.0, run__t_end=t_end, run__output_interval=100.0)


def test_tendril_perversion():
    """McMillen & Goriely 2002: released with both ends clamped (Lk = 0 held), the rod coils into
    two helices of opposite handedness joined by a perversion, at the middle for a symmetric start.
    Lk = Tw + Wr (Fuller's writhe about the start clamp) conserved to 1e-10 throughout."""
    sc = tendril_scene()
    sim = Simulation(sc)
    lk0 = sim.diagnostics()["Lk"]
    x0 = sim.x.to_numpy()[0].copy()
    for t in (100.0, 300.0, 500.0, 800.0):
        sim.advance_to(t)
        d = sim.diagnostics()
        assert abs(d["Lk"] - lk0) < 1e-10
    x = sim.x.to_numpy()[0]
    assert np.allclose(x[-2:] - x0[-2:], [-5.0, 0.0, 0.0], atol=1e-12)     # the clamp arrived exactly
    tau = _torsion(x, sc.h)
    m = len(tau)
    inner = slice(m // 10, m - m // 10)
    sign = np.sign(tau[inner])
    changes = np.nonzero(np.diff(sign))[0] + m // 10
    assert len(changes) == 1                      # one perversion …
    mid = (m - 1) / 2
    assert abs(changes[0] + 0.5 - mid) <= 1.5     # … at the middle
    left, right = np.median(tau[m // 10:m // 2 - 2]), np.median(tau[m // 2 + 2:m - m // 10])
    assert left * right < 0                       # opposite handedness
    assert min(abs(left), abs(right)) > 0.3       # and helical (|κ0| = 2)
    assert np.abs(tau + tau[::-1]).max() < 1e-9 * np.abs(tau).max()       # the halves are mirror images (1e-12)
    assert d["energy"] < 0.4 * sc.bending_stiffness * 2.0 ** 2 * 10.0 / 2    # a third of the straight rod's A κ0² L/2 (measured)


def _thermal_arc(nodes=32, kT=0.01, k=0.3):
    """A free rod (L = 10, A = 1, kT = 0.01: Lp = 100) whose rest shape is the planar arc of
    curvature k it starts on (the material frame turned to it: the start is at rest)."""
    return scene_from_dict({
        "rod": {"topology": "open", "nodes": nodes, "length": 10.0, "shape": "arc", "arc_angle": 10.0 * k,
                "perturbation": 0.0},
        "material": {"kappa0": [k, 0.0]}, "drag": {"eta1": 2.0, "eta2": 2.0},
        "thermal": {"kT": kT, "seed": 7}, "run": {"dt": 1e-3, "t_end": 1e6, "output_interval": 1.0}})


def _elastic_series(ens, sc, t_eq, t_end, every=0.1):
    bend, twist = [], []
    ens.advance_to(t_eq)
    t = t_eq
    while t < t_end - 1e-12:
        t += every
        ens.advance_to(t)
        for s in ens.snapshots():
            bend.append(s["bending_rest"])
            twist.append(0.5 * sc.h * np.sum(s["omega"][1:-1] ** 2))
    return np.asarray(bend), np.asarray(twist)


def test_noisy_curved_rod_keeps_its_edges_and_samples_near_kT():
    """Thermal noise about a curved rest shape (8 time units, 2 rods): edges to 1e-10, and the
    bending energy about κ0 at 2(N − 2)·kT/2 within 6 % (the 2 % check is in the slow set)."""
    from taichirod import stats
    from taichirod.simulation import Ensemble
    sc = _thermal_arc()
    ens = Ensemble([sc] * 2)
    bend, _ = _elastic_series(ens, sc, 1.0, 8.0)
    for s in ens.snapshots():
        le = np.linalg.norm(np.diff(s["x"], axis=0), axis=1)
        assert np.abs(le / sc.h - 1).max() < 1e-10
    m, _se = stats.block_mean(bend)
    assert abs(m / ((sc.rod.nodes - 2) * sc.thermal.kT) - 1) < 0.06


@pytest.mark.slow
def test_equipartition_about_a_curved_rest_shape():
    """4 rods × 58 time units (N = 32, Lp = 100 = 10 L, rest arc of curvature 0.3): the bending
    energy about κ0, ⟨E_b⟩ = 2(N − 2)·kT/2, within 2 % (measured 0.988 ± 0.003; the straight rod
    in the same set-up 0.991 ± 0.006: the discrete chain's tan²(φ/2) energy and the step), the
    twist energy (N − 2)·kT/2 and their sum 3(N − 2)·kT/2 (the quadratic modes about any rest
    shape: 3(N − 1) angles less the 3 rigid rotations) within 2 %."""
    from taichirod import stats
    from taichirod.simulation import Ensemble
    sc = _thermal_arc()
    n, kT = sc.rod.nodes, sc.thermal.kT
    bend, twist = _elastic_series(Ensemble([sc] * 4), sc, 2.0, 60.0)
    for series, dof in ((bend, 2 * (n - 2)), (twist, n - 2), (bend + twist, 3 * (n - 2))):
        m, se = stats.block_mean(series)
        want = dof * kT / 2
        assert abs(m / want - 1) < 0.02, (m / want, se / want)
        assert se < 0.012 * want


def test_rest_curvature_input_errors_name_the_key():
    from taichirod.errors import SceneError
    base = {"rod": {"topology": "open", "nodes": 33, "length": 4.0}}
    cases = [({"kappa0": [1.0]}, "material.kappa0: expected a list of 2 numbers"),
             ({"kappa0": [1.0, "x"]}, "material.kappa0: expected a list of 2 numbers"),
             ({"kappa0_table": [[0.0, 1.0, 0.0]]}, "material.kappa0_table: expected a list of rows"),
             ({"kappa0_table": [[0.1, 1.0, 0.0], [1.0, 1.0, 0.0]]}, "material.kappa0_table: expected s/L rising"),
             ({"kappa0_table": [[0.0, 1.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0, 0]]}, "material.kappa0_table: expected s/L"),
             ({"kappa0": [1.0, 0.0], "kappa0_table": [[0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]},
              "material.kappa0_table: expected either"),
             ({"kappa0": [9.0, 0.0]}, "material.kappa0: expected |κ0|·h <= 1")]
    for material, start in cases:
        with pytest.raises(SceneError) as info:
            scene_from_dict({**base, "material": material})
        assert str(info.value).startswith(start), str(info.value)


def test_check_prints_the_rest_helix(capsys):
    from pathlib import Path
    from taichirod.cli import main
    assert main(["check", str(Path(__file__).resolve().parents[1] / "scenes" / "curved_helix.toml")]) == 0
    out = capsys.readouterr().out
    assert "# rest shape: a helix of curvature |κ0| = 2 and torsion ω0 = 1: radius 0.4, pitch 1.25664" in out
