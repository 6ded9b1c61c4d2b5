"""Linear stability of a rod state without time stepping.

`modes(scene_or_simulation)` linearises the scene's own dynamics (the
package's evaluation kernels, so exactly the simulated model) about a state
and returns the eigenvalues of largest real part with their eigenvectors.

State and right-hand side
-------------------------
Inertial model (paper eqs. 5–7, 13, as a first-order system, numerics §2):
y = (x, v, ω, m): node positions and velocities, twist density at the
vertices, spin rate on the edges; f(y) = (ẋ, v̇, ω̇, ṁ) is what
`integrators.stage.evaluate_stage` leaves in the slots V_KX, V_KV, S_KW,
S_KM (the RK4 stage: velocity projection, eq. 19; forces; tension, eqs.
17–18; twist rates with the geometric term κB·Ṫ, eq. 12). Overdamped model:
y = (x, ω); f = (ẋ, ω̇) from `evaluate_overdamped` (V_KX and S_KW of the lean
evaluation) plus the geometric twist rate κB·Ṫ of ẋ, which that evaluation
leaves to the implicit integrator's exact update and which is added here
with `elastic.geometric_twist_rate`'s formula.

Constraint manifold and tangent space
-------------------------------------
The dynamics keeps y on a manifold M: |e_j|² = h² (edge lengths), e_j·Δv_j = 0
(their rate), held nodes fixed (x and v), ω at an open rod's end vertices
fixed (a free end's ω = ω0 + M/C is boundary data, not a degree of freedom),
a turned clamp's edge spin fixed, and for a closed rod the linking number
Lk = Tw + Wr, conserved by the flow. The tangent space T = ker C of the
constraint Jacobian C (dense; built here row by row: d(|e_j|²)/dx,
d(e_j·Δv_j)/d(x, v), unit rows for the held entries, and
dLk = (1/2π)[Σ h δω_i − Σ κb_i·(δe_{i−1}/(2l_{i−1}) + δe_i/(2l_i))], whose
x-part is −dWr: the discrete geometric twist rate makes d(Tw + Wr)/dt = 0
exactly, elastic.py) has an orthonormal basis Q (SVD null space).

Lk conservation: a uniform shift of ω changes Lk, so it is not in T; the
family of rings with other Lk (a zero eigenvalue of the unconstrained
Jacobian) is thereby excluded rather than reported as a neutral mode. The
material frame's angle is not a state variable of this model (only its
derivatives ω and m are), so its uniform spin is not a mode at all; a
uniform spin rate m is a neutral mode only without spin damping (η2 = 0).

Jacobian
--------
J Q by central differences, (f(y* + εq_k) − f(y* − εq_k))/(2ε), along each
tangent basis vector q_k (unit norm), ε = eps·L (L the rod length): complex
steps are not possible through Taichi's f64 kernels. The perturbed states
are not projected back onto M: the directional derivative along a tangent
vector is the same along the straight line as along any curve in M with
that tangent (f is smooth off M, the kernels use the actual edge lengths),
and central differences cancel the O(ε²) departure from M, so a projection
would only add cost and round-off. All 2·dim T states are evaluated in
batches of rods (an `Ensemble`), one kernel launch per batch. At an
equilibrium J maps T into T (M is invariant and f(y*) = 0), and Qᵀ J Q is
the exact restriction; at a non-equilibrium state (a Simulation mid-run,
`at=T`) it is the frozen-coefficient linearisation projected orthogonally
onto T (`ModeResult.residual` says how far the state is from rest).

Neutral modes
-------------
The symmetry generators are built analytically: rigid translations and
rotations about the centroid of the positions (those that keep the held
nodes fixed and move some node: a straight rod's rotation about its own axis
moves nothing and is not a mode), plus, without translational drag
(η1 = 0), the same rigid motions as velocities, and without spin damping
(η2 = 0) a uniform spin rate. In the orthonormal basis [S, W] of T (S the
generators, W the rest) J is block upper triangular (J S = 0), so the
non-neutral spectrum is that of Wᵀ J W, with no tolerance needed to tell a
near-threshold mode from a symmetry. The generators are reported as neutral
modes (eigenvalues of Sᵀ J S, zero to finite-difference accuracy); the
"leading" mode is the non-neutral mode of largest real part.
"""

from __future__ import annotations

import contextlib
import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import diagnostics as D
from . import layout as L
from .scene import Scene, scene_from_dict

# rods evaluated per kernel launch when forming the Jacobian
BATCH = 256
# default finite-difference step along a unit tangent vector, relative to the rod length: the
# truncation error of the eigenvalues is ∝ ε² (measured on a Zajac ring, N = 48: 9e-6 relative at
# 1e-6, 9e-8 at 1e-7), round-off ∝ 1/ε (≈ 4e-7 at 1e-9); 2e-8 sits between, ~1e-8 relative
EPS = 2e-8


