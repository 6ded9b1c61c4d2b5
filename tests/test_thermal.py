"""Thermal noise ([thermal]): reproducibility (seeds, streams, resume), the
laws that noise must not break (Lk, edges), and equilibrium statistics with
tolerances set by the estimated sampling error (block averages; seeds fixed).

The precise statistics (2 % and 3 % of the issue) take minutes and are in the
slow set (`-m slow`)."""

import math

import numpy as np
import pytest

import taichirod as tr
from taichirod import stats
from taichirod.errors import SceneError, UserError


def _scene(nodes=32, length=10.0, kT=0.01, dt=5e-4, model="inertial", eta=2.0, topology="open", **sections):
    d = {"rod": {"topology": topology, "nodes": nodes, "length": length, "perturbation": 0.0},
         "model": {"dynamics": model}, "drag": {"eta1": eta, "eta2": eta},
         "thermal": {"kT": kT, "seed": 7},
         "run": {"dt": dt, "t_end": 1e6, "output_interval": 1.0}}
    for k, v in sections.items():
        d.setdefault(k, {}).update(v)
    return tr.scene_from_dict(d)


def _arrays(sim):
    return [a.to_numpy() for a in (sim.x, sim.v, sim.omega, sim.spin)]


def _sample(ens, t_eq, t_end, every):
    """Snapshots of every rod at t_eq, t_eq + every, …"""
    out = []
    t = 0.0
    ens.advance_to(t_eq)
    t = t_eq
    while t < t_end - 1e-12:
        t += every
        ens.advance_to(t)
        out.extend(ens.snapshots())
    return out


def _energies(snaps, n, h):
    """(series, degrees of freedom) of the kinetic (3N − (N − 1): the edges are
    the constraints), spin (N − 1 edges) and twist (N − 2 interior vertices;
    ω held at the free ends) energies of an open rod's snapshots."""
    mu = np.full(n, h)
    mu[0] = mu[-1] = 0.5 * h
    ke = np.array([0.5 * np.sum(mu * np.sum(s["v"] ** 2, 1)) for s in snaps])
    sp = np.array([0.5 * h * np.sum(s["spin"][:n - 1] ** 2) for s in snaps])
    tw = np.array([0.5 * h * np.sum(s["omega"][1:-1] ** 2) for s in snaps])
    return ((ke, 2 * n + 1), (sp, n - 1), (tw, n - 2))


def _joint_cos(snaps):
    """⟨cos φ⟩ over the joints of each snapshot."""
    out = []
    for s in snaps:
        e = np.diff(s["x"], axis=0)
        t = e / np.linalg.norm(e, axis=1)[:, None]
        out.append(np.mean(np.sum(t[:-1] * t[1:], 1)))
    return np.asarray(out)


def test_same_seed_same_run_and_every_rod_its_own_stream():
    sc = _scene(nodes=12, length=1.0, kT=0.05, dt=1e-3)
    a, b = tr.Simulation(sc), tr.Simulation(sc)
    a.advance_to(0.2)
    b.advance_to(0.2)
    for u, w in zip(_arrays(a), _arrays(b)):
        assert np.array_equal(u, w)
    other = tr.Simulation(_scene(nodes=12, length=1.0, kT=0.05, dt=1e-3, thermal={"seed": 8}))
    other.advance_to(0.2)
    assert not np.array_equal(_arrays(other)[0], _arrays(a)[0])
    ens = tr.Ensemble([sc, sc])
    ens.advance_to(0.2)
    x = ens.x.to_numpy()
    assert np.array_equal(x[0], _arrays(a)[0][0])          # rod 0 of a batch is the single run's stream
    assert np.abs(x[1] - x[0]).max() > 1e-6                 # rod 1 draws its own


def test_resume_is_bit_identical():
    sc = _scene(nodes=12, length=1.0, kT=0.05, dt=1e-3, model="overdamped")
    whole = tr.Simulation(sc)
    whole.advance_to(0.1)           # checkpoints are written at output times, where every run lands
    whole.advance_to(0.3)
    first = tr.Simulation(sc)
    first.advance_to(0.1)
    state = first.state_dict()
    second = tr.Simulation(sc)
    second.load_state_dict(state)
    second.advance_to(0.3)
    for u, w in zip(_arrays(whole), _arrays(second)):
        assert np.array_equal(u, w)


