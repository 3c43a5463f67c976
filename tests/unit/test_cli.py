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


HEAVY = ("numpy", "numba", "shapely", "zenoh", "scipy")
"""What a parser must not load: help and a wrong flag answer at once (the speed is measured in bench/)."""

LIGHT_PARSERS = [
    ("parse",),
    ("ground",),
    ("plan",),
    ("search",),
    ("chat",),
    ("console",),
    ("foxglove",),
    ("replay",),
    ("deploy",),
    ("deploy", "share"),
    ("recording", "info"),
]
"""The subcommands whose parsers load none of :data:`HEAVY` (the others still do; see docs/testing.md)."""

_LOADED = """
import sys
from services.cli import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
print(" ".join(name for name in {heavy!r} if name in sys.modules))
"""


@pytest.mark.parametrize("line", LIGHT_PARSERS, ids=" ".join)
@pytest.mark.parametrize("ending", [["--help"], ["--no-such-flag"]], ids=["help", "bad flag"])
def test_help_and_a_wrong_flag_load_nothing_heavy(line, ending):
    import subprocess
    import sys

    from support import REPO

    code = _LOADED.format(heavy=HEAVY)
    result = subprocess.run(
        [sys.executable, "-c", code, *line, *ending], cwd=REPO, capture_output=True, text=True, check=False
    )
    loaded = result.stdout.strip().splitlines()[-1] if result.stdout.strip() else ""
    assert not set(loaded.split()) & set(HEAVY), f"tbsnav {' '.join(line)} {ending[0]} loads {loaded}"
    assert ending == ["--help"] or "error:" in result.stderr.splitlines()[-1]
