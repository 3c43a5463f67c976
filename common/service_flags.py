"""A service's command line, built without the service: Zenoh's flags, ``--start-timeout`` and the
service's own (from its light ``flags`` module), so that help and a wrong flag answer at once."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass

from common.system import DeclarationError, load_system
from common.zenoh_flags import add_zenoh_arguments

__all__ = ["DEFAULT_START_TIMEOUT_S", "ServiceFlags", "service_parser"]

DEFAULT_START_TIMEOUT_S = 30.0
"""How long a service process waits at start for the latest value of each key it follows."""


def _none(parser: argparse.ArgumentParser) -> None:
    """No flags of the service's own."""


@dataclass(frozen=True)
class ServiceFlags:
    """What a service's parser needs of it: its name in deploy/system.toml, its description (the first
    line of its help) and what adds its own flags. Each service's ``flags`` module holds one, importing
    nothing heavy; the service class (services/NAME/service.py) takes its flags from it."""

    name: str
    description: str
    add_arguments: Callable[[argparse.ArgumentParser], None] = _none


def _declared(name: str) -> tuple[str, bool]:
    """The service's subcommand, and whether it asks for anything (so may wait at start for it)."""
    try:
        service = load_system().service(name)
    except DeclarationError:  # a service of a test or benchmark, not in deploy/system.toml
        return name, True
    return service.subcommand, bool(service.asks)


def service_parser(flags: ServiceFlags) -> argparse.ArgumentParser:
    """The parser of ``tbsnav SUBCOMMAND`` for the service ``flags`` describes (its prog that command)."""
    subcommand, asks = _declared(flags.name)
    parser = argparse.ArgumentParser(prog=f"tbsnav {subcommand}", description=flags.description)
    add_zenoh_arguments(parser, user=flags.name)
    # A service that asks nothing (the recorder, perception) never waits at start: no flag to mislead.
    parser.set_defaults(start_timeout=DEFAULT_START_TIMEOUT_S)
    if asks:
        parser.add_argument(
            "--start-timeout",
            type=float,
            default=DEFAULT_START_TIMEOUT_S,
            metavar="S",
            help="seconds to wait at start for the latest value of each key the service follows (the "
            f"world, the pose) before giving up (default {DEFAULT_START_TIMEOUT_S:g})",
        )
    flags.add_arguments(parser)
    return parser
