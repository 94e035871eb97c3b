"""A frequency response of sampled data fitted under its hold (``identify --rate HZ --hold``), and the
adequacy test on every fit: a model that does not fit the data says so, in the output and in
plant.json, and its standard errors are refused for a robust box (issue 33, item 2)."""

from __future__ import annotations

import contextlib
import csv
import io
import json

import mpmath
import numpy as np
import pytest
from conftest import LSIM_TRUTH

import espijax as ej
from espijax.identification import FRFData, chi2_sf_even, whiteness, write_frf_csv

RATE = 500.0  # Hz: the zero-order hold's half-sample delay is 18° of phase at 316 rad/s
OMEGA = np.logspace(0, 2.5, 60)  # the bins of test_identify.py's synthetic data: the same compiled fit
NOISE = 0.01  # on the complex log of the responses: 1 % in magnitude, 0.57° in phase


def zoh_frf(seed: int = 3) -> FRFData:
    """The damped plant sampled at `RATE` under a zero-order hold, from scipy's expm of the block
    matrix [[A T, b T], [0, 0]] (Φ, Γ; the state space written out from `Plant`'s equations, not
    espijax's), q/u and θ/u = C (zI - Φ)⁻¹ Γ at z = e^{jωT}, with log-normal noise."""
    from scipy.linalg import expm

    M, B, K, dK, dth, dq = (LSIM_TRUTH[k] for k in ("M", "B", "K", "dK", "dtheta", "dq"))
    A = np.array(
        [[0, 1, 0, 0], [-K / M, -(dK + dq) / M, K / M, dK / M], [0, 0, 0, 1], [K / B, dK / B, -K / B, -(dK + dth) / B]]
    )
    T = 1.0 / RATE
    block = np.zeros((5, 5))
    block[:4, :4], block[:4, 4] = A * T, np.array([0, 0, 0, 1 / B]) * T
    e = expm(block)
    x = np.array([np.linalg.solve(z * np.eye(4) - e[:4, :4], e[:4, 4]) for z in np.exp(1j * OMEGA * T)])
    rng = np.random.default_rng(seed)
    out = {}
    for y, col in (("q", 0), ("theta", 2)):
        out[y] = x[:, col] * np.exp(NOISE * (rng.standard_normal(OMEGA.size) + 1j * rng.standard_normal(OMEGA.size)))
    return FRFData(OMEGA, out, {"q": None, "theta": None}, "zoh")


@pytest.fixture(scope="module")
def continuous_fit(tmp_path_factory):
    """``identify frf.csv --progress always`` of the zoh data without a rate (the old behaviour: the
    continuous plant): its exit code, stdout, stderr and output folder."""
    from espijax.cli import main

    folder = tmp_path_factory.mktemp("frf")
    path = write_frf_csv(folder / "frf.csv", zoh_frf())
    out, err = io.StringIO(), io.StringIO()  # capsys is per test: the streams caught by hand
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["identify", str(path), "--out", str(folder / "none"), "--progress", "always"])
    return path, code, out.getvalue(), err.getvalue(), folder / "none"


@pytest.mark.slow  # three fits (zoh, foh, none) of 60 bins: 20 s on 2 shared cores
def test_a_sampled_frf_is_fitted_under_the_hold_its_likelihood_picks(tmp_path, capsys):
    """With its rate the zoh data's hold is found (the lowest score of the three) and the plant comes
    back within 3 standard errors, the model adequate."""
    from espijax.cli import main

    path = write_frf_csv(tmp_path / "frf.csv", zoh_frf())
    assert main(["identify", str(path), "--rate", str(RATE), "--out", str(tmp_path / "o"), "--json"]) == 0
    problem = json.loads(capsys.readouterr().out)["problem"]
    assert problem["hold"] == "zoh" == min(problem["hold_scores"], key=problem["hold_scores"].get)
    assert problem["rate_hz"] == RATE
    doc = json.loads((tmp_path / "o" / "plant.json").read_text())
    assert doc["model_adequate"] is True and doc["adequacy_p_value"] >= 0.01
    for k, v in LSIM_TRUTH.items():
        assert abs(doc[k] - v) <= 3 * doc[f"{k}_stderr"], (k, doc[k], doc[f"{k}_stderr"])


def test_the_continuous_fit_of_sampled_data_is_called_inadequate(continuous_fit):
    """The continuous plant fitted to zoh data (the issue's frf.csv case) is off by many of its own
    standard errors; the adequacy test says so in plant.json and the text, and warns of the errors."""
    _, code, out, err, folder = continuous_fit
    assert code == 0
    wrong = json.loads((folder / "plant.json").read_text())
    assert wrong["model_adequate"] is False and wrong["adequacy_p_value"] < 1e-6
    assert max(abs(wrong[k] - v) / wrong[f"{k}_stderr"] for k, v in LSIM_TRUTH.items() if wrong[f"{k}_stderr"]) > 5
    assert "MODEL INADEQUATE" in out and "NOT trustworthy" in out
    assert "hold: none (no --rate: the continuous plant)" in out
    assert "H1 fit" in err and "whiteness p =" in err  # the progress lines, on stderr


