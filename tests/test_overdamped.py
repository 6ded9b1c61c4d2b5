"""Rods in water: the overdamped model, resistive-force drag, body
forces and physical units. Tolerances are stated; the numbers measured are in
the README (section "Rods in water")."""

import math
from pathlib import Path

import numpy as np
import pytest

import taichirod as tr
from taichirod.errors import SceneError

SCENES = Path(__file__).resolve().parents[1] / "scenes"


def overdamped(**over):
    raw = {"model": {"dynamics": "overdamped"}, "rod": {"nodes": 64, "perturbation": 1e-2},
           "twist": {"total": 1.0}, "run": {"t_end": 10.0, "output_interval": 0.5}}
    for dotted, v in over.items():
        sec, key = dotted.split("__")
        if v is None:
            raw.get(sec, {}).pop(key, None)
        else:
            raw.setdefault(sec, {})[key] = v
    return tr.scene_from_dict(raw)


def free_free_mode(s, L, kl):
    """The free–free beam mode with cos kL cosh kL = 1, normalised to max 1."""
    k = kl / L
    sig = (math.cosh(kl) - math.cos(kl)) / (math.sinh(kl) - math.sin(kl))
    w = np.cosh(k * s) + np.cos(k * s) - sig * (np.sinh(k * s) + np.sin(k * s))
    return w / np.abs(w).max()


def _mode_rate(n, kl, zeta=2.0, L=2 * math.pi):
    sc = overdamped(rod__topology="open", rod__shape="line", rod__nodes=n, rod__length=L, rod__perturbation=0.0,
                    twist__total=None, drag__eta1=zeta, drag__tangential_ratio=0.5)
    sim = tr.Simulation(sc)
    s = np.linspace(0.0, L, n)
    w = free_free_mode(s, L, kl)
    x = sim.snapshot()["x"].copy()
    x[:, 2] = 1e-5 * L * w
    sim.set_state(x=x, omega=np.zeros(n), project=True)
    lam = (kl / L) ** 4 / zeta                                  # A k⁴/ζ⊥ with A = 1
    ts, amps = [], []
    for j in range(1, 21):
        sim.advance_to(j * 0.2 / lam)
        ts.append(sim.t)
        amps.append(np.dot(sim.snapshot()["x"][:, 2], w) / np.dot(w, w))
    return -np.polyfit(ts, np.log(np.abs(amps)), 1)[0], lam


@pytest.mark.parametrize("kl", [4.7300, 7.8532], ids=["mode1", "mode2"])
def test_free_free_bending_modes_relax_at_A_k4_over_zeta(kl):
    # An overdamped straight free–free rod perturbed in its first or second
    # bending mode relaxes at A k⁴/ζ⊥ (k L = 4.7300, 7.8532): within 1% at N = 129,
    # and the error falls ~4× per halving of h (O(h²); measured: mode 1
    # 8.5e-3, 1.7e-3, 7e-5; mode 2 2.3e-2, 4.9e-3, 8.1e-4 at N = 33, 65, 129).
    errs = []
    for n in (33, 65, 129):
        rate, lam = _mode_rate(n, kl)
        errs.append(abs(rate / lam - 1.0))
    print(f"kL = {kl}: relative rate errors {errs}")
    assert errs[2] < 0.01
    assert errs[0] / errs[1] > 3.0


