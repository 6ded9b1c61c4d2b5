"""Scene files: TOML → validated, frozen `Scene`.

Every key is declared once in `SCHEMA` with its type, default, allowed range
and a one-line description; validation errors name the dotted key, what was
expected and the value given, and suggest the nearest valid key for a
misspelling. `Scene.to_toml()` writes the fully resolved scene back out.

The rooms: `schema` (the keys), `model` (`Scene`, `Section` and the values derived from them),
`validate` (a raw dict → `Scene`, the rules between keys), `load` (files, TOML text, overrides)
and `toml` (the TOML writer and the override-value reader).
"""

from .load import apply_overrides, load_scene, parse_overrides, scene_from_toml, t_end_overrides
from .model import Scene, Section, drive, turned
from .schema import AUTO, IMPLICIT_MIN_CLOSED_NODES, SCHEMA, Key
from .toml import parse_value, toml_key, toml_value
from .validate import scene_from_dict

# The step-size policy (stability limits, the fixed step) lives in `taichirod.integrators.step_size`.

__all__ = ["AUTO", "IMPLICIT_MIN_CLOSED_NODES", "SCHEMA", "Key", "Scene", "Section", "apply_overrides", "drive", "t_end_overrides",
           "load_scene", "parse_overrides", "parse_value", "scene_from_dict", "scene_from_toml", "toml_key", "toml_value", "turned"]
