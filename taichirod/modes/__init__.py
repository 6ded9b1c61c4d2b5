"""Linear stability of a rod state without time stepping (`taichirod modes`).

`modes(scene_or_simulation)` linearises the scene's own dynamics (the
package's evaluation kernels, so exactly the simulated model) about a state
and returns the eigenvalues of largest real part with their eigenvectors.

State and right-hand side
-------------------------
Inertial model (paper eqs. 5–7, 13, as a first-order system, numerics §2):
y = (x, v, ω, m): node positions and velocities, twist density at the
vertices, spin rate on the edges; f(y) = (ẋ, v̇, ω̇, ṁ) is what
`integrators.stage.evaluate_stage` leaves in the slots V_KX, V_KV, S_KW,
S_KM (the RK4 stage: velocity projection, eq. 19; forces; tension, eqs.
17–18; twist rates with the geometric term κB·Ṫ, eq. 12). Overdamped model:
y = (x, ω); f = (ẋ, ω̇) from `evaluate_overdamped` (V_KX and S_KW of the lean
evaluation) plus the geometric twist rate κB·Ṫ of ẋ, which that evaluation
leaves to the implicit integrator's exact update and which is added here
with `elastic.geometric_twist_rate`'s formula.

Constraint manifold and tangent space
-------------------------------------
The dynamics keeps y on a manifold M: |e_j|² = h² (edge lengths), e_j·Δv_j = 0
(their rate), held nodes fixed (x and v), ω at an open rod's end vertices
fixed (a free end's ω = ω0 + M/C is boundary data, not a degree of freedom),
a turned clamp's edge spin fixed, and for a closed rod the linking number
Lk = Tw + Wr, conserved by the flow. The tangent space T = ker C of the
constraint Jacobian C (dense; built here row by row: d(|e_j|²)/dx,
d(e_j·Δv_j)/d(x, v), unit rows for the held entries, and
dLk = (1/2π)[Σ h δω_i − Σ κb_i·(δe_{i−1}/(2l_{i−1}) + δe_i/(2l_i))], whose
x-part is −dWr: the discrete geometric twist rate makes d(Tw + Wr)/dt = 0
exactly, elastic.py) has an orthonormal basis Q (SVD null space).

Lk conservation: a uniform shift of ω changes Lk, so it is not in T; the
family of rings with other Lk (a zero eigenvalue of the unconstrained
Jacobian) is thereby excluded rather than reported as a neutral mode. The
material frame's angle is not a state variable of this model (only its
derivatives ω and m are), so its uniform spin is not a mode at all; a
uniform spin rate m is a neutral mode only without spin damping (η2 = 0).

Jacobian
--------
J Q by central differences, (f(y* + εq_k) − f(y* − εq_k))/(2ε), along each
tangent basis vector q_k (unit norm), ε = eps·L (L the rod length): complex
steps are not possible through Taichi's f64 kernels. The perturbed states
are not projected back onto M: the directional derivative along a tangent
vector is the same along the straight line as along any curve in M with
that tangent (f is smooth off M, the kernels use the actual edge lengths),
and central differences cancel the O(ε²) departure from M, so a projection
would only add cost and round-off. All 2·dim T states are evaluated in
batches of rods (an `Ensemble`), one kernel launch per batch. At an
equilibrium J maps T into T (M is invariant and f(y*) = 0), and Qᵀ J Q is
the exact restriction; at a non-equilibrium state (a Simulation mid-run,
`at=T`) it is the frozen-coefficient linearisation projected orthogonally
onto T (`ModeResult.residual` says how far the state is from rest).

Neutral modes
-------------
The symmetry generators are built analytically: rigid translations and
rotations about the centroid of the positions (those that keep the held
nodes fixed and move some node: a straight rod's rotation about its own axis
moves nothing and is not a mode), plus, without translational drag
(η1 = 0), the same rigid motions as velocities, and without spin damping
(η2 = 0) a uniform spin rate. In the orthonormal basis [S, W] of T (S the
generators, W the rest) J is block upper triangular (J S = 0), so the
non-neutral spectrum is that of Wᵀ J W, with no tolerance needed to tell a
near-threshold mode from a symmetry. The generators are reported as neutral
modes (eigenvalues of Sᵀ J S, zero to finite-difference accuracy); the
"leading" mode is the non-neutral mode of largest real part.
"""

from .linearise import _Rhs  # noqa: F401 (the tests build one)
from .linearise import (BATCH, EPS, base_scene, constraint_jacobian, geometric_rate, single_thread_blas,
                        symmetry_generators, with_values)
from .output import (CSV_COLUMNS, VARY_COLUMNS, mode_snapshot, parse_threshold, parse_vary, report, vary_report,
                     write_modes, write_vary)
from .relax import Relaxed, relax, rest_residual
from .spectrum import Mode, ModeResult, Threshold, modes, threshold, vary

__all__ = ["BATCH", "EPS", "CSV_COLUMNS", "VARY_COLUMNS", "Mode", "ModeResult", "Relaxed", "Threshold",
           "base_scene", "constraint_jacobian", "geometric_rate", "mode_snapshot", "modes", "parse_threshold",
           "parse_vary", "relax", "report", "rest_residual", "single_thread_blas", "symmetry_generators",
           "threshold", "vary", "vary_report", "with_values", "write_modes", "write_vary"]
