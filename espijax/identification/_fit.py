"""The plant fitted to measured responses: weighted least squares on the complex logarithm.

Model (`Plant`, k = K + dK s): with ``d_G = (M s² + dq s + k)(B s² + dθ s + k) - k²``,

    q/u = k / d_G,      θ/u = (M s² + dq s + k) / d_G.

Residuals, for each measured output y and frequency ω_i::

    r = sqrt(w_i) · log(H_y,model(jω_i) / H_y,data(ω_i)),   split into real (log-magnitude)
                                                            and imaginary (phase, wrapped) parts

with ``w_i = γ²/(1 - γ²)`` where a coherence is given (the inverse of the H1 estimate's
log-variance, up to a constant; γ² is capped at 1 - 1e-9; bins with γ² < 0.6 are dropped,
where that approximation fails and sensor noise, not the plant, is measured) and 1 otherwise. Data from a
time series is compared with the *sampled* plant (`sampled_plant_responses`: zero-order
hold at the series' rate), which is what H1 estimates; a frequency-response CSV with the
continuous one.

The fit is Levenberg–Marquardt in JAX (the Jacobian by forward-mode differentiation,
the damping λ multiplied by 1/3 on an accepted step and by 4 on a refused one, at most
200 iterations, stopping where an accepted step changes the cost by less than 1e-13
relative or λ passes 1e12; one compiled program vmapped over the starts). M, B, K are fitted in
logarithms; the dampers linearly and projected onto ≥ 0 (a damper may be 0). Starts:
the low-frequency asymptote gives ``M + B`` (|H| ≈ 1/((M+B) ω²)), the peak of |q/u| ω²
the resonance ω_r² = K (M+B)/(M B); the split M/(M+B) runs over 12 values and the
dampers start at 0 and at 1 % of √(K M).

Standard errors from the Jacobian J of the weighted residuals at the optimum:
``cov = σ² (JᵀJ)⁻¹`` with ``σ² = ‖r‖²/(n - p)`` (n residuals, p fitted parameters),
mapped to physical units (``se(p) = p · se(log p)`` for M, B, K).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from ..model import DAMPERS, PLANT_KEYS, Plant
from ._data import FRFData

#: LM iterations per start, and the number of starts
ITERATIONS = 200
SPLITS = 12
COHERENCE_CAP = 1.0 - 1e-9
#: bins whose coherence is below this carry no weight (the log-variance approximation fails there)
MIN_COHERENCE = 0.9


def plant_responses(p: jax.Array, omega: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(q/u, θ/u)`` at s = jω for the six parameters ``p = (M, B, K, dK, dθ, dq)`` (module docstring)."""
    M, B, K, dK, dth, dq = (p[i] for i in range(6))
    s = 1j * omega
    k = K + dK * s
    link = M * s**2 + dq * s + k
    motor = B * s**2 + dth * s + k
    d = link * motor - k**2
    return k / d, link / d


