"""Worked example: a motor-side PID with a derivative filter on the damped flexible joint.

    python experiments/design_pid_joint.py [--json]

Reads experiments/problems/pid_joint.toml (the plant, the PID on θ, the thesis band on the link
compliance, M_S ≤ 2 dB, pole damping ≥ 0.05), tunes it, certifies the point with the exact
machinery and proves it in exact rational arithmetic. Exit 0 when the point is certified and
proven, 1 otherwise. The same run from the command line:
``espijax optimize --problem experiments/problems/pid_joint.toml``.
"""

import json
import math
import sys
from pathlib import Path

import espijax as ej

PROBLEM = Path(__file__).parent / "problems" / "pid_joint.toml"


def main() -> int:
    problem, tables = ej.read_problem(str(PROBLEM))
    result = ej.tune(problem, **ej.tune_options(tables))
    proof = ej.prove_design(problem.description(), result.values)
    summary = {
        "certified": result.certified,
        "proven": proof.proven,
        "unproven": list(proof.unproven),
        "values": result.values,
        "objective": result.objective,
        "goals": result.certificate["goals"],
    }
    if "--json" in sys.argv[1:]:
        print(json.dumps(summary, default=str))
    else:
        unproven = ", ".join(proof.unproven) or "none"
        print(f"{PROBLEM.name}: certified {result.certified}, proven {proof.proven} (unproven: {unproven})")
        print("  " + ", ".join(f"{k} = {v:.6g}" for k, v in result.values.items()))
        ms = result.certificate["goals"]["M_S"]["value"]
        band = result.certificate["goals"]["impedance_band"]["grid_excess_db"]
        ms_db = 20 * math.log10(ms)
        print(f"  ‖[w_N u/n_θ, u/τ_ext]‖∞ = {result.objective:.6g}, M_S = {ms_db:.3f} dB, band excess {band:+.3g} dB")
    return 0 if result.certified and proof.proven else 1


if __name__ == "__main__":
    sys.exit(main())
