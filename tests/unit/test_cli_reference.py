"""The README's command reference and the parser agree, option for option.

The reference is the first indented block of the README's "Command line" section: one
`forceplan COMMAND ...` line per command, continued on more-indented lines.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from forceplan import __version__
from forceplan.service.cli import build_parser, main

README = Path(__file__).resolve().parents[2] / "README.md"
OPTION = re.compile(r"(?<![\w-])(--[a-z][a-z-]*|-[a-z])\b")
COMMON = {"-v", "--verbose", "--debug"}  # accepted after every command, listed once on top


def _reference() -> dict[str, str]:
    """README synopsis text per command ('' for the top-level line)."""
    section = README.read_text().split("## Command line", 1)[1]
    block: list[str] = []
    for line in section.splitlines()[1:]:
        if line.startswith("    "):
            block.append(line)
        elif block:
            break
    commands: dict[str, str] = {}
    current = ""
    for line in block:
        words = line.split()
        if words[0] == "forceplan":
            current = "" if words[1].startswith("[") else words[1]
            commands[current] = line
        else:
            commands[current] += " " + line
    return commands


def _options(parser: argparse.ArgumentParser) -> tuple[set[str], set[str]]:
    """Long and short option strings of a parser and of its nested sub-commands; sub-command
    names."""
    options: set[str] = set()
    names: set[str] = set()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                names.add(name)
                more, deeper = _options(sub)
                options |= more
                names |= deeper
        else:
            options.update(action.option_strings)
    return options - {"-h", "--help"}, names


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def test_every_option_of_the_parser_is_in_the_readme_and_back() -> None:
    reference = _reference()
    parser = build_parser()
    commands = _subparsers(parser)
    assert set(reference) == {"", *commands}
    top = {
        option
        for action in parser._actions
        if not isinstance(action, argparse._SubParsersAction)
        for option in action.option_strings
    }
    assert set(OPTION.findall(reference[""])) == top - {"-h", "--help"}, reference[""]
    for name, sub in commands.items():
        options, actions = _options(sub)
        options -= COMMON
        documented = set(OPTION.findall(reference[name]))
        assert documented == options, f"forceplan {name}: README {documented} vs parser {options}"
        for action in actions:
            assert re.search(rf"\b{action}\b", reference[name]), f"{name} {action} not in README"


def test_closed_choices_are_listed_as_in_the_parser() -> None:
    reference = _reference()
    for name, sub in _subparsers(build_parser()).items():
        for action in sub._actions:
            if action.choices and action.option_strings:
                listed = "|".join(str(c) for c in action.choices)
                assert listed in reference[name], f"{name} {action.option_strings[0]} {listed}"


def test_every_option_and_command_has_a_description() -> None:
    def walk(parser: argparse.ArgumentParser, where: str) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for choice in action._choices_actions:
                    assert choice.help, f"{where} {choice.dest} has no help"
                for name, sub in action.choices.items():
                    walk(sub, f"{where} {name}")
            elif action.dest != "help":
                assert action.help, f"{where} {action.option_strings or action.dest} has no help"

    walk(build_parser(), "forceplan")


def test_version_and_the_sims_own_name(capsys: object) -> None:
    import pytest

    assert isinstance(capsys, pytest.CaptureFixture)
    with pytest.raises(SystemExit) as version:
        main(["--version"])
    assert version.value.code == 0
    assert capsys.readouterr().out.strip() == f"forceplan {__version__}"
    with pytest.raises(SystemExit):
        main(["sim", "--help"])
    assert capsys.readouterr().out.startswith("usage: forceplan sim ")
