"""Scene files: TOML → validated, frozen `Scene`.

Every key is declared once in `SCHEMA` with its type, default, allowed range
and a one-line description; validation errors name the dotted key, what was
expected and the value given, and suggest the nearest valid key for a
misspelling. `Scene.to_toml()` writes the fully resolved scene back out.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from .errors import SceneError

AUTO = "auto"
IMPLICIT_MIN_CLOSED_NODES = 5      # the cyclic banded solve needs its corners outside the band
IMPLICIT_CONTACT_SAFETY = 0.7      # implicit step with explicit contact: dt ≤ 0.7/ω_c
OVERDAMPED_CONTACT_SAFETY = 1.0    # overdamped: dt ≤ 1.0·ζ⊥/ω_c²


@dataclass(frozen=True)
class Key:
    kind: str                      # "int" | "float" | "str" | "bool" | "float_or_auto"
    default: Any
    doc: str
    check: Callable[[Any], bool] | None = None
    expect: str = ""               # range text for messages, e.g. "> 0"
    choices: tuple = ()


def _pos(v):
    return v > 0


def _nonneg(v):
    return v >= 0


SCHEMA: dict[str, dict[str, Key]] = {
    "": {
        "name": Key("str", None, "run name; output folder outputs/<name>/ (default: file stem)",
                    lambda v: v != "" and all(c.isalnum() or c in "-_." for c in v),
                    "a non-empty name of letters, digits, '-', '_' or '.'"),
    },
    "rod": {
        "topology": Key("str", "closed", "closed ring or open rod with free ends", choices=("closed", "open")),
        "length": Key("float", 2 * math.pi, "total arclength L at t = 0", lambda v: 0 < v <= 1e9, "in (0, 1e9]"),
        "nodes": Key("int", 64, "number of discretization nodes N", lambda v: 4 <= v <= 10_000_000,
                     "in [4, 10⁷]"),
        "shape": Key("str", None, "initial centreline: closed 'circle'; open 'line' or 'arc'",
                     choices=("circle", "line", "arc")),
        "arc_angle": Key("float", None, "open 'arc': total turning angle in radians (default 1.0)", lambda v: 0 < v < 2 * math.pi,
                         "in (0, 2π)"),
        "perturbation": Key("float", 1e-3, "out-of-plane shape perturbation amplitude, relative to L", _nonneg, ">= 0"),
        "perturbation_shape": Key("str", "mixed", "'mixed' (mode + seeded random), 'mode', 'bump', 'random', 'none'",
                                  choices=("mixed", "mode", "bump", "random", "none")),
        "perturbation_mode": Key("int", 2, "wave number n of the 'mode' perturbation", lambda v: v >= 1, ">= 1"),
        "perturbation_center": Key("float", 0.0, "arclength s of the 'bump' centre (0 <= s <= L)", _nonneg, ">= 0"),
        "perturbation_width": Key("float", 0.05, "'bump' width (Gaussian sigma), relative to L", _pos, "> 0"),
        "seed": Key("int", 0, "seed of the random part of the perturbation", _nonneg, ">= 0"),
    },
    "model": {
        "dynamics": Key("str", "inertial", "'inertial' (the paper's: mass per length 1, drag η1) or 'overdamped' "
                        "(no inertia: velocity = mobility × force, twist by torque balance)",
                        choices=("inertial", "overdamped")),
    },
    "material": {
        "gamma": Key("float", 1.0, "Γ = C/A, twist over bending stiffness", _pos, "> 0"),
        "omega0": Key("float", 0.0, "intrinsic twist density ω0"),
    },
    "twist": {
        "total": Key("float", None, "Tw at t = 0 in turns (closed rods; open rods start at ω0 unless set)"),
        "modulation": Key("float", 0.0, "ω(s,0) = 2π·Tw/L·(1 + modulation·sin(2πs/L))"),
    },
    "drag": {
        "eta1": Key("float", 1.0, "translational drag per length normal to the rod, η1 = ζ⊥", _nonneg, ">= 0"),
        "eta2": Key("float", 1.0, "inertial: twist (spin) damping η2 of the intrinsic spin", _nonneg, ">= 0"),
        "tangential_ratio": Key("float", 1.0, "ζ∥/ζ⊥, drag along the rod over drag across it (1: isotropic; "
                                "0.5: slender filament)", lambda v: 0 < v <= 10, "in (0, 10]"),
        "rotational": Key("float", 1.0, "overdamped: rotational drag per length ζ_r of the spin about the tangent",
                          _pos, "> 0"),
    },
    "load": {
        "body_force": Key("vec3", (0.0, 0.0, 0.0), "uniform force per unit length [fx, fy, fz] (gravity, "
                          "sedimentation)"),
    },
    "ends": {
        **{f"{w}": Key("str", "free", f"the rod's {where}: 'free', 'pinned' (position held, free to turn) or "
                       "'clamped' (position and tangent held, turned by its turns keys)",
                       choices=("free", "pinned", "clamped")) for w, where in (("start", "start s = 0"),
                                                                                ("end", "end s = L"))},
        **{f"{w}_force": Key("vec3", (0.0, 0.0, 0.0), f"free {w}: applied force [fx, fy, fz] on the {w} node")
           for w in ("start", "end")},
        **{f"{w}_moment": Key("float", 0.0, f"free or pinned {w}: applied twisting moment about the tangent "
                              "(ω there = ω0 + M/C)") for w in ("start", "end")},
        **{f"{w}_turns": Key("float", 0.0, f"turns of the {w}'s material frame about the tangent (right-handed "
                             f"about the tangent pointing along s), at a constant rate over {w}_turn_time; a "
                             "clamped end's rotation is held when 0, and any end given turns is held in rotation "
                             "(a magnetic bead)") for w in ("start", "end")},
        **{f"{w}_turn_time": Key("float", None, f"the time over which {w}_turns are made", _pos, "> 0")
           for w in ("start", "end")},
        **{f"{w}_turn_rate": Key("float", 0.0, f"turns per time unit of the {w} for the whole run (instead of "
                                 f"{w}_turns)") for w in ("start", "end")},
    },
    "thermal": {
        "kT": Key("float", 0.0, "thermal energy in the scene's energy unit (C = 1: the bending persistence length is "
                  "Lp = A/kT = 1/(Γ·kT)); 0: no noise. Needs the implicit integrator with a fixed run.dt",
                  _nonneg, ">= 0"),
        "seed": Key("int", 0, "seed of the noise: the same seed gives a bit-identical run (the k-th copy of a scene "
                    "in an ensemble draws stream k)", lambda v: 0 <= v < 2 ** 52, "in [0, 2⁵²)"),
        "fixman": Key("bool", True, "add the Fixman potential (kT/2)·ln det G, so that the rigid edges sample a "
                      "stiff filament's Boltzmann distribution in its bending angles (false: the rigid-rod "
                      "ensemble, with the extra metric factor √det G)"),
        "scheme": Key("str", "midpoint", "the stochastic step: 'midpoint' (two evaluations: the explicit part by "
                      "the midpoint rule, second order for the frozen-noise flow) or 'euler' (one evaluation, "
                      "explicit Euler: weak order 1; the scheme of the earlier taichirod versions)",
                      choices=("midpoint", "euler")),
        "match_persistence": Key("bool", False, "renormalise the grid's bending stiffness so that the discrete "
                                 "chain's tangent correlation is the worm-like chain's exp(−s/Lp), Lp = A/kT, at "
                                 "every s = k·h (A_h/A = 0.63, 0.75, 0.86 at h = Lp/3, Lp/5, Lp/10); false: the "
                                 "grid uses A, and the chain's decay length is ≈ Lp·(1 + 1.5h/Lp)"),
    },
    "contact": {
        "enabled": Key("bool", False, "self-contact r⁻¹⁰ repulsion through a spatial hash"),
        "radius": Key("float_or_auto", AUTO, "filament radius a; 'auto' = 2.5 edge lengths (the paper: 2–3)",
                      _pos, "> 0"),
        "strength": Key("float", 1.0, "pair strength k in units of Γ⁻¹/a³", _pos, "> 0"),
        "cutoff": Key("float", 1.5, "cutoff distance in units of 2a (potential force-shifted there)",
                      lambda v: v > 1.0, "> 1"),
        "exclusion": Key("float", 1.6, "pairs closer than exclusion·2a in arclength are skipped",
                         lambda v: v >= 0.5, ">= 0.5"),
    },
    "growth": {
        "rate": Key("float", 0.0, "prescribed uniform growth rate r: arclength grows as e^{rt} (0: inextensible)",
                    lambda v: 0 <= v <= 100, "in [0, 100]"),
        "regrid": Key("bool", True, "insert a node in every edge after each doubling of the arclength"),
    },
    "physical": {k: Key("quantity", None, doc) for k, doc in (
        ("contour_length", "contour length: nm, µm or bp (sets the length unit ℓ = L / rod.length)"),
        ("bending_persistence", "bending persistence length A/kT (or bending_stiffness)"),
        ("bending_stiffness", "bending stiffness A: J m, pN nm^2 or kT nm (or bending_persistence)"),
        ("twist_persistence", "twist persistence length C/kT (or twist_stiffness)"),
        ("twist_stiffness", "twist stiffness C: J m, pN nm^2 or kT nm (or twist_persistence)"),
        ("radius", "filament radius: the contact radius a"),
        ("hydrodynamic_radius", "radius for the drag (default: radius)"),
        ("viscosity", "solvent viscosity: Pa s, mPa s, cP (default 0.89 mPa s, water at 25 °C)"),
        ("temperature", "temperature: K or °C (default 298.15 K)"),
        ("supercoiling", "closed DNA: supercoiling density σ, ΔLk = σ·bp/10.5 (a number)"),
        ("t_end", "end time with a unit (s, ms, us, ns): sets run.t_end"),
        ("output_interval", "output interval with a unit: sets run.output_interval"),
    )},
    "run": {
        "t_end": Key("float", 10.0, "end time", _pos, "> 0"),
        "integrator": Key("str", "implicit", "'implicit' (IMEX: bending, twist waves and drag implicit; "
                          "adaptive steps) or 'rk4' (the paper's explicit scheme, the reference)",
                          choices=("implicit", "rk4")),
        "dt": Key("float_or_auto", AUTO, "time step, or 'auto' (implicit: adaptive from run.rtol; rk4: the stable "
                  "estimate from h and Γ)", _pos, "> 0"),
        "rtol": Key("float", 0.03, "implicit, dt = 'auto': error of a step relative to the step's own change",
                    lambda v: 0 < v <= 1, "in (0, 1]"),
        "dt_max": Key("float_or_auto", AUTO, "implicit, dt = 'auto': the largest step ('auto': the output interval, "
                      "and the contact limit when contact is on)", _pos, "> 0"),
        "dt_safety": Key("float", 0.25, "rk4, dt = 'auto': dt = dt_safety·h²·√Γ (capped by damping and twist waves)",
                         lambda v: 0 < v <= 0.6, "in (0, 0.6]"),
        "output_interval": Key("float", 0.5, "time between output frames and diagnostics rows", _pos, "> 0"),
        "allow_unstable_dt": Key("bool", False, "accept a hand-set run.dt above the stability limit "
                                 "(the run then stops with exit code 3 if it blows up)"),
        "checkpoint_every": Key("int", 10, "write checkpoint.npz every K output frames (0: only at start/stop)",
                                _nonneg, ">= 0"),
    },
}


def _type_name(kind: str) -> str:
    return {"int": "an integer", "float": "a number", "str": "a string", "bool": "true or false",
            "float_or_auto": "a number or \"auto\"", "vec3": "a list of 3 numbers",
            "quantity": "a quantity with a unit (e.g. \"50 nm\")"}[kind]


def _coerce(path: str, spec: Key, value: Any) -> Any:
    kind = spec.kind
    if kind == "quantity":           # checked with its unit by `units.convert`
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise SceneError(path, f"expected {_type_name(kind)}, got {value!r}")
        return value
    if kind == "vec3":
        if (not isinstance(value, (list, tuple)) or len(value) != 3
                or any(isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c) for c in value)):
            raise SceneError(path, f"expected {_type_name(kind)}, got {value!r}")
        return tuple(float(c) for c in value)
    if kind == "float_or_auto" and isinstance(value, str):
        if value != AUTO:
            raise SceneError(path, f"expected {_type_name(kind)}, got {value!r}")
        return value
    if kind in ("float", "float_or_auto"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(path, f"expected {_type_name(kind)}, got {_short(value)}")
        try:
            value = float(value)
        except OverflowError:          # an integer beyond the float range (10**400)
            raise SceneError(path, f"expected a finite number, got {_short(value)}") from None
        if not math.isfinite(value):
            raise SceneError(path, f"expected a finite number, got {value!r}")
    elif kind == "int":             # integers only: 64.0 is refused like 64.5 (say 64)
        if isinstance(value, bool) or not isinstance(value, int):
            raise SceneError(path, f"expected {_type_name(kind)}, got {value!r}")
    elif kind == "str":
        if not isinstance(value, str):
            raise SceneError(path, f"expected {_type_name(kind)}, got {value!r}")
    elif kind == "bool":
        if not isinstance(value, bool):
            raise SceneError(path, f"expected {_type_name(kind)}, got {value!r}")
    if spec.choices and value not in spec.choices:
        raise SceneError(path, f"expected one of {', '.join(repr(c) for c in spec.choices)}, got {value!r}")
    if spec.check is not None and not spec.check(value):
        raise SceneError(path, f"expected {spec.expect}, got {_short(value)}")
    return value


def _short(value) -> str:
    """repr(value), a huge integer abbreviated (10**400 has 401 digits)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10 ** 30:
        digits = len(str(abs(value)))
        return f"{'-' if value < 0 else ''}an integer of {digits} digits (about {'-' if value < 0 else ''}1e{digits - 1})"
    return repr(value)


