"""``hcmpc simulate`` (and the other subcommands' wiring), run in-process through ``main``."""

from __future__ import annotations

import json
import math
import types
from pathlib import Path

import pytest

from hcmpc.cli.main import build_parser, main

ROOT = Path(__file__).resolve().parents[2]
SCALAR = ROOT / "examples" / "scalar.toml"
REQUIRED_KEYS = {
    "status", "states", "inputs", "stage_costs", "value_initial", "closed_loop_cost", "steps",
    "solve_time_ms", "constraint_violation_max", "converged_step", "truncated", "residual_norm",
    "failed_step", "failed_state", "message", "N", "Ntilde", "backend", "step_time_ms",
}


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, dict, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, json.loads(captured.out), captured.err


def no_nan(obj: object) -> None:
    if isinstance(obj, float):
        assert math.isfinite(obj)
    elif isinstance(obj, dict):
        for key, value in obj.items():
            assert key == key.strip() and " " not in key
            no_nan(value)
    elif isinstance(obj, list):
        for value in obj:
            no_nan(value)


def test_scalar_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, data, err = run_json(capsys, "simulate", str(SCALAR), "--json", "--no-stop-at-convergence")
    assert code == 0, err
    assert REQUIRED_KEYS <= set(data)
    assert data["status"] == "completed" and data["success"] is True
    assert data["value_initial"] == pytest.approx(409.8377281947, rel=1e-10)
    assert math.isfinite(data["closed_loop_cost"]) and data["closed_loop_cost"] > data["value_initial"]
    assert (data["N"], data["Ntilde"], data["backend"]) == (5, 3, "daqp")
    assert data["steps"] == 200
    assert len(data["states"]) == 201 and len(data["states"][0]) == 1
    assert len(data["inputs"]) == 200 and len(data["inputs"][0]) == 1
    assert len(data["stage_costs"]) == 200
    assert set(data["solve_time_ms"]) == {"mean", "median", "max"}
    assert data["constraint_violation_max"] <= 1e-9
    assert data["converged_step"] is not None and data["truncated"] is False
    assert data["failed_step"] is None and data["failed_state"] is None
    assert data["invariance"]["invariant"] is True
    no_nan(data)


def test_scalar_readable_summary_and_builtin_name(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "scalar", "--steps", "20"]) == 0
    out = capsys.readouterr().out
    assert "V_5^3(x0)               409.8377281947" in out
    assert "completed after 20 steps" in out
    assert "solver's own time [ms]" in out and "solve time [ms]" not in out
    assert "step wall time [ms]" in out and "size a real-time loop with its max" in out


def test_json_gives_the_solver_time_and_the_step_wall_time(capsys) -> None:
    """Issue 29: the step's wall time besides the solver's own (which understates it)."""
    code, data, err = run_json(capsys, "simulate", "scalar", "--json", "--steps", "20")
    assert code == 0, err
    solver, step = data["solve_time_ms"], data["step_time_ms"]
    assert set(step) == {"mean", "median", "max"} and step["median"] > 0
    assert step["mean"] >= solver["mean"] and step["max"] >= solver["max"]


def test_flags_override_the_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out_file = tmp_path / "res.json"
    code, data, _ = run_json(capsys, "simulate", "scalar", "--N", "11", "--Ntilde", "4",
                             "--x0", "-4.4", "--steps", "7", "--backend", "osqp", "--json",
                             "--out", str(out_file))
    assert code == 0
    assert (data["N"], data["Ntilde"], data["backend"], data["steps"]) == (11, 4, "osqp", 7)
    assert data["x0"] == [-4.4]
    assert json.loads(out_file.read_text()) == data


