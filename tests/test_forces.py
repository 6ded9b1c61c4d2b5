"""Taichi node forces against central finite differences of the discrete energy.

`Simulation.forces()` (v = 0, so the drag vanishes; no contact) must equal
q = −∂E/∂x of the discrete energy of numerics §2,

    E(x) = Σ_i |κb_i|²/(2Γh) + Σ_i h (ω_i(x) − ω0)²/2,

where the twist density is *not* a function of the centreline alone: the
material angles θ are held fixed and only the reference twist moves,
ω_i(x) = ω_i⁰ + (ref_i(x) − ref_i(x⁰))/h. To have a genuine function ref_i(x)
to difference, each edge carries a reference director a_j⁰ ⊥ t_j⁰ at the base
configuration x⁰, and

    a_j(x)   = P(t_j⁰ → t_j(x)) a_j⁰                 (parallel transport),
    ref_i(x) = ∠_{t_i}( P(t_{i−1} → t_i) a_{i−1},  a_i )   (signed, about t_i),

whose gradient at x⁰ is ∂ref_i/∂e⁰ = κb_i/(2l⁰), ∂ref_i/∂e¹ = κb_i/(2l¹)
(discrete elastic rods, Bergou et al. 2008). Everything on the reference side
is NumPy, written here independently of the kernels.

Tolerances (relative to max_i |q_i|):
  - full force vs −∇E (central differences, step 1e-6·scale):   < 1e-6
  - bending force (ω ≡ ω0) vs −∇E_bend (diagnostics.bending_energy): < 1e-7
  - Σ_i q_i = 0 (translation invariance; bending and coupling):  < 1e-10
  - bending torque Σ x_i × q_i = 0 (rotation invariance):         < 1e-9
    (relative to max|x|·max|q|)
  - the coupling part does NOT conserve torque: at fixed θ a rigid rotation
    about k changes ref_i by k·(t_{i−1} − t_i), so its torque is exactly
    Σ_i (ω_i − ω0)(t_i − t_{i−1}) (taken up by the material angles, not by
    the centreline); that identity is checked to 1e-9, and that it is not 0.
  - the same comparison with the coupling sign flipped in the reference
    energy must fail by > 1e-2 (the test pins the sign).
"""

from __future__ import annotations

import numpy as np
import pytest

from taichirod import diagnostics as D
from taichirod.scene import scene_from_dict
from taichirod.simulation import Simulation

GAMMA = 0.7
OMEGA0 = 0.9
FD_REL_STEP = 1e-6


# -- independent NumPy reference ----------------------------------------------
def _edges(x, closed):
    return (np.roll(x, -1, axis=0) - x) if closed else np.diff(x, axis=0)


def _vertex_edges(n, closed):
    """(index of e⁰, index of e¹) for every coupled vertex, and the vertex ids."""
    if closed:
        i = np.arange(n)
        return (i - 1) % n, i, i
    i = np.arange(1, n - 1)
    return i - 1, i, i


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def _transport(u, v, a):
    """Rotate a by the rotation about u×v taking unit u to unit v (rowwise)."""
    c = _dot(u, v)[:, None]
    b = np.cross(u, v)
    ba = np.cross(b, a)
    return a + ba + np.cross(b, ba) / (1.0 + c)


def _signed_angle(p, a, axis):
    return np.arctan2(_dot(np.cross(p, a), axis), _dot(p, a))


def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _kb(x, closed):
    e = _edges(x, closed)
    i0, i1, _ = _vertex_edges(len(x), closed)
    e0, e1 = e[i0], e[i1]
    den = np.linalg.norm(e0, axis=1) * np.linalg.norm(e1, axis=1) + _dot(e0, e1)
    return 2.0 * np.cross(e0, e1) / den[:, None]


