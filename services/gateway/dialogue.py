"""The gateway's conversation: commands in flight, clarifications, and the replies (docs/gateway.md)."""

from __future__ import annotations

import logging
import math
import re
import uuid
from collections import Counter, OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import msgspec
import numpy as np

from common import messages
from common.codec import now_ns
from common.errors import UserError
from common.geometry import centroid, polygon_area
from common.labels import UNKNOWN_GOAL_WARNING, label_words
from common.messages import Candidate
from common.scene import Pose
from common.tbs import parse
from common.tbs.ast import RELATION_PHRASES, Command
from common.world import World
from services.gateway.flags import (
    DEFAULT_CANDIDATES,
    DEFAULT_CLARIFY_RATIO,
    DEFAULT_DEADLINE_S,
    DEFAULT_SEARCH_DEADLINE_S,
)

__all__ = [
    "Candidate",
    "Clarification",
    "Conversation",
    "ConversationSettings",
    "Dispatch",
    "Pending",
    "Reply",
    "SearchDispatch",
    "describe_object",
    "interpret_choice",
]

EXECUTIVE_SERVICE = "executive"
"""The service that runs searches; a search waits for it alone."""


@dataclass(frozen=True)
class ConversationSettings:
    """How the gateway converses.

    ``deadline_s``: how long a command may take before a ``timeout`` reply;
    ``search_deadline_s``: the same for a search, which drives the robot round.
    ``in_the_loop``: navigate and observe go to the executive too, which
    drives them with the robot sensing on the way (a system that senses).
    ``clarify_ratio``: ask which object is meant when the second goal's
    probability is at least this fraction of the first's. ``candidates``: how
    many objects a clarify (or ok) reply lists at most; ``plausible_share``: an object is listed only
    when its probability is at least this share of the likeliest's (a person does not offer the
    asphalt at p = 0.01 for "the mailbox"). ``clarify_ttl_s``: how long a
    client's next message may still answer a clarify reply. ``remembered``:
    how many answered command ids are kept, so that a late or duplicate
    message about one is recognised and ignored. ``max_clarifications``: open
    clarifications kept at most (the oldest goes first), so memory stays bounded
    whatever the number of clients. ``max_pending_per_client``: commands (and
    searches) one client may have in flight; the next is refused at once.
    """

    deadline_s: float = DEFAULT_DEADLINE_S
    search_deadline_s: float = DEFAULT_SEARCH_DEADLINE_S
    clarify_ratio: float = DEFAULT_CLARIFY_RATIO
    candidates: int = DEFAULT_CANDIDATES
    plausible_share: float = 0.1
    clarify_ttl_s: float = 300.0
    remembered: int = 10_000
    max_clarifications: int = 10_000
    max_pending_per_client: int = 32
    """Commands one client may have in flight at once; more are refused at once (a fair share)."""
    in_the_loop: bool = False


@dataclass
class Pending:
    """A command published and not yet answered, with what has arrived about it so far.

    Grounding, Plan and ServiceError messages may arrive in any order (Zenoh
    orders samples per publisher, not across services), so each is kept until
    the set of them decides the answer.
    """

    command_id: str
    client: str
    text: str
    command: Command
    received: float
    deadline: float
    forced_goal: str | None = None
    not_alive_at_send: tuple[str, ...] = ()
    stamps_ns: dict[str, int] = field(default_factory=dict)
    grounding: messages.Grounding | None = None
    plan: messages.Plan | None = None
    view: messages.View | None = None
    error: messages.ServiceError | None = None

    @property
    def stage(self) -> str:
        """The service awaited first: ``grounding`` until its message is in, then ``planning``."""
        return "grounding" if self.grounding is None else "planning"

    @property
    def planned(self) -> bool:
        """Whether planning's answer is in: the plan, and for an observe command its view too."""
        return self.plan is not None and (self.command.action != "observe" or self.view is not None)

    def missing_messages(self) -> list[str]:
        """The messages not yet arrived, of ``grounding`` and ``plan`` (with which an observe's view goes)."""
        return [name for name, got in (("grounding", self.grounding), ("plan", self.planned)) if not got]


@dataclass(frozen=True)
class Clarification:
    """A clarify reply a client may answer with its next message."""

    command_id: str
    text: str
    command: Command
    candidates: tuple[Candidate, ...]
    expires: float


@dataclass(frozen=True)
class Reply:
    """Answer the client now with this CommandReply (and forget the command)."""

    message: messages.CommandReply


@dataclass(frozen=True)
class Dispatch:
    """Publish this Command message and wait for its grounding and plan."""

    command_id: str
    message: messages.Command


@dataclass(frozen=True)
class SearchDispatch:
    """Publish this SearchRequest and wait for the executive's SearchResult."""

    command_id: str
    message: messages.SearchRequest


