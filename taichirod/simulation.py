"""`Simulation`: one rod of a scene, stepped by the Taichi kernels.

Fixed data (topology, Γ, η, ω0, contact) sits in the per-rod parameter
array; time-varying data (x, v, ω, m) in its own ndarrays (see `layout`).
All arrays are ndarrays, so kernels compile once per process and any number
of simulations can live side by side.
"""

from __future__ import annotations

import math

import numpy as np
import taichi as ti

from . import diagnostics as D
from . import integrator as I
from . import layout as L
from .contact import cells_size, min_distance_rows
from .initial import initial_centreline, initial_twist
from .runtime import init_taichi
from .scene import AUTO, Scene, stable_dt_estimate

# Above this many nodes the parallel kernels win on a CPU (a parallel loop
# costs ~0.1 ms to launch there); on a GPU they are always used.
PARALLEL_NODES_CPU = 50_000


def resolve_dt(scene: Scene) -> float:
    """The step: scene.run.dt, or the stability estimate, shrunk so that the
    output interval is a whole number of steps."""
    dt = stable_dt_estimate(scene) if scene.run.dt == AUTO else float(scene.run.dt)
    per = max(1, math.ceil(scene.run.output_interval / dt - 1e-9))
    return scene.run.output_interval / per


def _midpoints(y: np.ndarray, closed: bool) -> np.ndarray:
    """Cubic midpoints (−y_{i−1} + 9y_i + 9y_{i+1} − y_{i+2})/16 of every edge;
    an open rod's end edges use the quadratic (3y_0 + 6y_1 − y_2)/8."""
    if closed:
        return (-np.roll(y, 1, 0) + 9 * y + 9 * np.roll(y, -1, 0) - np.roll(y, -2, 0)) / 16.0
    n = len(y)
    if n < 4:
        return 0.5 * (y[:-1] + y[1:])
    m = np.empty((n - 1,) + y.shape[1:])
    m[1:-1] = (-y[:-3] + 9 * y[1:-2] + 9 * y[2:-1] - y[3:]) / 16.0
    m[0] = (3 * y[0] + 6 * y[1] - y[2]) / 8.0
    m[-1] = (3 * y[-1] + 6 * y[-2] - y[-3]) / 8.0
    return m


