"""General design problems (espijax.design): channels, goals, certificate, proof and tuning.

The reference for every channel is an independent 50-digit evaluation: the plant's
``C (sI - A)^-1 B + D`` by mpmath's LU at s = jω (no polynomials), each block's transfer
function from its own coefficients at s, and the loop's signal equations solved as a linear
system. Nothing of espijax's polynomial algebra, Faddeev–LeVerrier or interconnection is used.
"""

from __future__ import annotations

import math
from fractions import Fraction

import jax
import jax.numpy as jnp
import mpmath as mp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import espijax as ej

mp.mp.dps = 50
OMEGAS = (0.05, 1.0, 7.3, 31.6, 250.0, 4000.0)
W_N = ([150.0], [1.0, 300.0, 3e4, 1e6])  # 150/(s + 100)^3, the thesis's noise weight (3.32)


def _ref_band(M=1.0, Kv=200.0, zeta=0.7):
    return ([1.0], [M, 2 * zeta * math.sqrt(Kv * M), Kv])  # compliance 1/(M s² + D_V s + K_V)


def _three_mass():
    return ej.mass_chain([0.6, 0.3, 1.0], [374.0, 800.0], [0.5, 0.2])


#: (name, problem, parameter values): one registry for the channel, certificate and proof tests
def _registry():
    grid = np.logspace(-1, 3, 25)
    joint = ej.flexible_joint(dK=0.8, dtheta=0.3, dq=0.05)
    pid = (
        ej.Param("kp", (20, 2000)),
        ej.Param("ki", (1, 2000)),
        ej.Param("kd", (1, 100)),
        ej.Param("tf", (1e-4, 1e-2)),
    )
    cases = [
        (
            "motor PID, damped joint",
            ej.DesignProblem(
                joint,
                (ej.Feedback(ej.PID(), measure="theta"),),
                pid,
                (
                    ej.PeakGain((("n_theta", "u"), ("tau_ext", "u")), weights=(W_N, None)),
                    ej.Band(("tau_ext", "q"), _ref_band(), grid=grid, interval=(0.1, 1000.0)),
                    ej.SensitivityPeak(2.0),
                    ej.DecayRate(0.01),
                ),
            ),
            {"kp": 154.1, "ki": 3.68, "kd": 26.05, "tf": 0.00268},
        ),
        (
            "link PD + motor gain + torque sensor (3 measurements)",
            ej.DesignProblem(
                joint,
                (
                    ej.Feedback(ej.PID(ki=None), measure="q"),
                    ej.Feedback(ej.Gain("kth"), measure="dtheta_dt", reference=False),
                    ej.Feedback(ej.Gain("ktau"), measure="tau", reference=False),
                ),
                (ej.Param("kp"), ej.Param("kd"), ej.Param("tf"), ej.Param("kth"), ej.Param("ktau", fixed=0.5)),
                (ej.PeakGain((("n_q", "u"), ("n_tau", "u"), ("tau_ext", "u")), weights=(W_N, W_N, None)),),
            ),
            {"kp": 60.0, "kd": 8.0, "tf": 0.002, "kth": 5.0},
        ),
        (
            "accelerometer feedback (feedthrough from tau_ext)",
            ej.DesignProblem(
                joint,
                (
                    ej.Feedback(ej.LeadLag(), measure="theta"),
                    ej.Feedback(ej.Gain("ka"), measure="ddq", reference=False),
                ),
                (ej.Param("k"), ej.Param("z"), ej.Param("p"), ej.Param("ka", box=(-1, 1), log=False)),
                (ej.PeakGain((("n_ddq", "u"), ("tau_ext", "u"))), ej.ComplementaryPeak(6.0)),
            ),
            {"k": 80.0, "z": 5.0, "p": 60.0, "ka": -0.2},
        ),
        (
            "three-mass chain, fixed-order controller",
            ej.DesignProblem(
                _three_mass(),
                (ej.Feedback(ej.TransferFunctionBlock(2), measure="q1"),),
                tuple(ej.Param(n) for n in ("b0", "b1", "b2", "a0", "a1")),
                (
                    ej.PeakGain((("tau_ext", "q3"),)),
                    ej.Band(
                        ("tau_ext", "q3"),
                        _ref_band(1.9),
                        grid=grid,
                        lower=-20.0,
                        upper=np.round(np.linspace(20, 10, 25), 1),
                    ),
                ),
            ),
            {"b0": 20.0, "b1": 30.0, "b2": 4.0, "a0": 500.0, "a1": 40.0},
        ),
        (
            "ESπ2 as implemented: observer, velocity filter (a block of two inputs)",
            ej.DesignProblem(
                joint,
                (
                    ej.Feedback(
                        ej.EspiBlock(2, velocity_corner=500.0, observer_gain=100.0), ("q", "theta"), (False, False)
                    ),
                ),
                tuple(ej.Param(k) for k in ("Kq", "Km", "Dq", "Deta", "m")),
                (ej.PeakGain((("n_q", "u"), ("n_theta", "u"), ("tau_ext", "u")), weights=(W_N, W_N, None)),),
            ),
            {"Kq": 220.0, "Km": 2200.0, "Dq": 30.0, "Deta": 8.9, "m": 0.1},
        ),
        (
            "rigid joint, user rational block",
            ej.DesignProblem(
                ej.rigid_joint(1.598, 0.1),
                (
                    ej.Feedback(
                        ej.RationalBlock(
                            ("w", "z"), 1, lambda p: ([2 * p["w"] * p["z"], p["w"] * p["w"]], [p["w"] / 50, 1])
                        ),
                        measure="q",
                    ),
                ),  # noqa: E501
                (ej.Param("w", (1, 100)), ej.Param("z", (0.1, 2))),
                (ej.PeakGain((("tau_ext", "u"),)), ej.PoleDamping(0.3)),
            ),
            {"w": 12.0, "z": 0.7},
        ),
    ]
    return cases