def test_twist_diffuses_as_the_1d_diffusion_equation():
    # A straight open rod (ends held at ω0 = 0) with a twist bump: torque balance
    # ζ_r m = ω_s gives ω_t = ω_ss/ζ_r. Against the exact sine-series solution of
    # that equation with ω = 0 at both ends: max error < 1e-3 of the bump.
    L, n, zr = 2.0 * math.pi, 257, 0.5
    sc = overdamped(rod__topology="open", rod__shape="line", rod__nodes=n, rod__perturbation=0.0,
                    twist__total=None, drag__rotational=zr, run__t_end=2.0)
    sim = tr.Simulation(sc)
    s = np.linspace(0.0, L, n)
    w0 = np.exp(-0.5 * ((s - 2.5) / 0.4) ** 2)
    w0[0] = w0[-1] = 0.0
    sim.set_state(x=sim.snapshot()["x"], omega=w0, project=True)
    t = 1.0
    sim.advance_to(t)
    modes = np.arange(1, 400)
    ss = np.linspace(0.0, L, 4001)
    b = 2.0 / L * np.trapezoid(np.exp(-0.5 * ((ss - 2.5) / 0.4) ** 2)[None, :]
                               * np.sin(np.outer(modes, ss) * math.pi / L), ss, axis=1)
    exact = (b[:, None] * np.exp(-(modes[:, None] * math.pi / L) ** 2 * t / zr)
             * np.sin(np.outer(modes, s) * math.pi / L)).sum(0)
    err = np.max(np.abs(sim.snapshot()["omega"] - exact))
    print(f"max |ω − exact| = {err:.2e} (peak {exact.max():.3f}); still straight: {np.abs(sim.snapshot()['x'][:, 1:]).max():.1e}")
    assert err < 1e-3


def test_tilted_rod_sediments_with_the_resistive_force_velocities():
    # A straight rod tilted 30° under a uniform body force f (per length):
    # v∥ = f∥/ζ∥ and v⊥ = f⊥/ζ⊥, to 1e-10 (the tension stays 0).
    zeta, ratio = 3.0, 0.5
    f = np.array([0.0, 0.0, -1.0])
    sc = overdamped(rod__topology="open", rod__shape="line", rod__nodes=33, rod__perturbation=0.0,
                    twist__total=None, drag__eta1=zeta, drag__tangential_ratio=ratio, load__body_force=list(f))
    sim = tr.Simulation(sc)
    x = sim.snapshot()["x"]
    c, s_ = math.cos(math.pi / 6), math.sin(math.pi / 6)
    x = np.c_[x[:, 0] * c, np.zeros(len(x)), x[:, 0] * s_]          # tilted in the xz-plane
    sim.set_state(x=x, project=True)
    v = sim.snapshot()["v"]
    t = np.array([c, 0.0, s_])
    fpar, fperp = f.dot(t) * t, f - f.dot(t) * t
    expect = fpar / (ratio * zeta) + fperp / zeta
    print(f"velocity {v[len(v) // 2]}, expected {expect}")
    assert np.max(np.abs(v - expect)) < 1e-10
    sim.advance_to(1.0)
    drift = sim.snapshot()["x"] - x
    assert np.max(np.abs(drift - expect * sim.t)) < 1e-9


@pytest.mark.parametrize("integrator", ["rk4", "implicit"])
def test_inertial_ring_loses_spin_at_zeta_par_and_axial_speed_at_zeta_perp(integrator):
    # The inertial model with ζ∥/ζ⊥ = 0.4: a ring spinning in its own plane (all
    # velocity tangential) slows as e^{−ζ∥ t/μ}; translating along its axis (all
    # velocity normal) as e^{−ζ⊥ t/μ} (μ = 1), each within 1e-3.
    zeta, ratio = 1.5, 0.4
    sc = tr.scene_from_dict({"rod": {"nodes": 48, "perturbation": 0.0}, "twist": {"total": 0.0},
                             "drag": {"eta1": zeta, "eta2": 1.0, "tangential_ratio": ratio},
                             "run": {"integrator": integrator, "t_end": 2.0, "output_interval": 0.5}})
    rates = {}
    for motion in ("spin", "axial"):
        sim = tr.Simulation(sc)
        x = sim.snapshot()["x"]
        v = np.c_[-x[:, 1], x[:, 0], np.zeros(len(x))] if motion == "spin" else np.tile([0.0, 0.0, 1.0], (len(x), 1))
        sim.set_state(x=x, v=0.5 * v, project=True)
        s0 = np.abs(sim.snapshot()["v"]).max()
        sim.advance_to(1.0)
        rates[motion] = -math.log(np.abs(sim.snapshot()["v"]).max() / s0) / sim.t
    print(integrator, rates)
    assert abs(rates["spin"] / (ratio * zeta) - 1.0) < 1e-3
    assert abs(rates["axial"] / zeta - 1.0) < 1e-3


