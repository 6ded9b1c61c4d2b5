"""Screened electrostatics of DNA in monovalent salt: the Debye–Hückel pair law's constants.

The contact law (`taichirod.contact`) may add a Debye–Hückel repulsion between the nodes of
non-adjacent segments (Vologodskii & Cozzarelli 1995, Biopolymers 35, 289; Klenin et al. 1998,
J. Mol. Biol. 280, 1):

    E = kT·l_B·ν²·Σ_{i<j} h_i h_j e^{−r_ij/λ_D}/r_ij,

with the Bjerrum length l_B = e²/(4πε₀ε_r kT), the Debye length λ_D = (8π l_B n_s)^{−1/2} of a 1:1
salt at number density n_s, and an effective line charge ν. This module gives those three
numbers in SI units from the salt concentration and the temperature:

- ε_r(T) of water: Malmberg & Maryott 1956 (J. Res. NBS 56, 1), ε_r = 87.740 − 0.40008 t +
  9.398e-4 t² − 1.410e-6 t³ at t °C (78.30 at 25 °C);
- ν_eff: Stigter's definition (Stigter 1977, Biopolymers 16, 1435): the line charge whose
  Debye–Hückel potential 2 l_B ν K₀(κr) equals, far from the axis, the nonlinear
  Poisson–Boltzmann potential of a cylinder of radius 1 nm carrying the bare charge of B-DNA
  (2 e per 0.34 nm). The Poisson–Boltzmann equation ∇²ψ = κ² sinh ψ is solved here by Newton's
  method on a logarithmic radial grid (`effective_charge`);
- the effective (hard-core) diameter of two such rods, Stigter's second-virial definition
  averaged over isotropic crossing angles γ (Stigter 1977; Rybenkov, Cozzarelli & Vologodskii
  1993, PNAS 90, 5307): d_eff = d + ⟨sin γ ∫_d^∞ (1 − e^{−U(r, γ)/kT}) dr⟩/⟨sin γ⟩ with
  U/kT = 2π l_B ν² e^{−κr}/(κ sin γ), whose large-charge form is Stigter's
  d + κ⁻¹(ln x + γ_E + ln 2 − ½), x = 2π l_B ν² e^{−κd}/κ (`effective_diameter`).
"""

from __future__ import annotations

import math

import numpy as np

E_CHARGE = 1.602176634e-19      # C
EPS0 = 8.8541878128e-12         # F/m
KB = 1.380649e-23               # J/K
AVOGADRO = 6.02214076e23        # 1/mol
DNA_RADIUS = 1.0e-9             # m: the Poisson–Boltzmann cylinder of Stigter's effective charge
DNA_BARE_CHARGE = 2.0 / 0.34e-9     # e per m: two phosphates per 0.34 nm base-pair rise
EULER_GAMMA = 0.5772156649015329


def water_permittivity(temperature_K: float) -> float:
    """ε_r of water at temperature T (Malmberg & Maryott 1956, 0–100 °C)."""
    t = temperature_K - 273.15
    return 87.740 - 0.40008 * t + 9.398e-4 * t ** 2 - 1.410e-6 * t ** 3


def bjerrum_length(temperature_K: float) -> float:
    """l_B = e²/(4πε₀ε_r kT) in metres (0.7152 nm at 25 °C)."""
    return E_CHARGE ** 2 / (4.0 * math.pi * EPS0 * water_permittivity(temperature_K) * KB * temperature_K)


def debye_length(salt_molar: float, temperature_K: float) -> float:
    """λ_D = (8π l_B n_s)^(−1/2) of a 1:1 salt at `salt_molar` mol/L, in metres
    (0.961 nm at 0.1 M and 25 °C: 0.304 nm/√c)."""
    n_s = salt_molar * 1000.0 * AVOGADRO
    return 1.0 / math.sqrt(8.0 * math.pi * bjerrum_length(temperature_K) * n_s)


