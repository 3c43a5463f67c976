"""``tbsnav router``: a Zenoh router run by eclipse-zenoh in router mode (no separate binary)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from common import stopping
from common.system import HOSTS, deploy_path, load_system
from common.zenoh_flags import add_zenoh_arguments

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Run a router until SIGINT, SIGTERM or SIGHUP; exits 0 then, 2 for a bad flag, 1 if it cannot start."""
    return stopping.run_until_signal(_run, argv)


def _run(argv: Sequence[str] | None) -> int:
    parser = argparse.ArgumentParser(
        prog="tbsnav router",
        description="Run the Zenoh router every local service and client connects to.",
    )
    add_zenoh_arguments(parser, config="router.json5", secure=False)
    parser.add_argument(
        "--profile",
        choices=HOSTS,
        help="the router of a robot (deploy/robot.json5: listens on every interface for laptops) or of an "
        "operator's laptop (deploy/laptop.json5: joins a robot's router); default: the one router of "
        "a one-machine system (deploy/router.json5). -c still overrides the file",
    )
    parser.add_argument(
        "--secure",
        metavar="DIR",
        help="TLS only, every session with a certificate of DIR's CA and a password of DIR/credentials "
        "(deploy/secure/make-certs DIR), and access control generated from deploy/system.toml for this "
        "router: each service and role may do what it declares there, nothing else",
    )
    args = parser.parse_args(argv)
    # Zenoh is loaded once the flags are read: help and a wrong flag answer at once.
    from common.bus import configure_logging, open_session, zenoh_config
    from common.secure import router_settings

    args.mode = "router"
    if args.profile is not None and args.config == str(deploy_path("router.json5")):
        args.config = str(deploy_path(f"{args.profile}.json5"))
    configure_logging(args.log_level)
    try:
        conf = zenoh_config(args, secure=lambda files: router_settings(files, load_system(), args.profile))
    except ValueError as error:
        print(f"tbsnav router: {error}", file=sys.stderr)
        return 2
    listening = conf.get_json("listen/endpoints")
    try:
        session = open_session(conf)
    except ConnectionError as error:
        print(f"tbsnav router: {error}", file=sys.stderr)
        return 1
    stop = stopping.flag_on_signal()
    with session:
        print(f"tbsnav router: up, zid {session.zid()}, listening on {listening}", flush=True)
        stop.wait()
    return 0