REGISTRY = _registry()
IDS = [c[0] for c in REGISTRY]
#: the cases the default suite runs through the costly checks (each case compiles its own programs); the
#: slow set runs the rest (the suite's 3-minute budget; CI runs both)
#: (the motor PID runs through the margins test in the default suite)
DEFAULT_CASES = ("ESπ2 as implemented: observer, velocity filter (a block of two inputs)",)


def cases(*names):
    """The registry as pytest params: the named cases (default `DEFAULT_CASES`) in the default suite, the
    others marked slow."""
    keep = names or DEFAULT_CASES
    return [pytest.param(c, id=c[0], marks=() if c[0] in keep else pytest.mark.slow) for c in REGISTRY]


def _mp_matrix(a):
    return mp.matrix([[mp.mpf(float(x)) for x in row] for row in np.atleast_2d(a)]) if np.size(a) else None


def reference_channels(problem: ej.DesignProblem, values: dict, omega: float) -> dict:
    """{(input, signal): complex} at s = jω, 50 digits, from the loop's equations (module docstring)."""
    s = mp.mpc(0, omega)
    plant, st_ = problem.plant, problem.structure
    n, m = plant.order, len(plant.inputs)
    A, B, C, D = (_mp_matrix(getattr(plant, k)) for k in "ABCD")
    G = mp.matrix(len(plant.outputs), m)
    if n:
        for j in range(m):  # mpmath's LU solves one right-hand side at a time
            x = mp.lu_solve(s * mp.eye(n) - A, B.column(j))
            for i in range(len(plant.outputs)):
                G[i, j] = sum(C[i, k] * x[k] for k in range(n))
    G = G + D
    # each block's coefficients in exact arithmetic (ESπ's law by the proof stage's equations), then 50 digits
    theta = {k: Fraction(v) for k, v in problem.theta(values).items()}
    big = lambda x: mp.mpf(Fraction(x).numerator) / Fraction(x).denominator  # noqa: E731
    blocks = []
    for f in problem.controller:
        nums, den = f.block.row(theta, exact=True)
        d = mp.polyval([big(x) for x in den], s)
        for num, (meas, ref) in zip(nums, f.reads, strict=True):
            blocks.append((mp.polyval([big(x) for x in num], s) / d, meas, ref))
    iu = plant.inputs.index(st_.actuator)
    out = {}
    for inp in st_.inputs:
        # unknowns: y (all outputs) and u; y = G_w w + G_u (u + d_u); u = Σ K_b (ρ_b r - y_b - n_b)
        p = len(plant.outputs)
        Msys = mp.zeros(p + 1, p + 1)
        rhs = mp.zeros(p + 1, 1)
        for i in range(p):
            Msys[i, i] = 1
            Msys[i, p] = -G[i, iu]
            if inp in plant.inputs:
                rhs[i] = G[i, plant.inputs.index(inp)]
            if inp == "d_u":
                rhs[i] = G[i, iu]
        Msys[p, p] = 1
        for K, meas, ref in blocks:
            if meas is not None:
                Msys[p, plant.outputs.index(meas)] += K
                if inp == f"n_{meas}":
                    rhs[p] -= K
            if ref and inp == "r":
                rhs[p] += K
        x = mp.lu_solve(Msys, rhs)
        for i, name in enumerate(plant.outputs):
            out[(inp, name)] = complex(x[i])
        out[(inp, "u")] = complex(x[p])
        out[(inp, "u_plant")] = complex(x[p] + (1 if inp == "d_u" else 0))
    return out


@pytest.mark.parametrize("case", cases())
def test_channels_equal_the_50_digit_loop_equations(case):
    name, problem, values = case
    loop = ej.design_loop(problem, values)
    st_ = problem.structure
    refs = [reference_channels(problem, values, omega) for omega in OMEGAS]
    # every channel at every frequency in one evaluation (numerators stacked as a row over χ)
    pairs = list(refs[0])
    rows = np.stack([np.asarray(loop.channel(st_, inp, sig).num) for inp, sig in pairs])
    got = ej.freqresp(ej.Rational(rows, loop.chi), np.asarray(OMEGAS))  # (channels, ω)
    for k, ref in enumerate(refs):
        big = max(abs(v) for v in ref.values())
        for c, pair in enumerate(pairs):
            h = ref[pair]
            # 1e-9 relative to the channel's scale: the float polynomials are each rounded once from exact
            # ones, then multiplied (a few ulps a product) and evaluated in the scaled variable
            assert abs(got[c, k] - h) <= 1e-9 * abs(h) + 1e-14 * big, (name, pair, OMEGAS[k])


