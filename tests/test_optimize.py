"""Optimiser: surrogate limits, gradients, determinism, certificates, Table 4.1."""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import central_differences
from hypothesis import given, settings
from hypothesis import strategies as st

import espijax as ej
from espijax import CONSTRAINT_GRID, OBJECTIVE_GRID, impedance_db

STARTS = 8  # shared shapes: every optimize() call below reuses one compilation


def problem(variant, band=6.0, plant=ej.Plant()):
    return ej.Problem(
        variant=jnp.asarray(variant),
        plant=ej.Plant(*map(jnp.float64, plant)),
        ref=ej.Reference(*map(jnp.float64, ej.Reference())),
        weight=ej.Weight(*map(jnp.float64, ej.Weight())),
        band=jnp.float64(band),
    )


def z_thesis(variant, named):
    return jnp.log(ej.thesis_vector(variant, named))


@pytest.fixture(scope="module")
def results(quick_study):
    # the same call as `espijax reproduce --quick` makes (shared with test_reproduce through the session's context)
    assert ej.QUICK_STARTS == STARTS
    opt = quick_study.optima()
    return [opt[v] for v in (1, 2, 3, 4)]


# jitted here: one compilation each, where eager calls compile every operation on its own
_controller_from_z = jax.jit(ej.controller_from_z, static_argnums=2)
_exact_objective = jax.jit(ej.exact_objective, static_argnums=2)


@pytest.mark.parametrize("named,peak_at_infinity", [(ej.TABLE_4_1[2], True), (ej.START[2], False)])
def test_surrogate_objective_tends_to_the_exact_objective(named, peak_at_infinity):
    prob = problem(2)
    c = _controller_from_z(prob, z_thesis(2, named), False)
    exact = float(_exact_objective(prob, z_thesis(2, named), False))
    values, errors = [], []
    soft = jax.jit(ej.soft_objective)
    for tau in (0.1, 0.01, 1e-3, 1e-4):
        J = float(soft(prob, c, tau))
        values.append(J)
        errors.append(abs(math.exp(J) - exact) / exact)
        if peak_at_infinity:
            # the exact peak is one of the soft-max terms: 0 <= J_τ - log J <= τ log(n + 1)
            assert -1e-12 <= J - math.log(exact) <= tau * math.log(OBJECTIVE_GRID.size + 1) + 1e-12
    # τ log Σ exp(a/τ) decreases monotonically to max(a) as τ -> 0
    assert values == sorted(values, reverse=True)
    # at τ = 1e-4 the soft-max bias is at most τ log(161) = 5.1e-4; an interior peak
    # is further limited by the 160-point surrogate grid, which the exact polish removes
    assert errors[-1] < (5.1e-4 if peak_at_infinity else 2e-3)
    assert errors[-1] < errors[0] / 100


def test_soft_margin_tends_to_the_grid_margin():
    prob = problem(4)
    c = _controller_from_z(prob, z_thesis(4, ej.START[4]), False)
    hard = float(jax.jit(lambda c: jnp.max(jnp.abs(impedance_db(prob, c, jnp.asarray(CONSTRAINT_GRID)))))(c)) - 6.0
    soft_margin = jax.jit(ej.soft_margin)
    for tau_c in (0.3, 0.03, 0.003):
        soft = float(soft_margin(prob, c, tau_c))
        assert hard - 1e-9 <= soft <= hard + tau_c * math.log(2 * CONSTRAINT_GRID.size) + 1e-9


_FD_CONFIG = ej.SurrogateConfig(tau=0.01, tau_c=0.05, rho=30.0, delta=0.02)
# the problem (variant included) is traced: one compilation per parameter set, shared by variants;
# one program for the value (of the finite differences) and the gradient
_surrogate_value_and_grad = jax.jit(
    jax.value_and_grad(lambda prob, z, free: ej.surrogate(prob, z, free, _FD_CONFIG), argnums=1), static_argnums=2
)


