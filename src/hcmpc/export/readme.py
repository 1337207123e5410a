"""The ``README.md`` of an export: what the controller is, what is certified, how to build it.

The certificate numbers are copied from the
:class:`~hcmpc.certificates.report.report.CertificationReport` the caller computed for
the exported pair ``(N, Ntilde)`` (its ``to_dict()``), with each certificate's
status and statement as the report gives them: a value reads as certified only
when the report says ``certified``, and estimates are marked as estimates.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hcmpc.export.data import ExportData
from hcmpc.export.verify import Verification


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def _set_text(constraint: Any) -> str:
    """A readable description of ``X1`` (its affine rows when it has them)."""
    if constraint is None:
        return "unconstrained"
    lines = [f"`{' '.join(repr(constraint).split())}`"]
    if getattr(constraint, "is_affine", False):
        rows = constraint.affine_rows()
        lines.append("")
        lines.append("Rows `E_prev x_{j-1} + E x_j <= e` (a CBF condition links x_{j-1}):")
        lines.append("")
        lines.append("| E_prev | E | e |")
        lines.append("|---|---|---|")
        for i in range(rows.count):
            lines.append(f"| {np.round(rows.E_prev[i], 12).tolist()} | "
                         f"{np.round(rows.E[i], 12).tolist()} | {rows.e[i]:.12g} |")
    return "\n".join(lines)


def _certificates(report: dict[str, Any] | None) -> list[str]:
    if report is None:
        return [("No certificate was computed for this export (`hcmpc export` computes them; "
                "from Python pass `report=certify(mpc, ...)` to `hcmpc.export`). Nothing here "
                "is certified.")]
    lines = [f"Computed by `hcmpc.certificates.certify` for (N, Ntilde) = "
             f"({report['N']}, {report['Ntilde']}), mode {report['mode']}, method "
             f"{report['method']}" + (f", x0 = {report['x0']}" if report.get("x0") else "") + ".",
             "", "| certificate | value | status | estimate | equation | statement |",
             "|---|---|---|---|---|---|"]
    for name, cert in report["certificates"].items():
        statement = cert.get("statement") or cert.get("reason") or ""
        lines.append(f"| {name} | {_fmt(cert['value'])} | {cert['status']} | "
                     f"{'yes' if cert['estimate'] else 'no'} | {cert.get('equation') or '-'} | "
                     f"{' '.join(str(statement).split())} |")
    bounds = report.get("bounds") or {}
    if bounds.get("upper") is not None or bounds.get("lower") is not None:
        lines += ["", (f"Bounds on the closed-loop cost J at x0: V/(1 - omega) = "
                  f"{_fmt(bounds.get('lower'))} <= J <= V/alpha = {_fmt(bounds.get('upper'))} "
                  f"(V = {_fmt(bounds.get('value'))}).")]
    lines += ["", "Assumptions:", ""]
    assumptions = report.get("assumptions") or {}
    if not assumptions:
        lines.append("- none checked by this mode (a posteriori certificates hold along the "
                     "closed loop they were read from)")
    for name, item in assumptions.items():
        if isinstance(item, dict):
            verdict = item.get("invariant", item.get("status"))
            reason = " ".join(str(item.get("reason", "")).split())
            lines.append(f"- {name}: {_fmt(verdict)}: {reason}")
        else:
            lines.append(f"- {name}: {_fmt(item)}")
    for finding in report.get("findings") or []:
        lines.append(f"- finding ({finding['level']}): {finding['message']}")
    return lines


def _verification(result: Verification | None) -> list[str]:
    if result is None:
        return ["Not verified at export time (`--no-verify`, `verify_export=False`)."]
    verdict = "passed" if result.passed else "FAILED"
    lines = [(f"Verification {verdict}: the closed loop in C and in Python (backend "
             f"{result.backend}) from each x0; inputs equal to {result.to_dict()['tolerance']:g} "
             "(absolute, scaled by max(1, |u|)), values to the same relative tolerance, "
             "statuses equal."), "",
             "| x0 | steps | Python | C | input error | value error |", "|---|---|---|---|---|---|"]
    for c in result.checks:
        lines.append(f"| {[round(v, 6) for v in c.x0]} | {c.steps} | {c.python_status} | "
                     f"{c.c_status} | {c.input_error:.2e} | {c.value_error:.2e} |")
    return lines


def readme(data: ExportData, *, title: str, hashes: dict[str, str], X1: Any,
           report: dict[str, Any] | None, verification: Verification | None) -> str:
    """The README text (see the module docstring)."""
    hash_lines = [f"- {name}: `{value}`" for name, value in hashes.items()]
    body = [
        f"# {title}", "",
        "A self-contained C99 HC-MPC controller written by `hcmpc export` (needs only libm).",
        "", f"- problem: {data.problem}; nx = {data.nx}, nu = {data.nu}",
        (f"- QP: {data.nz} variables, {data.m} rows (condensed, "
        f"{'pre-stabilised u = Kx + v' if data.prestabilised else 'v = u'}), solved by the "
        "dual active-set method of `hcmpc_ldp.c` (exact KKT point of its final working set)"),
        *hash_lines, "", "## Build and call", "",
        ("```sh\nmake            # libhcmpc_controller.a and libhcmpc_controller.so\n"
         "make check      # replays the verification's reference states on this machine\n```"),
        "",
        ("```c\n#include \"hcmpc_controller.h\"\n\ndouble x[HCMPC_NX] = {0}, u[HCMPC_NU];\n"
        "hcmpc_info info;\nif (hcmpc_step(x, u, &info) != HCMPC_OPTIMAL) {\n"
        "    /* refused: hcmpc_status_name(info.status); u was not written */\n}\n```"), "",
        "## Near-term set X1", "", _set_text(X1), "",
        "## Certificates", "", *_certificates(report), "",
        "## Verification", "", *_verification(verification), "",
        ("The certificates are about the exact minimiser of the QP; the exported solver "
        "returns it to round-off, which the verification measures against the Python "
        "controller. Re-verify on the target by running the same closed loops there (see "
        "the hcmpc documentation, *Deploying*)."), ""]
    return "\n".join(body)
