"""Screened electrostatics: the Debye–Hückel contact law and its constants for DNA in salt.

Laws tested, each with its tolerance:
- the constants: the Bjerrum length of water at 25 °C (0.7152 nm from ε_r = 78.30 of Malmberg &
  Maryott 1956) to 1e-3 and the Debye length of a 1:1 salt, 0.304 nm/√c at 25 °C (the textbook
  value, e.g. Israelachvili, Intermolecular and Surface Forces, eq. 14.36), to 0.5 % at 10 mM,
  100 mM and 1 M;
- the Poisson–Boltzmann solver behind Stigter's effective charge: for a weakly charged cylinder
  (ψ ≪ 1) its far field is the linear theory's, ν_eff = ν₀/(κa K₁(κa)), to 1e-3; for DNA the
  effective charge is below the bare charge at low salt (counterion condensation) and the
  effective diameter falls with salt;
- the kernel's law: forces = −∇E by central differences (1e-7 of the largest force), the hash
  equal to brute force; two straight strands crossing at angle γ at distance d repel with
  2π q λ e^{−d/λ}/sin γ (two Debye–Hückel line charges), to 1e-3 at d = 2λ…5λ, the cutoff's tail
  below 1e-3 of it at the effective diameter;
- the effective diameter of two DNA strands from the kernel's crossing energies equals the
  continuum value of Stigter's definition to 0.5 % at 10 mM, 100 mM and 1 M (at 90° and 45°),
  and the orientation average equals Stigter's closed form d + κ⁻¹(ln x + γ_E + ln 2 − ½) to
  1e-3 where x ≫ 1;
- dynamics: a writhing charged ring (both integrators) never gains energy, keeps Lk and comes to
  rest with its strands apart and less writhe than with the hard core alone;
- scenes: [physical] salt sets contact.debye_length and contact.dh_strength (λ/ℓ and
  kT·l_B·ν²·ℓ²/C) and `check` prints them; bad input names its key.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import taichirod as tr
from taichirod import contact
from taichirod import electrostatics as es
from taichirod.errors import SceneError

T25 = 298.15


def test_bjerrum_and_debye_lengths():
    assert abs(es.water_permittivity(T25) / 78.30 - 1.0) < 1e-3
    assert abs(es.bjerrum_length(T25) / 0.7152e-9 - 1.0) < 1e-3
    for c in (0.01, 0.1, 1.0):
        assert abs(es.debye_length(c, T25) / (0.304e-9 / math.sqrt(c)) - 1.0) < 5e-3


def test_poisson_boltzmann_far_field_is_linear_for_a_weak_charge():
    # ψ ≪ 1 everywhere: the nonlinear solution is the Debye–Hückel cylinder's,
    # ψ = 2 l_B ν₀ K₀(κr)/(κa K₁(κa)), so ν_eff = ν₀/(κa K₁(κa))
    for c in (0.01, 0.1, 1.0):
        kappa_a = es.DNA_RADIUS / es.debye_length(c, T25)
        weak = 1e-3 * es.DNA_BARE_CHARGE
        nu = es.effective_charge(c, T25, bare_charge_per_m=weak)
        expect = weak / (kappa_a * es.bessel_k(1, kappa_a)[0])
        assert abs(nu / expect - 1.0) < 1e-3, (c, nu, expect)


def test_dna_effective_charge_and_diameter_trends():
    rows = {c: (es.effective_charge(c), es.effective_diameter(c)) for c in (0.01, 0.1, 1.0)}
    for c, (nu, d) in rows.items():
        print(f"{c * 1e3:g} mM: λ_D = {es.debye_length(c, T25) * 1e9:.3f} nm, ν_eff = {nu * 1e-9:.3f} e/nm, "
              f"d_eff = {d * 1e9:.2f} nm (Stigter's closed form {es.stigter_diameter(c, T25, nu) * 1e9:.2f} nm)")
    # low salt: far below the bare 5.88 e/nm (the condensed counterions screen it)
    assert rows[0.01][0] < 0.5 * es.DNA_BARE_CHARGE
    # the effective diameter falls with salt, and tends to the hard core 2a at high salt
    assert rows[0.01][1] > rows[0.1][1] > rows[1.0][1] > 2.0 * es.DNA_RADIUS
    for c, (nu, d) in rows.items():
        if c <= 0.1:                       # x ≫ 1: the closed form holds
            assert abs(es.stigter_diameter(c, T25, nu) / d - 1.0) < 1e-3


def _dh(x, lam, q, closed, use_hash=True, cutoff=10.0, h=0.1):
    return contact.probe(x, radius=1e-3, h=h, closed=closed, exclusion_nodes=3, debye_length=lam, dh_strength=q,
                         dh_cutoff=cutoff, use_hash=use_hash)


def test_debye_huckel_forces_are_minus_the_energy_gradient():
    rng = np.random.default_rng(3)
    n = 80
    s = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    x = np.stack([np.cos(s) * (1 + 0.3 * np.cos(3 * s)), np.sin(s) * (1 + 0.3 * np.cos(3 * s)),
                  0.4 * np.sin(2 * s)], 1) + 0.01 * rng.standard_normal((n, 3))
    lam, q = 0.15, 0.7
    out = _dh(x, lam, q, True, cutoff=5.0)
    ref = _dh(x, lam, q, True, use_hash=False, cutoff=5.0)
    assert np.array_equal(out["count"], ref["count"]) and out["count"].sum() > 0
    assert np.max(np.abs(out["force"] - ref["force"])) < 1e-12 * np.max(np.abs(ref["force"]))
    eps = 1e-6
    fmax = np.max(np.abs(out["force"]))
    for i in rng.choice(n, 6, replace=False):
        for k in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, k] += eps
            xm[i, k] -= eps
            g = (_dh(xp, lam, q, True, cutoff=5.0)["energy"].sum() - _dh(xm, lam, q, True, cutoff=5.0)["energy"].sum())
            assert abs(-g / (2 * eps) - out["force"][i, k]) < 1e-7 * fmax


def crossing_energy(d, gamma, lam, q, h, cutoff):
    """The Debye–Hückel energy between two straight strands (node spacing h) crossing at angle γ
    at closest distance d: one open chain made of both (their joined ends far apart), E(d) − E(far)."""
    half = cutoff * lam / math.sin(gamma) + 4.0 * lam
    m = int(round(2.0 * half / h)) + 1
    s = (np.arange(m) - (m - 1) / 2.0) * h
    a = np.stack([s, 0.0 * s, 0.0 * s], 1)
    u = np.array([math.cos(gamma), math.sin(gamma), 0.0])

    def energy(z):
        b = s[::-1, None] * u + np.array([0.0, 0.0, z])
        return _dh(np.concatenate([a, b]), lam, q, False, cutoff=cutoff, h=h)["energy"].sum()

    return energy(d) - energy(1e3 * lam + cutoff * lam)


def test_crossing_strands_repel_as_two_debye_huckel_line_charges():
    lam, q = 1.0, 1.0
    for gamma in (math.pi / 2, math.pi / 4):
        for d in (2.0, 3.0, 5.0):
            cutoff = d + 12.0                      # the 'auto' cutoff for a hard core 2a = d
            e = crossing_energy(d * lam, gamma, lam, q, 0.25 * lam, cutoff)
            exact = 2.0 * math.pi * q * lam * math.exp(-d) / math.sin(gamma)
            assert abs(e / exact - 1.0) < 1e-3, (gamma, d, e, exact)


@pytest.mark.parametrize("salt", [0.01, 0.1, 1.0])
def test_effective_diameter_of_the_kernel_law_is_stigters(salt):
    # Work in nm and kT: q = l_B ν², λ = λ_D, the hard core d = 2 nm (two radii of 1 nm), the
    # 'auto' cutoff 2a + 12λ. The crossing-angle-resolved diameter
    # D(γ) = d + ∫_d^∞ (1 − e^{−U(r, γ)}) dr from the kernel's energies (the integrand on a
    # grid of r, Simpson's rule) against the continuum line charges' D(γ).
    lam = es.debye_length(salt, T25) * 1e9
    nu = es.effective_charge(salt, T25) * 1e-9
    q = es.bjerrum_length(T25) * 1e9 * nu ** 2
    d = 2.0
    cutoff = (d + 12.0 * lam) / lam
    r = d + lam * np.linspace(0.0, 14.0, 57)
    for gamma in (math.pi / 2, math.pi / 4):
        u_kernel = np.array([crossing_energy(ri, gamma, lam, q, 0.25 * lam, cutoff) for ri in r])
        u_exact = 2.0 * math.pi * q * lam * np.exp(-r / lam) / math.sin(gamma)
        w = np.ones(r.size)
        w[1:-1:2], w[2:-1:2] = 4.0, 2.0
        w *= (r[1] - r[0]) / 3.0
        dk = d + w @ (1.0 - np.exp(-u_kernel))
        de = d + w @ (1.0 - np.exp(-u_exact))
        print(f"{salt * 1e3:g} mM, γ = {math.degrees(gamma):.0f}°: D = {dk:.4f} nm (kernel), {de:.4f} nm (line charges)")
        assert abs(dk / de - 1.0) < 5e-3


def _salty(salt="100 mM", **extra):
    raw = {"rod": {"topology": "closed", "nodes": 114, "perturbation": 1e-2, "perturbation_shape": "mixed",
                   "perturbation_mode": 2},
           "model": {"dynamics": "overdamped"}, "contact": {"enabled": True},
           "physical": {"contour_length": "336 bp", "bending_persistence": "50 nm", "twist_persistence": "100 nm",
                        "radius": "1 nm", "supercoiling": -0.06, "t_end": "0.1 us", "output_interval": "0.05 us",
                        "salt": salt}}
    for k, v in extra.items():
        sec, key = k.split("__")
        raw.setdefault(sec, {})[key] = v
    return tr.scene_from_dict(raw)


def test_salt_in_a_physical_scene_sets_the_debye_huckel_law():
    sc = _salty("100 mM")
    u = sc.units
    lam = es.debye_length(0.1, T25)
    nu = es.effective_charge(0.1, T25)
    assert math.isclose(sc.contact.debye_length, lam / u.length_m, rel_tol=1e-12)
    q = es.KB * T25 * es.bjerrum_length(T25) * nu ** 2 * u.length_m ** 2 / u.energy_length_Jm
    assert math.isclose(sc.contact.dh_strength, q, rel_tol=1e-12)
    assert math.isclose(sc.dh_cutoff_distance, 2.0 * sc.contact_radius + 12.0 * sc.contact.debye_length, rel_tol=1e-12)
    assert "salt 100 mM: Debye length 0.9608 nm" in u.describe()
    # "0.1 M" is the same scene
    assert _salty("0.1 M").contact.dh_strength == sc.contact.dh_strength


def test_salt_input_errors_name_the_key():
    for salt, key in (("5 M", "physical.salt"), ("100 mg", "physical.salt"), ("0.01 mM", "physical.salt")):
        with pytest.raises(SceneError, match=key.replace(".", r"\.")):
            _salty(salt)
    with pytest.raises(SceneError, match=r"contact\.enabled"):
        _salty("100 mM", contact__enabled=False)
    base = {"rod": {"topology": "closed", "nodes": 64}, "contact": {"enabled": True}}
    with pytest.raises(SceneError, match=r"contact\.dh_strength"):
        tr.scene_from_dict({**base, "contact": {"enabled": True, "debye_length": 0.1}})
    with pytest.raises(SceneError, match=r"contact\.debye_length"):
        tr.scene_from_dict({**base, "contact": {"enabled": True, "debye_length": 5.0, "dh_strength": 1.0}})
    with pytest.raises(SceneError, match=r"contact\.dh_cutoff"):
        tr.scene_from_dict({**base, "contact": {"enabled": True, "debye_length": 0.1, "dh_strength": 1.0,
                                                "dh_cutoff": 2.0}})


def _charged_ring(integrator, screened=True):
    contact_keys = {"enabled": True, "radius": 0.05}
    if screened:
        contact_keys.update(debye_length=0.1, dh_strength=10.0)
    return tr.scene_from_dict({
        "rod": {"topology": "closed", "nodes": 96, "perturbation": 2e-2, "perturbation_mode": 2},
        "twist": {"total": 3.0}, "material": {"gamma": 1.0}, "contact": contact_keys,
        "run": {"integrator": integrator, "t_end": 20.0, "output_interval": 1.0}})


def _relax(sc):
    sim = tr.Simulation(sc)
    rows = [sim.diagnostics()]
    for t in np.arange(1.0, sc.run.t_end + 0.5):
        sim.advance_to(float(t))
        rows.append(sim.diagnostics())
    return rows


@pytest.mark.parametrize("integrator", ["implicit", pytest.param("rk4", marks=pytest.mark.slow)])
def test_a_charged_twisted_ring_writhes_apart_and_keeps_its_link(integrator):
    # A ring with Tw = 3 (Γ = 1: far above Zajac's √3) writhes; with a Debye–Hückel repulsion
    # (λ = 0.1 = 2a, q = 10) on the r⁻¹⁰ hard core a = 0.05, the damped run's energy (elastic +
    # contact + screened) never rises (beyond 1e-10 of E₀), Lk is kept (1e-10 implicit, 1e-6 RK4
    # over t = 20), and the strands come to rest apart (closest non-neighbour pair > 2·2a;
    # measured 2.280·2a) with less writhe than the hard core alone leaves (measured Wr = 1.537
    # against 2.055, the bare pair at 1.444·2a, inside the r⁻¹⁰ cutoff 1.5·2a): the repulsion
    # pushes the linking number back into twist, as lowering the salt does for DNA.
    rows = _relax(_charged_ring(integrator))
    e = np.array([r["energy"] for r in rows])
    lk = np.array([r["Lk"] for r in rows])
    assert np.all(np.diff(e) <= 1e-10 * e[0])
    assert np.ptp(lk) < (1e-10 if integrator == "implicit" else 1e-6)
    end = rows[-1]
    print(f"{integrator}: Wr = {end['Wr']:.5f}, closest pair {end['min_distance'] / 0.1:.4f}·2a, "
          f"contact energy {end['contact_energy']:.4g}")
    assert abs(end["Wr"] - 1.537) < 1e-2
    assert end["min_distance"] > 2.0 * 0.1
    if integrator == "implicit":
        bare = _relax(_charged_ring(integrator, screened=False))[-1]
        print(f"without the screened law: Wr = {bare['Wr']:.5f}, closest pair {bare['min_distance'] / 0.1:.4f}·2a")
        assert bare["min_distance"] < 1.5 * 0.1 and bare["Wr"] > end["Wr"] + 0.4
