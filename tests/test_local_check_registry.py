"""The local check off the thesis problem (issue 33, item 5): on a registry of changed problems
(dampers, weights, bands, references) every certified best point is a verified local optimum, or
its check says why it is not. Before, the polish stopped short (ESπ2 with the damped plant: a
feasible probe 4.3e-8 lower; with w_N = 150/(s+20)³: 1.2e-7 lower) and the check said only
"NOT verified"."""

from __future__ import annotations

import json

import pytest

import espijax as ej

REGISTRY = {
    "dampers": {"plant": ej.Plant(dK=0.8, dtheta=0.3, dq=0.05)},
    "weight KN=150, wc=20": {"weight": ej.Weight(KN=150.0, wc=20.0)},
    "weight KN=300, wc=200": {"weight": ej.Weight(KN=300.0, wc=200.0)},
    "band 7 dB": {"band": 7.0},
    "reference Kv=100, zeta=1": {"ref": ej.Reference(Kv=100.0, zeta=1.0)},
}
#: the issue's two cases: verified after a further polish (measured: one round each)
MUST_VERIFY = {("dampers", 2), ("weight KN=150, wc=20", 2)}
#: issue 33 item 5's ESπ4 case: it drifts along the band towards m → 0 (m from 0.0067 to 0.00045 in four further
#: polishes, J still falling), an infimum the thesis set's open parameter space does not attain; the check says so
AT_AN_EDGE = {("weight KN=150, wc=20", 4): "m → 0"}


@pytest.mark.slow  # five problems × ESπ1-4, 16 starts: ~60 s warm, ~3 min cold on 2 shared cores
@pytest.mark.parametrize("name", REGISTRY, ids=list(REGISTRY))
def test_every_certified_optimum_of_a_changed_problem_is_verified_or_says_why(name):
    results = ej.optimize([1, 2, 3, 4], starts=16, **REGISTRY[name])
    assert any(r.best is not None for r in results), name
    for r in results:
        if r.best is None:
            continue
        lc = r.local_check
        doc = json.loads(json.dumps(lc.to_json()))  # the JSON form: no probe point, the rounds and the reason
        assert set(doc) == {"probes", "feasible_probes", "best_relative_improvement", "radii", "verified"} | {
            "polish_rounds",
            "reason",
        }
        if (name, r.variant) in MUST_VERIFY:
            assert lc.verified and lc.polish_rounds >= 1, (name, r.variant, lc)
        if (name, r.variant) in AT_AN_EDGE:
            assert not lc.verified and f"the infimum lies towards {AT_AN_EDGE[name, r.variant]}" in lc.reason, lc
        if lc.verified:
            assert lc.reason is None and lc.best_relative_improvement <= 1e-9
        else:  # the rounds ran out or the polish stalled: the check names which, with the figures
            assert lc.polish_rounds >= 1 and lc.reason, (name, r.variant, lc)
            assert "still improving" in lc.reason or "no certified progress" in lc.reason, lc.reason