def _suggest(name: str, options) -> str:
    close = difflib.get_close_matches(name, list(options), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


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
        return {"free": 0, "pinned": 1, "clamped": 2}[getattr(self.ends, which)]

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
        grid's renormalised A_h (`stats.matched_bending_stiffness`: the discrete chain's tangent
        correlation is exp(−s/Lp), Lp = A/kT)."""
        a = 1.0 / self.material.gamma
        if self.thermal.match_persistence and self.thermal.kT > 0.0:
            from .stats import matched_bending_stiffness
            return matched_bending_stiffness(a / self.thermal.kT, self.h, self.thermal.kT)
        return a

    @property
    def contact_radius(self) -> float:
        r = self.contact.radius
        return 2.5 * self.h if r == AUTO else float(r)

    def exclusion_nodes(self, h: float) -> int:
        """Pairs at most this many nodes apart along the rod are skipped, for edge length h."""
        return int(math.ceil(self.contact.exclusion * 2.0 * self.contact_radius / h - 1e-9))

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
        lines = [f"name = {_toml_value(d['name'])}"]
        for sec, vals in d.items():
            if sec == "name":
                continue
            lines.append("")
            lines.append(f"[{sec}]")
            for k, v in vals.items():
                if v is None:
                    continue
                lines.append(f"{k} = {_toml_value(v)}")
        return "\n".join(lines) + "\n"


def _toml_value(v) -> str:
    if isinstance(v, tuple):
        return "[" + ", ".join(_toml_value(c) for c in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    raise TypeError(v)


def parse_value(text: str):
    """Parse a command-line override value as a TOML value; bare words are strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _apply_overrides(raw: dict, overrides: dict) -> None:
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        if len(parts) == 1:
            raw[parts[0]] = value
        elif len(parts) == 2:
            sec = raw.setdefault(parts[0], {})
            if not isinstance(sec, dict):
                raise SceneError(parts[0], f"expected a table, got {sec!r}")
            sec[parts[1]] = value
        else:
            raise SceneError(dotted, "expected an override key of the form section.key")


