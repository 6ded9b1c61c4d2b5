"""Initial centrelines and twist for a scene (before projection onto exact
edge lengths, which `Simulation` does with the tension matrix)."""

from __future__ import annotations

import math

import numpy as np

from .scene import Scene


def _perturbation(scene: Scene, s: np.ndarray) -> np.ndarray:
    """Out-of-plane displacement δ(s), amplitude relative to L."""
    rod = scene.rod
    L = rod.length
    eps = rod.perturbation * L
    shape = rod.perturbation_shape
    if eps == 0.0 or shape == "none":
        return np.zeros_like(s)
    closed = scene.closed

    def mode(n):
        return np.cos(2 * math.pi * n * s / L) if closed else np.sin(math.pi * n * s / L)

    def random_part():
        rng = np.random.default_rng(rod.seed)
        out = np.zeros_like(s)
        for k in range(1, 7):
            a, b = rng.standard_normal(2)
            if closed:
                out += (a * np.cos(2 * math.pi * k * s / L) + b * np.sin(2 * math.pi * k * s / L)) / k
            else:
                out += a * np.sin(math.pi * k * s / L) / k
        return out / max(np.max(np.abs(out)), 1e-300)

    if shape == "mode":
        return eps * mode(rod.perturbation_mode)
    if shape == "random":
        return eps * random_part()
    if shape == "bump":
        d = np.abs(s - rod.perturbation_center)
        if closed:
            d = np.minimum(d, L - d)
        sig = rod.perturbation_width * L
        return eps * np.exp(-0.5 * (d / sig) ** 2)
    # "mixed": mode n plus half as much seeded smooth random noise
    return eps * (mode(rod.perturbation_mode) + 0.5 * random_part())


def initial_centreline(scene: Scene) -> np.ndarray:
    """(N, 3) node positions with edge lengths close to h = L/N_edges."""
    rod = scene.rod
    n = rod.nodes
    h = scene.h
    s = h * np.arange(n) + scene.s0
    x = np.zeros((n, 3))
    if rod.shape == "circle":
        radius = h / (2.0 * math.sin(math.pi / n))      # chord h exactly
        th = 2.0 * math.pi * np.arange(n) / n
        x[:, 0] = radius * np.cos(th)
        x[:, 1] = radius * np.sin(th)
    elif rod.shape == "line":
        x[:, 0] = s - 0.5 * rod.length
    elif rod.shape == "arc":
        rho = rod.length / rod.arc_angle
        th = (s - 0.5 * rod.length) / rho
        x[:, 0] = rho * np.sin(th)
        x[:, 1] = rho * (1.0 - np.cos(th))
    x[:, 2] += _perturbation(scene, s)
    return x


def initial_twist(scene: Scene) -> np.ndarray:
    """ω at the N vertices; ω(s,0) = 2π·Tw/L·(1 + modulation·sin(2πs/L)).
    Open rods start at ω0 unless twist.total is set; their ends are ω0."""
    rod = scene.rod
    n = rod.nodes
    L = rod.length
    s = scene.h * np.arange(n) + scene.s0
    total = scene.twist.total
    if total is None:
        omega = np.full(n, scene.material.omega0)
    else:
        omega = 2.0 * math.pi * total / L * (1.0 + scene.twist.modulation * np.sin(2.0 * math.pi * s / L))
    if not scene.closed:
        omega[0] = omega[-1] = scene.material.omega0
    return omega