def test_an_inadequate_fits_errors_build_no_robust_box(continuous_fit, capsys):
    from espijax.cli import main

    plant = str(continuous_fit[4] / "plant.json")
    assert main(["optimize", "--variant", "2", "--plant-file", plant, "--robust-sigma", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "adequacy test" in err and plant in err, err
    doc = json.loads(open(plant).read())
    doc["model_adequate"] = True  # the same file, marked adequate: the box is built
    ok = continuous_fit[4] / "adequate.json"
    ok.write_text(json.dumps(doc))
    plant, stderr = ej.read_plant_file(str(ok))
    assert len(ej.sigma_box(plant, stderr, 2.0)) == 6


REFUSED = {
    "sampled hold without a rate": (["--hold", "zoh"], "--rate"),
    "a bin above the Nyquist frequency": (["--rate", "100"], "row 61"),  # π·100 = 314 rad/s < 316, the last bin
    "rate out of range": (["--rate", "0"], "--rate"),
}


@pytest.mark.parametrize("case", REFUSED, ids=list(REFUSED))
def test_a_bad_rate_or_hold_of_an_frf_is_refused_in_one_line(tmp_path, capsys, case):
    from espijax.cli import main

    path = write_frf_csv(tmp_path / "frf.csv", zoh_frf())
    args, where = REFUSED[case]
    assert main(["identify", str(path), "--out", str(tmp_path / "o"), *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("espijax: error:") and where in err, err
    assert not (tmp_path / "o").exists()


def test_a_rate_with_a_time_series_is_refused(tmp_path, capsys):
    from espijax.cli import main

    path = tmp_path / "s.csv"
    path.write_text("time_s,u,q,theta\n" + "".join(f"{i / 100},0,0,0\n" for i in range(200)))
    assert main(["identify", str(path), "--rate", "100", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--rate" in err and "own rate" in err, err


@pytest.mark.parametrize("bad", ['"no"', "1", "null"])
def test_a_plant_files_adequacy_keys_are_checked(tmp_path, capsys, bad):
    path = tmp_path / "plant.json"
    path.write_text(f'{{"M": 1, "B": 0.6, "K": 374, "model_adequate": {bad}}}')
    with pytest.raises(ej.InputError, match="model_adequate"):
        ej.read_plant_file(str(path))


def test_the_chi2_tail_equals_mpmaths():
    for x, dof in ((0.5, 2), (10.0, 10), (47.2, 40), (120.0, 40), (5000.0, 40)):
        ref = float(mpmath.gammainc(dof / 2, x / 2, regularized=True))  # the upper tail Q(k/2, x/2)
        assert chi2_sf_even(x, dof) == pytest.approx(ref, rel=1e-12, abs=1e-300), (x, dof)


def test_whiteness_passes_noise_and_fails_a_smooth_residual():
    """Independent normals pass at the level (seeds fixed); the same noise plus a slow ripple of a
    tenth of its size over 2000 bins (a misfit no single bin shows) fails, and so does a constant offset."""
    rng = np.random.default_rng(0)
    noise = [rng.standard_normal(2000) for _ in range(4)]
    assert whiteness(noise, 1).adequate and whiteness(noise, 3).adequate
    ripple = 0.3 * np.sin(np.linspace(0, 6 * np.pi, 2000))
    assert not whiteness([e + ripple for e in noise], 3).adequate
    assert not whiteness([e + 0.3 for e in noise], 3).adequate


def _series_csv(path, test) -> str:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s", "u", "q", "theta"])
        w.writerows(zip(test.time, test.u, test.q, test.theta, strict=True))
    return str(path)


@pytest.mark.slow  # 40 plant tests of 6 s at 500 Hz, each fitted twice: 40 s warm, 90 s cold on 2 shared cores
def test_the_standard_errors_of_a_multisine_plant_test_cover_the_truth_in_40_seeds(tmp_path):
    """The testbed's plant test (a periodic multisine from its periodic steady state) fitted by the record
    fit and by H1 alone (whole periods, unwindowed: the path of an frf.csv): in 40 fixed seeds every
    parameter lies within 2 standard errors of the truth in at least 36 (90 %; 95.4 % expected of honest
    errors). Measured: record 39-40 of 40, H1 38-40 of 40. The noise excitation before (Hann segments)
    left H1 a leakage bias at the resonance (issue 33: 5 standard errors in M)."""
    inside = {m: dict.fromkeys(LSIM_TRUTH, 0) for m in ("record", "h1")}
    for seed in range(40):
        test = ej.plant_test(ej.Plant(**LSIM_TRUTH), seconds=6.0, rate=500.0, seed=seed)
        data, info = ej.read_measurements(_series_csv(tmp_path / "s.csv", test), hold="zoh")
        assert info["periodic"] and info["segments"] == 6
        for method in inside:
            r = ej.identify(data, method=method)
            for k, v in LSIM_TRUTH.items():
                inside[method][k] += abs(r.params[k] - v) <= 2 * r.stderr[k]
    assert all(n >= 36 for m in inside.values() for n in m.values()), inside


def test_the_multisine_plant_test_is_periodic_from_its_first_sample():
    """Started in its periodic steady state, the joint repeats each period: the true states of the
    plant test's first and last periods agree to rounding (sensor noise off), and u repeats exactly."""
    test = ej.plant_test(ej.Plant(**LSIM_TRUTH), seconds=1.0, rate=500.0, sensor_psd=0.0)
    period, periods = ej.multisine_periods(test.time.size, 500.0)
    assert periods == 10 and period * periods == test.time.size == 500  # 6-9 periods do not divide 500
    for signal in (test.u, test.q, test.theta):
        assert np.max(np.abs(signal[:period] - signal[-period:])) <= 1e-12 * np.max(np.abs(signal))
    assert ej.periodic_excitation(test.u) == period
    noise = ej.plant_test(ej.Plant(**LSIM_TRUTH), seconds=1.0, rate=500.0, excitation="noise")
    assert ej.periodic_excitation(noise.u) is None
