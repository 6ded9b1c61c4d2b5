"""A rest curvature κ0 = (κ0₁, κ0₂) in the material frame (F_CURVED).

Klapper's rod is a centreline with a scalar twist: with κ0 = 0 the bending
energy does not depend on where the material frame points. A rest curvature
needs that frame. It is carried by the director m1 of edge 0 (`P_U0`) and the
twist: the material frame of edge j is the space-parallel (Bishop) transport
of edge j−1's, turned about t_j by the integrated twist h ω_j of the vertex
between them (Bergou et al. 2008, Discrete Elastic Rods, §4–5: the discrete
twist of vertex j is the angle between the transported and the actual
material director). Only edge 0's angle is a new state variable; it turns
with that edge's spin, θ̇_0 = m_0, under time-parallel transport of its
tangent (Bergou et al. 2010, Discrete Viscous Threads, §4.2).

Energy (Bergou et al. 2008 eq. 4 with an isotropic bending stiffness A, the
material curvature of vertex i seen from edge j ∈ {i−1, i}
κ_i^j = (κb_i·m2^j, −κb_i·m1^j), κb_i the curvature binormal of `elastic`):

    E_bend = Σ_i (A/2h) · ½ Σ_j |κ_i^j − h κ0_i|²
           = Σ_i (A/2h) (|κb_i|² − 2 κb_i·c̄_i + h²|κ0_i|²),
    c̄_i = (h/2) Σ_j (κ0₁ m2^j − κ0₂ m1^j)           (|κ_i^j|² = |κb_i|²: κb ⊥ t_{i−1}, t_i).

κ0₁ is the rest curvature towards m1 (the rest shape's t′ = κ0₁ m1 + κ0₂ m2).
Forces at fixed material angles: a time-parallel transported director moves
along its tangent only (δm = −(m·δt) t), and κb ⊥ t, so c̄ contributes nothing
at first order and −∇E comes from κb alone: the straight rod's vertex
gradient with κb replaced by κb − c̄ in its cross term and |κb|² by
κb·(κb − c̄) (`elastic.vertex_gradients`). The twisting moment on edge j,
from ∂m1/∂θ = m2 and ∂m2/∂θ = −m1:

    τ_j = −∂E/∂θ_j = −(A/2) Σ_{i ∈ {j, j+1}} κb_i·(κ0₁ m1^j + κ0₂ m2^j),

which enters the spin equation as ṁ_j ⊃ τ_j/h (inertial) or the torque
balance ζ_r m_j ⊃ τ_j/h (overdamped). With the twist energy's own
−∂E/∂θ_j = ω_{j+1} − ω_j this is the whole moment; Lk = Tw + Wr is untouched
(a torque changes the twist only through Δm, which telescopes).

The NumPy half (`frames`, `material_curvature`, `rest_energy`) rebuilds the
same frames from a snapshot for the diagnostics and the output.
"""


import math

import numpy as np
import taichi as ti

from . import layout
from .diagnostics import curvature_binormal as kb_np
from .elastic import curvature_binormal, parallel_transport
from .grid import valid_vertex, wrap


@ti.func
def turn(u, t, angle):
    """u (⊥ unit t) turned by `angle` about t (right-handed)."""
    return ti.cos(angle) * u + ti.sin(angle) * t.cross(u)


@ti.func
def material_frames(wv: ti.template(), ws: ti.template(), par: ti.template(), b, n, h, closed: ti.template()):
    """Rod b's material director m1 on every edge at the stage (V_M1) from the
    stage tangents V_T and twist S_WS: edge 0's is P_U0 carried from P_T0N to
    the stage tangent and turned by P_THS; each next edge's is its
    predecessor's transported and turned by h ω_j."""
    ne = n if ti.static(closed) else n - 1
    t0 = wv[b, 0, layout.V_T]
    tn = ti.Vector([par[b, layout.P_T0N], par[b, layout.P_T0N + 1], par[b, layout.P_T0N + 2]])
    u = ti.Vector([par[b, layout.P_U0], par[b, layout.P_U0 + 1], par[b, layout.P_U0 + 2]])
    u = turn(parallel_transport(tn, t0, u), t0, par[b, layout.P_THS])
    u = u - u.dot(t0) * t0
    u = u / u.norm()
    wv[b, 0, layout.V_M1] = u
    tp = t0
    for j in range(1, ne):
        tj = wv[b, j, layout.V_T]
        u = turn(parallel_transport(tp, tj, u), tj, h * ws[b, j, layout.S_WS])
        wv[b, j, layout.V_M1] = u
        tp = tj