@pytest.mark.parametrize("model", ["inertial", "overdamped"])
def test_noisy_ring_keeps_lk_and_edges(model):
    """A twisted ring with contact at kT = 0.05 (Lp = 20 = 3.2 L): Tw and Wr
    fluctuate, Tw + Wr does not (to round-off), edges stay exact."""
    sc = _scene(nodes=48, length=2 * math.pi, kT=0.05, dt=2e-4 if model == "inertial" else 5e-5, model=model,
                topology="closed", twist={"total": 1.2}, contact={"enabled": True})
    sim = tr.Simulation(sc)
    lk, tw = [], []
    for k in range(1, 11):
        sim.advance_to(0.05 * k)
        d = sim.diagnostics()
        lk.append(d["Lk"])
        tw.append(d["Tw"])
        x = sim.snapshot()["x"]
        e = np.linalg.norm(np.roll(x, -1, 0) - x, axis=1)
        assert np.abs(e - sc.h).max() < 1e-12
    assert np.std(tw) > 1e-3                          # the noise moves the twist…
    assert np.abs(np.asarray(lk) - 1.2).max() < 1e-10  # …and Lk stays put


def test_equipartition_inertial():
    """⟨kinetic⟩ = (3N − (N − 1))·kT/2 (the edges are the constraints),
    ⟨spin⟩ = (N − 1)·kT/2, ⟨twist⟩ = (N − 2)·kT/2 (ω held at the free ends):
    within 4 standard errors (≈ 3–6 %) at dt·ω_max ≈ 0.02 (2 % in the slow set)."""
    n, kT = 32, 0.01
    sc = _scene(nodes=n, kT=kT)
    snaps = _sample(tr.Ensemble([sc] * 4), 2.0, 60.0, 0.1)
    for series, dof in _energies(snaps, n, sc.h):
        m, se = stats.block_mean(series)
        want = dof * kT / 2
        assert abs(m - want) < 4 * se + 0.005 * want, (m, se, want)
        assert se < 0.02 * want           # the test resolves an error of 8 %


def test_bending_angles_sample_the_stiff_chain():
    """1 − ⟨cos φ⟩ of the joints against the exact discrete value of the stiff
    ensemble (independent joints with weight exp(−(2A/(h kT)) tan²(φ/2)) sin φ),
    with the Fixman force; N = 32, L = 10, Lp = 100."""
    n, kT = 32, 0.01
    sc = _scene(nodes=n, kT=kT)
    ens = tr.Ensemble([sc] * 4)
    m, se = stats.block_mean(_joint_cos(_sample(ens, 5.0, 40.0, 0.1)))
    exact = 1.0 - stats.discrete_joint_cos(1.0 / kT, sc.h)
    assert abs((1.0 - m) - exact) < 4 * se + 0.01 * exact, (1.0 - m, se, exact)


def _log_det_gram(x, closed, h):
    """ln det G of the constraint Gram matrix with inverse node weights 1/μ_i
    (μ = h, h/2 at an open rod's end nodes), from positions (NumPy)."""
    n = len(x)
    e = (np.roll(x, -1, 0) - x) if closed else np.diff(x, axis=0)
    t = e / np.linalg.norm(e, axis=1)[:, None]
    iw = np.full(n, 1.0 / h)
    if not closed:
        iw[0] = iw[-1] = 2.0 / h
    ne = len(t)
    g = np.zeros((ne, ne))
    for j in range(ne):
        jp = (j + 1) % n
        g[j, j] = iw[j] + iw[jp]
        if closed or j < ne - 1:
            k = (j + 1) % ne
            g[j, k] = g[k, j] = -iw[jp] * t[j].dot(t[k])
    return np.linalg.slogdet(g)[1]


@pytest.mark.parametrize("topology", ["open", "closed"])
def test_fixman_force_is_minus_the_gradient_of_half_kT_ln_det_G(topology):
    """The kernel's Fixman force (fixman = true minus false, same state, no
    noise drawn) against central differences of (kT/2)·ln det G: 1e-6
    relative, on a random bent configuration (open and closed, the ring
    through the Woodbury correction)."""
    kT, n = 0.7, 12
    closed = topology == "closed"
    rng = np.random.default_rng(3)
    s = np.linspace(0.0, 2 * math.pi, n, endpoint=not closed)
    x = np.stack([np.cos(s), np.sin(s), 0.3 * np.sin(2 * s)], 1) + 0.05 * rng.standard_normal((n, 3))
    q = {}
    for fix in (True, False):
        sc = _scene(nodes=n, length=2 * math.pi, kT=kT, model="overdamped", topology=topology,
                    thermal={"fixman": fix}, twist={"total": 0.0} if closed else {})
        sim = tr.Simulation(sc)
        sim.set_state(x=x, project=True)
        sim._evaluate()
        q[fix] = sim.wv.to_numpy()[0, :, tr.layout.V_Q]
        xs = sim.x.to_numpy()[0]
    force = q[True] - q[False]
    num = np.zeros_like(xs)
    eps = 1e-6
    for i in range(n):
        for c in range(3):
            xp, xm = xs.copy(), xs.copy()
            xp[i, c] += eps
            xm[i, c] -= eps
            num[i, c] = -0.5 * kT * (_log_det_gram(xp, closed, sc.h) - _log_det_gram(xm, closed, sc.h)) / (2 * eps)
    assert np.abs(force).max() > 1e-3
    assert np.abs(force - num).max() < 1e-6 * np.abs(num).max() + 1e-9, np.abs(force - num).max()


