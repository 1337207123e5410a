"""Every option of every ``hcmpc`` command has help text that shows its default (meta-test)."""

from __future__ import annotations

import argparse

import pytest

from hcmpc.cli.main import build_parser, main

#: actions whose default needs no words: flags, help and version
SELF_EXPLAINING = (argparse._HelpAction, argparse._VersionAction, argparse._StoreTrueAction,
                   argparse._StoreFalseAction)


def _commands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {"": parser, **sub.choices}


@pytest.mark.parametrize("name", sorted(_commands()))
def test_every_option_has_help_with_its_default(name: str) -> None:
    parser = _commands()[name]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            continue
        label = "/".join(action.option_strings) or action.dest
        assert action.help and action.help != argparse.SUPPRESS, f"hcmpc {name} {label}: no help"
        if action.option_strings and not action.required \
                and not isinstance(action, SELF_EXPLAINING):
            assert "default" in action.help, f"hcmpc {name} {label}: help shows no default"


@pytest.mark.parametrize("name", sorted(n for n in _commands() if n))
def test_help_prints(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main([name, "--help"])
    assert info.value.code == 0
    assert "usage: hcmpc" in capsys.readouterr().out


@pytest.mark.parametrize("name", sorted(_commands()))
def test_every_help_has_a_description_paragraph_and_examples_that_parse(name: str) -> None:
    from hcmpc.cli._help import examples_of

    parser = _commands()[name]
    assert parser.description and len(parser.description.split()) >= 12, name
    examples = examples_of(parser)
    assert examples, f"hcmpc {name}: no example"
    for example in examples:
        argv = example.split()
        assert argv[0] == "hcmpc" and (not name or argv[1] == name), example
        build_parser().parse_args(argv[1:])  # an example that no longer parses exits here


def test_backend_lists_in_help_come_from_the_declarations() -> None:
    from hcmpc.bench import PEERS
    from hcmpc.solvers import backend_names

    commands = _commands()
    helps = {name: {a.option_strings[0]: a.help for a in p._actions if a.option_strings}
             for name, p in commands.items()}
    for name in backend_names():  # sqp included
        assert name in helps["bench"]["--backends"]
        for command in ("simulate", "certify", "sweep"):
            assert name in helps[command]["--backend"]
    assert all(peer in helps["bench"]["--backends"] for peer in PEERS)
    for command in ("certify", "sweep"):  # the default the controller really uses
        assert "sqp for nonlinear problems" in helps[command]["--aux-backend"]