@ti.func
def rest_terms(wv: ti.template(), ws: ti.template(), par: ti.template(), b, n, h, closed: ti.template()):
    """Rod b: the frames (`material_frames`), c̄_i at every vertex (V_CB) and the
    twisting moment over h on every edge (S_TQ), at the stage."""
    material_frames(wv, ws, par, b, n, h, closed)
    ne = n if ti.static(closed) else n - 1
    for j in range(n):
        ws[b, j, layout.S_TQ] = 0.0
    a = par[b, layout.P_GINV]
    for i in range(n):
        cb = ti.Vector([0.0, 0.0, 0.0])
        if valid_vertex(i, n, closed):
            im = wrap(i - 1, n, closed)
            ta = wv[b, im, layout.V_T]
            tb = wv[b, i, layout.V_T]
            ma = wv[b, im, layout.V_M1]
            mb = wv[b, i, layout.V_M1]
            k1 = ws[b, i, layout.S_K1]
            k2 = ws[b, i, layout.S_K2]
            cb = 0.5 * h * (k1 * (ta.cross(ma) + tb.cross(mb)) - k2 * (ma + mb))
            kb = curvature_binormal(ws[b, im, layout.S_L] * ta, ws[b, i, layout.S_L] * tb)
            s = -0.5 * a / h
            ws[b, im, layout.S_TQ] += s * kb.dot(k1 * ma + k2 * ta.cross(ma))
            ws[b, i, layout.S_TQ] += s * kb.dot(k1 * mb + k2 * tb.cross(mb))
        wv[b, i, layout.V_CB] = cb
    if ti.static(not closed):
        ws[b, ne, layout.S_TQ] = 0.0
        if par[b, layout.P_TWC0] > 0.0:          # a turned end's edge spins with its clamp
            ws[b, 0, layout.S_TQ] = 0.0
        if par[b, layout.P_TWC1] > 0.0:
            ws[b, ne - 1, layout.S_TQ] = 0.0


@ti.func
def edge0_spin(ws: ti.template(), par: ti.template(), b, feats: ti.template()):
    """Edge 0's spin at the stage just evaluated: the stage spin (inertial),
    the torque balance's m_0 (overdamped, in S_KM, with the step's random spin
    under noise), the clamp's spin at a turned start."""
    m = 0.0
    if ti.static(feats & layout.F_OVERDAMPED):
        m = ws[b, 0, layout.S_KM]
        if ti.static(feats & layout.F_THERMAL):
            m += ws[b, 0, layout.S_NZ]
    else:
        m = ws[b, 0, layout.S_MS]
    if ti.static(feats & layout.F_ENDS):
        if par[b, layout.P_TWC0] > 0.0:
            m = par[b, layout.P_DOM0]
    return m


@ti.func
def commit_edge0(x: ti.template(), par: ti.template(), b):
    """After an accepted step: edge 0's director carried to its new tangent
    (time-parallel transport) and turned by P_THA; P_T0N, P_THS made current."""
    t1 = x[b, 1] - x[b, 0]
    t1 = t1 / t1.norm()
    tn = ti.Vector([par[b, layout.P_T0N], par[b, layout.P_T0N + 1], par[b, layout.P_T0N + 2]])
    u = ti.Vector([par[b, layout.P_U0], par[b, layout.P_U0 + 1], par[b, layout.P_U0 + 2]])
    u = turn(parallel_transport(tn, t1, u), t1, par[b, layout.P_THA])
    u = u - u.dot(t1) * t1
    u = u / u.norm()
    for k in ti.static(range(3)):
        par[b, layout.P_U0 + k] = u[k]
        par[b, layout.P_T0N + k] = t1[k]
    par[b, layout.P_THS] = 0.0
    par[b, layout.P_THA] = 0.0


@ti.func
def overdamped_twist_rate(ws: ti.template(), par: ti.template(), b, i, n, closed: ti.template()):
    """Overdamped: the rest curvature's part of ω̇_i, (τ_i − τ_{i−1})/(h ζ_r) (S_TQ holds τ/h)."""
    r = 0.0
    if valid_vertex(i, n, closed):
        r = (ws[b, i, layout.S_TQ] - ws[b, wrap(i - 1, n, closed), layout.S_TQ]) * par[b, layout.P_IH] / par[b, layout.P_ZROT]
    return r


# -- NumPy: the same frames from a snapshot ---------------------------------------------

def canonical_director(t: np.ndarray) -> np.ndarray:
    """`elastic.canonical_director` in NumPy: a unit vector ⊥ t."""
    a = np.abs(t)
    ax = np.zeros(3)
    if a[1] <= a[0] and a[1] <= a[2]:
        ax[1] = 1.0
    elif a[2] < a[0] and a[2] < a[1]:
        ax[2] = 1.0
    else:
        ax[0] = 1.0
    d = np.cross(t, ax)
    return d / np.linalg.norm(d)


def transport(a, b, u):
    """`elastic.parallel_transport` in NumPy: u rotated by the rotation taking unit a to unit b."""
    c = np.cross(a, b)
    return u + np.cross(c, u) + np.cross(c, np.cross(c, u)) / (1.0 + a @ b)


def carried(u, t_old, t_new, angle: float = 0.0) -> np.ndarray:
    """A director u ⊥ t_old carried to t_new (time-parallel transport) and turned by `angle` about it
    (`commit_edge0` in NumPy), unit and ⊥ t_new."""
    v = transport(t_old, t_new, np.asarray(u, dtype=float))
    v = math.cos(angle) * v + math.sin(angle) * np.cross(t_new, v)
    v = v - (v @ t_new) * t_new
    return v / np.linalg.norm(v)


