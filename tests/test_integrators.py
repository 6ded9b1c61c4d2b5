"""The integrator interface of `Simulation`: RK4 and the implicit integrator
advance to the same time, report their steps, time and step size, land on a
target time, and a failed implicit step raises `BlowUpError` with its cause."""

import math

import numpy as np
import pytest

import taichirod as tr
from taichirod import layout
from taichirod.errors import BlowUpError
from taichirod.integrators.step_size import MIN_STEP_FRACTION, min_step, resolve_dt


def ring(integrator, **run):
    return tr.scene_from_dict({"rod": {"nodes": 32, "perturbation": 1e-2}, "twist": {"total": 2.0},
                               "run": {"t_end": 1.0, "output_interval": 0.05, "integrator": integrator, **run}})


@pytest.mark.parametrize("integrator", ["rk4", "implicit"])
def test_advance_to_reaches_the_target(integrator):
    sim = tr.Simulation(ring(integrator))
    assert sim.t == 0.0 and sim.nsteps == 0
    sim.advance_to(0.2)
    assert math.isclose(sim.t, 0.2, rel_tol=1e-12)
    assert sim.nsteps > 0 and sim.dt > 0.0
    if integrator == "rk4":
        assert sim.dt == resolve_dt(sim.scene)
        assert sim.nsteps == round(0.2 / sim.dt)
        assert sim.rejected == 0
    else:
        assert sim.t == 0.2                          # the last step is shortened to land on it
        assert sim.dt <= sim.scene.run.output_interval
    assert not sim.failed and sim.failure() == ""
    snap = sim.snapshot()
    assert snap["t"] == sim.t and snap["steps"] == sim.nsteps
    assert np.all(np.isfinite(snap["x"]))


def test_both_integrators_agree():
    # the same motion to a few parts in 10⁴ (the implicit step is error-controlled, rtol 1e-3 by default)
    rk4 = tr.Simulation(ring("rk4"))
    imp = tr.Simulation(ring("implicit"))
    for sim in (rk4, imp):
        sim.advance_to(0.3)
    assert math.isclose(rk4.t, imp.t, rel_tol=1e-12)
    a, b = rk4.snapshot()["x"], imp.snapshot()["x"]
    length = rk4.scene.h * rk4.n
    assert np.max(np.linalg.norm(a - b, axis=1)) < 1e-3 * length


def test_implicit_steps_land_on_each_target():
    sim = tr.Simulation(ring("implicit"))
    for target in (0.013, 0.05, 0.0517, 0.2):
        sim.advance_to(target)
        assert sim.t == target


def test_a_failed_implicit_step_raises_with_its_cause():
    sim = tr.Simulation(ring("implicit"))
    assert sim._par_numpy()[0, layout.P_DT_MIN] == min_step(sim.scene) == MIN_STEP_FRACTION * 0.05
    par = sim._par_numpy().copy()
    par[:, layout.P_RTOL] = 1e-30         # every attempt is rejected…
    par[:, layout.P_ATOL] = 0.0
    par[:, layout.P_DT_MIN] = 1.0         # …and the step is below its floor after the first
    sim._set_par(par)
    with pytest.raises(BlowUpError, match="fell below its floor"):
        sim.advance_to(0.1)
    assert sim.failed
    assert "rejected attempts" in sim.failure()