@pytest.mark.parametrize("variant,free", [(2, False), (4, False), (2, True)])
def test_surrogate_gradient_matches_finite_differences(variant, free):
    prob = problem(variant)
    z0 = z_thesis(variant, ej.START[variant])
    if free:
        c = ej.from_thesis(variant, ej.thesis_vector(variant, ej.START[variant]))
        z0 = jnp.log(jnp.stack([c.Kq, c.Km, c.Dq, c.Deta, c.m]))
    z0 = z0 + 0.05  # off the start point, so the penalty is active for some cases
    f = lambda z: _surrogate_value_and_grad(prob, z, free)[0]  # noqa: E731
    g = np.asarray(_surrogate_value_and_grad(prob, z0, free)[1])
    h = 1e-6
    fd = central_differences(f, z0, h)
    # central differences, h = 1e-6 in log space: truncation ~h² and rounding ~eps/h
    np.testing.assert_allclose(g, fd, rtol=2e-6, atol=1e-8)


def test_exact_objective_gradient_wrt_plant_reference_and_weight():
    z = z_thesis(2, ej.TABLE_4_1[2])  # peak at infinity: the envelope value is smooth

    def f(x):
        M, B, K, Kv, KN, wc = jnp.exp(x)
        prob = ej.Problem(jnp.asarray(2), ej.Plant(M, B, K), ej.Reference(Kv, 0.7), ej.Weight(KN, wc), jnp.float64(6))
        return ej.exact_objective(prob, z, False)

    x0 = jnp.log(jnp.asarray([1.0, 0.598, 374.0, 200.0, 150.0, 100.0]))
    value_and_grad = jax.jit(jax.value_and_grad(f))  # one program for both
    g = np.asarray(value_and_grad(x0)[1])
    h = 1e-6
    fd = central_differences(lambda x: value_and_grad(x)[0], x0, h)
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-9)


def test_starts_are_the_log_uniform_map_of_one_subkey_per_variant():
    # the documented map, in jnp: numpy's products and sums are the same IEEE operations, same bits
    key, box = jax.random.PRNGKey(7), {"m": (0.1, 0.5)}
    z = ej.sample_starts(key, [1, 4], 5, True, box)
    assert z.shape == (2, 5, ej.FREE_DIM)
    for k, v, zv in zip(jax.random.split(key, 2), [1, 4], z, strict=True):
        lo, hi = ej.start_box(v, True, box)
        u = jax.random.uniform(k, (5, lo.size), dtype=jnp.float64)
        np.testing.assert_array_equal(zv, np.asarray(lo + (hi - lo) * u))
        used = np.asarray(ej.active_mask(v, True)) > 0
        assert np.all((zv >= lo) & (zv <= hi)) and np.all(np.ptp(zv[:, used], axis=0) > 0)
        assert np.all(zv[:, ~used] == 0.0)  # a frozen entry is log 1
    assert np.all(np.exp(z[1, :, -1]) >= 0.1) and np.all(np.exp(z[1, :, -1]) <= 0.5)  # ESπ4's m in its box


def _three_steps():
    """(config, ESπ2's problem, 4 starts, each start's 3 solver steps run alone)."""
    cfg = ej.OptimizeConfig(steps=3)
    init, update = ej.make_solver(cfg)
    prob = problem(2)
    z0 = ej.sample_starts(jax.random.PRNGKey(3), [2], 4, False)[0]

    def run(z):
        def body(carry, _):
            return update(prob, *carry), None

        (z, _), _ = jax.lax.scan(body, (z, init(prob, z)), None, length=3)
        return z

    return cfg, prob, z0, run, np.stack([np.asarray(jax.jit(run)(z)) for z in z0])


def test_vmapped_solver_steps_equal_looped():
    _, _, z0, run, looped = _three_steps()
    batched = np.asarray(jax.jit(jax.vmap(run))(z0))
    # same arithmetic; batched mat-vecs may sum in another order: ulps of the O(1) entries
    np.testing.assert_allclose(batched, looped, rtol=1e-13, atol=1e-14)


