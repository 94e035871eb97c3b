"""The tuned controller for a real-time system: the testbed's discrete controller, exported.

The controller is the one the virtual testbed runs (`controller_matrices`, Tustin at the
rate, no pre-warping, or its zero-order-hold equivalent), with the desired link position as a first input::

    x_{k+1} = A x_k + B y_k,     u_k = C x_k + D y_k,     y = (q_d, q_n, θ_n, τ_meas)

q_d the desired link position [rad], q_n and θ_n the measured link and motor angles [rad],
τ_meas the measured external torque [N m] (its column is 0 with a momentum observer,
which estimates τ_ext from q_n and θ_n). u is the motor torque [N m] to apply over the
next sample period (the testbed applies it with no computational delay and saturates
it at ±100 N m; the export saturates only where given a torque limit).

Saturation: with ``torque_limit`` the exported step returns ``clamp(u, ±limit)`` and
updates its state as without the limit. This is clamping, and it is the consistent state:
the controller's states are the velocity (and jerk) filters, the momentum observer and the
virtual coordinate q_m, each driven by the measurements and q_d only (``x' = A x + B y``,
no column of u), so none integrates the torque or an error that the limit could wind up;
they track the joint whatever torque it got. Back-calculation would feed the clipped
excess into those states and bias the filtered velocities and the observer's estimate.

Set point: with ``setpoint_step`` [rad a sample] q_d passes a step limiter before the law,
``r_k = r_{k-1} + clamp(q_d,k - r_{k-1}, ±step)`` (r one more state, 0 at rest), so a step
becomes a ramp: the law's q_d feedthrough (862 N m/rad for ESπ2 of Table 4.1) no longer
passes the torque limit at once.

An export is refused where the sampled closed loop on the given plant is unstable
(spectral radius ≥ 1); the spectral radius at the rate is always reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._errors import InputError, NumericalError
from ..model import Controller, Plant, Sensors, check_controller, check_number, check_problem, check_variant
from ._discrete import controller_discretisation, controller_matrices
from ._sampled import closed_loop_matrices, make_testbed

#: what each discretisation is, in the metadata
DESCRIPTIONS = {
    "tustin": "Tustin (bilinear) s = (2/T)(z-1)/(z+1), no pre-warping",
    "zoh": "zero-order-hold (step-invariant) equivalent: A = e^{A_c T}, B = int_0^T e^{A_c t} dt B_c, C = C_c, "
    "D = D_c (the inputs held over a sample)",
}

#: the input names of an exported controller, in order
INPUTS = ("q_d", "q_n", "theta_n", "tau_meas")


@dataclass(frozen=True)
class ExportedController:
    """The discrete controller (module docstring) and what it was made from.

    Parameters
    ----------
    A, B, C, D : numpy.ndarray
        The discrete state-space matrices: (n, n), (n, 4), (1, n), (1, 4).
    rate_hz : float
        The controller rate [Hz].
    spectral_radius : float
        Of the sampled closed loop on the plant it was exported for (< 1: stable).
    variant : int
        The ESπ variant.
    sensors : Sensors
        The sensor set of the law.
    torque_limit : float or None
        u clamped to ±this [N m] (None: not saturated).
    setpoint_step : float or None
        The largest change of the set point a sample [rad] (None: not limited).
    discretisation : str
        "tustin" (default) or "zoh" (the hold equivalent, `zoh_controller`).
    delay : int
        The loop's computational delay [whole samples] the spectral radius is of (default 0).

    Raises
    ------
    Nothing.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    rate_hz: float
    spectral_radius: float
    variant: int
    sensors: Sensors
    torque_limit: float | None = None
    setpoint_step: float | None = None
    discretisation: str = "tustin"
    delay: int = 0

    @property
    def states(self) -> int:
        return int(self.A.shape[0])

    def metadata(self) -> dict:
        """What a real-time engineer needs besides the matrices."""
        s = self.sensors
        return {
            "rate_hz": self.rate_hz,
            "sample_period_s": 1.0 / self.rate_hz,
            "discretisation": DESCRIPTIONS[self.discretisation],
            "inputs": list(INPUTS),
            "output": "u: motor torque [N m], applied over the next sample period, "
            + ("not saturated" if self.torque_limit is None else f"clamped to ±{self.torque_limit:g} N m"),
            "states": self.states,
            "velocity_filter_corner_rad_s": s.velocity_corner,
            "jerk_filter_corner_rad_s": s.derivative_corner if self.variant == 0 else None,
            "external_torque": "measured (tau_meas)"
            if s.observer_gain is None
            else f"momentum observer, gain {s.observer_gain:g} 1/s (tau_meas unused)",
            "closed_loop_spectral_radius": self.spectral_radius,
            "delay_samples": self.delay,
            "torque_limit_nm": self.torque_limit,
            "saturation": None
            if self.torque_limit is None
            else "clamping: u = clamp(C x + D y, ±torque_limit); the state is updated as without the limit "
            "(it is driven by the measurements only, so nothing winds up)",
            "setpoint_step_rad": self.setpoint_step,
        }

    def to_json(self) -> dict:
        """``A``, ``B``, ``C``, ``D`` as lists of rows (full precision through the JSON number policy)."""
        rows = lambda m: [[float(x) for x in r] for r in np.atleast_2d(m)]  # noqa: E731
        return {"A": rows(self.A), "B": rows(self.B), "C": rows(self.C), "D": rows(self.D), **self.metadata()}


