"""Zenoh sessions from the usual flags and configuration files, and tbsnav's bounded log lines."""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import zenoh

from common.secure import SecureFiles, client_settings, secure_endpoint
from common.system import deploy_path
from common.zenoh_flags import add_zenoh_arguments, endpoints_of

__all__ = [
    "MAX_LOG_LINE_CHARS",
    "BoundedFormatter",
    "add_zenoh_arguments",
    "apply_secure",
    "bound_line",
    "configure_logging",
    "configured_endpoints",
    "connect_description",
    "open_session",
    "zenoh_config",
    "zenoh_error_text",
]

MAX_LOG_LINE_CHARS = 2000
"""Longest line tbsnav logs; longer ones are cut, saying how much (a whole world in one line helps nobody)."""

_RUST_LOCATION = re.compile(r"\s*\bat /\S+?\.rs:\d+\.?")


def _config_file(args: argparse.Namespace) -> Path | None:
    if getattr(args, "config", None):
        return Path(args.config)
    if os.environ.get("ZENOH_CONFIG"):
        return Path(os.environ["ZENOH_CONFIG"])
    local = deploy_path("local.json5")
    return local if local.is_file() else None


def zenoh_config(
    args: argparse.Namespace, secure: Callable[[SecureFiles], dict[str, Any]] | None = None
) -> zenoh.Config:
    """Build the session configuration from the flags of :func:`add_zenoh_arguments`.

    The file comes first (``-c``, else ``ZENOH_CONFIG``, else ``deploy/local.json5``),
    then ``-m``, ``-e``, ``-l``, ``--no-multicast-scouting``, ``--secure`` (as ``--user``) and each
    ``--cfg`` in order. ``secure`` makes the settings of ``--secure DIR`` from its files (default:
    :func:`~common.secure.client_settings` for ``--user``; the router's are its own). Raises
    ``ValueError`` with the offending flag for a bad value (a missing or unprotected file of the
    secure folder too).
    """
    path = _config_file(args)
    try:
        conf = zenoh.Config.from_file(str(path)) if path else zenoh.Config()
    except zenoh.ZError as error:
        raise ValueError(f"cannot read Zenoh configuration {path}: {error}") from None
    settings: list[tuple[str, str, str]] = []
    if getattr(args, "mode", None):
        settings.append(("-m", "mode", json.dumps(args.mode)))
    if getattr(args, "connect", None):
        settings.append(("-e", "connect/endpoints", json.dumps(args.connect)))
    if getattr(args, "listen", None):
        settings.append(("-l", "listen/endpoints", json.dumps(args.listen)))
    if getattr(args, "no_multicast_scouting", False):
        settings.append(("--no-multicast-scouting", "scouting/multicast/enabled", "false"))
    for flag, key, value in settings:
        _insert(conf, flag, key, value)
    if getattr(args, "secure", None):
        files = SecureFiles.at(args.secure)
        if secure is None:
            if not getattr(args, "user", None):
                raise ValueError("--secure needs --user NAME: who to log in as")
            apply_secure(conf, client_settings(files, args.user))
        else:
            apply_secure(conf, secure(files))
    for item in getattr(args, "cfg", None) or []:
        key, sep, value = item.partition(":")
        if not sep or not key:
            raise ValueError(f"--cfg {item!r}: expected KEY:JSON5, e.g. 'mode:\"client\"'")
        _insert(conf, "--cfg", key, value)
    return conf


def _insert(conf: zenoh.Config, flag: str, key: str, value: str) -> None:
    try:
        conf.insert_json5(key, value)
    except zenoh.ZError as error:
        raise ValueError(f"{flag}: cannot set {key} to {value}: {error}") from None


