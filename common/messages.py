"""The messages of the bus as typed records: one msgspec ``Struct`` per schema of ``schemas/``.

Each message record carries its schema id as the msgspec tag (the ``schema``
field, checked when a payload is decoded), the envelope (``stamp_ns``,
``source``) and its own fields, with the limits of the wire contract as
``msgspec.Meta`` constraints, so that decoding validates in one pass.
:mod:`common.codec` encodes and decodes them; ``python -m common.schema_files`` writes
``schemas/*.json`` from them (:func:`json_schema`). A record's summary line is
its schema's description.
"""

from __future__ import annotations

import abc
import inspect
import math
import numbers
import sys
import time
from typing import TYPE_CHECKING, Annotated, Any, Literal, TypeAlias

import msgspec

import schemas
from common.limits import MAX_COORDINATE_M as MAX_SCENE_COORDINATE_M
from common.limits import MAX_OBJECTS, MAX_YAW_RAD
from common.tbs import ast

__all__ = [
    "RECORDS",
    "Candidate",
    "Command",
    "CommandReply",
    "CommandRequest",
    "CostMap",
    "CostMapRequest",
    "DriveRequest",
    "Explanation",
    "FoundObject",
    "GatewayRequest",
    "Grounding",
    "JointEntry",
    "LabelledObjects",
    "LaserReturns",
    "Message",
    "PathCostReply",
    "PathCostRequest",
    "PathSummary",
    "Plan",
    "Pose",
    "RobotPose",
    "ScoredObject",
    "SearchProgress",
    "SearchRequest",
    "SearchResult",
    "ServiceError",
    "Stop",
    "TbsCommand",
    "View",
    "WorldModel",
    "WorldObject",
    "command_reply",
    "dec_hook",
    "enc_hook",
    "json_schema",
    "normal_angle",
    "record_type",
    "schema_of",
    "wire_form",
]

# --- constrained values ---------------------------------------------------------------------

_LARGEST = sys.float_info.max

MAX_COORDINATE_M = MAX_SCENE_COORDINATE_M
"""The largest ``|x|`` or ``|y|`` in metres, the scene loader's (room for UTM northings, none for 1e308):
squares, sums and printed numbers of coordinates stay small and exact to the millimetre."""
MAX_ANGLE_RAD = MAX_YAW_RAD
"""The largest ``|yaw|`` taken (radians), the scene loader's; every angle is normalised to [-π, π] as it
is decoded."""
MAX_LENGTH_M = 1e8
"""The longest length in metres (a path, a distance, a standoff): 100,000 km."""
MAX_COST = 1e15
"""The largest path or cell cost: costs are metres times a mode's multipliers."""
MAX_COUNT = 2**63 - 1
"""The largest count or stamp (a signed 64-bit integer, as every consumer's numpy arithmetic takes)."""
MAX_MILLISECONDS = 1e12
"""The largest (or most negative, clocks of two hosts may differ) timing in milliseconds: 30 years."""
MAX_PATH_COST_GOALS = MAX_OBJECTS
"""The most goals one path-cost query may ask about (every object of the largest world)."""
MAX_PATH_COST_LANDMARKS = 32
"""The most path landmarks one path-cost query may ask about: each costs planning one search over the
whole grid (grounding asks at most 16)."""
MAX_PATH_COST_PAIRS = 8192
"""The most goal × landmark pairs of one path-cost query (grounding asks at most 256 × 16 = 4,096)."""
MAX_WAYPOINTS = 20_000
"""The most points of a path (a plan, a drive, a search's route)."""
_MAX_CELLS = 4_000_000
"""The most cells of a cost map (planning's grid limit)."""

