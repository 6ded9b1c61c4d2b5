"""Time integrators: `rk4` (the paper's, the reference) and `imex` (stiff parts implicit).

- `stage`: the right-hand side at one stage (RK4's), the projections, the clamp's spin;
- `stage_lean`: the same right-hand side arranged for speed (the implicit integrator's);
- `imex_terms`: the implicit operators and solves of an IMEX stage;
- `imex_control`: the IMEX step control (step choice, error estimate, accept/reject);
- `step_size`: the step-size policy of a scene (fixed steps, stability limits, floors);
- `arrays`: the kernels' argument types; `probe`: kernels for the benchmarks.
"""