def scene_from_dict(raw: dict, name: str = "scene", source: str = "") -> Scene:
    """Validate a raw (parsed TOML) dict into a frozen Scene. Every problem is
    reported (`SceneError.errors`): first all keys on their own (unknown keys,
    wrong types, values out of range), then, if those are fine, the rules
    between keys."""
    if not isinstance(raw, dict):
        raise SceneError("", "expected a TOML table at the top level")
    import copy

    from .units import convert

    raw = copy.deepcopy(raw)
    units = convert(raw)                   # a [physical] section sets the nondimensional keys
    problems: list[SceneError] = []
    sections = [s for s in SCHEMA if s]
    for k in raw:
        if k not in SCHEMA[""] and k not in SCHEMA:
            problems.append(SceneError(k, "unknown key" + _suggest(k, sections + list(SCHEMA[""]))))
    resolved: dict[str, dict] = {}
    for sec in SCHEMA:
        if sec == "":
            table = {k: v for k, v in raw.items() if k in SCHEMA[""]}
        else:
            table = raw.get(sec, {})
            if not isinstance(table, dict):
                problems.append(SceneError(sec, f"expected a table [{sec}], got {table!r}"))
                table = {}
        out = {}
        for k in table:
            if k not in SCHEMA[sec]:
                p = f"{sec}.{k}" if sec else k
                problems.append(SceneError(p, "unknown key" + _suggest(k, SCHEMA[sec])))
        for k, spec in SCHEMA[sec].items():
            p = f"{sec}.{k}" if sec else k
            out[k] = spec.default
            if k in table:
                try:
                    out[k] = _coerce(p, spec, table[k])
                except SceneError as exc:
                    problems.append(exc)
        resolved[sec] = out
    if problems:
        raise SceneError.combine(problems)
    scene = _resolve(resolved, raw, name, source, problems, units)
    if problems:
        raise SceneError.combine(problems)
    return scene