@pytest.mark.slow  # the large-batch program is compiled for this test alone (bench_optimize's shape): ~8 s
def test_the_large_batch_stage_equals_the_looped_steps():
    cfg, prob, z0, _, looped = _three_steps()
    # from LARGE_BATCH_LANES lanes on, surrogate_stage is compiled with XLA's newer fusion
    # emitters: per start the same computation (the 4 starts repeated on every lane)
    starts = np.resize(np.asarray(z0), (ej.LARGE_BATCH_LANES, z0.shape[-1]))
    large = ej.surrogate_stage(cfg, jax.tree.map(lambda a: a[None], prob), jnp.asarray(starts[None]))[0]
    # fused otherwise, the soft-max sums round otherwise (8e-14 measured), through three steps
    np.testing.assert_allclose(np.asarray(large), np.resize(looped, starts.shape), rtol=1e-12, atol=1e-12)


def _moved_optima(results):
    """Each variant's certified optimum in 6 lanes (the run driver's shapes), lanes 1, 3, 5 moved off it
    by 1e-5 in log space, and `polish_batch`'s end points of every lane."""
    cfg = ej.OptimizeConfig()
    problems = ej.make_problems([1, 2, 3, 4])
    shift = np.where(np.arange(cfg.max_clusters) % 2 == 1, 1e-5, 0.0)[None, :, None]
    z = np.stack([np.broadcast_to(r.best.z, (cfg.max_clusters, 2)) for r in results]) + shift
    return cfg, problems, z, np.asarray(ej.polish_batch(False, cfg.polish_steps, problems, jnp.asarray(z)))


def test_polish_lanes_are_independent_and_an_invalid_lane_takes_no_step(results):
    """`polish_batch` at the run driver's shapes (4 variants × 6 lanes, on the polish threads):
    a lane marked invalid comes back as it went in, every other lane is what it is in a run with
    every lane valid, bit for bit (each lane is its own while loop)."""
    cfg, problems, z, every = _moved_optima(results)
    valid = np.arange(4 * cfg.max_clusters).reshape(4, cfg.max_clusters) % 3 != 2
    some = np.asarray(ej.polish_batch(False, cfg.polish_steps, problems, jnp.asarray(z), valid))
    np.testing.assert_array_equal(some[~valid], z[~valid])
    np.testing.assert_array_equal(some[valid], every[valid])
    assert np.any(every[valid] != z[valid])  # the moved lanes were stepped


@pytest.mark.slow  # a program of its own: 7.7 s of XLA, the largest compile of the default suite's first process
def test_a_polish_lane_stops_early_where_stepping_on_until_collapse_ends(results):
    """A lane stops early once its trial is rejected and then repeated bit for bit; stepping on until
    the step length has collapsed (every rejection repeats) ends at the same point, bit for bit."""
    cfg, problems, z, every = _moved_optima(results)

    @jax.jit
    def until_collapse(prob, z0):
        init, step = ej.polish_step(prob, False)
        go = lambda s: (s.steps < cfg.polish_steps) & (s.step_scale > 1e-7)  # noqa: E731
        return jax.lax.while_loop(go, step, init(z0)).z

    for v, k in ((1, 1), (2, 1), (3, 0)):  # ESπ2, ESπ3 moved off the optimum, ESπ4 on it
        prob = jax.tree.map(lambda a: a[v], problems)  # noqa: B023
        np.testing.assert_array_equal(np.asarray(until_collapse(prob, jnp.asarray(z[v, k]))), every[v, k])


