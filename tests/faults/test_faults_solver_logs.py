"""Issue 30, item 4: solver logs go to stderr, so ``hcmpc simulate --json`` stays parseable.

IPOPT (``print_level``, ``sb = "no"``), fatrop (``fatrop.print_level``) and OSQP
(``verbose``) print from C to file descriptor 1; ``--json`` printed their logs before
its JSON object. Solves and builds now run with descriptor 1 on stderr
(:mod:`hcmpc.solvers._output`).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from .conftest import assert_clean, run_child, scalar_config


@pytest.mark.parametrize("backend, options", [
    ("ipopt", {"print_level": 5, "sb": "no"}),
    ("ipopt", {"ipopt.print_level": 3, "print_time": True}),
    ("ipopt-compiled", {"print_level": 5}),
    ("fatrop", {"fatrop.print_level": 5}),
    ("osqp", {"verbose": True}),
])
def test_json_stays_parseable_with_solver_output(backend: str, options: dict,
                                                 tmp_path: Path) -> None:
    lines = "\n".join(f'"{k}" = {json.dumps(v)}' for k, v in options.items())
    cfg = scalar_config(tmp_path, f'\n[solver]\nbackend = "{backend}"\n[solver.options]\n{lines}\n')
    run = run_child(["simulate", str(cfg), "--json", "--steps", "3"], cwd=tmp_path)
    assert_clean(run, [0])
    payload = json.loads(run.out)  # stdout is the JSON object and nothing else
    assert isinstance(payload, dict) and payload
    assert run.err.strip(), "the solver's log went nowhere"
