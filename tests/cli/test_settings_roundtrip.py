"""Meta-test: every declared setting reads back the same through its flag, TOML key and keyword.

For every :class:`~hcmpc.certificates.options.CertifyOptions` field, the flag
of ``hcmpc certify`` and of ``hcmpc sweep`` (both from
:data:`hcmpc.cli._certify_flags.CERTIFY_FLAGS`), the ``[certify]`` key of a
TOML file and the Python keyword must give the same value; every
:class:`~hcmpc.sweep.options.SweepOptions` field has its ``hcmpc sweep``
flag, read back into the same keyword.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from hcmpc.certificates.options import CHOICES, CertifyOptions
from hcmpc.cli._certify_flags import CERTIFY_FLAGS, NO_FLAG, certify_overrides, flag_of
from hcmpc.cli.main import build_parser
from hcmpc.config import load_config
from hcmpc.config.reference import render_markdown
from hcmpc.sweep.options import SweepOptions

ROOT = Path(__file__).resolve().parents[2]
SCALAR = ROOT / "examples" / "scalar.toml"
#: a value other than the default for each field: (as typed on the command line, in TOML, in Python)
SAMPLES = {
    "sigma": ("0.5,0.6,0.7,0.8", "[0.5, 0.6, 0.7, 0.8]", (0.5, 0.6, 0.7, 0.8)),
    "holdability_c": ("2.5", "2.5", 2.5),
    "epsilon": ("0.125", "0.125", 0.125),
    "threshold": ("1e-4", "1e-4", 1e-4),
    "steps": (None, "17", 17),
    "samples": ("33", "33", 33),
    "confidence": ("0.9", "0.9", 0.9),
    "seed": (None, "4", 4),
    "tolerance": ("1e-5", "1e-5", 1e-5),
    "time_limit": ("12.5", "12.5", 12.5),
    "split": ("2", "2", 2),
    "baseline": ("", "false", False),
    "simulate": (None, "false", False),
}
#: what the sweep parser needs besides the flag under test
COMMANDS = {"certify": ["certify", str(SCALAR)],
            "sweep": ["sweep", str(SCALAR), "--N", "6", "--Ntilde", "3"]}


def _sample(name: str) -> tuple[str | None, str, object]:
    if name in CHOICES:
        default = CertifyOptions.__dataclass_fields__[name].default
        other = next(c for c in reversed(CHOICES[name]) if c != default)
        return other, f'"{other}"', other
    return SAMPLES[name]


FIELDS = [f.name for f in dataclasses.fields(CertifyOptions)]


def test_every_field_is_a_flag_or_says_why_not() -> None:
    flagged = {f.field for f in CERTIFY_FLAGS}
    assert flagged.isdisjoint(NO_FLAG)
    assert flagged | set(NO_FLAG) == set(FIELDS)
    assert all(name in SAMPLES or name in CHOICES for name in FIELDS)


@pytest.mark.parametrize("name", FIELDS)
def test_keyword_and_toml_key_read_back_the_same(name: str, tmp_path: Path) -> None:
    _, toml, value = _sample(name)
    assert getattr(CertifyOptions(**{name: value}), name) == value
    assert getattr(CertifyOptions(), name) != value  # the sample is not the default
    cfg_file = tmp_path / "c.toml"
    cfg_file.write_text(SCALAR.read_text() + f"\n[certify]\n{name} = {toml}\n")
    assert getattr(load_config(cfg_file).certify, name) == value


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize("name", [f.field for f in CERTIFY_FLAGS])
def test_flag_reads_back_the_same_in_every_command(command: str, name: str) -> None:
    text, _, value = _sample(name)
    flag = flag_of(name)
    argv = [*COMMANDS[command], flag] + ([text] if text else [])
    args = build_parser().parse_args(argv)
    overrides = certify_overrides(args)
    cfg = load_config(SCALAR, {"certify": overrides})
    assert getattr(cfg.certify, name) == value
    untouched = certify_overrides(build_parser().parse_args(COMMANDS[command]))
    assert set(untouched.values()) == {None}  # a flag not given keeps the config's value


def test_help_of_a_flag_shows_the_declared_default() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for command in COMMANDS:
        helps = {a.option_strings[0]: a.help for a in sub.choices[command]._actions
                 if a.option_strings}
        assert "else 1e-06)" in helps["--tolerance"] and "else 256)" in helps["--samples"]
        assert {f.flag for f in CERTIFY_FLAGS} <= set(helps)


def test_reference_page_names_each_flag() -> None:
    page = render_markdown()
    for flag in CERTIFY_FLAGS:
        assert f"| `{flag.field}` | `{flag.flag}` |" in page


def test_every_sweep_option_has_its_flag() -> None:
    """The execution keywords of :func:`hcmpc.sweep.sweep` are flags of ``hcmpc sweep``."""
    argv = [*COMMANDS["sweep"], "--workers", "3", "--out", "s.json",
            "--target-alpha", "0.5", "--no-certify", "--no-resume", "--no-stop-at-convergence"]
    args = build_parser().parse_args(argv)
    read = {"workers": args.workers, "scheduler": args.scheduler, "out": args.out,
            "target_alpha": args.target_alpha, "certify": not args.no_certify,
            "resume": not args.no_resume, "stop_at_convergence": args.stop_at_convergence}
    options = SweepOptions.of(**read)
    assert (options.execution.workers, options.out, options.target_alpha) == (
        3, Path("s.json"), 0.5)
    assert (options.certify, options.execution.resume, options.stop_at_convergence) == (
        False,) * 3
    assert set(read) - {"workers", "scheduler", "resume"} | {"execution"} == {
        f.name for f in dataclasses.fields(SweepOptions)}
    # a scheduler's own workers run the rows: --scheduler reads back alone (with --workers it
    # is refused, tests/faults/test_faults_what_ran.py)
    dask = build_parser().parse_args([*COMMANDS["sweep"], "--scheduler", "tcp://h:1"])
    assert SweepOptions.of(scheduler=dask.scheduler).execution.scheduler == "tcp://h:1"


def _toml_value(text: str) -> object:
    import tomllib

    return tomllib.loads(f"v = {text}")["v"]


@pytest.mark.parametrize("name", [f.field for f in CERTIFY_FLAGS])
def test_sweep_keyword_override_and_flag_give_the_same_rows(name: str, capsys) -> None:
    """The Python keyword of :func:`hcmpc.sweep.sweep`, the ``[certify]`` override and the
    ``hcmpc sweep`` flag select the same rows (the spec hash covers every setting); a skipped
    pair (``Ntilde > N``) keeps it cheap."""
    from hcmpc.cli.main import main
    from hcmpc.sweep import sweep

    text, toml, value = _sample(name)
    grid = {"N": "2", "Ntilde": "3", "workers": 1}
    by_keyword = sweep(SCALAR, **grid, **{name: value}).spec
    by_override = sweep(SCALAR, **grid, overrides={"certify": {name: _toml_value(toml)}}).spec
    assert main(["sweep", str(SCALAR), "--N", "2", "--Ntilde", "3", flag_of(name),
                 *([text] if text else []), "--json"]) == 0
    by_flag = json.loads(capsys.readouterr().out)["spec"]
    assert by_keyword == by_override == by_flag != sweep(SCALAR, **grid).spec


def test_sweep_refuses_certify_steps_and_unknown_keywords() -> None:
    from hcmpc.exceptions import ConfigError
    from hcmpc.sweep import sweep

    with pytest.raises(ConfigError, match=r"^steps: a sweep's closed-loop steps are"):
        sweep(SCALAR, N="2", Ntilde="3", steps=5)
    with pytest.raises(ConfigError, match=r"^wokers: unknown certify option"):
        sweep(SCALAR, N="2", Ntilde="3", wokers=2)


def test_documented_aux_backend_default_is_what_the_controller_picks() -> None:
    """The reference, the help and ``Settings`` said "backend"; the controller picks sqp."""
    from hcmpc.compilation import find_compiler
    from hcmpc.controller import HCMPC
    from hcmpc.examples import quadrotor, scalar
    from hcmpc.solvers.registry import AUX_BACKEND_DEFAULT, AUX_NLP_BACKEND
    from hcmpc.transcription.sqp_kernels import hpipm_paths

    assert AUX_BACKEND_DEFAULT in " ".join(render_markdown().split())
    assert AUX_BACKEND_DEFAULT.startswith(f"{AUX_NLP_BACKEND} for nonlinear problems")
    nonlinear = HCMPC(quadrotor.problem(4, 2))
    able = bool(find_compiler()) and hpipm_paths() is not None
    assert nonlinear.aux_backend == (AUX_NLP_BACKEND if able else nonlinear.backend)
    assert HCMPC(scalar.problem(5, 3)).aux_backend == "daqp"  # "else the backend"