def export_controller(
    variant: int,
    c: Controller,
    plant: Plant,
    sensors: Sensors,
    rate: float,
    torque_limit: float | None = None,
    setpoint_step: float | None = None,
    discretisation: str = "tustin",
    delay: int = 0,
) -> ExportedController:
    """The discrete controller of ESπ``variant`` at ``rate`` [Hz] (module docstring), saturated at
    ``torque_limit`` [N m] and its set point limited to ``setpoint_step`` [rad a sample] where given.

    `InputError` for bad concrete input or a rate at which the sampled loop on ``plant`` (with ``delay``)
    is unstable; `NumericalError` where the matrices overflow float64.

    The controller is the one the virtual testbed runs, Tustin at the rate without pre-warping (or its
    zero-order-hold equivalent), with the
    desired link position as a first input::

        x_{k+1} = A x_k + B y_k,   u_k = C x_k + D y_k,   y = (q_d, q_n, θ_n, τ_meas)

    (angles [rad], torques [N m]; τ_meas's column is 0 with a momentum observer); u is the motor torque
    to apply over the next sample period, not saturated.

    Parameters
    ----------
    variant : int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    plant : Plant
        The plant whose M, B, K the law reads, and on which the sampled closed loop is checked.
    sensors : Sensors
        The sensor set; ``velocity_corner`` is required (an ideal derivative cannot be sampled), and for
        ESπ0 ``derivative_corner``.
    rate : float
        The controller rate [Hz].
    torque_limit : float or None
        u clamped to ±this [N m] (default None: not saturated).
    setpoint_step : float or None
        The largest change of the set point a sample [rad] (default None: not limited).
    discretisation : str
        "tustin" (default: s = (2/T)(z-1)/(z+1), no pre-warping) or "zoh" (the law's zero-order-hold,
        step-invariant equivalent: its inputs held over a sample, ``(e^{A_c T}, ∫_0^T e^{A_c t} dt B_c, C_c,
        D_c)``); the C code runs the same difference equations either way.
    delay : int
        The loop's computational delay [whole samples] (default 0): the controller does not depend on it,
        the stability check (the spectral radius) is of the loop with it.

    Returns
    -------
    ExportedController
        A, B, C, D, the rate, the sampled closed loop's spectral radius (< 1) at ``delay``, the variant and sensors;
        ``metadata()`` and ``to_json()`` give controller.json's fields.

    Raises
    ------
    InputError
        Bad concrete input (variant, controller, plant, sensors, a rate that is not positive and finite), or
        a rate at which the sampled closed loop on ``plant`` is unstable (spectral radius ≥ 1).
    NumericalError
        The matrices overflow float64.
    """
    variant = check_variant(variant)
    check_controller(variant, c)
    check_problem(plant)
    for name, value in (("torque_limit", torque_limit), ("setpoint_step", setpoint_step)):
        if value is not None and not (np.isfinite(check_number(name, value)) and value > 0):
            raise InputError(f"{name} must be a positive finite number, got {value!r}")
    discretise = controller_discretisation(discretisation)
    # the loop the controller runs in: its rate, discretisation and computational delay (checked there)
    tb = make_testbed(variant, c, plant, sensors, rate, delay=delay, discretisation=discretisation)
    radius = float(np.max(np.abs(np.linalg.eigvals(closed_loop_matrices(tb)[0]))))
    if not radius < 1.0:
        raise InputError(
            f"--rate {rate:g}: the sampled closed loop on this plant is unstable at {rate:g} Hz with a delay of "
            f"{delay} sample(s) (spectral radius {radius:.6g} ≥ 1)"
        )
    with np.errstate(all="ignore"):
        ctrl = discretise(*controller_matrices(variant, c, plant, sensors, setpoint=True), 1.0 / rate)
    if not all(np.all(np.isfinite(m)) for m in ctrl):
        raise NumericalError(f"ESπ{variant}: the controller's matrices overflow float64 at {rate:g} Hz")
    matrices = (np.asarray(m, dtype=np.float64) for m in ctrl)
    limits = (None if v is None else float(v) for v in (torque_limit, setpoint_step))
    return ExportedController(*matrices, float(rate), radius, variant, sensors, *limits, discretisation, tb.delay)