def _resolve(resolved: dict, raw: dict, name: str, source: str, problems: list, units=None) -> Scene | None:
    """Topology-dependent defaults and the rules between keys (each broken rule
    is appended to `problems`)."""
    def bad(key, message):
        problems.append(SceneError(key, message))

    scene_name = resolved[""]["name"] or name
    rod = resolved["rod"]
    closed = rod["topology"] == "closed"
    if rod["shape"] is None:
        rod["shape"] = "circle" if closed else "line"
    if closed and rod["shape"] != "circle":
        bad("rod.shape", f"expected 'circle' for a closed rod, got {rod['shape']!r}")
    if not closed and rod["shape"] == "circle":
        bad("rod.shape", "expected 'line' or 'arc' for an open rod, got 'circle'")
    rod_tbl = raw.get("rod", {})
    if closed and "arc_angle" in rod_tbl:
        bad("rod.arc_angle", "only applies to an open rod with shape 'arc'")
    if not closed and rod["arc_angle"] is None:
        rod["arc_angle"] = 1.0
    if rod["perturbation_center"] > rod["length"]:
        bad("rod.perturbation_center",
            f"expected an arclength in [0, rod.length = {rod['length']}], got {rod['perturbation_center']}")
    tw = resolved["twist"]
    if tw["total"] is None and closed:
        tw["total"] = 0.0

    run = resolved["run"]
    if run["output_interval"] > run["t_end"]:
        bad("run.output_interval", f"expected a value <= run.t_end = {run['t_end']}, got {run['output_interval']}")
    scene = Scene(
        name=scene_name,
        **{sec: Section(tuple(resolved[sec].items())) for sec in SCHEMA if sec},
        source=source,
        units=units,
    )
    if not (scene.h > 0 and math.isfinite(scene.h)):      # e.g. rod.length = 5e-324: L/N underflows to 0
        bad("rod.length", f"expected a length whose edge length L/N is a positive number, got {rod['length']!r} "
                          f"(edge length {scene.h!r} with {rod['nodes']} nodes)")
        return scene
    _check_ends(scene, resolved, bad)
    _check_thermal(scene, bad)
    if scene.overdamped and run["integrator"] == "rk4":
        bad("run.integrator", "expected \"implicit\" for model.dynamics = \"overdamped\" (explicit overdamped "
                              "bending needs dt ∝ h⁴)")
    if scene.contact.radius != AUTO and not (1e-6 * rod["length"] <= scene.contact.radius <= 0.25 * rod["length"]):
        bad("contact.radius", f"expected a radius between 1e-6·L and L/4 (L = rod.length = "
                              f"{rod['length']:g}), got {scene.contact.radius!r}")
    elif scene.contact.enabled and not math.isfinite(scene.contact.exclusion * 2.0 * scene.contact_radius / scene.h):
        bad("contact.exclusion", f"expected a number >= 0.5 whose exclusion arclength (exclusion·2a) is at most "
                                 f"the rod's length, got {scene.contact.exclusion!r}")
    elif scene.contact.enabled:
        excl = scene.contact_exclusion_nodes
        room = scene.rod.nodes // 2 if closed else scene.rod.nodes - 1
        if excl >= room - 1:
            bad("rod.nodes", f"expected more nodes for contact.radius = {scene.contact_radius:.3g}: "
                             f"the contact exclusion spans {excl} nodes, got nodes = {scene.rod.nodes}")
    if run["integrator"] == "implicit" and closed and rod["nodes"] < IMPLICIT_MIN_CLOSED_NODES:
        bad("rod.nodes", f"expected at least {IMPLICIT_MIN_CLOSED_NODES} nodes for a closed rod with "
                         f"run.integrator = \"implicit\" (or use \"rk4\"), got {rod['nodes']}")
    if run["dt"] != AUTO and not run["allow_unstable_dt"] and not problems:
        limit = stability_limit(scene)
        if run["dt"] > limit:
            what = (f"h = {scene.h:.3g}, Γ = {scene.material.gamma:g}" if run["integrator"] == "rk4"
                    else f"explicit contact, radius {scene.contact_radius:.3g}")
            bad("run.dt", f"expected a step at most the stability limit {limit:.3g} ({what}), got {run['dt']}; "
                          f"use dt = \"auto\", or set run.allow_unstable_dt = true to try it anyway")
    return scene