def sampled_plant_responses(p: jax.Array, omega: jax.Array, period: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(q_k/u_k, θ_k/u_k)`` at z = e^{jωT} of the plant held by a zero-order hold and sampled at T:
    ``C (zI - Φ)⁻¹ Γ`` with ``Φ = e^{AT}``, ``Γ = ∫_0^T e^{At} dt b`` (u_k over [kT, (k+1)T), q_k at kT).

    What H1 estimates from a sampled time series: the continuous model would be off by the
    hold's half-sample delay and more near the Nyquist frequency.
    """
    M, B, K, dK, dth, dq = (p[i] for i in range(6))
    zero, one = jnp.zeros_like(M), jnp.ones_like(M)
    A = jnp.stack(
        [
            jnp.stack([zero, one, zero, zero]),
            jnp.stack([-K / M, -(dK + dq) / M, K / M, dK / M]),
            jnp.stack([zero, zero, zero, one]),
            jnp.stack([K / B, dK / B, -K / B, -(dK + dth) / B]),
        ]
    )
    b = jnp.stack([zero, zero, zero, 1.0 / B])
    block = jnp.zeros((5, 5)).at[:4, :4].set(A).at[:4, 4].set(b)
    e = jax.scipy.linalg.expm(block * period)
    phi, gamma = e[:4, :4], e[:4, 4]
    z = jnp.exp(1j * omega * period)
    x = jax.vmap(lambda zk: jnp.linalg.solve(zk * jnp.eye(4) - phi, gamma.astype(jnp.complex128)))(z)
    return x[:, 0], x[:, 2]


def _physical(z: jax.Array, fitted: jax.Array, fixed: jax.Array, logged: jax.Array) -> jax.Array:
    """The six parameters from the decision vector z (6,): fitted entries from z (log or linear), others fixed."""
    value = jnp.where(logged, jnp.exp(z), jnp.maximum(z, 0.0))
    return jnp.where(fitted, value, fixed)


def _model(p, omega, period):
    """The continuous responses (period 0) or the sampled ones (period T > 0)."""
    return jax.lax.cond(
        period > 0,
        lambda: jnp.stack(sampled_plant_responses(p, omega, jnp.where(period > 0, period, 1.0))),
        lambda: jnp.stack(plant_responses(p, omega)),
    )


def _residuals(z, fitted, fixed, logged, omega, data, sqrt_w, present, period):
    p = _physical(z, fitted, fixed, logged)
    model = _model(p, omega, period)
    ratio = jnp.log(model / data)  # (2, N) complex: log-magnitude and wrapped phase
    # (output, re/im, frequency): each output's weights and presence on both of its parts
    r = sqrt_w[:, None, :] * present[:, None, None] * jnp.stack([ratio.real, ratio.imag], axis=1)
    return r.reshape(-1)


@jax.jit
def _lm(z0, fitted, fixed, logged, omega, data, sqrt_w, present, period):
    """Levenberg–Marquardt from each start z0 (S, 6); returns the end points and their costs."""
    res = lambda z: _residuals(z, fitted, fixed, logged, omega, data, sqrt_w, present, period)  # noqa: E731
    mask = fitted.astype(jnp.float64)

    def one(z):
        def step(carry):
            z, lam, cost, i, _ = carry
            r = res(z)
            J = jax.jacfwd(res)(z) * mask[None, :]
            A = J.T @ J
            g = J.T @ r
            damp = lam * jnp.diag(jnp.diag(A)) + jnp.diag(1.0 - mask) + 1e-300
            dz = jnp.linalg.solve(A + damp, -g) * mask
            z_new = jnp.where(logged, z + dz, jnp.maximum(z + dz, 0.0))
            new_cost = jnp.sum(res(z_new) ** 2)
            ok = new_cost < cost
            # converged: an accepted step that changed the cost by less than 1e-13 relative, or λ past 1e12
            done = (ok & (cost - new_cost <= 1e-13 * cost)) | (lam > 1e12)
            z, cost = jnp.where(ok, z_new, z), jnp.where(ok, new_cost, cost)
            return z, jnp.where(ok, lam / 3.0, lam * 4.0), cost, i + 1, done

        def going(carry):
            return (carry[3] < ITERATIONS) & ~carry[4]

        z, _, cost, _, _ = jax.lax.while_loop(going, step, (z, 1e-3, jnp.sum(res(z) ** 2), 0, False))
        return z, cost

    return jax.vmap(one)(z0)


@dataclass(frozen=True)
class Identification:
    """A fitted plant: ``params`` (all six), ``stderr`` (the fitted ones), residual figures per output."""

    params: dict
    stderr: dict
    fitted: tuple[str, ...]
    residual_db: dict  # output -> RMS of the magnitude error over its fitted bins [dB]
    residual_deg: dict  # output -> RMS of the phase error over its fitted bins [deg]
    cost: float
    points: int
    starts: int
    source: str

    @property
    def plant(self) -> Plant:
        return Plant(**self.params)

    def plant_json(self) -> dict:
        """``plant.json``: M, B, K, dK, dtheta, dq and ``<name>_stderr`` of each fitted one."""
        out = dict(self.params)
        out.update({f"{k}_stderr": v for k, v in self.stderr.items()})
        return out


def _coherent(data: FRFData) -> FRFData:
    """``data`` without the bins where every given coherence is below `MIN_COHERENCE` (the others get
    weight 0 there, through their coherence)."""
    given = [g for g in data.coherence.values() if g is not None]
    if not given:
        return data
    keep = np.any(np.stack([g >= MIN_COHERENCE for g in given]), axis=0)
    coherence = {
        y: None if g is None else np.where(g >= MIN_COHERENCE, g, 0.0)[keep] for y, g in data.coherence.items()
    }
    responses = {y: h[keep] for y, h in data.responses.items()}
    return FRFData(data.omega[keep], responses, coherence, data.source, data.sample_rate)


def _starts(data: FRFData, fitted_mask, fixed_values) -> np.ndarray:
    """Start points (S, 6) in decision coordinates (module docstring)."""
    w = data.omega
    y = "q" if "q" in data.responses else "theta"
    h = data.responses[y]
    total = float(np.median(1.0 / (np.abs(h[:3]) * w[:3] ** 2)))  # M + B, from the lowest bins
    wr = float(w[int(np.argmax(np.abs(h) * w**2))])  # the resonance: the peak of |H| ω²
    starts = []
    for phi in np.linspace(0.08, 0.92, SPLITS):
        M, B = phi * total, (1 - phi) * total
        K = wr**2 * M * B / total
        for frac in (0.0, 0.01):
            d = frac * math.sqrt(K * M)
            p = np.array([M, B, K, d, d, d])
            p = np.where(fitted_mask, p, fixed_values)
            starts.append(np.where(np.arange(6) < 3, np.log(np.maximum(p, 1e-300)), p))
    return np.array(starts)


def _check_fit(fit: tuple[str, ...], fixed: dict) -> None:
    """The names to fit and the fixed values, before any work."""
    unknown = (set(fit) | set(fixed)) - set(PLANT_KEYS)
    if unknown:
        raise InputError(f"identify: unknown plant parameter {sorted(unknown)[0]!r} (use {', '.join(PLANT_KEYS)})")
    both = set(fit) & set(fixed)
    if both:
        raise InputError(f"identify: {sorted(both)[0]} is both fitted (--fit) and fixed (--fix)")
    if not fit:
        raise InputError("identify: --fit names no parameter")
    for k in ("M", "B", "K"):
        if k not in fit and k not in fixed:
            raise InputError(f"identify: {k} is neither fitted nor fixed: add it to --fit or give --fix {k}=VALUE")
    for k, v in fixed.items():
        if not (math.isfinite(v) and (v >= 0 if k in DAMPERS else v > 0)):
            raise InputError(f"identify: --fix {k}={v!r} must be {'non-negative' if k in DAMPERS else 'positive'}")


def _problem_arrays(data: FRFData, fit: tuple[str, ...], fixed: dict) -> tuple:
    """The traced inputs of `_lm`: masks, fixed values, frequencies, data, √weights, outputs, period."""
    fitted_mask = np.array([k in fit for k in PLANT_KEYS])
    fixed_values = np.array([fixed.get(k, 0.0) for k in PLANT_KEYS], dtype=np.float64)
    present = np.array([y in data.responses for y in ("q", "theta")], dtype=np.float64)
    ones = np.ones_like(data.omega, dtype=complex)
    measured = np.stack([data.responses.get(y, ones) for y in ("q", "theta")])
    weights = []
    for y in ("q", "theta"):
        g = data.coherence.get(y)
        capped = None if g is None else np.minimum(g, COHERENCE_CAP)
        weights.append(np.ones_like(data.omega) if g is None else capped / (1 - capped))
    period = 0.0 if data.sample_rate is None else 1.0 / data.sample_rate
    arrays = (
        fitted_mask,
        fixed_values,
        np.arange(6) < 3,
        data.omega,
        measured,
        np.sqrt(np.stack(weights)),
        present,
        period,
    )
    return tuple(jnp.asarray(a) for a in arrays)


def _standard_errors(z, args, points: int, names: list[str]) -> dict:
    """``σ² (JᵀJ)⁻¹`` at the optimum (module docstring), in physical units."""
    fitted_mask, logged = np.asarray(args[0]), np.asarray(args[2])
    p = np.asarray(_physical(z, *args[:3]))
    r = np.asarray(_residuals(z, *args))
    J = np.asarray(jax.jacfwd(lambda zz: _residuals(zz, *args))(z))[:, fitted_mask]
    dof = 2 * points - int(fitted_mask.sum())  # the real and imaginary residuals of the measured outputs
    cov = float(r @ r) / max(dof, 1) * np.linalg.pinv(J.T @ J)
    se_z = np.sqrt(np.maximum(np.diag(cov), 0.0))
    out = {}
    for k, s in zip(names, se_z, strict=True):
        i = PLANT_KEYS.index(k)
        out[k] = float(p[i] * s) if logged[i] else float(s)
    return out


def identify(
    data: FRFData,
    fit: tuple[str, ...] = PLANT_KEYS,
    fixed: dict | None = None,
) -> Identification:
    """Fit the plant to ``data`` (module docstring); the names in ``fit`` are fitted, ``fixed`` gives the
    others' values (a damper not fitted and not given is 0; M, B, K not fitted must be given)."""
    fixed = dict(fixed or {})
    _check_fit(fit, fixed)
    data = _coherent(data)
    points = data.omega.size * len(data.responses)
    if points < len(fit):
        raise InputError(
            f"{data.source}: {points} complex points for {len(fit)} parameters; fewer points than parameters"
        )
    args = _problem_arrays(data, fit, fixed)
    z0 = jnp.asarray(_starts(data, np.asarray(args[0]), np.asarray(args[1])))
    z_end, costs = _lm(z0, *args)
    best = int(np.nanargmin(np.asarray(costs)))
    z = z_end[best]
    p = np.asarray(_physical(z, *args[:3]))
    names = [k for k in PLANT_KEYS if k in fit]
    model = dict(zip(("q", "theta"), np.asarray(_model(jnp.asarray(p), args[3], args[7])), strict=True))
    # the residual figures over the bins each output was fitted on (its weight > 0)
    used = {y: np.asarray(args[5])[("q", "theta").index(y)] > 0 for y in data.responses}
    ratios = {y: (model[y] / data.responses[y])[used[y]] for y in data.responses}
    return Identification(
        params={k: float(v) for k, v in zip(PLANT_KEYS, p, strict=True)},
        stderr=_standard_errors(z, args, points, names),
        fitted=tuple(names),
        residual_db={y: float(np.sqrt(np.mean((20 * np.log10(np.abs(r))) ** 2))) for y, r in ratios.items()},
        residual_deg={y: float(np.sqrt(np.mean(np.degrees(np.angle(r)) ** 2))) for y, r in ratios.items()},
        cost=float(np.asarray(costs)[best]),
        points=points,
        starts=int(z0.shape[0]),
        source=data.source,
    )


def read_plant_file(path: str) -> tuple[Plant, dict]:
    """``plant.json`` as `identify` writes it: the plant and the standard errors given (name -> σ).

    M, B, K are required and positive; the dampers default to 0 and must be non-negative;
    ``<name>_stderr`` entries are optional and non-negative. Other keys are refused.
    """
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"--plant-file {path}: no such file") from None
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise InputError(f"--plant-file {path}: not a readable JSON file ({type(e).__name__})") from None
    if not isinstance(doc, dict):
        raise InputError(f"--plant-file {path}: expected a JSON object with M, B, K, dK, dtheta, dq")
    allowed = set(PLANT_KEYS) | {f"{k}_stderr" for k in PLANT_KEYS}
    unknown = set(doc) - allowed
    if unknown:
        raise InputError(f"--plant-file {path}: unknown key {sorted(unknown)[0]!r}")
    values, stderr = {}, {}
    for k in PLANT_KEYS:
        if k not in doc:
            if k in DAMPERS:
                continue
            raise InputError(f"--plant-file {path}: missing key {k!r}")
        values[k] = _file_number(path, k, doc[k], positive=k not in DAMPERS)
        if f"{k}_stderr" in doc:
            stderr[k] = _file_number(path, f"{k}_stderr", doc[f"{k}_stderr"], positive=False)
    return Plant(**values), stderr


def _file_number(path: str, key: str, value, positive: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"--plant-file {path}: {key} must be a finite number, got {value!r}")
    if value < 0 or (positive and value == 0):
        raise InputError(f"--plant-file {path}: {key} must be {'positive' if positive else 'non-negative'}")
    return float(value)


def sigma_box(plant: Plant, stderr: dict, sigma: float) -> dict[str, list[float]]:
    """The corners of the ±σ·stderr box per parameter (``plant_grid`` values); dampers clipped at 0."""
    if not (math.isfinite(sigma) and sigma > 0):
        raise InputError(f"--robust-sigma must be positive, got {sigma!r}")
    if not stderr:
        raise InputError("--robust-sigma: the plant file gives no standard error (<name>_stderr)")
    box = {}
    for k, se in stderr.items():
        p = float(getattr(plant, k))
        lo, hi = p - sigma * se, p + sigma * se
        if k in DAMPERS:
            lo = max(lo, 0.0)
        elif lo <= 0:
            raise InputError(
                f"--robust-sigma {sigma:g}: {k} - {sigma:g}σ = {lo:.4g} is not positive "
                "(the box leaves the physical plants)"
            )
        box[k] = [lo, hi] if hi > lo else [p]
    return box