Coordinate = Annotated[float, msgspec.Meta(ge=-MAX_COORDINATE_M, le=MAX_COORDINATE_M)]
"""A coordinate in metres in the map frame, at most :data:`MAX_COORDINATE_M` from the origin."""
Angle = Annotated[float, msgspec.Meta(ge=-MAX_ANGLE_RAD, le=MAX_ANGLE_RAD)]
"""An angle in radians; the records normalise it to [-π, π] (:func:`normal_angle`)."""
NonNegative = Annotated[float, msgspec.Meta(ge=0, le=MAX_LENGTH_M)]
"""A length in metres, ≥ 0 and at most :data:`MAX_LENGTH_M`."""
Cost = Annotated[float, msgspec.Meta(ge=0, le=MAX_COST)]
"""A path's or a cell's cost, ≥ 0 and at most :data:`MAX_COST`."""
Milliseconds = Annotated[float, msgspec.Meta(ge=-MAX_MILLISECONDS, le=MAX_MILLISECONDS)]
"""A duration in milliseconds."""
Probability = Annotated[float, msgspec.Meta(ge=0, le=1.000001)]
"""A probability (the upper bound leaves room for rounding)."""
Count = Annotated[int, msgspec.Meta(ge=0, le=MAX_COUNT)]
"""A whole number ≥ 0 (a sequence number, a count, nanoseconds)."""
ObjectId = Annotated[str, msgspec.Meta(min_length=1, max_length=128)]
"""An object's id in the world."""
CommandId = Annotated[str, msgspec.Meta(min_length=1, max_length=128)]
"""A command's (or a request's) id."""
Point = Annotated[list[Coordinate], msgspec.Meta(min_length=2, max_length=2)]
"""``[x, y]`` in metres, in the map frame."""
Polygon = Annotated[list[Point], msgspec.Meta(min_length=3, max_length=10_000)]
"""An object's footprint: at least 3 vertices, any winding."""
Waypoints = Annotated[list[Point], msgspec.Meta(max_length=MAX_WAYPOINTS)]
"""A path as points, from the robot to the goal."""
Bounds = Annotated[list[Coordinate], msgspec.Meta(min_length=4, max_length=4)]
"""``[xmin, ymin, xmax, ymax]``: the planning area."""
LabelName = Annotated[str, msgspec.Meta(min_length=1, max_length=128)]
"""A label's name (``FireHydrant``)."""
Labels = Annotated[dict[LabelName, Probability], msgspec.Meta(max_length=1000)]
"""A distribution over labels; empty means unknown."""
Deadline = Count | None
"""A wall clock in nanoseconds since the epoch (as ``stamp_ns``), or none."""
SimpleMode: TypeAlias = ast.SimpleMode | None
"""``quickly``, ``covertly`` or none."""
GoalRelation: TypeAlias = Literal["to", ast.Relation]
"""How a goal is reached: ``to`` it, or a spatial relation to it."""
Source = Annotated[str, msgspec.Meta(min_length=1, max_length=64)]
"""The sending service's name."""


def normal_angle(angle: float) -> float:
    """An angle in radians as the same direction in [-π, π]."""
    return math.remainder(angle, math.tau)


def _normalise_yaw(record: Any) -> None:
    """Normalise a decoded (or built) record's ``yaw`` in place: frozen records are set once, here."""
    yaw = record.yaw
    if not -math.pi <= yaw <= math.pi:
        msgspec.structs.force_setattr(record, "yaw", normal_angle(yaw))


# --- the TBS command, as the AST ------------------------------------------------------------

if TYPE_CHECKING:
    TbsCommand: TypeAlias = ast.Command
else:

    class TbsCommand(abc.ABC):  # noqa: B024 - a marker, nothing to implement
        """The field type of a parsed command: the AST's :class:`common.tbs.ast.Command` itself.

        msgspec would read the AST's dataclasses field by field, and its
        constraint tree (leaves and and/or/not nodes, told apart by their
        fields only) is an untagged union it cannot decode. Declared as this
        marker, of which ``ast.Command`` is a registered subclass, the field
        goes through :func:`dec_hook` (the C3 JSON form checked and rebuilt by
        :func:`common.tbs.ast.command_from_json`) and :func:`wire_form`.
        """

    TbsCommand.register(ast.Command)


def dec_hook(kind: type, value: Any) -> Any:
    """msgspec's decoding hook: a :data:`TbsCommand` from its C3 JSON form.

    Raises :class:`common.tbs.ast.AstError` (a ``ValueError``, which msgspec
    reports with the field's path) for a document that is no command.
    """
    if kind is TbsCommand:
        return ast.command_from_json(value)
    raise NotImplementedError(f"no decoding for {kind!r}")


def enc_hook(value: Any) -> Any:
    """msgspec's encoding hook: numbers of other types (numpy's) as Python numbers."""
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value)
    raise NotImplementedError(f"cannot encode objects of type {type(value).__name__}")


# --- parts of messages ----------------------------------------------------------------------


