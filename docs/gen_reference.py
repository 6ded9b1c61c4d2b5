"""Reference pages generated from the code, so that they cannot drift from it.

- `scene_reference()`: every scene-file key from `taichirod.scene.SCHEMA`
  (section, key, type, default, allowed values, meaning).
- `cli_reference()`: every `taichirod` command and option from the argparse
  parser of `taichirod.cli.build_parser()` (with the commands that register
  themselves: plot, render, sweep).

The MkDocs hook `docs/hooks.py` calls both at build time and adds the pages
to the site; `python docs/gen_reference.py scene|cli` prints one of them.

The build fails (`ReferenceError`) when the schema and the notes kept here
disagree: a key without a description, a note or a description naming a key
that is not in the schema, a default of None without a note saying what it
resolves to, a section without a one-line summary, a registered command
missing from the parser, or a date in a description (dates belong in the
changelog only).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys

DATE = re.compile(r"\b\d{4}-\d{2}-\d{2}\b")


class ReferenceError(RuntimeError):
    """The generated reference and the code disagree; the message says where."""


# ---------------------------------------------------------------- scene files

SECTION_DOC = {
    "": "Top-level keys (before any `[section]`).",
    "rod": "The rod's topology, size, grid and initial shape.",
    "model": "Which equations of motion: the paper's inertial rod or the overdamped rod in a viscous fluid.",
    "material": "Stiffnesses: the bending stiffness is Γ⁻¹ and the twist stiffness 1 in the model's units.",
    "twist": "The initial twist.",
    "drag": "Drag and damping (resistive-force theory for the overdamped model).",
    "load": "External loads on the whole rod.",
    "ends": "Boundary conditions of an open rod's two ends (see [Physics: ends](../physics/ends.md)).",
    "thermal": "A heat bath: Langevin or Brownian noise (see [Physics: thermal sampling](../physics/thermal.md)).",
    "contact": "Self-contact (see [Physics: contact](../physics/contact.md)).",
    "growth": "Prescribed uniform growth of the arclength (the B. subtilis macrofibre).",
    "physical": "A scene in physical units, converted once before any kernel compiles "
                "(see [Physics: units](../physics/units.md)). Quantities are strings with a unit, e.g. `\"50 nm\"`.",
    "run": "Time integration, output and checkpoints.",
}

# Notes added to a key's schema description (keyed by the dotted name).
NOTES = {
    "name": "Letters, digits, `-`, `_` and `.` only.",
    "rod.nodes": "A closed rod has N edges, an open rod N − 1. The implicit integrator needs N ≥ 5 on a closed rod.",
    "rod.perturbation_mode": "Closed: cos(2πns/L); open: sin(πns/L).",
    "rod.perturbation_shape": "`mixed` is mode n plus half as much seeded smooth noise.",
    "material.gamma": "Bending stiffness A = Γ⁻¹, twist stiffness C = 1.",
    "twist.total": "Open rods start at ω = ω0 unless set.",
    "ends.start": "Only on open rods, with no growth. A clamp holds the first edge; the clamp point s = 0 is that "
                  "edge's midpoint.",
    "ends.end": "As `ends.start`, at s = L.",
    "thermal.kT": "May be a temperature (`\"298.15 K\"`, `\"25 °C\"`) in a scene with a `[physical]` section.",
    "thermal.seed": "Give each case of a sweep its own seed for independent noise.",
    "contact.radius": "Between 1e-6·L and L/4 when set.",
    "run.dt": "A fixed step is shrunk so that it divides the output interval. Thermal runs need a fixed step.",
    "run.dt_safety": "The RK4 step is also capped by twist waves (dt ≤ h), contact and drag (dt ≤ 1/η).",
    "run.output_interval": "At most `run.t_end`.",
    "physical.supercoiling": "It is a plain number, not a quantity with a unit.",
    "physical.salt": "Sets `contact.debye_length` and `contact.dh_strength` (Stigter's effective charge of DNA); "
                     "needs `contact.enabled`. See [Contact](../physics/contact.md#screened-electrostatics).",
}

# What a default of None resolves to.
DEFAULT_NOTE = {
    "name": "the file's stem",
    "rod.shape": "`\"circle\"` (closed), `\"line\"` (open)",
    "rod.arc_angle": "1.0 (open `\"arc\"`)",
    "twist.total": "0 (closed); open: ω = ω0",
    "ends.start_turn_time": "— (required with `ends.start_turns`)",
    "ends.end_turn_time": "— (required with `ends.end_turns`)",
    "ends.start_travel_time": "— (required with `ends.start_travel`)",
    "ends.end_travel_time": "— (required with `ends.end_travel`)",
    "material.kappa0_table": "— (`material.kappa0` applies)",
    **{f"physical.{k}": "—" for k in ("contour_length", "bending_persistence", "bending_stiffness",
                                      "twist_persistence", "twist_stiffness", "radius", "t_end",
                                      "output_interval", "supercoiling")},
    "physical.salt": "— (no screened electrostatics)",
    "physical.hydrodynamic_radius": "`physical.radius`",
    "physical.viscosity": "`\"0.89 mPa s\"` (water at 25 °C)",
    "physical.temperature": "`\"298.15 K\"`",
}

# Replacement descriptions for schema descriptions that carry a date (the
# changelog's business); each must still be needed, i.e. its schema
# description must still contain a date.
DATE_FREE = {}       # key → a date-free description, while the schema text of that key still has a date

KIND = {"int": "integer", "float": "number", "str": "string", "bool": "boolean", "float_or_auto": "number or `\"auto\"`",
        "vec3": "3 numbers", "vec2": "2 numbers", "table3": "rows [s/L, a, b]", "quantity": "quantity with a unit"}


def _dotted(sec: str, key: str) -> str:
    return f"{sec}.{key}" if sec else key


def _fmt_default(v) -> str:
    if isinstance(v, bool):
        return "`true`" if v else "`false`"
    if isinstance(v, str):
        return f'`"{v}"`'
    if isinstance(v, tuple):
        return "`[" + ", ".join(f"{c:g}" for c in v) + "]`"
    if isinstance(v, float):
        if abs(v - 2 * math.pi) < 1e-15:
            return "2π"
        return f"`{v:g}`"
    return f"`{v}`"


def _cell(text: str) -> str:
    """Text for a Markdown table cell: outside `code`, < > * are escaped (`outputs/<name>/` is no HTML tag)."""
    parts = text.replace("\n", " ").split("`")
    for i in range(0, len(parts), 2):
        parts[i] = parts[i].replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace("*", "\\*")
    return "`".join(parts).replace("|", "\\|")


def _keys_named(text: str, sections) -> list[tuple[str, str]]:
    """Dotted `section.key` names in a description (section a schema section)."""
    names = "|".join(re.escape(s) for s in sections if s)
    text = re.sub(r"\]\([^)]*\)", "]", text)          # not link targets (physics/ends.md)
    return re.findall(rf"(?<![\w.])({names})\.([a-z_][a-z0-9_]*)", text)


def check_scene_docs(schema) -> list[str]:
    """Every disagreement between SCHEMA and the notes here, one line each."""
    problems = []
    all_keys = {_dotted(s, k) for s in schema for k in schema[s]}
    for table, what in ((NOTES, "NOTES"), (DEFAULT_NOTE, "DEFAULT_NOTE"), (DATE_FREE, "DATE_FREE")):
        for name in table:
            if name not in all_keys:
                problems.append(f"{what} names {name!r}, which is not a scene key")
    for s in schema:
        if s not in SECTION_DOC:
            problems.append(f"section [{s}] has no summary in SECTION_DOC")
    for s in SECTION_DOC:
        if s not in schema:
            problems.append(f"SECTION_DOC names section [{s}], which is not in the schema")
    for s, keys in schema.items():
        for k, spec in keys.items():
            name = _dotted(s, k)
            if not spec.doc.strip():
                problems.append(f"{name}: no description in SCHEMA")
            if spec.default is None and name not in DEFAULT_NOTE:
                problems.append(f"{name}: default None without a DEFAULT_NOTE saying what it resolves to")
            if name in DATE_FREE and not DATE.search(spec.doc):
                problems.append(f"{name}: DATE_FREE replacement no longer needed (the schema text has no date)")
            text = " ".join([DATE_FREE.get(name, spec.doc), NOTES.get(name, ""), DEFAULT_NOTE.get(name, "")])
            if DATE.search(text):
                problems.append(f"{name}: description carries a date (dates go in the changelog): {text!r}")
            for sec, key in _keys_named(text, schema):
                if key not in schema[sec]:
                    problems.append(f"{name}: description names {sec}.{key}, which is not a scene key")
    for s, doc in SECTION_DOC.items():
        for sec, key in _keys_named(doc, schema):
            if key not in schema.get(sec, {}):
                problems.append(f"SECTION_DOC[{s!r}] names {sec}.{key}, which is not a scene key")
    return problems


def scene_reference() -> str:
    from taichirod.scene import SCHEMA

    problems = check_scene_docs(SCHEMA)
    if problems:
        raise ReferenceError("scene reference: " + "; ".join(problems))
    n = sum(len(v) for v in SCHEMA.values())
    out = [
        "# Scene file reference",
        "",
        "<!-- generated at build time from taichirod.scene.SCHEMA by docs/gen_reference.py: do not edit -->",
        "",
        f"All {n} keys of a scene file, generated from the schema that validates them "
        "(`taichirod.scene.SCHEMA`), so this table is the validator's own list. Every key has a default; "
        "a key not listed here is refused with the nearest valid name suggested. The rules *between* keys "
        "are listed [below](#rules-between-keys).",
        "",
    ]
    for s, keys in SCHEMA.items():
        title = "Top level" if s == "" else f"[{s}]"
        out += [f"## {title}", "", SECTION_DOC[s], ""]
        out += ["| key | type | default | allowed | meaning |", "|---|---|---|---|---|"]
        for k, spec in keys.items():
            name = _dotted(s, k)
            default = DEFAULT_NOTE[name] if spec.default is None else _fmt_default(spec.default)
            allowed = (", ".join(f'`"{c}"`' for c in spec.choices) if spec.choices
                       else (spec.expect or "any"))
            meaning = DATE_FREE.get(name, spec.doc)
            meaning = meaning[0].upper() + meaning[1:]
            if not meaning.endswith("."):
                meaning += "."
            if name in NOTES:
                meaning += " " + NOTES[name]
            out.append(f"| `{name}` | {KIND[spec.kind]} | {_cell(default)} | {_cell(allowed)} | {_cell(meaning)} |")
        out.append("")
    out += [
        "## Rules between keys",
        "",
        "Checked after every key on its own is valid (`taichirod check SCENE` reports them all, one line each, "
        "exit code 2):",
        "",
        "- a closed rod's `rod.shape` is `\"circle\"`; an open rod's is `\"line\"` or `\"arc\"`; "
        "`rod.arc_angle` only on an open arc;",
        "- `rod.perturbation_center` lies in [0, `rod.length`]; `run.output_interval` ≤ `run.t_end`;",
        "- `[ends]` only on open rods, with `growth.rate = 0`; an end force only on a free end; an end moment "
        "only on an end free to turn; `*_turns` need `*_turn_time`, and not together with `*_turn_rate`; a "
        "straight rod held at both ends needs `rod.perturbation > 0`; enough nodes beyond the held ones;",
        "- `thermal.kT > 0` needs `run.integrator = \"implicit\"`, a fixed `run.dt`, no growth, "
        "and (overdamped, `drag.tangential_ratio ≠ 1`) a ratio in [0.25, 1] with `thermal.scheme = \"midpoint\"`; "
        "`thermal.match_persistence` needs `thermal.kT > 0`;",
        "- `model.dynamics = \"overdamped\"` needs `run.integrator = \"implicit\"`;",
        "- with contact, enough nodes that the exclusion window fits on the rod;",
        "- the implicit integrator on a closed rod needs `rod.nodes` ≥ 5;",
        "- a hand-set `run.dt` above the stability limit is refused unless `run.allow_unstable_dt = true` "
        "(RK4: 2.4× its automatic step; implicit: 2× the explicit contact limit);",
        "- keys derived from `[physical]` (`material.gamma`, `drag.*`, `contact.radius`, `twist.total`, "
        "`run.t_end`, `run.output_interval`) may be set as well only if they agree.",
        "",
        "Integer keys take TOML integers only: `nodes = 64`; `64.0` is refused like `64.5`.",
        "",
    ]
    return "\n".join(out)


# ---------------------------------------------------------------- the CLI

def _subcommands(parser: argparse.ArgumentParser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            return [(name, helps.get(name, ""), sp) for name, sp in action.choices.items()]
    return []


def _arg_row(a: argparse.Action) -> str | None:
    if a.help == argparse.SUPPRESS or isinstance(a, argparse._HelpAction):
        return None
    if a.option_strings:
        names = ", ".join(a.option_strings)
        if a.nargs == 0:
            spelled = f"`{names}`"
        else:
            meta = a.metavar or a.dest.upper()
            if a.nargs == "?":
                meta = f"[{meta}]"
            spelled = f"`{names} {meta}`"
    else:
        spelled = f"`{a.metavar or a.dest}`" + (" (optional)" if a.nargs == "?" else "")
    if isinstance(a, argparse._AppendAction) and "repeatable" not in (a.help or ""):
        spelled += " (repeatable)"
    if a.choices:
        allowed = ", ".join(f"`{c}`" for c in a.choices)
    else:
        allowed = ""
    if a.default in (None, False, [], "") or a.nargs == 0:
        default = ""
    else:
        default = f"`{a.default}`"
    help_text = (a.help or "").replace("%(default)s", str(a.default)).replace("%%", "%")
    if a.required and a.option_strings:
        help_text = "**required.** " + help_text
    return f"| {_cell(spelled)} | {_cell(default)} | {_cell(allowed)} | {_cell(help_text)} |"


def cli_reference() -> str:
    os.environ["COLUMNS"] = "100"           # argparse wraps usage lines to the terminal width
    import importlib

    from taichirod import cli

    for mod in cli.EXTRA_COMMANDS:         # build_parser skips a module that fails to import: not here
        try:
            importlib.import_module(f"taichirod.{mod}")
        except ImportError as exc:
            raise ReferenceError(f"CLI reference: taichirod.{mod} does not import, so its commands would be "
                                 f"missing ({exc}); install the package with `pip install -e \".[docs]\"`") from exc
    parser = cli.build_parser()
    subs = _subcommands(parser)
    if len(subs) < 2 + len(cli.EXTRA_COMMANDS):
        raise ReferenceError(f"CLI reference: only {[n for n, _, _ in subs]} in the parser")
    out = [
        "# Command line reference",
        "",
        "<!-- generated at build time from taichirod.cli.build_parser() by docs/gen_reference.py: do not edit -->",
        "",
        "Generated from the argparse parser of `taichirod.cli`, so every command and option below is the "
        "program's own. `python -m taichirod ...` is the same as `taichirod ...`; `taichirod COMMAND --help` "
        "prints the same text.",
        "",
        f"{parser.description}",
        "",
        "| command | what it does |",
        "|---|---|",
    ]
    out += [f"| [`{n}`](#taichirod-{n}) | {_cell(h or '')} |" for n, h, _ in subs]
    out += ["", f"**Exit codes.** {parser.epilog[len('exit codes: '):] if parser.epilog else ''}.", ""]
    for name, help_text, sp in subs:
        out += [f"## taichirod {name}", "", "```text", sp.format_usage().strip(), "```", ""]
        if sp.description:
            out += [_cell(sp.description), ""]
        rows = [r for r in (_arg_row(a) for a in sp._actions) if r]
        out += ["| argument | default | choices | meaning |", "|---|---|---|---|", *rows, ""]
        if sp.epilog:
            out += [_cell(sp.epilog), ""]
    return "\n".join(out)


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "scene"
    print({"scene": scene_reference, "cli": cli_reference}[what]())
