"""The thesis's SISO 3-DoF law (3.19) as a design block (`EspiSisoBlock`), and Table 4.1 as design problems.

References, independent of espijax's code:
- the law (3.19) with Table 3.3 and the thesis rules (3.26)–(3.31), written out below from the thesis
  text and evaluated in mpmath at 40 digits;
- the thesis pipeline's exact SISO loop (`espijax.exact_siso_loop`, the proof stage's transfer-function
  chain), its float certificate (`espijax.certify`) and its optimum (`espijax.optimize`).
"""

from __future__ import annotations

import math
import re
from fractions import Fraction
from pathlib import Path

import mpmath as mp
import numpy as np
import pytest

import espijax as ej

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "experiments" / "problems"
M, B, K, KV = 1.0, 0.598, 374.0, 200.0


def table_3_3(v, Kq, Km, Dq, m, s):
    """K1, K2 of Table 3.3 (thesis text), at the complex frequency s."""
    if v == 0:
        return Kq, Dq * s + Kq
    if v in (1, 2):
        m = m if v == 2 else 0
        den = m * s**2 + Dq * s + Km + Kq
        return Km * Kq / den, (Km * m * s**2 + Dq * Km * s + Km * Kq) / den
    m = m if v == 4 else 0
    return Kq, ((Km * m + Kq * m) * s**2 + (Dq * Km + Dq * Kq) * s + Km * Kq) / (m * s**2 + Dq * s + Km)


def law_3_19(v, c, s):
    """(K_v, K_y, K_τ) of u = K_v q_d - K_y q + K_τ τ_ext (3.19), (3.20), thesis text."""
    K1, K2 = table_3_3(v, c["Kq"], c["Km"], c["Dq"], c["m"], s)
    Deta = c["Deta"]
    Kv = B * K1 / K * s**2 + Deta * K1 / K * s + K1
    Ky = Deta * M / K * s**3 + B * K2 / K * s**2 + (Deta * K + Deta * K2) / K * s + K2
    return Kv, Ky, Deta / K * s


def thesis_rules(v, theta):
    """(3.26)–(3.31) in mpmath: D_η = 0.3·2√(KB), D_q = 0.7·2√(K_q M), K_m = K_V(X+1), K_q = K_V(X+1)/X."""
    X_or_Km, ratio = (mp.mpf(x) for x in theta)
    if v in (1, 2):
        Kq, Km = KV * (X_or_Km + 1) / X_or_Km, KV * (X_or_Km + 1)
    else:
        Kq, Km = mp.mpf(KV), (X_or_Km if v else mp.mpf(0))
    return {"Kq": Kq, "Km": Km, "Dq": 0.7 * 2 * mp.sqrt(Kq * M), "Deta": 0.3 * 2 * mp.sqrt(K * B),
            "m": ratio * M if v in (2, 4) else mp.mpf(0)}  # fmt: skip


def _row_at(nums, den, s):
    ev = lambda c: mp.polyval([mp.mpf(x) if isinstance(x, float) else mp.mpf(x.numerator) / x.denominator  # noqa: E731
                               for x in c], s)  # fmt: skip
    d = ev(den)
    return [ev(n) / d for n in nums]


@pytest.mark.parametrize("v", [0, 1, 2, 3, 4])
def test_the_block_is_the_law_3_19_of_table_3_3(v):
    """The block's exact row (thesis and free set) against (3.19) written out from the thesis, in mpmath:
    the inputs read q_d, -q and -τ_meas, so the row is [K_v, K_y, -K_τ]. 1e-10: the thesis rules' floats."""
    mp.mp.dps = 40
    theta = {0: (), 1: (5.4,), 2: (2.7, 0.39), 3: (1154.6,), 4: (801.6, 0.22)}[v]
    names = ej.EspiSisoBlock(v).params
    thesis = ej.EspiSisoBlock(v, "thesis")
    free_values = {k: float(x) for k, x in thesis_rules(v, theta + (1.0,) * (2 - len(theta))).items()}
    free = ej.EspiSisoBlock(v, "free")
    for block, p, c in (
        (thesis, dict(zip(names, theta, strict=True)), thesis_rules(v, theta + (1.0,) * (2 - len(theta)))),
        (free, {k: free_values[k] for k in free.params}, {k: mp.mpf(x) for k, x in free_values.items()}),
    ):
        nums, den = block.row({k: Fraction(x) for k, x in p.items()}, exact=True)
        assert len(den) == block.order + 1 and all(len(n) == block.order + 4 for n in nums)
        for w in (0.3, 17.0, 650.0):
            s = mp.mpc(0, w)
            got = _row_at(nums, den, s)
            Kv, Ky, Kt = law_3_19(v, c, s)
            for g, want in zip(got, (Kv, Ky, -Kt), strict=True):
                assert abs(g - want) <= 1e-10 * abs(want), (v, block.parameters, w)