class _Part(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """A map inside a message."""


class Pose(_Part):
    """A pose in the map frame: metres, yaw in radians from +x."""

    x: Coordinate
    y: Coordinate
    yaw: Angle

    def __post_init__(self) -> None:
        _normalise_yaw(self)


class WorldObject(_Part):
    """One object of the world: its id, footprint and label distribution.

    ``labels`` is perception's distribution over labels; empty means
    unknown (uniform over every label in play).
    """

    id: ObjectId
    polygon: Polygon
    labels: Labels


class ScoredObject(_Part):
    """An object id with a probability."""

    id: ObjectId
    probability: Probability


Distribution = Annotated[list[ScoredObject], msgspec.Meta(max_length=100_000)]
"""Objects with probabilities, most probable first."""


class JointEntry(_Part):
    """One (goal, path landmark) pair of Algorithm 1's joint, with its path cost when one was asked.

    ``path_cost`` is ``None`` where no cost was asked or no path exists.
    """

    goal: ObjectId
    path_landmark: str | None
    probability: Probability
    path_cost: Cost | None = None


class Explanation(_Part):
    """The distribution of one constraint node (Algorithm 2), for the goal or the path landmark.

    ``constraint`` is the node's canonical text (``near Tree``).
    """

    target: Literal["goal", "path_landmark"]
    constraint: str
    distribution: Distribution


class PathSummary(_Part):
    """A planned path: waypoints, length in metres and cost under the cost map."""

    waypoints: Waypoints
    length_m: NonNegative
    cost: Cost


class Candidate(_Part):
    """An object offered to the person, with words they can check against what they see.

    ``index`` is the number the person may answer with.
    """

    index: Annotated[int, msgspec.Meta(ge=1, le=100)]
    id: ObjectId
    probability: Probability
    description: str


class FoundObject(_Part):
    """The object a search found: its id, the goal label, that label's posterior and the centre."""

    id: ObjectId
    label: LabelName
    probability: Probability
    centre: Point


Text = Annotated[str, msgspec.Meta(max_length=10_000)]
"""Words for a person."""


# --- the messages ---------------------------------------------------------------------------


class Message(msgspec.Struct, tag_field="schema", forbid_unknown_fields=True, frozen=True):
    """Any message of the bus; its ``schema`` field (the msgspec tag) is the record's schema id."""


class _Stamped(Message):
    """A message with the envelope: ``stamp_ns`` (the sender's wall clock) and ``source`` (the service)."""

    stamp_ns: Count
    source: Source


class WorldModel(_Stamped, tag=schemas.WORLD_MODEL, kw_only=True):
    """Perception's world: the objects with their footprints and label distributions.

    ``seq`` grows with every change of the world; ``mode`` says whether the
    objects are the scene's (``oracle``) or sensed; ``bounds`` is the
    planning area. The loader's further rules (unique ids, simple polygons,
    objects within the bounds) apply when a consumer makes a
    :class:`common.world.World` of it (:func:`common.world.world_from_message`).
    """

    seq: Annotated[int, msgspec.Meta(ge=0, description="Increases with every change of the world.")]
    mode: Literal["oracle", "sensed"]
    bounds: Bounds
    objects: Annotated[
        list[WorldObject],
        msgspec.Meta(
            max_length=MAX_OBJECTS,
            description="At most 1,000 objects (common.scene.MAX_OBJECTS); the loader's further checks "
            "are in common.world.world_from_message.",
        ),
    ]


class RobotPose(_Stamped, tag=schemas.ROBOT_POSE, kw_only=True):
    """The robot's pose in the map frame (metres, yaw in radians from +x)."""

    x: Coordinate
    y: Coordinate
    yaw: Angle

    def __post_init__(self) -> None:
        _normalise_yaw(self)


class DriveRequest(_Stamped, tag=schemas.DRIVE_REQUEST, kw_only=True):
    """Move the simulated robot along waypoints at a speed.

    An empty ``waypoints`` list stops the robot; ``speed_mps`` is in metres
    per second, above 0 and at most 100.
    """

    waypoints: Waypoints
    speed_mps: Annotated[float, msgspec.Meta(gt=0, le=100)]


class LaserReturns(_Stamped, tag=schemas.LASER_RETURNS, kw_only=True):
    """One scan of a real robot's laser: where the robot was, and each return's position in the map frame.

    The ROS 2 bridge makes it of a ``sensor_msgs/LaserScan`` (beams without a return left out); perception
    run with ``--scans`` clusters and tracks the returns as it does the simulated LADAR's.
    """

    pose: Pose
    points: Annotated[
        list[Point],
        msgspec.Meta(max_length=100_000, description="The returns' positions: at most 100,000 a scan."),
    ]


class LabelledObjects(_Stamped, tag=schemas.LABELLED_OBJECTS, kw_only=True):
    """Every object a real robot's own semantic perception labels now, with footprint and label distribution.

    The ROS 2 bridge keeps them from ``tbsnav/objects`` (a ``visualization_msgs/MarkerArray``, one marker per
    object) and sends the whole set each time it changes; perception run with ``--scans`` puts them into its
    world in place of the laser's tracks they overlap. An empty list: the robot labels nothing now.
    """

    objects: Annotated[
        list[WorldObject],
        msgspec.Meta(max_length=MAX_OBJECTS, description="At most 1,000 objects (a world's limit)."),
    ]


class CommandRequest(Message, tag=schemas.COMMAND_REQUEST, kw_only=True):
    """The gateway query's request (C4): TBS text and the asking client.
    The envelope fields are optional here, since C4 lets a client send only text and client.

    A bare ``{"text", "client"}`` map decodes (with ``envelope=False`` in
    :func:`common.codec.decode`): ``stamp_ns`` is then 0 and ``source`` empty.
    """

    stamp_ns: Count = 0
    source: Annotated[str, msgspec.Meta(max_length=64)] = ""
    text: Annotated[str, msgspec.Meta(max_length=100_000)]
    client: Annotated[str, msgspec.Meta(min_length=1, max_length=128)]


class GatewayRequest(_Stamped, tag=schemas.GATEWAY_REQUEST, kw_only=True):
    """A copy of a query the gateway took (queries are invisible to subscribers, so recordings would miss
    them): the request's text and client, and the command id the gateway gave it, which its reply
    (copied on the gateway's reply key) carries too. A request that could not be read has empty text
    and client and says why in malformed.
    """

    command_id: CommandId
    text: Annotated[str, msgspec.Meta(max_length=100_000)]
    client: Annotated[str, msgspec.Meta(max_length=128)]
    malformed: Annotated[
        Annotated[str, msgspec.Meta(max_length=10_000)] | None,
        msgspec.Meta(
            description="Why the request could not be read (then text and client are empty); null for a good "
            "request."
        ),
    ] = None


class Command(_Stamped, tag=schemas.COMMAND, kw_only=True):
    """A parsed TBS command with a fresh id, from the gateway to grounding;
    goal_id carries a person's choice after a clarify reply.

    ``command`` is the parsed command as the AST
    (:class:`common.tbs.ast.Command`); on the wire it is the C3 JSON form of
    ``tbsnav parse --json``. ``text`` is what the person wrote.
    """

    command_id: CommandId
    client: Annotated[str, msgspec.Meta(max_length=128)]
    text: Annotated[str, msgspec.Meta(max_length=100_000)]
    command: TbsCommand
    goal_id: Annotated[
        str | None,
        msgspec.Meta(
            description="When set, the goal the person chose while clarifying: grounding conditions on it "
            "(the path landmark is still grounded)."
        ),
    ] = None
    deadline_ns: Annotated[
        Deadline,
        msgspec.Meta(
            description="Wall clock (ns since the epoch) after which the asker no longer waits for an "
            "answer: grounding drops the command unanswered, and carries the deadline on to planning."
        ),
    ] = None


class Grounding(_Stamped, tag=schemas.GROUNDING, kw_only=True):
    """The grounded goal and path landmark of a command (Algorithm 1),
    with the intermediate distributions that explain them.

    ``goal`` and ``path_landmark`` are the most probable pair of the joint,
    each with its marginal probability; ``goal_distribution`` is sorted, most
    probable first, and sums to 1. ``pose`` and ``world_seq`` say where and
    in which world the command was grounded; ``path_cost_factor`` whether
    planning's path costs took part.
    """

    command_id: CommandId
    text: Annotated[str, msgspec.Meta(max_length=100_000)] = ""
    share: Annotated[
        str,
        msgspec.Meta(
            max_length=64,
            description="Whose turn the grounding is planned in: a digest of the command's client "
            "(common.fair.share_of), never the client's id itself, which answers its clarifications.",
        ),
    ] = ""
    command: TbsCommand
    goal: ScoredObject
    goal_distribution: Distribution
    path_landmark: ScoredObject | None
    path_landmark_distribution: Distribution = []
    joint: Annotated[list[JointEntry], msgspec.Meta(max_length=10_000)] = []
    explanations: Annotated[list[Explanation], msgspec.Meta(max_length=1000)] = []
    confidence: Literal["high", "low"]
    warnings: Annotated[list[str], msgspec.Meta(max_length=100)]
    pose: Pose
    world_seq: Count
    path_cost_factor: bool = False
    deadline_ns: Annotated[
        Deadline,
        msgspec.Meta(
            description="The command's deadline (see Command.deadline_ns): planning drops a grounding it "
            "takes up after it."
        ),
    ] = None


class PathCostRequest(_Stamped, tag=schemas.PATH_COST_REQUEST, kw_only=True):
    """Ask planning for the path costs c_ij from the robot to candidate goals i
    with path landmarks j (Algorithm 1).

    No ``landmarks`` means one column: the command has no path landmark.
    ``mode``, ``path_relation`` and ``goal_relation`` are the command's route.
    """

    request_id: CommandId
    goals: Annotated[list[ObjectId], msgspec.Meta(min_length=1, max_length=MAX_PATH_COST_GOALS)]
    landmarks: Annotated[list[ObjectId], msgspec.Meta(max_length=MAX_PATH_COST_LANDMARKS)]
    mode: SimpleMode
    path_relation: ast.Relation | None
    goal_relation: GoalRelation = "to"
    pose: Pose
    world_seq: Count | None = None
    deadline_ns: Annotated[
        Deadline,
        msgspec.Meta(
            description="Wall clock after which the asker no longer waits for the reply: planning refuses "
            "the request instead of working for nobody."
        ),
    ] = None

    def __post_init__(self) -> None:
        # Refused as it is decoded, before planning runs one search per landmark for a query too big.
        pairs = len(self.goals) * max(1, len(self.landmarks))
        if pairs > MAX_PATH_COST_PAIRS:
            raise ValueError(
                f"{len(self.goals):,} goals × {len(self.landmarks):,} landmarks = {pairs:,} pairs, "
                f"more than the {MAX_PATH_COST_PAIRS:,} one query may ask"
            )


class PathCostReply(_Stamped, tag=schemas.PATH_COST_REPLY, kw_only=True):
    """Path costs c_ij: one row per goal, one column per landmark (one column when there is none);
    null where no path exists.

    ``world_seq`` is the world the costs were computed in.
    """

    request_id: CommandId
    costs: Annotated[list[list[Cost | None]], msgspec.Meta(max_length=MAX_PATH_COST_GOALS)]
    world_seq: Count


class Plan(_Stamped, tag=schemas.PLAN, kw_only=True):
    """The planned path of a command (Field D* on the learned cost map).

    ``mode`` and ``path_relation`` (to ``path_landmark``) are the command's
    route, as its readers need it (a view asks for the cost map of both);
    ``terms`` are the navigation terms whose cost maps were summed;
    ``planner`` names the search; ``replanned`` is true when the plan
    replaces an earlier one of the same command after the world changed.
    """

    command_id: CommandId
    goal: ObjectId
    path_landmark: str | None
    mode: SimpleMode
    terms: Annotated[list[str], msgspec.Meta(max_length=16)]
    waypoints: Waypoints
    length_m: NonNegative
    cost: Cost
    planner: str = ""
    world_seq: Count = 0
    replanned: Annotated[
        bool,
        msgspec.Meta(
            description="true when this plan replaces an earlier one of the same command after the world "
            "changed"
        ),
    ] = False
    path_relation: ast.Relation | None = None


class CostMapRequest(_Stamped, tag=schemas.COST_MAP_REQUEST, kw_only=True):
    """Ask planning for a cost map, for pictures.

    The map of ``mode`` and of ``path_relation`` to the object ``landmark``,
    from the robot's current pose.
    """

    request_id: CommandId
    mode: SimpleMode
    path_relation: ast.Relation | None
    landmark: str | None


class CostMap(_Stamped, tag=schemas.COST_MAP, kw_only=True):
    """A cost map: per-cell costs, row-major from the origin corner, null for an obstacle.

    ``width`` × ``height`` cells of ``resolution`` metres from ``origin``.
    """

    request_id: CommandId
    origin: Point
    resolution: Annotated[float, msgspec.Meta(gt=0, le=MAX_LENGTH_M)]
    width: Annotated[int, msgspec.Meta(ge=1, le=_MAX_CELLS)]
    height: Annotated[int, msgspec.Meta(ge=1, le=_MAX_CELLS)]
    costs: Annotated[list[Cost | None], msgspec.Meta(max_length=_MAX_CELLS)]
    terms: list[str] = []

    def __post_init__(self) -> None:
        if self.width * self.height != len(self.costs):
            raise ValueError(
                f"costs has {len(self.costs):,} cells, not width × height = {self.width * self.height:,}"
            )


class CommandReply(_Stamped, tag=schemas.COMMAND_REPLY, kw_only=True):
    """The gateway's one reply to a command query (C4).

    ``status`` is ``ok`` (with the goal, its distribution, the path landmark
    and the path), ``clarify`` (with the ``candidates`` to choose from),
    ``error`` or ``timeout`` (with what and who was missing); ``message``
    says it in words.
    """

    status: Literal["ok", "clarify", "error", "timeout"]
    message: str
    command_id: str
    text: str = ""
    action: ast.Action | None = None
    mode: SimpleMode = None
    goal: ScoredObject | None = None
    goal_distribution: Distribution = []
    path_landmark: ScoredObject | None = None
    path: PathSummary | None = None
    candidates: Annotated[list[Candidate], msgspec.Meta(max_length=100)] = []
    stage: Annotated[
        str | None,
        msgspec.Meta(
            description="For a timeout: the service whose answer was awaited first (grounding, or planning "
            "once the grounding was in); for an error said at once, the first needed service not alive."
        ),
    ] = None
    missing_services: Annotated[
        list[str],
        msgspec.Meta(
            description="For a timeout: the needed services whose liveliness token was missing at the "
            "deadline; for an error said at once, those missing then."
        ),
    ] = []
    missing_services_at_send: Annotated[
        list[str],
        msgspec.Meta(
            max_length=64,
            description="For a timeout: the needed services whose liveliness token was missing when the "
            "command was sent.",
        ),
    ] = []
    missing_messages: Annotated[
        list[Literal["grounding", "plan"]],
        msgspec.Meta(
            max_length=2,
            description="For a timeout: the messages about the command that had not arrived at the deadline.",
        ),
    ] = []
    timings_ms: Annotated[
        dict[str, Milliseconds],
        msgspec.Meta(
            description="Milliseconds: grounding (Command to Grounding stamps), planning (Grounding to Plan "
            "stamps), total (the gateway's time from request to reply)."
        ),
    ] = {}


def command_reply(
    source: str,
    status: Literal["ok", "clarify", "error", "timeout"],
    message: str,
    *,
    command_id: str = "",
    text: str = "",
    command: ast.Command | None = None,
    **fields: Any,
) -> CommandReply:
    """The one builder of a :class:`CommandReply`: stamped now, from ``source``, with the ``command``'s
    action and mode (none for a request that never became a command); ``fields`` are the rest."""
    return CommandReply(
        stamp_ns=time.time_ns(),
        source=source,
        status=status,
        message=message,
        command_id=command_id,
        text=text,
        action=None if command is None else command.action,
        mode=None if command is None else command.mode,
        **fields,
    )


class ServiceError(_Stamped, tag=schemas.SERVICE_ERROR, kw_only=True):
    """A service's report of input it could not use, or of a command it could not serve.

    ``reason`` is a short code, ``message`` the words, ``key`` the key the
    input came on (if any), ``command_id`` the command concerned (if any) and
    ``count`` the service's errors so far.
    """

    service: Annotated[str, msgspec.Meta(min_length=1)]
    reason: Literal[
        "malformed",
        "no_world",
        "empty_world",
        "no_candidate",
        "no_path",
        "unsupported",
        "overloaded",
        "internal",
        "silent",
    ]
    message: Annotated[str, msgspec.Meta(max_length=10_000)]
    key: str | None
    command_id: str | None
    count: Count


class View(_Stamped, tag=schemas.VIEW, kw_only=True):
    """Where an observe command looks from: the vantage pose, the share of the target's outline in sight,
    and why that pose; planning publishes it just before the command's Plan, whose path ends there.

    ``straight_fraction`` is the share a robot driving straight at the target would see on coming within
    ``standoff_m``; ``distance_m`` is the pose's distance to the target's footprint.
    """

    command_id: CommandId
    target: ObjectId
    pose: Pose
    visible_fraction: Probability
    distance_m: NonNegative
    straight_fraction: Probability
    standoff_m: NonNegative
    reason: Text
    world_seq: Count = 0


class SearchRequest(_Stamped, tag=schemas.SEARCH_REQUEST, kw_only=True):
    """A search command to run, from the gateway to the executive, which drives the robot until the goal
    is found or its region covered, and answers with a SearchResult of the same command id.

    ``command`` is the parsed command as the AST (as in Command); a new SearchRequest or Command, or a
    Stop, cancels the search running before it.
    """

    command_id: CommandId
    client: Annotated[str, msgspec.Meta(max_length=128)]
    text: Annotated[str, msgspec.Meta(max_length=100_000)]
    command: TbsCommand


class SearchProgress(_Stamped, tag=schemas.SEARCH_PROGRESS, kw_only=True):
    """Where a running search stands after each leg: the robot's pose, the share of the region seen, the
    metres driven and the vantage point it heads for (null when none is left).
    """

    command_id: CommandId
    client: Annotated[str, msgspec.Meta(max_length=128)]
    step: Count
    pose: Pose
    covered: Probability
    driven_m: NonNegative
    next: Pose | None
    message: Text


class SearchResult(_Stamped, tag=schemas.SEARCH_RESULT, kw_only=True):
    """How a search ended: the object found (null for none), the path driven, the share of the region seen.

    ``ended`` is ``found``, ``covered`` (the region seen, nothing found), ``exhausted`` (nothing more in
    reach to bring into view), ``steps`` (the most legs driven), ``cancelled`` (a new command or a Stop)
    or ``failed`` (the search could not run; ``message`` says why); a navigate or observe command run
    with the robot in the loop also ends ``reached`` (``found`` is then its goal) or ``not found``.
    """

    command_id: CommandId
    found: FoundObject | None
    waypoints: Waypoints
    length_m: NonNegative
    covered: Probability
    steps: Count
    ended: Literal["found", "covered", "exhausted", "steps", "cancelled", "failed", "reached", "not found"]
    message: Text


class Stop(_Stamped, tag=schemas.STOP, kw_only=True):
    """Stop the robot: a running search is cancelled (and answered as such), the drive ended.

    ``client`` is who asked (the chat's id); ``home``: then drive the robot back to where the executive
    first saw it (its start).
    """

    client: Annotated[str, msgspec.Meta(max_length=128)]
    home: bool = False


RECORDS: dict[str, type[Message]] = {
    record.__struct_config__.tag: record  # type: ignore[misc]
    for record in (
        WorldModel,
        RobotPose,
        DriveRequest,
        LaserReturns,
        LabelledObjects,
        CommandRequest,
        GatewayRequest,
        Command,
        Grounding,
        PathCostRequest,
        PathCostReply,
        Plan,
        CostMapRequest,
        CostMap,
        CommandReply,
        ServiceError,
        View,
        SearchRequest,
        SearchProgress,
        SearchResult,
        Stop,
    )
}
"""Every message record by its schema id."""


def record_type(schema: str) -> type[Message]:
    """The record of a schema id; raises ``KeyError`` naming it when there is none."""
    try:
        return RECORDS[schema]
    except KeyError:
        raise KeyError(f"no message record for {schema!r}") from None


def schema_of(record: Message | type[Message]) -> str:
    """The schema id of a record (or record type): ``tbsnav.WorldModel/1``."""
    return record.__struct_config__.tag  # type: ignore[return-value]


def wire_form(record: Message) -> Message:
    """The record as msgspec encodes it: a parsed command replaced by its C3 JSON form.

    msgspec encodes dataclasses itself, field by field (an encoding hook is
    never asked), so the AST is turned into its JSON form here, in a shallow
    copy; every other record is returned as it is.
    """
    command = getattr(record, "command", None)
    if isinstance(command, ast.Command):
        return msgspec.structs.replace(record, command=ast.command_to_json(command))
    return record


# --- JSON Schema ----------------------------------------------------------------------------

_JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"
_SCHEMA_BASE_URI = "https://tbsnav.local/schemas/"


def _with_constraints(relations: tuple[str, ...]) -> dict[str, Any]:
    return {
        "type": "object",
        "properties": {
            "relation": {"enum": list(relations)},
            "label": {"type": "string", "minLength": 1},
            "constraints": {"anyOf": [{"type": "null"}, {"$ref": "#/$defs/TbsConstraint"}]},
        },
        "required": ["relation", "label", "constraints"],
        "additionalProperties": False,
    }


def _tbs_definitions() -> dict[str, Any]:
    """The JSON form of the AST (``common.tbs.ast.command_to_json``), as ``$defs`` entries."""
    return {
        "TbsCommand": {
            "description": "A parsed TBS command in the JSON form of C3.",
            "type": "object",
            "properties": {
                "action": {"enum": list(ast.ACTIONS)},
                "direct_object": {"type": ["string", "null"]},
                "mode": {"enum": [*ast.SIMPLE_MODES, None]},
                "path_constraints": {"anyOf": [{"type": "null"}, _with_constraints(ast.RELATIONS)]},
                "goal": _with_constraints(ast.GOAL_RELATIONS),
            },
            "required": ["action", "direct_object", "mode", "path_constraints", "goal"],
            "additionalProperties": False,
        },
        "TbsConstraint": {
            "description": "A TBS constraint tree (C3): a leaf {relation, label}, a node {op, args}, "
            "or a between leaf {relation: between, label, other} (its two references).",
            "anyOf": [
                {
                    "type": "object",
                    "properties": {
                        "relation": {"enum": list(ast.RELATIONS)},
                        "label": {"type": "string", "minLength": 1},
                    },
                    "required": ["relation", "label"],
                    "additionalProperties": False,
                },
                {
                    "type": "object",
                    "properties": {
                        "op": {"enum": ["and", "or", "not"]},
                        "args": {
                            "type": "array",
                            "items": {"$ref": "#/$defs/TbsConstraint"},
                            "minItems": 1,
                            "maxItems": 2,
                        },
                    },
                    "required": ["op", "args"],
                    "additionalProperties": False,
                },
                {
                    "type": "object",
                    "properties": {
                        "relation": {"const": ast.BETWEEN},
                        "label": {"type": "string", "minLength": 1},
                        "other": {"type": "string", "minLength": 1},
                    },
                    "required": ["relation", "label", "other"],
                    "additionalProperties": False,
                },
            ],
        },
    }


def _schema_hook(kind: type) -> dict[str, Any]:
    if kind is TbsCommand:
        return {"$ref": "#/$defs/TbsCommand"}
    raise NotImplementedError(f"no JSON Schema for {kind!r}")


def _summary(docstring: str | None) -> str | None:
    """A docstring's first paragraph, on one line: the description in the schema."""
    if not docstring:
        return None
    return " ".join(inspect.cleandoc(docstring).split("\n\n", 1)[0].split())


_PARTS: dict[str, type] = {
    part.__name__: part
    for part in (
        Pose,
        WorldObject,
        ScoredObject,
        JointEntry,
        Explanation,
        PathSummary,
        Candidate,
        FoundObject,
    )
}


def json_schema(record: type[Message]) -> dict[str, Any]:
    """The JSON Schema document of a message record, as ``schemas/`` holds it.

    The record's own schema at the top (``$id`` from its file name, the
    schema id as ``title``, its docstring's summary as ``description``) and
    the maps it contains under ``$defs``, so that each file stands alone.
    A record whose envelope has defaults (the gateway's request) does not
    require the ``schema`` field either, as decoding it alone does not.
    """
    schema = schema_of(record)
    generated = msgspec.json.schema(record, schema_hook=_schema_hook)
    definitions: dict[str, Any] = generated["$defs"]
    own = definitions.pop(record.__name__)
    for name, part in _PARTS.items():
        if name in definitions:
            definitions[name]["description"] = _summary(part.__doc__)
    own.pop("title", None)
    own.pop("description", None)
    if "stamp_ns" not in own["required"]:
        # An envelope that may be left out (the gateway's request) takes the ``schema`` tag with it.
        own["required"].remove("schema")
    document: dict[str, Any] = {
        "$schema": _JSON_SCHEMA_DIALECT,
        "$id": _SCHEMA_BASE_URI + schemas.file_name(schema),
        "title": schema,
        "description": _summary(record.__doc__),
        **own,
    }
    if '"#/$defs/TbsCommand"' in msgspec.json.encode(own).decode():
        definitions.update(_tbs_definitions())
    if definitions:
        document["$defs"] = dict(sorted(definitions.items()))
    return document
