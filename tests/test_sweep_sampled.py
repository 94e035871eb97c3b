"""Sweeps under the MISO and sampled noise models: the config's ``noise_model``, ``[sensors]`` and
``[sampling]`` (refusals naming the key, the manifest's hash of a siso config unchanged), and a sampled
sweep's optimum re-certified on the sampled loop (slow)."""

from __future__ import annotations

import pytest

import espijax as ej
from espijax import ConfigError
from espijax._sweep import parse_config

BASE = {"variants": [2], "starts": 4, "batch_starts": 4}


def test_a_sampled_sweep_config_is_read_with_the_clis_defaults():
    cfg = parse_config(BASE | {"noise_model": "sampled", "sampling": {"delay": 1.5, "discretisation": "zoh"}})
    assert cfg.sensors == ej.Sensors(None, 500.0, 500.0) and cfg.sampling == ej.Sampling(3000.0, 1.5, "zoh")
    canonical = cfg.canonical()
    assert canonical["noise_model"] == "sampled" and canonical["sampling"]["discretisation"] == "zoh"
    # a config without a noise model keeps the manifest it had: no key added, the same hash
    plain = parse_config(BASE)
    assert plain.sensors is None and plain.sampling is None and "noise_model" not in plain.canonical()
    assert plain.digest() != cfg.digest()
    miso = parse_config(BASE | {"noise_model": "miso", "sensors": {"observer_gain": 200.0}})
    assert miso.sensors.observer_gain == 200.0 and miso.sampling is None


@pytest.mark.parametrize(
    ("extra", "key"),
    [
        ({"noise_model": "zoh"}, "noise_model"),
        ({"sensors": {"velocity_corner": 100.0}}, "sensors"),
        ({"noise_model": "miso", "sampling": {"rate": 1000.0}}, "sampling"),
        ({"noise_model": "sampled", "sampling": {"rate": 300.0}}, "sampling.rate"),
        ({"noise_model": "sampled", "sampling": {"delay": 9}}, "sampling.delay"),
        ({"noise_model": "sampled", "sampling": {"discretisation": "euler"}}, "sampling.discretisation"),
        ({"noise_model": "sampled", "sampling": {"period": 1e-3}}, "period"),
        ({"noise_model": "sampled", "sensors": {"velocity_corner": -1.0}}, "sensors.velocity_corner"),
    ],
)
def test_a_bad_noise_model_in_a_sweep_config_is_refused_naming_the_key(extra, key):
    with pytest.raises(ConfigError, match=key):
        parse_config(BASE | extra)


@pytest.mark.slow
def test_the_price_of_robustness_table_is_read_on_each_plants_sampled_loop():
    # each row is certify_controller on that plant's own sampled loop (its hold equivalent), not the
    # continuous one: ESπ2 of Table 4.1 at 3 kHz with one sample of delay on K = 350 and 400 N m/rad
    from types import SimpleNamespace

    c = ej.from_thesis(2, ej.thesis_vector(2, {"X": 2.7273, "m": 0.3898}))
    sensors, sampling = ej.TESTBED_SENSORS, ej.Sampling(3000.0, 1)
    plants = ej.Plant(K=[350.0, 400.0])
    opt = SimpleNamespace(controller=c)  # the table reads an optimum's controller only
    table = ej.price_of_robustness(2, opt, None, plants, ej.Reference(), ej.Weight(), 6.0, sensors, sampling)
    for row, K in zip(table, (350.0, 400.0), strict=True):
        plant = ej.Plant(K=K)
        want = ej.certify_controller(2, c, plant, sensors=sensors, sampling=sampling)
        assert row["robust"]["hinf"] == want.hinf and row["robust"]["margin_db"] == want.margin_db
        assert row["robust"]["hinf"] != ej.certify_controller(2, c, plant, sensors=sensors).hinf


def test_verify_reads_a_robust_sampled_optimum_on_the_sampled_loop():
    # the document `optimize --variant 2 --noise-model sampled --rate 3000 --delay 1 --plant-range K=350:400
    # --starts 4` wrote (tests/data): its robust points are proven on every plant's sampled loop, its
    # nominal ones on the design plant's; a robust point read on the continuous loop was refuted
    import json
    from pathlib import Path

    from espijax.proof._files import points_of

    doc = json.loads((Path(__file__).parent / "data" / "robust_sampled_optimize.json").read_text())
    points = points_of(doc, "robust_sampled_optimize.json")
    want = {"rate": 3000.0, "delay": 1, "discretisation": "tustin"}
    assert [p.label.split()[1] for p in points] == ["robust"] * 2 + ["nominal"] * 2
    for p in points:
        assert p.problem.sampling == want and p.problem.sensors is not None
        assert len(p.problem.plants) == (3 if "robust" in p.label else 1)
