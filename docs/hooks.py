"""MkDocs hooks: add the reference pages generated from the code.

`reference/scene.md` (from `taichirod.scene.SCHEMA`) and `reference/cli.md`
(from `taichirod.cli.build_parser()`) are made by `docs/gen_reference.py` at
every build and never written into docs/, so they cannot go stale. A
disagreement between the code and the generator's notes raises, and the
build fails.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

from mkdocs.structure.files import File

_HERE = Path(__file__).resolve().parent


def _generator():
    spec = importlib.util.spec_from_file_location("taichirod_docs_gen_reference", _HERE / "gen_reference.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def on_files(files, config):
    gen = _generator()
    for uri, make in (("reference/scene.md", gen.scene_reference), ("reference/cli.md", gen.cli_reference)):
        files.append(File.generated(config, uri, content=make()))
    return files