def _literal(x: float) -> str:
    """A C double literal that reads back as exactly ``x`` (17 significant digits)."""
    text = f"{x:.17g}"
    return text if any(ch in text for ch in ".en") else text + ".0"


def _matrix(name: str, m: np.ndarray) -> str:
    rows = ",\n".join("    {" + ", ".join(_literal(v) for v in r) + "}" for r in np.atleast_2d(m))
    n, k = np.atleast_2d(m).shape
    return f"static const double {name}[{n}][{k}] = {{\n{rows}\n}};\n"


def _c_limits(ex: ExportedController, name: str) -> tuple[str, str, str, str]:
    """The C fragments of the limits: header defines and state member, the set-point and the torque code."""
    up = name.upper()
    defines, member, setpoint, clamp = "", "", "", ""
    if ex.torque_limit is not None:
        defines += f"#define {up}_TORQUE_LIMIT {_literal(ex.torque_limit)}\n"
        clamp = f"""    if (u > {up}_TORQUE_LIMIT) {{
        u = {up}_TORQUE_LIMIT;
    }} else if (u < -{up}_TORQUE_LIMIT) {{
        u = -{up}_TORQUE_LIMIT;
    }}
"""
    if ex.setpoint_step is not None:
        defines += f"#define {up}_SETPOINT_STEP {_literal(ex.setpoint_step)}\n"
        member = "    double q_d; /* the limited set point [rad] */\n"
        setpoint = f"""    double e = q_d - state->q_d;
    if (e > {up}_SETPOINT_STEP) {{
        e = {up}_SETPOINT_STEP;
    }} else if (e < -{up}_SETPOINT_STEP) {{
        e = -{up}_SETPOINT_STEP;
    }}
    state->q_d += e;
    q_d = state->q_d;
"""
    return defines, member, setpoint, clamp


