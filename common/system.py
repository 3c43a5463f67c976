"""The system declaration of ``deploy/system.toml``: who publishes, subscribes, answers and asks what."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

from common.keys import Keys, key_matches

__all__ = [
    "DEPLOY_DIR",
    "HOSTS",
    "DeclarationError",
    "Endpoint",
    "Participant",
    "System",
    "deploy_path",
    "load_system",
]

DEPLOY_DIR = Path(__file__).resolve().parents[1] / "deploy"
"""The ``deploy/`` folder of this checkout: Zenoh configurations and the system declaration."""


HOSTS = ("robot", "laptop")
"""The machines of a two-host deployment: the robot, and an operator's laptop that joins its router."""


class DeclarationError(ValueError):
    """A system declaration that is inconsistent or refers to something unknown."""


def deploy_path(name: str) -> Path:
    """The path of a file in ``deploy/`` (e.g. ``"local.json5"``)."""
    return DEPLOY_DIR / name


@dataclass(frozen=True)
class Endpoint:
    """One line of a declaration: a key name (a ``Keys`` member) and the schemas that travel on it.

    For ``publishes`` and ``subscribes`` only ``schema`` is set; for ``answers``
    and ``asks``, ``request`` (``None`` for a bare query) and ``reply``. A
    publication or subscription without a schema is *raw*: payloads of any
    type, as bytes, on every key its key expression matches (the recorder, replay).
    """

    key: str
    schema: str | None = None
    request: str | None = None
    reply: str | None = None

    @property
    def raw(self) -> bool:
        """Whether this publication or subscription carries payloads of any type, unchecked."""
        return self.schema is None and self.reply is None


@dataclass(frozen=True)
class Participant:
    """A service or client of the system and its declared endpoints.

    ``module`` is the service's module, whose ``main(argv)`` runs it as
    ``tbsnav COMMAND`` (``command``, by default the name); ``help`` is that
    subcommand's one line in ``tbsnav --help``; ``flags`` the light module whose ``FLAGS``
    (:class:`common.service_flags.ServiceFlags`) is its command line, read before ``module`` is
    loaded. An ``optional`` service is started by ``tbsnav up`` only when asked for, and no other
    service waits for it.
    ``watches`` are the liveliness tokens it follows (key names). ``host`` is
    the machine of :data:`HOSTS` it runs on in a two-host deployment (a
    client without one runs on either). ``user`` is the name it logs in with on a secure system: a
    service's own name; a client's ``user``, when it has one, makes it a role
    (``operator``); a client without one has no rights there. ``niceness`` (0–19) is
    added to the scheduling niceness of the process ``tbsnav up`` starts for a service, so that
    long background work yields the CPU to the services that answer commands.
    """

    name: str
    module: str | None
    help: str | None = None
    flags: str | None = None
    publishes: tuple[Endpoint, ...] = ()
    subscribes: tuple[Endpoint, ...] = ()
    answers: tuple[Endpoint, ...] = ()
    asks: tuple[Endpoint, ...] = ()
    watches: tuple[Endpoint, ...] = ()
    is_service: bool = True
    command: str | None = None
    optional: bool = False
    host: str | None = None
    user: str | None = None
    niceness: int = 0

    @property
    def subcommand(self) -> str:
        """The ``tbsnav`` subcommand that runs this service."""
        return self.command or self.name

    def find(self, kind: str, key: str) -> Endpoint:
        """The declared endpoint of ``kind`` (publishes, subscribes, answers, asks, watches) on ``key``.

        Raises :class:`DeclarationError` naming the participant when it is not declared.
        """
        for endpoint in getattr(self, kind):
            if endpoint.key == key:
                return endpoint
        raise DeclarationError(
            f"{self.name} does not declare {kind} {key!r} in deploy/system.toml; declare it there first"
        )


