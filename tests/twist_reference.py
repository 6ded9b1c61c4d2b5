"""Independent 1-D finite-difference solution of the twist wave equation with
dilution on a straight growing rod (a reference for the growth tests)."""

import math

import numpy as np


def reference_twist(L0, omega0, r, eta2, t_end, m_nodes=801, dt=2e-4):
    """1-D finite-difference solution of the damped twist wave equation with
    dilution on a straight rod, in material coordinates σ ∈ [0, L0], A = e^{rt}:
        ∂t m = (1/A) ∂σ ω − η2 m,   ∂t ω = (1/A) ∂σ m − r ω,   ω = ω0 at both ends.
    Staggered grid (ω at nodes, m at midpoints), classical RK4."""
    dsig = L0 / (m_nodes - 1)
    omega = np.full(m_nodes, omega0)
    m = np.zeros(m_nodes - 1)

    def rhs(t, om, mm):
        a = math.exp(r * t)
        dm = np.diff(om) / (a * dsig) - eta2 * mm
        dw = np.zeros_like(om)
        dw[1:-1] = np.diff(mm) / (a * dsig) - r * om[1:-1]
        return dw, dm

    t = 0.0
    steps = int(round(t_end / dt))
    for _ in range(steps):
        k1 = rhs(t, omega, m)
        k2 = rhs(t + dt / 2, omega + dt / 2 * k1[0], m + dt / 2 * k1[1])
        k3 = rhs(t + dt / 2, omega + dt / 2 * k2[0], m + dt / 2 * k2[1])
        k4 = rhs(t + dt, omega + dt * k3[0], m + dt * k3[1])
        omega = omega + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        m = m + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        t += dt
    return np.linspace(0.0, 1.0, m_nodes), omega