@pytest.mark.parametrize("case", REGISTRY, ids=IDS)
def test_exact_loop_is_the_float_loop(case):
    """The proof's state-space loop over Q (Faddeev–LeVerrier) and the float polynomial loop are two
    constructions; they agree channel by channel up to χ's scale (the float χ is not monic)."""
    name, problem, values = case
    loop = ej.design_loop(problem, values)
    exact = ej.exact_design_loop(problem.description(), problem.theta(values))
    chi_f = np.asarray(loop.chi)
    chi_e = np.array([float(c) for c in exact.chi] + [0.0] * (chi_f.size - len(exact.chi)))
    scale = chi_f[len(exact.chi) - 1]
    np.testing.assert_allclose(chi_f / scale, chi_e, rtol=1e-12, atol=1e-12 * np.max(np.abs(chi_e)), err_msg=name)
    for i, sig in enumerate(problem.structure.signals):
        for j, inp in enumerate(problem.structure.inputs):
            ne = np.array([float(c) for c in exact.channel(inp, sig)] + [0.0] * chi_f.size)[: chi_f.size]
            nf = np.asarray(loop.numerators[i, j]) / scale
            np.testing.assert_allclose(
                nf, ne, rtol=1e-10, atol=1e-10 * (np.max(np.abs(ne)) + 1e-300), err_msg=f"{name} {inp}->{sig}"
            )


@pytest.mark.parametrize("case", cases())
def test_certificate_against_proof_and_dense_samples(case):
    """Every certified figure agrees with the exact proof, and no 50-digit sample exceeds a peak."""
    name, problem, values = case
    cert = ej.certify_design(problem, values)
    proof = ej.prove_design(problem.description(), cert["values"])
    assert proof.stable == cert["stable"], name
    by_name = {g.name: g for g in proof.goals}
    for goal in problem.goals:
        fig, pg = cert["goals"][goal.name], by_name[goal.name]
        if pg.enclosure is not None and cert["stable"]:
            lo, hi = pg.enclosure
            assert lo * (1 - 1e-12) <= fig["value"] <= hi * (1 + 1e-12), (name, goal.name, fig, pg)
        if pg.provable and pg.met is not None and fig["met"] is not None:
            assert pg.met == fig["met"], (name, goal.name, fig, pg)
    # sampled peaks from the independent reference never exceed the certified ‖·‖∞
    soft = [g for g in problem.goals if isinstance(g, ej.PeakGain) and not g.hard]
    if cert["stable"]:
        for g in soft:
            for omega in np.logspace(-2, 4, 13):
                ref = reference_channels(problem, values, omega)
                gain2 = 0.0
                for (inp, sig), w in zip(g.channels, g.weights, strict=True):
                    h = ref[(inp, sig)]
                    if w is not None:
                        s = 1j * omega
                        h *= np.polyval(w.num, s) / np.polyval(w.den, s)
                    gain2 += abs(h) ** 2
                assert math.sqrt(gain2) <= cert["goals"][g.name]["value"] * (1 + 1e-9), (name, omega)


@pytest.mark.slow  # its 5-state plant's certificate and loop programs are its own: ~16 s
def test_a_hidden_unstable_mode_fails_stability():
    """An unstable plant mode that no channel shows (uncontrollable and unobservable) is in χ. The clean
    problem is the registry's motor PID (its programs are shared with the other tests of that case)."""
    _, clean, values = REGISTRY[0]
    joint = clean.plant
    A = np.zeros((5, 5))
    A[:4, :4] = joint.A
    A[4, 4] = 0.5  # x5' = 0.5 x5: reaches no output, driven by no input
    plant = ej.state_space(A, np.vstack([joint.B, [[0, 0]]]), np.hstack([joint.C, np.zeros((joint.C.shape[0], 1))]), joint.D,
                           joint.inputs, joint.outputs)  # fmt: skip
    hidden = ej.DesignProblem(plant, clean.controller, clean.params, (ej.PeakGain((("tau_ext", "u"),)),))
    assert ej.certify_design(clean, values)["certified"]
    cert = ej.certify_design(hidden, values)
    assert not cert["stable"] and not cert["certified"]
    assert not ej.prove_design(hidden.description(), values).stable
    # the channel itself is the clean loop's: the mode cancels in every transfer function
    h1 = ej.freqresp(ej.design_loop(hidden, values).channel(hidden.structure, "tau_ext", "u"), np.array([3.0]))
    h0 = ej.freqresp(ej.design_loop(clean, values).channel(clean.structure, "tau_ext", "u"), np.array([3.0]))
    np.testing.assert_allclose(h1, h0, rtol=1e-10)