@dataclass(frozen=True)
class System:
    """The whole declaration: services in start order, then clients."""

    start_order: tuple[str, ...]
    participants: dict[str, Participant] = field(default_factory=dict)

    @property
    def services(self) -> list[Participant]:
        """The services, in start order."""
        return [self.participants[name] for name in self.start_order]

    def on_host(self, host: str) -> list[Participant]:
        """The services that run on ``host`` (one of :data:`HOSTS`), in start order."""
        return [s for s in self.services if s.host == host]

    @property
    def users(self) -> list[Participant]:
        """Who logs in on a secure system: the services, then the roles (clients with a user)."""
        return [p for p in self.participants.values() if p.user is not None]

    @property
    def required(self) -> list[Participant]:
        """The services the system needs to answer commands (all but the optional ones), in start order."""
        return [s for s in self.services if not s.optional]

    def service(self, name: str) -> Participant:
        """A participant by name; raises :class:`DeclarationError` if it is not declared."""
        try:
            return self.participants[name]
        except KeyError:
            raise DeclarationError(f"no service or client {name!r} in deploy/system.toml") from None

    def dangling(self) -> list[str]:
        """Every subscription without a publisher and every query without an answerer, in words.

        A typed subscription needs a publisher of its key and schema (a raw
        publisher, which replays anything, does not count); a raw one needs
        a typed publisher on some key its key expression matches.
        """
        published = {(e.key, e.schema) for p in self.participants.values() for e in p.publishes if not e.raw}
        answered = {(e.key, e.request, e.reply) for p in self.participants.values() for e in p.answers}
        keys = Keys()
        published_keys = [keys.by_name(key) for key, _ in published]
        problems = []
        for participant in self.participants.values():
            for e in participant.subscribes:
                # "error_all" gathers every service's error key, which the Service base publishes.
                if e.key == "error_all":
                    continue
                if e.raw:
                    expression = keys.by_name(e.key)
                    if not any(key_matches(expression, key) for key in published_keys):
                        problems.append(f"{participant.name} subscribes {e.key} raw; nobody publishes there")
                elif (e.key, e.schema) not in published:
                    problems.append(
                        f"{participant.name} subscribes {e.key} ({e.schema}) but nobody publishes it"
                    )
            for e in participant.asks:
                if (e.key, e.request, e.reply) not in answered:
                    problems.append(
                        f"{participant.name} asks {e.key} ({e.request} -> {e.reply}) but nobody answers it"
                    )
        return problems


def _endpoints(raw: Any, where: str) -> tuple[Endpoint, ...]:
    if not isinstance(raw, list):
        raise DeclarationError(f"{where}: expected a list of tables")
    out = []
    for i, item in enumerate(raw):
        if not isinstance(item, dict) or "key" not in item:
            raise DeclarationError(f"{where}[{i}]: expected a table with a key")
        unknown = set(item) - {"key", "schema", "request", "reply"}
        if unknown:
            raise DeclarationError(f"{where}[{i}]: unknown field {sorted(unknown)[0]!r}")
        out.append(Endpoint(item["key"], item.get("schema"), item.get("request"), item.get("reply")))
    return tuple(out)


_ENDPOINT_LISTS = {"publishes", "subscribes", "answers", "asks", "watches"}
_FIELDS = {
    "services": {"module", "flags", "command", "optional", "help", "host", "niceness", *_ENDPOINT_LISTS},
    "clients": {"user", "host", *_ENDPOINT_LISTS},
}


def _participant(name: str, raw: dict[str, Any], is_service: bool) -> Participant:
    table = "services" if is_service else "clients"
    where = f"{table}.{name}"
    unknown = set(raw) - _FIELDS[table]
    if unknown:
        raise DeclarationError(f"{where}: unknown field {sorted(unknown)[0]!r}")
    host = raw.get("host")
    if host is not None and host not in HOSTS:
        raise DeclarationError(f"{where}.host: {host!r} is not one of {', '.join(HOSTS)}")
    niceness = raw.get("niceness", 0)
    if not isinstance(niceness, int) or isinstance(niceness, bool) or not 0 <= niceness <= 19:
        raise DeclarationError(f"{where}.niceness: {niceness!r} is not a whole number from 0 to 19")
    return Participant(
        name=name,
        module=raw.get("module"),
        help=raw.get("help"),
        flags=raw.get("flags"),
        publishes=_endpoints(raw.get("publishes", []), f"{where}.publishes"),
        subscribes=_endpoints(raw.get("subscribes", []), f"{where}.subscribes"),
        answers=_endpoints(raw.get("answers", []), f"{where}.answers"),
        asks=_endpoints(raw.get("asks", []), f"{where}.asks"),
        watches=_endpoints(raw.get("watches", []), f"{where}.watches"),
        is_service=is_service,
        command=raw.get("command"),
        optional=bool(raw.get("optional", False)),
        host=host,
        user=name if is_service else raw.get("user"),
        niceness=niceness,
    )


def parse_system(data: dict[str, Any]) -> System:
    """Build a :class:`System` from the decoded TOML document; raises :class:`DeclarationError`."""
    services = data.get("services", {})
    clients = data.get("clients", {})
    participants = {name: _participant(name, raw, True) for name, raw in services.items()}
    participants.update({name: _participant(name, raw, False) for name, raw in clients.items()})
    order = tuple(data.get("start_order", []))
    if sorted(order) != sorted(services):
        raise DeclarationError(
            f"start_order {list(order)} must list every service exactly once: {sorted(services)}"
        )
    users = [p.user for p in participants.values() if p.user is not None]
    twice = sorted({user for user in users if users.count(user) > 1})
    if twice:
        raise DeclarationError(f"user {twice[0]!r} is declared by more than one service or client")
    return System(order, participants)


@cache
def load_system(path: Path | None = None) -> System:
    """Read ``deploy/system.toml`` (or ``path``) once and return the declaration."""
    file = path or deploy_path("system.toml")
    with open(file, "rb") as handle:
        return parse_system(tomllib.load(handle))