def test_overdamped_laws_with_contact():
    # The clover start, overdamped (ζ⊥ = 5, ζ_r = 5), contact on, to t = 0.3:
    # Lk constant (< 1e-6), edges within 1e-12, the energy (elastic + contact)
    # never rises between outputs (by more than 1e-8 of its start).
    sc = tr.load_scene(SCENES / "clover.toml", {"model.dynamics": "overdamped", "drag.rotational": 5.0,
                                                "run.t_end": 0.3, "run.output_interval": 0.02})
    sim = tr.Simulation(sc)
    d0 = sim.diagnostics()
    prev, worst_rise, drift, edges = d0["energy"], -math.inf, 0.0, 0.0
    for k in range(1, 16):
        sim.advance_to(0.02 * k)
        d = sim.diagnostics()
        worst_rise = max(worst_rise, (d["energy"] - prev) / d0["energy"])
        prev = d["energy"]
        drift = max(drift, abs(d["Lk"] - d0["Lk"]))
        edges = max(edges, d["edge_error"])
        assert d["kinetic"] == 0.0 and d["spin"] == 0.0
    print(f"Lk drift {drift:.1e}, edges {edges:.1e}, largest rise {worst_rise:.1e}, Wr {d['Wr']:.3f}, "
          f"contact energy {d['contact_energy']:.3g}, {sim.nsteps} steps")
    assert d["contact_energy"] > 0 and abs(d["Wr"]) > 0.5          # it writhed into contact
    assert drift < 1e-6 and edges < 1e-12 and worst_rise < 1e-8


def _mode2_amplitude(x):
    """The out-of-plane mode-2 amplitude of a ring: the |Fourier coefficient 2| along the nodes of
    its displacement normal to the best-fit plane (the smallest singular value of the centred
    positions, the proxy used before, also sums every other out-of-plane mode: at the 1e-9 level
    they blur a 1e-7 mode's decay rate)."""
    xc = x - x.mean(0)
    normal = np.linalg.svd(xc, full_matrices=False)[2][-1]
    return abs(np.fft.rfft(xc @ normal)[2])


def _od_threshold(n, tws, t_end=30.0, t_fit=10.0):
    base = tr.scene_from_dict({"model": {"dynamics": "overdamped"},
                               "rod": {"nodes": n, "perturbation": 1e-6, "perturbation_shape": "mode",
                                       "perturbation_mode": 2},
                               "twist": {"total": 1.5}, "run": {"t_end": t_end, "output_interval": 1.0}})
    ens = tr.Ensemble.sweep(base, "twist.total", tws)
    ts, amps = [], []
    for k in range(int(t_end) + 1):
        ens.advance_to(float(k))
        ts.append(ens.t)
        amps.append([_mode2_amplitude(s["x"]) for s in ens.snapshots()])
    ts, amps = np.array(ts), np.array(amps)
    sel = ts >= t_fit
    rates = np.array([np.polyfit(ts[sel], np.log(amps[sel, j]), 1)[0] for j in range(len(tws))])
    assert np.all(np.diff(rates) > 0), rates
    j = int(np.where(np.diff(np.sign(rates)) > 0)[0][0])
    return tws[j] - rates[j] * (tws[j + 1] - tws[j]) / (rates[j + 1] - rates[j])


def test_overdamped_zajac_threshold_is_sqrt3():
    # Statics do not depend on the dynamics: the overdamped ring's threshold from
    # sweeps at N = 48 and 96, Richardson-extrapolated, is √3 within 2e-3.
    t48 = _od_threshold(48, [1.72, 1.74, 1.76, 1.78])
    t96 = _od_threshold(96, [1.72, 1.74, 1.76, 1.78])
    rich = (4 * t96 - t48) / 3
    print(f"overdamped: Tw_c(48) = {t48:.5f}, Tw_c(96) = {t96:.5f}, Richardson {rich:.5f}")
    assert abs(rich - math.sqrt(3.0)) < 2e-3


