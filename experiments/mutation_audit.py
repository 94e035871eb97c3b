"""A mutation audit anyone can rerun (outside CI): bugs of the kind a real bug looks like, each applied
to a scratch copy of the package, the tests that cover its stage run against it; a mutant is killed
when some test fails (or the run errors).

    python experiments/mutation_audit.py                 # every mutant (CPU heavy: ~1-3 min a mutant)
    python experiments/mutation_audit.py --list          # the mutants, no run
    python experiments/mutation_audit.py --only routh-zero,grid-1000
    python experiments/mutation_audit.py --timeout 600

Each mutant is (name, stage, file, old text, new text, test files). The old text must occur in the
file (the first occurrence is replaced): a mutant whose text is gone (the code moved on) is reported
as "stale", not counted. The scratch copy holds espijax/, tests/ and pyproject.toml; the tests run
there with ``PYTHONPATH`` on the copy, so the installed espijax is never touched. The score is
killed / (killed + survived); a mutant whose tests time out is not scored.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).resolve().parents[1]

# the covering tests of each stage
PROOF = ("tests/test_proof.py", "tests/test_mutation_kills.py", "tests/test_float64_limits.py")
MODEL = ("tests/test_model.py", "tests/test_validation.py", "tests/test_api_types.py")
RESPONSE = ("tests/test_peak.py", "tests/test_model.py", "tests/test_float64_limits.py", "tests/test_mutation_kills.py")
TUNING = ("tests/test_optimize.py", "tests/test_mutation_kills.py", "tests/test_sensitivity.py")
ROBUST = ("tests/test_robust.py", "tests/test_price.py", "tests/test_mutation_kills.py")
TESTBED = ("tests/test_testbed.py", "tests/test_export.py", "tests/test_mutation_kills.py")
IDENT = ("tests/test_identify_kills.py", "tests/test_identify.py", "tests/test_frf.py")
IDENT_ADEQUACY = ("tests/test_identify_adequacy.py", *IDENT)
DESIGN = ("tests/test_design.py", "tests/test_design_polish.py")
CLI = ("tests/test_cli.py", "tests/test_json.py", "tests/test_mutation_kills.py")


class Mutant(NamedTuple):
    name: str
    stage: str
    file: str
    old: str
    new: str
    tests: tuple[str, ...]


M = Mutant
# fmt: off
MUTANTS = [
    # ---- proof (the survivors first) ----
    M("routh-zero", "proof", "espijax/proof/_sturm.py",
      "return None if any(x == 0 for x in column) else column", "return column", PROOF),
    M("count-roots-minus-inf", "proof", "espijax/proof/_sturm.py",
      "* (-1) ** (len(q) - 1) for q in seq)", " for q in seq)", PROOF),  # −∞ read as +∞
    M("band-interval-end", "proof", "espijax/proof/_bounds.py",
      "a, b = interval[0] ** 2, interval[1] ** 2", "a, b = interval[0] ** 2, interval[1] ** 2 * Fraction(99, 100)",
      PROOF),
    M("band-bracket-decides", "proof", "espijax/proof/_bounds.py",
      "return r2 ** (10 * self.q) <= Fraction(10) ** self.p", "return True", PROOF),
    M("enclosure-ulp-inward", "proof", "espijax/proof/_bounds.py",
      "    while y > 0 and Fraction(math.nextafter(y, 0.0)) ** 2 >= r:\n"
      "        y = math.nextafter(y, 0.0)\n    return y",
      "    while y > 0 and Fraction(math.nextafter(y, 0.0)) ** 2 >= r:\n        y = math.nextafter(y, 0.0)\n"
      "    return math.nextafter(y, 0.0)", PROOF),
    M("plant-set-best-plant", "proof", "espijax/proof/_prove.py",
      "worst = max(encs, key=", "worst = min(encs, key=", PROOF),
    M("plant-set-any-plant", "proof", "espijax/proof/_prove.py",
      "    if any(v is False for v in values):\n        return False",
      "    if all(v is False for v in values):\n        return False", PROOF),
    M("sturm-sign-changes", "proof", "espijax/proof/_sturm.py",
      "return sum(1 for u, v in zip(nonzero, nonzero[1:], strict=False) if u != v)",
      "return sum(1 for u, v in zip(nonzero, nonzero[1:], strict=False) if u == v)", PROOF),
    M("claim-rtol-upper", "proof", "espijax/proof/_claims.py",
      "if claimed > enc.hi * (1 + CLAIM_RTOL):", "if claimed > enc.hi * (1 + 1e-3):", PROOF),
    M("hinf-limit-ignored", "proof", "espijax/proof/_bounds.py",
      "candidates = [(limit, math.inf), (_exact_value(f, g, Fraction(0)), 0.0)]",
      "candidates = [(_exact_value(f, g, Fraction(0)), 0.0)]", PROOF),
    M("grid-band-side", "proof", "espijax/proof/_bounds.py",
      'side = "upper" if upper is False else "lower"', 'side = "lower" if upper is False else "upper"', PROOF),
    # ---- the grid ----
    M("grid-1000", "response", "espijax/response/_freq.py",
      "np.arange(11.0, 1001.0)", "np.arange(11.0, 1000.0)", RESPONSE),
    M("exact-grid-1000", "proof", "espijax/proof/_bounds.py",
      "tuple(Fraction(k) for k in range(11, 1001))", "tuple(Fraction(k) for k in range(11, 1000))", PROOF),
    # ---- model ----
    M("link-damping", "model", "espijax/model/_params.py", "LINK_DAMPING = 0.7", "LINK_DAMPING = 0.71", MODEL),
    M("eta-damping", "model", "espijax/model/_params.py", "ETA_DAMPING = 0.3", "ETA_DAMPING = 0.31", MODEL),
    M("kq-rule", "model", "espijax/model/_params.py",
      "ref.Kv * (x + 1.0) / x", "ref.Kv * (x + 1.0) / (x + 1e-3)", MODEL),
    M("mass-rule", "model", "espijax/model/_params.py",
      "m = xp.where(has_mass, p2 * plant.M, 0.0)", "m = xp.where(has_mass, p2 * plant.B, 0.0)", MODEL),
    M("validate-band-zero", "model", "espijax/model/_validate.py",
      "if arr is not None and not np.all(np.isfinite(arr) & (arr > 0)):",
      "if arr is not None and not np.all(np.isfinite(arr) & (arr >= 0)):", MODEL),
    M("validate-scalar", "model", "espijax/model/_validate.py",
      "(scalar and arr.ndim != 0)", "(scalar and arr.ndim > 1)", MODEL),
    # ---- response ----
    M("float-routh-zero", "response", "espijax/response/_peak.py",
      "ok = (first > 0) & jnp.isfinite(first)", "ok = (first >= 0) & jnp.isfinite(first)", RESPONSE),
    M("band-excess-min", "response", "espijax/response/_analysis.py",
      "worst = jnp.maximum(up.value, down.value)", "worst = jnp.minimum(up.value, down.value)", RESPONSE + CLI),
    M("grid-margin-no-abs", "response", "espijax/response/_analysis.py",
      "return jnp.max(jnp.abs(impedance_ratio_db(variant, c, plant, ref, omega))) - band",
      "return jnp.max(impedance_ratio_db(variant, c, plant, ref, omega)) - band", RESPONSE),
    M("axis-resolution", "response", "espijax/response/_evaluate.py",
      "AXIS_RESOLUTION = 1e-12", "AXIS_RESOLUTION = 1e-300", RESPONSE),
    M("continuous-below-grid", "response", "espijax/response/_evaluate.py",
      "continuous_margin < grid_margin - 1e-9", "continuous_margin < grid_margin - 1e9", RESPONSE),
    # ---- tuning ----
    M("certify-margin-strict", "tuning", "espijax/tuning/_certify.py",
      "ok = stable & (margin <= 0) & jnp.isfinite(hinf) & finite_z",
      "ok = stable & (margin <= 1e-3) & jnp.isfinite(hinf) & finite_z", TUNING),
    M("certify-any-plant", "tuning", "espijax/tuning/_certify.py",
      "certified=jnp.all(per.certified),", "certified=jnp.any(per.certified),", TUNING),
    M("grid-excess-no-abs", "tuning", "espijax/tuning/_exact.py",
      "return jnp.max(jnp.abs(r_db)) - band", "return jnp.max(r_db) - band", TUNING),
    M("local-check-any", "tuning", "espijax/tuning/_local.py",
      "best = float(np.min(J[feasible])) if feasible.any() else math.inf",
      "best = float(np.max(J[feasible])) if feasible.any() else math.inf", TUNING),
    M("kkt-sign", "tuning", "espijax/tuning/_sensitivity.py",
      "lam = -jnp.linalg.lstsq(A.T, gJ)[0]", "lam = jnp.linalg.lstsq(A.T, gJ)[0]", TUNING),
    M("envelope-dropped", "tuning", "espijax/tuning/_sensitivity.py",
      "finite = bool(np.isfinite(w_peak))", "finite = False", TUNING),
    M("unknown-key-ignored", "tuning", "espijax/tuning/_sensitivity.py",
      "    if unknown:\n        raise InputError(f\"{name}: unknown key",
      "    if False:\n        raise InputError(f\"{name}: unknown key",
      TUNING),
    M("peak-tie-ignored", "tuning", "espijax/tuning/_sensitivity.py", "if len(tied) > 1:", "if len(tied) > 2:", TUNING),
    # ---- robust ----
    M("price-old-definition", "robust", "espijax/_robust.py",
      '"design_plant": {"robust": j_rob, "nominal": j_nom, "relative": j_rob / j_nom - 1},',
      '"design_plant": {"robust": j_rob, "nominal": j_nom, "relative": w_rob / j_nom - 1},', ROBUST),
    M("price-worst-nominal", "robust", "espijax/_robust.py",
      'w_nom = max(row["nominal"]["hinf"] for row in table)', 'w_nom = min(row["nominal"]["hinf"] for row in table)',
      ROBUST),
    # ---- testbed ----
    M("export-bt", "testbed", "espijax/testbed/_export.py",
      '"B": rows(self.B),', '"B": rows(np.reshape(self.B.T, self.B.shape)),', TESTBED),
    M("tustin-half", "testbed", "espijax/testbed/_discrete.py",
      "np.eye(A.shape[0]) + 0.5 * T * A", "np.eye(A.shape[0]) + 0.49 * T * A", TESTBED),
    M("zoh-input", "testbed", "espijax/testbed/_discrete.py", "Bd = np.linalg.solve(ima, T * B)",
      "Bd = np.linalg.solve(ima, 0.99 * T * B)", TESTBED),
    # ---- identification ----
    M("sigma-box-clip", "identification", "espijax/identification/_plant_file.py",
      "lo, hi = p - sigma * se, p + sigma * se", "lo, hi = p - sigma * se, p + 0.5 * sigma * se", IDENT),
    M("coherence-floor", "identification", "espijax/identification/_fit.py",
      "np.where(g >= MIN_COHERENCE, g, 0.0)", "np.where(g >= 0.0, g, 0.0)", IDENT),
    M("hold-flag-swap", "identification", "espijax/identification/_model.py",
      'return np.array([hold == "none", hold == "foh"], dtype=np.float64)',
      'return np.array([hold == "none", hold == "zoh"], dtype=np.float64)',
      IDENT),
    M("record-transient-dropped", "identification", "espijax/identification/_record.py",
      "transient @ z[6:]], axis=1)", "transient @ (0.0 * z[6:])], axis=1)", IDENT),
    M("active-bound-sign", "identification", "espijax/identification/_lm.py",
      "(projected & (z <= 0.0) & (g > 0.0))", "(projected & (z <= 0.0) & (g < 0.0))", IDENT),
    M("chi2-tail-short", "identification", "espijax/identification/_adequacy.py",
      "for i in range(dof // 2)]", "for i in range(dof // 2 - 1)]", IDENT_ADEQUACY),
    # ---- design ----
    M("design-band-excess-min", "design", "espijax/design/_certify.py",
      "excess = float(np.max(np.maximum(r - goal.upper, goal.lower - r)))",
      "excess = float(np.max(np.minimum(r - goal.upper, goal.lower - r)))", DESIGN),
    M("design-best-plant", "design", "espijax/design/_certify.py",
      "worst = int(np.argmax(np.where(np.isnan(values), np.inf, values)))",
      "worst = int(np.argmin(np.where(np.isnan(values), np.inf, values)))", DESIGN),
    M("design-decay-slowest", "design", "espijax/design/_certify.py",
      "value = float(-np.max(p.real)) if p.size else np.inf", "value = float(-np.min(p.real)) if p.size else np.inf",
      DESIGN),
    # ---- cli and JSON ----
    M("json-inf-sign", "cli", "espijax/_json.py", 'return "inf" if x > 0 else "-inf"', 'return "inf"', CLI),
    M("cli-bad-input-code", "cli", "espijax/cli/_main.py",
      'print(f"espijax: error: {_one_line(e)}", file=sys.stderr)\n        return 2',
      'print(f"espijax: error: {_one_line(e)}", file=sys.stderr)\n        return 1', CLI),
    M("cli-positive-zero", "cli", "espijax/cli/_options.py",
      "if not math.isfinite(value) or value <= 0:", "if not math.isfinite(value) or value < 0:", CLI),
    M("evaluate-verdict-float", "cli", "espijax/cli/_evaluate.py",
      'payload.update(exact_stands("evaluate", payload, proofs[0]))', "pass",
      CLI + ("tests/test_float64_limits.py",)),
]
# fmt: on


def _scratch() -> Path:
    """A copy of the package, its tests and pyproject.toml (bytecode caches left behind)."""
    tmp = Path(tempfile.mkdtemp(prefix="espijax-mutant-"))
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(ROOT / "espijax", tmp / "espijax", ignore=ignore)
    shutil.copytree(ROOT / "tests", tmp / "tests", ignore=ignore)
    shutil.copy(ROOT / "pyproject.toml", tmp / "pyproject.toml")
    return tmp


def run_mutant(m: Mutant, timeout: float) -> tuple[str, float, str]:
    """``(verdict, seconds, detail)``: killed, survived, stale or timeout (neither: not scored)."""
    text = (ROOT / m.file).read_text()
    if m.old not in text:
        return "stale", 0.0, "the mutated text is not in the file"
    tmp = _scratch()
    try:
        (tmp / m.file).write_text(text.replace(m.old, m.new, 1))
        env = {**os.environ, "PYTHONPATH": str(tmp)}
        cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *m.tests]
        t0 = time.perf_counter()
        # a session of its own: on a timeout the whole group goes (the suite's second pytest process too)
        proc = subprocess.Popen(cmd, cwd=tmp, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)  # fmt: skip
        try:
            stdout, _ = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:  # not a kill: the tests did not finish
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            return "timeout", time.perf_counter() - t0, f"timed out after {timeout:g} s"
        seconds = time.perf_counter() - t0
        lines = stdout.strip().splitlines() or [""]
        detail = next((ln for ln in lines if ln.startswith(("FAILED", "ERROR"))), lines[-1])
        return ("survived" if proc.returncode == 0 else "killed"), seconds, detail[:110]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", help="comma-separated mutant names")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per mutant's test run (default 900)")
    args = ap.parse_args(argv)
    chosen = MUTANTS
    if args.only:
        names = set(args.only.split(","))
        unknown = names - {m.name for m in MUTANTS}
        if unknown:
            print(f"mutation_audit: error: unknown mutant(s) {', '.join(sorted(unknown))}", file=sys.stderr)
            return 2
        chosen = [m for m in MUTANTS if m.name in names]
    if args.list:
        for m in chosen:
            print(f"{m.name:26s} {m.stage:15s} {m.file}")
        return 0
    counts = {"killed": 0, "survived": 0, "stale": 0, "timeout": 0}
    for m in chosen:
        verdict, seconds, detail = run_mutant(m, args.timeout)
        counts[verdict] += 1
        print(f"{verdict:8s} {m.name:26s} {m.stage:15s} {seconds:6.1f} s  {detail}", flush=True)
    scored = counts["killed"] + counts["survived"]
    score = 100.0 * counts["killed"] / scored if scored else float("nan")
    print(
        f"score: {counts['killed']} of {scored} mutants killed ({score:.1f} %); "
        f"{counts['stale']} stale, {counts['timeout']} timed out (not scored); {len(chosen)} run of {len(MUTANTS)}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
