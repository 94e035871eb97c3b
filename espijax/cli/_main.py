"""The command line's entry: the parser of every verb, and the mapping of outcomes to exit codes.

Exit codes: 0 done; 1 an infeasible or failed result; 2 bad input (an
`InputError`: one line ``espijax: error: ...`` on stderr); 3 an internal error
(one line that asks for a report; the traceback only with ``--debug``).
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback

import jax

from .._aot import set_kernel_cache_dir
from .._errors import InputError, NumericalError
from .._version import __version__
from . import _evaluate, _export, _identify, _optimize, _reproduce, _sensitivity, _sweep, _testbed, _verify
from ._options import Parser

_VERBS = (_evaluate, _optimize, _sweep, _testbed, _reproduce, _verify, _identify, _export, _sensitivity)
_COMMANDS = ("evaluate", "optimize", "sweep", "testbed", "reproduce", "verify", "identify", "export", "sensitivity")


#: the terms of the help texts, in words (``espijax --help``)
GLOSSARY = """\
terms:
  ESπ0-4     Elastic Structure Preserving impedance controllers of a flexible joint (motor
             inertia B, spring K, link inertia M): ESπ0 the ESπ controller, ESπ1-4 its enhanced
             variants with a virtual spring K_m (and, ESπ2/4, a virtual mass m) (Table 3.3)
  ESπV       the reference impedance Z_V: a spring-mass-damper (stiffness Kv, damping ratio zeta)
             that the link impedance Z must follow within the band, ±BAND dB on the thesis grid
  w_N        the noise weight KN/(s+wc)³ on the sensor noise N; the objective is ‖[w_N N, D]‖∞,
             the peak over ω of weighted noise and disturbance D to the motor torque
  thesis/free parameter set
             thesis: tune X (ESπ1/2) or K_m (ESπ3/4) and m/M, the rest by the thesis's rules
             (3.26)-(3.31); free: tune K_q, K_m, D_q, D_η, m directly
  siso/miso  noise models: the thesis's SISO loop (3.19), or the implementation's MISO loop with
             q and θ measured separately, filtered derivatives and a torque sensor or observer
  K_O        the gain [1/s] of the momentum observer that estimates τ_ext (default: a torque sensor)
  H1         the frequency-response estimate cross-spectrum / auto-spectrum (2.23); γ² its coherence
  zoh/foh    the hold of the input between samples: zero order (a digital drive, constant) or first
             order (linear); none: the continuous plant
conventions:
  --out DIR  a folder in every verb, created if missing, its files replaced (optimize and evaluate
             write DIR/result.json); without it optimize and evaluate write no file, sweep needs it,
             and every other verb writes a new folder out/VERB, out/VERB-2, ...
  --from F   evaluate, export, testbed and verify take the optimum, plant and problem of an optimize
             or evaluate result F (or its --out folder), or the plant of an identify plant.json
example:
  espijax optimize --variant 2 --out lab/opt && espijax export --from lab/opt --format c --out lab/export
"""


def build_parser() -> Parser:
    """The parser of ``espijax`` and every verb, with the glossary (`GLOSSARY`) in ``espijax --help``.

    Returns
    -------
    Parser
        An argparse parser whose errors are `InputError` (one line, exit 2), not a usage dump.

    Raises
    ------
    Nothing.
    """
    parser = Parser(
        prog="espijax",
        description="Tune ESπ impedance controllers (H∞, JAX); `espijax VERB --help` for each verb.",
        epilog=GLOSSARY,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"espijax {__version__}")
    parser.add_argument("--debug", action="store_true", help="print the traceback of an internal error")
    sub = parser.add_subparsers(dest="command", parser_class=Parser)
    for verb in _VERBS:
        verb.add_parser(sub)
    return parser


def _enable_compilation_cache() -> None:
    """Persist kernels between CLI runs: the exported programs (`kernel`: no tracing, no lowering)
    and XLA's compilations (no compiling). The first run builds both, later runs load them.
    A process that already has a compilation cache (``main`` called from a program that set
    ``jax_compilation_cache_dir``) keeps it and its settings."""
    path = os.environ.get("ESPIJAX_CACHE", os.path.join(os.path.expanduser("~"), ".cache", "espijax"))
    try:
        os.makedirs(path, exist_ok=True)
        if jax.config.jax_compilation_cache_dir is None:
            jax.config.update("jax_compilation_cache_dir", path)
            # every program, the small eager ones too: loading one takes milliseconds, compiling it
            # ~0.03-0.25 s (measured: a warm optimize spends 1.7-1.8 s in XLA against 2.2-2.4 s at 0.2 s)
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        set_kernel_cache_dir(path)
    except OSError:
        set_kernel_cache_dir(None)  # read-only home: run without the caches


def _one_line(e: Exception) -> str:
    """The message in one line: a newline or other control character (in a file name) is escaped."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(e))


def main(argv: list[str] | None = None) -> int:
    """Run one verb; returns its exit code (module docstring).

    Parameters
    ----------
    argv : list of str or None
        The arguments after ``espijax`` (None: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 done, 1 an infeasible or failed result, 2 bad input, 3 an internal error, 130 interrupted.

    Raises
    ------
    Nothing: every outcome is an exit code and at most one line on stderr.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv  # wherever it stands, so that a failing parse can show its traceback too
    argv = [a for a in argv if a != "--debug"]
    try:
        _enable_compilation_cache()
        args = build_parser().parse_args(argv)
        if not getattr(args, "func", None):
            raise InputError("choose a command: " + ", ".join(_COMMANDS))
        return args.func(args)
    except InputError as e:
        print(f"espijax: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except NumericalError as e:
        print(f"espijax: numerical failure: {_one_line(e)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("espijax: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader of stdout went away (`espijax ... | head`): stop quietly, as Python's docs advise
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except Exception as e:  # noqa: BLE001 - every other failure is an internal error, reported in one line
        if debug:
            traceback.print_exc()
        print(
            f"espijax: internal error: {type(e).__name__}: {e} (please report it; --debug shows the traceback)",
            file=sys.stderr,
        )
        return 3


def entry() -> None:
    """The console script ``espijax``: `main` of the process's arguments.

    Raises
    ------
    SystemExit
        Always, with `main`'s exit code.
    """
    sys.exit(main())