Describe = Callable[[str], str]
"""Words for an object id, e.g. ``"the car 12 m ahead, left of the grass"``."""

Replies = dict[str, messages.CommandReply]
"""The replies to send, by command id."""


# --- describing objects -------------------------------------------------------------------------

_BACKGROUND_AREA_M2 = 30.0
"""Regions larger than this (and than the object described) are background, not landmarks."""

_SECTORS = ("ahead", "ahead on the left", "to the left", "behind on the left", "behind")


def _direction_from_robot(pose: Pose, point: np.ndarray) -> str:
    offset = point - pose.xy
    bearing = math.degrees(math.atan2(offset[1], offset[0]) - pose.yaw)
    bearing = (bearing + 180.0) % 360.0 - 180.0  # −180 … 180, positive to the left
    sector = min(int((abs(bearing) + 22.5) // 45), 4)
    words = _SECTORS[sector]
    return words.replace("left", "right") if bearing < 0 else words


def _side_of(pose: Pose, reference: np.ndarray, point: np.ndarray) -> str:
    view = reference - pose.xy
    offset = point - reference
    if np.hypot(*view) < 1e-9 or np.hypot(*offset) < 1e-9:
        return "at"
    angle = math.atan2(view[0] * offset[1] - view[1] * offset[0], float(view @ offset))
    if abs(angle) <= math.pi / 4:
        return "behind"
    if abs(angle) >= 3 * math.pi / 4:
        return "in front of"
    return "left of" if angle > 0 else "right of"


def _landmark_for(world: World, target_id: str, center: np.ndarray) -> tuple[str, np.ndarray] | None:
    """The object a person would describe the target by: near, landmark-sized, its label rare in the world."""
    target = world.by_id(target_id)
    target_area = polygon_area(target.points)
    counts = Counter(o.most_likely_label() for o in world.objects)
    best: tuple[float, str, np.ndarray] | None = None
    for obj in world.objects:
        label = obj.most_likely_label()
        if obj.id == target_id or label is None or label == target.most_likely_label():
            continue
        area = polygon_area(obj.points)
        if area > _BACKGROUND_AREA_M2 and area > 4 * target_area:
            continue  # a road or a field under everything describes nothing
        reference = centroid(obj.points)
        score = float(np.hypot(*(reference - center))) * (1 + 0.5 * (counts[label] - 1))
        score *= 1.5 if area < 1.0 else 1.0
        if best is None or score < best[0]:
            best = (score, label, reference)
    return None if best is None else (best[1], best[2])


def describe_object(world: World, pose: Pose, object_id: str) -> str:
    """Words a person can check: label, distance and direction from the robot, and a landmark.

    For example ``"the car 13 m ahead on the left, left of the grass"``. The
    landmark is a nearby object of another label, preferring labels that
    occur once ("the grass" names one thing, "the building" may not) and
    objects larger than a cone; the side is as the robot sees it.
    """
    target = world.by_id(object_id)
    center = centroid(target.points)
    distance = float(np.hypot(*(center - pose.xy)))
    direction = _direction_from_robot(pose, center)
    words = f"the {label_words(target.most_likely_label())} {distance:.0f} m {direction}"
    landmark = _landmark_for(world, object_id, center)
    if landmark is None:
        return words
    label, reference = landmark
    side = _side_of(pose, reference, center)
    return f"{words}, {'on' if side == 'at' else side} the {label_words(label)}"


# --- answers to a clarify reply --------------------------------------------------------------------

_ORDINALS = {
    "first": 1, "1st": 1, "one": 1,
    "second": 2, "2nd": 2, "two": 2,
    "third": 3, "3rd": 3, "three": 3,
    "fourth": 4, "4th": 4, "four": 4,
    "fifth": 5, "5th": 5, "five": 5,
    "last": -1,
}  # fmt: skip
_FILLER = {"the", "one", "number", "no", "option", "choice", "please", "i", "mean", "meant", "it", "is", "s"}
_OBJECT_WORDS = {"object", "id", "obj"}


def interpret_choice(text: str, candidates: Sequence[Candidate], world_ids: Sequence[str] = ()) -> str | None:
    """The object id a person picked in answer to a clarify reply, or ``None`` if it is no answer.

    Accepted: an ordinal or index ("the first one", "2", "#2", "second"), a
    candidate's object id ("object 15", "id 15", "15"), or any object id of
    the world after "object"/"id". A bare number up to the number of
    candidates is an index, as a list reads; above it, an object id.
    """
    words = re.findall(r"[a-z0-9]+", text.lower().replace("#", " "))
    if not words or len(words) > 6:
        return None
    ids = {c.id for c in candidates} | set(world_ids)
    if words[0] in _OBJECT_WORDS and len(words) == 2 and words[1] in ids:
        return words[1]
    meaningful = [w for w in words if w not in _FILLER]
    if len(meaningful) != 1:
        return None
    (word,) = meaningful
    if word in _ORDINALS:
        index = _ORDINALS[word]
        index = len(candidates) if index == -1 else index
        return candidates[index - 1].id if 1 <= index <= len(candidates) else None
    if word.isdigit() and 1 <= int(word) <= len(candidates):
        return candidates[int(word) - 1].id
    return word if word in ids else None


def looks_like_a_choice(text: str) -> bool:
    """Whether ``text`` reads as an answer to a question ("2", "the first one", "#3"), not as a command."""
    words = re.findall(r"[a-z0-9]+", text.lower().replace("#", " "))
    meaningful = [w for w in words if w not in _FILLER]
    if words and words[0] in _OBJECT_WORDS and len(words) == 2:
        return True
    return len(meaningful) == 1 and (meaningful[0] in _ORDINALS or meaningful[0].isdigit())


NO_QUESTION = (
    'there is no question to answer: {text} would answer one ("Which car do you mean?"), and none '
    "is open{expired}. Type a command, e.g. navigate to the car"
)
"""The reply to a bare answer when no clarify reply is waiting for one."""


# --- the conversation ------------------------------------------------------------------------------

GROUNDING_SERVICE = "grounding"
"""The service whose ServiceError about a command means that no Grounding of it will come."""

COMMAND_SERVICES = (GROUNDING_SERVICE, "planning")
"""The services a (non-search) command cannot be answered without."""

_SHOWN_TEXT = 120
"""Characters of a command's text quoted in a log line (a request may be megabytes long)."""

_WHILE_WAITING = {
    ("grounding", "plan"): "no grounding yet",
    ("plan",): "grounded, but no plan from planning yet",
    ("grounding",): "a plan arrived, but its grounding did not",
}


def _ms(later_ns: int | None, earlier_ns: int | None) -> float | None:
    if later_ns is None or earlier_ns is None:
        return None
    return round((later_ns - earlier_ns) / 1e6, 3)


def _shown(text: str) -> str:
    return repr(text if len(text) <= _SHOWN_TEXT else text[:_SHOWN_TEXT] + f"… ({len(text)} characters)")


def _notes(warnings: Sequence[str]) -> str:
    """Grounding's warnings as sentences after a reply's message ("" when there are none)."""
    return "".join(f" {w[:1].upper()}{w[1:]}{'' if w.endswith('.') else '.'}" for w in warnings)


def _names(services: Sequence[str]) -> str:
    return ", ".join(services) if services else "none"


class Conversation:
    """Commands in flight and clarifications, for every client; knows nothing of Zenoh.

    The service calls :meth:`receive` for each request, :meth:`on_grounding`,
    :meth:`on_plan` and :meth:`on_error` as messages arrive (in whatever
    order), :meth:`liveliness` as tokens come and go, and :meth:`expire` on a
    timer; each returns the replies to send, keyed by command id. Each command
    is answered once: the answer depends on which messages arrived, never on
    their order (see :meth:`_settle`); a message about a command already
    answered, or a second copy of one, is ignored with a debug line. Clients
    are kept apart by command id, and clarifications by client. Every
    command's life is logged at debug level (received, dispatched, what
    arrived, answered with status and milliseconds) and every timeout at
    warning level, each line naming the command id.

    ``services`` are the services a command needs; a timeout names those whose
    liveliness token was missing when the command was sent and at the deadline.
    ``source`` is the name the messages it makes go out under.
    """

    def __init__(
        self,
        settings: ConversationSettings | None = None,
        services: Sequence[str] = (),
        log: logging.Logger | None = None,
        *,
        source: str = "gateway",
    ) -> None:
        self.source = source
        self.settings = settings or ConversationSettings()
        self.services = tuple(services)
        self.log = log or logging.getLogger("tbsnav.gateway")
        self.alive: set[str] = set()
        self.pending: dict[str, Pending] = {}
        self.searches: dict[str, Pending] = {}
        self._orphaned: set[str] = set()
        """Searches in flight when the executive's token went: answered if a token comes back."""
        """Searches in flight, sent to the executive (kept apart: their deadline is far longer than a
        command's, and no grounding or plan comes about them)."""
        self.clarifications: OrderedDict[str, Clarification] = OrderedDict()
        self.answered: OrderedDict[str, str] = OrderedDict()
        """The most recently answered command ids (at most ``settings.remembered``) and their status."""
        self._liveliness_settled = -math.inf

    # -- liveliness --
    def liveliness(self, service: str, alive: bool) -> Replies:
        """A service's liveliness token appeared (``alive``) or went. The commands an executive was driving
        when its token went are answered (``error``, saying so) when a token comes back: a restarted
        executive does not know them, so no answer would come before their deadline. While it is gone a
        late answer from it is still taken (its token may have gone with a link, not with the process)."""
        (self.alive.add if alive else self.alive.discard)(service)
        if service != EXECUTIVE_SERVICE:
            return {}
        if not alive:
            self._orphaned |= set(self.searches)
            return {}
        reason = (
            "the executive stopped while it drove this command and has started again without it (the robot "
            "finished at most its current leg); send the command again"
        )
        replies = {
            command_id: self.refusal(command_id, reason, search.text, search.command)
            for command_id, search in self.searches.items()
            if command_id in self._orphaned
        }
        for command_id in replies:
            del self.searches[command_id]
            self._remember(command_id, "error")
        self._orphaned.clear()
        return replies

    def not_alive(self) -> list[str]:
        """The needed services whose token is missing now, in the order of ``services``."""
        return [name for name in self.services if name not in self.alive]

    # -- requests --
    def receive(
        self,
        text: str,
        client: str,
        now: float,
        world_ids: Sequence[str] = (),
        *,
        pose_problem: str | None = None,
    ) -> Reply | Dispatch | SearchDispatch:
        """Handle a request: an answer to a clarification, or a new command.

        A command that cannot be served is answered at once (:meth:`_refused_before_sending`): its
        client's share of commands in flight is used up, a service it needs is known not to be
        alive, or ``pose_problem`` says why no path can start from the robot's pose.
        """
        command_id = uuid.uuid4().hex
        refused = self._refused_before_sending(command_id, text, client, now, pose_problem)
        if refused is not None:
            return refused
        clarification = self.clarifications.pop(client, None)
        if clarification is not None and clarification.expires >= now:
            chosen = interpret_choice(text, clarification.candidates, world_ids)
            if chosen is not None:
                self.log.debug(
                    "command %s from %s received: %s, choosing object %s for command %s",
                    command_id,
                    client,
                    _shown(text),
                    chosen,
                    clarification.command_id,
                )
                unavailable = self._unavailable(command_id, clarification.text, clarification.command, now)
                if unavailable is not None:
                    return unavailable
                return self._dispatch(
                    clarification.text,
                    client,
                    clarification.command,
                    now,
                    forced_goal=chosen,
                    command_id=command_id,
                )
        self.log.debug("command %s from %s received: %s", command_id, client, _shown(text))
        try:
            command = parse(text)
        except UserError as error:
            if not looks_like_a_choice(text):
                return self._answered_at_once(self.refusal(command_id, str(error), text))
            if clarification is not None and clarification.expires >= now:
                # An answer that names none of the choices leaves the question open for the next try.
                self.clarifications[client] = clarification
                count = len(clarification.candidates)
                message = (
                    f"{_shown(text.strip())} is none of the choices: answer 1 to {count} or an object id"
                )
            else:
                expired = "" if clarification is None else " (the last one expired)"
                message = NO_QUESTION.format(text=_shown(text.strip()), expired=expired)
            return self._answered_at_once(self.refusal(command_id, message, text))
        if command.action == "search" or self.settings.in_the_loop:
            unavailable = self._unavailable(command_id, text, command, now)
            if unavailable is not None:
                return unavailable
            return self._search(text, client, command, now, command_id=command_id)
        unavailable = self._unavailable(command_id, text, command, now)
        if unavailable is not None:
            return unavailable
        return self._dispatch(text, client, command, now, command_id=command_id)

    # -- failure said at once (kept apart from the replies' building) --
    def liveliness_settles_at(self, when: float) -> None:
        """Until ``when`` a missing token may only not have arrived yet (the gateway just started):
        commands wait for their deadline as before; after it, a missing token is a service not alive."""
        self._liveliness_settled = when

    def _refused_before_sending(
        self, command_id: str, text: str, client: str, now: float, pose_problem: str | None
    ) -> Reply | None:
        in_flight = sum(1 for p in self.pending.values() if p.client == client)
        in_flight += sum(1 for p in self.searches.values() if p.client == client)
        if in_flight >= self.settings.max_pending_per_client:
            self.log.warning(
                "command %s refused: %s has %d commands in flight", command_id, client, in_flight
            )
            message = (
                f"refused: {in_flight} commands of client {client[:64]!r} are still in flight, the most "
                "one client may have; wait for their answers"
            )
            return self._answered_at_once(self.refusal(command_id, message, text))
        if pose_problem is not None:
            return self._answered_at_once(self.refusal(command_id, pose_problem, text))
        return None

    def _unavailable(self, command_id: str, text: str, command: Command, now: float) -> Reply | None:
        """An ``error`` reply at once, naming them, when services the command needs are known not alive."""
        if now < self._liveliness_settled:
            return None
        in_the_loop = command.action == "search" or self.settings.in_the_loop
        needed = (EXECUTIVE_SERVICE,) if in_the_loop else COMMAND_SERVICES
        missing = list(self.not_alive())
        gone = [name for name in missing if name in needed]
        if not gone:
            return None
        names = " and ".join(gone)
        # The others gone too are named: several at once is what a cut link to the robot looks like.
        others = [name for name in missing if name not in gone]
        also = f" (also not alive: {', '.join(others)})" if others else ""
        message = (
            f"{names} {'is' if len(gone) == 1 else 'are'} not alive (no liveliness token){also}, so this "
            f"command cannot be answered; is `tbsnav up` running, and did {names} crash? (`tbsnav status`)"
        )
        reply = msgspec.structs.replace(
            self.refusal(command_id, message, text, command),
            stage=gone[0],
            missing_services=missing,
            missing_services_at_send=missing,
        )
        self.log.warning("command %s answered at once: %s", command_id, message)
        return self._answered_at_once(reply)

    def _search(
        self, text: str, client: str, command: Command, now: float, *, command_id: str
    ) -> SearchDispatch:
        alive = () if EXECUTIVE_SERVICE in self.alive else (EXECUTIVE_SERVICE,)
        self.searches[command_id] = Pending(
            command_id,
            client,
            text,
            command,
            received=now,
            deadline=now + self.settings.search_deadline_s,
            not_alive_at_send=alive,
        )
        message = messages.SearchRequest(
            stamp_ns=now_ns(),
            source=self.source,
            command_id=command_id,
            client=client,
            text=text,
            command=command,
        )
        self.log.debug("command %s: search sent to the %s", command_id, EXECUTIVE_SERVICE)
        return SearchDispatch(command_id, message)

    def on_search_result(self, message: messages.SearchResult, now: float) -> Replies:
        """The executive's answer to a search: ``ok`` with what was found (or how much was covered)."""
        pending = self.searches.pop(message.command_id, None)
        if pending is None:
            self.log.debug("ignored a search result about command %s, not in flight", message.command_id)
            return {}
        status: Literal["ok", "error"] = (
            "error" if message.ended in ("cancelled", "failed", "not found") else "ok"
        )
        self._remember(pending.command_id, status)
        goal = (
            None
            if message.found is None
            else messages.ScoredObject(message.found.id, message.found.probability)
        )
        path = messages.PathSummary(message.waypoints, message.length_m, message.length_m)
        total_ms = round((now - pending.received) * 1e3, 3)
        self.log.debug("command %s answered %s (search %s)", pending.command_id, status, message.ended)
        return {
            pending.command_id: messages.command_reply(
                self.source,
                status,
                message.message[:1].upper() + message.message[1:] + ".",
                command_id=pending.command_id,
                text=pending.text,
                command=pending.command,
                goal=goal,
                goal_distribution=[] if goal is None else [goal],
                path=path,
                timings_ms={"total": total_ms},
            )
        }

    def _answered_at_once(self, reply: messages.CommandReply) -> Reply:
        self._remember(reply.command_id, reply.status)
        self.log.debug("command %s answered %s at once", reply.command_id, reply.status)
        return Reply(reply)

    def _dispatch(
        self,
        text: str,
        client: str,
        command: Command,
        now: float,
        *,
        command_id: str,
        forced_goal: str | None = None,
    ) -> Dispatch:
        deadline = now + self.settings.deadline_s
        self.pending[command_id] = Pending(
            command_id,
            client,
            text,
            command,
            received=now,
            deadline=deadline,
            forced_goal=forced_goal,
            not_alive_at_send=tuple(self.not_alive()),
        )
        stamp = now_ns()
        message = messages.Command(
            stamp_ns=stamp,
            source=self.source,
            command_id=command_id,
            client=client,
            text=text,
            command=command,
            goal_id=forced_goal,
            deadline_ns=stamp + round(self.settings.deadline_s * 1e9),
        )
        return Dispatch(command_id, message)

    def dispatched(self, command_id: str, stamp_ns: int) -> None:
        """Record when the Command message left, for the per-stage timings."""
        pending = self.pending.get(command_id)
        if pending is None:
            return
        pending.stamps_ns["command"] = stamp_ns
        goal = f", goal forced to {pending.forced_goal}" if pending.forced_goal else ""
        self.log.debug(
            "command %s dispatched%s; not alive: %s", command_id, goal, _names(pending.not_alive_at_send)
        )

    # -- messages, in any order --
    def on_grounding(self, message: messages.Grounding, now: float, describe: Describe) -> Replies:
        """A Grounding arrived: the answer if the plan (or a planning error) is already in, or a clarify."""
        return self._arrive("grounding", message, message.stamp_ns, now, describe)

    def on_plan(self, message: messages.Plan, now: float, describe: Describe) -> Replies:
        """A Plan arrived: the ``ok`` answer once the grounding is in (it may come after the plan)."""
        return self._arrive("plan", message, message.stamp_ns, now, describe)

    def on_view(self, message: messages.View, now: float, describe: Describe) -> Replies:
        """An observe command's View arrived: it goes with the plan (in whichever order they come)."""
        return self._arrive("view", message, None, now, describe)

    def on_error(self, message: messages.ServiceError, now: float, describe: Describe) -> Replies:
        """A ServiceError: about a command in flight, it answers ``error`` (see :meth:`_settle` for when)."""
        if not message.command_id:
            return {}
        if message.service not in COMMAND_SERVICES:
            # Only the services a command goes through can fail it; another login's word about it
            # (its service taken from the key it came on) changes no answer.
            self.log.warning(
                "ignored an error about command %s from %s, which does not serve commands",
                message.command_id,
                message.service,
            )
            return {}
        return self._arrive("error", message, None, now, describe, what=f"error from {message.service}")

    def _arrive(
        self,
        slot: Literal["grounding", "plan", "view", "error"],
        message: messages.Grounding | messages.Plan | messages.View | messages.ServiceError,
        stamp_ns: int | None,
        now: float,
        describe: Describe,
        *,
        what: str | None = None,
    ) -> Replies:
        """Keep the first message of its kind about a command in flight; answer if that decides it."""
        command_id = message.command_id
        assert command_id is not None  # on_error passes only errors about a command
        what = what or slot
        pending = self.pending.get(command_id)
        if pending is None:
            status = self.answered.get(command_id)
            if status is not None:
                self.log.debug(
                    "command %s: ignored a late %s (already answered %s)", command_id, what, status
                )
            else:
                self.log.debug("ignored a %s about command %s, unknown to this gateway", what, command_id)
            return {}
        if getattr(pending, slot) is not None:
            self.log.debug("command %s: ignored a second %s", command_id, what)
            return {}
        setattr(pending, slot, message)
        if stamp_ns is not None:
            pending.stamps_ns[slot] = stamp_ns
        reply = self._settle_or_fail(pending, now, describe)
        if reply is not None:
            return {command_id: reply}
        waiting = " and ".join(pending.missing_messages()) or "the grounding to decide"
        self.log.debug("command %s: %s arrived; waiting for %s", command_id, what, waiting)
        return {}

    def _settle(self, pending: Pending, now: float, describe: Describe) -> messages.CommandReply | None:
        """The answer decided by what has arrived, or ``None`` to wait; the same in every arrival order.

        An error from grounding answers ``error`` at once (no grounding will
        come). Otherwise nothing is decided before the grounding: an ambiguous
        one answers ``clarify`` (whatever planning said about the most probable
        goal, since the person may pick another), and so does one whose goal
        rests on a name no object carries (the robot guessed which object it
        is: the person confirms, however probable the guess); a clear one (or
        one conditioned on a person's choice) answers ``ok`` with the plan, or
        ``error`` with another service's error, as soon as either is in.
        """
        error = pending.error
        if error is not None and error.service == GROUNDING_SERVICE:
            return self._finish(pending, self._error_reply(pending, error), now)
        grounding = pending.grounding
        if grounding is None:
            return None
        distribution = grounding.goal_distribution
        close = (
            len(distribution) >= 2
            and distribution[1].probability >= self.settings.clarify_ratio * distribution[0].probability
        )
        guessed = UNKNOWN_GOAL_WARNING in grounding.warnings
        if (close or guessed) and pending.forced_goal is None:
            reply = self._clarify_reply(pending, distribution, now, describe, guessed=guessed)
            return self._finish(pending, reply, now)
        if pending.plan is not None and pending.planned:
            return self._finish(pending, self._ok_reply(pending, pending.plan, describe), now)
        if error is not None:
            return self._finish(pending, self._error_reply(pending, error), now)
        return None

    # -- a failing answer never leaves a command (or the clock) stuck --
    def _settle_or_fail(
        self, pending: Pending, now: float, describe: Describe
    ) -> messages.CommandReply | None:
        """:meth:`_settle`, or, if building the answer fails (a message no check foresaw), an ``error``
        answer saying so: the command is answered and forgotten, never left for the clock to trip on."""
        try:
            return self._settle(pending, now, describe)
        except Exception as error:  # the answer's own bug: the client hears it now, the gateway serves on
            return self._failed(pending, error, now)

    def _failed(self, pending: Pending, error: Exception, now: float) -> messages.CommandReply:
        self.log.exception("command %s: building its answer failed", pending.command_id)
        message = f"the gateway could not build the answer ({type(error).__name__}: {str(error)[:200]})"
        return self._finish(pending, self._reply_bare(pending, message), now)

    def _reply_bare(self, pending: Pending, message: str) -> messages.CommandReply:
        """An ``error`` reply built from the command alone (nothing that arrived about it is trusted)."""
        return messages.CommandReply(
            stamp_ns=now_ns(),
            source=self.source,
            status="error",
            message=message,
            command_id=pending.command_id,
            text=pending.text,
            action=pending.command.action,
            mode=pending.command.mode,
        )

    # -- the clock --
    def expire(self, now: float) -> Replies:
        """``timeout`` replies (what and who was missing) past the deadline; old clarifications go."""
        replies = {}
        # Deadlines grow in insertion order (one deadline for all, a monotonic clock), so the
        # expired commands are a prefix of ``pending``.
        expired = []
        for pending in self.pending.values():
            if pending.deadline > now:
                break
            expired.append(pending)
        for pending in expired:
            try:
                replies[pending.command_id] = self._finish(pending, self._deadline_reply(pending), now)
            except Exception as error:  # one command's bad answer must not stop the clock for the others
                replies[pending.command_id] = self._failed(pending, error, now)
        executive_gone = [] if EXECUTIVE_SERVICE in self.alive else [EXECUTIVE_SERVICE]
        for search in [s for s in self.searches.values() if s.deadline <= now]:
            del self.searches[search.command_id]
            self._remember(search.command_id, "timeout")
            message = (
                f"no answer from the search within {self.settings.search_deadline_s:g} s; "
                f"not alive when sent: {_names(search.not_alive_at_send)}; "
                f"not alive at the deadline: {_names(executive_gone)}"
            )
            self.log.warning("command %s timed out: %s", search.command_id, message)
            replies[search.command_id] = messages.command_reply(
                self.source,
                "timeout",
                message,
                command_id=search.command_id,
                text=search.text,
                command=search.command,
                stage=EXECUTIVE_SERVICE,
            )
        while self.clarifications:
            client, clarification = next(iter(self.clarifications.items()))
            if clarification.expires >= now:
                break
            del self.clarifications[client]
        return replies

    def _deadline_reply(self, pending: Pending) -> messages.CommandReply:
        if pending.error is not None:
            # Another service's error about a command whose grounding never arrived.
            reply = self._error_reply(pending, pending.error)
            reply = msgspec.structs.replace(reply, message=reply.message + " (its grounding never arrived)")
            self.log.warning("command %s: %s at the deadline", pending.command_id, reply.message)
            return reply
        reply = self._timeout_reply(pending)
        self.log.warning("command %s timed out: %s", pending.command_id, reply.message)
        return reply

    def abandon(self, reason: str, now: float) -> Replies:
        """``error`` replies for every command in flight (the gateway is stopping)."""
        replies = {
            pending.command_id: self._finish(pending, self._reply(pending, "error", reason), now)
            for pending in list(self.pending.values())
        }
        for search in list(self.searches.values()):
            replies[search.command_id] = self.refusal(search.command_id, reason, search.text, search.command)
        self.searches.clear()
        return replies

    def _finish(self, pending: Pending, reply: messages.CommandReply, now: float) -> messages.CommandReply:
        self.pending.pop(pending.command_id, None)
        self._remember(pending.command_id, reply.status)
        total_ms = round((now - pending.received) * 1e3, 3)
        reply = msgspec.structs.replace(reply, timings_ms={**reply.timings_ms, "total": total_ms})
        self.log.debug("command %s answered %s in %.1f ms", pending.command_id, reply.status, total_ms)
        return reply

    def _remember(self, command_id: str, status: str) -> None:
        self.answered[command_id] = status
        while len(self.answered) > self.settings.remembered:
            self.answered.popitem(last=False)

    # -- replies --
    def _ok_reply(self, pending: Pending, plan: messages.Plan, describe: Describe) -> messages.CommandReply:
        path = messages.PathSummary(plan.waypoints, plan.length_m, plan.cost)
        grounding = pending.grounding
        assert grounding is not None
        goal = grounding.goal
        landmark = grounding.path_landmark
        others = [d for d in grounding.goal_distribution if d.id != goal.id]
        candidates = self._candidates(others, describe, first_index=2, likeliest=goal.probability)
        mode = pending.command.mode
        how = f" {mode}" if mode else ""
        via = ""
        if landmark is not None and pending.command.path_constraints is not None:
            relation = RELATION_PHRASES[pending.command.path_constraints.relation]
            via = f", {relation} object {landmark.id} (p = {landmark.probability:.2f})"
        toward = RELATION_PHRASES.get(pending.command.goal.relation, "to")
        message = (
            f"Navigating{how} {toward} {describe(goal.id)} — object {goal.id}, "
            f"p = {goal.probability:.2f}{via}: {path.length_m:.1f} m, cost {path.cost:.1f}."
        )
        view = pending.view
        if view is not None:
            message = (
                f"Observing{how} {describe(goal.id)} — object {goal.id}, p = {goal.probability:.2f}{via} — "
                f"from ({view.pose.x:.1f}, {view.pose.y:.1f}), facing {math.degrees(view.pose.yaw):.0f}°: "
                f"{view.reason}; {path.length_m:.1f} m, cost {path.cost:.1f}."
            )
        message += _notes(grounding.warnings)
        return self._reply(pending, "ok", message, path=path, candidates=candidates)

    def _clarify_reply(
        self,
        pending: Pending,
        distribution: Sequence[messages.ScoredObject],
        now: float,
        describe: Describe,
        *,
        guessed: bool = False,
    ) -> messages.CommandReply:
        candidates = self._candidates(distribution, describe)
        self.clarifications.pop(pending.client, None)
        self.clarifications[pending.client] = Clarification(
            pending.command_id,
            pending.text,
            pending.command,
            tuple(candidates),
            now + self.settings.clarify_ttl_s,
        )
        while len(self.clarifications) > self.settings.max_clarifications:
            self.clarifications.popitem(last=False)
        noun = label_words(pending.command.goal.label)
        options = "; ".join(f"{c.index}) {c.description} (p = {c.probability:.2f})" for c in candidates)
        question = (
            f"No object is known to me as a {noun}; is it one of these? "
            if guessed
            else f"Which {noun} do you mean? "
        )
        message = f"{question}{options}. Answer with a number or an object id."
        # What grounding could not read ("red" in "red car") is said before the person chooses.
        notes = (
            [w for w in pending.grounding.warnings if w != UNKNOWN_GOAL_WARNING] if pending.grounding else []
        )
        message += _notes(notes)
        return self._reply(pending, "clarify", message, candidates=candidates)

    def _error_reply(self, pending: Pending, error: messages.ServiceError) -> messages.CommandReply:
        return self._reply(pending, "error", f"{error.service}: {error.message}")

    def _timeout_reply(self, pending: Pending) -> messages.CommandReply:
        missing = pending.missing_messages()
        at_deadline = self.not_alive()
        message = (
            f"no answer within {self.settings.deadline_s:g} s: "
            f"{_WHILE_WAITING.get(tuple(missing), 'grounding and plan in, but no answer decided')}; "
            f"not alive when sent: {_names(pending.not_alive_at_send)}; "
            f"not alive at the deadline: {_names(at_deadline)}"
        )
        return self._reply(
            pending,
            "timeout",
            message,
            stage=pending.stage,
            missing_messages=missing,
            missing_services=at_deadline,
            missing_services_at_send=list(pending.not_alive_at_send),
        )

    def _candidates(
        self,
        distribution: Sequence[messages.ScoredObject],
        describe: Describe,
        first_index: int = 1,
        likeliest: float | None = None,
    ) -> list[Candidate]:
        """The plausible objects to offer: at most ``candidates``, each at least ``plausible_share`` of the
        likeliest's probability (the answer's in an ok reply, the first's in a clarify)."""
        if not distribution:
            return []
        floor = self.settings.plausible_share * (
            distribution[0].probability if likeliest is None else likeliest
        )
        chosen = [d for d in distribution[: self.settings.candidates] if d.probability >= floor]
        return [Candidate(first_index + i, d.id, d.probability, describe(d.id)) for i, d in enumerate(chosen)]

    def _reply(
        self,
        pending: Pending,
        status: Literal["ok", "clarify", "error", "timeout"],
        message: str,
        *,
        path: messages.PathSummary | None = None,
        candidates: Sequence[Candidate] = (),
        **details: Any,
    ) -> messages.CommandReply:
        grounding = pending.grounding
        stamps = pending.stamps_ns
        timings = {
            "grounding": _ms(stamps.get("grounding"), stamps.get("command")),
            "planning": _ms(stamps.get("plan"), stamps.get("grounding")),
        }
        return messages.command_reply(
            self.source,
            status,
            message,
            command_id=pending.command_id,
            text=pending.text,
            command=pending.command,
            goal=None if grounding is None else grounding.goal,
            goal_distribution=[] if grounding is None else grounding.goal_distribution,
            path_landmark=None if grounding is None else grounding.path_landmark,
            path=path,
            candidates=list(candidates),
            timings_ms={k: v for k, v in timings.items() if v is not None},
            **details,
        )

    def request_message(
        self, command_id: str, text: str, client: str, malformed: str | None = None
    ) -> messages.GatewayRequest:
        """A ``tbsnav.GatewayRequest/1``: the copy of a request as taken, with the command id it was given."""
        return messages.GatewayRequest(
            stamp_ns=now_ns(),
            source=self.source,
            command_id=command_id,
            text=text,
            client=client,
            malformed=malformed,
        )

    def refusal(
        self, command_id: str, message: str, text: str = "", command: Command | None = None
    ) -> messages.CommandReply:
        """An ``error`` reply for a request that never became a command in flight."""
        return messages.command_reply(
            self.source, "error", message, command_id=command_id, text=text, command=command
        )
