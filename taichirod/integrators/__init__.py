"""Time integrators: `rk4` (the paper's, the reference) and `imex` (stiff parts implicit);
both call the same right-hand side terms in `stage`."""
