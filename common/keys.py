"""Every key expression of the bus (docs/bus.md), built from the robot id in one place."""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cache

__all__ = ["DEFAULT_ROBOT", "ROOT", "Keys", "check_key_expression", "key_matches", "validate_robot_id"]

ROOT = "tbsnav"
"""First chunk of every key expression of the system."""

DEFAULT_ROBOT = "robot1"
"""Robot id used when none is configured."""

_ROBOT_ID = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_\-]{0,63}$")


def validate_robot_id(robot: str) -> str:
    """Return ``robot`` if it is a usable key chunk, else raise ``ValueError`` saying why.

    A robot id is one chunk of letters, digits, ``_`` and ``-``; it may not start
    with ``@`` (Zenoh's ``**`` never matches such a chunk) or contain ``/*$?#``.
    """
    if not _ROBOT_ID.match(robot):
        raise ValueError(
            f"robot id {robot!r} must be 1-64 letters, digits, '_' or '-', not starting with '-'"
        )
    return robot


@cache
def _chunk_pattern(chunk: str) -> re.Pattern[str]:
    return re.compile(".*".join(re.escape(part) for part in chunk.split("$*")), re.DOTALL)


def _chunk_matches(pattern: str, chunk: str) -> bool:
    if pattern.startswith("@") or chunk.startswith("@"):
        return pattern == chunk  # a verbatim chunk matches only itself
    if pattern in ("*", "$*"):
        return True
    if "$*" not in pattern:
        return pattern == chunk
    return bool(_chunk_pattern(pattern).fullmatch(chunk))


def key_matches(expression: str, key: str) -> bool:
    """Whether a key (no wildcards) is matched by a Zenoh key expression.

    As Zenoh reads them: ``*`` is one chunk, ``**`` any number of chunks
    (none too), ``$*`` any text within a chunk; a chunk that starts with
    ``@`` is verbatim: only the same chunk matches it::

        >>> key_matches("tbsnav/**", "tbsnav/robot1/world")
        True
    """
    patterns = expression.split("/")
    chunks = key.split("/")
    # reachable[j]: the patterns so far can consume exactly the first j chunks.
    reachable = [True] + [False] * len(chunks)
    for pattern in patterns:
        step = [False] * (len(chunks) + 1)
        if pattern == "**":
            for j in range(len(chunks) + 1):
                step[j] = reachable[j] or (j > 0 and step[j - 1] and not chunks[j - 1].startswith("@"))
        else:
            for j in range(1, len(chunks) + 1):
                step[j] = reachable[j - 1] and _chunk_matches(pattern, chunks[j - 1])
        reachable = step
    return reachable[len(chunks)]


def check_key_expression(expression: str) -> str:
    """Return ``expression`` if Zenoh could read it, else raise ``ValueError`` saying what is wrong.

    Zenoh's rules: no empty chunk (nor a leading or trailing ``/``), ``*`` and
    ``**`` only as whole chunks or ``$*`` within one (never ``$*$*``), no ``#`` or ``?``.
    """
    for chunk in expression.split("/"):
        if not chunk:
            raise ValueError(
                f"key expression {expression!r} has an empty chunk (a leading, trailing or double /)"
            )
        if chunk not in ("*", "**") and "*" in chunk.replace("$*", ""):
            raise ValueError(
                f"key expression {expression!r}: {chunk!r} uses * inside a chunk; "
                "* and ** stand for whole chunks, $* for text within one (e.g. p$*)"
            )
        # Zenoh refuses $*$* (autocanonize rewrites some and panics on others: no rule to lean on).
        if "$*$*" in chunk:
            raise ValueError(
                f"key expression {expression!r}: $ may not follow $* in {chunk!r} (write one $*)"
            )
        if "$" in chunk.replace("$*", ""):
            raise ValueError(f"key expression {expression!r}: $ may only stand in $* (text within a chunk)")
        if "#" in chunk or "?" in chunk:
            raise ValueError(f"key expression {expression!r}: # and ? are not allowed in key expressions")
    return expression


