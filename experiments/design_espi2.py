"""Worked example: ESπ2 with a frequency-dependent band and a heavier reference, three ways to sense τ_ext.

    python experiments/design_espi2.py

Reads experiments/problems/espi2_band.toml (ESπ2 as implemented on the damped joint, free parameter
set, ±2 dB below 5 rad/s and ±6 dB above of a reference with M_V = 1.5 M, on a user grid) and tunes
it three times, changing only how the law gets the external torque (the thesis's outlook, Chapter 5):

- a torque sensor (the file's block, reading τ_ext),
- a momentum observer of gain K_O = 100 1/s (reading q and θ only),
- a link accelerometer, ``τ̂ = M q̈_meas - K (θ_n - q_n)`` (reading q, θ and q̈).

Each certified point is proven in exact arithmetic; a sensing whose starts all miss a hard goal is
reported as not certified, with the goal and by how much (no start met it: not a proof that no
controller can). Exit 0 when the torque-sensor problem is certified and every certified point is proven.
The objective counts the encoder noise and τ_ext (the MISO noise model's row); the noise of the
torque sensor or accelerometer itself is not weighted.
"""

import sys
from pathlib import Path

import espijax as ej

PROBLEM = Path(__file__).parent / "problems" / "espi2_band.toml"
CORNERS = {"velocity_corner": 500.0, "derivative_corner": 500.0}


def sensings(base: ej.DesignProblem) -> dict:
    """The file's problem with each way of sensing τ_ext."""
    blocks = {
        "torque sensor": (ej.EspiBlock(2, **CORNERS), ("q", "theta", "tau_ext_measured")),
        "observer K_O = 100": (ej.EspiBlock(2, **CORNERS, observer_gain=100.0), ("q", "theta")),
        "accelerometer": (ej.EspiBlock(2, **CORNERS, accelerometer=True), ("q", "theta", "ddq")),
    }
    return {
        name: ej.DesignProblem(base.plant, (ej.Feedback(b, reads, (False,) * len(reads)),), base.params, base.goals)
        for name, (b, reads) in blocks.items()
    }


def main() -> int:
    base, tables = ej.read_problem(str(PROBLEM))
    options = ej.tune_options(tables)
    ok = True
    print(f"{'τ_ext from':<20} {'‖[w_N u/n_q, w_N u/n_θ, u/τ_ext]‖∞':>36}  certified  proven  Kq, Km, Dq, m")
    for name, problem in sensings(base).items():
        r = ej.tune(problem, **options)
        proof = ej.prove_design(problem.description(), r.values)
        v = r.values
        params = ", ".join(f"{v[k]:.5g}" for k in ("Kq", "Km", "Dq", "m"))
        if r.certified:
            ok &= proof.proven
            print(f"{name:<20} {r.objective:>36.9g}  {'yes':>9}  {('yes' if proof.proven else 'NO'):>6}  {params}")
        else:
            ok &= name != "torque sensor"
            excess = r.certificate["goals"]["impedance_band"]["grid_excess_db"]
            print(f"{name:<20} {'—':>36}  {'no':>9}  {'—':>6}  none of {r.starts} starts met the band "
                  f"(closest: {excess:+.3g} dB outside)")  # fmt: skip
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
