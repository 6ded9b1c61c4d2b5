"""The validated, frozen scene: `Scene` (its sections and the values derived from them) and `Section`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..chain import matched_bending_stiffness
from .schema import AUTO, SCHEMA
from .toml import toml_value

AUTO_CONTACT_RADIUS_EDGES = 2.5    # contact.radius = "auto": 2.5 edge lengths (the paper uses 2–3)
AUTO_DH_CUTOFF_DEBYE = 12.0        # contact.dh_cutoff = "auto": r_D = 2a + 12 λ (the tail of two crossing
#                                    strands' energy beyond it, ∝ e^{−(r_D − λ)/λ}, is below 1e-3 of their
#                                    energy at the effective diameter from 10 mM to 1 M)
EXCLUSION_ROUNDING = 1e-9          # an exclusion of exactly k nodes (up to rounding) stays k, not k + 1


@dataclass(frozen=True)
class Section:
    """A validated scene section: attribute access to its resolved keys."""

    values: tuple

    def __getattr__(self, item):
        for k, v in object.__getattribute__(self, "values"):
            if k == item:
                return v
        raise AttributeError(item)

    def as_dict(self) -> dict:
        return dict(self.values)


@dataclass(frozen=True)
class Scene:
    name: str
    rod: Section
    model: Section
    material: Section
    twist: Section
    drag: Section
    load: Section
    ends: Section
    thermal: Section
    contact: Section
    growth: Section
    physical: Section
    run: Section
    source: str = field(default="", compare=False)
    units: Any = field(default=None, compare=False)      # units.Units of a [physical] section, or None

    @property
    def overdamped(self) -> bool:
        return self.model.dynamics == "overdamped"

    @property
    def closed(self) -> bool:
        return self.rod.topology == "closed"

    @property
    def has_ends(self) -> bool:
        """Whether [ends] sets anything beyond free, unloaded ends."""
        return any(v != SCHEMA["ends"][k].default for k, v in self.ends.values)

    def held_nodes(self, which: str) -> int:
        """Nodes held at 'start' or 'end': 0 free, 1 pinned, 2 clamped."""
        return {"free": 0, "pinned": 1, "clamped": 2, "bead": 0}[getattr(self.ends, which)]

    @property
    def h(self) -> float:
        """Edge length at t = 0. A clamped end's clamp point is the midpoint of
        its held edge, so each clamp adds half an edge outside the rod's length."""
        n_edges = self.rod.nodes if self.closed else self.rod.nodes - 1 - 0.5 * self.clamps
        return self.rod.length / n_edges

    @property
    def clamps(self) -> int:
        """Number of clamped ends (0 on closed rods)."""
        if self.closed:
            return 0
        return sum(getattr(self.ends, w) == "clamped" for w in ("start", "end"))

    @property
    def s0(self) -> float:
        """Arclength of node 0: −h/2 with the start clamped (its clamp point is
        the midpoint of the first edge), else 0."""
        return -0.5 * self.h if (not self.closed and self.ends.start == "clamped") else 0.0

    @property
    def bending_stiffness(self) -> float:
        """The bending stiffness the kernels use: A = 1/Γ, or with thermal.match_persistence the
        grid's renormalised A_h (`chain.matched_bending_stiffness`: the discrete chain's tangent
        correlation is exp(−s/Lp), Lp = A/kT)."""
        a = 1.0 / self.material.gamma
        if self.thermal.match_persistence and self.thermal.kT > 0.0:
            return matched_bending_stiffness(a / self.thermal.kT, self.h, self.thermal.kT)
        return a

    @property
    def curved(self) -> bool:
        """Whether the rod has a rest curvature (material.kappa0 or material.kappa0_table)."""
        m = self.material
        return m.kappa0_table is not None or m.kappa0 != (0.0, 0.0)

    def rest_curvature(self, fraction) -> "np.ndarray":
        """(κ0₁, κ0₂) at material fractions s/L (an array), shape (len, 2)."""
        f = np.asarray(fraction, dtype=float)
        table = self.material.kappa0_table
        if table is None:
            return np.tile(np.asarray(self.material.kappa0, dtype=float), (f.size, 1))
        rows = np.asarray(table, dtype=float)
        return np.stack([np.interp(f, rows[:, 0], rows[:, c]) for c in (1, 2)], axis=1)

    @property
    def contact_radius(self) -> float:
        r = self.contact.radius
        return AUTO_CONTACT_RADIUS_EDGES * self.h if r == AUTO else float(r)

    @property
    def dh_cutoff_distance(self) -> float:
        """The Debye–Hückel law's cutoff r_D (0: no screened electrostatics)."""
        lam = self.contact.debye_length
        if not lam > 0.0:
            return 0.0
        c = self.contact.dh_cutoff
        return 2.0 * self.contact_radius + AUTO_DH_CUTOFF_DEBYE * lam if c == AUTO else float(c) * lam

    def exclusion_nodes(self, h: float) -> int:
        """Pairs at most this many nodes apart along the rod are skipped, for edge length h."""
        return int(math.ceil(self.contact.exclusion * 2.0 * self.contact_radius / h - EXCLUSION_ROUNDING))

    @property
    def contact_exclusion_nodes(self) -> int:
        """The exclusion at t = 0 (edge length `h`)."""
        return self.exclusion_nodes(self.h)

    def as_dict(self) -> dict:
        out = {"name": self.name}
        for sec in SCHEMA:
            if sec:
                out[sec] = getattr(self, sec).as_dict()
        return out

    def to_toml(self) -> str:
        d = self.as_dict()
        lines = [f"name = {toml_value(d['name'])}"]
        for sec, vals in d.items():
            if sec == "name":
                continue
            lines.append("")
            lines.append(f"[{sec}]")
            for k, v in vals.items():
                if v is None:
                    continue
                lines.append(f"{k} = {toml_value(v)}")
        return "\n".join(lines) + "\n"


def turned(scene: Scene, which: str) -> bool:
    """Whether the end's rotation about its tangent is set (clamped, or given turns)."""
    e = scene.ends
    return (getattr(e, which) in ("clamped", "bead") or getattr(e, f"{which}_turns") != 0.0
            or getattr(e, f"{which}_turn_rate") != 0.0)


def drive(scene: Scene, which: str) -> tuple[float, float]:
    """A turned end's rotation: (rate in rad per time unit, time it stops)."""
    e = scene.ends
    turns, rate = getattr(e, f"{which}_turns"), getattr(e, f"{which}_turn_rate")
    if turns != 0.0:
        t = getattr(e, f"{which}_turn_time")
        return 2.0 * math.pi * turns / t, t
    return 2.0 * math.pi * rate, math.inf
