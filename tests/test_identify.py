"""Plant identification (`espijax identify`): exact recovery on noiseless data, honest standard
errors on noisy data (a coverage check over 40 fixed seeds), recovery from a virtual-testbed time
series, bad CSVs refused in one line, and identified plants in the tuning."""

from __future__ import annotations

import csv
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import LSIM_TRUTH, lsim_series

import espijax as ej
from espijax.identification import FRFData, identify, plant_responses, read_frf_csv, write_frf_csv

TRUTH = LSIM_TRUTH
P = np.array([TRUTH[k] for k in ej.PLANT_KEYS])
OMEGA = np.logspace(0, 2.5, 60)  # 1 … 316 rad/s, the resonances in the middle
K_OVER_MU = 374.0 * (1.0 + 0.598) / 0.598  # the joint's resonance ω_r² = K (M + B) / (M B)
SIGMA = 0.01  # noise on the complex log of the responses: 1 % in magnitude, 0.57° in phase


def synthetic(rng=None, coherence=None):
    q, th = (np.asarray(x) for x in plant_responses(jnp.asarray(P), jnp.asarray(OMEGA)))
    if rng is not None:
        q = q * np.exp(SIGMA * (rng.standard_normal(q.size) + 1j * rng.standard_normal(q.size)))
        th = th * np.exp(SIGMA * (rng.standard_normal(th.size) + 1j * rng.standard_normal(th.size)))
    return FRFData(OMEGA, {"q": q, "theta": th}, {"q": coherence, "theta": coherence}, "synthetic")


def test_noiseless_data_gives_every_parameter_to_1e_6():
    r = identify(synthetic())
    for k, v in TRUTH.items():
        assert r.params[k] == pytest.approx(v, rel=1e-6), k


@pytest.mark.parametrize("output", ["q", "theta"])
def test_one_measured_output_suffices(output):
    data = synthetic()
    one = FRFData(OMEGA, {output: data.responses[output]}, {output: None}, "synthetic")
    r = identify(one, fit=("M", "B", "K"), fixed={k: TRUTH[k] for k in ("dK", "dtheta", "dq")})
    for k in ("M", "B", "K"):
        assert r.params[k] == pytest.approx(TRUTH[k], rel=1e-6), k


def test_coherence_weights_each_output_on_both_its_parts():
    """θ corrupted where its coherence says so (γ² = 0.95: weight 19 against q's 1e4) is outweighed."""
    data = synthetic()
    bad = data.responses["theta"] * np.where(np.arange(OMEGA.size) % 3 == 0, 1.2 * np.exp(0.2j), 1.0)
    g_theta = np.where(np.arange(OMEGA.size) % 3 == 0, 0.95, 0.9999)
    noisy = FRFData(
        OMEGA, {"q": data.responses["q"], "theta": bad}, {"q": np.full(OMEGA.size, 0.9999), "theta": g_theta}, "w"
    )
    r = identify(noisy)
    for k in ("M", "B", "K"):
        assert r.params[k] == pytest.approx(TRUTH[k], rel=0.02), k


@pytest.mark.slow  # 40 fits: 35 s on 2 cores
def test_the_truth_lies_within_3_standard_errors_in_95_percent_of_40_seeds():
    """A statistical check with a stated false-failure rate. With Gaussian noise on the complex log the
    weighted least squares is the maximum-likelihood estimate, so each parameter's 3σ interval covers the
    truth with probability ≈ 0.997: in 40 seeds, 2 or more misses per parameter (the failure) happen with
    probability < 1e-2 (binomial, p = 0.003), if the standard errors are right. Seeds 0..39, fixed."""
    misses = dict.fromkeys(TRUTH, 0)
    for seed in range(40):
        r = identify(synthetic(np.random.default_rng(seed)))
        for k, v in TRUTH.items():
            misses[k] += abs(r.params[k] - v) > 3 * r.stderr[k]
    assert all(m <= 2 for m in misses.values()), misses  # ≥ 95 % covered: at most 2 misses of 40


