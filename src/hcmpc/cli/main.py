"""Entry point of the ``hcmpc`` command.

Exit codes: 0 success; 1 a closed loop or solve failed at run time
(infeasible state, solver failure; partial data is written); 2 invalid
configuration or usage (one ``hcmpc: error: ...`` line on stderr, the
traceback only with ``--debug``); 130 / 143 interrupted by SIGINT / SIGTERM
(the commands that compute results write what they completed, marked
partial).

Trust: ``--code-dir DIR`` and ``--allow-module NAME`` say which code the
configs of one command may run (see :mod:`hcmpc.config._imports` and
docs/trust-and-faults.md); every command runs under
:func:`~hcmpc.interrupts.signals_as_interrupts`.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import traceback
from collections.abc import Sequence

from hcmpc import __version__
from hcmpc._io import CurrentStderrHandler
from hcmpc.certificates.options import DELTA_METHODS, DISCARD_RULES, METHODS, MODES
from hcmpc.cli._bench import cmd_bench
from hcmpc.cli._commands import cmd_certify, cmd_reproduce
from hcmpc.cli._invariant import add_invariant_parser
from hcmpc.cli._simulate import cmd_simulate
from hcmpc.cli._sweep import add_sweep_parser
from hcmpc.config._imports import CodePolicy, code_policy
from hcmpc.exceptions import HCMPCError, InfeasibleError, SolverError, one_line
from hcmpc.interrupts import signals_as_interrupts

EXAMPLE_NAMES = ("scalar", "double-integrator", "quadrotor")
_LOG_HANDLER: logging.Handler | None = None
_NOTICE_HANDLER: logging.Handler | None = None
#: loggers whose warnings (and records marked ``notice``) the CLI prints without --debug
NOTICE_LOGGERS = ("hcmpc.cache", "hcmpc.solvers.codegen", "hcmpc.config")


#: the default of every flag that overrides a config value
_FROM_FILE = "(default: the config's value)"
#: backends, for help texts
_BACKENDS = "daqp, daqp-fast, osqp, ipopt, ipopt-compiled, fatrop, rti"


def _add_common(p: argparse.ArgumentParser, horizons: bool = True) -> None:
    p.add_argument("config", help="a TOML file or the name of a built-in config (e.g. 'scalar')")
    if horizons:
        p.add_argument("--N", type=int, default=None,
                       help=f"prediction horizon N >= 2 {_FROM_FILE}")
        p.add_argument("--Ntilde", type=int, default=None,
                       help=f"tail horizon, 2 <= Ntilde <= N: X1 holds on x_1..x_{{N-Ntilde+1}}, X2 "
                            f"on the rest {_FROM_FILE}")
    p.add_argument("--x0", default=None, metavar="a,b,...",
                   help=f"initial state, one number per state {_FROM_FILE}")
    _trust_flags(p, top=False)


def _trust_flags(p: argparse.ArgumentParser, top: bool) -> None:
    """``--code-dir`` / ``--allow-module``: the code a config may run (repeatable)."""
    default: object = [] if top else argparse.SUPPRESS
    p.add_argument("--code-dir", dest="code_dir", action="append", default=default,
                   metavar="DIR", help="a folder whose module files the config's "
                   "'module:function' references may load, besides the config's own folder "
                   "(repeatable; default: none)")
    p.add_argument("--allow-module", dest="allow_module", action="append", default=default,
                   metavar="NAME", help="an installed module the config's references may import "
                   "(repeatable; default: none)")


def _stop_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-stop-at-convergence", dest="stop_at_convergence", action="store_false",
                   help="run every step even after ||x|| <= tol (by default the closed loop stops "
                        "there; J is the same)")


def _debug_flag(p: argparse.ArgumentParser, top: bool) -> None:
    p.add_argument("--debug", action="store_true", default=False if top else argparse.SUPPRESS,
                   help="show the traceback of errors and all log messages (default: one line "
                        "per error)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``hcmpc`` with all subcommands."""
    parser = argparse.ArgumentParser(
        prog="hcmpc", description="Heterogeneously constrained MPC: simulate, certify, reproduce.",
    )
    parser.add_argument("--version", action="version", version=f"hcmpc {__version__}",
                        help="print the version and exit")
    _debug_flag(parser, top=True)
    _trust_flags(parser, top=True)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("simulate", help="run the closed loop of a configuration")
    _add_common(p)
    p.add_argument("--steps", type=int, default=None,
                   help="most closed-loop steps (default: the config's value, else 200)")
    p.add_argument("--backend", default=None,
                   help=f"solver backend: {_BACKENDS} (default: the config's [solver] backend, "
                        "else daqp for linear-quadratic problems and ipopt otherwise)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object instead of the summary")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="also write the JSON object to FILE (default: not written; a failed run "
                        "writes hcmpc-results/simulate-partial.json and says so)")
    p.add_argument("--plot", default=None, metavar="FILE",
                   help="draw states, inputs, the X1/X2 bands and where the prediction's tail "
                        "starts to FILE (.png, .pdf, .svg; default: no figure)")
    _stop_flag(p)
    _debug_flag(p, top=False)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("certify", help="closed-loop performance certificates (Theorems 1 and 2)")
    _add_common(p)
    p.add_argument("--mode", choices=MODES, default=None,
                   help="a-priori: uniform over X1; a-posteriori: along the closed loop "
                        "from x0 (default: the config's [certify] mode, else a-priori)")
    p.add_argument("--method", choices=METHODS, default=None,
                   help="a priori evidence: exact (1-D LQ), global (LQ, polyhedral sets, any "
                        "dimension; proven bounds), estimate (sampled, not a guarantee); auto "
                        "picks the strongest that applies (default: auto)")
    p.add_argument("--sigma", default=None, metavar="s1,s2,s3,s4|auto",
                   help="decay rates of Assumptions 3-4, each in (0, 1), or 'auto' (chosen to "
                        "maximise Theorem 1's alpha and Theorem 2's omega; default: none, "
                        "Theorems 1-2 then report 'not applicable')")
    p.add_argument("--delta", choices=DELTA_METHODS, default=None,
                   help="delta of eq:VtildeVdiff1: direct evaluation or the holdability "
                        "bound of Proposition 4 (default: direct)")
    p.add_argument("--holdability-c", dest="holdability_c", type=float, default=None, metavar="C",
                   help="a known local constant c >= 1 of eq:eps (default: computed)")
    p.add_argument("--epsilon", type=float, default=None, metavar="E",
                   help="radius of eq:eps, needed by --delta holdability (Proposition 4; default: "
                        "none)")
    p.add_argument("--tolerance", type=float, default=None, metavar="T",
                   help="global method: largest gap between a proven bound and an attained "
                        "value (default 1e-6)")
    p.add_argument("--time-limit", dest="time_limit", type=float, default=None, metavar="S",
                   help="global method: seconds for the whole computation (default 600)")
    p.add_argument("--split", type=int, default=None, metavar="K",
                   help="global method: cut X1 along its first K coordinates into up to 2**K "
                        "parts, each a work unit per group of ratios (default 0)")
    p.add_argument("--workers", type=int, default=None, metavar="K",
                   help="global method: run the work units on K local processes (default 1: "
                        "in this process); the report does not depend on it")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="global method: run the work units on a Dask cluster (tcp://host:port "
                        "or a scheduler file; start one with 'dask scheduler' and 'dask worker'; "
                        "default: none)")
    p.add_argument("--checkpoint", default=None, metavar="FILE",
                   help="global method: append every finished work unit to FILE (default: none)")
    p.add_argument("--resume", action="store_true",
                   help="global method: continue from the units in --checkpoint FILE (default: "
                        "start afresh)")
    p.add_argument("--samples", type=int, default=None, metavar="M",
                   help="estimate method: i.i.d. uniform samples of X1 (default 256)")
    p.add_argument("--confidence", type=float, default=None, metavar="C",
                   help="estimate method: confidence of its probabilistic statement (default "
                        "0.99)")
    p.add_argument("--threshold", type=float, default=None, metavar="T",
                   help="trajectory/estimate: denominators below it are discarded (default 1e-5)")
    p.add_argument("--discard", choices=DISCARD_RULES, default=None,
                   help="reading of the a posteriori denominator rule (default term)")
    p.add_argument("--steps", type=int, default=None,
                   help="closed-loop steps (a posteriori, and J at x0; default: the config's "
                        "value, else 200)")
    p.add_argument("--backend", default=None,
                   help=f"solver backend: {_BACKENDS} (default: the config's, else daqp for "
                        "linear-quadratic problems and ipopt otherwise)")
    p.add_argument("--aux-backend", dest="aux_backend", default=None,
                   help="backend of the auxiliary problems, e.g. ipopt-compiled for nonlinear "
                        "models (default: the config's aux_backend, else --backend)")
    p.add_argument("--no-baseline", dest="no_baseline", action="store_true",
                   help="skip the baseline alpha (eq:alpha_LCSS; N - Ntilde + 1 extra solves per "
                        "state; default: computed)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object instead of the summary")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="also write the JSON object to FILE (default: not written)")
    p.add_argument("--plot", default=None, metavar="FILE",
                   help="draw the implicit alpha (Lemma 3) over X1 with the worst state marked, "
                        "for 1-D and 2-D models (default: no figure)")
    _debug_flag(p, top=False)
    p.set_defaults(func=cmd_certify)

    p = sub.add_parser("reproduce", help="reproduce the paper's figures and tables")
    p.add_argument("name", choices=(*EXAMPLE_NAMES, "all"),
                   help="which example of Section VI, or all three")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output directory (default: hcmpc-results/NAME, or hcmpc-results for all)")
    p.add_argument("--fast", action="store_true",
                   help="fewer states and steps, for CI (default: the paper's settings)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    _debug_flag(p, top=False)
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("bench", help="time the solvers on an example")
    p.add_argument("name", choices=("quadrotor", "double-integrator", "scalar"),
                   help="the example to time (docs/benchmarks.md)")
    p.add_argument("--steps", type=int, default=None,
                   help="closed-loop steps per run (default: 100)")
    p.add_argument("--repeat", type=int, default=None,
                   help="closed loops per method, interleaved (default: 3)")
    p.add_argument("--backends", default=None, metavar="A,B,...",
                   help="restrict the rows to these hcmpc backends and peers (casadi-ipopt, "
                        "do-mpc; default: every one that applies)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="also write the JSON object to FILE (default: not written)")
    p.add_argument("--plot", default=None, metavar="FILE",
                   help="draw median and max step time per method and variant (default: no "
                        "figure)")
    _debug_flag(p, top=False)
    p.set_defaults(func=cmd_bench)

    p = add_sweep_parser(sub)
    _stop_flag(p)
    _trust_flags(p, top=False)
    _debug_flag(p, top=False)

    add_invariant_parser(sub)
    return parser


def _setup_logging(debug: bool) -> None:
    """Library warnings are reported by the CLI itself; ``--debug`` shows all logging."""
    global _LOG_HANDLER
    logger = logging.getLogger("hcmpc")
    if debug:
        if _LOG_HANDLER is None:
            _LOG_HANDLER = CurrentStderrHandler()
            _LOG_HANDLER.setFormatter(logging.Formatter("hcmpc: %(levelname)s: %(name)s: %(message)s"))
        if _LOG_HANDLER not in logger.handlers:
            logger.addHandler(_LOG_HANDLER)
        logger.setLevel(logging.DEBUG)
    else:
        # an earlier --debug call in this process (tests, embedding) must not keep printing
        if _LOG_HANDLER is not None:
            logger.removeHandler(_LOG_HANDLER)
        logger.setLevel(logging.ERROR)
    _setup_notices(not debug)


class _NoticeFilter(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno >= logging.WARNING or bool(getattr(record, "notice", False))


class _NoticeHandler(logging.Handler):
    """One line per record on the current ``sys.stderr`` (which tests replace)."""

    def emit(self, record: logging.LogRecord) -> None:
        from hcmpc.cli._progress import write_line

        text = " ".join(record.getMessage().split())
        prefix = "hcmpc: warning: " if record.levelno >= logging.WARNING else "hcmpc: "
        try:
            write_line(prefix + text)
        except (OSError, ValueError):
            pass


def _setup_notices(on: bool) -> None:
    """Without --debug, print cache warnings and compile notices as single lines."""
    global _NOTICE_HANDLER
    if _NOTICE_HANDLER is None:
        _NOTICE_HANDLER = _NoticeHandler()
        _NOTICE_HANDLER.addFilter(_NoticeFilter())
    for name in NOTICE_LOGGERS:
        logger = logging.getLogger(name)
        if on:
            if _NOTICE_HANDLER not in logger.handlers:
                logger.addHandler(_NOTICE_HANDLER)
            logger.setLevel(logging.INFO)
        else:
            logger.removeHandler(_NOTICE_HANDLER)
            logger.setLevel(logging.NOTSET)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``hcmpc``; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help(sys.stderr)
        return 2
    debug = bool(getattr(args, "debug", False))
    _setup_logging(debug)
    try:
        policy = CodePolicy.make(getattr(args, "code_dir", None) or (),
                                 getattr(args, "allow_module", None) or ())
        with signals_as_interrupts(), code_policy(policy):
            return int(args.func(args))
    except (InfeasibleError, SolverError) as err:
        if debug:
            traceback.print_exc()
        print(f"hcmpc: error: {one_line(err)}", file=sys.stderr)
        return 1
    except HCMPCError as err:
        if debug:
            traceback.print_exc()
        print(f"hcmpc: error: {one_line(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:
        code = getattr(err, "exit_code", 130)
        note = getattr(err, "note", "")
        print(f"hcmpc: {err or 'interrupted'}{f'; {note}' if note else ''}", file=sys.stderr)
        return int(code)
    except BrokenPipeError:  # output piped into e.g. `head`: stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except OSError as err:  # an output that could not be written, outside the handled places
        if debug:
            traceback.print_exc()
        where = f" {err.filename!r}" if getattr(err, "filename", None) else ""
        print(f"hcmpc: error: cannot access{where}: {err.strerror or err}", file=sys.stderr)
        return 1
    except Exception as err:  # noqa: BLE001 - a bug: one line, the traceback with --debug
        if debug:
            traceback.print_exc()
        print(f"hcmpc: error: internal error ({type(err).__name__}: {one_line(err)}); rerun "
              "with --debug for the traceback and report it", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
