"""Errors by kind: bad user input is an `InputError`; anything else is an internal error.

The command line maps `InputError` to exit code 2 (one line on stderr), an
infeasible or failed result to 1, and every other exception to 3 (one line that
asks for a report; the traceback only with ``--debug``).
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "InputError",
    "NumericalError",
]


class InputError(ValueError):
    """Bad concrete input at a public entry point or on the command line; the message names it."""


class ConfigError(InputError):
    """A malformed config, plant set or data file; the message names the file and key."""


class NumericalError(ArithmeticError):
    """A computation float64 cannot carry out (coefficients that overflow): a failed result, never a
    property of the controller. The command line reports it in one line with exit code 1."""
