"""The localised helical buckling of a clamped, twisted rod with end-to-end slack:
the analytic solution and the shape measures (a reference for
tests/test_helical.py and benchmarks/bench_helical.py).

The case is PyElastica's validation case (examples/HelicalBucklingCase;
Gazzola et al. 2018, R. Soc. Open Sci. 5, section 3.4.1): a rod of length
L = 100, bending stiffness B = 1.345, twist stiffness C = 0.789, clamped at
both ends, D = 3 (3% of L) of end-to-end slack, the clamps turned R = 27 turns
against each other. Its equilibrium is the localised helix of van der Heijden &
Thompson 2000 (Nonlinear Dyn. 21, "Helical and localised buckling in twisted
rods: a unified analysis of the symmetric case"). For a rod long against the
buckle (here exp(-β/2) ≈ 2e-5) it is, with s ∈ [-1/2, 1/2] the arclength from
the middle in units of L (van der Heijden, Neukirch, Goss & Thompson 2003,
Int. J. Mech. Sci. 45, eqs. 27, 52),

    x + i y = -i (2β/τ) e^{i m s/2} sech(β s),   z = s - (2β/τ) tanh(β s),
    β = √(τ - m²/4),

with m = ML/B and τ = TL²/B the end moment and tension. The end shortening and
the link fix them (van der Heijden et al. 2001, "Writhing instabilities of
twisted rods: from infinite to finite length", eqs. 13-15):

    D/L = 4β/τ,   2πR = m/Γ + 4 arccos(m / (2√τ)),   Γ = C/B,

and the second term is 2π·Wr (Fuller's writhe about the clamps' axis), the first
2π·Tw. So the lateral distance from the axis is r(s) = (2β/τ) L sech(β s), and
the cosine of the tangent's angle φ to the axis is 1 - (2β²/τ) sech²(β s):
PyElastica's normalised envelope (cos φ - cos φ_max)/(1 - cos φ_max) is tanh²(β s).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

# the case (PyElastica's examples/HelicalBucklingCase/helicalbuckling.py)
LENGTH = 100.0
SLACK = 3.0             # end-to-end slack D (3% of L)
TURNS = 27.0            # R: turns of one clamp against the other
BEND = 1.345            # B (PyElastica's bend_matrix[0, 0])
TWIST = 0.789           # C (bend_matrix[2, 2])
GAMMA = TWIST / BEND    # taichirod's material.gamma = C/A

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "helical_buckling.toml"


def loads(d: float = SLACK / LENGTH, turns: float = TURNS, gamma: float = GAMMA) -> tuple[float, float]:
    """(m, τ) = (ML/B, TL²/B) of the localised helix with end shortening d = D/L
    and R = turns. With β = dτ/4 and c = m/(2√τ) = √(1 - d²τ/16), the link
    condition is one equation in τ, (2/Γ)√τ·c + 4 arccos(c) = 2πR, whose left
    side rises with τ up to τ = 8/d² (where m is largest); bisection there."""
    def excess(tau):
        c = math.sqrt(1.0 - d * d * tau / 16.0)
        return (2.0 / gamma) * math.sqrt(tau) * c + 4.0 * math.acos(c) - 2.0 * math.pi * turns

    lo, hi = 0.0, 8.0 / (d * d)
    if excess(hi) < 0.0:
        raise ValueError(f"no localised helix for d = {d}, R = {turns}, Γ = {gamma}: too few turns")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if excess(mid) > 0.0:
            hi = mid
        else:
            lo = mid
    tau = 0.5 * (lo + hi)
    m = 2.0 * math.sqrt(tau * (1.0 - d * d * tau / 16.0))
    return m, tau


class Helix:
    """The analytic localised helix of a rod of length L (taichirod's units:
    twist stiffness C = 1, bending stiffness A = 1/Γ; PyElastica's: B, C as
    given), slack D, link R turns."""

    def __init__(self, length=LENGTH, slack=SLACK, turns=TURNS, gamma=GAMMA, bend=1.0 / GAMMA):
        self.L, self.D, self.R, self.gamma, self.bend = length, slack, turns, gamma, bend
        self.m, self.tau = loads(slack / length, turns, gamma)
        self.beta = math.sqrt(self.tau - 0.25 * self.m * self.m)
        self.r_max = 2.0 * self.beta / self.tau * length           # = D/2
        self.Wr = 4.0 * math.acos(self.m / (2.0 * math.sqrt(self.tau))) / (2.0 * math.pi)
        self.Tw = self.m / gamma / (2.0 * math.pi)
        self.moment = self.m * bend / length                        # M = C ω at the clamps
        self.tension = self.tau * bend / length ** 2                 # T
        self.cos_phi_max = 1.0 - 2.0 * self.beta ** 2 / self.tau

    def radius(self, s, centre=None):
        """Lateral distance from the clamps' axis at arclength s ∈ [0, L]."""
        c = 0.5 * self.L if centre is None else centre
        return self.r_max / np.cosh(self.beta * (np.asarray(s) - c) / self.L)

    def envelope(self, s, centre=None):
        """(cos φ - cos φ_max)/(1 - cos φ_max) = tanh²(β s)."""
        c = 0.5 * self.L if centre is None else centre
        return np.tanh(self.beta * (np.asarray(s) - c) / self.L) ** 2

    def centreline(self, s):
        """Points (len(s), 3) at arclength s ∈ [0, L], the axis along z through the origin."""
        u = np.asarray(s) / self.L - 0.5
        a = 2.0 * self.beta / self.tau
        sech = 1.0 / np.cosh(self.beta * u)
        return self.L * np.c_[a * np.sin(0.5 * self.m * u) * sech, -a * np.cos(0.5 * self.m * u) * sech,
                              u + 0.5 - a * np.tanh(self.beta * u)]


