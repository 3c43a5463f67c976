"""The message schemas of the bus: one JSON Schema file per message, its version in its name.

A message's schema id is ``tbsnav.<Name>/<version>`` and its file is
``<Name>.v<version>.json`` beside this module. The files are generated from
the message records of ``common.messages`` by ``python -m common.schema_files`` (and
checked against them by ``python -m common.schema_files --check``); each stands alone,
the maps it contains under its own ``$defs``.
"""

from __future__ import annotations

import json
import re
from importlib import resources
from typing import Any

__all__ = [
    "COMMAND",
    "COMMAND_REPLY",
    "COMMAND_REQUEST",
    "COST_MAP",
    "COST_MAP_REQUEST",
    "DRIVE_REQUEST",
    "GATEWAY_REQUEST",
    "GROUNDING",
    "LABELLED_OBJECTS",
    "LASER_RETURNS",
    "PATH_COST_REPLY",
    "PATH_COST_REQUEST",
    "PLAN",
    "ROBOT_POSE",
    "SEARCH_PROGRESS",
    "SEARCH_REQUEST",
    "SEARCH_RESULT",
    "SERVICE_ERROR",
    "STOP",
    "VIEW",
    "WORLD_MODEL",
    "file_name",
    "load",
    "message_schemas",
]

WORLD_MODEL = "tbsnav.WorldModel/1"
"""Perception's world: objects with footprints and label distributions."""
ROBOT_POSE = "tbsnav.RobotPose/1"
"""The robot's pose in the map frame."""
DRIVE_REQUEST = "tbsnav.DriveRequest/1"
"""Move the simulated robot along waypoints."""
LASER_RETURNS = "tbsnav.LaserReturns/1"
"""One laser scan's returns in the map frame, from a real robot's laser (the ROS 2 bridge)."""
LABELLED_OBJECTS = "tbsnav.LabelledObjects/1"
"""The objects a real robot's own perception labels, with label distributions (the ROS 2 bridge)."""
COMMAND_REQUEST = "tbsnav.CommandRequest/1"
"""The gateway query's request: TBS text and client (C4)."""
GATEWAY_REQUEST = "tbsnav.GatewayRequest/1"
"""A copy of a gateway query as the gateway took it, with the command id it gave it."""
COMMAND = "tbsnav.Command/1"
"""A parsed TBS command with its id."""
GROUNDING = "tbsnav.Grounding/1"
"""The grounded goal and path landmark of a command."""
PATH_COST_REQUEST = "tbsnav.PathCostRequest/1"
"""Grounding's question to planning: path costs c_ij."""
PATH_COST_REPLY = "tbsnav.PathCostReply/1"
"""Planning's answer: the matrix c_ij."""
PLAN = "tbsnav.Plan/1"
"""The planned path of a command."""
COST_MAP_REQUEST = "tbsnav.CostMapRequest/1"
"""A request for a cost map, for pictures."""
COST_MAP = "tbsnav.CostMap/1"
"""A cost map."""
COMMAND_REPLY = "tbsnav.CommandReply/1"
"""The gateway's reply to a command query (C4)."""
SERVICE_ERROR = "tbsnav.ServiceError/1"
"""A service's report of input it could not use."""
VIEW = "tbsnav.View/1"
"""The vantage pose of an observe command and the share of its target in sight."""
SEARCH_REQUEST = "tbsnav.SearchRequest/1"
"""A search command to run, from the gateway to the executive."""
SEARCH_PROGRESS = "tbsnav.SearchProgress/1"
"""Where a running search stands, after each leg driven."""
SEARCH_RESULT = "tbsnav.SearchResult/1"
"""How a search ended: what it found, the path driven, the share of the region seen."""
STOP = "tbsnav.Stop/1"
"""Stop the robot's running search (the chat's /stop)."""

_SCHEMA_ID = re.compile(r"^tbsnav\.([A-Z][A-Za-z0-9]*)/([0-9]+)$")
_FILE_NAME = re.compile(r"^([A-Z][A-Za-z0-9]*)\.v([0-9]+)\.json$")


def file_name(schema: str) -> str:
    """The file of a schema id: ``tbsnav.WorldModel/1`` → ``WorldModel.v1.json``.

    Raises ``ValueError`` for a string that is not a schema id.
    """
    match = _SCHEMA_ID.match(schema)
    if not match:
        raise ValueError(f"not a schema id (tbsnav.<Name>/<version>): {schema!r}")
    return f"{match.group(1)}.v{match.group(2)}.json"


def load(schema: str) -> dict[str, Any]:
    """The JSON Schema document of a schema id, read anew (the caller may change it); raises ``KeyError``
    if there is no such file."""
    resource = resources.files(__name__) / file_name(schema)
    if not resource.is_file():
        raise KeyError(f"no schema file {file_name(schema)}")
    return json.loads(resource.read_text(encoding="utf-8"))


def message_schemas() -> list[str]:
    """Every message schema id that has a file here, sorted."""
    ids = []
    for entry in resources.files(__name__).iterdir():
        match = _FILE_NAME.match(entry.name)
        if match:
            ids.append(f"tbsnav.{match.group(1)}/{match.group(2)}")
    return sorted(ids)