def test_frf_csv_round_trips_and_coherence_weights(tmp_path):
    data = synthetic(coherence=np.full(OMEGA.size, 0.99))
    path = write_frf_csv(tmp_path / "frf.csv", data)
    back = read_frf_csv(str(path))
    np.testing.assert_allclose(back.omega, OMEGA, rtol=0)
    for y in ("q", "theta"):
        np.testing.assert_allclose(back.responses[y], data.responses[y], rtol=1e-12)
    r = identify(back)
    assert r.params["K"] == pytest.approx(374.0, rel=1e-6)


def test_a_time_series_is_fitted_to_the_sampled_plant_unless_told_otherwise(tmp_path):
    from espijax.identification import frf_from_time_series

    test = ej.plant_test(ej.Plant(**TRUTH), seconds=3.0, rate=3000.0, excitation="noise")  # not periodic: Hann
    path = tmp_path / "series.csv"
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s", "u", "q", "theta"])
        w.writerows(zip(test.time, test.u, test.q, test.theta, strict=True))
    held, info = frf_from_time_series(str(path), segment_seconds=1.0)
    assert held.sample_rate == pytest.approx(3000.0) and info["hold"] == "auto" == held.hold
    continuous, _ = frf_from_time_series(str(path), segment_seconds=1.0, hold="none")
    assert continuous.hold == "none"
    # bins from the 10th (1 s segments: 2π·10 rad/s) to 2π·rate/20 = 2π·150 rad/s
    assert held.omega[0] == pytest.approx(2 * np.pi * 10) and held.omega[-1] == pytest.approx(2 * np.pi * 150)


@pytest.mark.parametrize("hold", ["zoh", "foh"])
def test_the_record_fit_recovers_an_lsim_simulation_exactly(tmp_path, capsys, hold):
    """Noiseless data from another simulator: the record fit is exact (its model of the DFT is, transient
    included), so every parameter comes back to 1e-6, where H1 alone is off by its window's leakage;
    and the hold, not given (auto), is found: the wrong ones score worse."""
    from espijax.cli import main
    from espijax.identification import read_measurements

    path = lsim_series(tmp_path / "s.csv", hold)
    data, _ = read_measurements(path, segment_seconds=2.0)
    r = identify(data)
    if hold == "zoh":
        # `espijax identify FILE --segment-seconds 2 --json` on the same CSV: the same fit, to the last
        # digits (the same kernels on the same numbers; JSON's repr of a float round-trips)
        capsys.readouterr()
        code = main(["identify", str(path), "--segment-seconds", "2", "--json", "--out", str(tmp_path / "fit")])
        out, err = capsys.readouterr()
        assert (code, err) == (0, "")
        doc = json.loads(out)
        assert (doc["problem"]["method"], doc["problem"]["hold"]) == ("record", "zoh")
        assert doc["problem"]["hold_scores"] == pytest.approx(r.hold_scores, rel=1e-12)
        assert {k: doc["plant"][k] for k in TRUTH} == pytest.approx(r.params, rel=1e-12)
    assert (r.method, r.hold) == ("record", hold)
    assert set(r.hold_scores) == {"zoh", "foh", "none"} and min(r.hold_scores, key=r.hold_scores.get) == hold
    for k, v in TRUTH.items():
        assert r.params[k] == pytest.approx(v, rel=1e-6), k
    if hold == "zoh":  # once: H1 alone is off by more than 1e-3, so the record fit is what did it
        h1 = identify(data._replace(hold=hold), method="h1")
        assert max(abs(h1.params[k] / v - 1) for k, v in TRUTH.items()) > 1e-3