def test_proof_refutes_tampered_descriptions():
    name, problem, values = REGISTRY[0]
    desc = problem.description()
    cert = ej.certify_design(problem, values)
    assert cert["certified"] and ej.prove_design(desc, cert["values"]).proven
    # a band whose upper bound sits below the loop's level at one grid point
    level = cert["goals"]["band"]["grid_excess_db"] + 6.0  # the largest |dB| on the grid
    # each tampered description keeps only the goal it tampers with (the others are proven above): one proof each
    # ±(level − 0.01) dB: the worst grid point is outside on whichever side it lies
    b = round(level - 0.01, 3)
    tight = dict(desc, goals=[dict(g, upper=[b] * len(g["upper"]), lower=[-b] * len(g["lower"]), interval=None)
                              for g in desc["goals"] if g["kind"] == "band"])  # fmt: skip
    band = {g.name: g for g in ej.prove_design(tight, cert["values"]).goals}["band"]
    assert band.met is False
    # a destabilised plant: the spring's sign flipped in A
    plant = dict(desc["plant"], A=[list(r) for r in desc["plant"]["A"]])
    plant["A"][1][0] = -plant["A"][1][0]
    assert not ej.prove_design(dict(desc, plant=plant, goals=[]), cert["values"]).stable
    # an M_S bound below the loop's peak
    ms = cert["goals"]["M_S"]["value"]
    low = dict(desc, goals=[dict(g, bound_db=round(20 * math.log10(ms) - 0.01, 3)) for g in desc["goals"]
                            if g["name"] == "M_S"])  # fmt: skip
    assert {g.name: g for g in ej.prove_design(low, cert["values"]).goals}["M_S"].met is False


@pytest.mark.slow  # three compiled programs of the surrogate (about 10 s)
def test_surrogate_vmapped_equals_looped_and_gradient_matches_differences():
    name, problem, values = REGISTRY[0]
    z0 = problem.decision(values)
    zs = z0 + np.linspace(-0.05, 0.05, 3)[:, None] * np.array([1.0, -0.5, 0.3, 0.2])
    f = jax.jit(lambda z: ej.design_surrogate(problem, z))
    batched = np.asarray(jax.jit(jax.vmap(lambda z: ej.design_surrogate(problem, z)))(jnp.asarray(zs)))
    looped = np.array([float(f(jnp.asarray(z))) for z in zs])
    np.testing.assert_allclose(batched, looped, rtol=1e-12)  # one program batched: the same operations
    g = np.asarray(jax.jit(jax.grad(lambda z: ej.design_surrogate(problem, z)))(jnp.asarray(z0)))
    h = 1e-5
    fd = np.array(
        [(float(f(jnp.asarray(z0 + h * e))) - float(f(jnp.asarray(z0 - h * e)))) / (2 * h) for e in np.eye(4)]
    )
    # central differences: O(h²) truncation and ~1e-16/h rounding on a surrogate of order 1
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-7)


@pytest.mark.slow
def test_tune_returns_a_proven_certified_point():
    """A small problem end to end: the tuned point is certified, and the exact proof agrees."""
    plant = ej.rigid_joint(1.598, 0.1)
    problem = ej.DesignProblem(
        plant,
        (ej.Feedback(ej.PID(ki=None), measure="q"),),
        (ej.Param("kp", (10, 1000)), ej.Param("kd", (1, 100)), ej.Param("tf", fixed=0.002)),
        (
            ej.PeakGain((("n_q", "u"), ("tau_ext", "u")), weights=(W_N, None)),
            ej.Band(("tau_ext", "q"), _ref_band(1.598), grid=np.logspace(-1, 2, 30)),
            ej.SensitivityPeak(3.0),
        ),
    )
    res = ej.tune(problem, starts=8, steps=150)
    assert res.certified and res.certified_starts >= 1
    again = ej.certify_design(problem, res.values)  # the printed values give the same certified point
    assert again == res.certificate
    proof = ej.prove_design(problem.description(), res.values)
    assert proof.proven
    assert proof.goals[0].enclosure[0] <= res.objective * (1 + 1e-12)


