"""The flags every program of the bus takes (Zenoh's own, ``--robot``, a secure system's), and their
defaults: importable without Zenoh, so that a client's ``--help`` and a wrong flag answer at once."""

from __future__ import annotations

import argparse
import os
from typing import Any

from common.keys import DEFAULT_ROBOT
from common.system import deploy_path

__all__ = ["DEFAULT_SEARCH_TIMEOUT_S", "add_zenoh_arguments", "endpoints_of"]

DEFAULT_SEARCH_TIMEOUT_S = 930.0
"""How long a client waits for a search's answer (a little longer than the gateway's search deadline)."""


def add_zenoh_arguments(
    parser: argparse.ArgumentParser,
    *,
    config: str | None = None,
    robot_help: str | None = None,
    user: str | None = None,
    secure: bool = True,
) -> None:
    """Add Zenoh's usual flags (as zenoh's own examples and tools), ``--robot`` and a secure system's.

    ``-c/--config FILE`` (default: ``$ZENOH_CONFIG``, else ``deploy/local.json5``;
    with ``config``, that file of ``deploy/`` instead), ``-m/--mode``,
    ``-e/--connect``, ``-l/--listen``, ``--cfg KEY:JSON5``,
    ``--no-multicast-scouting``, ``--robot ID``, ``--log-level``, and
    ``--secure DIR`` with ``--user NAME`` (default ``user``): log in over TLS
    with NAME's certificate and password from DIR (``deploy/secure/make-certs``).
    With ``robot_help``, ``--robot`` has no default and that help (a tool
    that uses recorded keys unless told otherwise: replay). Without
    ``secure``, no ``--secure``/``--user`` (the router has its own).
    """
    group = parser.add_argument_group("zenoh")
    group.add_argument(
        "-c",
        "--config",
        metavar="FILE",
        default=None if config is None else str(deploy_path(config)),
        help="Zenoh json5 configuration (default: "
        + ("$ZENOH_CONFIG, else deploy/local.json5" if config is None else f"deploy/{config}")
        + ")",
    )
    group.add_argument("-m", "--mode", choices=["peer", "client", "router"], help="Zenoh session mode")
    group.add_argument("-e", "--connect", metavar="ENDPOINT", action="append", help="endpoint to connect to")
    group.add_argument("-l", "--listen", metavar="ENDPOINT", action="append", help="endpoint to listen on")
    group.add_argument(
        "--cfg",
        metavar="KEY:JSON5",
        action="append",
        help="set one configuration value, e.g. --cfg 'scouting/multicast/enabled:false'",
    )
    group.add_argument("--no-multicast-scouting", action="store_true", help="disable multicast scouting")
    group.add_argument(
        "--robot",
        metavar="ID",
        default=None if robot_help else DEFAULT_ROBOT,
        help=robot_help or f"robot id in key expressions (default: {DEFAULT_ROBOT})",
    )
    if secure:
        group.add_argument(
            "--secure",
            metavar="DIR",
            help="log in to a secure system: TLS, with --user's certificate and password from DIR "
            "(made by deploy/secure/make-certs DIR); tcp/ endpoints become tls/",
        )
        group.add_argument(
            "--user",
            default=user,
            metavar="NAME",
            help="who to log in as with --secure" + (f" (default {user})" if user else ""),
        )
    group.add_argument(
        "--log-level",
        default=os.environ.get("TBSNAV_LOG", "info"),
        choices=["debug", "info", "warning", "error"],
        help="log level of tbsnav's own messages (default: $TBSNAV_LOG or info)",
    )


def endpoints_of(value: Any) -> list[str]:
    """The endpoints in a configuration's ``connect/endpoints`` or ``listen/endpoints`` (as JSON): a list,
    or one list per mode (``{"router": [...], "peer": [...]}``)."""
    if isinstance(value, dict):
        value = [item for items in value.values() for item in items]
    return [str(item) for item in value] if isinstance(value, list) else []
