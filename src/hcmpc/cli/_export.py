"""``hcmpc export``: write a controller as a dependency-free C99 library and verify it.

The config's controller (``--N``/``--Ntilde`` override the horizons) is written
to ``--out DIR`` by :func:`hcmpc.export.export`; the README gets the
certificates of the config's ``[certify]`` settings (HC configs; the certify
flags ``--sigma``, ``--mode``, ``--aux-backend`` ... replace them, declared in
:mod:`hcmpc.settings.certify`), the verification compiles the library and
compares the closed loops of C and Python. Progress goes to stderr
(:mod:`hcmpc.cli._progress`). No file of the export may be an input of the run
(the config, a module its code references load). A nonlinear model is exported as
hcmpc's converged SQP (:mod:`hcmpc.export.nonlinear`; ``--max-iter`` and
``--time-budget`` are its real-time limits). Exit 0 when the verification passed,
1 when it did not, 2 for a configuration the export refuses (a model CasADi cannot
generate C for, an oversized QP). A K-segment
``[[schedule]]`` config is exported and verified without certificates (they are
stated for the two-horizon problem).
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path
from typing import Any

from hcmpc.cli._fieldflags import add_flags, keywords
from hcmpc.config._fields import fields_as
from hcmpc.export.options import ExportOptions
from hcmpc.cli._flags import check_backends, execution_of, flags_named, load
from hcmpc.cli._help import add_command
from hcmpc.cli._output import check_outputs, dumps, finalize
from hcmpc.cli._simulate import certify_options, check_run_outputs, config_inputs, overrides_from


def add_export_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``hcmpc export`` on the subparsers object ``sub``."""
    p = add_command(
        sub, "export", summary="write the controller as a dependency-free C library, verified",
        description="Write the controller of CONFIG as C99 sources (hcmpc_controller.h, "
                    "the data, the solver: a QP solver for linear-quadratic problems, hcmpc's "
                    "converged SQP with CasADi-generated kernels for nonlinear ones; a Makefile "
                    "and a README with the certificates) into --out, compile it with the "
                    "system's cc and run the same closed loops in C and Python.",
        examples=["hcmpc export examples/double_integrator.toml --out ctrl/",
                  "hcmpc export examples/quadrotor.toml --out quad-ctrl --time-budget 0.002",
                  "hcmpc export scalar --N 7 --Ntilde 3 --out scalar-ctrl --json"])
    p.add_argument("config", help="a TOML file or the name of a built-in config")
    add_flags(p, "export")
    add_flags(p, "export", (ExportOptions,))
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show the traceback of errors (default: one line per error)")
    p.set_defaults(func=cmd_export)
    return p


def config_hash(path: str, overrides: dict[str, Any]) -> str:
    """SHA-256 of the config file's bytes and the command-line values that replace them."""
    digest = hashlib.sha256(Path(path).read_bytes())
    given = {t: {k: v for k, v in vals.items() if v is not None} for t, vals in overrides.items()}
    given = {t: vals for t, vals in given.items() if vals}  # no value given: the file's hash
    digest.update(json.dumps(given, sort_keys=True, default=repr).encode())
    return digest.hexdigest()


def check_export_outputs(cfg: Any, out: str | Path) -> None:
    """Refuse an ``--out`` where a file of the export would be an input of the run.

    The sources, ``Makefile`` and ``README.md`` go through the check of every
    command's outputs (not the config, not a module file where the config's
    code references load from); the compiled library, which hcmpc builds from
    those sources and which is not a Python module, only must not be an input.
    """
    from hcmpc.export.build import library_path
    from hcmpc.export.csource import CONTROLLER_FILES, SOLVER_FILES
    from hcmpc.export.selfcheck import CHECK_FILE
    from hcmpc.export.sqp_source import FIXED_FILES, GENERATED_FILES

    folder = Path(out).expanduser()
    names = [*CONTROLLER_FILES, *SOLVER_FILES, *GENERATED_FILES, *FIXED_FILES, "Makefile",
             "CMakeLists.txt", CHECK_FILE, "README.md"]
    check_run_outputs(cfg, {f"--out ({name})": folder / name for name in names})
    check_outputs({"--out (library)": library_path(folder)}, config_inputs(cfg))