@pytest.mark.slow
@pytest.mark.parametrize("name", ["clover", "plectoneme", "three_lobes"])
def test_overdamped_equilibria_against_the_inertial_runs(name):
    # From the same starts the overdamped runs (ζ⊥ = ζ_r = 5) reach equilibria;
    # where they reach the same state as the inertial run (the same shape class
    # and lobe count) the elastic energies agree within 0.5%. Which state each
    # reaches is printed (the paths differ, so the equilibrium may too).
    from taichirod.shapes import classify

    res = {}
    for model in ("inertial", "overdamped"):
        over = {"model.dynamics": model}
        if model == "overdamped":
            over.update({"drag.rotational": 5.0, "run.t_end": 8.0})
        sc = tr.load_scene(SCENES / f"{name}.toml", over)
        sim = tr.Simulation(sc)
        sim.advance_to(sc.run.t_end)
        d = sim.diagnostics()
        res[model] = (d["bending"] + d["twist"] + d["contact_energy"], classify(sim.snapshot()["x"]), d["Lk"])
    (ea, sa, lka), (eb, sb, lkb) = res["inertial"], res["overdamped"]
    print(f"{name}: inertial {sa.kind}/{sa.lobes} E_el {ea:.4f}; overdamped {sb.kind}/{sb.lobes} E_el {eb:.4f}")
    assert abs(lkb - lka) < 1e-6
    if (sa.kind, sa.lobes) == (sb.kind, sb.lobes):
        assert abs(eb / ea - 1.0) < 5e-3


# --- physical units ---------------------------------------------------------------

DNA = {"model": {"dynamics": "overdamped"}, "rod": {"nodes": 48},
       "physical": {"contour_length": "336 bp", "bending_persistence": "50 nm", "twist_persistence": "100 nm",
                    "radius": "2 nm", "supercoiling": -0.06, "t_end": "1 us", "output_interval": "0.5 us"}}


def test_units_dna_gamma_and_round_trip():
    # Γ = twist / bending persistence length; ΔLk = σ·bp/10.5 as the starting
    # twist; the resolved scene written out and read back converts to the same
    # scene (every derived key agrees), and its time unit is τ = ζ⊥ℓ⁴/C.
    from taichirod.scene import scene_from_toml

    sc = tr.scene_from_dict(DNA)
    assert sc.material.gamma == pytest.approx(2.0, rel=1e-12)
    assert sc.twist.total == pytest.approx(-0.06 * 336 / 10.5, rel=1e-12)
    u = sc.units
    assert u.length_m == pytest.approx(336 * 0.34e-9 / (2 * math.pi), rel=1e-12)
    assert u.time_s == pytest.approx(u.zeta_perp * u.length_m ** 4 / u.energy_length_Jm, rel=1e-12)
    assert sc.run.t_end * u.time_s == pytest.approx(1e-6, rel=1e-12)
    again = scene_from_toml(sc.to_toml())
    assert again == sc and again.units == u


def test_units_in_um_and_nm_give_the_same_run_bit_for_bit():
    # The same DNA in bp/nm and in µm: the same nondimensional scene (every key
    # outside [physical] equal) and a bit-identical run.
    a = tr.scene_from_dict(DNA)
    um = {**DNA, "physical": {**DNA["physical"], "contour_length": "0.11424 um", "bending_persistence": "0.05 um",
                              "twist_persistence": "0.1 um", "radius": "0.002 um"}}
    b = tr.scene_from_dict(um)
    da, db = a.as_dict(), b.as_dict()
    da.pop("physical"), db.pop("physical")
    assert da == db and a.units == b.units
    sa, sb = tr.Simulation(a), tr.Simulation(b)
    sa.advance_to(a.run.t_end)
    sb.advance_to(b.run.t_end)
    assert np.array_equal(sa.snapshot()["x"], sb.snapshot()["x"])
    d = sa.diagnostics()
    assert d["t_s"] == pytest.approx(1e-6, rel=1e-9) and d["length_m"] == pytest.approx(336 * 0.34e-9, rel=1e-9)


