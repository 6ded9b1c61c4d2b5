"""Scene files: TOML → validated, frozen `Scene`.

Every key is declared once in `SCHEMA` with its type, default, allowed range
and a one-line description; validation errors name the dotted key, what was
expected and the value given, and suggest the nearest valid key for a
misspelling. `Scene.to_toml()` writes the fully resolved scene back out.

The rooms: `schema` (the keys), `model` (`Scene`, `Section` and the values derived from them),
`validate` (a raw dict → `Scene`, the rules between keys), `load` (files, TOML text, overrides)
and `toml` (the TOML writer and the override-value reader).
"""

from ..integrators.step_size import (  # noqa: F401 - TEMPORARY re-export, see below
    contact_dt_limit, contact_frequency, implicit_dt_max, stability_limit, stable_dt_estimate)
from .load import apply_overrides, load_scene, parse_overrides, scene_from_toml
from .model import Scene, Section, drive, turned
from .schema import AUTO, IMPLICIT_MIN_CLOSED_NODES, SCHEMA, Key
from .toml import parse_value, toml_key, toml_value
from .validate import scene_from_dict

# The step-size policy lives in `taichirod.integrators.step_size`. The re-export above keeps
# `from taichirod.scene import stable_dt_estimate` working for the engine's simulation.py on this
# branch and for tests/test_cli.py, tests/test_sweep.py and benchmarks/bench_dna.py; it goes when
# they import from integrators.step_size (tests/test_layers.py lists it as a temporary exception).

__all__ = ["AUTO", "IMPLICIT_MIN_CLOSED_NODES", "SCHEMA", "Key", "Scene", "Section", "apply_overrides", "drive",
           "load_scene", "parse_overrides", "parse_value", "scene_from_dict", "scene_from_toml", "toml_key", "toml_value", "turned"]