def test_certificate_rejects_unstable_and_infeasible_points():
    z = z_thesis(2, ej.START[2])
    ok = ej.certify(problem(2), z, False)
    assert bool(ok.certified)
    # a negative spring (non-physical plant) destabilises the loop
    unstable = ej.certify(problem(2, plant=ej.Plant(K=-374.0)), z, False)
    assert not bool(unstable.stable) and not bool(unstable.certified) and math.isinf(float(unstable.hinf))
    # a 0.5 dB band is violated at the start point (its grid margin is -0.25 dB for 6 dB)
    infeasible = ej.certify(problem(2, band=0.5), z, False)
    assert float(infeasible.margin_db) > 0 and not bool(infeasible.certified)
    nan = ej.certify(problem(2), jnp.asarray([jnp.nan, 0.0]), False)
    assert not bool(nan.certified)


@pytest.mark.slow  # a three-plant set's certificate programs, its own: ~8 s
def test_a_concrete_certify_is_one_program_and_equals_the_batched_certificate():
    """Outside a trace `certify` runs as one compiled program: over a three-plant set (shapes that no
    other test certifies concretely) its first call compiles one program and a second point none
    (run eagerly, each of its operations compiled one of its own: ~70), and each certificate is
    `certify_batch`'s at the same point (another, vmapped program: ulps of a differently fused
    evaluation; the flags exactly)."""
    from jax import monitoring

    nominal = np.asarray(ej.Plant(), dtype=float)
    plants = ej.Plant(*np.stack([nominal, nominal * 1.01, nominal * 0.99], axis=1))
    problems = ej.make_problems([2], plants=plants)
    one = jax.tree.map(lambda a: a[0], problems)
    points = [z_thesis(2, ej.START[2]), z_thesis(2, {"X": 2.7273, "m": 0.3898})]
    compiled = []

    def listen(name, _seconds, **kw):
        if name.endswith("backend_compile_duration"):
            compiled.append(kw.get("fun_name"))

    monitoring.register_event_duration_secs_listener(listen)
    try:
        first = ej.certify(one, points[0], False)
        after_first = len(compiled)
        second = ej.certify(one, points[1], False)
    finally:
        monitoring.unregister_event_duration_listener(listen)
    assert (after_first, len(compiled)) == (1, 1), compiled
    batch = ej.certify_batch(False, problems, np.stack(points)[None])
    for i, cert in enumerate((first, second)):
        for field in ("hinf", "peak_frequency"):
            np.testing.assert_allclose(float(getattr(cert, field)), getattr(batch, field)[0, i], rtol=1e-12)
        # a margin is a difference from the 6 dB band: its ulps are absolute, ~1e-15 dB
        np.testing.assert_allclose(float(cert.margin_db), batch.margin_db[0, i], rtol=0, atol=1e-12)
        assert (bool(cert.stable), bool(cert.certified)) == (bool(batch.stable[0, i]), bool(batch.certified[0, i]))
    assert bool(first.certified) and float(second.hinf) != float(first.hinf)  # two points, not one twice


@pytest.mark.parametrize("variant,key", [(1, "X"), (3, "Km")])
def test_table_4_1_reproduced_for_one_parameter_variants(results, variant, key):
    r = results[variant - 1]
    assert r.best is not None and r.local_check.verified
    # published to 5 significant digits; the issue asks for 0.1 %
    assert r.best.named[key] == pytest.approx(ej.TABLE_4_1[variant][key], rel=1e-3)
    assert r.best.margin_db <= 0 and r.best.stable


def test_espi2_optimum_is_at_least_as_good_as_table_4_1(results):
    r = results[1]
    thesis = ej.evaluate(2, ej.from_thesis(2, ej.thesis_vector(2, ej.TABLE_4_1[2])))
    assert thesis.impedance_margin_db < -0.01  # the published point is not on the constraint
    assert r.best.hinf <= thesis.hinf
    assert r.best.named["X"] == pytest.approx(2.7273, rel=5e-3)
    assert r.best.named["m"] == pytest.approx(0.3898, rel=5e-3)


