"""The README's own instructions work as written: every Python block runs
verbatim from the repository root, and the installed package is imported
even from a folder holding a directory named `taichirod` (a clone run from
its parent folder)."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BLOCKS = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(encoding="utf-8"), flags=re.S)


def test_readme_has_python_blocks():
    assert BLOCKS


@pytest.mark.parametrize("k", range(len(BLOCKS)))
def test_readme_python_block_runs_verbatim(k, tmp_path):
    proc = subprocess.run([sys.executable, "-c", BLOCKS[k]], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    if "linking_number" in BLOCKS[k]:
        assert "\n1.0\n" in proc.stdout or "\n-1.0\n" in proc.stdout, proc.stdout


def test_a_folder_named_taichirod_does_not_shadow_the_package(tmp_path):
    (tmp_path / "taichirod").mkdir()              # like the clone's own folder, seen from its parent
    (tmp_path / "taichirod" / "README.md").write_text("not a package\n")
    code = "import taichirod; print(taichirod.load_scene.__name__, taichirod.__file__)"
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.startswith("load_scene ")
    assert str(tmp_path) not in proc.stdout
