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
def vertex_gradients(e0, e1, h, ginv, twist_excess):
    """Returns (κb, ∂E/∂e⁰, ∂E/∂e¹) of the bending + twist energy at a vertex.

    twist_excess = ω_i − ω0. Bending part (Γ⁻¹/h)[2e¹×κb − k²((l¹/l⁰)e⁰ + e¹)]/D
    and likewise for e¹; coupling part (ω_i − ω0) κb/(2l).
    """
    l0 = e0.norm()
    l1 = e1.norm()
    den = l0 * l1 + e0.dot(e1)
    kb = 2.0 * e0.cross(e1) / den
    k2 = kb.dot(kb)
    s = ginv / (h * den)
    g0 = s * (2.0 * e1.cross(kb) - k2 * ((l1 / l0) * e0 + e1))
    g1 = s * (2.0 * kb.cross(e0) - k2 * ((l0 / l1) * e1 + e0))
    g0 += twist_excess * kb / (2.0 * l0)
    g1 += twist_excess * kb / (2.0 * l1)
    return kb, g0, g1


@ti.func
def geometric_twist_rate(kb, e0, e1, de0, de1, h):
    """ω̇_i ⊃ (1/h)[κb/(2l⁰)·ė⁰ + κb/(2l¹)·ė¹]  (paper eq. 12, discrete)."""
    return (kb.dot(de0) / (2.0 * e0.norm()) + kb.dot(de1) / (2.0 * e1.norm())) / h
