"""Every subcommand's flags, walked parser by parser: one meaning per flag name, one metavar per kind of
value, outputs as options and inputs as positionals the same way everywhere."""

from __future__ import annotations

import argparse
from collections import defaultdict
from collections.abc import Iterator

import pytest
from test_cli import command_lines

from services.cli import main

pytestmark = pytest.mark.unit

METAVARS = {
    "FILE", "DIR", "ID", "NAME", "TEXT", "N", "S", "M", "X", "R", "HZ", "DEG", "MB", "ENDPOINT", "HOST",
    "PORT", "EXPR", "TERM", "TOKEN", "KEY:JSON5", "SERVICE=FLAG", "X,Y[,YAW]", "POINTS", "COMMAND",
    "ACTION", "WHAT", "ARGS",
}  # fmt: skip
"""The words that name a value, one per kind: a file, a folder, an id, seconds, metres, a count …"""

POSITIONALS = {"TEXT", "FILE", "COMMAND", "ACTION", "WHAT", "DIR"}
"""What a subcommand takes without a flag: the command's text, or the one file it reads."""

SAME_NAME_TWO_MEANINGS = {
    "--profile": "a deployment's share of hosts (robot|laptop: up, router, deploy) beside a user's "
    "trained grounding profile (NAME): both names are relied on by scripts and the deployment files",
}
"""Flag names allowed to mean two things, each with why (none other may)."""


class _Captured(Exception):
    def __init__(self, parser: argparse.ArgumentParser) -> None:
        self.parser = parser


def _parser_of(line: tuple[str, ...], monkeypatch: pytest.MonkeyPatch) -> argparse.ArgumentParser:
    """The parser that reads ``tbsnav LINE …``'s own flags, as the command builds it."""

    def capture(self: argparse.ArgumentParser, *args: object, **kwargs: object) -> None:
        raise _Captured(self)

    with monkeypatch.context() as patched:
        patched.setattr(argparse.ArgumentParser, "parse_args", capture)
        patched.setattr(argparse.ArgumentParser, "parse_known_args", capture)
        try:
            main(list(line[:1]))
        except _Captured as captured:
            parser = captured.parser
        else:
            raise AssertionError(f"tbsnav {line[0]} parsed no arguments")
    # A subcommand's parser hangs under tbsnav's own; a program (a service, the router) parses on its own.
    for name in line if parser.prog == "tbsnav" else line[1:]:
        parser = _subcommands(parser)[name]
    return parser


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    found: dict[str, argparse.ArgumentParser] = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            found.update(action.choices)
    return found


def _options(parser: argparse.ArgumentParser) -> Iterator[argparse.Action]:
    for action in parser._actions:
        if not isinstance(
            action, argparse._SubParsersAction | argparse._HelpAction | argparse._VersionAction
        ):
            yield action


@pytest.fixture(scope="module")
def parsers() -> dict[str, argparse.ArgumentParser]:
    with pytest.MonkeyPatch.context() as monkeypatch:
        return {" ".join(line): _parser_of(line, monkeypatch) for line in command_lines()}


def _takes_value(action: argparse.Action) -> bool:
    return action.nargs != 0


def test_the_walk_reaches_every_subcommand(parsers):
    assert {"ground", "chat", "up", "recording export", "train relations", "gateway", "router"} <= set(
        parsers
    )
    assert any(a.dest == "scene" for a in _options(parsers["ground"]))
    assert any(a.dest == "deadline" for a in _options(parsers["gateway"]))


def test_each_value_is_named_by_one_word_of_the_vocabulary(parsers):
    wrong = []
    for name, parser in parsers.items():
        for action in _options(parser):
            if not _takes_value(action) or action.choices is not None:
                continue
            if action.metavar not in METAVARS:
                wrong.append(
                    f"tbsnav {name} {'/'.join(action.option_strings) or action.dest}: {action.metavar}"
                )
    assert not wrong, "metavars outside the vocabulary:\n" + "\n".join(wrong)


def test_a_flag_name_means_one_thing_everywhere(parsers):
    kinds: dict[str, set[str]] = defaultdict(set)
    where: dict[str, set[str]] = defaultdict(set)
    for name, parser in parsers.items():
        for action in _options(parser):
            for flag in action.option_strings:
                if not _takes_value(action):
                    kind = "switch"
                elif action.choices is not None:
                    kind = "one of " + ",".join(sorted(map(str, action.choices)))
                else:  # where to read or write is one kind, a file or a folder as the command needs
                    kind = "FILE or DIR" if action.metavar in {"FILE", "DIR"} else str(action.metavar)
                kinds[flag].add(kind)
                where[flag].add(name)
    mixed = {
        flag: sorted(k) for flag, k in kinds.items() if len(k) > 1 and flag not in SAME_NAME_TWO_MEANINGS
    }
    assert not mixed, "\n".join(f"{flag}: {k} in {sorted(where[flag])}" for flag, k in mixed.items())


def test_json_prints_json_and_robot_takes_an_id_everywhere(parsers):
    for name, parser in parsers.items():
        for action in _options(parser):
            if "--json" in action.option_strings:
                assert "print" in (action.help or "") and "JSON" in action.help, f"tbsnav {name} --json"
                assert "standard input" not in action.help, f"tbsnav {name} --json reads its input"
            if "--robot" in action.option_strings:
                assert action.metavar == "ID", f"tbsnav {name} --robot"
            if "-o" in action.option_strings:
                assert action.option_strings == ["-o", "--output"], f"tbsnav {name} -o"
            assert "--out" not in action.option_strings, f"tbsnav {name}: --out is -o/--output"


def test_outputs_are_options_and_positionals_are_the_text_or_the_one_file_read(parsers):
    for name, parser in parsers.items():
        positionals = [a for a in _options(parser) if not a.option_strings]
        names = [str(a.metavar) for a in positionals]
        assert set(names) <= POSITIONALS, f"tbsnav {name}: positionals {names}"
        assert len(positionals) <= 1, f"tbsnav {name} takes {names}: an output is -o FILE"
        for action in _options(parser):
            pictures = {"--png", "--picture"} & set(action.option_strings)
            if pictures:
                assert action.metavar == "FILE", f"tbsnav {name} {pictures}"
