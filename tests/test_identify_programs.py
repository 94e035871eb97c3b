"""The identification's compiled programs are shared between data of nearby lengths: the record fit and
the H1 fit's polish pad their bins to a bucket (`bucket_size`) with bins of weight exactly 0, so that a
second record of another length neither traces nor compiles; and the padding changes no fit (slow: the
padded fit against the unpadded one, each its own compiled program)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import LSIM_TRUTH, lsim_series

import espijax as ej
import espijax.identification._fit as fit_module
import espijax.identification._record as record_module
from espijax.identification import FRFData, fit_record, identify, plant_responses, read_measurements, record_spectra
from espijax.identification._model import bucket_size

P = np.array([LSIM_TRUTH[k] for k in ej.PLANT_KEYS])


class _Stop(Exception):
    pass


def test_bucket_sizes_cover_every_length_with_at_most_a_fifth_of_padding():
    sizes = {bucket_size(n) for n in range(1, 40_000)}
    assert all(n <= bucket_size(n) <= max(64, 1.19 * n) for n in range(1, 40_000))
    assert all(bucket_size(s) == s for s in sizes)  # a bucket is its own bucket
    assert len([s for s in sizes if 4096 <= s < 8192]) == 4  # a few per octave: programs are shared


def _series(n: int, rate: float = 1000.0):
    """A record of n samples: only its length matters here (the fit is stopped before it runs)."""
    t = np.arange(n) / rate
    u = np.random.default_rng(1).standard_normal(n)
    outputs = {"q": np.cos(t), "theta": np.sin(t)}
    return ej.TimeSeries(u, outputs, rate, 2 * np.pi * rate / 20, "synthetic")


def test_records_of_nearby_lengths_run_one_record_fit_program(monkeypatch):
    calls = []

    def spy(coords, fitted, fixed, logged, omega, u, y, w, period, hold):
        calls.append((omega.shape, u.shape, y.shape, w.shape, omega, w))
        raise _Stop

    monkeypatch.setattr(record_module, "_record_lm", spy)
    starts = np.tile(P, (2, 1))
    for n in (4000, 4100):  # 200 and 205 bins up to 2π·rate/20 (the bucket of 216)
        spectra = record_spectra(_series(n), "zoh")
        with pytest.raises(_Stop):
            fit_record(spectra, starts, np.ones(6, bool), np.zeros(6))
        bins = spectra.omega.size
        *_, omega, w = calls[-1]
        assert np.all(w[:, :bins] > 0) and np.all(w[:, bins:] == 0)  # the padding weighs exactly nothing
        assert np.all(omega[bins:] == spectra.omega[-1])  # at a frequency of the record's: a finite model
    assert calls[0][:4] == calls[1][:4] and calls[0][0] == (bucket_size(205),)  # one signature: one program


def test_frequency_responses_of_nearby_lengths_run_one_polish_program(monkeypatch):
    shapes, real = [], fit_module._lm

    def spy(z0, iterations, fitted, fixed, logged, omega, data, sqrt_w, present, period, hold):
        if iterations == fit_module.SCREEN_ITERATIONS:  # the screen: always SCREEN_BINS (the real program)
            return real(z0, iterations, fitted, fixed, logged, omega, data, sqrt_w, present, period, hold=hold)
        shapes.append((omega.shape, data.shape, sqrt_w.shape))
        assert np.all(sqrt_w[:, n:] == 0) and np.all(sqrt_w[:, :n] > 0)  # the padding weighs exactly nothing
        raise _Stop

    spy.prefetch = real.prefetch
    monkeypatch.setattr(fit_module, "_lm", spy)
    for n in (70, 75):
        omega = np.logspace(0, 2.5, n)
        q, th = (np.asarray(x) for x in plant_responses(P, omega))
        with pytest.raises(_Stop):
            identify(FRFData(omega, {"q": q, "theta": th}, {"q": None, "theta": None}, "synthetic"))
    assert shapes[0] == shapes[1] == ((77,), (2, 77), (2, 77))


@pytest.mark.slow
@pytest.mark.parametrize("hold", ["zoh", "foh"])
def test_the_padded_record_fit_is_the_unpadded_one(tmp_path, monkeypatch, hold):
    """The bucketed record fit against the same fit on exactly the record's bins (another program)."""
    data, _ = read_measurements(lsim_series(tmp_path / "s.csv", hold), segment_seconds=2.0)
    rng = np.random.default_rng(5)  # sensor noise: residuals well above rounding, so the fits are comparable
    noisy = {y: x + 1e-3 * x.std() * rng.standard_normal(x.size) for y, x in data.series.outputs.items()}
    spectra = record_spectra(data.series._replace(outputs=noisy), hold)
    assert bucket_size(spectra.omega.size) > spectra.omega.size  # the fit below is padded
    starts = np.tile(P * 1.01, (2, 1))
    padded = fit_record(spectra, starts, np.ones(6, bool), np.zeros(6))
    monkeypatch.setattr(record_module, "bucket_size", lambda n: n)
    exact = fit_record(spectra, starts, np.ones(6, bool), np.zeros(6))
    # two programs (their sums in another order) stop the same descent within rounding: far inside the
    # solver's own tolerance (its relative cost step 1e-10: ~1e-5 standard errors)
    assert np.all(np.abs(padded.params - exact.params) <= 1e-6 * exact.stderr)
    np.testing.assert_allclose(padded.params, exact.params, rtol=1e-10)
    np.testing.assert_allclose(padded.stderr, exact.stderr, rtol=1e-9)
    assert padded.score == pytest.approx(exact.score, rel=1e-12) and padded.bins == exact.bins
    assert padded.adequacy.statistic == pytest.approx(exact.adequacy.statistic, rel=1e-9)


@pytest.mark.slow
def test_the_padded_h1_polish_is_the_unpadded_one(monkeypatch):
    omega = np.logspace(0, 2.5, 60)
    q, th = (np.asarray(x) for x in plant_responses(P, omega))
    rng = np.random.default_rng(3)
    q, th = (h * np.exp(0.01 * (rng.standard_normal(60) + 1j * rng.standard_normal(60))) for h in (q, th))
    data = FRFData(omega, {"q": q, "theta": th}, {"q": None, "theta": None}, "synthetic")
    padded = identify(data)
    monkeypatch.setattr(fit_module, "bucket_size", lambda n: n)
    exact = identify(data)
    assert padded.params == pytest.approx(exact.params, rel=1e-12)
    assert padded.stderr == pytest.approx(exact.stderr, rel=1e-9)
    assert padded.adequacy.statistic == pytest.approx(exact.adequacy.statistic, rel=1e-9)