def _check_ends(scene: Scene, resolved: dict, bad) -> None:
    """The rules of [ends]: open rods (either integrator), no growth, and
    each key on the kind of end it applies to."""
    if not scene.has_ends:
        return
    ends = resolved["ends"]
    first = next(k for k, v in ends.items() if v != SCHEMA["ends"][k].default)
    if scene.closed:
        bad(f"ends.{first}", "only applies to an open rod (rod.topology = \"open\")")
        return
    if scene.growth.rate != 0.0:
        bad(f"ends.{first}", "expected growth.rate = 0 with held, loaded or turned ends")
    for w in ("start", "end"):
        kind = ends[w]
        if kind != "free" and any(c != 0.0 for c in ends[f"{w}_force"]):
            bad(f"ends.{w}_force", f"only applies to a free end (ends.{w} = \"free\"), got ends.{w} = \"{kind}\"; "
                                   "a held end's force is its reaction (the end_force_* diagnostics)")
        turning = ends[f"{w}_turns"] != 0.0 or ends[f"{w}_turn_rate"] != 0.0
        if (kind == "clamped" or turning) and ends[f"{w}_moment"] != 0.0:
            bad(f"ends.{w}_moment", f"only applies to an end free to turn; a clamped or turned end's rotation "
                                    f"is set by ends.{w}_turns or ends.{w}_turn_rate (its moment is reported)")
        if ends[f"{w}_turns"] != 0.0 and ends[f"{w}_turn_rate"] != 0.0:
            bad(f"ends.{w}_turn_rate", f"expected either ends.{w}_turns (with ends.{w}_turn_time) or "
                                       f"ends.{w}_turn_rate, not both")
        if ends[f"{w}_turns"] != 0.0 and ends[f"{w}_turn_time"] is None:
            bad(f"ends.{w}_turn_time", f"expected a time > 0 over which the {ends[f'{w}_turns']:g} turns of "
                                       f"ends.{w}_turns are made")
    if (scene.held_nodes("start") and scene.held_nodes("end") and scene.rod.shape == "line"
            and (scene.rod.perturbation == 0.0 or scene.rod.perturbation_shape == "none")):
        bad("rod.perturbation", "expected > 0 with both ends held: a straight inextensible rod held taut at both "
                                "ends has no slack and an undetermined tension")
    held = scene.held_nodes("start") + scene.held_nodes("end")
    if scene.rod.nodes - held < 2:
        bad("rod.nodes", f"expected at least {held + 2} nodes with ends.start = \"{ends['start']}\" and "
                         f"ends.end = \"{ends['end']}\", got {scene.rod.nodes}")


