"""Batched ensembles: many rods in the same kernel launches.

The physics check here is the Zajac/Michell threshold √3/Γ (paper section
6) located by parameter sweeps: the linear growth rate of a mode-2
out-of-plane perturbation changes sign at a discrete threshold Tw_c(h) that
converges to √3 as O(h²).
"""

import math

import numpy as np
import pytest

import taichirod as tr
from taichirod.errors import UserError


def out_of_plane(x):
    c = x - x.mean(axis=0)
    return np.linalg.svd(c, compute_uv=False)[-1] / math.sqrt(len(x))


@pytest.mark.parametrize("integrator", ["rk4", "implicit"])
def test_ensemble_rods_equal_separate_simulations_bitwise(integrator):
    # RK4: the batch shares the smallest step; implicit: every rod adapts its own
    # step, in the same launch, exactly as it would alone
    base = tr.scene_from_dict({"rod": {"nodes": 24, "perturbation": 1e-2}, "twist": {"total": 1.5},
                               "run": {"integrator": integrator}})
    ens = tr.Ensemble.sweep(base, "twist.total", [1.0, 1.5, 2.0, 2.5])
    advance = (lambda s: s.step(300)) if integrator == "rk4" else (lambda s: s.advance_to(3.0))
    advance(ens)
    for b, sc in enumerate(ens.scenes):
        sim = tr.Simulation(sc)
        if integrator == "rk4":
            assert sim.dt == ens.dt
        advance(sim)
        assert np.array_equal(sim.snapshot()["x"], ens.snapshot(b)["x"])
        assert np.array_equal(sim.snapshot()["omega"], ens.snapshot(b)["omega"])
        assert ens.diagnostics(rod=b)["Tw"] == sim.diagnostics()["Tw"]
    assert len({d["Tw"] for d in ens.all_diagnostics()}) == 4


def _threshold(n, tws, integrator, t_end=30.0, t_fit=10.0):
    """Tw where the growth rate of log(out-of-plane amplitude) crosses zero."""
    base = tr.scene_from_dict({"rod": {"nodes": n, "perturbation": 1e-6, "perturbation_shape": "mode",
                                       "perturbation_mode": 2},
                               "twist": {"total": 1.5},
                               "run": {"t_end": t_end, "output_interval": 1.0, "integrator": integrator}})
    ens = tr.Ensemble.sweep(base, "twist.total", tws)
    ts, amps = [], []
    for k in range(int(t_end) + 1):
        ens.advance_to(float(k))
        ts.append(ens.t)
        amps.append([out_of_plane(ens.snapshot(b)["x"]) for b in range(ens.B)])
    ts, amps = np.array(ts), np.array(amps)
    sel = ts >= t_fit
    rates = np.array([np.polyfit(ts[sel], np.log(amps[sel, j]), 1)[0] for j in range(len(tws))])
    assert np.all(np.diff(rates) > 0), rates          # the rate rises with twist
    j = int(np.where(np.diff(np.sign(rates)) > 0)[0][0])
    return tws[j] - rates[j] * (tws[j + 1] - tws[j]) / (rates[j + 1] - rates[j])


@pytest.mark.parametrize("integrator", ["rk4", "implicit"])
def test_zajac_threshold_converges_to_sqrt3_at_second_order(integrator):
    # Γ = 1: Tw_c(N=48) and Tw_c(N=96) from sweeps; their distances to √3 shrink
    # 4× (order 2 ± 0.4) and the Richardson value (4·Tw_c(96) − Tw_c(48))/3
    # equals √3 to 2e-3 (measured, RK4: 1.75594, 1.73806 → 1.73210; implicit,
    # adaptive steps: see the README; √3 = 1.73205).
    t48 = _threshold(48, [1.72, 1.74, 1.76, 1.78], integrator)
    t96 = _threshold(96, [1.72, 1.74, 1.76, 1.78], integrator)
    print(f"{integrator}: Tw_c(48) = {t48:.5f}, Tw_c(96) = {t96:.5f}, Richardson {(4 * t96 - t48) / 3:.5f}")
    s3 = math.sqrt(3.0)
    assert t48 > t96 > s3
    order = math.log2((t48 - s3) / (t96 - s3))
    assert 1.6 < order < 2.4, (t48, t96, order)
    assert abs((4 * t96 - t48) / 3 - s3) < 2e-3, (t48, t96)


def test_ensemble_refuses_rods_of_different_shape():
    a = tr.scene_from_dict({"rod": {"nodes": 24}})
    b = tr.scene_from_dict({"rod": {"nodes": 32}})
    with pytest.raises(UserError, match="rod.nodes"):
        tr.Ensemble([a, b])


@pytest.mark.parametrize("raw", [
    {"rod": {"nodes": 48, "length": 3.14159, "perturbation": 0.05}, "twist": {"total": 5.0},
     "contact": {"enabled": True}},
    {"rod": {"topology": "open", "shape": "arc", "nodes": 17, "perturbation": 0.01}, "material": {"omega0": 4.0},
     "growth": {"rate": 0.5}},
], ids=["closed-contact", "open-growth"])
@pytest.mark.parametrize("integrator", ["rk4", "implicit"])
def test_parallel_kernels_match_serial(raw, integrator, monkeypatch):
    # The GPU / very-large-rod path (one launch per RK4 stage, parallel loops
    # over (rod, node)) computes exactly what the serial CPU path computes.
    import taichirod.simulation as S

    scene = tr.scene_from_dict({**raw, "run": {"integrator": integrator}})
    serial = tr.Simulation(scene)
    serial.step(400)
    monkeypatch.setattr(S, "PARALLEL_NODES_CPU", 1)
    parallel = tr.Simulation(scene)
    parallel.step(400)
    assert parallel.n == serial.n
    a, b = serial.snapshot(), parallel.snapshot()
    # the same arithmetic, compiled in other loop nests: equal to round-off (the parallel loops may
    # contract multiply-adds differently); the tension, which stiff contact amplifies, to 1e-10
    for key, tol in (("x", 1e-12), ("v", 1e-12), ("omega", 1e-12), ("spin", 1e-12), ("tension", 1e-10)):
        assert np.max(np.abs(a[key] - b[key])) <= tol * (1.0 + np.max(np.abs(a[key]))), key


def test_kernels_compile_once_not_per_simulation():
    # State lives in ndarrays, so a new Simulation (other N, other parameters)
    # reuses the compiled kernels: the step kernel has exactly one compiled
    # instance per (topology, contact) variant.
    from taichirod.integrators import rk4 as I

    kernel = I.advance_serial._primal
    tr.Simulation(tr.scene_from_dict({"rod": {"nodes": 16}})).step(2)
    before = len(kernel.compiled_kernels)
    for n, tw in ((40, 2.0), (23, 0.5)):
        tr.Simulation(tr.scene_from_dict({"rod": {"nodes": n}, "twist": {"total": tw},
                                          "material": {"gamma": 0.8}})).step(2)
    assert len(kernel.compiled_kernels) == before