@pytest.mark.slow
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    masses=st.lists(st.floats(0.2, 3.0), min_size=1, max_size=3),
    kp=st.floats(5.0, 300.0),
    kd=st.floats(1.0, 40.0),
    data=st.data(),
)
def test_random_chains_certified_goals_hold_at_60_digits(masses, kp, kd, data):
    """Random chains under a motor-side PD: where the certificate says a goal holds, 60-digit
    evaluation at every band grid point and the exact proof agree."""
    springs = [data.draw(st.floats(50.0, 800.0)) for _ in masses[1:]]
    plant = ej.mass_chain(masses, springs, [1.0] * len(springs))
    last = f"q{len(masses)}"
    grid = np.logspace(-1, 2, 12)
    problem = ej.DesignProblem(
        plant,
        (ej.Feedback(ej.PID(ki=None), measure="q1"),),
        (ej.Param("kp"), ej.Param("kd"), ej.Param("tf", fixed=0.005)),
        (
            ej.PeakGain((("tau_ext", "u"),)),
            ej.Band(("tau_ext", last), _ref_band(sum(masses)), grid=grid, lower=-30, upper=30),
        ),
    )
    values = {"kp": kp, "kd": kd}
    cert = ej.certify_design(problem, values)
    proof = ej.prove_design(problem.description(), problem.theta(values))
    assert proof.stable == cert["stable"]
    if not cert["certified"]:
        return
    with mp.workdps(60):
        for omega in grid:
            h = reference_channels(problem, values, float(omega))[("tau_ext", last)]
            s = 1j * omega
            rv = 1 / abs(np.polyval([sum(masses), 2 * 0.7 * math.sqrt(200 * sum(masses)), 200.0], s))
            level = 20 * math.log10(abs(h) / rv)
            assert -30 <= level <= 30
    assert {g.name: g for g in proof.goals}["band"].met is True


@pytest.mark.parametrize(
    "make, match",
    [
        (
            lambda: ej.DesignProblem(ej.rigid_joint(), (ej.Feedback(ej.Gain(), measure="x"),), (ej.Param("k"),), ()),
            "output 'x'",
        ),
        (
            lambda: ej.DesignProblem(
                ej.rigid_joint(), (ej.Feedback(ej.Gain(), measure="q"),), (), (ej.PeakGain((("r", "u"),)),)
            ),
            "not declared",
        ),
        (
            lambda: ej.DesignProblem(ej.rigid_joint(), (ej.Feedback(ej.Gain(), measure="q"),), (ej.Param("k"),), ()),
            "soft PeakGain",
        ),
        (
            lambda: ej.DesignProblem(
                ej.rigid_joint(),
                (ej.Feedback(ej.Gain(), measure="q"),),
                (ej.Param("k"),),
                (ej.PeakGain((("w", "u"),)),),
            ),
            "input 'w'",
        ),
        (lambda: ej.PeakGain((("r", "u"),), weights=(([1, 0, 0], [1, 1]),)), "improper"),
        (lambda: ej.PeakGain((("r", "u"),), weights=(([1], [1, -1]),)), "stable weight"),
        (lambda: ej.Band(("r", "u"), ([1], [1]), grid=[1.0, -2.0]), "grid"),
        (lambda: ej.Band(("r", "u"), ([1], [1]), grid=[1.0, 2.0], lower=3, upper=1), "lower < upper"),
        (lambda: ej.Band(("r", "u"), ([1], [1]), grid=[1.0, 2.0], upper=[1 / 3, 1]), "more than 3 decimals"),
        (lambda: ej.Param("k", (0, 1)), "positive"),
        (lambda: ej.mass_chain([1, 2], []), "N - 1 springs"),
        (lambda: ej.flexible_joint(M=-1), "plant M"),
        (lambda: ej.state_space(np.eye(13), np.zeros((13, 1)), np.zeros((1, 13)), [[0]], ["u"], ["y"]), "at most 12"),
        (lambda: ej.transfer_function([1, 0, 0], [1, 1]), "improper"),
    ],
)
def test_bad_input_is_refused_with_its_name(make, match):
    with pytest.raises(ej.InputError, match=match):
        make()


def test_values_are_checked():
    name, problem, values = REGISTRY[0]
    with pytest.raises(ej.InputError, match="unknown parameter"):
        ej.certify_design(problem, values | {"zeta": 0.9})
    with pytest.raises(ej.InputError, match="kp is missing"):
        ej.certify_design(problem, {k: v for k, v in values.items() if k != "kp"})
    with pytest.raises(ej.InputError, match="positive"):
        ej.certify_design(problem, values | {"kp": -1.0})


def test_as_lti_takes_duck_typed_systems():
    class SS:  # python-control's and scipy's state spaces expose A, B, C, D
        A, B, C, D = ej.flexible_joint().A, ej.flexible_joint().B, ej.flexible_joint().C, ej.flexible_joint().D

    class TF:  # python-control's SISO TransferFunction: num/den as [[array]]
        num, den = [[np.array([374.0])]], [[np.array([0.598, 0.0, 374 * 1.598, 0.0, 0.0])]]

    lti = ej.as_lti(SS(), inputs=("u", "tau_ext"), outputs=ej.flexible_joint().outputs)
    np.testing.assert_array_equal(lti.A, ej.flexible_joint().A)
    tf = ej.as_lti(TF())
    assert tf.order == 4 and tf.inputs == ("u",) and tf.outputs == ("y",)
    # G(jω) of the realisation equals the polynomial ratio
    s = 2.0j
    g = (tf.C @ np.linalg.solve(s * np.eye(4) - tf.A, tf.B) + tf.D)[0, 0]
    np.testing.assert_allclose(g, 374.0 / np.polyval([0.598, 0.0, 374 * 1.598, 0.0, 0.0], s), rtol=1e-12)


