"""The ``tbsnav`` command as a person meets it: the list, each --help in plain words, version, exit codes."""

from __future__ import annotations

import argparse
import re
from collections.abc import Iterator

import pytest
from support import CONTRACT_WORDS

from services.cli import build, entries, main, version

pytestmark = pytest.mark.unit


def help_text(capsys, *argv: str) -> str:
    with pytest.raises(SystemExit) as stopped:
        main([*argv, "--help"])
    assert stopped.value.code == 0
    return capsys.readouterr().out


def test_version(capsys):
    with pytest.raises(SystemExit) as stopped:
        main(["--version"])
    assert stopped.value.code == 0
    assert capsys.readouterr().out == f"tbsnav {version()}\n" and version()[0].isdigit()


def test_the_list_names_every_subcommand_and_the_services_of_the_declaration(capsys):
    listing = help_text(capsys)
    for name in entries():
        assert re.search(rf"^\s+{re.escape(name)}\b", listing, re.M), name
    for service in ("perception", "planning", "grounding", "gateway"):
        assert entries()[service].modules == (f"services.{service}.service",)
    # The recorder service runs as `tbsnav record`, its subcommand in deploy/system.toml.
    assert entries()["record"].modules == ("services.recorder.service",) and "recorder" not in entries()


def _nested(parser: argparse.ArgumentParser, path: tuple[str, ...]) -> Iterator[tuple[str, ...]]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield (*path, name)
                yield from _nested(sub, (*path, name))


def command_lines() -> list[tuple[str, ...]]:
    """Every subcommand of ``tbsnav``, nested ones too (``train relations``), as argv prefixes."""
    lines: list[tuple[str, ...]] = []
    for name, entry in entries().items():
        lines.append((name,))
        if not entry.program:  # a program (a service, the router) parses its own flags, no subcommands
            (subcommands,) = [a for a in build(name)._actions if isinstance(a, argparse._SubParsersAction)]
            lines += list(_nested(subcommands.choices[name], (name,)))
    return lines


def test_no_help_cites_the_design_page_or_a_contract_number(capsys):
    lines = command_lines()
    assert ("train", "relations") in lines and ("train", "modes") in lines and ("gateway",) in lines
    assert {("record",), ("replay",), ("recording", "info"), ("recording", "export")} <= set(lines)
    pages = {" ".join(line): help_text(capsys, *line) for line in lines}
    pages["tbsnav"] = help_text(capsys)
    for name, page in pages.items():
        assert page.startswith("usage: tbsnav"), name
        assert not CONTRACT_WORDS.search(page), f"tbsnav {name} --help cites {CONTRACT_WORDS.search(page)[0]}"


PAPER_WORDS = re.compile(
    r"Algorithms? \d|\bAlg\.|\bSec\. [IVX]|\bEq\. \d|\bIOC\b|\boracle\b|usual flags|out of the joint"
    r"|Fig\. \d",
    re.I,
)
"""The paper's terms and numbers, which help leaves to the docs: help says what a flag does for the user."""


def test_no_help_speaks_the_papers_terms(capsys):
    pages = {" ".join(line): help_text(capsys, *line) for line in command_lines()}
    pages["tbsnav"] = help_text(capsys)
    found = {name: PAPER_WORDS.findall(page) for name, page in pages.items()}
    assert not {name: words for name, words in found.items() if words}


def test_the_list_says_truthfully_what_up_starts(capsys):
    from common.system import load_system

    line = " ".join(help_text(capsys).split())
    (up,) = re.findall(r" up (start .*?) Ctrl-C stops them", line)
    for service in load_system().services:
        assert service.name in up, f"tbsnav --help: up does not say it starts {service.name}"
    assert "executive" in up and "recorder" in up.partition("when asked")[2]


