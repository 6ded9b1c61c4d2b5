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
    if rod.shape == "circle" and rod.perturbation != 0.0 and rod.perturbation_shape != "none":
        return _equal_arclength_ring(scene, radius)
    x[:, 2] += _perturbation(scene, s)
    return x


ARCLENGTH_OVERSAMPLING = 16     # points per node of the dense polyline a perturbed ring is resampled on


def _equal_arclength_ring(scene: Scene, radius: float) -> np.ndarray:
    """A perturbed ring's nodes at equal arclength along the smooth curve (the circle of radius
    `radius` lifted by the perturbation δ(s)): the curve is sampled densely (ARCLENGTH_OVERSAMPLING
    points per node), its arclength accumulated, and the nodes placed at equal fractions of it by
    linear interpolation in the curve parameter. Placed at the circle's own angles, the nodes'
    edges would be stretched unevenly by ½(δ')², and the projection that evens them out moves every
    node along the curve through the tension matrix, whose round-off at N = 16384 left grid-scale
    curvature noise of a third of the ring's curvature; here the edges are already equal to the
    resampling's accuracy, and the projection's correction (and its round-off) is small."""
    rod = scene.rod
    n = rod.nodes
    m = ARCLENGTH_OVERSAMPLING * n
    u = rod.length * np.arange(m + 1) / m            # the curve parameter: the circle's arclength

    def curve(uu):
        th = 2.0 * math.pi * uu / rod.length
        return np.stack([radius * np.cos(th), radius * np.sin(th), _perturbation(scene, uu + scene.s0)], axis=1)

    dense = curve(u)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
    target = arc[-1] * np.arange(n) / n
    return curve(np.interp(target, arc, u))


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