@pytest.mark.parametrize("bad, key", [
    ({"contour_length": "336 parsecs"}, "physical.contour_length"),
    ({"bending_persistence": None, "bending_stiffness": None}, "physical.bending_persistence"),
    ({"radius": None}, "physical.radius"),
    ({"viscosity": "1 furlong"}, "physical.viscosity"),
    ({"temperatur": "300 K"}, "physical.temperatur"),
], ids=["unit", "missing-stiffness", "missing-radius", "viscosity-unit", "misspelled"])
def test_bad_physical_quantities_name_the_key(bad, key):
    phys = {**DNA["physical"], **bad}
    phys = {k: v for k, v in phys.items() if v is not None}
    with pytest.raises(SceneError) as exc:
        tr.scene_from_dict({**DNA, "physical": phys})
    assert exc.value.key == key, str(exc.value)


def test_physical_thermal_kT_is_a_temperature():
    """thermal.kT = "298.15 K" in a physical scene: kT = k_B·T·ℓ/C, so the
    bending persistence length A/kT is Lp/ℓ (50 nm here); with noise the drag
    stays the slender body's (tangential_ratio ½, with the mobility's drift), and
    a few noisy steps keep Lk and the edges. A temperature in a nondimensional
    scene, or below absolute zero, is refused with the key named."""
    noisy = {**DNA, "thermal": {"kT": "298.15 K", "seed": 3}, "run": {"dt": 2e-5}}
    sc = tr.scene_from_dict(noisy)
    u = sc.units
    assert sc.thermal.kT == pytest.approx(1.380649e-23 * 298.15 * u.length_m / u.energy_length_Jm, rel=1e-12)
    assert (1.0 / sc.material.gamma) / sc.thermal.kT * u.length_m == pytest.approx(50e-9, rel=1e-12)
    assert sc.drag.tangential_ratio == 0.5 and tr.scene_from_dict(DNA).drag.tangential_ratio == 0.5
    hot = tr.scene_from_dict({**noisy, "thermal": {"kT": "596.3 K"}})
    assert hot.thermal.kT == pytest.approx(2.0 * sc.thermal.kT, rel=1e-12)
    sim = tr.Simulation(sc)
    lk0 = sim.diagnostics()["Lk"]
    sim.advance_to(200 * 2e-5)
    d = sim.diagnostics()
    assert abs(d["Lk"] - lk0) < 1e-10 and d["edge_error"] < 1e-12
    assert np.std(sim.snapshot()["omega"]) > 0.0
    with pytest.raises(SceneError, match="thermal.kT"):
        tr.scene_from_dict({"rod": {"nodes": 16}, "thermal": {"kT": "300 K"}, "run": {"dt": 1e-3}})
    with pytest.raises(SceneError, match="thermal.kT"):
        tr.scene_from_dict({**noisy, "thermal": {"kT": "-300 K"}})


def test_physical_units_conflicts_and_model_are_refused():
    with pytest.raises(SceneError, match="material.gamma"):
        tr.scene_from_dict({**DNA, "material": {"gamma": 1.0}})
    with pytest.raises(SceneError, match="overdamped"):
        tr.scene_from_dict({**DNA, "model": {"dynamics": "inertial"}})
    with pytest.raises(SceneError, match="run.integrator"):
        tr.scene_from_dict({"model": {"dynamics": "overdamped"}, "run": {"integrator": "rk4"}})


def test_dna_minicircle_scene_supercoils_and_keeps_its_link():
    # The bundled scene, to 1 µs: the supercoiled circle writhes (|Wr| > 1 of the
    # ΔLk = −1.92), Lk is kept (< 1e-6) with contact on, edges exact.
    sc = tr.load_scene(SCENES / "dna_minicircle.toml", {"physical.t_end": "1 us"})
    sim = tr.Simulation(sc)
    lk0 = sim.diagnostics()["Lk"]
    sim.advance_to(sc.run.t_end)
    d = sim.diagnostics()
    print(f"t = {d['t_s'] * 1e6:.2f} µs: Wr {d['Wr']:.3f}, Tw {d['Tw']:.3f}, Lk drift {d['Lk'] - lk0:.1e}, "
          f"{d['steps']} steps")
    assert d["Wr"] < -1.0
    assert abs(d["Lk"] - lk0) < 1e-6 and d["edge_error"] < 1e-12
