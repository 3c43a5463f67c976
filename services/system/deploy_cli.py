"""``tbsnav deploy``: what a two-host or secure deployment is made of, printed from deploy/system.toml."""

from __future__ import annotations

import argparse
import json
import os
import shutil
from pathlib import Path
from typing import TYPE_CHECKING

from common.access import access_control, host_share, identities, logins
from common.errors import UserError
from common.secure import CA_FILE, CREDENTIALS_FILE, SecureFiles
from common.system import HOSTS, load_system

if TYPE_CHECKING:
    from common.commands import Commands

__all__ = ["register"]


def _identities(args: argparse.Namespace) -> int:
    system = load_system()
    for name in logins(system) if args.logins else identities(system):
        print(name)
    return 0


def _acl(args: argparse.Namespace) -> int:
    print(json.dumps({"access_control": access_control(load_system(), args.profile)}, indent=2))
    return 0


def _share(args: argparse.Namespace) -> int:
    source = SecureFiles.at(args.source)
    share = host_share(load_system(), args.profile)
    target = Path(args.target).expanduser()
    if target.exists() and any(target.iterdir()):
        raise UserError(f"{target}: not empty; a share goes into a new folder")
    target.mkdir(mode=0o700, parents=True, exist_ok=True)
    shutil.copyfile(source.ca, target / CA_FILE)
    for name in share.certificates:
        shutil.copyfile(source.certificate(name), target / f"{name}.pem")
        _write_secret(target / f"{name}.key", source.key(name).read_bytes())
    lines = "".join(f"{name}:{source.password(name)}\n" for name in share.passwords)
    _write_secret(target / CREDENTIALS_FILE, lines.encode())
    print(
        f"tbsnav deploy share: wrote {target} for the {args.profile}: certificates of "
        f"{', '.join(share.certificates)}; passwords of {', '.join(share.passwords)}"
    )
    return 0


def _write_secret(path: Path, data: bytes) -> None:
    descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(descriptor, "wb") as file:
        file.write(data)


def _hosts(args: argparse.Namespace) -> int:
    system = load_system()
    for host in HOSTS:
        names = [s.name + (" (optional)" if s.optional else "") for s in system.on_host(host)]
        print(f"{host:<7} router and {', '.join(names)}")
    return 0


def register(commands: Commands) -> None:
    """Add ``tbsnav deploy``."""
    parser = commands.add(
        "deploy",
        description="Print what a deployment is made of, from deploy/system.toml: which services run on "
        "which host, the names that need a certificate (and a password), and a router's access control.",
    )
    what = parser.add_subparsers(dest="what", metavar="WHAT", required=True)
    hosts = what.add_parser("hosts", help="which services run on the robot and which on a laptop")
    hosts.set_defaults(run=_hosts)
    names = what.add_parser(
        "identities",
        help="every name that needs a certificate on a secure system, one per line: the routers, the "
        "services, the roles (deploy/secure/make-certs reads them)",
    )
    names.add_argument("--logins", action="store_true", help="only those that log in with a password")
    names.set_defaults(run=_identities)
    acl = what.add_parser(
        "acl",
        help="the access control of a router on a secure system, as JSON for its Zenoh configuration "
        "(tbsnav router --secure generates the same)",
    )
    acl.add_argument(
        "--profile",
        choices=HOSTS,
        help="the robot's router or a laptop's (default: the one router of a one-machine system)",
    )
    acl.set_defaults(run=_acl)
    share = what.add_parser(
        "share",
        help="copy from a folder of deploy/secure/make-certs what one host needs, and nothing of the other "
        "host's services: the CA certificate, its identities' certificates and keys, the passwords it uses",
    )
    share.add_argument("--profile", choices=HOSTS, required=True, help="the host the share is for")
    share.add_argument("source", metavar="DIR", help="the folder make-certs wrote")
    share.add_argument(
        "-o",
        "--output",
        dest="target",
        metavar="DIR",
        required=True,
        help="a new folder: give it to that host's --secure",
    )
    share.set_defaults(run=_share)
