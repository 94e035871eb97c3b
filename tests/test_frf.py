"""H1 estimator, coherence and windows (eqs. 2.23-2.26) against scipy's filters and closed forms."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from espijax import exponential, h1_estimate, hann

RATE = 3000.0  # Hz, the testbed's controller rate (Section 4.2)


def _filtered_noise(b, a, n, seed=0):
    rng = np.random.default_rng(seed)
    e = rng.standard_normal(n)
    return e, scipy.signal.lfilter(b, a, e)


def test_h1_recovers_a_known_digital_filter():
    # a lightly damped 2nd-order IIR (resonance near 300 Hz) driven by white noise
    b, a = scipy.signal.iirpeak(300.0, Q=5.0, fs=RATE)
    e, y = _filtered_noise(b, a, 1024 * 128)
    est = h1_estimate(e, y, RATE, 1024, overlap=0.5)
    _, ref = scipy.signal.freqz(b, a, worN=est.omega / RATE)  # rad/sample
    band = np.abs(ref) > 0.05  # away from the zeros at DC and Nyquist, where the relative error has no scale
    err = np.abs(est.h1[band] - ref[band]) / np.abs(ref[band])
    # H1 is unbiased for noise-free outputs; the residue is Hann leakage (~ bandwidth/bin spacing)
    # and the random error of 255 averages: measured 0.86 % worst, 0.04 % median
    assert np.max(err) < 0.05 and np.median(err) < 0.01
    assert est.segments == 255


def test_coherence_is_one_without_noise_and_falls_with_output_noise():
    b = scipy.signal.firwin(9, 0.3)  # short FIR: little leakage over 1024-sample segments
    e, y = _filtered_noise(b, [1.0], 1024 * 64, seed=1)
    clean = h1_estimate(e, y, RATE, 1024)
    band = np.abs(scipy.signal.freqz(b, 1, worN=clean.omega / RATE)[1]) > 0.1
    assert np.min(clean.coherence[band]) > 0.99  # measured 0.9996: leakage of the 9-tap impulse response
    # output noise with the same power as the response: γ² -> S_yy / (S_yy + S_nn)
    rng = np.random.default_rng(2)
    noisy = h1_estimate(e, y + rng.standard_normal(y.size) * np.std(y) * 1.0, RATE, 1024)
    H2 = np.abs(scipy.signal.freqz(b, 1, worN=noisy.omega / RATE)[1]) ** 2
    snr = H2 / np.mean(H2)  # S_yy(ω)/S_nn with white noise of the response's mean power
    expected = snr / (1 + snr)
    assert np.median(np.abs(noisy.coherence[band] - expected[band])) < 0.05
    assert np.median(noisy.coherence[band]) < 0.8


def test_one_segment_has_coherence_one_whatever_the_data():
    rng = np.random.default_rng(3)
    e, y = rng.standard_normal(512), rng.standard_normal(512)  # unrelated signals
    est = h1_estimate(e, y, RATE, 512)
    assert est.segments == 1
    np.testing.assert_allclose(est.coherence[1:-1], 1.0, rtol=1e-12)  # (2.24) with N = 1
    many = h1_estimate(np.tile(e, 8) + rng.standard_normal(4096), rng.standard_normal(4096), RATE, 512)
    assert np.median(many.coherence) < 0.5  # averaging reveals that they are unrelated


def test_windows_follow_the_thesis_equations():
    L = 64
    w = hann(L)
    n = np.arange(L)
    np.testing.assert_allclose(w, 0.5 * (1 - np.cos(2 * np.pi * n / L)), rtol=0, atol=1e-15)  # (2.25)
    assert w[0] == 0.0 and w[L // 2] == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(w[1:], w[1:][::-1], atol=1e-15)  # periodic: symmetric about L/2
    assert np.mean(w) == pytest.approx(0.5, abs=1e-15)  # coherent gain of the periodic Hann window
    x = exponential(L, 0.25)
    assert x[0] == 1.0 and x[16] == pytest.approx(np.exp(-1.0), rel=1e-15)  # (2.26): n = L τ gives 1/e
    np.testing.assert_allclose(np.diff(np.log(x)), -1 / (L * 0.25), rtol=1e-12)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"segment": 1}, "segment"),
        ({"segment": 4096}, "segment"),
        ({"segment": 64, "overlap": 1.0}, "overlap"),
        ({"segment": 64, "window": np.ones(10)}, "window"),
    ],
)
def test_bad_estimator_input_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        h1_estimate(np.zeros(1000), np.zeros(1000), RATE, **kwargs)