def _check_thermal(scene: Scene, bad) -> None:
    """The rules of [thermal]: the implicit integrator's thermal scheme with a
    fixed step; no growth; no clamped ends; isotropic drag for the overdamped
    model (its anisotropic mobility depends on the tangent and would need a
    divergence drift that is not implemented)."""
    if scene.thermal.kT == 0.0:
        if scene.thermal.match_persistence:
            bad("thermal.match_persistence", "expected thermal.kT > 0 (the renormalised stiffness gives the "
                                             "persistence length A/kT)")
        return
    if scene.run.integrator != "implicit":
        bad("thermal.kT", "expected run.integrator = \"implicit\" for a thermal run (the RK4 path is the paper's "
                          "noiseless reference)")
    if scene.run.dt == AUTO:
        bad("run.dt", "expected a fixed step for a thermal run (thermal.kT > 0): an error-controlled step would "
                      "reject noise and bias the sampling; e.g. run.dt = 0.001")
    if scene.growth.rate != 0.0:
        bad("thermal.kT", "expected growth.rate = 0 for a thermal run")
    for w in ("start", "end"):
        if getattr(scene.ends, w) == "clamped":
            bad(f"ends.{w}", "expected 'free' or 'pinned' for a thermal run (clamped ends are not yet supported "
                             "with noise)")
    if scene.overdamped and scene.drag.tangential_ratio != 1.0:
        bad("drag.tangential_ratio", "expected 1 for an overdamped thermal run (the tangent-dependent mobility "
                                     "needs a divergence drift that is not implemented; the inertial model "
                                     "supports anisotropic noise)")


