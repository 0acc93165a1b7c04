"""`flags.add_options` and `flags.add_command`: the CLIs' arguments from name -> help tables."""

from __future__ import annotations

import argparse
from collections.abc import Callable

import pytest

from forceplan.service import flags
from forceplan.service.cli import build_parser
from forceplan.service.errors import OneLineParser


def _action(parser: argparse.ArgumentParser, dest: str) -> argparse.Action:
    return next(a for a in parser._actions if a.dest == dest)


def test_a_named_value_gets_its_type_and_metavar_a_switch_is_off_unless_given() -> None:
    parser = OneLineParser(prog="t")
    flags.add_options(
        parser,
        {
            "--rate": "loop rate",
            "--fast": flags.switch("hurry"),
            "--seed": flags.option("noise seed", default=1),
            "--name": "any text",
        },
    )
    rate = _action(parser, "rate")
    assert (rate.type, rate.metavar, rate.help) == (flags.outer_rate, "HZ", "loop rate")
    assert parser.parse_args([]) == argparse.Namespace(rate=None, fast=False, seed=1, name=None)
    args = parser.parse_args(["--rate", "50", "--fast", "--seed", "7", "--name", "x"])
    assert (args.rate, args.fast, args.seed, args.name) == (50.0, True, 7, "x")
    with pytest.raises(SystemExit):
        parser.parse_args(["--rate", "7"])  # 7 Hz does not divide 250 Hz


def test_a_setting_given_twice_is_refused() -> None:
    with pytest.raises(TypeError):
        flags.add_options(OneLineParser(prog="t"), {"--out": flags.option("x", metavar="D")})


def test_a_subcommand_is_described_by_its_handlers_docstring() -> None:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    listed = {a.dest: a.help for a in sub._choices_actions}
    assert listed["run"] == "run the controller daemon (the EGM sensor side) for an experiment file"
    run = sub.choices["run"]
    assert run.description == (
        "Run the controller daemon: it waits for the robot, runs the file's task and records "
        "every robot cycle into OUT/run.mcap."
    )
    assert run.get_default("handler").__name__ == "_run"


@pytest.mark.parametrize(
    ("parse", "text", "message"),
    [
        (flags.positive_int, "x", "expected a whole number, got 'x'"),
        (flags.positive_int, "0", "must be >= 1, got 0"),
        (flags.seed, "-1", "must be >= 0, got -1"),
        (flags.udp_port, "p", "expected a port number, got 'p'"),
        (flags.udp_port, "70000", "a port is 1..65535, got 70000"),
        (flags.host_port, "nohost", "expected HOST:PORT, got 'nohost'"),
    ],
)
def test_bad_numbers_name_the_problem(
    parse: Callable[[str], object], text: str, message: str
) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match=message):
        parse(text)