def c_header(ex: ExportedController, name: str = "espi_controller") -> str:
    """The C99 header: the state type and the two functions.

    Parameters
    ----------
    ex : ExportedController
        The exported controller.
    name : str
        The C identifier prefix and file stem (default "espi_controller").

    Returns
    -------
    str
        The header's text (C99, no dependency).

    Raises
    ------
    Nothing.
    """
    guard = name.upper() + "_H"
    defines, member, _, _ = _c_limits(ex, name)
    saturation = (
        ""
        if ex.torque_limit is None
        else f"\n * u is clamped to +-{_literal(ex.torque_limit)} N m; the state is updated as without the limit "
        "(it is driven by the measurements only: nothing winds up)."
    )
    setpoint = (
        ""
        if ex.setpoint_step is None
        else f"\n * q_d passes a step limiter first: at most {_literal(ex.setpoint_step)} rad of change a sample."
    )
    limits = saturation + setpoint
    how = "Tustin, no pre-warping" if ex.discretisation == "tustin" else "zero-order-hold equivalent"
    return f"""/* {name}.h: ESπ{ex.variant} controller exported by espijax ({ex.rate_hz:g} Hz, {how}).
 * x[k+1] = A x[k] + B y[k], u[k] = C x[k] + D y[k], y = (q_d, q, theta, tau) [rad, rad, rad, N m].{limits}
 * Closed-loop spectral radius on the export's plant, {ex.delay} sample(s) of computational delay:
 * {ex.spectral_radius:.17g}. */
#ifndef {guard}
#define {guard}

#define {name.upper()}_STATES {ex.states}
#define {name.upper()}_RATE_HZ {_literal(ex.rate_hz)}
{defines}
typedef struct {{
    double x[{name.upper()}_STATES];
{member}}} {name}_state;

/* x = 0 (the controller at rest). */
void {name}_init({name}_state *state);

/* u[k] = C x[k] + D y[k], then x[k+1] = A x[k] + B y[k]; returns u[k] [N m]. */
double {name}_step({name}_state *state, double q_d, double q, double theta, double tau);

#endif
"""


def c_source(ex: ExportedController, name: str = "espi_controller") -> str:
    """The C99 source: the matrices as literals that round-trip exactly, init and step (with the limits).

    Parameters
    ----------
    ex : ExportedController
        The exported controller.
    name : str
        The C identifier prefix; the source includes ``name.h`` (default "espi_controller").

    Returns
    -------
    str
        The source's text (C99, compiles with ``cc -std=c99 -Wall -Wextra -Werror -pedantic``).

    Raises
    ------
    Nothing.
    """
    n = ex.states
    _, _, setpoint, clamp = _c_limits(ex, name)
    init_setpoint = "" if ex.setpoint_step is None else "    state->q_d = 0.0;\n"
    return f"""/* {name}.c: generated by espijax; see {name}.h. No dependencies beyond C99. */
#include "{name}.h"

{_matrix("A", ex.A)}
{_matrix("B", ex.B)}
{_matrix("C", ex.C)}
{_matrix("D", ex.D)}
void {name}_init({name}_state *state)
{{
    int i;
    for (i = 0; i < {n}; ++i) {{
        state->x[i] = 0.0;
    }}
{init_setpoint}}}

double {name}_step({name}_state *state, double q_d, double q, double theta, double tau)
{{
{setpoint}    const double y[4] = {{q_d, q, theta, tau}};
    double next[{n}];
    double u = 0.0;
    int i, j;
    for (i = 0; i < {n}; ++i) {{
        u += C[0][i] * state->x[i];
    }}
    for (j = 0; j < 4; ++j) {{
        u += D[0][j] * y[j];
    }}
    for (i = 0; i < {n}; ++i) {{
        double acc = 0.0;
        for (j = 0; j < {n}; ++j) {{
            acc += A[i][j] * state->x[j];
        }}
        for (j = 0; j < 4; ++j) {{
            acc += B[i][j] * y[j];
        }}
        next[i] = acc;
    }}
    for (i = 0; i < {n}; ++i) {{
        state->x[i] = next[i];
    }}
{clamp}    return u;
}}
"""
