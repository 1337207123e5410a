"""Every code block of README.md and docs/*.md runs (see tests/docs/doc_runner.py), plus page checks.

One test per page: its blocks run in order in one fresh folder. Checks that
only make sense for one page (the shipped config a page shows, files a page
says it writes, output a page promises) follow the run.
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Callable
from pathlib import Path

import pytest
from doc_runner import ROOT, PageRun, blocks, run_page

#: pages whose blocks another test runs (with checks of its own), not run twice
OWN_RUNNERS = {"sweep.md": ROOT / "tests" / "sweep" / "test_sweep_docs.py"}
PAGES = [ROOT / "README.md", *sorted(p for p in (ROOT / "docs").glob("*.md")
                                     if not OWN_RUNNERS.get(p.name, Path("/nonexistent")).is_file())]


def _readme(run: PageRun) -> None:
    kinds = [b.kind for b in blocks(run.page)]
    assert kinds.count("bash") >= 2 and "python" in kinds and "console" in kinds
    assert (run.folder / "hcmpc-results" / "scalar" / "report.md").is_file()
    # the figures go to the ignored hcmpc-results/, never loose in a checkout
    assert (run.folder / "hcmpc-results" / "alpha.png").is_file()
    assert not list(run.folder.glob("*.png")), sorted(run.folder.glob("*.png"))
    ignored = (ROOT / ".gitignore").read_text().split()
    assert "hcmpc-results/" in ignored


def _certificates(run: PageRun) -> None:
    assert [b.kind for b in blocks(run.page)].count("python") >= 2
    assert json.loads((run.folder / "report.json").read_text())["method"] == "global"


def _invariant_sets(run: PageRun) -> None:
    from hcmpc.config._loader import builtin_configs

    (toml,) = [b.code for b in blocks(run.page) if b.kind == "toml"]
    shipped = tomllib.loads(builtin_configs()["double_integrator_invariant"].read_text())
    assert tomllib.loads(toml) == shipped
    assert run.configs[0].problem.X1.result.maximal
    assert all("not control invariant" not in c.err for c in run.commands)
    assert (run.folder / "X1.toml").is_file() and (run.folder / "invariant.png").is_file()


def _trust_and_faults(run: PageRun) -> None:
    kinds = [b.kind for b in blocks(run.page)]
    assert kinds.count("bash") >= 3 and kinds.count("python") >= 2
    for proc, block in zip(run.bash, [b for b in blocks(run.page) if b.kind == "bash"]):
        if "--N 5,9000" in block.code:
            assert "['completed', 'error']" in proc.stdout
        if "--steps 100000000" in block.code:
            assert "converged" in proc.stdout
    refused = [c for c in run.commands if "demo/ipopt_log.toml" in c.argv and c.code == 2]
    assert refused and "solver.options.ipopt.output_file: refused" in refused[0].err
    assert (run.folder / "ipopt.log").is_file()  # IPOPT opened it once allowed


def _getting_started(run: PageRun) -> None:
    names = {Path(c.source).name for c in run.configs}
    assert {"msd.toml", "pendulum.toml"} <= names, names
    assert (run.folder / "msd.png").stat().st_size > 10_000


def _interop(run: PageRun) -> None:
    assert run.namespace["run"].times[1] == pytest.approx(0.1)


def _configuration(run: PageRun) -> None:
    from hcmpc.config.reference import render_markdown
    from hcmpc.config.schema import TABLES

    text = render_markdown()
    for spec in TABLES:
        for key in spec.keys:
            assert f"| `{key.name}` |" in text, (spec.name, key.name)
    assert "<!-- hcmpc:config-reference -->" in run.page.read_text()


def _setpoints(run: PageRun) -> None:
    """The output the page shows is what the commands print; the figure is written."""
    simulate, certify, schedule = run.commands
    shown = next(b.code for b in blocks(run.page) if b.kind == "text").splitlines()
    for line in shown[:3]:  # x0, coordinates, status (J's digits are the solver's)
        assert line in simulate.out.splitlines(), line
    assert "converged: ||x_k - x_s|| <= 1e-06" in simulate.out
    assert "coordinates: shifted coordinates x - x_s" in certify.out
    assert (run.folder / "hcmpc-results" / "setpoint.png").is_file()
    assert [c.problem.coordinates.augmented for c in run.configs] == [False, True, False]
    assert "segment from step 150   target [-0.3, 0.0]" in schedule.out
    assert [s.start for s in run.namespace["run"].segments] == [0, 150]


def _soft_constraints(run: PageRun) -> None:
    soft = json.loads((run.folder / "soft.json").read_text())
    assert soft["status"] == "completed" and soft["slack_max"] > 0.1
    assert len(soft["slacks"]) == soft["steps"] and soft["slacks"][-1] == 0.0
    hard = [c for c in run.commands if "examples/mass_spring_damper.toml" in c.argv]
    assert hard and hard[0].code == 1 and "infeasible" in hard[0].err


def _disturbances(run: PageRun) -> None:
    (toml,) = [b.code for b in blocks(run.page) if b.kind == "toml"]
    shipped = tomllib.loads((ROOT / "examples" / "mass_spring_damper_field.toml").read_text())
    shown = tomllib.loads(toml)
    assert shown == {k: shipped[k] for k in ("plant", "disturbance", "measurement")}
    field = json.loads((run.folder / "hcmpc-results" / "field.json").read_text())
    assert field["conditions"].startswith("plant: LinearDynamics") and field["disturbances"]
    assert (run.folder / "hcmpc-results" / "field.png").stat().st_size > 10_000
    assert "robust" in (run.folder / "hcmpc-results" / "X1-robust.toml").read_text()


def _worked_example(run: PageRun) -> None:
    results = run.folder / "hcmpc-results"
    tracking = json.loads((results / "tracking.json").read_text())
    assert tracking["status"] == "completed" and tracking["coordinates"]["system"] == "shifted"
    assert tracking["disturbances"] and tracking["slack_max"] == 0.0
    pushed = json.loads((results / "pushed.json").read_text())
    assert pushed["status"] == "infeasible" and max(pushed["violation_X1"]) > 0
    for figure in ("tracking.png", "tracking-predictions.png"):
        assert (results / figure).stat().st_size > 10_000


CHECKS: dict[str, Callable[[PageRun], None]] = {
    "README.md": _readme,
    "certificates.md": _certificates,
    "invariant-sets.md": _invariant_sets,
    "trust-and-faults.md": _trust_and_faults,
    "getting-started.md": _getting_started,
    "interop.md": _interop,
    "configuration.md": _configuration,
    "setpoints.md": _setpoints,
    "soft-constraints.md": _soft_constraints,
    "disturbances.md": _disturbances,
    "worked-example.md": _worked_example,
}


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_every_block_runs(page: Path, tmp_path: Path) -> None:
    run = run_page(page, tmp_path)
    check = CHECKS.get(page.name)
    if check is not None:
        check(run)


def test_pages_with_checks_exist() -> None:
    assert set(CHECKS) <= {p.name for p in PAGES}