class RefRod:
    """Reference energy E(x) at fixed material angles around a base state x⁰."""

    def __init__(self, x0, omega_base, h, closed, rng):
        self.x0 = np.array(x0, dtype=np.float64)
        self.omega_base = np.array(omega_base, dtype=np.float64)
        self.h = h
        self.closed = closed
        self.i0, self.i1, self.iv = _vertex_edges(len(x0), closed)
        self.t0 = self._tangents(self.x0)
        a = rng.normal(size=self.t0.shape)
        a -= _dot(a, self.t0)[:, None] * self.t0
        self.a0 = a / np.linalg.norm(a, axis=1)[:, None]
        self.ref0 = self.ref_twist(self.x0)

    def _tangents(self, x):
        e = _edges(x, self.closed)
        return e / np.linalg.norm(e, axis=1)[:, None]

    def ref_twist(self, x):
        t = self._tangents(x)
        a = _transport(self.t0, t, self.a0)
        p = _transport(t[self.i0], t[self.i1], a[self.i0])
        return _signed_angle(p, a[self.i1], t[self.i1])

    def omega(self, x, sign=1.0):
        """ω at the coupled vertices for centreline x (θ fixed)."""
        dref = _wrap(self.ref_twist(x) - self.ref0)
        return self.omega_base[self.iv] + sign * dref / self.h

    def bending(self, x):
        kb = _kb(x, self.closed)
        return float(np.sum(kb * kb) / (2.0 * GAMMA * self.h))

    def twist(self, x, sign=1.0):
        # Vertices not coupled to the edges (open-rod ends) give a constant.
        return float(0.5 * self.h * np.sum((self.omega(x, sign) - OMEGA0) ** 2))

    def energy(self, x, sign=1.0):
        return self.bending(x) + self.twist(x, sign)


def fd_gradient(f, x, step):
    g = np.zeros_like(x)
    for idx in np.ndindex(*x.shape):
        xp = x.copy()
        xm = x.copy()
        xp[idx] += step
        xm[idx] -= step
        g[idx] = (f(xp) - f(xm)) / (2.0 * step)
    return g


def rel_err(q, ref):
    return float(np.max(np.abs(q - ref)) / np.max(np.abs(ref)))


# -- random non-planar configurations ----------------------------------------
def closed_config(rng, n=14):
    s = 2.0 * np.pi * np.arange(n) / n
    x = np.stack([np.cos(s), np.sin(s), 0.3 * np.sin(2.0 * s)], axis=1)
    return x + 0.08 * rng.normal(size=x.shape)


def open_config(rng, n=12):
    """Random walk with uneven edges (0.3–0.6) and turning angles ≲ 70°."""
    x = [np.zeros(3)]
    t = np.array([1.0, 0.0, 0.0])
    for _ in range(n - 1):
        t = t + 0.6 * rng.normal(size=3)
        t /= np.linalg.norm(t)
        x.append(x[-1] + rng.uniform(0.3, 0.6) * t)
    return np.array(x)


def make_case(closed, seed):
    rng = np.random.default_rng(seed)
    x = closed_config(rng) if closed else open_config(rng)
    n = len(x)
    raw = {
        "rod": {"topology": "closed" if closed else "open", "nodes": n, "length": 6.3 if closed else 4.7},
        "material": {"gamma": GAMMA, "omega0": OMEGA0},
    }
    scene = scene_from_dict(raw)
    sim = Simulation(scene)
    h = scene.h
    s = np.arange(n) / n
    # Non-uniform twist, well away from ω0 so the coupling force is sizeable.
    omega = OMEGA0 + 3.0 + 1.5 * np.sin(2.0 * np.pi * s) + 0.7 * rng.normal(size=n)
    if not closed:
        omega[0], omega[-1] = OMEGA0 - 3.0, OMEGA0 + 4.0   # must not reach the forces
    ref = RefRod(x, omega, h, closed, rng)
    # The edges are deliberately not of length h: no projection.
    sim.set_state(x, v=np.zeros_like(x), omega=omega, spin=np.zeros(n), project=False)
    q = sim.forces()
    sim.set_state(x, v=np.zeros_like(x), omega=np.full(n, OMEGA0), spin=np.zeros(n), project=False)
    q_bend = sim.forces()
    np.testing.assert_array_equal(sim.x.to_numpy()[0], x)   # state loaded untouched
    return dict(x=x, h=h, omega=omega, ref=ref, q=q, q_bend=q_bend, closed=closed,
                step=FD_REL_STEP * float(np.max(np.abs(x))))


@pytest.fixture(scope="module", params=["closed", "open"])
def case(request):
    closed = request.param == "closed"
    c = make_case(closed, seed=11 if closed else 23)
    # Shared finite-difference gradients (NumPy, 2·3N energy evaluations each).
    ref, x, step = c["ref"], c["x"], c["step"]
    c["g_full"] = fd_gradient(ref.energy, x, step)
    c["g_flip"] = fd_gradient(lambda y: ref.energy(y, sign=-1.0), x, step)
    c["g_bend"] = fd_gradient(lambda y: D.bending_energy(y, c["h"], GAMMA, c["closed"]), x, step)
    return c


