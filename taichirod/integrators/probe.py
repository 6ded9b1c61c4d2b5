"""Kernels for the benchmarks (benchmarks/bench_pyelastica.py): the cost of
one right-hand-side evaluation without the launch. Not used by a run."""

import taichi as ti

from .arrays import INT2, SCA2, SCA3, VEC2, VEC3
from .stage import evaluate_stage, load_stage
from .stage_lean import evaluate_stage_lean


@ti.kernel
def evaluate_repeat(x: VEC2, v: VEC2, omega: SCA2, spin: SCA2, wv: VEC3, ws: SCA3, par: SCA2, cells: INT2,
                    k: ti.i32, closed: ti.template(), feats: ti.template(), lean: ti.template()):
    """k evaluations of the right-hand side at the current state in one launch
    (benchmarks: the cost of one force evaluation without the launch; `lean`:
    the implicit integrator's)."""
    ti.loop_config(serialize=True)
    for _ in range(k):
        n = x.shape[1]
        if ti.static(lean):
            load_stage(x, v, omega, spin, wv, ws, 0, x.shape[0], n, 0.0, 1, True)
            evaluate_stage_lean(wv, ws, par, cells, 0, x.shape[0], n, closed, feats, True)
        else:
            load_stage(x, v, omega, spin, wv, ws, 0, x.shape[0], n, 0.0, 1)
            evaluate_stage(wv, ws, par, cells, 0, x.shape[0], n, 0.0, closed, feats)