def test_espi2_optimum_beats_an_independent_boundary_scan(results):
    # scan m; for each, bisect X onto the grid constraint; the best scanned point
    # may not beat the certified optimum (up to the scan's resolution)
    prob = problem(2)
    J = jax.jit(lambda z: ej.exact_objective(prob, z, False))
    G = jax.jit(lambda z: ej.grid_margin(prob, z, False))
    m_opt = r_m = results[1].best.named["m"]
    best = math.inf
    for m in np.linspace(0.95 * r_m, 1.05 * r_m, 11):
        lo, hi = math.log(2.0), math.log(3.5)  # margin > 0 at lo, < 0 at hi (checked)
        assert float(G(jnp.array([lo, math.log(m)]))) > 0 > float(G(jnp.array([hi, math.log(m)])))
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if float(G(jnp.array([mid, math.log(m)]))) > 0 else (lo, mid)
        best = min(best, float(J(jnp.array([hi, math.log(m)]))))
    assert results[1].best.hinf <= best * (1 + 1e-9), (m_opt, best)


def test_espi4_improves_on_table_4_1(results):
    r = results[3]
    thesis = ej.evaluate(4, ej.from_thesis(4, ej.thesis_vector(4, ej.TABLE_4_1[4])))
    assert r.best.hinf < thesis.hinf * (1 - 0.02)
    assert r.best.margin_db <= 0 and r.local_check.verified


def test_every_reported_optimum_is_certified(results):
    for r in results:
        assert r.feasible_starts >= 1
        for o in r.distinct_optima:
            assert o.stable and o.margin_db <= 0 and math.isfinite(o.hinf)
        values = [o.hinf for o in r.distinct_optima]
        assert values == sorted(values)


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 40).flatmap(
        lambda n: st.tuples(
            st.lists(
                st.lists(st.sampled_from([0.0, 0.01, 0.02, 0.03, 0.5, math.nan]), min_size=2, max_size=2),
                min_size=n,
                max_size=n,
            ),
            st.lists(st.sampled_from([0.0, 1.0, 2.0, 3.0, math.inf, math.nan]), min_size=n, max_size=n),
        )
    )
)
def test_cluster_is_the_greedy_cover_in_the_order_of_the_values(points):
    # the greedy result is the one set R (in value order) whose members are pairwise farther than
    # tol and that holds every finite point or a member before it within tol; grid values make
    # distances equal to tol, ties and NaN coordinates likely
    z, values = np.asarray(points[0]).reshape(-1, 2), np.asarray(points[1])
    tol = 0.02
    reps = ej.cluster(z, values, tol)
    order = list(np.argsort(values))
    far = lambda i, j: bool(np.max(np.abs(z[i] - z[j])) > tol)  # noqa: E731
    assert reps == sorted(reps, key=order.index)
    assert all(np.isfinite(values[r]) for r in reps)
    assert all(far(a, b) for k, a in enumerate(reps) for b in reps[:k])
    for i in order:
        if np.isfinite(values[i]) and i not in reps:
            assert any(not far(i, r) for r in reps if order.index(r) < order.index(i))


def test_cli_infeasible_band_exits_1_with_the_least_infeasible_point(capsys):
    from espijax.cli import main

    code = main(["optimize", "--variant", "all", "--starts", str(STARTS), "--band", "0.5"])
    out = capsys.readouterr()
    assert code == 1
    assert "espijax: infeasible" in out.err and "least infeasible: grid margin +" in out.err
    assert out.out.count("no certified point") == 4


@pytest.fixture(scope="module")
def cli_run(results, tmp_path_factory):
    """One `espijax optimize --variant all` run: its text on stdout and its JSON through --out."""
    import contextlib
    import io

    from espijax.cli import main

    folder = tmp_path_factory.mktemp("cli")
    path = folder / "result.json"  # --out names a folder; the result is its result.json
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        code = main(["optimize", "--variant", "all", "--starts", str(STARTS), "--seed", "0", "--out", str(folder)])
    return code, text.getvalue(), json.loads(path.read_text()), path