def turned(scene: Scene, which: str) -> bool:
    """Whether the end's rotation about its tangent is set (clamped, or given turns)."""
    e = scene.ends
    return (getattr(e, which) == "clamped" or getattr(e, f"{which}_turns") != 0.0
            or getattr(e, f"{which}_turn_rate") != 0.0)


def drive(scene: Scene, which: str) -> tuple[float, float]:
    """A turned end's rotation: (rate in rad per time unit, time it stops)."""
    e = scene.ends
    turns, rate = getattr(e, f"{which}_turns"), getattr(e, f"{which}_turn_rate")
    if turns != 0.0:
        t = getattr(e, f"{which}_turn_time")
        return 2.0 * math.pi * turns / t, t
    return 2.0 * math.pi * rate, math.inf


def stability_limit(scene: Scene) -> float:
    """The largest hand-set step accepted. RK4: 2.4× the default 'auto' step
    (bending: 0.6·h²√Γ; RK4 was seen to blow up at ≈ 0.7·h²√Γ). Implicit: the
    explicit contact's limit (none without contact; the other explicit terms
    depend on the state, see `integrators.imex.stability_step`)."""
    if scene.run.integrator == "rk4":
        return 2.4 * stable_dt_estimate(scene, safety=0.25)
    return 2.0 * contact_dt_limit(scene)