def bessel_k(order: int, x: np.ndarray) -> np.ndarray:
    """K₀ or K₁ at x > 0 from K_n(x) = ∫₀^∞ e^{−x cosh t} cosh(nt) dt (the trapezoid rule on
    [0, 12], exponentially accurate for this integrand; relative error below 1e-13 for
    0.01 ≤ x ≤ 600)."""
    x = np.atleast_1d(np.asarray(x, dtype=float))
    t = np.linspace(0.0, 12.0, 4801)
    w = np.full(t.size, t[1] - t[0])
    w[0] *= 0.5
    w[-1] *= 0.5
    f = np.exp(-np.outer(x, np.cosh(t))) * np.cosh(order * t)
    return f @ w


def _solve_pb(kappa_a: float, xi: float, rho_max: float = 40.0, m: int = 1601):
    """The reduced potential ψ(ρ) around a cylinder, ρ = κr ∈ [κa, ρ_max]: ψ'' + ψ'/ρ = sinh ψ,
    ρψ' = −2ξ at the surface (Gauss's law, ξ = l_B ν₀), and ρψ'/ψ = −ρK₁/K₀ at ρ_max (the
    Debye–Hückel far field). In s = ln ρ: ψ_ss = ρ² sinh ψ, second-order differences, Newton
    with step halving on the residual. Returns (ρ, ψ)."""
    s = np.linspace(math.log(kappa_a), math.log(rho_max), m)
    ds = s[1] - s[0]
    rho = np.exp(s)
    k0e, k1e = bessel_k(0, rho_max)[0], bessel_k(1, rho_max)[0]
    robin = rho_max * k1e / k0e                  # ψ_s = −robin·ψ at the outer edge
    # a start that is a solution far out: the Debye–Hückel potential of the Manning-reduced charge
    psi = 2.0 * min(xi, 1.0) * bessel_k(0, rho) / (kappa_a * bessel_k(1, kappa_a)[0])

    def residual(p):
        r = np.empty(m)
        r[1:-1] = (p[2:] - 2.0 * p[1:-1] + p[:-2]) / ds ** 2 - rho[1:-1] ** 2 * np.sinh(p[1:-1])
        # one-sided second-order boundary rows (ghost-node form: the flux conditions)
        r[0] = (2.0 * (p[1] - p[0]) + 2.0 * ds * 2.0 * xi) / ds ** 2 - rho[0] ** 2 * np.sinh(p[0])
        r[-1] = (2.0 * (p[-2] - p[-1]) - 2.0 * ds * robin * p[-1]) / ds ** 2 - rho[-1] ** 2 * np.sinh(p[-1])
        return r

    res = residual(psi)
    for _ in range(200):
        sub = np.full(m - 1, 1.0 / ds ** 2)
        sup = np.full(m - 1, 1.0 / ds ** 2)
        dia = -2.0 / ds ** 2 - rho ** 2 * np.cosh(psi)
        sup[0] = 2.0 / ds ** 2
        sub[-1] = 2.0 / ds ** 2
        dia[-1] -= 2.0 * robin / ds
        delta = _thomas(sub, dia, sup, -res)
        step = 1.0
        norm0 = np.linalg.norm(res / (rho ** 2 + 1.0))
        while True:
            trial = psi + step * delta
            r_trial = residual(trial)
            if np.linalg.norm(r_trial / (rho ** 2 + 1.0)) < norm0 or step < 1e-6:
                break
            step *= 0.5
        psi, res = trial, r_trial
        if np.max(np.abs(step * delta)) < 1e-13 * max(1.0, float(np.max(np.abs(psi)))):
            break
    return rho, psi