def test_cli_optimize_json_keys_and_a_fixed_seed_is_reproducible(results, cli_run):
    code, _, doc, _ = cli_run
    assert code == 0
    assert doc["schema_version"] == 2 and doc["verb"] == "optimize"
    assert doc["problem"]["param_set"] == "thesis" and doc["problem"]["noise_model"] == "siso"
    data = doc["variants"]
    assert [d["variant"] for d in data] == [1, 2, 3, 4]
    # a second, independent run with the same seed gives the same result, bit for bit
    for d, r in zip(data, results, strict=True):
        ref = r.to_json()
        for key in ("params", "hinf", "peak_frequency", "impedance_margin_db", "local_check"):
            assert json.dumps(d[key]) == json.dumps(ref[key]), key
        unproven = [{k: v for k, v in o.items() if k != "proof"} for o in d["distinct_optima"]]  # the CLI adds proofs
        assert json.dumps(unproven) == json.dumps(ref["distinct_optima"])
    for d in data:
        assert {
            "variant",
            "params",
            "hinf",
            "peak_frequency",
            "impedance_margin_db",
            "stable",
            "starts",
            "feasible_starts",
            "distinct_optima",
            "seconds",
        } <= set(d)
        assert d["certified"] and d["stable"] and d["impedance_margin_db"] <= 0


def test_every_reported_point_carries_its_proof_and_verify_reproves_the_file(cli_run, capsys):
    from espijax.cli import main

    _, text, doc, path = cli_run
    points = []
    for d in doc["variants"]:
        points += [d, *d["distinct_optima"], *([d["table_4_1"]] if "table_4_1" in d else [])]
    for p in points:
        proof = p["proof"]
        # optima are certified; the rounded Table 4.1 points of ESπ1/3 sit just outside (+1.6e-5, +1.4e-4 dB)
        claimed = p.get("certified", True)
        assert proof["stable"] and proof["certified"] == claimed
        assert proof["grid_band"] == ("inside" if claimed else "outside")
        lo, hi = proof["hinf_enclosure"]
        # the float peak search's value lies in the exact enclosure (to its ~1e-13 accuracy)
        assert lo * (1 - 1e-12) <= p["hinf"] <= hi and hi / lo - 1 <= 1e-10
    assert text.count("‖·‖∞ ∈ [") == len(points)  # one proof line per point in the text
    assert main(["verify", str(path)]) == 0
    out = capsys.readouterr().out
    assert "REFUTED" not in out and "UNDECIDED" not in out and f"on {len(points)} point(s)" in out


def test_printed_optima_round_trip_to_the_certified_points(results, cli_run):
    # the text output's parameters, fed back through evaluate, give the certified point again
    import re

    _, text, _, _ = cli_run
    assert text.startswith("problem: plant M=1, B=0.598, K=374; ESπV Kv=200, ζ=0.7")
    for r in results:
        line = next(ln for ln in text.splitlines() if ln.startswith(f"ESπ{r.variant}: certified optimum"))
        named = {("m" if k == "m/M" else k): float(v) for k, v in re.findall(r"(\w+/?\w*) = ([-+0-9.e]+)", line)}
        assert set(named) == set(r.best.named), line
        ev = ej.evaluate(r.variant, ej.from_thesis(r.variant, ej.thesis_vector(r.variant, named)))
        assert ev.certified and ev.impedance_margin_db <= 0, (line, ev.impedance_margin_db)
        assert ev.hinf == pytest.approx(r.best.hinf, rel=1e-12)  # the same point: repr round-trips floats exactly