def cmd_export(args: argparse.Namespace) -> int:
    from hcmpc.cli._progress import Reporter

    overrides = overrides_from(args, "export")
    with fields_as({f.name: f.flag for f in ExportOptions.declared() if f.flag}):
        options = ExportOptions(**keywords(args, "export", ExportOptions))
    with Reporter("export") as progress:
        progress.stage("loading the config")
        cfg = load(args, overrides)
        check_export_outputs(cfg, options.out)
        result, report = _export_run(args, cfg, options, overrides, progress)
    return _export_report(args, cfg, result, report)


def _export_run(args: argparse.Namespace, cfg: Any, options: ExportOptions,
                overrides: dict[str, Any], progress: Any) -> tuple[Any, Any]:
    """Build, certify (HC configs, verified exports) and export; the result and the report."""
    from hcmpc.export import export
    from hcmpc.export.data import check_size, exportable_qp
    from hcmpc.export.nonlinear import reference_controller

    with flags_named(overrides):
        linear = cfg.ocp.is_linear_quadratic
        if linear:
            check_size(cfg.ocp)  # before the solver condenses a QP the export would refuse
        progress.stage("building the solver")
        mpc = cfg.run.controller()
        if linear:
            exportable_qp(mpc)  # refuses an oversized QP before any work
        else:  # refuses a model CasADi cannot generate C for, before any certificate
            reference_controller(mpc, options.max_iter)
        report = None
        if cfg.problem is not None and options.verify:
            from hcmpc.certificates import certify

            check_backends(cfg, overrides, aux=True)
            cert = certify_options(cfg)
            progress.stage(f"certifying ({cert.mode}, method {cert.method})")
            with execution_of(args, "export") as execution:
                report = certify(mpc, cert, x0=cfg.simulation.x0, progress=progress.fraction,
                                 execution=execution)
        progress.stage("exporting")
        result = export(mpc, options.out, report=report, x0=cfg.simulation.x0,
                        steps=cfg.simulation.steps, verify_export=options.verify,
                        config_hash=config_hash(cfg.source, overrides),
                        state_names=cfg.state_names, input_names=cfg.input_names,
                        progress=progress.fraction, max_iter=options.max_iter,
                        time_budget=options.time_budget)
    return result, report


def _export_report(args: argparse.Namespace, cfg: Any, result: Any, report: Any) -> int:
    """Print what was exported; the exit code."""
    from hcmpc.export.escape import terminal
    from hcmpc.export.verify import INPUT_TOL

    payload = finalize({
        "command": "export", "config": cfg.source, "problem": result.data.problem,
        "out": str(result.folder), "files": [p.name for p in result.files],
        "data_sha256": result.data_hash, "config_sha256": result.config_hash,
        "verification": None if result.verification is None else result.verification.to_dict(),
        "certificates": None if report is None else {
            k: {"value": v["value"], "status": v["status"]}
            for k, v in report.to_dict()["certificates"].items()}})
    if args.json:
        print(dumps(payload))
    else:
        print(f"exported {terminal(result.data.problem)} to {terminal(result.folder)}/: "
              + ", ".join(payload["files"]))
        ver = result.verification
        if ver is not None:
            print(f"verification {'passed' if ver.passed else 'FAILED'}: {len(ver.checks)} "
                  f"closed loops in C and Python ({ver.backend}), largest input difference "
                  f"{ver.input_error:.2e} (tolerance {INPUT_TOL:g}); build with: make -C {result.folder}")
    return 0 if result.verification is None or result.verification.passed else 1
