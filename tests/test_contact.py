"""Self-contact (paper section 5) and the closed-rod equilibria it makes
possible (paper section 6, Figs. 3–5).

Laws tested, each with its tolerance:
- the spatial hash finds exactly the pairs brute force finds (per node:
  count and Σ j equal) and gives the same forces and energies to 1e-12
  relative to Σ_j |f_ij| (dense random configurations up to 10⁴ nodes,
  negative and large coordinates, open and closed rods), and both agree
  with an independent NumPy evaluation of the pair law to 1e-10;
- the contact force is −∇ of the contact energy (central differences,
  1e-6 of the largest force), the pair forces are central (Σ f = 0 and
  Σ x × f = 0 to 1e-12) and vanish continuously at the cutoff;
- with contact Lk is constant (drift < 1e-6), min_distance never falls below
  0.8 × 2a and the energy never rises (beyond 1e-12 E₀) through the clover and
  plectoneme runs; without contact the clover run passes through itself and
  Lk jumps by exactly ±2;
- the shape classifier on synthetic curves (rose and looped 3/4/5-lobe
  curves, circles, ellipse, two-strand interwound curves of either hand,
  flat elongated loop);
- slow (`pytest -m slow`): the runs to rest end in a 4-lobed clover, an
  interwound plectoneme and a 3-lobed state, at rest, with the plectoneme's
  elastic energy the lowest; without contact the clover start unwinds to a
  circle with Lk changed by an even integer.
The numbers measured are in the scene files (scenes/clover.toml, …).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import taichirod as tr
from taichirod import contact
from taichirod.diagnostics import total_twist
from taichirod.shapes import classify, lobe_count, strand_half_turns
from taichirod.writhe import writhe

SCENES = Path(__file__).resolve().parents[1] / "scenes"


# --- configurations ----------------------------------------------------------

def compact_walk(n, density, seed, centre=True):
    """Unit-step random walk folded (reflected) into a cube holding `density`
    nodes per unit volume: a dense, compact, self-crossing chain."""
    rng = np.random.default_rng(seed)
    side = (n / density) ** (1.0 / 3.0)
    steps = rng.standard_normal((n, 3))
    steps /= np.linalg.norm(steps, axis=1, keepdims=True)
    x = np.cumsum(steps, axis=0) + 0.5 * side
    x = np.mod(x, 2.0 * side)
    x = side - np.abs(x - side)            # reflection keeps |step| <= 1
    return x - 0.5 * side if centre else x


def reference_contact(x, radius, strength, cutoff, excl, h=1.0, gamma=1.0, closed=True, chunk=256):
    """Independent NumPy evaluation of the force-shifted r⁻¹⁰ pair law:
    (force (N,3), half pair energies (N,), count (N,), Σ j (N,), Σ_j |f_ij| (N,))."""
    n = len(x)
    two_a = 2.0 * radius
    rc = cutoff * two_a
    uc = cutoff
    kh2 = strength / (gamma * radius ** 3) * h * h
    f = np.zeros((n, 3))
    en = np.zeros(n)
    cnt = np.zeros(n, dtype=np.int64)
    js = np.zeros(n, dtype=np.int64)
    mag = np.zeros(n)
    jj = np.arange(n)
    for s in range(0, n, chunk):
        ii = np.arange(s, min(n, s + chunk))
        r = x[ii, None, :] - x[None, :, :]
        d = np.sqrt(np.einsum("ijk,ijk->ij", r, r))
        sep = np.abs(ii[:, None] - jj[None, :])
        if closed:
            sep = np.minimum(sep, n - sep)
        m = (sep > excl) & (d < rc)
        u = np.where(m, d / two_a, 1.0)
        fm = np.where(m, kh2 / two_a * (u ** -11 - uc ** -11), 0.0)
        e = np.where(m, kh2 * (u ** -10 / 10 - uc ** -10 / 10 + (u - uc) * uc ** -11), 0.0)
        dd = np.where(m, d, 1.0)
        f[ii] = np.einsum("ij,ijk->ik", fm / dd, r)
        en[ii] = 0.5 * e.sum(axis=1)
        cnt[ii] = m.sum(axis=1)
        js[ii] = (m * jj[None, :]).sum(axis=1)
        mag[ii] = np.abs(fm).sum(axis=1)
    return f, en, cnt, js, mag


HASH_CASES = {
    # name: (positions, radius, cutoff, exclusion nodes, closed)
    "walk_1e4_closed": (lambda: compact_walk(10_000, 0.05, 0), 2.5, 1.5, 15, True),
    "walk_1e4_open_far": (lambda: compact_walk(10_000, 0.05, 1, centre=False) + 1.0e3, 2.5, 1.5, 15, False),
    "cloud_3000_wide_cutoff": (lambda: np.random.default_rng(2).uniform(-6.0, 6.0, (3000, 3)), 1.0, 2.5, 3, True),
    "one_cell_400": (lambda: np.random.default_rng(3).uniform(-0.5, 0.5, (400, 3)), 2.0, 1.2, 3, True),
}


@pytest.mark.parametrize("case", list(HASH_CASES))
def test_hash_finds_the_brute_force_pairs_and_forces(case):
    make, radius, cutoff, excl, closed = HASH_CASES[case]
    x = make()
    kw = dict(radius=radius, strength=1.0, cutoff=cutoff, exclusion_nodes=excl, closed=closed)
    hsh = contact.probe(x, use_hash=True, **kw)
    bru = contact.probe(x, use_hash=False, **kw)
    f_ref, e_ref, c_ref, j_ref, mag = reference_contact(x, radius, 1.0, cutoff, excl, closed=closed)
    # the configuration must be dense: many pairs per node, some strongly overlapping
    assert c_ref.mean() >= 10, c_ref.mean()
    assert mag.max() > 1e3 * np.median(mag[mag > 0]), "want close pairs too (a wide dynamic range)"
    # same pairs: count and Σ j per node, exactly
    np.testing.assert_array_equal(hsh["count"], bru["count"])
    np.testing.assert_array_equal(hsh["jsum"], bru["jsum"])
    np.testing.assert_array_equal(bru["count"], c_ref)
    np.testing.assert_array_equal(bru["jsum"], j_ref)
    scale = np.where(mag > 0, mag, 1.0)
    df = np.linalg.norm(hsh["force"] - bru["force"], axis=1) / scale
    assert df.max() < 1e-12, df.max()
    escale = np.maximum(np.abs(e_ref), 1e-300) + (mag == 0)
    de = np.abs(hsh["energy"] - bru["energy"]) / escale
    assert de.max() < 1e-12, de.max()
    # and the Taichi pair law is the one written down (independent NumPy evaluation)
    assert (np.linalg.norm(bru["force"] - f_ref, axis=1) / scale).max() < 1e-10
    assert (np.abs(bru["energy"] - e_ref) / escale).max() < 1e-10


def pressed_stadium(n_side=50, radius=2.5, gap=0.9, seed=0):
    """Closed polygon (unit edges) whose two long sides are pressed together
    to `gap`·2a, jittered so that no symmetry hides an index error."""
    d = gap * 2.0 * radius
    xs = np.arange(n_side) - 0.5 * (n_side - 1)
    k = max(3, int(round(math.pi * d / 2)))
    th = np.linspace(0, math.pi, k + 2)[1:-1]
    right = np.column_stack([xs[-1] + 0.5 * d * np.sin(th), 0.5 * d * np.cos(th), 0 * th])
    left = np.column_stack([xs[0] - 0.5 * d * np.sin(th), -0.5 * d * np.cos(th), 0 * th])
    top = np.column_stack([xs, np.full(n_side, 0.5 * d), np.zeros(n_side)])
    bottom = np.column_stack([xs[::-1], np.full(n_side, -0.5 * d), np.zeros(n_side)])
    x = np.vstack([top, right, bottom, left])
    return x + 0.1 * np.random.default_rng(seed).standard_normal(x.shape)


def test_contact_force_is_minus_gradient_of_contact_energy():
    x = pressed_stadium()
    kw = dict(radius=2.5, strength=1.0, cutoff=1.5, exclusion_nodes=15, closed=True)
    out = contact.probe(x, **kw)
    f = out["force"]
    assert out["count"].sum() > 100, "the sides must be in contact"
    fmax = np.abs(f).max()
    rng = np.random.default_rng(7)
    nodes = np.concatenate([np.argsort(-np.linalg.norm(f, axis=1))[:6], rng.choice(len(x), 10, replace=False)])
    eps = 1e-5
    worst = 0.0
    for i in nodes:
        for k in range(3):
            xp = x.copy()
            xm = x.copy()
            xp[i, k] += eps
            xm[i, k] -= eps
            g = (contact.probe(xp, **kw)["energy"].sum() - contact.probe(xm, **kw)["energy"].sum()) / (2 * eps)
            worst = max(worst, abs(f[i, k] + g))
    assert worst < 1e-6 * fmax, (worst, fmax)


def test_contact_forces_are_central_pair_forces():
    # action = reaction along the line of centres: Σ f = 0 and Σ x × f = 0
    x = compact_walk(2000, 0.05, 5)
    out = contact.probe(x, radius=2.5, exclusion_nodes=15)
    f = out["force"]
    total = np.abs(f).sum()
    assert np.abs(f.sum(axis=0)).max() < 1e-12 * total
    xc = x - x.mean(axis=0)
    assert np.abs(np.cross(xc, f).sum(axis=0)).max() < 1e-12 * total * np.abs(xc).max()


def test_pair_force_and_energy_vanish_continuously_at_cutoff():
    radius, cutoff = 1.0, 1.5
    rc = cutoff * 2.0 * radius
    k = 1.0 / radius ** 3

    def pair(r):
        out = contact.probe(np.array([[0.0, 0.0, 0.0], [r, 0.0, 0.0]]), radius=radius, cutoff=cutoff,
                            exclusion_nodes=0)
        return out["force"][0, 0], out["energy"].sum()

    for delta in (1e-3, 1e-5):
        fx, e = pair(rc * (1 - delta))
        # force-shifted: with r = r_c(1 − δ), F ≈ 11 k/(2a) u_c⁻¹¹ δ and U ≈ 5.5 k u_c⁻¹⁰ δ²
        assert -fx == pytest.approx(11 * k / (2 * radius) * cutoff ** -11 * delta, rel=0.02)
        assert e == pytest.approx(5.5 * k * cutoff ** -10 * delta ** 2, rel=0.02)
    fx, e = pair(rc * (1 + 1e-9))
    assert fx == 0.0 and e == 0.0
    # repulsive: the force on the first point pushes it away from the second
    fx, e = pair(2.0 * radius)
    assert fx < 0 and e > 0
    assert fx == pytest.approx(-k / (2 * radius) * (1 - cutoff ** -11), rel=1e-12)


# --- dynamics with and without contact -------------------------------------

def scene(name, **over):
    overrides = {k.replace("__", "."): v for k, v in over.items()}
    return tr.load_scene(SCENES / f"{name}.toml", overrides=overrides)


def elastic(d):
    return d["bending"] + d["twist"] + d["contact_energy"]


def sample_run(sc, t_end, every, until_rest_plus=None):
    """Run sc to t_end, recording diagnostics every `every` time units. With
    until_rest_plus = τ it stops τ after the kinetic energy first falls below
    1e-6 × the initial elastic energy (or at t_end)."""
    sim = tr.Simulation(sc)
    rows = [sim.diagnostics()]
    e_el0 = elastic(rows[0])
    t_rest = None
    k = 0
    while sim.t < t_end - 1e-9:
        k += 1
        sim.advance_to(min(t_end, every * k))
        d = sim.diagnostics()
        rows.append(d)
        if t_rest is None and d["kinetic"] < 1e-6 * e_el0:
            t_rest = d["t"]
        if until_rest_plus is not None and t_rest is not None and d["t"] >= t_rest + until_rest_plus:
            break
    cols = {key: np.array([r[key] for r in rows]) for key in rows[0]}
    return {"sim": sim, "scene": sc, "rows": rows, "cols": cols, "e_el0": e_el0, "t_rest": t_rest,
            "two_a": 2.0 * sc.contact_radius}


@pytest.fixture(scope="module", params=["clover", "plectoneme"])
def early(request):
    """The first time unit of the clover and plectoneme runs (contact starts at t ≈ 0.2)."""
    return request.param, sample_run(scene(request.param), 1.0, 0.01)


def test_link_conserved_with_contact(early):
    name, run = early
    lk = run["cols"]["Lk"]
    assert np.abs(lk - lk[0]).max() < 1e-6, (name, np.abs(lk - lk[0]).max())
    # and the run did something: twist has turned into writhe
    assert run["cols"]["Wr"][-1] > 1.5, (name, run["cols"]["Wr"][-1])


def test_contact_keeps_strands_apart(early):
    name, run = early
    md = run["cols"]["min_distance"] / run["two_a"]
    assert md.min() >= 0.8, (name, md.min())
    assert md.min() < 1.3 and run["cols"]["contact_energy"].max() > 0, "strands must actually touch"


def test_energy_never_rises_with_contact(early):
    name, run = early
    e = run["cols"]["energy"]
    rise = np.diff(e).max()
    assert rise <= 1e-12 * e[0], (name, rise)
    assert e[-1] < 0.85 * e[0]


def lk_now(sim):
    st = sim.state_dict()
    return total_twist(st["omega"], sim.h, True) + writhe(st["x"], closed=True)


def test_without_contact_strands_pass_and_link_jumps_by_two():
    # the clover start without contact: Lk changes only when the rod passes
    # through itself, and then by exactly ±2. Sampled every RK step up to the
    # first passages (t ≈ 0.2).
    sim = tr.Simulation(scene("clover", contact__enabled=False))
    lk0 = lk_now(sim)
    lks = [lk0]
    while sim.t < 0.25:
        sim.step(1)
        lks.append(lk_now(sim))
    jumps = np.diff(lks)
    big = jumps[np.abs(jumps) > 1e-3]
    assert big.size >= 1, "the rod must pass through itself"
    assert abs(abs(big[0]) - 2.0) < 1e-6, big[0]
    assert np.abs(big / 2.0 - np.round(big / 2.0)).max() * 2.0 < 1e-6, big
    assert np.abs(jumps[np.abs(jumps) <= 1e-3]).max() < 1e-6
    assert abs((lks[-1] - lk0) / 2 - round((lks[-1] - lk0) / 2)) * 2 < 1e-6


# --- the shape classifier -----------------------------------------------------

def _place(x, seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return x @ q.T + np.array([0.3, -1.2, 2.0])


def _t(n, warp=0.3):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return t + warp * np.sin(t)                       # not uniform in arclength


def rose(petals, n=400):
    t = _t(n)
    if petals % 2 == 0:
        r, th = np.cos(petals / 2 * t), t             # r = cos(kθ), k = petals/2, θ ∈ [0, 2π)
    else:
        r, th = np.cos(petals * t / 2), t / 2         # odd: r = cos(kθ), θ ∈ [0, π)
    return np.column_stack([r * np.cos(th), r * np.sin(th), 0.05 * np.sin(3 * t)])


def looped(k, a, n=400):
    """e^{it} + a e^{-i(k-1)t}: k-fold, with a small loop at each of the k tips."""
    t = _t(n)
    w = np.exp(1j * t) + a * np.exp(-1j * (k - 1) * t)
    return np.column_stack([w.real, w.imag, 0.05 * np.sin(k * t)])


def interwound(half_turns, length=2.0, rho=0.08, n_strand=260, n_cap=40, hand=1):
    """Two strands wound about the x axis (a double helix with `half_turns`
    half-turns, separation 2ρ), closed by a half-circle end loop at each end."""
    k = hand * half_turns * math.pi / length
    xs = np.linspace(-length / 2, length / 2, n_strand)
    one = np.column_stack([xs, rho * np.cos(k * xs), rho * np.sin(k * xs)])
    two = -one * np.array([-1.0, 1.0, 1.0])
    f = np.linspace(0, math.pi, n_cap + 2)[1:-1]

    def cap(xe, out):
        c, s = math.cos(k * xe), math.sin(k * xe)
        return np.column_stack([xe + out * rho * np.sin(f), out * rho * np.cos(f) * c, out * rho * np.cos(f) * s])

    return np.vstack([one, cap(length / 2, 1.0), two[::-1], cap(-length / 2, -1.0)])


SYNTHETIC = {
    # name: (curve, kind, lobes)
    "circle": (lambda: looped(2, 0.0), "circle", 0),
    "noisy_circle": (lambda: looped(2, 0.0) + 2e-3 * np.random.default_rng(1).standard_normal((400, 3)), "circle", 0),
    "ellipse": (lambda: np.column_stack([1.5 * np.cos(_t(300)), np.sin(_t(300)), 0 * _t(300)]), "lobed", 2),
    "rose_4": (lambda: rose(4), "lobed", 4),
    "rose_3": (lambda: rose(3), "lobed", 3),
    "rose_5": (lambda: rose(5), "lobed", 5),
    "looped_4": (lambda: looped(4, 0.5), "lobed", 4),
    "looped_3": (lambda: looped(3, 0.6), "lobed", 3),
    "star_4": (lambda: looped(4, 0.2), "lobed", 4),
    "interwound_right": (lambda: interwound(4, hand=1), "interwound", 2),
    "interwound_left": (lambda: interwound(4, hand=-1), "interwound", 2),
    "interwound_2": (lambda: interwound(2), "interwound", 2),
    "flat_long_loop": (lambda: interwound(0), "lobed", 2),
}


@pytest.mark.parametrize("name", list(SYNTHETIC))
@pytest.mark.parametrize("seed", [0, 1])
def test_classifier_on_synthetic_curves(name, seed):
    make, kind, lobes = SYNTHETIC[name]
    x = _place(make(), seed)
    info = classify(x)
    assert (info.kind, info.lobes) == (kind, lobes), info
    # invariant under reversal of the direction and a cyclic shift of the nodes
    y = np.roll(x[::-1], 37, axis=0)
    assert (classify(y).kind, lobe_count(y)) == (kind, lobes)


def test_classifier_half_turns_count_crossings_and_hand():
    for ht in (2, 3, 4, 6):
        for hand in (1, -1):
            x = _place(interwound(ht, hand=hand), ht)
            two, turns, sep = strand_half_turns(x)
            assert two and sep < 0.1
            # right-handed interwinding has negative writhe, and the reverse
            assert np.sign(turns) == hand == -np.sign(writhe(x, closed=True))
            # the central 80 % of the span (end loops included in it) holds this share of the helix
            share = 0.8 * (2.0 + 2 * 0.08) / 2.0
            assert turns == pytest.approx(hand * share * ht, abs=0.15), (ht, hand, turns)


def test_classifier_rejects_bad_input():
    with pytest.raises(ValueError):
        classify(np.zeros((3, 3)))
    with pytest.raises(ValueError):
        classify(np.full((10, 3), np.nan))


# --- the runs to rest (paper Figs. 3–5) -----------------------------------------

@pytest.fixture(scope="module")
def to_rest():
    """clover, plectoneme and three-lobed runs to rest (+0.5 to confirm)."""
    return {name: sample_run(scene(name), 5.0, 0.02, until_rest_plus=0.5)
            for name in ("clover", "plectoneme", "three_lobes")}


EXPECTED_SHAPE = {"clover": ("lobed", 4), "plectoneme": ("interwound", 2), "three_lobes": ("lobed", 3)}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["clover", "plectoneme", "three_lobes"])
def test_runs_end_at_rest_in_their_shapes(to_rest, name):
    run = to_rest[name]
    c = run["cols"]
    # at rest well within the paper's time scale (Figs. 4–5 end at t = 3.0 and 3.5)
    assert run["t_rest"] is not None and run["t_rest"] <= 4.0, (name, run["t_rest"])
    assert c["kinetic"][-1] < 1e-6 * run["e_el0"]
    info = classify(run["sim"].snapshot()["x"])
    assert (info.kind, info.lobes) == EXPECTED_SHAPE[name], (name, info)
    if info.interwound:
        # the hand of the interwinding matches the sign of the writhe (Wr > 0: left-handed)
        assert info.half_turns * c["Wr"][-1] < 0 and abs(info.half_turns) >= 1.5, (info, c["Wr"][-1])
    # the whole way: Lk constant, strands apart, energy never rising
    assert np.abs(c["Lk"] - c["Lk"][0]).max() < 1e-6, (name, np.abs(c["Lk"] - c["Lk"][0]).max())
    assert (c["min_distance"] / run["two_a"]).min() >= 0.8
    assert np.diff(c["energy"]).max() <= 1e-12 * c["energy"][0]


@pytest.mark.slow
def test_plectoneme_is_the_lower_energy_equilibrium(to_rest):
    e = {name: elastic(run["rows"][-1]) for name, run in to_rest.items()}
    # distinct local minima at the same Lk; the paper: plectoneme ≈ 2/3 of the clover
    assert e["plectoneme"] < e["three_lobes"] < e["clover"], e
    ratio = e["plectoneme"] / e["clover"]
    assert 0.6 < ratio < 0.9, ratio
    lk = [run["cols"]["Lk"][0] for run in to_rest.values()]
    assert max(lk) - min(lk) < 1e-3, lk


@pytest.mark.slow
def test_without_contact_the_clover_start_unwinds_through_itself():
    run = sample_run(scene("clover", contact__enabled=False), 5.0, 0.05)
    c = run["cols"]
    dlk = c["Lk"][-1] - c["Lk"][0]
    assert abs(dlk) >= 2 - 1e-6 and abs(dlk / 2 - round(dlk / 2)) * 2 < 1e-6, dlk
    # Tw = Lk is now below the Zajac threshold √3: the ring returns to a circle
    assert classify(run["sim"].snapshot()["x"]).kind == "circle"
    assert abs(c["Wr"][-1]) < 1e-3


def test_thick_rod_contact_holds_link_with_default_exclusion():
    # A thick rod (N = 64 on L = π: a = 2.5h, a/L = 0.039). The default
    # exclusion (1.6·2a of arclength, just beyond the 1.5·2a cutoff) keeps Lk to
    # 1e-6 through t = 2; with exclusion = 3.0 the same run passes through
    # itself (Lk 5 → 3 at t ≈ 1.45) inside the excluded window.
    sc = tr.load_scene(SCENES / "clover.toml", {"rod.nodes": 64, "run.t_end": 2.0,
                                                    "contact.exclusion": 1.6})
    sim = tr.Simulation(sc)
    lk0 = sim.diagnostics()["Lk"]
    for k in range(1, 21):
        sim.advance_to(0.1 * k)
        d = sim.diagnostics()
        assert abs(d["Lk"] - lk0) < 1e-6, (sim.t, d["Lk"] - lk0)
        assert d["min_distance"] > 0.8 * 2 * sc.contact_radius