@contextlib.contextmanager
def single_thread_blas():
    """Run the dense linear algebra on one BLAS thread. The matrices here are
    small (a few hundred rows) and OpenBLAS's threads, spinning against other
    processes on a loaded machine, made an eigenproblem 40× slower. The
    OpenBLAS builds NumPy and SciPy ship are found among the loaded
    libraries; without them this does nothing."""
    import ctypes

    found = []
    try:
        with open("/proc/self/maps") as fh:
            paths = {ln.split()[-1] for ln in fh if "openblas" in ln.lower() and ln.split()[-1].startswith("/")}
    except OSError:
        paths = set()
    for path in sorted(paths):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get, set_ in (("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
                          ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"),
                          ("openblas_get_num_threads", "openblas_set_num_threads")):
            if hasattr(lib, get) and hasattr(lib, set_):
                g, st = getattr(lib, get), getattr(lib, set_)
                st.argtypes = [ctypes.c_int]
                found.append((st, int(g())))
                st(1)
                break
    try:
        yield
    finally:
        for st, k in found:
            st(k)


# -- data ---------------------------------------------------------------------------

@dataclass
class Mode:
    """One eigenvalue λ of the linearised dynamics and its eigenvector.

    `dx`, `dv`, `domega`, `dspin`: the eigenvector's fields (complex; dv is
    None for the overdamped model), normalised to max |dx| (or |dω| for a pure
    twist mode) = 1 with the phase that makes the largest entry real.
    `kind`: 'in-plane', 'out-of-plane', 'bending' (a straight base state),
    'in+out-of-plane' (both bending shares large: the writhing modes of a
    twisted ring), 'twist', or for a neutral mode the symmetry ('translation', 'rotation',
    'rigid motion', 'spin'); `wavenumber`: the dominant Fourier component
    along a closed rod of the field that sets the kind; `nodes`: the sign
    changes of that field along an open rod; `parts`: the shares of the
    squared amplitude (`_classify`)."""
    eigenvalue: complex
    neutral: bool
    kind: str
    wavenumber: int | None
    nodes: int | None
    dx: np.ndarray
    dv: np.ndarray | None
    domega: np.ndarray
    dspin: np.ndarray | None
    parts: dict = field(default_factory=dict)

    @property
    def growth_rate(self) -> float:
        return float(self.eigenvalue.real)

    @property
    def frequency(self) -> float:
        return float(self.eigenvalue.imag)

    @property
    def description(self) -> str:
        if self.neutral:
            return f"neutral: {self.kind}"
        if self.wavenumber is not None:
            return f"{self.kind}, n = {self.wavenumber}"
        if self.nodes is not None:
            return f"{self.kind}, {self.nodes} nodes"
        return self.kind


@dataclass
class ModeResult:
    """The spectrum of one state. `modes`: the neutral modes first, then the
    `count` non-neutral modes of largest real part (descending); `spectrum`:
    every non-neutral eigenvalue (descending real part); `state`: the base
    state (x, v, omega, spin; v and spin zero for the overdamped model);
    `residual`: max |f(y*)| over the state's components (0 at rest);
    `tangent_dim`: dim T; `eps`: the finite-difference step used (absolute);
    `seconds`: wall time of the Jacobian and of the eigenproblem."""
    scene: Scene
    model: str
    closed: bool
    modes: list[Mode]
    spectrum: np.ndarray
    neutral_eigenvalues: np.ndarray
    state: dict
    residual: float
    tangent_dim: int
    eps: float
    evaluations: int
    seconds: dict = field(default_factory=dict)
    jacobian: np.ndarray | None = None      # Qᵀ J Q in the [S, W] basis (neutral block first)

    @property
    def neutral(self) -> list[Mode]:
        return [m for m in self.modes if m.neutral]

    @property
    def unstable(self) -> list[Mode]:
        return [m for m in self.modes if not m.neutral and m.growth_rate > 0.0]

    @property
    def leading(self) -> Mode:
        """The non-neutral mode of largest real part."""
        return next(m for m in self.modes if not m.neutral)

    @property
    def growth_rate(self) -> float:
        return self.leading.growth_rate


# -- scenes --------------------------------------------------------------------------

def with_values(scene: Scene, values: dict) -> Scene:
    """A copy of `scene` with dotted keys set (as `Ensemble.sweep` and `--set` do)."""
    raw = scene.as_dict()
    for s_ in raw:
        if isinstance(raw[s_], dict):
            raw[s_] = {k: v for k, v in raw[s_].items() if v is not None}
    for dotted, val in values.items():
        sec, k = dotted.split(".")
        raw.setdefault(sec, {})[k] = val
    return scene_from_dict(raw, name=scene.name, source=scene.source)


def base_scene(scene: Scene) -> Scene:
    """The scene without noise and, where the scene allows it, without its
    perturbation (rod.perturbation = 0): the state its perturbation is added
    to. A straight rod held at both ends needs its perturbation (the scene
    rules: without slack its tension is undetermined) and keeps it."""
    from .errors import SceneError

    over = {"thermal.kT": 0.0} if scene.thermal.kT > 0.0 else {}
    try:
        return with_values(scene, {**over, "rod.perturbation": 0.0})
    except SceneError:
        return with_values(scene, over) if over else scene


# -- the right-hand side through the kernels ---------------------------------------

class _Rhs:
    """f(y) for many states y at once, through an `Ensemble` of copies of the
    rod (its parameter row copied from the base simulation)."""

    def __init__(self, sim, batch: int = BATCH):
        from .simulation import Ensemble

        sc = sim.scene
        if sc.thermal.kT > 0.0:
            sc = with_values(sc, {"thermal.kT": 0.0})
        self.overdamped = sc.overdamped
        self.closed = sim.closed
        self.n = sim.n
        self.ne = self.n if self.closed else self.n - 1
        self.B = batch
        self.ens = Ensemble([sc] * batch, arch=sim.arch)
        par = np.tile(sim._par_numpy()[0], (batch, 1))
        par[:, L.P_KT] = 0.0
        self.ens._set_par(par)
        self.h = float(par[0, L.P_H])
        self.ens.set_state(x=np.zeros((batch, self.n, 3)) + sim.x.to_numpy()[:1])   # allocate at this n
        self.calls = 0

    # packing: inertial (x, v, ω, m[:ne]); overdamped (x, ω)
    def dim(self) -> int:
        return 3 * self.n + self.n if self.overdamped else 6 * self.n + self.n + self.ne

    def pack(self, x, v, omega, spin) -> np.ndarray:
        if self.overdamped:
            return np.concatenate([np.ravel(x), omega])
        return np.concatenate([np.ravel(x), np.ravel(v), omega, spin[:self.ne]])

    def unpack(self, y: np.ndarray):
        """(x, v, omega, spin) of state vectors y (..., dim); v, spin None when overdamped."""
        n, ne = self.n, self.ne
        lead = y.shape[:-1]
        x = y[..., :3 * n].reshape(lead + (n, 3))
        if self.overdamped:
            return x, None, y[..., 3 * n:4 * n], None
        v = y[..., 3 * n:6 * n].reshape(lead + (n, 3))
        return x, v, y[..., 6 * n:7 * n], y[..., 7 * n:7 * n + ne]

    def __call__(self, Y: np.ndarray) -> np.ndarray:
        Y = np.atleast_2d(Y)
        out = np.empty_like(Y)
        for a in range(0, len(Y), self.B):
            out[a:a + self.B] = self._batch(Y[a:a + self.B])
        return out

    def _batch(self, Y: np.ndarray) -> np.ndarray:
        from .integrators import stage as STG
        from .runtime import lean_compile

        k = len(Y)
        Yp = np.concatenate([Y, np.repeat(Y[:1], self.B - k, axis=0)]) if k < self.B else Y
        x, v, om, sp = self.unpack(Yp)
        e = self.ens
        e.x.from_numpy(np.ascontiguousarray(x))
        e.omega.from_numpy(np.ascontiguousarray(om))
        args = (e.x, e.v, e.omega, e.spin, e.wv, e.ws, e.par, e.cells, e.closed, e.feats)
        self.calls += 1
        if self.overdamped:
            e.v.fill(0.0)
            e.spin.fill(0.0)
            with lean_compile():
                STG.evaluate_overdamped(*args)
            xd = e.v.to_numpy()
            wd = e.ws.to_numpy()[:, :, L.S_KW] + geometric_rate(x, xd, self.h, self.closed)
            return np.concatenate([xd.reshape(self.B, -1), wd], axis=1)[:k]
        e.v.from_numpy(np.ascontiguousarray(v))
        spin = np.zeros((self.B, self.n))
        spin[:, :self.ne] = sp
        e.spin.from_numpy(spin)
        STG.evaluate(*args)                   # the RK4 stage: evaluate_stage
        wv = e.wv.to_numpy()
        ws = e.ws.to_numpy()
        return np.concatenate([wv[:, :, L.V_KX].reshape(self.B, -1), wv[:, :, L.V_KV].reshape(self.B, -1),
                               ws[:, :, L.S_KW], ws[:, :self.ne, L.S_KM]], axis=1)[:k]


def _edges(x, closed):
    return (np.roll(x, -1, axis=-2) - x) if closed else np.diff(x, axis=-2)


def geometric_rate(x: np.ndarray, xdot: np.ndarray, h: float, closed: bool) -> np.ndarray:
    """κB·Ṫ at every vertex (paper eq. 12, discrete: `elastic.geometric_twist_rate`),
    (κb·ė_{i−1}/(2l_{i−1}) + κb·ė_i/(2l_i))/h; 0 at an open rod's end vertices.
    x, xdot: (..., N, 3)."""
    e = _edges(x, closed)
    de = _edges(xdot, closed)
    le = np.linalg.norm(e, axis=-1)
    if closed:
        e0, e1, d0, d1, l0, l1 = (np.roll(e, 1, axis=-2), e, np.roll(de, 1, axis=-2), de, np.roll(le, 1, axis=-1), le)
    else:
        e0, e1, d0, d1, l0, l1 = e[..., :-1, :], e[..., 1:, :], de[..., :-1, :], de[..., 1:, :], le[..., :-1], le[..., 1:]
    kb = 2.0 * np.cross(e0, e1) / (l0 * l1 + np.einsum("...i,...i->...", e0, e1))[..., None]
    g = (np.einsum("...i,...i->...", kb, d0) / (2 * l0) + np.einsum("...i,...i->...", kb, d1) / (2 * l1)) / h
    if closed:
        return g
    out = np.zeros(x.shape[:-1])
    out[..., 1:-1] = g
    return out


# -- constraints and symmetries -------------------------------------------------------

def _held(par, n, closed):
    """(held node indices, start turned, end turned) from the parameter row."""
    if closed:
        return [], False, False
    h0, h1 = int(par[L.P_HOLD0]), int(par[L.P_HOLD1])
    nodes = list(range(h0)) + list(range(n - h1, n))
    return nodes, par[L.P_TWC0] > 0, par[L.P_TWC1] > 0


def constraint_jacobian(rhs: _Rhs, y: np.ndarray, par: np.ndarray) -> np.ndarray:
    """C(y): the rows whose null space is the tangent space (module docstring)."""
    n, ne, closed = rhs.n, rhs.ne, rhs.closed
    x, v, om, sp = rhs.unpack(y)
    dim = rhs.dim()
    ix = lambda i: slice(3 * i, 3 * i + 3)                          # noqa: E731
    iv = lambda i: slice(3 * n + 3 * i, 3 * n + 3 * i + 3)          # noqa: E731
    w0 = 3 * n if rhs.overdamped else 6 * n
    m0 = 7 * n
    rows = []
    e = _edges(x, closed)
    le = np.linalg.norm(e, axis=1)
    for j in range(ne):                                   # d|e_j|²/dx / (2 l_j)
        r = np.zeros(dim)
        jp = (j + 1) % n
        r[ix(jp)] += e[j] / le[j]
        r[ix(j)] -= e[j] / le[j]
        rows.append(r)
    if not rhs.overdamped:
        dv = _edges(v, closed)
        for j in range(ne):                               # d(e_j·Δv_j)/d(x, v) / l_j
            r = np.zeros(dim)
            jp = (j + 1) % n
            r[iv(jp)] += e[j] / le[j]
            r[iv(j)] -= e[j] / le[j]
            r[ix(jp)] += dv[j] / le[j]
            r[ix(j)] -= dv[j] / le[j]
            rows.append(r)
    held, turn0, turn1 = _held(par, n, closed)
    for i in held:
        for c in range(3):
            r = np.zeros(dim)
            r[3 * i + c] = 1.0
            rows.append(r)
            if not rhs.overdamped:
                r = np.zeros(dim)
                r[3 * n + 3 * i + c] = 1.0
                rows.append(r)
    if not closed:
        for i in (0, n - 1):                              # ω at the end vertices: boundary data
            r = np.zeros(dim)
            r[w0 + i] = 1.0
            rows.append(r)
        if not rhs.overdamped:
            for turned, j in ((turn0, 0), (turn1, ne - 1)):
                if turned:                                # a turned clamp's edge spins with the clamp
                    r = np.zeros(dim)
                    r[m0 + j] = 1.0
                    rows.append(r)
    else:                                                 # dLk = (1/2π)(Σ h δω − Σ κb·(δe⁰/2l⁰ + δe¹/2l¹))
        r = np.zeros(dim)
        r[w0:w0 + n] = rhs.h
        kb = D.curvature_binormal(x, True)
        l0 = np.roll(le, 1)
        for i in range(n):
            im, ip = (i - 1) % n, (i + 1) % n
            a0 = kb[i] / (2 * l0[i])                      # e⁰ = x_i − x_{i−1}
            a1 = kb[i] / (2 * le[i])                      # e¹ = x_{i+1} − x_i
            r[ix(i)] -= a0 - a1
            r[ix(im)] -= -a0
            r[ix(ip)] -= a1
        rows.append(r / (2 * math.pi))
    return np.array(rows)


def symmetry_generators(rhs: _Rhs, y: np.ndarray, par: np.ndarray, scene: Scene) -> list[tuple[str, np.ndarray]]:
    """(name, generator) of the neutral directions (module docstring), unnormalised."""
    n, dim = rhs.n, rhs.dim()
    x = rhs.unpack(y)[0]
    c = x.mean(axis=0)
    held, turn0, turn1 = _held(par, n, rhs.closed)
    rigid = []                                    # 6 rigid motions as (N, 3) displacement fields
    for k in range(3):
        d = np.zeros((n, 3))
        d[:, k] = 1.0
        rigid.append((f"translation {'xyz'[k]}", d))
    for k in range(3):
        axis = np.eye(3)[k]
        rigid.append((f"rotation about {'xyz'[k]}", np.cross(axis, x - c)))
    fields = [(nm, d) for nm, d in rigid]
    if held:
        # rigid motions that keep the held nodes fixed: the null space of their displacement
        R = np.stack([d[held].ravel() for _, d in rigid], axis=1)
        u, s, vt = np.linalg.svd(R)
        rank = int(np.sum(s > 1e-10 * max(1.0, s.max(initial=0.0))))
        coeff = vt[rank:].T
        fields = [("rigid motion about the held nodes", sum(coeff[a, k] * rigid[a][1] for a in range(6)))
                  for k in range(coeff.shape[1])]
    gens = []
    for nm, d in fields:
        g = np.zeros(dim)
        g[:3 * n] = d.ravel()
        gens.append((nm, g))
        if not rhs.overdamped and scene.drag.eta1 == 0.0:
            gv = np.zeros(dim)
            gv[3 * n:6 * n] = d.ravel()
            gens.append((nm + " (velocity)", gv))
    if not rhs.overdamped and scene.drag.eta2 == 0.0 and not (turn0 or turn1):
        g = np.zeros(dim)
        g[7 * n:7 * n + rhs.ne] = 1.0
        gens.append(("spin", g))
    return gens


def _orthonormal_in(Q: np.ndarray, gens, scale) -> tuple[np.ndarray, list[str]]:
    """Gram–Schmidt of the generators' tangent-space coordinates (Qᵀg), in
    order; a generator that adds less than 1e-8 of its norm (e.g. a rotation
    about a straight rod's axis, or a dependent one) is dropped."""
    basis, names = [], []
    for nm, g in gens:
        s = Q.T @ g
        norm0 = np.linalg.norm(g)
        if norm0 < 1e-12 * scale:
            continue
        for b in basis:
            s = s - (b @ s) * b
        if np.linalg.norm(s) > 1e-8 * norm0:
            for b in basis:                          # twice is enough
                s = s - (b @ s) * b
            basis.append(s / np.linalg.norm(s))
            names.append(nm)
    d = Q.shape[1]
    return (np.array(basis).T if basis else np.zeros((d, 0))), names


# -- classification -----------------------------------------------------------------

def _frame(x: np.ndarray, closed: bool):
    """Per-node tangent t, in-plane normal p and plane normal b of the base
    curve (b: the best-fit plane's normal; None for a straight rod)."""
    n = len(x)
    e = _edges(x, closed)
    t = np.zeros((n, 3))
    if closed:
        t = e + np.roll(e, 1, axis=0)
    else:
        t[:-1] += e
        t[1:] += e
    t /= np.linalg.norm(t, axis=1)[:, None]
    c = x - x.mean(axis=0)
    _, s, vt = np.linalg.svd(c, full_matrices=False)
    size = max(s[0], 1e-300)
    if s[1] < 1e-6 * size:
        return t, None, None
    b = vt[2]
    p = np.cross(b, t)
    return t, p, b


def _classify(x, closed, dx, dom, length):
    """(kind, wavenumber, nodes, parts) of a (real) mode shape. parts: the
    shares of the squared amplitude in the in-plane and out-of-plane
    displacement (normal to the rod; one "bending" share for a straight base
    state) and in the twist, with displacements in units of ℓ = L/2π and twist
    densities in units of 1/ℓ (so a unit-curvature bend and a unit twist
    weigh alike). kind: the largest share, "in+out-of-plane" when the
    smaller bending share is at least a third of the larger."""
    ell = length / (2 * math.pi)
    t, p, b = _frame(x, closed)
    dperp = dx - np.sum(dx * t, axis=1)[:, None] * t
    tw = np.sum(dom ** 2) * ell ** 2
    if b is None:
        _, _, vt = np.linalg.svd(dperp, full_matrices=False)
        comp_b = dperp @ vt[0]
        parts = {"bending": np.sum(dperp ** 2) / ell ** 2, "twist": tw}
    else:
        out = np.sum(dx * b, axis=1)
        inp = np.sum(dx * p, axis=1)
        parts = {"in-plane": np.sum(inp ** 2) / ell ** 2, "out-of-plane": np.sum(out ** 2) / ell ** 2, "twist": tw}
        comp_b = inp if parts["in-plane"] >= parts["out-of-plane"] else out
    total = sum(parts.values()) or 1.0
    parts = {k: float(v / total) for k, v in parts.items()}
    bend = 1.0 - parts["twist"]
    if parts["twist"] > bend:
        kind, comp = "twist", dom
    else:
        comp = comp_b
        if b is None:
            kind = "bending"
        else:
            lo, hi = sorted((parts["in-plane"], parts["out-of-plane"]))
            kind = ("in+out-of-plane" if lo >= hi / 3 else
                    "in-plane" if parts["in-plane"] >= parts["out-of-plane"] else "out-of-plane")
    if closed:
        f = np.abs(np.fft.rfft(comp))
        return kind, int(np.argmax(f)), None, parts
    big = np.abs(comp) > 1e-3 * max(np.abs(comp).max(), 1e-300)
    sg = np.sign(comp[big])
    return kind, None, int(np.sum(sg[1:] != sg[:-1])), parts


def _order(lam: np.ndarray) -> np.ndarray:
    """Descending real part; eigenvalues whose real parts agree to 1e-6 of the
    spectral scale (e.g. the damped oscillations of an inertial rod, all at
    −η/2) by ascending |Im λ|, so the slowest oscillations come first."""
    if len(lam) == 0:
        return np.zeros(0, int)
    idx = np.argsort(-lam.real, kind="stable")
    tol = 1e-6 * np.abs(lam).max()
    groups, cur = [], [idx[0]]
    for a, b in zip(idx[:-1], idx[1:]):
        if lam[a].real - lam[b].real <= tol:
            cur.append(b)
        else:
            groups.append(cur)
            cur = [b]
    groups.append(cur)
    return np.array([i for g in groups for i in sorted(g, key=lambda i: (abs(lam[i].imag), -lam[i].imag))])


def _normalise(vec: np.ndarray, rhs: _Rhs):
    """Phase and scale: the largest displacement (or twist) entry real and 1."""
    x, v, om, sp = rhs.unpack(vec)
    ref = x.ravel() if np.abs(x).max() > 0 else om
    k = int(np.argmax(np.abs(ref)))
    if abs(ref[k]) == 0:
        return vec
    return vec / ref[k]


# -- the spectrum ------------------------------------------------------------------

def _base_simulation(obj, at, relax_first):
    from .simulation import Simulation

    if isinstance(obj, Scene):
        if at is not None:
            sim = Simulation(obj)
            sim.advance_to(float(at))
            return sim
        if relax_first:
            return relax(obj).simulation_of(obj)
        return Simulation(base_scene(obj))
    sim = obj
    if at is not None:
        sim.advance_to(float(at))
    if relax_first:
        state = sim.snapshot()
        return relax(sim.scene, start=state).simulation_of(sim.scene)
    return sim


def modes(scene_or_simulation, count: int = 8, at: float | None = None, relax: bool = False,
          eps: float | None = None, keep_jacobian: bool = False) -> ModeResult:
    """The `count` non-neutral eigenvalues of largest real part (and the neutral
    modes) of the scene's dynamics linearised about a state, on the
    constraint manifold (module docstring).

    scene_or_simulation: a `Scene` (its initial state without the
    perturbation, `base_scene`) or a `Simulation` (its current state, rod 0).
    at: advance a Simulation (of the scene, with its perturbation) to this
    time first. relax: first drive the state to rest (`relax`). eps: the
    finite-difference step relative to the rod length (default `EPS`).
    keep_jacobian: keep Qᵀ J Q (in the [S, W] basis) in the result."""
    sim = _base_simulation(scene_or_simulation, at, relax)
    with single_thread_blas():
        return _spectrum(sim, count, eps, keep_jacobian)


@dataclass
class _Linear:
    """The linearisation of a simulation's state: f, its state vector y0,
    the tangent basis Q, A = Qᵀ J Q, f(y0)."""
    rhs: _Rhs
    par: np.ndarray
    y0: np.ndarray
    Q: np.ndarray
    A: np.ndarray
    f0: np.ndarray
    length: float
    step: float
    evaluations: int


_CACHE: dict = {}


def _evaluator(sim, batch: int) -> _Rhs:
    """A `_Rhs` for this simulation: the last one built for the same rod size,
    topology, model and kernel features is reused with the parameter row
    replaced (building the batch of rods costs more than a Jacobian of a
    small rod; `threshold` calls this once per value)."""
    key = (sim.n, sim.closed, sim.scene.overdamped, sim.feats & ~L.F_THERMAL, batch)
    rhs = _CACHE.get(key)
    if rhs is None:
        _CACHE.clear()
        rhs = _CACHE[key] = _Rhs(sim, batch=batch)
        return rhs
    par = np.tile(sim._par_numpy()[0], (batch, 1))
    par[:, L.P_KT] = 0.0
    rhs.ens._set_par(par)
    rhs.h = float(par[0, L.P_H])
    return rhs


def _linearise(sim, eps=None, batch: int = BATCH) -> _Linear:
    from scipy.linalg import null_space

    rhs = _evaluator(sim, batch)
    par = sim._par_numpy()[0]
    xs, vs, oms, sps = (a.to_numpy()[0] for a in (sim.x, sim.v, sim.omega, sim.spin))
    if sim.scene.overdamped:
        vs = np.zeros_like(xs)
        sps = np.zeros_like(oms)
    y0 = rhs.pack(xs, vs, oms, sps)
    length = float(np.sum(np.linalg.norm(_edges(xs, sim.closed), axis=1)))
    step = (EPS if eps is None else float(eps)) * length
    Q = null_space(constraint_jacobian(rhs, y0, par), rcond=1e-10)
    d = Q.shape[1]
    Y = np.concatenate([y0[None] + step * Q.T, y0[None] - step * Q.T, y0[None]])
    F = rhs(Y)
    JQ = (F[:d] - F[d:2 * d]).T / (2 * step)
    return _Linear(rhs, par, y0, Q, Q.T @ JQ, F[-1], length, step, len(Y))


def _spectrum(sim, count, eps, keep_jacobian, vectors: bool = True) -> ModeResult:
    from scipy.linalg import eig, null_space

    scene = sim.scene
    t0 = time.perf_counter()
    lin = _linearise(sim, eps)
    rhs, par, y0, Q, A, f0, length, step = lin.rhs, lin.par, lin.y0, lin.Q, lin.A, lin.f0, lin.length, lin.step
    xs, vs, oms, sps = rhs.unpack(y0)
    if sps is None:
        vs, sps = np.zeros_like(xs), np.zeros_like(oms)
    d = Q.shape[1]
    t1 = time.perf_counter()
    gens = symmetry_generators(rhs, y0, par, scene)
    S, names = _orthonormal_in(Q, gens, max(length, 1.0))
    k = S.shape[1]
    if k:
        Wc = null_space(S.T)                     # the complement of S in T (coordinates)
        U = np.concatenate([S, Wc], axis=1)
    else:
        U = np.eye(d)
    Ap = U.T @ A @ U
    lam_n = np.linalg.eigvals(Ap[:k, :k]) if k else np.zeros(0, complex)
    if vectors:
        lam, vec = eig(Ap[k:, k:])
    else:                                        # `threshold`: the eigenvalues only
        lam = np.linalg.eigvals(Ap[k:, k:])
        vec = np.zeros((len(lam), len(lam)), complex)
        vec[0] = 1.0
    order = _order(lam)
    lam, vec = lam[order], vec[:, order]
    t2 = time.perf_counter()
    out = []
    for j, nm in enumerate(names):
        g = Q @ S[:, j]
        gx, gv, gw, gm = rhs.unpack(g)
        out.append(Mode(complex(lam_n[j]), True, nm, None, None, gx, gv, gw, gm))
    for j in range(min(count, len(lam))):
        u = vec[:, j]
        z = np.concatenate([np.zeros(k, complex), u])
        if k and abs(lam[j]) > 1e-12:
            z[:k] = (Ap[:k, k:] @ u) / lam[j]          # the neutral part that makes it an eigenvector of J
        full = _normalise(Q @ (U @ z), rhs)
        fx, fv, fw, fm = rhs.unpack(full)
        re = full.real
        rx, _, rw, _ = rhs.unpack(re)
        kind, wn, nodes, parts = _classify(xs, sim.closed, rx, rw, length)
        out.append(Mode(complex(lam[j]), False, kind, wn, nodes, fx, fv, fw, fm, parts))
    fx0, fv0, fw0, fm0 = rhs.unpack(f0)
    parts = [np.abs(fx0).max(), np.abs(fw0).max()] + ([] if scene.overdamped else [np.abs(fv0).max(), np.abs(fm0).max()])
    state = {"x": xs, "v": vs, "omega": oms, "spin": sps[:rhs.ne],
             "tension": sim.snapshot()["tension"], "h": rhs.h}
    return ModeResult(scene=scene, model="overdamped" if scene.overdamped else "inertial", closed=sim.closed,
                      modes=out, spectrum=lam, neutral_eigenvalues=lam_n, state=state, residual=float(max(parts)),
                      tangent_dim=d, eps=step, evaluations=lin.evaluations,
                      seconds={"jacobian": t1 - t0, "eigen": t2 - t1},
                      jacobian=Ap if keep_jacobian else None)


# -- relaxation ------------------------------------------------------------------------

@dataclass
class Relaxed:
    """A state driven to rest. `x`, `omega`: the rest state; `residual`: the
    max-norm of the scene's own right-hand side there with zero velocities
    (inertial: the force per mass |F_i|/μ_i including tension, and the twist
    rates ṁ = ω_s, ω̇; overdamped: ẋ and ω̇); `force`: max |F_i|/μ_i alone
    (inertial) or ζ⊥|ẋ_i| (overdamped); `t`: the relaxation time used;
    `converged`: residual ≤ tol."""
    scene: Scene
    x: np.ndarray
    omega: np.ndarray
    residual: float
    force: float
    t: float
    converged: bool

    def simulation_of(self, scene: Scene | None = None):
        """A `Simulation` of `scene` (default the relaxed scene) at the rest state."""
        from .simulation import Simulation

        sim = Simulation(base_scene(scene or self.scene))
        sim.set_state(x=self.x, v=np.zeros_like(self.x), omega=self.omega, spin=np.zeros(len(self.omega)),
                      project=True)
        return sim


def rest_residual(scene: Scene, x: np.ndarray, omega: np.ndarray) -> tuple[float, float]:
    """(residual, force) of `Relaxed` for the state (x, ω) under `scene`'s dynamics."""
    sim = Relaxed(scene, x, omega, 0.0, 0.0, 0.0, False).simulation_of(scene)
    rhs = _Rhs(sim, batch=1)
    xs, oms = sim.x.to_numpy()[0], sim.omega.to_numpy()[0]
    f = rhs(rhs.pack(xs, np.zeros_like(xs), oms, np.zeros_like(oms)))[0]
    fx, fv, fw, fm = rhs.unpack(f)
    if scene.overdamped:
        force = float(np.abs(fx).max()) * scene.drag.eta1
        return float(max(np.abs(fx).max(), np.abs(fw).max())), force
    force = float(np.linalg.norm(fv, axis=1).max())
    return float(max(force, np.abs(fw).max(), np.abs(fm).max())), force


def relax(scene: Scene, start: dict | None = None, tol: float = 1e-9, t_max: float = 500.0,
          newton: int = 8) -> Relaxed:
    """Drive a scene's state to rest, from its initial state with its
    perturbation (or `start`: a snapshot-like dict with x and omega).

    1. Time stepping: the overdamped model of the same rod (velocity =
       mobility × force, twist by torque balance: the same rest states as the
       inertial model, ω uniform along a ring, no inertial ringing) with the
       implicit integrator's adaptive steps (Lk exact), until the residual of
       `scene`'s own dynamics (`rest_residual`) stops falling, is below
       max(tol, 1e-4) (close enough for Newton), or t_max is reached. Near rest the adaptive step hovers
       at its stability ceiling, and the residual there stalls around 1e-8–1e-5
       and can creep up again, so the time stepping only brings the state
       close.
    2. Newton's method on f = 0 in the tangent space of the overdamped
       model's constraints (edge lengths, held ends, Lk): z = −(QᵀJQ)⁺Qᵀf
       (least squares: the neutral directions are singular), positions then
       projected back onto exact edge lengths; at most `newton` steps, until
       the residual is below tol. From the nearby rest state it converges
       quadratically (to an unstable equilibrium as well, should the
       stepping have brought the state near one)."""
    from .simulation import Simulation

    over = {"model.dynamics": "overdamped", "run.integrator": "implicit", "run.dt": "auto", "thermal.kT": 0.0,
            "run.t_end": float(t_max)}
    rscene = with_values(scene, over)
    sim = Simulation(rscene)
    if start is not None:
        sim.set_state(x=start["x"], omega=start["omega"], project=True)
    t, dt_check, best = 0.0, 1.0, math.inf
    x, om = sim.x.to_numpy()[0], sim.omega.to_numpy()[0]
    res, force = rest_residual(scene, x, om)
    while res > max(tol, 1e-4) and t < t_max:
        t = min(t + dt_check, t_max)
        sim.advance_to(t)
        xn, omn = sim.x.to_numpy()[0], sim.omega.to_numpy()[0]
        rn, fn = rest_residual(scene, xn, omn)
        if rn >= best:                  # stalled: keep the best state so far
            break
        x, om, res, force, best = xn, omn, rn, fn, rn
        dt_check = min(2.0 * dt_check, 20.0)
    with single_thread_blas():
        for _ in range(newton):
            if res <= tol:
                break
            sim.set_state(x=x, v=np.zeros_like(x), omega=om, spin=np.zeros(len(om)), project=True)
            lin = _linearise(sim, batch=64)
            z = np.linalg.lstsq(lin.A, -(lin.Q.T @ lin.f0), rcond=1e-10)[0]
            xn, _, omn, _ = lin.rhs.unpack(lin.y0 + lin.Q @ z)
            sim.set_state(x=xn, v=np.zeros_like(xn), omega=omn, spin=np.zeros(len(omn)), project=True)
            xn, omn = sim.x.to_numpy()[0], sim.omega.to_numpy()[0]
            rn, fn = rest_residual(scene, xn, omn)
            if rn >= res:
                break
            x, om, res, force = xn, omn, rn, fn
    return Relaxed(scene, x, om, res, force, t, res <= tol)


# -- threshold -------------------------------------------------------------------------

@dataclass
class Threshold:
    """Where the leading non-neutral growth rate crosses zero. `value`: the key's
    value there; `samples`: every (value, growth rate) evaluated."""
    key: str
    value: float
    bracket: tuple[float, float]
    samples: list = field(default_factory=list)

    def __float__(self) -> float:
        return self.value


def threshold(scene: Scene, key: str, lo: float, hi: float, tol: float = 1e-6, count: int = 1,
              eps: float | None = None, scan: int = 6) -> Threshold:
    """The value of the dotted scene key (e.g. "twist.total") in [lo, hi] at
    which the leading non-neutral growth rate of `modes` (about the scene's
    unperturbed initial state) crosses zero: Brent's method (scipy brentq) to
    xtol = tol, from [lo, hi] or, when the rates there have the same sign,
    from the first sign change on `scan` equal subintervals."""
    from scipy.optimize import brentq

    from .errors import UserError

    samples = []

    from .simulation import Simulation

    def rate(v):
        sim = Simulation(base_scene(with_values(scene, {key: float(v)})))
        with single_thread_blas():
            r = _spectrum(sim, count, eps, False, vectors=False).growth_rate
        samples.append((float(v), r))
        return r

    a, b = float(lo), float(hi)
    ra, rb = rate(a), rate(b)
    if ra * rb > 0:
        grid = np.linspace(a, b, scan + 1)
        rates = [ra] + [rate(v) for v in grid[1:-1]] + [rb]
        for k in range(scan):
            if rates[k] * rates[k + 1] <= 0:
                a, b = grid[k], grid[k + 1]
                break
        else:
            raise UserError(f"threshold: the leading growth rate does not change sign for {key} in [{lo}, {hi}] "
                            f"(rates {', '.join(f'{r:.3g}' for r in rates)})")
    value = brentq(rate, a, b, xtol=tol, rtol=4 * np.finfo(float).eps)
    return Threshold(key, float(value), (a, b), samples)


# -- output ------------------------------------------------------------------------------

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
            "tension": st["tension"], "curvature": D.curvature(x, result.closed),
            "mode_dx": dx, "mode_domega": mode.domega.real}
    assert snap["x"].shape == (n, 3)
    return snap


def write_modes(result: ModeResult, out_dir, amplitude: float = 0.05) -> dict:
    """Write modes.csv (one row per mode), mode_KK.vtu (the base state plus
    amplitude·L × each mode, with the mode's displacement and twist as point
    data) and spectrum.png (the non-neutral spectrum in the complex plane, the
    reported modes marked). Returns {"csv", "vtu": [...], "png"} paths."""
    import meshio

    from .output import snapshot_mesh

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


# -- command line ----------------------------------------------------------------------

def parse_threshold(text: str) -> tuple[str, float, float]:
    """"twist.total=1.6:1.9" → ("twist.total", 1.6, 1.9)."""
    from .errors import UserError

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