def start_director(x: np.ndarray, u0=None, kappa0=None) -> np.ndarray:
    """Edge 0's material director for positions x: u0 made ⊥ the tangent; with
    no u0, the director that turns the rest curvature at vertex 1 (`kappa0`,
    (κ0₁, κ0₂)) towards the start shape's curvature there (the start is as
    near rest as its shape allows: a ring at its rest curvature is
    stress-free), or the canonical director on a straight start."""
    t = x[1] - x[0]
    t = t / np.linalg.norm(t)
    if u0 is not None:
        u = np.asarray(u0, dtype=float) - (np.asarray(u0, dtype=float) @ t) * t
        if np.linalg.norm(u) > 1e-6:
            return u / np.linalg.norm(u)
    if kappa0 is not None and len(x) > 2 and np.hypot(*kappa0) > 0:
        t1 = (x[2] - x[1]) / np.linalg.norm(x[2] - x[1])
        kb = np.cross(t, t1)
        if np.linalg.norm(kb) > 1e-9:
            nrm = np.cross(kb, t)
            nrm /= np.linalg.norm(nrm)           # t′ ∝ nrm: it must be κ0₁ m1 + κ0₂ m2 over |κ0|
            a = math.atan2(kappa0[1], kappa0[0])
            return math.cos(a) * nrm - math.sin(a) * np.cross(t, nrm)
    return canonical_director(t)


def frames(x: np.ndarray, omega: np.ndarray, u0: np.ndarray, h: float, closed: bool):
    """(t, m1, m2) on every edge ((ne, 3) each), as `material_frames` builds them."""
    e = (np.roll(x, -1, axis=0) - x) if closed else np.diff(x, axis=0)
    t = e / np.linalg.norm(e, axis=1)[:, None]
    m1 = np.empty_like(t)
    u = np.asarray(u0, dtype=float)
    u = u - (u @ t[0]) * t[0]
    m1[0] = u / np.linalg.norm(u)
    for j in range(1, len(t)):
        v = transport(t[j - 1], t[j], m1[j - 1])
        a = h * omega[j]
        m1[j] = math.cos(a) * v + math.sin(a) * np.cross(t[j], v)
    return t, m1, np.cross(t, m1)


def vertex_edges(n: int, closed: bool):
    """(vertices, the edge before each, the edge after) of a rod's grid."""
    v = np.arange(n) if closed else np.arange(1, n - 1)
    return v, (v - 1) % n, v


def _seen(x, frame, closed):
    """Per vertex: κb and the two edges' frames (`frame` = `frames(...)`)."""
    _t, m1, m2 = frame
    v, ea, eb = vertex_edges(len(x), closed)
    return v, kb_np(x, closed)[v], (m1[ea], m2[ea]), (m1[eb], m2[eb])


def material_curvature(x, frame, h, closed) -> np.ndarray:
    """The material curvature (κ₁, κ₂) at every node ((n, 2), 0 at an open
    rod's ends), per unit length: the two edges' (κb·m2, −κb·m1) averaged,
    over h (Bergou 2008). `frame`: `frames(...)` of the same state."""
    v, kb, (m1a, m2a), (m1b, m2b) = _seen(x, frame, closed)
    out = np.zeros((len(x), 2))
    out[v, 0] = 0.5 * (np.sum(kb * m2a, axis=1) + np.sum(kb * m2b, axis=1)) / h
    out[v, 1] = -0.5 * (np.sum(kb * m1a, axis=1) + np.sum(kb * m1b, axis=1)) / h
    return out


def rest_energy(x, frame, h, bending_stiffness, kappa0, closed) -> float:
    """Σ_i (A/2h) ½ Σ_j |κ_i^j − h κ0_i|²: the bending energy about the rest
    curvature (κ0: (n, 2) per node, read at the vertices; `frame`: `frames(...)`)."""
    v, kb, *seen = _seen(x, frame, closed)
    e = 0.0
    for m1, m2 in seen:
        ka = np.stack([np.sum(kb * m2, axis=1), -np.sum(kb * m1, axis=1)], axis=1)
        e += 0.5 * np.sum((ka - h * kappa0[v]) ** 2)
    return float(bending_stiffness * e / (2.0 * h))


def material_angle(x, omega, u0, h, closed) -> np.ndarray:
    """The material director's angle on every edge against the space-parallel
    (Bishop) frame that starts from edge 0's canonical director: the
    accumulated twist plus edge 0's own angle (rad, unwrapped)."""
    t = (x[1] - x[0]) / np.linalg.norm(x[1] - x[0])
    d = canonical_director(t)
    u = np.asarray(u0, dtype=float)
    th0 = math.atan2(np.cross(d, u) @ t, d @ u)
    ne = len(x) if closed else len(x) - 1
    return th0 + np.concatenate([[0.0], np.cumsum(h * omega[1:ne])])
