"""Regridding (paper section 5, numerics §8): one rod's arrays with a node
inserted in every edge (NumPy; `Simulation.regrid` applies it)."""

from __future__ import annotations

import numpy as np

from .diagnostics import vertex_weights


def midpoints(y: np.ndarray, closed: bool) -> np.ndarray:
    """Cubic midpoints (−y_{i−1} + 9y_i + 9y_{i+1} − y_{i+2})/16 of every edge;
    an open rod's end edges use the quadratic (3y_0 + 6y_1 − y_2)/8."""
    if closed:
        return (-np.roll(y, 1, 0) + 9 * y + 9 * np.roll(y, -1, 0) - np.roll(y, -2, 0)) / 16.0
    n = len(y)
    if n < 4:
        return 0.5 * (y[:-1] + y[1:])
    m = np.empty((n - 1,) + y.shape[1:])
    m[1:-1] = (-y[:-3] + 9 * y[1:-2] + 9 * y[2:-1] - y[3:]) / 16.0
    m[0] = (3 * y[0] + 6 * y[1] - y[2]) / 8.0
    m[-1] = (3 * y[-1] + 6 * y[-2] - y[-3]) / 8.0
    return m


def refine(x, v, om, sp, closed):
    """One rod's arrays with a node inserted in every edge (see `regrid`)."""
    n = len(x)
    xm = midpoints(x, closed)
    vm = midpoints(v, closed)
    om_m = midpoints(om, closed)
    new_n = 2 * n if closed else 2 * n - 1
    ne = n if closed else n - 1
    if not closed:
        # trapezoid total exact: (h/2)(Σ w ω_old + Σ ω_mid) = h Σ w ω_old ⇔ Σ ω_mid = Σ w ω_old
        om_m = om_m + (np.sum(vertex_weights(n, closed) * om) - np.sum(om_m)) / ne
    xn = np.empty((new_n, 3))
    vn = np.empty((new_n, 3))
    omega = np.empty(new_n)
    spin = np.zeros(new_n)
    xn[0::2], xn[1::2] = x, xm
    vn[0::2], vn[1::2] = v, vm
    omega[0::2], omega[1::2] = om, om_m
    # spin on the two halves of edge j: linear in j, (3m_j + m_{j∓1})/4; Σ h m is kept
    m = sp[:ne]
    if closed:
        m_prev, m_next = np.roll(m, 1), np.roll(m, -1)
    else:
        m_prev = np.concatenate([m[:1], m[:-1]])
        m_next = np.concatenate([m[1:], m[-1:]])
    spin[0:2 * ne:2] = 0.25 * (3.0 * m + m_prev)
    spin[1:2 * ne:2] = 0.25 * (3.0 * m + m_next)
    return xn, vn, omega, spin