@dataclass(frozen=True)
class Keys:
    """The key expressions of one robot's system, ``tbsnav/<robot>/…``.

    Topics carry one message type each and are named after it; query keys are
    named after the service that answers them::

        >>> Keys("robot1").world
        'tbsnav/robot1/world'
        >>> Keys("robot1").alive("planning")
        'tbsnav/robot1/alive/planning'
    """

    robot: str = DEFAULT_ROBOT

    def __post_init__(self) -> None:
        validate_robot_id(self.robot)

    @classmethod
    def of_every_robot(cls) -> Keys:
        """The key expressions of every robot at once, ``*`` in the robot's place (``tbsnav/*/world``).

        For rules that hold whatever the robot id, such as the generated access control::

            >>> Keys.of_every_robot().error("planning")
            'tbsnav/*/error/planning'
        """
        keys = object.__new__(cls)
        object.__setattr__(keys, "robot", "*")  # one chunk that matches any robot id; not an id itself
        return keys

    @property
    def prefix(self) -> str:
        """``tbsnav/<robot>``: the root of this robot's keys."""
        return f"{ROOT}/{self.robot}"

    @property
    def everything(self) -> str:
        """``tbsnav/<robot>/**``: every key of this robot, as ``tbsnav up --record`` records."""
        return f"{self.prefix}/**"

    @property
    def all_robots(self) -> str:
        """``tbsnav/**``: every key of every robot, as ``tbsnav record`` records by default."""
        return f"{ROOT}/**"

    # Topics (publish/subscribe); perception also answers a query on world and pose.
    @property
    def world(self) -> str:
        """WorldModel: perception's latest world (also answered as a query)."""
        return f"{self.prefix}/world"

    @property
    def pose(self) -> str:
        """RobotPose: the robot's latest pose (also answered as a query)."""
        return f"{self.prefix}/pose"

    @property
    def pose_set(self) -> str:
        """RobotPose: a request to place the robot at a pose (simulation)."""
        return f"{self.prefix}/pose/set"

    @property
    def drive(self) -> str:
        """DriveRequest: a request to move the robot along waypoints (simulation)."""
        return f"{self.prefix}/drive"

    @property
    def scan(self) -> str:
        """LaserReturns: a real laser's scan, from the ROS 2 bridge to perception."""
        return f"{self.prefix}/scan"

    @property
    def objects(self) -> str:
        """LabelledObjects: a real robot's labelled objects, from the ROS 2 bridge to perception."""
        return f"{self.prefix}/objects"

    @property
    def command(self) -> str:
        """Command: a parsed TBS command with its id, from the gateway."""
        return f"{self.prefix}/command"

    @property
    def grounding(self) -> str:
        """Grounding: the grounded goal and path landmark of a command."""
        return f"{self.prefix}/grounding"

    @property
    def plan(self) -> str:
        """Plan: the planned path of a command."""
        return f"{self.prefix}/plan"

    @property
    def gateway_request(self) -> str:
        """GatewayRequest: a copy of each query the gateway takes, with the command id it gives it."""
        return f"{self.prefix}/gateway/request"

    @property
    def gateway_reply(self) -> str:
        """CommandReply: a copy of each reply the gateway sends, byte for byte (linked by command id)."""
        return f"{self.prefix}/gateway/reply"

    @property
    def view(self) -> str:
        """View: the vantage pose of an observe command (planning)."""
        return f"{self.prefix}/view"

    @property
    def search(self) -> str:
        """SearchRequest: a search command to run (gateway to executive)."""
        return f"{self.prefix}/search/request"

    @property
    def search_progress(self) -> str:
        """SearchProgress: where the running search stands (executive)."""
        return f"{self.prefix}/search/progress"

    @property
    def search_result(self) -> str:
        """SearchResult: how a search ended (executive to gateway)."""
        return f"{self.prefix}/search/result"

    @property
    def stop(self) -> str:
        """Stop: cancel the running search and stop the robot (the chat's /stop)."""
        return f"{self.prefix}/stop"

    # Queries.
    @property
    def gateway_command(self) -> str:
        """Query: TBS text in, CommandReply out (C4)."""
        return f"{self.prefix}/gateway/command"

    @property
    def path_cost(self) -> str:
        """Query: PathCostRequest in, PathCostReply out (planning)."""
        return f"{self.prefix}/planning/path_cost"

    @property
    def costmap(self) -> str:
        """Query: CostMapRequest in, CostMap out (planning, for pictures)."""
        return f"{self.prefix}/planning/costmap"

    # Per-service keys.
    def alive(self, service: str) -> str:
        """Liveliness token of a service."""
        return f"{self.prefix}/alive/{validate_robot_id(service)}"

    @property
    def alive_all(self) -> str:
        """Every liveliness token of this robot."""
        return f"{self.prefix}/alive/*"

    def error(self, service: str) -> str:
        """ServiceError: a service's report of input it could not use."""
        return f"{self.prefix}/error/{validate_robot_id(service)}"

    @property
    def error_all(self) -> str:
        """Every service's error key."""
        return f"{self.prefix}/error/*"

    def service_from_alive(self, key: str) -> str:
        """The service name of a liveliness key; raises ``ValueError`` for another key."""
        head = f"{self.prefix}/alive/"
        if not key.startswith(head) or "/" in key[len(head) :]:
            raise ValueError(f"not a liveliness key of {self.prefix}: {key!r}")
        return key[len(head) :]

    def service_from_error(self, key: str) -> str:
        """The service name of an error key (``…/error/planning``); raises ``ValueError`` for another key.

        The key, which a login may publish on only in its own service's name, says who reports an
        error; the message's own ``service`` field is only what the sender wrote.
        """
        head = f"{self.prefix}/error/"
        if not key.startswith(head) or "/" in key[len(head) :] or not key[len(head) :]:
            raise ValueError(f"not an error key of {self.prefix}: {key!r}")
        return key[len(head) :]

    def by_name(self, name: str) -> str:
        """The key of a topic or query by its name in ``deploy/system.toml`` (e.g. ``"world"``)."""
        if name.startswith("_") or name in {"robot", "prefix", "by_name"}:
            raise KeyError(name)
        value = getattr(self, name, None)
        if not isinstance(value, str):
            raise KeyError(f"no key named {name!r}")
        return value
