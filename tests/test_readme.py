"""The README's own instructions work as written: every Python block runs
verbatim as a script file (`python block.py`, as a user saves and runs it:
the `if __name__ == "__main__":` guard that Dask's worker processes need is
then required, where `python -c` hid its absence), from a scratch copy of the
repository root (the scene paths are relative to it; whatever a block writes
under outputs/ lands in the scratch copy, not in the working tree), and the
installed package is imported even from a folder holding a directory named
`taichirod` (a clone run from its parent folder)."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8").replace("\r\n", "\n")
# fenced Python blocks (```python, ```py or ```python3, the fence possibly indented, e.g. in a list)
BLOCKS = [re.sub(rf"^{m.group(1)}", "", m.group(2), flags=re.M)       # less the fence's indentation
          for m in re.finditer(r"^([ \t]*)```(?:python3?|py)[ \t]*\n(.*?)^\1```[ \t]*$", README, flags=re.S | re.M)]
# what a scratch copy of the repository root holds: copies of the small input folders (a block may
# write next to its inputs), links to the rest; outputs/ empty
COPIED = ("scenes",)
LEFT_OUT = {"outputs", ".git", ".hypothesis", ".pytest_cache", ".benchmarks"}


def scratch_root(tmp_path: Path) -> Path:
    root = tmp_path / "repo"
    root.mkdir(parents=True)
    for entry in ROOT.iterdir():
        if entry.name in LEFT_OUT:
            continue
        if entry.name in COPIED and entry.is_dir():
            shutil.copytree(entry, root / entry.name)
        else:
            (root / entry.name).symlink_to(entry, target_is_directory=entry.is_dir())
    (root / "outputs").mkdir()
    return root


def run_script(code: str, tmp_path: Path) -> subprocess.CompletedProcess:
    root = scratch_root(tmp_path)
    script = tmp_path / "readme_block.py"
    script.write_text(code, encoding="utf-8")
    return subprocess.run([sys.executable, str(script)], cwd=root, capture_output=True, text=True, timeout=600)


def test_readme_has_python_blocks():
    assert BLOCKS


@pytest.mark.parametrize("k", range(len(BLOCKS)))
def test_readme_python_block_runs_as_a_script(k, tmp_path):
    proc = run_script(BLOCKS[k], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    if "linking_number" in BLOCKS[k]:
        assert "\n1.0\n" in proc.stdout or "\n-1.0\n" in proc.stdout, proc.stdout


def test_a_script_without_the_main_guard_fails_and_says_why(tmp_path):
    # the reason the blocks run as script files: Dask's LocalCluster starts its workers by
    # re-importing the main module, which a script calling tr.sweep without the guard cannot
    # survive; `python -c` has no main module to re-import and hid it
    body = ('import taichirod as tr\n'
            'rows = tr.sweep("scenes/zajac_unstable.toml", {"twist.total": "1.6,1.7"}, out="outputs/guard",\n'
            '                sets={"rod.nodes": 16, "run.t_end": 0.2, "run.output_interval": 0.1},\n'
            '                workers=1, progress=False)\n')
    bad = run_script(body, tmp_path)
    assert bad.returncode != 0
    assert 'if __name__ == "__main__":' in bad.stderr.splitlines()[-1], bad.stderr[-2000:]
    assert not (ROOT / "outputs" / "guard").exists()


def test_a_folder_named_taichirod_does_not_shadow_the_package(tmp_path):
    (tmp_path / "taichirod").mkdir()              # like the clone's own folder, seen from its parent
    (tmp_path / "taichirod" / "README.md").write_text("not a package\n")
    code = "import taichirod; print(taichirod.load_scene.__name__, taichirod.__file__)"
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.startswith("load_scene ")
    assert str(tmp_path) not in proc.stdout