def apply_secure(conf: zenoh.Config, settings: dict[str, object]) -> None:
    """Make ``conf`` secure: its ``tcp/`` endpoints become ``tls/``, then each setting of
    :mod:`common.secure` (a Zenoh configuration path and its JSON value) is set."""
    for key in ("connect/endpoints", "listen/endpoints"):
        endpoints = json.loads(conf.get_json(key))
        if isinstance(endpoints, dict):  # per mode, {"router": [...], "peer": [...], "client": [...]}
            endpoints = {mode: [secure_endpoint(e) for e in items] for mode, items in endpoints.items()}
        elif isinstance(endpoints, list):
            endpoints = [secure_endpoint(e) for e in endpoints]
        _insert(conf, "--secure", key, json.dumps(endpoints))
    for key, value in settings.items():
        _insert(conf, "--secure", key, json.dumps(value))


def open_session(conf: zenoh.Config) -> zenoh.Session:
    """Open a Zenoh session; raises ``ConnectionError`` with one plain line when it cannot.

    A client that finds no router is told where it looked and how to start
    the system; a router whose port is taken is told so.
    """
    try:
        return zenoh.open(conf)
    except zenoh.ZError as error:
        raise ConnectionError(_session_failure(conf, zenoh_error_text(error))) from None


def zenoh_error_text(error: BaseException) -> str:
    """A Zenoh error's message without the Rust source locations it carries."""
    return _RUST_LOCATION.sub("", str(error)).strip()


def connect_description(conf: zenoh.Config) -> str | None:
    """The endpoints ``conf`` connects to, comma-separated, for messages; ``None`` when it names none."""
    return ", ".join(configured_endpoints(conf, "connect/endpoints")) or None


def _session_failure(conf: zenoh.Config, text: str) -> str:
    if "Unable to connect to any of" in text:
        where = ", ".join(configured_endpoints(conf, "connect/endpoints")) or "the configured endpoints"
        try:
            user = json.loads(conf.get_json("transport/auth/usrpwd/user"))
        except (zenoh.ZError, ValueError):
            user = None
        if user:
            return (
                f"no router at {where} let {user} in: none listens there, or it refused this certificate "
                "or password (RUST_LOG=warn shows which)"
            )
        return f"no router at {where}: start the system with `tbsnav up`"
    if "Address already in use" in text:
        where = ", ".join(configured_endpoints(conf, "listen/endpoints")) or "the listen endpoint"
        return (
            f"cannot open a Zenoh session: {where} is already in use "
            "(is a router, or `tbsnav up`, already running there?)"
        )
    return f"cannot open a Zenoh session: {text}"


def bound_line(line: str, limit: int = MAX_LOG_LINE_CHARS) -> str:
    """``line`` itself when it has at most ``limit`` characters, else cut to ``limit`` saying how much went.

    The result never exceeds ``limit`` characters; its end reads
    ``… [67,024 of 69,024 characters cut]``.
    """
    if len(line) <= limit:
        return line

    def note(cut: int) -> str:
        return f" … [{cut:,} of {len(line):,} characters cut]"

    keep = max(0, limit - len(note(len(line))))
    return line[:keep] + note(len(line) - keep)


class BoundedFormatter(logging.Formatter):
    """A log formatter that cuts every line of a record (message and traceback) to ``limit`` characters."""

    def __init__(self, fmt: str | None = None, limit: int = MAX_LOG_LINE_CHARS) -> None:
        super().__init__(fmt)
        self.limit = limit

    def format(self, record: logging.LogRecord) -> str:
        """The record as the base formatter writes it, each line bounded."""
        return "\n".join(bound_line(line, self.limit) for line in super().format(record).split("\n"))


def configure_logging(level: str = "info") -> None:
    """Log tbsnav's messages to stderr at ``level``, each line at most :data:`MAX_LOG_LINE_CHARS`.

    Zenoh's own log follows ``RUST_LOG`` (default: error).
    """
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(BoundedFormatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
    logging.basicConfig(level=getattr(logging, level.upper()), handlers=[handler])
    zenoh.init_log_from_env_or("error")


def configured_endpoints(conf: zenoh.Config, key: str) -> list[str]:
    """The endpoints of ``key`` (``connect/endpoints`` or ``listen/endpoints``), of every mode."""
    try:
        return endpoints_of(json.loads(conf.get_json(key)))
    except (zenoh.ZError, ValueError):
        return []