# -- tests --------------------------------------------------------------------
def test_configuration_is_generic(case):
    x, closed = case["x"], case["closed"]
    l = np.linalg.norm(_edges(x, closed), axis=1)
    assert np.ptp(l) > 0.05 * case["h"] and np.max(np.abs(l - case["h"])) > 0.05 * case["h"]
    centred = x - x.mean(axis=0)
    assert np.linalg.svd(centred, compute_uv=False)[2] > 0.05   # not planar
    w = case["omega"] if closed else case["omega"][1:-1]
    assert np.ptp(w) > 0.5 and np.min(np.abs(w - OMEGA0)) > 0.0
    # The base state reproduces the given ω, and the two bending energies agree.
    np.testing.assert_allclose(case["ref"].omega(x), w, rtol=0, atol=1e-14)
    e_here = case["ref"].bending(x)
    assert e_here > 0.1
    assert abs(e_here - D.bending_energy(x, case["h"], GAMMA, closed)) <= 1e-13 * e_here


def test_reference_twist_gradient_is_kb_over_2l(case):
    """Sanity of the NumPy reference itself: ∂ref_i/∂e = κb_i/(2l) for e⁰ and e¹."""
    ref, x, step = case["ref"], case["x"], case["step"]
    e = _edges(x, case["closed"])
    l = np.linalg.norm(e, axis=1)
    kb = _kb(x, case["closed"])
    n = len(x)
    for k in range(len(ref.iv)):
        # ∂/∂x of ref_k, then compare with the chain rule of the analytic edge gradient.
        g = fd_gradient(lambda y: _wrap(ref.ref_twist(y) - ref.ref0)[k], x, step)
        want = np.zeros_like(x)
        d0 = kb[k] / (2.0 * l[ref.i0[k]])
        d1 = kb[k] / (2.0 * l[ref.i1[k]])
        for j, d in ((ref.i0[k], d0), (ref.i1[k], d1)):
            want[(j + 1) % n] += d
            want[j] -= d
        assert rel_err(g, want) < 1e-7


def test_full_force_is_minus_energy_gradient(case):
    err = rel_err(case["q"], -case["g_full"])
    print(f"{'closed' if case['closed'] else 'open'}: |q + ∇E|/|q| = {err:.2e}")
    assert err < 1e-6
    # The coupling really is exercised: it is a sizeable part of the force.
    assert rel_err(case["q_bend"], case["q"]) > 0.1


def test_bending_force_is_minus_bending_gradient(case):
    err = rel_err(case["q_bend"], -case["g_bend"])
    print(f"{'closed' if case['closed'] else 'open'}: |q_bend + ∇E_bend|/|q_bend| = {err:.2e}")
    assert err < 1e-7


def test_coupling_sign_is_pinned(case):
    err = rel_err(case["q"], -case["g_flip"])
    print(f"{'closed' if case['closed'] else 'open'}: flipped-sign error = {err:.2e}")
    assert err > 1e-2


def test_total_force_vanishes(case):
    for q in (case["q"], case["q_bend"], case["q"] - case["q_bend"]):
        assert np.max(np.abs(q.sum(axis=0))) < 1e-10 * np.max(np.abs(case["q"]))


def test_torque(case):
    x, q, qb, closed = case["x"], case["q"], case["q_bend"], case["closed"]
    scale = np.max(np.abs(x)) * np.max(np.abs(q))
    # Bending: rotation invariant, no torque.
    tau_b = np.cross(x, qb).sum(axis=0)
    assert np.max(np.abs(tau_b)) < 1e-9 * scale
    # Coupling: torque Σ_i (ω_i − ω0)(t_i − t_{i−1}), in general not zero.
    ref = case["ref"]
    e = _edges(x, closed)
    t = e / np.linalg.norm(e, axis=1)[:, None]
    excess = case["omega"][ref.iv] - OMEGA0
    want = (excess[:, None] * (t[ref.i1] - t[ref.i0])).sum(axis=0)
    tau_c = np.cross(x, q - qb).sum(axis=0)
    assert np.linalg.norm(want) > 1e-2 * scale
    assert np.max(np.abs(tau_c - want)) < 1e-9 * scale
    # Independent of the origin (the forces sum to zero).
    tau_shift = np.cross(x + np.array([3.0, -2.0, 5.0]), q).sum(axis=0)
    assert np.max(np.abs(tau_shift - (tau_c + tau_b))) < 1e-9 * scale * 4
