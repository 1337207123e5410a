"""CertifyOptions: one validated object, the same names in Python, TOML and on the CLI."""

import pytest

from hcmpc import ConfigError
from hcmpc.certificates import CertifyOptions
from hcmpc.settings.certify import field_names
from hcmpc.cli.main import main
from hcmpc.config import load_config


def test_defaults_and_keyword_only():
    opts = CertifyOptions()
    assert (opts.mode, opts.method, opts.delta, opts.tolerance) == ("a-priori", "auto", "direct",
                                                                      1e-6)
    with pytest.raises(TypeError):
        CertifyOptions("a-priori")  # type: ignore[misc]


@pytest.mark.parametrize("field, value, match", [
    ("mode", "sometimes", "expected one of"),
    ("method", "sampled", "expected one of"),
    ("sigma", (0.5, 0.5, 0.5), "expected 4 entries"),
    ("sigma", (0.5, 1.0, 0.5, 0.5), r"must lie in \(0, 1\)"),
    ("sigma", "0.5", "expected 4 entries"),
    ("holdability_c", 0.5, ">= 1"),
    ("epsilon", 0.0, "> 0"),
    ("threshold", float("nan"), "nan"),
    ("samples", 0, ">= 1"),
    ("samples", 2.5, "integer"),
    ("confidence", 1.0, r"in \(0.0, 1.0\)"),
    ("tolerance", -1e-6, "> 0"),
    ("time_limit", 0, "> 0"),
    ("steps", True, "integer"),
    ("baseline", "yes", "true or false"),
])
def test_invalid_values_name_the_field(field, value, match):
    with pytest.raises(ConfigError, match=match) as info:
        CertifyOptions(**{field: value})
    assert info.value.field.split("[")[0] == field


def test_replace_rejects_unknown_names():
    with pytest.raises(ConfigError, match="unknown certify option"):
        CertifyOptions().replace(sigmas=(0.5, 0.5, 0.5, 0.5))
    assert CertifyOptions().replace(samples=12).samples == 12


def test_toml_uses_the_same_names(tmp_path):
    src = load_config("scalar")
    assert isinstance(src.certify, CertifyOptions)
    cfg = load_config("scalar", {"certify": {"method": "global", "tolerance": 1e-7,
                                             "sigma": [0.4, 0.9, 0.6, 0.9], "baseline": False}})
    assert cfg.certify.method == "global" and cfg.certify.sigma == (0.4, 0.9, 0.6, 0.9)
    with pytest.raises(ConfigError, match=r"^certify\.confidence:"):
        load_config("scalar", {"certify": {"confidence": 2.0}})
    with pytest.raises(ConfigError, match="certify"):
        load_config("scalar", {"certify": {"n_samples": 3}})


def test_every_option_is_a_cli_flag_or_toml_only_by_design():
    from hcmpc.cli.main import build_parser

    parser = build_parser()
    certify = next(a for a in parser._subparsers._group_actions[0].choices.items()
                   if a[0] == "certify")[1]
    flags = {opt.lstrip("-").replace("-", "_") for a in certify._actions for opt in a.option_strings}
    toml_only = {"seed", "simulate"}
    assert set(field_names()) - toml_only <= flags


def test_cli_reports_the_flag(capsys):
    assert main(["certify", "scalar", "--confidence", "1.5"]) == 2
    assert "--confidence" in capsys.readouterr().err
