"""Bending and twist–bending coupling at one vertex (paper eqs. 3, 7, 12, 16).

Vertex i sits between edges e⁰ = e_{i−1} and e¹ = e_i. Discrete energy
(numerics §2, discrete elastic rods):

    κb_i = 2 e⁰×e¹ / (l⁰l¹ + e⁰·e¹),   E_bend = Σ Γ⁻¹|κb_i|²/(2h),
    E_twist = Σ h (ω_i − ω0)²/2.

The reference twist at vertex i changes with the edges as
∂ref/∂e⁰ = κb/(2l⁰), ∂ref/∂e¹ = κb/(2l¹): these coefficients give both the
twist–bending force (the gradient of E_twist at fixed material angles) and
the geometric twist rate κB·Ṫ of eq. 12, so the exchange conserves energy and
Lk = Tw + Wr exactly in continuous time.
"""

import taichi as ti


@ti.func
def curvature_binormal(e0, e1):
    """κb = 2 e⁰×e¹/(l⁰l¹ + e⁰·e¹), |κb| = 2 tan(φ/2)."""
    den = e0.norm() * e1.norm() + e0.dot(e1)
    return 2.0 * e0.cross(e1) / den


@ti.func
def vertex_gradients(e0, e1, h, ginv, twist_excess, cb):
    """Returns (κb, ∂E/∂e⁰, ∂E/∂e¹) of the bending + twist energy at a vertex.

    twist_excess = ω_i − ω0. Bending part (Γ⁻¹/h)[2e¹×κb − k²((l¹/l⁰)e⁰ + e¹)]/D
    and likewise for e¹; coupling part (ω_i − ω0) κb/(2l). A rest curvature
    (`curvature`, cb = c̄; 0 without one, which leaves every number as it
    was): the bending part of (A/2h)(|κb|² − 2κb·c̄) is the same with κb − c̄ in
    the cross term and κb·(κb − c̄) for k² (c̄ is carried with the frames).
    """
    l0 = e0.norm()
    l1 = e1.norm()
    den = l0 * l1 + e0.dot(e1)
    kb = 2.0 * e0.cross(e1) / den
    ke = kb - cb
    k2 = kb.dot(ke)
    s = ginv / (h * den)
    g0 = s * (2.0 * e1.cross(ke) - k2 * ((l1 / l0) * e0 + e1))
    g1 = s * (2.0 * ke.cross(e0) - k2 * ((l0 / l1) * e1 + e0))
    g0 += twist_excess * kb / (2.0 * l0)
    g1 += twist_excess * kb / (2.0 * l1)
    return kb, g0, g1


@ti.func
def geometric_twist_rate(kb, e0, e1, de0, de1, h):
    """ω̇_i ⊃ (1/h)[κb/(2l⁰)·ė⁰ + κb/(2l¹)·ė¹]  (paper eq. 12, discrete)."""
    return (kb.dot(de0) / (2.0 * e0.norm()) + kb.dot(de1) / (2.0 * e1.norm())) / h


# -- exact geometric twist over a finite motion (design notes, implicit.md §3) ----
#
# Carry a reference director on each edge by time-parallel transport (the
# rotation taking t_j to t_j'); the change of its discrete reference twist
# (the angle, about t_i, between the space-parallel transport of edge i−1's
# director and edge i's) is exactly −2π ΔWr summed over a closed rod, for any
# step size (discrete Călugăreanu, Bergou et al. 2008). The change does not
# depend on which director the edge started with (rotating it about t_j
# rotates its transport by the same angle, and both twists at the edge's two
# vertices shift by the same amount before and after), so each call starts
# from a canonical director and no frame needs to be stored.


@ti.func
def parallel_transport(a, b, u):
    """Rotate u by the rotation taking unit a to unit b about a×b:
    R = I + [c]× + [c]×²/(1 + a·b), c = a×b (a ≠ −b)."""
    c = a.cross(b)
    return u + c.cross(u) + c.cross(c.cross(u)) / (1.0 + a.dot(b))


@ti.func
def canonical_director(t):
    """A unit vector ⊥ t: t × (the coordinate axis least aligned with t)."""
    ax = ti.Vector([1.0, 0.0, 0.0])
    if ti.abs(t[1]) <= ti.abs(t[0]) and ti.abs(t[1]) <= ti.abs(t[2]):
        ax = ti.Vector([0.0, 1.0, 0.0])
    elif ti.abs(t[2]) < ti.abs(t[0]) and ti.abs(t[2]) < ti.abs(t[1]):
        ax = ti.Vector([0.0, 0.0, 1.0])
    d = t.cross(ax)
    return d / d.norm()


@ti.func
def signed_angle(u, w, axis):
    return ti.atan2(u.cross(w).dot(axis), u.dot(w))


@ti.func
def reference_twist(t0, t1, d0, d1):
    """Reference twist at the vertex between edges 0 and 1 (unit tangents t0,
    t1) with directors d0, d1: the angle from d0 transported to t1, to d1."""
    return signed_angle(parallel_transport(t0, t1, d0), d1, t1)


@ti.func
def reference_twist_change_from(before, t0n, t1n, d0n, d1n):
    """`reference_twist_change` from the reference twist `before` and the
    transported directors d0n, d1n of the new tangents t0n, t1n."""
    dm = reference_twist(t0n, t1n, d0n, d1n) - before
    # each angle is in (−π, π]; the change over one step is far below π
    if dm > ti.math.pi:
        dm -= 2.0 * ti.math.pi
    elif dm < -ti.math.pi:
        dm += 2.0 * ti.math.pi
    return dm


@ti.func
def reference_twist_change(t0, t1, t0n, t1n):
    """Change of the reference twist at the vertex between edges 0 and 1 when
    their unit tangents move from (t0, t1) to (t0n, t1n) with the directors
    carried by time-parallel transport. For small motions it equals
    κb·ė⁰/(2l⁰) + κb·ė¹/(2l¹) (`geometric_twist_rate` × h × dt)."""
    d0 = canonical_director(t0)
    d1 = canonical_director(t1)
    return reference_twist_change_from(reference_twist(t0, t1, d0, d1), t0n, t1n,
                                       parallel_transport(t0, t0n, d0), parallel_transport(t1, t1n, d1))
