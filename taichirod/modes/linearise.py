"""The linearisation: the scene's right-hand side evaluated in batches, the
constraint Jacobian and its tangent space, the symmetry generators (the
theory is in `taichirod.modes`)."""

from __future__ import annotations

import contextlib
import ctypes
import math
from dataclasses import dataclass

import numpy as np

from .. import diagnostics, layout
from ..errors import SceneError
from ..integrators import stage, stage_lean
from ..runtime import lean_compile
from ..scene import Scene, scene_from_dict
from ..simulation import Ensemble


def scipy_linalg():
    """scipy.linalg, imported when first needed (the one place: scipy takes
    a noticeable part of a second to import, and only this module needs it)."""
    import scipy.linalg
    import scipy.optimize

    return scipy.linalg, scipy.optimize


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


def with_values(scene: Scene, values: dict) -> Scene:
    """A copy of `scene` with dotted keys set (as `Ensemble.sweep` and `--set` do).
    A key path with a third part sets one component of a vector key:
    "ends.end_force.0" is the x component of ends.end_force."""
    raw = scene.as_dict()
    for s_ in raw:
        if isinstance(raw[s_], dict):
            raw[s_] = {k: v for k, v in raw[s_].items() if v is not None}
    for dotted, val in values.items():
        parts = dotted.split(".")
        if len(parts) == 3:
            sec, k, idx = parts
            vec = list(raw.get(sec, {}).get(k, ()))
            if not idx.isdigit() or int(idx) >= len(vec):
                raise SceneError(dotted, f"{sec}.{k} has no component {idx!r} "
                                         f"(a vector key's components are 0–{max(len(vec), 1) - 1})")
            vec[int(idx)] = val
            val = vec
        elif len(parts) != 2:
            raise SceneError(dotted, "expected SECTION.KEY or SECTION.KEY.INDEX")
        sec, k = parts[:2]
        raw.setdefault(sec, {})[k] = val
    return scene_from_dict(raw, name=scene.name, source=scene.source)


def base_scene(scene: Scene) -> Scene:
    """The scene without noise and, where the scene allows it, without its
    perturbation (rod.perturbation = 0): the state its perturbation is added
    to. A straight rod held at both ends needs its perturbation (the scene
    rules: without slack its tension is undetermined) and keeps it."""

    over = {"thermal.kT": 0.0} if scene.thermal.kT > 0.0 else {}
    try:
        return with_values(scene, {**over, "rod.perturbation": 0.0})
    except SceneError:
        return with_values(scene, over) if over else scene


class _Rhs:
    """f(y) for many states y at once, through an `Ensemble` of copies of the
    rod (its parameter row copied from the base simulation)."""

    def __init__(self, sim, batch: int = BATCH):

        sc = sim.scene
        if sc.thermal.kT > 0.0:
            sc = with_values(sc, {"thermal.kT": 0.0})
        self.overdamped = sc.overdamped
        self.curved = bool(sim.feats & layout.F_CURVED)
        self.closed = sim.closed
        self.n = sim.n
        self.ne = self.n if self.closed else self.n - 1
        self.B = batch
        self.ens = Ensemble([sc] * batch, arch=sim.arch)
        par = np.tile(sim._par_numpy()[0], (batch, 1))
        par[:, layout.P_KT] = 0.0
        self.ens._set_par(par)
        self.par = par
        self.h = float(par[0, layout.P_H])
        self.ens.set_state(x=np.zeros((batch, self.n, 3)) + sim.x.to_numpy()[:1])   # allocate at this n
        self.calls = 0

    # packing: inertial (x, v, ω, m[:ne]); overdamped (x, ω); a curved rod adds edge 0's material
    # angle θ (from the base state's director, carried to the state's tangent: `curvature`)
    def dim(self) -> int:
        return (3 * self.n + self.n if self.overdamped else 6 * self.n + self.n + self.ne) + int(self.curved)

    def pack(self, x, v, omega, spin) -> np.ndarray:
        extra = [np.zeros(1)] if self.curved else []
        if self.overdamped:
            return np.concatenate([np.ravel(x), omega] + extra)
        return np.concatenate([np.ravel(x), np.ravel(v), omega, spin[:self.ne]] + extra)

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

        k = len(Y)
        Yp = np.concatenate([Y, np.repeat(Y[:1], self.B - k, axis=0)]) if k < self.B else Y
        x, v, om, sp = self.unpack(Yp)
        e = self.ens
        if self.curved:                        # the material angle: the stage's turn of edge 0
            par = self.par.copy()
            par[:, layout.P_THS] = Yp[:, -1]
            e._set_par(par)
        e.x.from_numpy(np.ascontiguousarray(x))
        e.omega.from_numpy(np.ascontiguousarray(om))
        args = (e.x, e.v, e.omega, e.spin, e.wv, e.ws, e.par, e.cells, e.closed, e.feats)
        self.calls += 1
        if self.overdamped:
            e.v.fill(0.0)
            e.spin.fill(0.0)
            with lean_compile():
                stage_lean.evaluate_overdamped(*args)
            xd = e.v.to_numpy()
            ws = e.ws.to_numpy()
            wd = ws[:, :, layout.S_KW] + geometric_rate(x, xd, self.h, self.closed)
            extra = [self._angle_rate(ws[:, 0, layout.S_KM])] if self.curved else []
            return np.concatenate([xd.reshape(self.B, -1), wd] + extra, axis=1)[:k]
        e.v.from_numpy(np.ascontiguousarray(v))
        spin = np.zeros((self.B, self.n))
        spin[:, :self.ne] = sp
        e.spin.from_numpy(spin)
        stage.evaluate(*args)                   # the RK4 stage: evaluate_stage
        wv = e.wv.to_numpy()
        ws = e.ws.to_numpy()
        extra = [self._angle_rate(sp[:, 0])] if self.curved else []
        return np.concatenate([wv[:, :, layout.V_KX].reshape(self.B, -1), wv[:, :, layout.V_KV].reshape(self.B, -1),
                               ws[:, :, layout.S_KW], ws[:, :self.ne, layout.S_KM]] + extra, axis=1)[:k]

    def _angle_rate(self, m0: np.ndarray) -> np.ndarray:
        """θ̇ = m_0, edge 0's spin (0 at a turned start: its clamp holds it), as a column."""
        if not self.closed and self.par[0, layout.P_TWC0] > 0:
            m0 = np.zeros_like(m0)
        return m0[:, None]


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


