"""Worked example: a three-mass chain given as a scipy.signal state space, under a fixed-order controller.

    python experiments/design_chain.py

The plant is written here from its equations (three inertias, two springs with dampers; the motor
torque u on the first, τ_ext on the last) as ``scipy.signal.StateSpace`` and handed to espijax
through `espijax.as_lti` (python-control's ``StateSpace`` and ``TransferFunction`` are taken the
same way; neither package is a dependency of espijax). The controller and goals are those of
experiments/problems/three_mass_chain.toml: a second-order transfer function on q1 with free
coefficients; minimise ‖q3/τ_ext‖∞ with ‖w_N u/n_q1‖∞ ≤ 2, M_S ≤ 6 dB and a decay rate ≥ 0.5 1/s.
The script tunes the scipy plant's problem, checks that the file's built-in ``mass_chain`` plant
gives the same exact figures at that point (to 1e-9), and proves the point. Exit 0 when the point
is certified on both, the figures agree, and the proof holds.
"""

import sys
from pathlib import Path

import numpy as np
from scipy import signal

import espijax as ej

PROBLEM = Path(__file__).parent / "problems" / "three_mass_chain.toml"
MASSES, SPRINGS, DAMPERS = (0.6, 0.3, 1.0), (374.0, 800.0), (0.5, 0.2)


def chain_state_space() -> signal.StateSpace:
    """States (q1, q1', q2, q2', q3, q3'); inputs (u, τ_ext); outputs q1..q3, q1'..q3'."""
    A = np.zeros((6, 6))
    for i in range(3):
        A[2 * i, 2 * i + 1] = 1.0
    for j, (k, d) in enumerate(zip(SPRINGS, DAMPERS, strict=True)):  # spring j joins masses j and j + 1
        for a, b in ((j, j + 1), (j + 1, j)):
            A[2 * a + 1, 2 * a] -= k / MASSES[a]
            A[2 * a + 1, 2 * b] += k / MASSES[a]
            A[2 * a + 1, 2 * a + 1] -= d / MASSES[a]
            A[2 * a + 1, 2 * b + 1] += d / MASSES[a]
    B = np.zeros((6, 2))
    B[1, 0], B[5, 1] = 1 / MASSES[0], 1 / MASSES[2]
    C = np.eye(6)[[0, 2, 4, 1, 3, 5]]
    return signal.StateSpace(A, B, C, np.zeros((6, 2)))


def main() -> int:
    builtin, tables = ej.read_problem(str(PROBLEM))
    plant = ej.as_lti(chain_state_space(), inputs=("u", "tau_ext"), outputs=("q1", "q2", "q3", "dq1", "dq2", "dq3"))
    scipy_problem = ej.DesignProblem(plant, builtin.controller, builtin.params, builtin.goals)
    b = ej.tune(scipy_problem, **ej.tune_options(tables))
    a = ej.certify_design(builtin, b.values)  # the same point on the built-in plant
    proof = ej.prove_design(scipy_problem.description(), b.values)
    same = a["certified"] and b.certified and np.isclose(a["objective"], b.objective, rtol=1e-9)
    print(f"scipy StateSpace:    certified {b.certified}, ‖q3/τ_ext‖∞ = {b.objective!r}, proven {proof.proven}")
    print(f"built-in mass_chain: certified {a['certified']}, ‖q3/τ_ext‖∞ = {a['objective']!r} at the same point")
    print("  " + ", ".join(f"{k} = {v!r}" for k, v in b.values.items()))
    return 0 if same and proof.proven else 1


if __name__ == "__main__":
    sys.exit(main())