def _mp(c):
    return mp.mpf(c.numerator) / c.denominator if isinstance(c, Fraction) else mp.mpf(c)


def _mp_poly(p):
    """An exact ascending polynomial as mpmath's descending coefficients."""
    return [_mp(c) for c in reversed(p)] or [mp.mpf(0)]


CHANNELS = (("n_q", "u"), ("tau_ext", "u"), ("tau_ext", "q"))


@pytest.mark.parametrize("v", [1, 2, 3, 4])
def test_the_exact_design_loop_is_the_thesis_siso_loop(v):
    """At random points of the thesis set: the design problem's exact loop (the proof's polynomial path)
    gives the thesis pipeline's exact SISO loop (`exact_siso_loop`): the same stability, σ̄² of the
    objective row ‖[w_N u/n_q, u/τ_ext]‖ and |Z/Z_V|² (through |q/τ_ext|² and the thesis's
    |M s² + D_V s + K_V|² = (K_V - M ω²)² + 4ζ² K_V M ω²) at every 15th thesis-grid point, to 1e-12 (the
    design plant is the flexible joint's float state space, 1/B and K/B rounded: not the thesis's
    rationals). Evaluated in mpmath at 40 digits."""
    mp.mp.dps = 40
    problem, _ = ej.read_problem(str(PROBLEMS / f"thesis_table41_espi{v}.toml"))
    rng = np.random.default_rng(v)
    block = problem.controller[0].block
    plant, ref, weight = (Fraction(M), Fraction(B), Fraction(K)), (Fraction(KV), Fraction(7, 10)), (150, 100)
    for _ in range(1):  # one random point per variant: 0.3-0.5 s each
        values = {p.name: float(np.exp(rng.uniform(*np.log(p.box)))) for p in problem.params}
        loop = ej.exact_design_loop(problem.description(), values)
        c = ej.exact_controller(v, block.free_values(values))
        thesis = ej.exact_siso_loop(v, c, plant, ref, weight)
        assert ej.is_hurwitz_exact(loop.chi) == ej.is_hurwitz_exact(thesis.characteristic)
        chi, n_u, d_u, q_t = (_mp_poly(p) for p in (loop.chi, *(loop.channel(i, o) for i, o in CHANNELS)))
        f, g, bn, bd = (_mp_poly(p) for p in (*thesis.objective, *thesis.band))
        for w in ej.THESIS_GRID[::15]:
            s, x = mp.mpc(0, w), mp.mpf(w) ** 2
            w_N = 150 / (s + 100) ** 3
            design = (abs(w_N * mp.polyval(n_u, s)) ** 2 + abs(mp.polyval(d_u, s)) ** 2) / abs(mp.polyval(chi, s)) ** 2
            assert abs(design / (mp.polyval(f, x) / mp.polyval(g, x)) - 1) < 1e-12, w
            ref2 = (KV - M * x) ** 2 + 4 * mp.mpf("0.49") * KV * M * x
            z_over_zv2 = abs(mp.polyval(chi, s)) ** 2 / (abs(mp.polyval(q_t, s)) ** 2 * ref2)
            assert abs(z_over_zv2 / (mp.polyval(bn, x) / mp.polyval(bd, x)) - 1) < 1e-12, w