ESPI_SENSORS = {
    "torque sensor": {"velocity_corner": 500.0, "derivative_corner": 400.0},
    "observer": {"velocity_corner": 500.0, "derivative_corner": 400.0, "observer_gain": 100.0},
}


@pytest.mark.parametrize(
    "variant, sensing",
    [
        pytest.param(
            v, k, marks=() if (v, k) in {(2, "observer"), (4, "torque sensor"), (0, "observer")} else pytest.mark.slow
        )
        for v in range(5)
        for k in ESPI_SENSORS
    ],
)
def test_espi_block_is_the_miso_loop(variant, sensing):
    """ESπ as a design block gives the MISO noise model's channels (`espijax.miso_loop`, tested against
    an independent 5×5 solve), and its exact realisation the same loop as its float one."""
    sens = ESPI_SENSORS[sensing]
    block = ej.EspiBlock(variant, **sens)
    reads = ("q", "theta") if block.inputs == 2 else ("q", "theta", "tau_ext_measured")
    problem = ej.DesignProblem(
        ej.flexible_joint(dK=0.8, dtheta=0.3, dq=0.05),
        (ej.Feedback(block, reads, (False,) * block.inputs),),
        tuple(ej.Param(k) for k in block.params),
        (ej.PeakGain((("tau_ext", "u"),)),),
    )
    c = {"Kq": 220.0, "Km": 2200.0, "Dq": 30.0, "Deta": 8.9, "m": 0.1}
    values = {k: c[k] for k in block.params}
    loop = ej.design_loop(problem, values)
    used = ej.Controller(c["Kq"], c["Km"] if variant else 0.0, c["Dq"], c["Deta"], c["m"] if variant in (2, 4) else 0.0)
    sensors = ej.Sensors(sens.get("observer_gain"), sens["derivative_corner"], sens["velocity_corner"])
    ml = ej.miso_loop(variant, used, ej.Plant(1.0, 0.598, 374.0, 0.8, 0.3, 0.05), sensors)
    w = np.array([0.3, 3.0, 30.0, 300.0, 3000.0])
    pairs = {
        ("n_q", "u"): ml.u_nq,
        ("n_theta", "u"): ml.u_ntheta,
        ("tau_ext", "u"): ml.u_tau,
        ("tau_ext", "q"): ml.q_tau,
    }
    for (inp, sig), num in pairs.items():
        got = ej.freqresp(loop.channel(problem.structure, inp, sig), w)
        want = ej.freqresp(ej.Rational(num, ml.chi), w)
        # two polynomial constructions of one loop, each rounded a few times: 1e-12 of the value
        np.testing.assert_allclose(got, want, rtol=1e-12, err_msg=f"{inp}->{sig}")
    exact = ej.exact_design_loop(problem.description(), problem.theta(values))
    chi_f = np.asarray(loop.chi)
    chi_e = np.array([float(x) for x in exact.chi])
    np.testing.assert_allclose(
        chi_f[: chi_e.size] / chi_f[chi_e.size - 1], chi_e, rtol=1e-11, atol=1e-11 * np.abs(chi_e).max()
    )


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"variant": 2, "velocity_corner": None}, "velocity_corner"),
        ({"variant": 0, "velocity_corner": 500.0}, "derivative_corner"),
        ({"variant": 5, "velocity_corner": 500.0}, "0..4"),
        ({"variant": 2, "velocity_corner": -1.0}, "velocity_corner"),
    ],
)
def test_espi_block_refuses_an_improper_or_bad_law(kwargs, match):
    with pytest.raises(ej.InputError, match=match):
        ej.EspiBlock(**kwargs)


def _robust(springs):
    """A PID problem on a set of springs (the first the design plant), with a ±7 dB and a ±5.3 dB band,
    and the same problem on each plant alone (at the test's point the levels are 5.56, 6.22 and 5.13 dB
    for K = 374, 300, 450: the tight band holds on the last plant only)."""
    joint = dict(dK=0.8, dtheta=0.3, dq=0.05)
    plants = [ej.flexible_joint(K=k, **joint) for k in springs]
    grid = np.logspace(-1, 3, 25)
    goals = (
        ej.PeakGain((("n_theta", "u"), ("tau_ext", "u")), weights=(W_N, None)),
        ej.Band(("tau_ext", "q"), _ref_band(), grid=grid, lower=-7.0, upper=7.0),
        ej.Band(("tau_ext", "q"), _ref_band(), grid=grid, lower=-5.3, upper=5.3, name="tight"),
        ej.SensitivityPeak(2.0),
    )
    ctrl = (ej.Feedback(ej.PID(), measure="theta"),)
    pid = tuple(ej.Param(n) for n in ("kp", "ki", "kd", "tf"))
    return ej.DesignProblem(plants[0], ctrl, pid, goals, plants=tuple(plants[1:])), [
        ej.DesignProblem(p, ctrl, pid, goals) for p in plants
    ]


