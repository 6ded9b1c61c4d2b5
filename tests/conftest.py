"""Taichi is initialised once for the whole session (f64, offline cache on);
every test shares it."""

import pytest

from taichirod.runtime import init_taichi


@pytest.fixture(scope="session", autouse=True)
def taichi_cpu():
    return init_taichi("cpu")


# Property tests are deterministic (a fixed derivation of examples, no example
# database), like everything else in the suite.
try:
    from hypothesis import settings

    settings.register_profile("taichirod", derandomize=True, database=None)
    settings.load_profile("taichirod")
except ImportError:  # pragma: no cover
    pass


# The suite writes only under pytest's temporary folders: the repository's outputs/ folder (where
# `taichirod run` and the README snippets write by default) is the same after the session as before.
# Cheap: the names, kinds and modification times of outputs/ and of its direct entries (a new or
# removed entry changes the folder's listing; a file written into an entry's folder its mtime).
def _outputs_listing(root):
    from pathlib import Path

    out = Path(root) / "outputs"
    if not out.is_dir():
        return None
    return sorted((p.name, p.is_dir(), p.stat().st_mtime_ns) for p in out.iterdir())


@pytest.fixture(scope="session", autouse=True)
def repository_outputs_untouched():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    before = _outputs_listing(root)
    yield
    after = _outputs_listing(root)
    if after != before:
        old = {e[0] for e in before or []}
        new = {e[0] for e in after or []}
        changed = sorted((new ^ old) | {a[0] for a in after or [] if a not in (before or []) and a[0] in old})
        pytest.fail(f"the test suite modified {root / 'outputs'} (entries {changed}): tests must write under "
                    f"tmp_path", pytrace=False)