def test_bad_siso_blocks_are_refused(tmp_path):
    base = (PROBLEMS / "thesis_table41_espi2.toml").read_text()
    cases = {
        'law = "siso"': ('law = "sisoo"', r"law: expected \"implemented\""),
        'set = "thesis"': ('set = "reduced"', 'parameters must be "thesis" or "free"'),
        "Kv = 200.0": ("Kv = 200.0\nvelocity_corner = 500.0", "velocity_corner: the 3-DoF law"),
    }
    for old, (new, match) in cases.items():
        path = tmp_path / "bad.toml"
        path.write_text(base.replace(old, new))
        with pytest.raises(ej.InputError, match=match):
            ej.read_problem(str(path))
    path.write_text(
        base.replace('"q", "tau_ext_measured"', '"theta", "tau_ext_measured"').replace('"n_q"', '"n_theta"')
    )
    with pytest.raises(ej.InputError, match="reads 'theta', whose relative degree from 'u' is 2: the loop is not well"):
        ej.read_problem(str(path))  # K_y's s³ on θ (relative degree 2): χ would rise above its degree
    with pytest.raises(ej.InputError, match="improper"):
        ej.EspiSisoBlock(2).realise({"X": 2.0, "m": 0.3})
    # a plant that is not the law's model exactly: M = 1.1 (its state space's K/M is rounded; float64 gave a
    # finite ‖·‖∞ = 4.10 where the proof's was ∞), and a model M = 1 on a plant M = 1.25 (a true mismatch)
    for plant_m, model_m in (("1.1", "1.1"), ("1.25", "1.0")):
        text = base.replace("M = 1.0\n", f"M = {plant_m}\n").replace("model = [1.0,", f"model = [{model_m},")
        path.write_text(text)
        with pytest.raises(
            ej.InputError, match=r"goal 'noise_disturbance' reads u/tau_ext, improper in exact arithmetic"
        ):
            ej.read_problem(str(path))
    with pytest.raises(ej.InputError, match="variant must be 0..4"):
        ej.EspiSisoBlock(5)


def test_the_proof_says_where_it_proved_the_thesis_rules():
    """The proof of a thesis-set point names the free-set values it proved the law at (the rules' floats),
    and refutes a point outside the band; a free-set problem needs no such note."""
    problem, tables = ej.read_problem(str(PROBLEMS / "thesis_table41_espi2.toml"))
    values = {"X": 2.7193532303315426, "m": 0.3909134396276584}  # README's Table 4.1 optimum
    proof = ej.prove_design(problem.description(), values)
    assert proof.stable and proof.proven
    note = next(g for g in proof.goals if g.name == "controller_values")
    c = problem.controller[0].block.free_values(values)
    assert f"Dq = {c['Dq']!r}" in note.detail and f"Deta = {c['Deta']!r}" in note.detail
    assert math.isclose(c["Deta"], 0.3 * 2 * math.sqrt(K * B), rel_tol=1e-15)
    enc = next(g.enclosure for g in proof.goals if g.name == "noise_disturbance")
    assert enc[0] <= 3.790251072523 * (1 + 1e-12) and enc[1] >= 3.790251072523 * (1 - 1e-12)
    outside = ej.prove_design(problem.description(), {"X": 2.6, "m": 0.39})  # less X: the band breaks
    assert next(g for g in outside.goals if g.name == "impedance_band").met is False
    free = dict(tables)
    free["controller"] = [dict(tables["controller"][0], set="free")]
    free["params"] = {k: {"box": [1.0, 1000.0]} for k in ("Kq", "Km", "Dq", "Deta", "m")}
    fp = ej.problem_from_dict(free)
    proof = ej.prove_design(fp.description(), c)
    assert "controller_values" not in [g.name for g in proof.goals]
    assert next(g.enclosure for g in proof.goals if g.name == "noise_disturbance") == enc


# ---- slow: the float certificate and the optimum, against the thesis pipeline's ----


@pytest.fixture(scope="module")
def espi2():
    return ej.read_problem(str(PROBLEMS / "thesis_table41_espi2.toml"))