@pytest.mark.slow  # 4 problems, each its own programs: 13 s
def test_a_plant_set_is_its_worst_plant_certified_and_proven():
    """Robust goals on a plant set equal the worst of the single-plant problems at the same point, in
    the certificate and in the proof; a goal missed on one plant is missed by the set."""
    values = {"kp": 147.371, "ki": 3.68447, "kd": 25.416, "tf": 0.00290182}
    robust, singles = _robust([374.0, 300.0, 450.0])
    cert = ej.certify_design(robust, values)
    each = [ej.certify_design(p, values) for p in singles]
    # the set's program batches the plants (one vmapped evaluation): a plant's figures may round in another
    # order than alone, a few ulps
    for name in ("peak", "M_S"):
        np.testing.assert_allclose(
            cert["goals"][name]["value"], max(c["goals"][name]["value"] for c in each), rtol=1e-14
        )
        np.testing.assert_allclose(
            cert["goals"][name]["per_plant"], [c["goals"][name]["value"] for c in each], rtol=1e-14
        )
    for band in ("band", "tight"):
        worst_band = max(c["goals"][band]["grid_excess_db"] for c in each)
        np.testing.assert_allclose(cert["goals"][band]["grid_excess_db"], worst_band, rtol=1e-12)
    # the ±5.3 dB band holds on some plants of the set, not on all: the set misses it
    met = [c["goals"]["tight"]["met"] for c in each]
    assert any(met) and not all(met) and cert["goals"]["tight"]["met"] is False
    assert cert["goals"]["band"]["met"] and not cert["certified"]
    proof = ej.prove_design(robust.description(), values)
    singles_proof = [ej.prove_design(p.description(), values) for p in singles]
    lo = max(p.goals[0].enclosure[0] for p in singles_proof)  # exact: the worst plant's bound, bit for bit
    by_name = {g.name: g for g in proof.goals}
    assert proof.goals[0].enclosure[0] == lo and proof.stable and by_name["band"].met is True
    refuted = [i for i, p in enumerate(singles_proof) if {g.name: g for g in p.goals}["tight"].met is False]
    assert by_name["tight"].met is False and by_name["tight"].detail.startswith(f"plant {refuted[0]}: ")


def test_a_plant_set_must_share_the_plant_s_signals():
    with pytest.raises(ej.InputError, match="inputs and outputs"):
        ej.DesignProblem(
            ej.flexible_joint(),
            (ej.Feedback(ej.Gain(), measure="q"),),
            (ej.Param("k"),),
            (ej.PeakGain((("tau_ext", "u"),)),),
            plants=(ej.rigid_joint(),),
        )


def _loop_gain(problem, values):
    """``ω -> L(jω)`` at the actuator, 30 digits, from the plant's ``C (sI - A)^-1 b_u + d_u`` (mpmath's LU) and
    the blocks' own transfer functions: ``L = Σ_b Σ_i K_bi(jω) G_{y_bi, u}(jω)`` (S = 1/(1 + L)). The matrices
    and the blocks' coefficients are converted once; each ω is one LU solve."""
    with mp.workdps(30):
        plant = problem.plant
        iu = plant.inputs.index(problem.structure.actuator)
        A, C = _mp_matrix(plant.A), _mp_matrix(plant.C)
        b = _mp_matrix(plant.B[:, [iu]])
        theta = {k: Fraction(v) for k, v in problem.theta(values).items()}
        big = lambda c: mp.mpf(Fraction(c).numerator) / Fraction(c).denominator  # noqa: E731
        terms = []  # (numerator, denominator, measured output index)
        for f in problem.controller:
            nums, den = f.block.row(theta, exact=True)
            for num, (meas, _) in zip(nums, f.reads, strict=True):
                if meas is not None:
                    terms.append(([big(c) for c in num], [big(c) for c in den], plant.outputs.index(meas)))

    def at(omega):
        with mp.workdps(30):
            s = mp.mpc(0, omega)
            x = mp.lu_solve(s * mp.eye(plant.order) - A, b)
            L = mp.mpf(0)
            for num, den, k in terms:
                g = sum(C[k, j] * x[j] for j in range(plant.order)) + plant.D[k, iu]
                L += mp.polyval(num, s) / mp.polyval(den, s) * g
            return complex(L)

    return at


def _bisect(f, a, b, steps=50):
    fa = f(a)
    for _ in range(steps):
        m = math.sqrt(a * b)
        fm = f(m)
        if (fm > 0) == (fa > 0):
            a, fa = m, fm
        else:
            b = m
    return math.sqrt(a * b)