def contact_frequency(scene: Scene) -> float:
    """Frequency of a node pressed into contact near u = 1: ω_c² ≈ 5.5 k/a with
    k = strength·Γ⁻¹/a³ (0 without contact)."""
    if not scene.contact.enabled:
        return 0.0
    a = scene.contact_radius
    return math.sqrt(5.5 * scene.contact.strength / scene.material.gamma) / (a * a)


def contact_dt_limit(scene: Scene) -> float:
    """The implicit integrator's largest step with explicit contact; inf without
    contact. Inertial: 0.7/ω_c (measured on the clover: stable at 0.75/ω_c,
    marginal at 1.0/ω_c, unstable at 1.24/ω_c). Overdamped: a pressed node
    relaxes at rate ω_c²/ζ⊥ instead of oscillating at ω_c, and the explicit
    stages are stable for rate·dt below ~2: dt = OVERDAMPED_CONTACT_SAFETY·ζ⊥/ω_c²."""
    w = contact_frequency(scene)
    if not w > 0:
        return math.inf
    if scene.overdamped:
        return OVERDAMPED_CONTACT_SAFETY * scene.drag.eta1 / (w * w)
    return IMPLICIT_CONTACT_SAFETY / w


def implicit_dt_max(scene: Scene) -> float:
    """The largest adaptive step: run.dt_max, or the output interval. (With
    contact the step is also held below `contact_dt_limit` scaled by the
    closest pair's distance, in the kernel.)"""
    if scene.run.dt_max != AUTO:
        return float(scene.run.dt_max)
    return scene.run.output_interval


def stable_dt_estimate(scene: Scene, safety: float | None = None) -> float:
    """Explicit-RK4 step estimate ('auto'): bending waves (dt = safety·h²√Γ),
    twist waves (speed 1: dt ~ h), contact stiffness and drag (dt ~ 1/η)."""
    h = scene.h
    s = scene.run.dt_safety if safety is None else safety
    dt = s * h * h * math.sqrt(scene.material.gamma)
    dt = min(dt, 1.0 * h)
    if scene.contact.enabled:
        # contact stiffness per node near u = 1 (`contact_frequency`); RK4 needs
        # ω dt < 2.8; strands pressed to 0.8·2a are 14.5× stiffer (ω ×3.8), so
        # keep ω_c·dt ≤ 0.5
        dt = min(dt, 0.5 / contact_frequency(scene))
    eta = max(scene.drag.eta1, scene.drag.eta2)
    if eta > 0:
        dt = min(dt, 1.0 / eta)
    return dt


def load_scene(path, overrides: dict | None = None) -> Scene:
    """Read and validate a TOML scene file; `overrides` maps dotted keys to values."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SceneError("", f"scene file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError("", f"cannot read scene file {path}: {exc}") from None
    return scene_from_toml(text, name=path.stem, source=str(path), overrides=overrides)


def scene_from_toml(text: str, name: str = "scene", source: str = "", overrides: dict | None = None) -> Scene:
    """Validate a scene given as TOML text (e.g. `Scene.to_toml()`); errors name `source`."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError("", f"{source or 'scene'}: invalid TOML: {exc}") from None
    if overrides:
        _apply_overrides(raw, overrides)
    return scene_from_dict(raw, name=name, source=source)