def test_thermal_input_errors():
    with pytest.raises(SceneError, match="run.dt"):
        _scene(run={"dt": "auto"})
    with pytest.raises(SceneError, match="thermal.kT"):
        _scene(run={"integrator": "rk4", "dt": 1e-4})
    with pytest.raises(SceneError, match="ends.start"):
        _scene(ends={"start": "clamped"})
    with pytest.raises(SceneError, match="drag.tangential_ratio"):
        _scene(model="overdamped", drag={"tangential_ratio": 0.5})
    with pytest.raises(SceneError, match="thermal.kT"):
        _scene(kT=-1.0)
    with pytest.raises(UserError, match="thermal.kT"):
        tr.Ensemble([_scene(), _scene(kT=0.0)])


# -- the precise statistics (slow set) ---------------------------------------------


@pytest.mark.slow
def test_equipartition_to_two_percent():
    """The same laws as `test_equipartition_inertial` with 8 rods over 200
    time units: kinetic, spin and twist energies within 2 %."""
    n, kT = 32, 0.01
    sc = _scene(nodes=n, kT=kT)
    snaps = _sample(tr.Ensemble([sc] * 8), 2.0, 200.0, 0.1)
    for series, dof in _energies(snaps, n, sc.h):
        m, se = stats.block_mean(series)
        want = dof * kT / 2
        assert abs(m / want - 1.0) < 0.02, (m, se, want)
        assert se < 0.008 * want


@pytest.mark.slow
def test_fixman_force_on_a_rough_chain():
    """h = Lp/3.1 (N = 32, L = 10 Lp): with the Fixman force the joints sample
    the stiff chain's exact 1 − ⟨cos φ⟩ (within 2 %), and so does the per-joint
    persistence length −h/ln⟨cos φ⟩; the rigid-rod ensemble (fixman = false)
    bends more (√det G favours bent joints), by more than 3 %."""
    kT = 1.0
    res = {}
    for fix in (True, False):
        sc = _scene(nodes=32, kT=kT, dt=1.25e-4, thermal={"fixman": fix})
        ens = tr.Ensemble([sc] * 8)
        c = _joint_cos(_sample(ens, 2.0, 40.0, 0.1))
        res[fix] = stats.block_mean(c)
    h = sc.h
    c_ex = stats.discrete_joint_cos(1.0 / kT, h)
    m, se = res[True]
    assert abs((1.0 - m) / (1.0 - c_ex) - 1.0) < 0.02, (1.0 - m, se, 1.0 - c_ex)
    assert abs(math.log(c_ex) / math.log(m) - 1.0) < 0.02
    m_off, se_off = res[False]
    assert (1.0 - m_off) / (1.0 - c_ex) > 1.03, (1.0 - m_off, se_off, 1.0 - c_ex)


@pytest.mark.slow
def test_twist_variance_of_an_open_rod():
    """Var(Tw) = (N − 2)·h·kT/(4π²C) (interior ω_i independent, variance kT/(Ch);
    ω held at the free ends) within 3 %: L = 1, N = 8, critically damped twist
    waves (η2 = 2π), 16 rods over 800 time units."""
    n, kT = 8, 0.01
    sc = _scene(nodes=n, length=1.0, kT=kT, dt=5e-4, drag={"eta1": 5.0, "eta2": 2 * math.pi})
    ens = tr.Ensemble([sc] * 16)
    ens.advance_to(2.0)
    t, tw = 2.0, []
    while t < 800.0:
        t += 0.05
        ens.advance_to(t)
        tw.append(sc.h * ens.omega.to_numpy()[:, 1:-1].sum(1) / (2 * math.pi))
    m, se = stats.block_mean(np.concatenate(tw) ** 2)
    want, _ = stats.twist_variance_open(n, sc.h, kT)
    assert abs(m / want - 1.0) < 0.03, (m, se, want)
    assert se < 0.02 * want