def test_the_sampled_responses_equal_a_direct_solve_for_either_hold():
    """`sampled_plant_responses` (Faddeev–LeVerrier in the delta form) against numpy's solve of
    (zI - Φ) x = Γ + (z - 1) Γ1, with Φ, Γ, Γ1 from scipy's expm of the block matrix (rel. 1e-9: the
    delta form's ~2 digits of cancellation next to the resonance, at 3 kHz)."""
    from scipy.linalg import expm

    from espijax.identification import plant_state_space

    T = 1 / 3000.0
    A, b = (np.asarray(x) for x in plant_state_space(jnp.asarray(P)))
    block = np.zeros((6, 6))
    block[:4, :4], block[:4, 4], block[4, 5] = A, b, 1 / T
    e = expm(block * T)
    omega = np.concatenate([np.logspace(-1, 3.9, 300), [np.sqrt(K_OVER_MU)]])
    z = np.exp(1j * omega * T)
    sampled = jax.jit(ej.sampled_plant_responses, static_argnums=(2, 3))  # one compilation, not one per op
    for hold, g1 in (("zoh", 0 * e[:4, 5]), ("foh", e[:4, 5])):
        direct = np.array([np.linalg.solve(zk * np.eye(4) - e[:4, :4], e[:4, 4] + (zk - 1) * g1) for zk in z])
        got = sampled(jnp.asarray(P), jnp.asarray(omega), T, hold)
        np.testing.assert_allclose(np.asarray(got[0]), direct[:, 0], rtol=1e-9)
        np.testing.assert_allclose(np.asarray(got[1]), direct[:, 2], rtol=1e-9)


