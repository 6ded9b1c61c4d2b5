"""The `test` extra of pyproject.toml installs everything the suite imports:
a module the tests import, or skip without (`pytest.importorskip`), must come
with `pip install '.[test]'`, or those tests would always be skipped (or fail)
on a fresh install."""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# top-level module -> the distribution that provides it (where the names differ)
PROVIDER = {"distributed": "dask", "PIL": "pillow", "yaml": "pyyaml", "imageio_ffmpeg": "imageio-ffmpeg"}
# installed with a listed package (pillow: by matplotlib and imageio)
TRANSITIVE = {"pillow"}
LOCAL = {"taichirod", "conftest"} | {p.stem for p in (ROOT / "tests").glob("*.py")}


def _requirement_name(req: str) -> str:
    return re.split(r"[\[<>=!~; ]", req.strip(), maxsplit=1)[0].lower().replace("_", "-")


def _imported_modules(path: Path) -> set[str]:
    """Top-level modules a test file imports (statements and `pytest.importorskip("...")`)."""
    text = path.read_text(encoding="utf-8")
    mods = set()
    for node in ast.walk(ast.parse(text)):
        if (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) == "importorskip"
                and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            mods.add(node.args[0].value)
        elif isinstance(node, ast.Import):
            mods |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            mods.add(node.module)
    return {m.split(".")[0] for m in mods}


def test_every_module_the_tests_import_is_installed_by_the_test_extra():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    installed = {_requirement_name(r) for r in project["optional-dependencies"]["test"] + project["dependencies"]}
    needed = {}
    for path in sorted((ROOT / "tests").glob("*.py")):
        for top in _imported_modules(path):
            if top in sys.stdlib_module_names or top in LOCAL or top == "__future__":
                continue
            needed.setdefault(PROVIDER.get(top, top).lower().replace("_", "-"), path.name)
    missing = {dist: where for dist, where in needed.items() if dist not in installed | TRANSITIVE}
    assert not missing, f"add to the test extra of pyproject.toml: {missing}"


def test_scipy_is_in_the_test_extra():
    # tests/test_stats.py imports scipy.special (the exponential-integral reference)
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["optional-dependencies"]
    assert "scipy" in {_requirement_name(r) for r in extras["test"]}