@pytest.mark.slow  # the L-BFGS solver's programs are compiled for this test alone: ~7 s
def test_steps_are_pure_and_jittable():
    # a step is a pure function (params, state) -> (params, state)
    init, update = ej.make_solver(ej.OptimizeConfig(optimizer="lbfgs", steps=3))
    prob = problem(3)
    z = z_thesis(3, ej.START[3])
    state = jax.jit(init)(prob, z)  # jitted, like the step: one compilation, not one per eager op
    step = jax.jit(update)
    z1, s1 = step(prob, z, state)
    z1b, _ = step(prob, z, state)
    np.testing.assert_array_equal(np.asarray(z1), np.asarray(z1b))
    assert int(s1.step) == 1 and np.all(np.isfinite(np.asarray(z1)))
    surrogate = jax.jit(lambda z: ej.surrogate(prob, z, False, ej.SurrogateConfig()))
    assert float(surrogate(z1)) <= float(surrogate(z)) + 1e-12


def test_the_run_prefetches_exactly_the_programs_its_stages_call(quick_study, tmp_path):
    """`prefetch_run` compiles the certificate, polish and probe programs on the prefetch thread;
    the stages' own calls must then lower nothing (a prefetch with another signature than the
    stage's call would leave the call to lower its own program). A new cache folder, so nothing
    is loaded yet, with the quick study's artefacts copied in, so nothing is traced."""
    import shutil
    import threading

    from jax import monitoring

    optima = quick_study.optima()  # its programs are then in the session's artefact folder
    shutil.copytree(ej.kernel_cache_dir(), tmp_path / "aot")
    lowered = []
    watched = {"jit(certify_chunk)", "jit(_polish_lanes)", "jit(probe_batch)"}

    def listen(name, _seconds, **kw):
        if name.endswith("jaxpr_to_mlir_module_duration") and kw.get("fun_name") in watched:
            lowered.append((kw["fun_name"], threading.current_thread().name))

    monitoring.register_event_duration_secs_listener(listen)
    before = ej.kernel_cache_dir().parent
    ej.set_kernel_cache_dir(tmp_path)
    try:
        cfg = ej.OptimizeConfig()
        problems = ej.make_problems([1, 2, 3, 4])
        for future in ej.prefetch_run(problems, cfg):
            future.result(timeout=300)
        prefetched = list(lowered)
        # the stages as the run calls them, at the run's shapes (the quick study's 8 starts)
        z = np.stack([np.repeat(optima[v].best.z[None], STARTS, axis=0) for v in (1, 2, 3, 4)])
        cert = ej.certify_batch(cfg.free, problems, z)
        one_lane = np.arange(4 * cfg.max_clusters).reshape(4, cfg.max_clusters) == 0  # ESπ1 from its optimum
        ej.polish_batch(cfg.free, cfg.polish_steps, problems, jnp.asarray(z[:, : cfg.max_clusters]), one_lane)
        ej.local_check(
            ej.select(problems, 1), z[1, 0], cfg.free, jax.random.PRNGKey(0), objective=float(cert.hinf[1, 0])
        )
    finally:
        ej.set_kernel_cache_dir(before)
        monitoring.unregister_event_duration_listener(listen)
    assert sorted(fun for fun, _ in prefetched) == sorted(watched)  # each loaded once, in the new folder
    assert {thread for _, thread in prefetched} == {"espijax-prefetch"}
    assert lowered == prefetched, "a stage lowered its own program: its prefetch had another signature"
    assert np.all(cert.certified)  # and the prefetched certificate certifies the quick study's optima


_VALUES = st.sampled_from([0.0, 0.5, 1.0, 2.0, 3.0, math.inf, math.nan])


@settings(max_examples=60, deadline=None)
@given(st.lists(_VALUES, min_size=5, max_size=40), st.integers(1, 5))
def test_the_polish_picks_the_grid_points_top_k_picks(values, k):
    # |r| values with ties, inf and NaN: the same indices in the same order as jax.lax.top_k
    # (NaN first, ties by the lower index), which the polish used before its argmax passes
    from espijax.tuning._polish import largest_indices

    a = jnp.asarray(values)
    np.testing.assert_array_equal(np.asarray(largest_indices(a, k)), np.asarray(jax.lax.top_k(a, k)[1]))
