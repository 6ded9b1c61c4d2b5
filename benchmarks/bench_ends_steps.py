"""Step limits of the implicit integrator next to held ends and on twisted
overdamped rods (the README's "Limits we measured" under Held ends): fixed
steps, stable or not, and the adaptive step some cases settle at.

Each case runs a rod (L = 1, the default 1e-3 perturbation unless said) to
t = 0.5 at a fixed run.dt and reports whether it stayed on its constraints
(max edge error < 1e-9) or blew up. The twisted cases start straight with
uniform twist ω = M held by end moments M on free ends (overdamped).

    python benchmarks/bench_ends_steps.py        # about a minute

It then probes the clamped–pinned rod at rest (N = 17, brought to rest at
dt = 1e-5): the node where a fixed step of 1.3e-4 grows a deviation, and the
response of the nodes around it to a normal displacement of the first free
node (node 2) and of an interior node (8): the elastic force per node mass
and the constrained (overdamped) velocity, Jacobian columns in units of
A/h⁴ by central differences, from node − 2.
"""

import math

import numpy as np

import taichirod as tr
from taichirod import layout as L


def _scene(nodes, dt, ends, model="overdamped", drag=None, material=None, twist=None, perturbation=1e-3,
           t_end=0.5):
    d = {"rod": {"topology": "open", "nodes": nodes, "length": 1.0, "perturbation": perturbation},
         "model": {"dynamics": model}, "ends": ends,
         "run": {"t_end": t_end, "output_interval": t_end, "dt": dt}}
    for key, sec in (("drag", drag), ("material", material), ("twist", twist)):
        if sec:
            d[key] = sec
    return tr.scene_from_dict(d)


def probe(sc, straight_sine=False):
    """(stable, max edge error, steps) after t_end."""
    sim = tr.Simulation(sc)
    if straight_sine:                      # a straight rod with a 1e-4 sine deflection
        x = sim.snapshot()["x"].copy()
        s = sc.s0 + sc.h * np.arange(sc.rod.nodes)
        x[:, 1:] = 0.0
        x[:, 1] = 1e-4 * np.sin(math.pi * s)
        sim.set_state(x=x, project=True)
    sim.advance_to(sc.run.t_end)
    d = sim.diagnostics()
    err = d["edge_error"]
    return bool(np.isfinite(err) and err < 1e-9), err, sim.nsteps


def main():
    cases = []
    cp = {"start": "clamped", "end": "pinned"}
    for n, dts in ((17, (1e-4, 3e-4)), (33, (1e-5, 3e-5)), (65, (1e-5,))):
        cases += [(f"clamped–pinned, N = {n}", _scene(n, dt, cp), False) for dt in dts]
    cases += [(f"clamped–pinned, N = 33, Γ = 10", _scene(33, dt, cp, material={"gamma": 10.0}), False)
              for dt in (1e-4, 3e-4)]
    cases += [(f"clamped–pinned, N = 33, ζ_r = {z:g}", _scene(33, 3e-5, cp, drag={"rotational": z}), False)
              for z in (0.01, 100.0)]
    cases += [("clamped–free, N = 33", _scene(33, dt, {"start": "clamped"}), False) for dt in (3e-3, 1e-2)]
    cases += [("clamped–pinned, N = 33, inertial", _scene(33, 1e-3, cp, model="inertial"), False)]
    for m, dts in ((5.0, (1e-4, 5e-4)), (9.0, (1e-4,))):
        cases += [(f"free–free, end moments M = {m:g}, ω = M, N = 33",
                   _scene(33, dt, {"start_moment": m, "end_moment": m}, twist={"total": m / (2 * math.pi)},
                          perturbation=0.0), True) for dt in dts]
    print("| case | dt | result | max edge error | steps |")
    print("|---|---:|---|---:|---:|")
    for name, sc, sine in cases:
        ok, err, steps = probe(sc, sine)
        print(f"| {name} | {sc.run.dt:g} | {'stable' if ok else 'blew up'} | {err:.1e} | {steps} |", flush=True)
    print()
    print("| adaptive (run.dt = \"auto\"), N = 33, t = 2 | steps | last dt |")
    print("|---|---:|---:|")
    for name, ends in (("pinned–pinned", {"start": "pinned", "end": "pinned"}), ("clamped–pinned", cp)):
        sim = tr.Simulation(_scene(33, "auto", ends, t_end=2.0))
        sim.advance_to(2.0)
        print(f"| {name} | {sim.nsteps} | {sim.dt:.2g} |", flush=True)
    rest_probe()


def rest_probe(n=17, dt=1.3e-4):
    sc = _scene(n, 1e-5, {"start": "clamped", "end": "pinned"}, t_end=5.0)
    sim = tr.Simulation(sc)
    sim.advance_to(0.3)
    x0 = sim.snapshot()["x"].copy()
    h, a = sc.h, 1.0 / sc.material.gamma
    # growth from rest at a fixed step above the limit
    run = tr.Simulation(sc)
    run.load_state_dict(sim.state_dict())
    p = run._par_numpy().copy()
    p[:, L.P_DT] = dt
    run._set_par(p)
    run.step(50)
    dev = np.linalg.norm(run.snapshot()["x"] - x0, axis=1)
    print(f"\nat rest, N = {n}, fixed dt = {dt:g}: after 50 steps the deviation {dev.max():.1e} peaks at node "
          f"{int(dev.argmax())} (profile / max: {np.array2string(dev / dev.max(), precision=2)})")

    def column(fn, node, eps):
        xp, xm = x0.copy(), x0.copy()
        xp[node, 2] += eps
        xm[node, 2] -= eps
        return (fn(xp) - fn(xm))[:, 2] / (2 * eps) * h ** 4 / a

    def force(x):
        sim.set_state(x=x)
        return sim.forces() / h            # per node mass (μ = h): a velocity per unit drag

    def velocity(x):
        sim.set_state(x=x)
        sim._evaluate()
        return sim.wv.to_numpy()[0, :, L.V_KX].copy()

    print("| displaced node | elastic force / μ, d/dz_node, nodes node−2 … node+3 (A/h⁴) | constrained velocity, same |")
    print("|---:|---|---|")
    for node in (2, 8):
        f, v = column(force, node, 1e-7), column(velocity, node, 1e-8)
        lo, hi = max(0, node - 2), node + 4
        print(f"| {node} | {np.array2string(f[lo:hi], precision=3)} | {np.array2string(v[lo:hi], precision=3)} |")


if __name__ == "__main__":
    main()
