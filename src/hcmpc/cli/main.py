"""Entry point of the ``hcmpc`` command.

Exit codes: 0 success; 1 a closed loop or solve failed at run time
(infeasible state, solver failure; partial data is written); 2 invalid
configuration or usage (one ``hcmpc: error: ...`` line on stderr, the
traceback only with ``--debug``); 130 / 143 interrupted by SIGINT / SIGTERM
(the commands that compute results write what they completed, marked
partial).

Trust: ``--code-dir DIR`` and ``--allow-module NAME`` say which code the
configs of one command may run (see :mod:`hcmpc.config._imports` and
docs/trust-and-faults.md), ``--allow-solver-option NAME`` which solver options
beyond plain data (:mod:`hcmpc.solvers.options`); every command runs under
:func:`~hcmpc.interrupts.signals_as_interrupts`.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import logging
import os
import sys
import textwrap
import traceback
from collections.abc import Sequence
from typing import Any

from hcmpc._version import __version__
from hcmpc._io import CurrentStderrHandler
from hcmpc.bench._cases import BENCHMARKS
from hcmpc.bench.options import BenchOptions
from hcmpc.cli._bench import cmd_bench
from hcmpc.cli._commands import cmd_certify, cmd_reproduce
from hcmpc.cli._config import add_config_parser
from hcmpc.cli._export import add_export_parser
from hcmpc.cli._fieldflags import add_flags
from hcmpc.cli._help import WIDTH, add_command, aux_backend_help, backend_help
from hcmpc.cli._invariant import add_invariant_parser
from hcmpc.cli._simulate import cmd_simulate
from hcmpc.cli._sweep import add_sweep_parser
from hcmpc.config._imports import CodePolicy, code_policy
from hcmpc.exceptions import HCMPCError, InfeasibleError, SolverError, one_line
from hcmpc.interrupts import signals_as_interrupts
from hcmpc.solvers.options import trusting_solver_options
from hcmpc.backends import backends_with

EXAMPLE_NAMES = ("scalar", "double-integrator", "quadrotor")
_LOG_HANDLER: logging.Handler | None = None
_NOTICE_HANDLER: logging.Handler | None = None
#: loggers whose warnings (and records marked ``notice``) the CLI prints without --debug
NOTICE_LOGGERS = ("hcmpc.cache", "hcmpc.solvers.codegen", "hcmpc.config", "hcmpc.sweep.store",
                  "hcmpc.execution")


def _add_common(p: argparse.ArgumentParser, command: str) -> None:
    """The config argument, the declared setting flags of ``command`` and the trust flags."""
    p.add_argument("config", help="a TOML file or the name of a built-in config (e.g. 'scalar')")
    add_flags(p, command)
    _trust_flags(p, top=False)


def _trust_flags(p: argparse.ArgumentParser, top: bool) -> None:
    """``--code-dir`` / ``--allow-module`` / ``--allow-solver-option``: the code a config may
    run and the solver options beyond data it may set (repeatable)."""
    default: object = [] if top else argparse.SUPPRESS
    p.add_argument("--code-dir", dest="code_dir", action="append", default=default,
                   metavar="DIR", help="a folder whose module files the config's "
                   "'module:function' references may load, besides the config's own folder "
                   "(repeatable; default: none)")
    p.add_argument("--allow-module", dest="allow_module", action="append", default=default,
                   metavar="NAME", help="an installed module the config's references may import "
                   "(repeatable; default: none)")
    p.add_argument("--allow-solver-option", dest="allow_solver_option", action="append",
                   default=default, metavar="NAME",
                   help="a [solver.options] entry that is not plain data (it could load a "
                   "library, name a file or redirect output), e.g. ipopt.linear_solver for an "
                   "HSL solver, to pass anyway (repeatable; default: none)")


def _debug_flag(p: argparse.ArgumentParser, top: bool) -> None:
    p.add_argument("--debug", action="store_true", default=False if top else argparse.SUPPRESS,
                   help="show the traceback of errors and all log messages (default: one line "
                        "per error)")


def _bench_peers() -> tuple[str, ...]:
    """The peers ``hcmpc bench`` times (none where this installation lacks :mod:`hcmpc.bench`)."""
    module = sys.modules.get("hcmpc.bench")
    if module is None and importlib.util.find_spec("hcmpc.bench") is not None:
        module = importlib.import_module("hcmpc.bench")
    return tuple(getattr(module, "PEERS", ()))


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``hcmpc`` with all subcommands."""
    parser = argparse.ArgumentParser(
        prog="hcmpc", formatter_class=argparse.RawDescriptionHelpFormatter,
        description=textwrap.fill(
            "Heterogeneously constrained MPC: simulate the closed loop of a configuration (a TOML "
            "file or a built-in name), certify its closed-loop performance, sweep horizons, "
            "compute invariant sets, reproduce the paper and time the solvers. Exit codes: 0 "
            "success, 1 a run-time failure, 2 invalid configuration or usage, 130/143 "
            "interrupted.", WIDTH),
        epilog="examples:\n  hcmpc simulate scalar\n  hcmpc certify scalar --json\n"
               "  hcmpc sweep scalar --N 5:8 --Ntilde 2:4")
    parser.add_argument("--version", action="version", version=f"hcmpc {__version__}",
                        help="print the version and exit")
    _debug_flag(parser, top=True)
    _trust_flags(parser, top=True)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_simulate(sub)
    _add_certify(sub)
    _add_reproduce(sub)
    _add_bench(sub)
    p = add_sweep_parser(sub)
    _trust_flags(p, top=False)
    _debug_flag(p, top=False)

    add_invariant_parser(sub)
    add_export_parser(sub)
    p = add_config_parser(sub)
    _trust_flags(p, top=False)
    _debug_flag(p, top=False)
    return parser