class Simulation:
    """A rod evolving under the viscous Kirchhoff dynamics of a scene."""

    def __init__(self, scene: Scene, arch: str = "cpu"):
        self.arch = init_taichi(arch)
        self.scene = scene
        self.closed = scene.closed
        self.dt = resolve_dt(scene)
        self.t0 = 0.0
        self.nsteps = 0
        self.h_grid = scene.h      # edge length right after the last regrid
        self.regrids = 0
        self._alloc(scene.rod.nodes)
        p = np.zeros((1, L.NP))
        p[0, L.P_H] = scene.h
        p[0, L.P_R] = scene.growth.rate
        p[0, L.P_GINV] = 1.0 / scene.material.gamma
        p[0, L.P_OMEGA0] = scene.material.omega0
        p[0, L.P_ETA1] = scene.drag.eta1
        p[0, L.P_ETA2] = scene.drag.eta2
        a = scene.contact_radius
        p[0, L.P_CRAD] = a
        p[0, L.P_CSTR] = scene.contact.strength / (scene.material.gamma * a ** 3)
        p[0, L.P_CEXCL] = scene.contact_exclusion_nodes
        p[0, L.P_CCUT] = scene.contact.cutoff * 2.0 * a
        self.par.from_numpy(p)
        x = initial_centreline(scene)
        omega = initial_twist(scene)
        self.set_state(x=x, v=np.zeros_like(x), omega=omega, spin=np.zeros(len(x)), project=True)

    # -- memory -------------------------------------------------------------
    def _alloc(self, n: int):
        self.contact = bool(self.scene.contact.enabled)
        self.n = n
        self.x = ti.Vector.ndarray(3, ti.f64, shape=(1, n))
        self.v = ti.Vector.ndarray(3, ti.f64, shape=(1, n))
        self.omega = ti.ndarray(ti.f64, shape=(1, n))
        self.spin = ti.ndarray(ti.f64, shape=(1, n))
        self.wv = ti.Vector.ndarray(3, ti.f64, shape=(1, n, L.NV))
        self.ws = ti.ndarray(ti.f64, shape=(1, n, L.NS))
        self.wv.fill(0.0)
        self.ws.fill(0.0)
        self.cells = ti.ndarray(ti.i32, shape=(1, cells_size(n) if self.contact else 1))
        if not hasattr(self, "par"):
            self.par = ti.ndarray(ti.f64, shape=(1, L.NP))

    def set_state(self, x, v=None, omega=None, spin=None, project: bool = False):
        """Load NumPy state arrays; `project=True` puts x exactly onto
        |e_j| = h and v onto the velocity constraint (ω is left as given)."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape[0] != self.n:
            self._alloc(x.shape[0])
        self.x.from_numpy(x[None])
        self.v.from_numpy((np.zeros_like(x) if v is None else np.asarray(v, np.float64))[None])
        if omega is not None:
            self.omega.from_numpy(np.asarray(omega, np.float64)[None])
        if spin is not None:
            self.spin.from_numpy(np.asarray(spin, np.float64)[None])
        if project:
            om = self.omega.to_numpy()
            I.project(self.x, self.v, self.omega, self.wv, self.ws, self.par, 6, self.closed)
            self.omega.from_numpy(om)

    # -- time stepping ------------------------------------------------------
    @property
    def t(self) -> float:
        return self.t0 + self.nsteps * self.dt

    @property
    def h(self) -> float:
        return float(self.par.to_numpy()[0, L.P_H])

    def _sync_time(self):
        p = self.par.to_numpy()
        p[0, L.P_T] = self.t
        self.par.from_numpy(p)

    def step(self, n: int = 1):
        """Advance n RK4 steps of size dt (regridding after each doubling)."""
        n = int(n)
        r = self.scene.growth.rate
        while n > 0:
            k = n
            if r > 0 and self.scene.growth.regrid:
                # steps until h reaches 2·h_grid (regrid at the first step boundary past it)
                h = self.h
                need = max(1, math.ceil(math.log(2.0 * self.h_grid / h) / (r * self.dt) - 1e-9))
                k = min(n, need)
            self._step_raw(k)
            n -= k
            if r > 0 and self.scene.growth.regrid and self.h >= 2.0 * self.h_grid * (1 - 1e-12):
                self.regrid()

    def _step_raw(self, n: int):
        if self.arch == "gpu" or self.n >= PARALLEL_NODES_CPU:
            args = (self.x, self.v, self.omega, self.spin, self.wv, self.ws, self.par)
            for _ in range(n):
                for s in range(4):
                    I.stage_parallel(*args, self.cells, self.dt, s, self.closed, self.contact)
                I.finish_parallel(*args, self.dt, self.closed)
        else:
            I.advance_serial(self.x, self.v, self.omega, self.spin, self.wv, self.ws, self.par, self.cells,
                             self.dt, n, self.closed, self.contact)
        self.nsteps += n

    def steps_until(self, t: float) -> int:
        return max(0, int(round((t - self.t) / self.dt)))

    def advance_to(self, t: float, chunk: int = 2000):
        """Advance to time t (rounded to a whole number of steps)."""
        remaining = self.steps_until(t)
        while remaining > 0:
            k = min(chunk, remaining)
            self.step(k)
            remaining -= k

    # -- regridding (paper section 5, numerics §8) ---------------------------
    def regrid(self):
        """Insert a node in every edge and halve h.

        Positions and velocities: 4-point (cubic) midpoints (3-point at an open
        rod's end edges), then a projection back onto exact edge lengths.
        Twist: old vertices keep ω, new ones get the same cubic midpoints
        (whose sum telescopes, so Σ h ω is conserved exactly on a closed rod; an
        open rod's new values get one uniform shift that makes the trapezoid
        total exact). Spin: linear in the edge index, conserving Σ h m.
        """
        snap_x = self.x.to_numpy()[0]
        snap_v = self.v.to_numpy()[0]
        om = self.omega.to_numpy()[0]
        sp = self.spin.to_numpy()[0]
        closed = self.closed
        n = self.n
        xm = _midpoints(snap_x, closed)
        vm = _midpoints(snap_v, closed)
        om_m = _midpoints(om, closed)
        w_old = D.vertex_weights(n, closed)
        new_n = 2 * n if closed else 2 * n - 1
        ne = n if closed else n - 1
        if not closed:
            # trapezoid total exact: (h/2)(Σ w ω_old + Σ ω_mid) = h Σ w ω_old ⇔ Σ ω_mid = Σ w ω_old
            om_m += (np.sum(w_old * om) - np.sum(om_m)) / ne
        x = np.empty((new_n, 3))
        v = np.empty((new_n, 3))
        omega = np.empty(new_n)
        spin = np.zeros(new_n)
        x[0::2], x[1::2] = snap_x, xm
        v[0::2], v[1::2] = snap_v, vm
        omega[0::2], omega[1::2] = om, om_m
        # spin on the two halves of edge j: linear in j, (3m_j + m_{j∓1})/4; Σ h m is kept
        m = sp[:ne]
        if closed:
            m_prev, m_next = np.roll(m, 1), np.roll(m, -1)
        else:
            m_prev = np.concatenate([m[:1], m[:-1]])
            m_next = np.concatenate([m[1:], m[-1:]])
        spin[0:2 * ne:2] = 0.25 * (3.0 * m + m_prev)
        spin[1:2 * ne:2] = 0.25 * (3.0 * m + m_next)
        p = self.par.to_numpy()
        p[0, L.P_H] *= 0.5
        self.h_grid = float(p[0, L.P_H])
        a = self.scene.contact_radius
        p[0, L.P_CEXCL] = math.ceil(self.scene.contact.exclusion * 2.0 * a / self.h_grid - 1e-9)
        self.par.from_numpy(p)
        self.set_state(x=x, v=v, omega=omega, spin=spin, project=True)
        self.regrids += 1

    # -- checkpoints --------------------------------------------------------
    def state_dict(self) -> dict:
        """Everything needed to continue bit-for-bit: NumPy arrays + counters."""
        return {
            "x": self.x.to_numpy()[0], "v": self.v.to_numpy()[0], "omega": self.omega.to_numpy()[0],
            "spin": self.spin.to_numpy()[0], "par": self.par.to_numpy()[0],
            "t0": np.float64(self.t0), "nsteps": np.int64(self.nsteps), "dt": np.float64(self.dt),
            "h_grid": np.float64(self.h_grid), "regrids": np.int64(self.regrids),
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore a `state_dict` (same scene); continues exactly where it left off."""
        x = np.asarray(state["x"], np.float64)
        if x.shape[0] != self.n:
            self._alloc(x.shape[0])
        self.x.from_numpy(x[None])
        self.v.from_numpy(np.asarray(state["v"], np.float64)[None])
        self.omega.from_numpy(np.asarray(state["omega"], np.float64)[None])
        self.spin.from_numpy(np.asarray(state["spin"], np.float64)[None])
        self.par.from_numpy(np.asarray(state["par"], np.float64)[None])
        self.t0 = float(state["t0"])
        self.nsteps = int(state["nsteps"])
        self.dt = float(state["dt"])
        self.h_grid = float(state.get("h_grid", self.scene.h))
        self.regrids = int(state.get("regrids", 0))

    # -- output -------------------------------------------------------------
    def snapshot(self) -> dict:
        """NumPy copies of the state: x (N,3), v, omega (N,), spin (edges),
        tension (edges), curvature (vertices), t and h."""
        I.evaluate(self.x, self.v, self.omega, self.spin, self.wv, self.ws, self.par, self.cells,
                   self.closed, self.contact)
        ws = self.ws.to_numpy()[0]
        ne = self.n if self.closed else self.n - 1
        x = self.x.to_numpy()[0]
        snap = {
            "t": self.t,
            "h": self.h,
            "x": x,
            "v": self.v.to_numpy()[0],
            "omega": self.omega.to_numpy()[0],
            "spin": self.spin.to_numpy()[0][:ne],
            "tension": ws[:ne, L.S_TEN].copy(),
            "curvature": D.curvature(x, self.closed),
        }
        if self.contact:
            snap["contact_energy"] = float(np.sum(ws[:, L.S_DEN]))
        snap["min_distance"] = self.min_distance()
        return snap

    def min_distance(self) -> float:
        """Smallest distance between points more than the contact exclusion apart."""
        rows = np.zeros((1, self.n))
        min_distance_rows(self.x, self.scene.contact_exclusion_nodes, rows, self.closed)
        return float(rows.min())

    def forces(self) -> np.ndarray:
        """Node forces q (everything but tension) at the current state."""
        I.evaluate(self.x, self.v, self.omega, self.spin, self.wv, self.ws, self.par, self.cells,
                   self.closed, self.contact)
        return self.wv.to_numpy()[0, :, L.V_Q].copy()

    def diagnostics(self, snap: dict | None = None) -> dict:
        """The diagnostics columns (`diagnostics.COLUMNS`) at the current
        state, or of `snap` if given (a snapshot of this simulation)."""
        snap = self.snapshot() if snap is None else snap
        return D.compute(snap, self.scene.material.gamma, self.scene.material.omega0, self.closed)
