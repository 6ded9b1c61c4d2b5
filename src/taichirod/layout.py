"""Memory layout of a batch of rods.

All arrays are Taichi ndarrays laid out (rod, node[, slot]) so a batch of rods
runs in the same kernel launches and kernels compile once per process, not
once per `Simulation`:

- ``x``, ``v``: vec3 (B, N), node positions / velocities (nodes).
- ``omega``: f64 (B, N), twist density ω at vertices (= nodes).
- ``spin``: f64 (B, N), spin rate m on edges (edge j joins node j → j+1;
  open rods use the first N−1 entries).
- ``wv``: vec3 (B, N, NV) work slots below (edges or nodes as named).
- ``ws``: f64 (B, N, NS) scalar work slots below.
- ``par``: f64 (B, NP) per-rod parameters below.
"""

# vec3 work slots
V_XS = 0     # stage position (nodes)
V_VS = 1     # stage velocity, projected (nodes)
V_AX = 2     # RK4 accumulator for x (nodes)
V_AV = 3     # RK4 accumulator for v (nodes)
V_KX = 4     # stage derivative of x (nodes)
V_KV = 5     # stage derivative of v (nodes)
V_T = 6      # unit tangent t_j (edges)
V_G0 = 7     # ∂E/∂e_{i-1} at vertex i
V_G1 = 8     # ∂E/∂e_i at vertex i
V_DE = 9     # total ∂E/∂e_j (edges)
V_Q = 10     # non-tension node force q_i (nodes)
V_KB = 11    # curvature binormal κb_i (vertices)
V_FC = 12    # contact force (nodes)
NV = 13

# scalar work slots
S_WS = 0     # stage ω (vertices)
S_MS = 1     # stage m (edges)
S_AW = 2     # RK4 accumulators
S_AM = 3
S_KW = 4     # stage derivatives
S_KM = 5
S_L = 6      # edge length l_j
S_TEN = 7    # tension T_j (edges)
S_GEO = 8    # geometric twist rate κB·Ṫ (vertices)
S_RHS = 9    # right-hand side of the tridiagonal solves
S_SOL = 10   # solution of the tridiagonal solves
S_CP = 11    # Thomas scratch
S_Y = 12
S_Z = 13
S_DEN = 14   # contact energy per node (diagnostics)
NS = 15

# per-rod parameters
P_H = 0       # edge length h(t) at the start of the current step
P_R = 1       # growth rate r (0: inextensible)
P_GINV = 2    # Γ⁻¹, bending stiffness
P_OMEGA0 = 3  # intrinsic twist ω0
P_ETA1 = 4    # drag η1
P_ETA2 = 5    # twist damping η2
P_CRAD = 6    # contact radius a (0: no contact)
P_CSTR = 7    # contact strength
P_CEXCL = 8   # contact exclusion, in nodes along the rod
P_CCUT = 9    # contact cutoff distance r_c (= hash cell size)
NP = 10