@pytest.mark.slow
def test_the_certificate_is_the_thesis_pipelines_at_random_points(espi2):
    """ESπ2 at random points of the thesis set: `certify_design`'s objective and band excess are
    `espijax.certify`'s (the thesis pipeline) to 1e-10 (measured: 1e-15 relative on J at the optimum).
    Unmasked, u/τ_ext's cancelled top coefficient is rounding noise at about a third of such points (its
    peak then ∞): the channels' exact degrees are what makes these agree."""
    problem, _ = espi2
    thesis = ej.select(ej.make_problems([2]), 0)
    rng = np.random.default_rng(3)
    compared = 0
    for _ in range(30):
        values = {p.name: float(np.exp(rng.uniform(*np.log(p.box)))) for p in problem.params}
        design = ej.certify_design(problem, values)
        want = ej.certify(thesis, np.log([values["X"], values["m"]]), False)
        assert design["stable"] == bool(want.stable)
        if not design["stable"]:
            continue
        compared += 1
        np.testing.assert_allclose(design["objective"], float(want.hinf), rtol=1e-10)
        # the band stated on q/τ_ext against 1/(s Z_V): the same excess in dB
        np.testing.assert_allclose(
            design["goals"]["impedance_band"]["grid_excess_db"], float(want.margin_db), atol=1e-9
        )
    assert compared >= 20


def readme_optimum(v: int):
    """`espijax optimize --variant all`'s ESπv optimum as the README's first output block prints it (kept
    exact by the README tests): its parameters by the problem file's names (m/M is m: M = 1) and the proof's
    enclosure of J (12 digits)."""
    block = (ROOT / "README.md").read_text().split("```\nproblem: plant M=1", 1)[1].split("```", 1)[0]
    head = re.search(rf"ESπ{v}: certified optimum  (\S+) = (\S+)(?:  (\S+) = (\S+))?\n", block)
    names = [head[1]] + ([head[3]] if head[3] else [])
    values = {("m" if k == "m/M" else k): float(x) for k, x in zip(names, head.groups()[1::2], strict=False)}
    enclosure = re.search(rf"ESπ{v} optimum: stable, ‖·‖∞ ∈ \[(\S+), (\S+)\]", block)
    return values, (float(enclosure[1]), float(enclosure[2]))


@pytest.mark.slow
@pytest.mark.parametrize("v", [1, 2, 3, 4])
def test_table_4_1_as_design_problems_reaches_the_thesis_optima(v):
    """`tune` of thesis_table41_espiv.toml (the [tune] table: 16 starts, 120 steps, the active-set polish) reaches
    the thesis pipeline's certified optimum (`espijax optimize --variant v`, as the README prints it): J within
    1e-8 relative of its proven enclosure, the parameters to 1e-6 (measured: J 6e-10 below the enclosure at
    most, the parameters 3e-9), and the proof proves it. For ESπ2 the poll alone stalls at J = 3.79196 (4.5e-4
    above)."""
    problem, tables = ej.read_problem(str(PROBLEMS / f"thesis_table41_espi{v}.toml"))
    want, (lo_t, hi_t) = readme_optimum(v)
    result = ej.tune(problem, **ej.tune_options(tables))
    assert result.certified and result.local_check.verified
    assert lo_t * (1 - 1e-8) <= result.objective <= hi_t * (1 + 1e-8)
    assert set(result.values) == set(want)
    np.testing.assert_allclose([result.values[k] for k in want], list(want.values()), rtol=1e-6)
    proof = ej.prove_design(problem.description(), result.values)
    assert proof.proven
    lo, hi = next(g.enclosure for g in proof.goals if g.name == "noise_disturbance")
    assert lo * (1 - 1e-12) <= result.objective <= hi * (1 + 1e-12)


def test_the_tune_table_turns_the_active_set_polish_on():
    _, tables = ej.read_problem(str(PROBLEMS / "thesis_table41_espi2.toml"))
    assert ej.tune_options(tables) == {"starts": 16, "seed": 0, "steps": 120, "active_set": True}
    with pytest.raises(ej.InputError, match=r"tune\.active_set: expected true or false"):
        ej.tune_options(dict(tables, tune={"active_set": "yes"}))
