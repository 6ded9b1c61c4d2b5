"""TOML text: the one writer of TOML values (a scene's scene.toml, a sweep's sweep.toml) and the
reader of command-line override values."""

from __future__ import annotations

import json
import math
import re
import tomllib


def toml_key(k: str) -> str:
    """A bare key when it may be one, else a quoted key."""
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def toml_value(v) -> str:
    """A Python value as TOML: booleans, integers, floats exactly (repr; nan, inf, -inf as TOML
    writes them), strings (JSON escapes are TOML's), lists and tuples as arrays, dicts as inline tables."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(v)


def parse_value(text: str):
    """Parse a command-line override value as a TOML value; bare words are strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