def _add_simulate(sub: Any) -> None:
    p = add_command(
        sub, "simulate", summary="run the closed loop of a configuration",
        description="Run the HC-MPC closed loop of CONFIG from x0 and print its cost J, the "
                    "value V(x0), the solve times and the trajectory (or a failure with the "
                    "partial data). Flags replace the config's values for this run only.",
        examples=["hcmpc simulate scalar --N 7 --Ntilde 3",
                  ("hcmpc simulate examples/mass_spring_damper.toml --steps 50 --json "
                   "--plot run.png")])
    _add_common(p, "simulate")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object instead of the summary")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="also write the JSON object to FILE (default: not written; a failed run "
                        "writes hcmpc-results/simulate-partial.json and says so)")
    p.add_argument("--plot", default=None, metavar="FILE",
                   help="draw states, inputs, the X1/X2 bands and where the prediction's tail "
                        "starts to FILE (.png, .pdf, .svg; default: no figure)")
    _debug_flag(p, top=False)
    p.set_defaults(func=cmd_simulate)


def _add_certify(sub: Any) -> None:
    p = add_command(
        sub, "certify", summary="closed-loop performance certificates (Theorems 1 and 2)",
        description="Compute every certificate of the paper for CONFIG's (N, Ntilde): the "
                    "implicit alpha and omega (Lemma 3), Theorem 1's alpha and Theorem 2's omega "
                    "(with --sigma), the baseline alpha, and the closed-loop bounds at x0. A "
                    "priori (uniform over X1: exact, global or sampled evidence) or a posteriori "
                    "(along the closed loop from x0). Only proven values are reported as "
                    "certified; estimates say so. Exit 1 when a simulated cost breaks a bound.",
        examples=["hcmpc certify scalar",
                  "hcmpc certify examples/mass_spring_damper.toml --sigma auto --out report.json",
                  "hcmpc certify scalar --mode a-posteriori --x0 5 --json"])
    _add_common(p, "certify")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object instead of the summary")
    p.add_argument("--verbose", action="store_true",
                   help="keep solver internals (status codes, KKT residuals) in the summary's "
                        "reasons (the JSON always has them; default: left out)")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="also write the JSON object to FILE (default: not written)")
    p.add_argument("--plot", default=None, metavar="FILE",
                   help="draw the implicit alpha (Lemma 3) over X1 with the worst state marked, "
                        "for 1-D and 2-D models (default: no figure)")
    _debug_flag(p, top=False)
    p.set_defaults(func=cmd_certify)


def _add_reproduce(sub: Any) -> None:
    p = add_command(
        sub, "reproduce", summary="reproduce the paper's figures and tables",
        description="Recompute an example of the paper's Section VI (the scalar system, the "
                    "double integrator, the quadrotor) and write its figures, a results.json and "
                    "a report.md that compares every number with the paper's and checks the "
                    "structural claims. Exit 1 when a structural check fails.",
        examples=["hcmpc reproduce scalar --fast", "hcmpc reproduce all --out hcmpc-results"])
    p.add_argument("name", choices=(*EXAMPLE_NAMES, "all"),
                   help="which example of Section VI, or all three")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output directory (default: hcmpc-results/NAME, or hcmpc-results for all)")
    p.add_argument("--fast", action="store_true",
                   help="fewer states and steps, for CI (default: the paper's settings)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    _debug_flag(p, top=False)
    p.set_defaults(func=cmd_reproduce)


def _add_bench(sub: Any) -> None:
    p = add_command(
        sub, "bench", summary="time the solvers on an example",
        description="Time the closed loop of an example with every hcmpc backend that applies "
                    "and with peer implementations (plain CasADi + IPOPT, do-mpc), interleaved "
                    "and repeated, on the machine it runs on; prints the median and maximum step "
                    "times and the costs (docs/benchmarks.md).",
        examples=["hcmpc bench scalar --steps 20 --repeat 1",
                  "hcmpc bench quadrotor --backends sqp,ipopt,casadi-ipopt --json"])
    p.add_argument("name", help=f"a benchmark ({', '.join(BENCHMARKS)}; docs/benchmarks.md) or "
                   "any config (a TOML file or a built-in config name), timed from its x0")
    add_flags(p, "bench", (BenchOptions,))
    p.add_argument("--backends", default=None, metavar="A,B,...",
                   help=f"restrict the rows to these: hcmpc backends ({', '.join(backends_with())};"
                        f" also written hcmpc-NAME) and peers ({', '.join(_bench_peers())}) "
                        "(default: every one that applies)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="write the JSON object to FILE (default: hcmpc-results/bench-NAME.json, "
                        "named on stderr)")
    p.add_argument("--plot", default=None, metavar="FILE",
                   help="draw median and max step time per method and variant (default: no "
                        "figure)")
    _debug_flag(p, top=False)
    p.set_defaults(func=cmd_bench)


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
        trusted = getattr(args, "allow_solver_option", None) or ()
        with signals_as_interrupts(), code_policy(policy), trusting_solver_options(trusted):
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
        print(f"hcmpc: {str(err) or 'interrupted'}{f'; {note}' if note else ''}", file=sys.stderr)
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
