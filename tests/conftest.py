"""Taichi is initialised once for the whole session (f64, offline cache on);
every test shares it."""

import pytest

from taichirod.runtime import init_taichi


# The default suite runs in a few minutes on 2 cores; these validations (each ≥ 9 s there, most
# of them a second check of a law another default test already holds) join the slow set
# (`pytest -m slow`), listed by node id so that one case of a parametrised test can go alone.
# docs/testing.md lists what each holds.
SLOW_BY_ID = {
    "tests/test_curvature.py::test_free_rod_relaxes_to_its_helix[rk4]",
    "tests/test_sweep.py::test_driver_killed_then_rerun_skips_finished_cases",
    "tests/test_sweep.py::test_embedded_cluster_batches_equal_plain_runs_and_rerun_recomputes_nothing",
    "tests/test_sweep.py::test_real_cluster_sweep_equals_plain_runs_bitwise",
    "tests/test_sweep.py::test_a_blown_up_case_is_recorded_and_the_others_finish",
    "tests/test_overdamped.py::test_overdamped_laws_with_contact",
    "tests/test_overdamped.py::test_overdamped_zajac_threshold_is_sqrt3",
    "tests/test_overdamped.py::test_dna_minicircle_scene_supercoils_and_keeps_its_link",
    "tests/test_overdamped.py::test_units_in_um_and_nm_give_the_same_run_bit_for_bit",
    "tests/test_overdamped.py::test_physical_thermal_kT_is_a_temperature",
    "tests/test_overdamped.py::test_inertial_ring_loses_spin_at_zeta_par_and_axial_speed_at_zeta_perp[implicit]",
    "tests/test_cli.py::test_check_refuses_bad_scenes",
    "tests/test_cli.py::test_check_never_crashes",
    "tests/test_cli.py::test_existing_output_is_not_overwritten_without_force",
    "tests/test_modes.py::test_relax_returns_a_perturbed_stable_ring_to_the_twisted_circle",
    "tests/test_ensemble.py::test_zajac_threshold_converges_to_sqrt3_at_second_order[rk4]",
    "tests/test_ensemble.py::test_parallel_kernels_match_serial[rk4-open-growth]",
    "tests/test_ensemble.py::test_parallel_kernels_match_serial[rk4-closed-contact]",
    "tests/test_output.py::test_arch_gpu_without_gpu_falls_back_with_one_line_warning",
    "tests/test_ends_rk4.py::test_rk4_ends_parallel_path_and_ensemble_equal_the_serial_path",
    "tests/test_thermal.py::test_noisy_ring_keeps_lk_and_edges[overdamped]",
    "tests/test_thermal.py::test_midpoint_scheme_removes_the_euler_step_bias",
    "tests/test_contact.py::test_hash_finds_the_brute_force_pairs_and_forces[walk_1e4_open_far]",
}


def pytest_collection_modifyitems(config, items):
    ids = {item.nodeid for item in items}
    files = {nid.split("::")[0] for nid in ids}
    for item in items:
        if item.nodeid in SLOW_BY_ID:
            item.add_marker(pytest.mark.slow)
    whole_files = all("::" not in a for a in config.args)
    stale = sorted(nid for nid in SLOW_BY_ID if whole_files and nid.split("::")[0] in files and nid not in ids)
    if stale and not config.getoption("keyword"):
        raise pytest.UsageError(f"tests/conftest.py SLOW_BY_ID names tests that do not exist: {stale}")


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