def test_infeasible_x0_writes_partial_data(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code = main(["simulate", str(SCALAR), "--x0", "7"])
    captured = capsys.readouterr()
    assert code == 1
    err = [line for line in captured.err.splitlines() if line]
    assert len(err) == 1 and err[0].startswith("hcmpc: error: closed loop stopped: step 0")
    assert "x = [7.0]" in err[0] and "hcmpc-results/simulate-partial.json" in err[0]
    assert "Traceback" not in captured.err
    data = json.loads((tmp_path / "hcmpc-results" / "simulate-partial.json").read_text())
    assert REQUIRED_KEYS <= set(data)
    assert data["status"] == "infeasible" and data["failed_step"] == 0
    assert data["failed_state"] == [7.0] and data["states"] == [[7.0]]
    assert data["value_initial"] is None and "value_initial" in data["null_reasons"]
    assert "X1" in data["message"]


def test_infeasible_later_step_keeps_earlier_steps(capsys: pytest.CaptureFixture[str],
                                                   tmp_path: Path) -> None:
    """A plant-model mismatch is not needed: a too-small U makes x grow out of X1 mid-run."""
    text = SCALAR.read_text().replace("[inputs]\nlower = [-5.0]\nupper = [5.0]",
                                      "[inputs]\nlower = [-1.0]\nupper = [1.0]")
    cfg = tmp_path / "weak.toml"
    cfg.write_text(text.replace("x0 = [5.0]", "x0 = [2.5]"))
    out = tmp_path / "partial.json"
    code = main(["simulate", str(cfg), "--json", "--out", str(out)])
    captured = capsys.readouterr()
    assert "hcmpc: warning: X1 is not control invariant for U (Assumption 2)" in captured.err
    assert code == 1
    data = json.loads(out.read_text())
    assert json.loads(captured.out) == data
    assert data["status"] == "infeasible"
    assert data["failed_step"] == data["steps"] >= 1
    assert len(data["states"]) == data["steps"] + 1
    assert data["value_initial"] is not None
    no_nan(data)


def test_schedule_config_simulates(capsys: pytest.CaptureFixture[str]) -> None:
    code, data, _ = run_json(capsys, "simulate", "scalar_schedule", "--json", "--steps", "10")
    assert code == 0
    assert data["problem"] == "MCH(X1:2, middle:2, X2:1)"
    assert data["Ntilde"] is None and "Ntilde" in data["null_reasons"]


def test_double_integrator_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, data, _ = run_json(capsys, "simulate", "double-integrator", "--json", "--steps", "10")
    assert code == 0 and data["status"] == "completed"
    assert len(data["states"][0]) == 4 and len(data["inputs"][0]) == 2
    assert data["invariance"]["invariant"] is None
    assert data["constraint_violation_max"] <= 1e-8


def test_parser_knows_every_subcommand() -> None:
    parser = build_parser()
    for argv in (["certify", "scalar", "--mode", "a-priori", "--sigma", "0.1,0.2,0.3,0.4",
                  "--delta", "holdability", "--holdability-c", "6.5", "--epsilon", "5", "--json"],
                 ["reproduce", "all", "--out", "x", "--fast"],
                 ["bench", "quadrotor", "--steps", "3", "--repeat", "2", "--json"],
                 ["sweep", "scalar", "--N", "5,6", "--Ntilde", "2,3", "--json"]):
        args = parser.parse_args(argv)
        assert callable(args.func)


def test_sweep(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["sweep", "scalar", "--N", "5,6", "--Ntilde", "2,3,7", "--steps", "30",
                 "--no-certify", "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    rows = json.loads(captured.out)["pairs"]
    assert [(r["N"], r["Ntilde"]) for r in rows] == [(5, 2), (5, 3), (5, 7), (6, 2), (6, 3), (6, 7)]
    by = {(r["N"], r["Ntilde"]): r for r in rows}
    assert by[(5, 7)]["status"] == "skipped"
    assert by[(5, 3)]["value_initial"] == pytest.approx(409.8377281947, rel=1e-10)
    assert main(["sweep", "scalar", "--N", "5", "--Ntilde", "3", "--steps", "5", "--no-certify"]) == 0
    table = capsys.readouterr().out
    assert table.splitlines()[0].split()[:4] == ["N", "Ntilde", "status", "V(x0)"]


def _fake_module(monkeypatch: pytest.MonkeyPatch, name: str, **attrs: object) -> list:
    calls: list = []
    module = types.ModuleType(name)
    for key, value in attrs.items():
        setattr(module, key, value)
    module.calls = calls  # type: ignore[attr-defined]
    monkeypatch.setitem(__import__("sys").modules, name, module)
    return calls


def test_certify_calls_the_certificates_api(monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    class Report:
        ok = True  # no error-level finding

        def to_dict(self) -> dict:
            return {"alpha": 0.138, "omega": float("nan"), "admissible": True}

    seen: dict = {}

    def certify(mpc, options, x0=None, progress=None, execution=None):
        seen.update(options.to_dict(), x0=x0, N=mpc.N, Ntilde=mpc.Ntilde, execution=execution)
        return Report()

    from hcmpc.settings import ExecutionOptions

    _fake_module(monkeypatch, "hcmpc.certificates", certify=certify)
    code, data, _ = run_json(capsys, "certify", "scalar", "--sigma", "0.4,0.9,0.6,0.9",
                             "--delta", "holdability", "--holdability-c", "6.53", "--epsilon", "5",
                             "--json")
    assert code == 0
    expected = {"mode": "a-priori", "x0": pytest.approx([5.0]), "sigma": [0.4, 0.9, 0.6, 0.9],
                "delta": "holdability", "holdability_c": 6.53, "epsilon": 5.0,
                "threshold": 1e-5, "steps": 200, "N": 5, "Ntilde": 3}
    assert {k: seen[k] for k in expected} == expected
    assert seen["execution"] == ExecutionOptions()  # in this process: no --workers/--scheduler
    assert data["alpha"] == 0.138
    assert data["omega"] is None and "omega" in data["null_reasons"]


def test_certify_missing_module_is_a_clear_error(monkeypatch: pytest.MonkeyPatch,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    _fake_module(monkeypatch, "hcmpc.certificates")  # a module without certify()
    assert main(["certify", "scalar"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == ("hcmpc: error: hcmpc certify is not available in this installation "
                           "(hcmpc.certificates.certify is missing)")


def test_reproduce_and_bench_are_wired(monkeypatch: pytest.MonkeyPatch,
                                       capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    calls: list = []
    def fake_reproduce(name, out_dir, fast, progress=None):
        progress("half way", 0.5)
        progress("done", 1.0)
        calls.append(("reproduce", (name, out_dir, fast)))
        return {"name": name, "out_dir": str(out_dir), "runtime_s": 0.1, "checks_hold": True}

    _fake_module(monkeypatch, "hcmpc.reproduce", run=fake_reproduce)
    from hcmpc.bench._report import format_table

    def fake_bench(name, progress=None, **kw):
        progress("building", 0.5)
        calls.append(("bench", name, kw))
        return {"benchmark": name, "settings": {"steps": 3, "repeat": 1},
                "variants": {"v": {"description": "one variant"}},
                "results": {"hcmpc-daqp": {"median_ms": 0.01, "mean_ms": 1.5,
                                           "closed_loop_cost": 409.83773041738285},
                            "do-mpc": {"error": "not installed"}}}

    _fake_module(monkeypatch, "hcmpc.bench", run=fake_bench, format_table=format_table)
    assert main(["reproduce", "scalar", "--out", str(tmp_path), "--fast"]) == 0
    assert calls[0] == ("reproduce", ("scalar", tmp_path, True))
    captured = capsys.readouterr()
    assert captured.err == ""  # quick stages print nothing off a terminal
    assert "checks_hold  True" in captured.out
    assert main(["bench", "scalar", "--steps", "3", "--repeat", "2", "--json"]) == 0
    assert calls[1] == ("bench", "scalar", {"steps": 3, "repeat": 2})
    out = capsys.readouterr().out
    assert json.loads(out)["result"]["results"]["hcmpc-daqp"]["mean_ms"] == 1.5
    assert main(["bench", "scalar", "--backends", "daqp,do-mpc"]) == 0
    assert calls[2][2] == {"backends": ["daqp", "do-mpc"]}  # only what was given
    table = capsys.readouterr().out.splitlines()
    assert table[3].split()[:2] == ["method", "median"]
    assert "409.8377304" in table[4].split()  # ten significant digits (the JSON keeps all)
    assert table[5].endswith("error: not installed")


def test_no_subcommand_prints_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "simulate" in capsys.readouterr().err


def test_unwritable_out_is_a_clear_error(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    # the run's exit code is kept, the result printed and saved elsewhere (issue 10)
    assert main(["simulate", "scalar", "--steps", "2", "--out", str(blocker / "res.json")]) == 0
    out, err = capsys.readouterr()
    assert "V_5^3(x0)" in out
    assert "hcmpc: warning: cannot write" in err and "was written to" in err
    saved = Path(err.split("was written to ")[1].split(" instead")[0])
    assert json.loads(saved.read_text())["steps"] == 2
    saved.unlink()


def test_certify_with_the_real_module(capsys: pytest.CaptureFixture[str]) -> None:
    code, data, _ = run_json(capsys, "certify", "scalar", "--json")
    assert code == 0
    assert data["command"] == "certify" and (data["N"], data["Ntilde"]) == (5, 3)
    assert (data["mode"], data["method"]) == ("a-priori", "exact")
    certs = data["certificates"]
    assert round(certs["alpha_implicit"]["value"], 3) == 0.138
    assert round(certs["omega_implicit"]["value"], 3) == 0.256
    for name in ("alpha_rdp", "omega_rdp", "alpha_theorem1", "omega_theorem2", "alpha_lcss"):
        assert set(certs[name]) >= {"value", "admissible", "reason", "worst_state"}
    assert certs["alpha_theorem1"]["value"] is None and certs["alpha_theorem1"]["reason"]
    assert set(data["constants"]) >= {"delta", "kappa", "C1", "C2", "C3", "C4", "sigma1", "c"}
    bounds = data["bounds"]
    assert bounds["upper"] >= bounds["closed_loop_cost"] >= bounds["lower"] >= bounds["value"]
    assert bounds["closed_loop_truncated"] is False
    no_nan(data)


def test_reproduce_failing_checks_exit_1(monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    _fake_module(monkeypatch, "hcmpc.reproduce", run=lambda name, out, fast, progress=None: {
        "name": "all", "parts": {"scalar": {"name": "scalar", "checks_hold": True},
                                 "quadrotor": {"name": "quadrotor", "checks_hold": False}}})
    assert main(["reproduce", "all", "--json"]) == 1
    captured = capsys.readouterr()
    assert json.loads(captured.out)["result"]["parts"]["quadrotor"]["checks_hold"] is False
    assert "do not all hold for quadrotor" in captured.err


def test_certify_aux_backend_and_no_baseline(capsys: pytest.CaptureFixture[str]) -> None:
    code, data, _ = run_json(capsys, "certify", "scalar", "--aux-backend", "osqp", "--no-baseline",
                             "--json")
    assert code == 0
    assert "alpha_lcss" not in data["certificates"]
    assert data["certificates"]["alpha_implicit"]["value"] == pytest.approx(0.138118, abs=1e-6)