def _held(par, n, closed):
    """(held node indices, start turned, end turned) from the parameter row."""
    if closed:
        return [], False, False
    h0, h1 = int(par[layout.P_HOLD0]), int(par[layout.P_HOLD1])
    nodes = list(range(h0)) + list(range(n - h1, n))
    return nodes, par[layout.P_TWC0] > 0, par[layout.P_TWC1] > 0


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
        if rhs.curved and turn0:                          # … and holds edge 0's material angle
            r = np.zeros(dim)
            r[dim - 1] = 1.0
            rows.append(r)
    else:                                                 # dLk = (1/2π)(Σ h δω − Σ κb·(δe⁰/2l⁰ + δe¹/2l¹))
        r = np.zeros(dim)
        r[w0:w0 + n] = rhs.h
        kb = diagnostics.curvature_binormal(x, True)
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


def _rotation_axes(par: np.ndarray, held: list, n: int) -> list[np.ndarray]:
    """An orthonormal basis of the rotation axes a that are symmetries of the
    loads: a dead load F (a free end's applied force, the body force) is fixed
    in space, so a rigid rotation maps a rest state to a rest state only when
    it leaves every F unchanged, a ∥ F. No loads: all three axes; loads along
    one direction: that one; otherwise none."""
    loads = [par[layout.P_FX:layout.P_FZ + 1]]
    if not any(i == 0 for i in held):
        loads.append(par[layout.P_EF0:layout.P_EF0 + 3])
    if not any(i == n - 1 for i in held):
        loads.append(par[layout.P_EF1:layout.P_EF1 + 3])
    F = np.array([f for f in loads if np.linalg.norm(f) > 0.0])
    if len(F) == 0:
        return list(np.eye(3))
    _, s, vt = np.linalg.svd(F)
    if np.sum(s > 1e-12 * s[0]) > 1:
        return []
    return [vt[0]]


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
    turn_of = {}                                  # a rotation's turn of edge 0's material frame: a·t_0
    t0 = (x[1] - x[0]) / np.linalg.norm(x[1] - x[0])
    for axis in _rotation_axes(par, held, n):
        big = np.flatnonzero(np.abs(axis) > 1e-12)
        rigid.append((f"rotation about {'xyz'[big[0]]}" if len(big) == 1 else "rotation", np.cross(axis, x - c)))
        turn_of[len(rigid) - 1] = float(axis @ t0)
    fields = [(nm, d, turn_of.get(k, 0.0)) for k, (nm, d) in enumerate(rigid)]
    if held:
        # rigid motions that keep the held nodes fixed: the null space of their displacement
        R = np.stack([d[held].ravel() for _, d in rigid], axis=1)
        u, s, vt = np.linalg.svd(R)
        rank = int(np.sum(s > 1e-10 * max(1.0, s.max(initial=0.0))))
        coeff = vt[rank:].T
        fields = [("rigid motion about the held nodes", sum(coeff[a, k] * rigid[a][1] for a in range(len(rigid))),
                   sum(coeff[a, k] * turn_of.get(a, 0.0) for a in range(len(rigid))))
                  for k in range(coeff.shape[1])]
    gens = []
    for nm, d, turn in fields:
        g = np.zeros(dim)
        g[:3 * n] = d.ravel()
        if rhs.curved:
            g[dim - 1] = turn
        gens.append((nm, g))
        if not rhs.overdamped and scene.drag.eta1 == 0.0:
            gv = np.zeros(dim)
            gv[3 * n:6 * n] = d.ravel()
            gens.append((nm + " (velocity)", gv))
    if not rhs.overdamped and scene.drag.eta2 == 0.0 and not (turn0 or turn1) and not rhs.curved:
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
    key = (sim.n, sim.closed, sim.scene.overdamped, sim.feats & ~layout.F_THERMAL, batch)
    rhs = _CACHE.get(key)
    if rhs is None:
        _CACHE.clear()
        rhs = _CACHE[key] = _Rhs(sim, batch=batch)
        return rhs
    par = np.tile(sim._par_numpy()[0], (batch, 1))
    par[:, layout.P_KT] = 0.0
    rhs.ens._set_par(par)
    rhs.par = par
    rhs.h = float(par[0, layout.P_H])
    if rhs.curved:                   # this scene's rest curvature into the reused rods' slots
        rhs.ens.scenes = [sim.scene] * batch
        rhs.ens._fill_rest_curvature()
    return rhs


def _linearise(sim, eps=None, batch: int = BATCH) -> _Linear:
    null_space = scipy_linalg()[0].null_space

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
