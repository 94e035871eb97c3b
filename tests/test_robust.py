"""Robust (multi-plant) tuning: plant sets, the worst-case certificate, the price of robustness."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import espijax as ej
from espijax import ConfigError, parse_plant_range, plant_grid, plant_set_from_table

NOMINAL = ej.Plant()
#: the testbed's spring: 400 N m/rad nominal, 374 measured (issue 6); P = 2 for every robust
#: optimisation below, so they share one compilation
K_SET = ("--plant-range", "K=350:400:2")


KV = 200.0


def nominal_problem(variant, plant):
    """A nominal problem on ``plant`` (use it with the free set: the controller does not read the plant)."""
    f = jnp.float64
    return ej.Problem(
        variant=jnp.asarray(variant),
        plant=ej.Plant(*map(f, plant)),
        ref=ej.Reference(*map(f, ej.Reference())),
        weight=ej.Weight(*map(f, ej.Weight())),
        band=f(6.0),
    )


def test_plant_grid_is_the_cartesian_product_with_nominal_defaults():
    plants = plant_set_from_table({"grid": {"K": {"min": 350, "max": 400, "count": 3}, "M": [0.76, 1.0]}}, NOMINAL)
    rows = sorted(zip(*(np.asarray(x).tolist() for x in plants), strict=True))
    expected = sorted((M, 0.598, K, 0.0, 0.0, 0.0) for M in (0.76, 1.0) for K in (350.0, 375.0, 400.0))
    assert rows == expected


def test_plant_samples_and_ranges():
    plants = plant_set_from_table({"samples": [{"K": 400.0}, {"M": 0.76, "B": 0.5, "K": 350}]}, NOMINAL)
    assert np.asarray(plants.K).tolist() == [400.0, 350.0]
    assert np.asarray(plants.M).tolist() == [1.0, 0.76]
    assert parse_plant_range("B=0.5382:0.6578:2") == ("B", [0.5382, 0.6578])
    assert parse_plant_range("K=350,374,400") == ("K", [350.0, 374.0, 400.0])
    assert int(jnp.size(plant_grid(NOMINAL, {"K": [1.0, 2.0], "B": [1.0, 2.0, 3.0]}).K)) == 6


@pytest.mark.parametrize(
    "table,key",
    [
        ({"grid": {"K": {"min": 350, "max": 400}}}, "plants.grid.K.count"),
        ({"grid": {"K": {"min": 350, "max": 400, "count": 0}}}, "plants.grid.K.count"),
        ({"grid": {"Q": [1.0]}}, "plants.grid.Q"),
        ({"grid": {"K": [350, -1]}}, "plants.grid.K[1]"),
        ({"grid": {"M": {"min": 1, "max": float("nan"), "count": 2}}}, "plants.grid.M.max"),
        ({"grid": {"K": {"min": 400, "max": 350, "count": 2}}}, "plants.grid.K"),
        ({"samples": [{"K": "stiff"}]}, "plants.samples[0].K"),
        ({"samples": []}, "plants.samples"),
        ({"grid": {}, "samples": [{}]}, "plants"),
        ({"gird": {}}, "plants.gird"),
    ],
)
def test_malformed_plant_sets_name_the_key(table, key):
    with pytest.raises(ConfigError) as e:
        plant_set_from_table(table, NOMINAL)
    assert str(e.value).startswith(key + ":") or str(e.value).startswith(key + " "), str(e.value)


@pytest.fixture(scope="module")
def robust_json():
    import contextlib
    import io

    from espijax.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["optimize", "--variant", "all", "--starts", "8", "--json", *K_SET])
    return code, json.loads(out.getvalue())


@pytest.mark.slow
def test_robust_optimum_is_certified_on_every_plant_by_the_per_plant_path(robust_json):
    code, payload = robust_json
    assert code == 0
    assert [p["K"] for p in payload["plants"]] == [350.0, 400.0]
    for entry in payload["variants"]:
        robust, table = entry["robust"], entry["per_plant"]
        assert robust["certified"] and robust["local_check"]["verified"]
        # the optimiser's worst case equals the worst of the independent per-plant evaluations
        worst = max(row["robust"]["hinf"] for row in table)
        assert math.isclose(robust["hinf"], worst, rel_tol=1e-10)  # same exact peak search, other reduction
        assert all(row["robust"]["ok"] and row["robust"]["margin_db"] <= 0 for row in table)
        # the band binds on some plant: a robust optimum is not interior (|margin| < 1e-6 dB)
        assert max(row["robust"]["margin_db"] for row in table) > -1e-6


@pytest.mark.slow
def test_robust_and_nominal_optima_are_proven_plant_by_plant(robust_json):
    from espijax import points_of, verify_points

    _, payload = robust_json
    for entry in payload["variants"]:
        proof = entry["robust"]["proof"]
        assert proof["certified"] and "(2 plant(s))" in proof["stability"]
        lo, hi = proof["hinf_enclosure"]
        assert lo * (1 - 1e-12) <= entry["robust"]["hinf"] <= hi  # the worst plant's norm, enclosed
    verdicts = verify_points(points_of(payload, "robust"))
    assert verdicts and all(v.status == "proven" for v in verdicts), [v for v in verdicts if v.status != "proven"][:3]


@pytest.mark.slow
def test_price_of_robustness_is_consistent(robust_json):
    _, payload = robust_json
    for entry in payload["variants"]:
        robust, nominal, table = entry["robust"], entry["nominal"], entry["per_plant"]
        # more plants can only cost: the robust worst case is at least the nominal optimum
        assert robust["hinf"] >= nominal["hinf"] * (1 - 1e-9)
        # the nominal optimum is either outside the band on some plant, or no better in the worst case
        nominal_ok = all(row["nominal"]["ok"] for row in table)
        worst_nominal = max(row["nominal"]["hinf"] for row in table)
        assert (not nominal_ok) or worst_nominal >= robust["hinf"] * (1 - 1e-9)
    # on this set the stiff spring (400) pushes every nominal optimum out of the band
    assert all(not entry["per_plant"][1]["nominal"]["ok"] for entry in payload["variants"])


@pytest.mark.slow
def test_robust_espi1_matches_a_bisection_on_the_worst_plant(robust_json):
    # ESπ1 has one parameter X; bisect X onto the boundary of the worst-plant margin with
    # the nominal per-plant functions, and compare the worst-case objective there
    _, payload = robust_json
    X_star = payload["variants"][0]["robust"]["params"]["X"]
    J_star = payload["variants"][0]["robust"]["hinf"]
    probs = [nominal_problem(1, ej.Plant(K=K)) for K in (350.0, 400.0)]
    G = jax.jit(lambda p, z: ej.grid_margin(p, z, True))
    J = jax.jit(lambda p, z: ej.exact_objective(p, z, True))

    def worst(f, x):
        # the controller follows the thesis rules on the design plant, written out by hand (3.26, 3.27, 3.30, 3.31)
        Kq, Km = KV * (x + 1) / x, KV * (x + 1)
        z = jnp.log(jnp.array([Kq, Km, 0.7 * 2 * math.sqrt(Kq * 1.0), 0.3 * 2 * math.sqrt(374.0 * 0.598), 1.0]))
        return max(float(f(p, z)) for p in probs)

    lo, hi = 0.8 * X_star, 1.25 * X_star
    infeasible_lo = worst(G, lo) > 0
    assert infeasible_lo != (worst(G, hi) > 0)  # the boundary is bracketed
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        if (worst(G, mid) > 0) == infeasible_lo:
            lo = mid
        else:
            hi = mid
    x_edge = hi if infeasible_lo else lo
    assert math.isclose(x_edge, X_star, rel_tol=1e-6)
    assert J_star <= worst(J, x_edge) * (1 + 1e-9)


@pytest.mark.slow
def test_duplicated_nominal_plant_certifies_like_the_nominal_problem(results_nominal):
    # identical plants: max_p J_p = J and max_p margin_p = margin, at optima and at random points
    variants = [1, 2, 3, 4]
    twice = ej.Plant(*(jnp.full((2,), float(x)) for x in NOMINAL))
    optima = np.stack([r.best.z for r in results_nominal])[:, None, :]
    z = np.concatenate([optima, np.asarray(ej.sample_starts(jax.random.PRNGKey(5), variants, 7, False))], axis=1)
    nominal = ej.certify_batch(False, ej.make_problems(variants), jnp.asarray(z))
    robust = ej.certify_batch(False, ej.make_problems(variants, plants=twice), jnp.asarray(z))
    for field in ("stable", "certified"):
        np.testing.assert_array_equal(np.asarray(getattr(robust, field)), np.asarray(getattr(nominal, field)))
    # the vmap over plants vectorises differently: a few ulps (measured 3.8e-16 relative in H∞,
    # 1e-14 dB absolute in margins that sit at -1e-8 dB on the band)
    np.testing.assert_allclose(np.asarray(robust.hinf), np.asarray(nominal.hinf), rtol=1e-14)
    np.testing.assert_allclose(np.asarray(robust.margin_db), np.asarray(nominal.margin_db), rtol=1e-14, atol=1e-12)
    assert np.asarray(nominal.certified)[:, 0].all()


@pytest.fixture(scope="module")
def results_nominal(quick_study):
    opt = quick_study.optima()
    return [opt[v] for v in (1, 2, 3, 4)]


#: a plant-set polish in a fresh process: a plant set's program batches LAPACK's eigenvalue kernel,
#: and two such programs on two polish threads deadlocked (jaxlib's batched eig waits on XLA's
#: intra-op pool); this polished in 9.3 s, and with two threads did not end in 200 s
_PLANT_SET_POLISH = """
import jax, numpy as np, espijax as ej
plants = ej.plant_grid(ej.Plant(), {"K": [350.0, 400.0], "M": [0.76, 1.0], "B": [0.5382, 0.6578]})
problems = ej.make_problems([2, 4], plants=plants)
z = ej.sample_starts(jax.random.PRNGKey(0), [2, 4], 4, True)
out = ej.polish_batch(True, 200, problems, z)
print(bool(np.isfinite(out).all()))
"""


@pytest.mark.slow
def test_a_plant_set_polish_of_many_lanes_ends():
    try:
        run = subprocess.run([sys.executable, "-c", _PLANT_SET_POLISH], capture_output=True, text=True, timeout=240)
    except subprocess.TimeoutExpired:
        pytest.fail("a plant-set polish of 8 lanes did not end in 240 s (deadlock)")
    assert run.returncode == 0, run.stderr[-500:]
    assert run.stdout.strip() == "True"