def test_defaults_in_help_are_the_real_ones(capsys):
    def words(*argv: str) -> str:
        return " ".join(help_text(capsys, *argv).split())

    assert "configuration (default: deploy/router.json5)" in words("router")
    assert "configuration (default: $ZENOH_CONFIG, else deploy/local.json5)" in words("grounding")
    assert "default a free port of 127.0.0.1" in words("demo") and "7447" not in words("demo")
    assert "default tcp/127.0.0.1:7447" in words("up")


@pytest.mark.parametrize("program", ["grounding", "router", "chat"])
def test_a_bad_zenoh_flag_is_a_usage_error(capsys, program):
    assert main([program, "--cfg", "no-colon"]) == 2
    assert "--cfg 'no-colon': expected KEY:JSON5" in capsys.readouterr().err


def test_a_user_error_names_the_subcommand_even_when_it_has_a_command_flag(capsys):
    assert main(["teach", "--command", "navigate to the car", "--list"]) == 2
    assert capsys.readouterr().err.startswith("tbsnav teach: ")


def test_only_a_service_that_asks_at_start_has_a_start_timeout(capsys):
    # Grounding waits for the world and the pose; the recorder and perception ask for nothing.
    assert "--start-timeout S" in help_text(capsys, "grounding")
    for silent in ("record", "perception"):
        assert "--start-timeout" not in help_text(capsys, silent), silent
    with pytest.raises(SystemExit) as refused:
        main(["record", "--start-timeout", "5"])
    assert refused.value.code == 2
    assert "unrecognized arguments: --start-timeout 5" in capsys.readouterr().err


HEAVY = ("numpy", "numba", "scipy", "shapely", "zenoh", "matplotlib", "rclpy", "msgspec", "lark")
"""What a parser must not load: help and a wrong flag answer at once (the speed is measured in bench/)."""

LOADS_FOR_HELP = {("up",): {"zenoh"}}
"""What a ``--help`` may load all the same, and why: ``up --help`` names the robot routers that
deploy/laptop.json5 lists, which Zenoh reads (JSON5); its wrong flag loads nothing."""

_LOADED = """
import json
import os
import sys

from services.cli import main

heavy, lines = json.loads(sys.argv[1])
for line in lines:
    for ending in ("--help", "--no-such-flag"):
        read, write = os.pipe()
        if os.fork() == 0:  # a process of its own, loaded with what the parent loaded: services.cli only
            quiet = os.open(os.devnull, os.O_WRONLY)
            os.dup2(quiet, 1)
            os.dup2(quiet, 2)
            try:
                code = main([*line, ending])
            except SystemExit as exit:
                code = exit.code
            loaded = sorted(name for name in heavy if name in sys.modules)
            os.write(write, json.dumps([line, ending, code, loaded]).encode())
            os._exit(0)
        os.close(write)
        with os.fdopen(read) as answer:
            print(answer.read(), flush=True)
        os.wait()
"""


def test_help_and_a_wrong_flag_of_every_subcommand_load_nothing_heavy():
    """Each ``tbsnav LINE --help`` and ``tbsnav LINE --no-such-flag``, in a process of its own forked from
    one that loaded only the table of subcommands: it exits 0 (help) or 2 (a usage error) and none of
    :data:`HEAVY` was imported."""
    import json
    import subprocess
    import sys

    from support import REPO

    lines = command_lines()
    result = subprocess.run(
        [sys.executable, "-c", _LOADED, json.dumps([HEAVY, lines])],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=False,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    answers = [json.loads(text) for text in result.stdout.splitlines()]
    assert len(answers) == 2 * len(lines) and len(lines) > 35
    wrong = []
    for line, ending, code, loaded in answers:
        allowed = LOADS_FOR_HELP.get(tuple(line), set()) if ending == "--help" else set()
        if code != (0 if ending == "--help" else 2) or set(loaded) - allowed:
            wrong.append(f"tbsnav {' '.join(line)} {ending}: exit {code}, loads {', '.join(loaded)}")
    assert wrong == [], "\n".join(wrong)