def _thomas(sub, dia, sup, rhs):
    n = dia.size
    c = np.empty(n - 1)
    d = np.empty(n)
    c[0] = sup[0] / dia[0]
    d[0] = rhs[0] / dia[0]
    for i in range(1, n):
        den = dia[i] - sub[i - 1] * c[i - 1]
        if i < n - 1:
            c[i] = sup[i] / den
        d[i] = (rhs[i] - sub[i - 1] * d[i - 1]) / den
    x = np.empty(n)
    x[-1] = d[-1]
    for i in range(n - 2, -1, -1):
        x[i] = d[i] - c[i] * x[i + 1]
    return x


def effective_charge(salt_molar: float, temperature_K: float = 298.15, radius_m: float = DNA_RADIUS,
                     bare_charge_per_m: float = DNA_BARE_CHARGE) -> float:
    """Stigter's effective line charge ν_eff (elementary charges per metre): the nonlinear
    Poisson–Boltzmann potential of the cylinder matched to 2 l_B ν K₀(κr) where it has fallen
    below 0.05 kT/e (the mean of ψ/(2 l_B K₀(κr)) over ρ = κr in [6, 12], where it is constant
    to 1e-4; the grid's error, O(Δs²), is about 1e-4 of ν at 10 mM to 1 M)."""
    lb = bjerrum_length(temperature_K)
    kappa = 1.0 / debye_length(salt_molar, temperature_K)
    rho, psi = _solve_pb(kappa * radius_m, lb * bare_charge_per_m)
    far = (rho >= 6.0) & (rho <= 12.0)
    nu = psi[far] / (2.0 * lb * bessel_k(0, rho[far]))
    return float(np.mean(nu))


def effective_diameter(salt_molar: float, temperature_K: float = 298.15, line_charge_per_m: float | None = None,
                       diameter_m: float = 2.0 * DNA_RADIUS, energy=None) -> float:
    """The effective hard-core diameter (metres) of two charged rods of diameter d: Stigter's
    second-virial definition averaged over isotropic crossing angles (module docstring), with
    U(r, γ) the crossing energy of two straight Debye–Hückel line charges (kT units), or
    `energy(r, sin γ)` (arrays, kT units) when given. ν defaults to `effective_charge`."""
    lb = bjerrum_length(temperature_K)
    lam = debye_length(salt_molar, temperature_K)
    nu = effective_charge(salt_molar, temperature_K) if line_charge_per_m is None else line_charge_per_m
    if energy is None:
        def energy(r, sg):
            return 2.0 * math.pi * lb * nu ** 2 * lam * np.exp(-r / lam) / sg
    # isotropic crossing angles: cos γ uniform on [0, 1] (Gauss–Legendre), ⟨sin γ⟩ = π/4
    u, wu = np.polynomial.legendre.leggauss(48)
    c = 0.5 * (u + 1.0)
    sg = np.sqrt(1.0 - c ** 2)
    r = diameter_m + lam * np.linspace(0.0, 60.0, 6001)
    wr = np.full(r.size, r[1] - r[0])
    wr[0] *= 0.5
    wr[-1] *= 0.5
    excl = np.array([(1.0 - np.exp(-energy(r, s))) @ wr for s in sg])
    return float(diameter_m + np.sum(0.5 * wu * sg * excl) / (math.pi / 4.0))


def stigter_diameter(salt_molar: float, temperature_K: float = 298.15, line_charge_per_m: float | None = None,
                     diameter_m: float = 2.0 * DNA_RADIUS) -> float:
    """Stigter's closed form d + κ⁻¹(ln x + γ_E + ln 2 − ½), x = 2π l_B ν² e^{−κd}/κ (valid for x ≫ 1)."""
    lb = bjerrum_length(temperature_K)
    lam = debye_length(salt_molar, temperature_K)
    nu = effective_charge(salt_molar, temperature_K) if line_charge_per_m is None else line_charge_per_m
    x = 2.0 * math.pi * lb * nu ** 2 * math.exp(-diameter_m / lam) * lam
    return diameter_m + lam * (math.log(x) + EULER_GAMMA + math.log(2.0) - 0.5)