def lateral(x, p0, p1):
    """Distance of the points x (N, 3) from the line through p0 and p1 (the clamp points)."""
    e = (p1 - p0) / np.linalg.norm(p1 - p0)
    y = np.asarray(x) - p0
    return np.linalg.norm(y - np.outer(y @ e, e), axis=1)


def shape_errors(x, s, p0, p1, helix: Helix, keep=None):
    """Shape against the analytic helix, the buckle taken centred (the symmetric case):

    - ``lateral``: RMS over the nodes of r(s) - r_analytic(s), relative to the
      analytic maximum r_max = D/2;
    - ``envelope``: RMS over the edges of PyElastica's normalised envelope
      (cos φ - cos φ_max)/(1 - cos φ_max) minus tanh²(β s) (φ from the clamps'
      axis; φ_max the rod's own largest angle, as PyElastica normalises it);
    - ``r_max``, ``centre`` (the arclength of the largest r), ``cos_phi_max``.

    x: nodes (N, 3); s: their arclength (0 and L at the clamp points); p0, p1:
    the clamp points; keep: a mask of the nodes to compare (default 0 ≤ s ≤ L)."""
    x = np.asarray(x, dtype=np.float64)
    s = np.asarray(s, dtype=np.float64)
    keep = (s >= -1e-12) & (s <= helix.L + 1e-12) if keep is None else keep
    r = lateral(x, p0, p1)
    ra = helix.radius(s)
    lat = float(np.sqrt(np.mean((r[keep] - ra[keep]) ** 2)) / helix.r_max)
    e = (p1 - p0) / np.linalg.norm(p1 - p0)
    t = np.diff(x, axis=0)
    t /= np.linalg.norm(t, axis=1)[:, None]
    sm = 0.5 * (s[1:] + s[:-1])
    ek = keep[1:] & keep[:-1]
    c = t @ e
    cmin = float(np.min(c[ek]))
    env = (c - cmin) / (1.0 - cmin)
    env_err = float(np.sqrt(np.mean((env[ek] - helix.envelope(sm[ek])) ** 2)))
    i = int(np.argmax(np.where(keep, r, -1.0)))
    return {"lateral": lat, "envelope": env_err, "r_max": float(r[i]), "centre": float(s[i]), "cos_phi_max": cmin}


# ------------------------------------------------------------------ taichirod

def taichirod_scene(nodes=None, slack=SLACK, overrides=None, path=SCENE):
    """scenes/helical_buckling.toml at `nodes` nodes, its bump's amplitude set so
    that the clamp points are exactly L - slack apart (bisection on
    rod.perturbation; the initial projection onto exact edges pulls the clamps
    in). Returns the scene."""
    import taichirod as tr

    over = dict(overrides or {})
    if nodes is not None:
        over["rod.nodes"] = nodes
    base = tr.load_scene(path, overrides=over)
    L = base.rod.length
    target = L - slack

    def extension(a):
        sim = tr.Simulation(tr.load_scene(path, overrides={**over, "rod.perturbation": a}))
        return sim.diagnostics()["extension"]

    lo, hi = 0.5 * base.rod.perturbation, 1.5 * base.rod.perturbation
    if not (extension(lo) > target > extension(hi)):
        raise ValueError("the slack bracket around the scene's rod.perturbation failed")
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if extension(mid) > target:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-12:
            break
    return tr.load_scene(path, overrides={**over, "rod.perturbation": 0.5 * (lo + hi)})


def taichirod_shape(sim):
    """(nodes, arclength, clamp point 0, clamp point 1) of a Simulation with both
    ends clamped (node 0 sits at s = -h/2; a clamp point is the midpoint of its
    held edge)."""
    x = sim.snapshot()["x"]
    h = sim.scene.h
    s = h * np.arange(len(x)) - 0.5 * h
    return x, s, 0.5 * (x[0] + x[1]), 0.5 * (x[-1] + x[-2])