def _wlc_extension(length, lp, f_over_kT, lmax=60):
    """⟨z⟩ of the continuum worm-like chain of finite length (free end
    orientations, one end held, force f ẑ on the other): Z = ⟨0|exp(−L H)|0⟩
    with H = −∇²/(2Lp) − (f/kT) cos θ in the Legendre basis (m = 0; ⟨l|cos θ|l+1⟩
    = (l+1)/√((2l+1)(2l+3))), ⟨z⟩ = ∂ln Z/∂(f/kT) by a central difference."""
    def log_z(phi):
        ll = np.arange(lmax + 1)
        off = -phi * (ll[:-1] + 1) / np.sqrt((2 * ll[:-1] + 1) * (2 * ll[:-1] + 3))
        w, v = np.linalg.eigh(np.diag(ll * (ll + 1) / (2 * lp)) + np.diag(off, 1) + np.diag(off, -1))
        return math.log(np.sum(v[0] ** 2 * np.exp(-length * (w - w[0])))) - length * w[0]
    d = 1e-5 * max(1.0, f_over_kT)
    return (log_z(f_over_kT + d) - log_z(f_over_kT - d)) / (2 * d)


# f·Lp/kT and the number of rods given to each (the low forces lean on the
# transverse estimator; f = 1 needs the most for the direct one)
FORCES = {0.1: 6, 0.3: 6, 1.0: 32, 3.0: 6, 10.0: 6}


@pytest.mark.slow
def test_force_extension_of_a_tethered_rod():
    """A rod pinned at s = 0 (orientation free) and pulled at its free end by
    f ẑ, f·Lp/kT = 0.1, 0.3, 1, 3, 10 (L = Lp, N = 8, kT = 1, dt = 5e-5; one
    ensemble of 56 rods, each its own noise stream, sampled every 0.05 over
    35 time units after 3), against the exact discrete chain's ⟨z⟩
    (`stats.discrete_force_extension`, a transfer matrix).

    Two estimators of ⟨z⟩: the direct mean of z = (x_N − x_0)·ẑ, and the
    transverse one (f/kT)·⟨(Δx² + Δy²)/2⟩. The latter is exact in
    equilibrium: the bending energy and the sampled measure are invariant
    under rotations about the pinned node, so ⟨X·∇H⟩ = kT⟨div X⟩ for the
    field X = Δy·(rotation about x̂) gives f⟨Δy²⟩ = kT⟨z⟩ (the pendulum
    relation of magnetic tweezers). Its relative spread is ≈ 1 at any force,
    where z's is ≈ 20 at f·Lp/kT = 0.1, so it resolves the low forces.

    Tolerance: 3 SE + 2 % (the 2 % for the scheme's bias at this dt). The
    transverse estimator is tested at every force and must have SE < 5 %;
    the direct one at every force, with SE < 5 % required at f·Lp/kT ≥ 1
    (at 0.1 and 0.3 its SE is ≈ 100 % and 35 %: a consistency check only).
    The Marko–Siggia value (an L ≫ Lp interpolation) and the continuum
    worm-like chain of this length are printed for context."""
    n, kT, t_eq, t_end, every = 8, 1.0, 3.0, 38.0, 0.05
    scenes, which = [], []
    for f, rods in FORCES.items():
        sc = _scene(nodes=n, length=1.0, kT=kT, dt=5e-5, thermal={"seed": 5},
                    ends={"start": "pinned", "end_force": [0.0, 0.0, f]})
        scenes += [sc] * rods
        which += [f] * rods
    which = np.asarray(which)
    ens = tr.Ensemble(scenes)
    ens.advance_to(t_eq)
    t, d = t_eq, []
    while t < t_end - 1e-12:
        t += every
        ens.advance_to(t)
        x = ens.x.to_numpy()
        d.append(x[:, -1] - x[:, 0])
    d = np.asarray(d)                                   # (time, rod, 3)
    h = scenes[0].h
    failures = []
    for f in FORCES:
        sel = which == f
        exact = stats.discrete_force_extension(n - 1, h, 1.0 / kT, f / kT)
        zm, zse = stats.rod_block_mean(d[:, sel, 2])
        pm, pse = stats.rod_block_mean(0.5 * (f / kT) * (d[:, sel, 0] ** 2 + d[:, sel, 1] ** 2))
        r, rse, q, qse = zm / exact, zse / exact, pm / exact, pse / exact
        print(f"f·Lp/kT = {f:g}: direct {r:.3f} ± {rse:.3f}, transverse {q:.3f} ± {qse:.3f} of the exact "
              f"discrete ⟨z⟩ = {exact:.4f} ({sel.sum()} rods × {t_end - t_eq:g}); continuum WLC "
              f"{_wlc_extension(1.0, 1.0 / kT, f / kT):.4f}, Marko–Siggia (L ≫ Lp) "
              f"{stats.marko_siggia_extension(f, 1.0 / kT, kT):.4f}")
        if not (abs(q - 1.0) < 3 * qse + 0.02 and qse < 0.05):
            failures.append(("transverse", f, q, qse))
        if not abs(r - 1.0) < 3 * rse + 0.02 or (f >= 1.0 and rse >= 0.05):
            failures.append(("direct", f, r, rse))
    assert not failures, failures