@pytest.mark.parametrize(
    "case", [pytest.param(REGISTRY[0], id=IDS[0]), pytest.param(REGISTRY[2], id=IDS[2], marks=pytest.mark.slow)]
)
def test_gain_and_phase_margins_against_the_50_digit_loop_gain(case):
    """The certificate's margins (roots of the crossover polynomials) against crossovers found by scanning
    and bisecting the 50-digit loop gain; the proof lists them as unproven."""
    name, base, values = case
    problem = ej.DesignProblem(
        base.plant, base.controller, base.params, (*base.goals, ej.GainMargin(6.0), ej.PhaseMargin(30.0))
    )
    cert = ej.certify_design(problem, values)
    grid = np.logspace(-2, 4.5, 300)
    loop_gain = _loop_gain(problem, values)
    L = np.array([loop_gain(w) for w in grid])
    gms, pms = [], []
    for k in range(grid.size - 1):
        if np.sign(L[k].imag) != np.sign(L[k + 1].imag):
            w = _bisect(lambda x: loop_gain(x).imag, grid[k], grid[k + 1])
            lw = loop_gain(w)
            if lw.real < 0:
                gms.append(-20 * math.log10(abs(lw)))
        if np.sign(abs(L[k]) - 1) != np.sign(abs(L[k + 1]) - 1):
            w = _bisect(lambda x: abs(loop_gain(x)) - 1, grid[k], grid[k + 1])
            # the angle from -1 to L on the unit circle: |arg(L / -1)|
            pms.append(abs(math.degrees(np.angle(-loop_gain(w)))))
    # the crossovers are roots found by an eigenvalue solver, the margin values then exact evaluations:
    # 1e-6 of a margin is far below what a root's float64 error moves it
    want_gm = min(gms) if gms else math.inf
    assert cert["goals"]["GM"]["value"] == pytest.approx(want_gm, rel=1e-6), name
    assert pms and cert["goals"]["PM"]["value"] == pytest.approx(min(pms), rel=1e-6), name
    assert cert["goals"]["GM"]["met"] == (want_gm >= 6.0) and cert["goals"]["PM"]["met"] == (min(pms) >= 30.0)
    # and the classical bounds by M_S (a different route): PM ≥ 2 arcsin(1/(2 M_S)), GM ≥ M_S/(M_S - 1)
    ms = max(abs(L + 1) ** -1)  # the same 300 samples
    assert cert["goals"]["PM"]["value"] >= math.degrees(2 * math.asin(1 / (2 * ms))) - 1e-9
    assert ms <= 1 or cert["goals"]["GM"]["value"] >= 20 * math.log10(ms / (ms - 1)) - 1e-9
    proof = {g.name: g for g in ej.prove_design(problem.description(), values).goals}
    assert not proof["GM"].provable and not proof["PM"].provable and "not proven" in proof["GM"].detail


@pytest.mark.parametrize(
    "case",
    # the motor PID's certificate program is shared with the other tests of that case; the chain's is its own
    [
        pytest.param(c, id=c[0], marks=() if c is REGISTRY[0] else pytest.mark.slow)
        for c in REGISTRY
        if any(isinstance(g, ej.Band) for g in c[1].goals)
    ],  # fmt: skip
)
def test_a_bands_grid_excess_is_its_worst_side_at_50_digits(case):
    """Each band's ``grid_excess_db`` is max over its grid of max(r - upper, lower - r), r = 20 log10|T/T_ref|,
    with T from the 50-digit loop equations (`reference_channels`), not from the certificate's loop."""
    name, problem, values = case
    bands = [g for g in problem.goals if isinstance(g, ej.Band)]
    assert bands, name  # the case has a band to check
    cert = ej.certify_design(problem, values)
    for g in bands:
        r = []
        for omega in g.grid:
            h = complex(reference_channels(problem, values, float(omega))[g.channel])
            s = 1j * float(omega)
            t_ref = np.polyval(g.reference.num, s) / np.polyval(g.reference.den, s)
            r.append(20 * math.log10(abs(t_ref / h if g.inverse else h / t_ref)))
        r = np.array(r)
        expected = float(np.max(np.maximum(r - np.asarray(g.upper), np.asarray(g.lower) - r)))
        assert cert["goals"][g.name]["grid_excess_db"] == pytest.approx(expected, abs=1e-9), (name, g.name)


def test_the_decay_rate_is_the_slowest_closed_loop_pole_s_at_50_digits():
    """The certified decay rate is min over the closed-loop poles of −Re p, the poles found by mpmath (50
    digits) as the roots of the proof stage's exact χ (the float code's χ and roots are not used)."""
    name, problem, values = REGISTRY[0]
    goal = next(g for g in problem.goals if isinstance(g, ej.DecayRate))
    cert = ej.certify_design(problem, values)
    chi = ej.exact_design_loop(problem.description(), cert["values"]).chi  # ascending, Fractions
    with mp.workdps(50):
        coeffs = [mp.mpf(c.numerator) / c.denominator for c in reversed(chi)]
        roots = mp.polyroots(coeffs, maxsteps=200, extraprec=200)
        slowest = min(-mp.re(r) for r in roots)
    # the certificate takes χ's roots in float64 (an eigenvalue solver): 1e-9 relative at the slowest pole
    assert cert["goals"][goal.name]["value"] == pytest.approx(float(slowest), rel=1e-9), name
    assert cert["goals"][goal.name]["met"] == (float(slowest) >= goal.min_rate)