def test_a_parameter_both_fitted_and_fixed_is_refused(tmp_path, capsys):
    from espijax.cli import main

    path = write_frf_csv(tmp_path / "frf.csv", synthetic())
    assert main(["identify", str(path), "--fit", "M,B,K", "--fix", "K=374", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "K is both fitted (--fit) and fixed (--fix)" in err, err


@pytest.mark.parametrize("period", [1e-4, 1 / 3000.0, 1e-3, 0.1, 10.0])
def test_the_small_exponential_equals_scipys_on_the_plants_block_matrix(period):
    """`expm_small` (Taylor 16, scaling and squaring) against scipy's Padé expm, on the block matrix the
    sampled plant is built from, from 1e-4 s to 10 s (‖X‖₁ from 1 to 1e4: 1 to 15 squarings); rel. 1e-11,
    the squarings' rounding growth."""
    from scipy.linalg import expm

    A, b = (np.asarray(x) for x in ej.plant_state_space(jnp.asarray(P)))
    block = np.zeros((6, 6))
    block[:4, :4], block[:4, 4], block[4, 5] = A, b, 1 / period
    ref = expm(block * period)
    got = np.asarray(ej.expm_small(jnp.asarray(block * period)))
    np.testing.assert_allclose(got, ref, rtol=1e-11, atol=1e-11 * np.abs(ref).max())


def test_the_small_exponential_of_a_non_finite_matrix_is_nan_at_once():
    """A start that diverges gives X with inf or NaN: its exponential is NaN, not ~2³¹ squarings (a NaN
    trip count once hung the vmapped fit)."""
    for bad in (np.inf, np.nan):
        x = np.eye(6)
        x[1, 2] = bad
        assert np.isnan(np.asarray(ej.expm_small(jnp.asarray(x)))).any()


def test_method_record_needs_a_time_series(tmp_path, capsys):
    from espijax.cli import main

    path = write_frf_csv(tmp_path / "frf.csv", synthetic())
    assert main(["identify", str(path), "--method", "record", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--method record" in err and str(path) in err, err


BAD = {
    "missing column": ("frequency_rad_s,q_mag_db\n1,0\n", "q_phase_deg"),
    "no output": ("frequency_rad_s,x\n1,0\n", "missing columns"),
    "non-increasing": ("frequency_rad_s,q_mag_db,q_phase_deg\n1,0,0\n1,0,0\n", "row 3"),
    "non-positive": ("frequency_rad_s,q_mag_db,q_phase_deg\n0,0,0\n1,0,0\n", "row 2"),
    "nan": ("frequency_rad_s,q_mag_db,q_phase_deg\n1,nan,0\n2,0,0\n", "row 2, column 'q_mag_db'"),
    "not a number": ("frequency_rad_s,q_mag_db,q_phase_deg\n1,x,0\n", "row 2, column 'q_mag_db'"),
    "short row": ("frequency_rad_s,q_mag_db,q_phase_deg\n1,0\n", "row 2"),
    "too few points": ("frequency_rad_s,q_mag_db,q_phase_deg\n1,0,0\n2,0,0\n", "fewer points than parameters"),
    "coherence above 1": ("frequency_rad_s,q_mag_db,q_phase_deg,q_coherence\n1,0,0,1.5\n", "q_coherence"),
    "time step": ("time_s,u,q,theta\n0,0,0,0\n0.1,0,0,0\n0.25,0,0,0\n0.3,0,0,0\n0.4,0,0,0\n", "row 4, column 'time_s'"),
    "time series column": ("time_s,u,q\n0,0,0\n", "theta"),
}


def test_a_parameter_fixed_twice_is_refused(tmp_path, capsys):
    from espijax.cli import main

    path = write_frf_csv(tmp_path / "frf.csv", synthetic())
    args = ["identify", str(path), "--fit", "M,B,K", "--fix", "dK=0.8", "--fix", "dK=0.9", "--out", str(tmp_path / "o")]
    assert main(args) == 2
    assert "--fix: dK given twice" in capsys.readouterr().err


@pytest.mark.parametrize("case", BAD, ids=list(BAD))
def test_bad_csv_is_refused_in_one_line_naming_file_and_place(tmp_path, capsys, case):
    from espijax.cli import main

    text, where = BAD[case]
    path = tmp_path / "data.csv"
    path.write_text(text)
    assert main(["identify", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err and where in err, err


@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    """The lab workflow's first half on the virtual testbed: a 30 s plant test of a damped plant, then
    `espijax identify` of its time series (H1, then the fit against the sampled plant)."""
    from espijax.cli import main

    folder = tmp_path_factory.mktemp("lab")
    plant = ",".join(f"{k}={v}" for k, v in TRUTH.items() if k not in ("M", "B", "K"))
    assert main(["testbed", "--signal", "plant", "--plant", plant, "--seconds", "30", "--out", str(folder)]) == 0
    with open(folder / "plant_test.csv") as fh:
        header = next(csv.reader(fh))
    assert header == ["time_s", "u", "q", "theta"]
    assert main(["identify", str(folder / "plant_test.csv"), "--out", str(folder / "id"), "--json"]) == 0
    return folder


@pytest.mark.slow  # a 30 s plant test and its identification: 20 s on 2 cores
def test_a_30_s_testbed_plant_test_recovers_the_plant(identified, capsys):
    capsys.readouterr()
    plant = json.loads((identified / "id" / "plant.json").read_text())
    verdict = {"model_adequate", "adequacy_p_value"}  # the record fit's whiteness test
    assert set(plant) == set(ej.PLANT_KEYS) | {f"{k}_stderr" for k in ej.PLANT_KEYS} | verdict
    assert plant["model_adequate"] is True and plant["adequacy_p_value"] >= 0.01
    # every parameter to 1 %, the figure (the record fit, seed 0, measured: M 0.0003 %, B 0.0004 %,
    # K 0.0001 %, dK 0.002 %, dθ 0.006 %, dq 0.04 %; the H1 fit alone gave dθ 6.3 %, dq 3.5 %), and each
    # standard error below 1 % of its parameter, so the ±2σ box of the robust tuning stays narrow
    for k in ej.PLANT_KEYS:
        assert plant[k] == pytest.approx(TRUTH[k], rel=0.01), k
        assert plant[f"{k}_stderr"] < 0.01 * TRUTH[k], k
    assert (identified / "id" / "identify.png").stat().st_size > 10_000


@pytest.mark.slow  # shares the plant test above
def test_plant_file_feeds_evaluate_and_robust_sigma_builds_the_box(identified, capsys):
    from espijax import plant_grid, read_plant_file, sigma_box
    from espijax.cli import main

    path = identified / "id" / "plant.json"
    plant, stderr = read_plant_file(str(path))
    assert main(["evaluate", "--variant", "2", "--plant-file", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["problem"]["plant"] == {k: getattr(plant, k) for k in ej.PLANT_KEYS}
    box = sigma_box(plant, stderr, 2.0)
    grid = plant_grid(plant, box)
    assert len(grid.K) == 2 ** len(stderr)  # the corners of the ±2σ box
    for k, (lo, hi) in box.items():
        assert hi == pytest.approx(getattr(plant, k) + 2 * stderr[k])
        assert lo == pytest.approx(max(getattr(plant, k) - 2 * stderr[k], 0.0))
    assert main(["optimize", "--variant", "2", "--robust-sigma", "2"]) == 2
    assert "--plant-file" in capsys.readouterr().err
