"""The spectrum: eigenvalues and modes of the linearised rod, their
classification, and the threshold where the leading one crosses zero."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError
from ..scene import Scene
from ..simulation import Simulation
from .linearise import (_edges, _linearise, _orthonormal_in, _Rhs, base_scene, scipy_linalg, single_thread_blas,
                        symmetry_generators, with_values)
from .relax import relax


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
    """Descending real part; eigenvalues whose real parts agree (e.g. the
    damped oscillations of an inertial rod, all at −η/2) by ascending |Im λ|,
    so the slowest oscillations come first. Real parts agree when they differ
    by at most 1e-6 of the larger |λ| of the two plus 1e-9 of the spectral
    scale (the finite-difference noise): a tolerance relative to the scale
    alone would, in a stiff overdamped spectrum (scale ~1e7 at N = 33), merge
    a slow bending mode with a twist mode a hundred times faster."""
    if len(lam) == 0:
        return np.zeros(0, int)
    idx = np.argsort(-lam.real, kind="stable")
    floor = 1e-9 * np.abs(lam).max()
    groups, cur = [], [idx[0]]
    for a, b in zip(idx[:-1], idx[1:]):
        if lam[a].real - lam[b].real <= 1e-6 * max(abs(lam[a]), abs(lam[b])) + floor:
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


def _base_simulation(obj, at, relax_first):
    """The state to linearise about: a Scene's unperturbed initial state, its
    run's state at time `at`, either driven to rest first with `relax_first`
    (from the run's state at `at`: the equilibrium the run settles into), or
    a Simulation's current state (likewise)."""
    if isinstance(obj, Scene):
        if at is None:
            return relax(obj).simulation_of(obj) if relax_first else Simulation(base_scene(obj))
        obj = Simulation(obj)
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


def _spectrum(sim, count, eps, keep_jacobian, vectors: bool = True) -> ModeResult:
    eig, null_space = scipy_linalg()[0].eig, scipy_linalg()[0].null_space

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


def _setting(key) -> tuple[str, dict]:
    """(label, {dotted key: factor}) of a threshold or vary key: one dotted key
    (factor 1; "ends.end_force.0" is a vector key's component, `with_values`)
    or a dict of keys set together, each to factor × the value (e.g. the two
    end moments and the matching uniform twist of a Greenhill rod)."""
    if isinstance(key, str):
        return key, {key: 1.0}
    factors = {str(k): float(f) for k, f in dict(key).items()}
    return ",".join(factors), factors


def _leading_at(scene: Scene, factors: dict, v: float, count: int = 1, eps: float | None = None,
                vectors: bool = False) -> Mode:
    """The leading non-neutral mode about the unperturbed initial state of
    `scene` with the keys set to factor × v (its eigenvector and description
    only with `vectors`: the eigenvalues alone cost a third as much)."""
    sim = Simulation(base_scene(with_values(scene, {k: f * float(v) for k, f in factors.items()})))
    with single_thread_blas():
        return _spectrum(sim, count, eps, False, vectors=vectors).leading


def vary(scene: Scene, key, lo: float, hi: float, count: int, eps: float | None = None) -> list[dict]:
    """The stability diagram: the leading non-neutral mode at `count` equally
    spaced values of the key (a dotted key or a dict of keys, `threshold`) in
    [lo, hi], about the unperturbed initial state at each value. Rows
    {"value", "growth_rate", "frequency", "description"}, in order of the value."""
    _, factors = _setting(key)
    rows = []
    for v in np.linspace(float(lo), float(hi), int(count)):
        m = _leading_at(scene, factors, v, eps=eps, vectors=True)
        rows.append({"value": float(v), "growth_rate": m.growth_rate, "frequency": m.frequency,
                     "description": m.description})
    return rows


def threshold(scene: Scene, key, lo: float, hi: float, tol: float = 1e-6, count: int = 1,
              eps: float | None = None, scan: int = 6) -> Threshold:
    """The value of the dotted scene key (e.g. "twist.total", or a vector
    key's component "ends.end_force.0", or a dict {dotted key: factor} of keys
    set together to factor × the value) in [lo, hi] at
    which the leading non-neutral growth rate of `modes` (about the scene's
    unperturbed initial state) crosses zero: Brent's method (scipy brentq) to
    xtol = tol, from [lo, hi] or, when the rates there have the same sign,
    from the first sign change on `scan` equal subintervals."""
    brentq = scipy_linalg()[1].brentq
    label, factors = _setting(key)
    samples = []

    seen = {}

    def rate(v):                                 # brentq evaluates the bracket's ends again
        if float(v) not in seen:
            seen[float(v)] = _leading_at(scene, factors, v, count, eps).growth_rate
            samples.append((float(v), seen[float(v)]))
        return seen[float(v)]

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
            raise UserError(f"threshold: the leading growth rate does not change sign for {label} in [{lo}, {hi}] "
                            f"(rates {', '.join(f'{r:.3g}' for r in rates)})")
    value = brentq(rate, a, b, xtol=tol, rtol=4 * np.finfo(float).eps)
    return Threshold(label, float(value), (a, b), samples)
