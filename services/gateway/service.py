"""The gateway service: answers TBS text queries (C4) by driving grounding and planning over the bus."""

from __future__ import annotations

import argparse
import sys
import time
import uuid
from collections import deque
from typing import Self

import zenoh

from common import messages
from common.bus import Responder, Service, WorldAndPose, service_main
from common.codec import MessageError
from common.keys import Keys
from common.labels import label_words
from common.scene import Pose, SceneObject
from common.system import load_system
from common.world import World, obstacle_at
from services.gateway.dialogue import (
    Conversation,
    ConversationSettings,
    Dispatch,
    SearchDispatch,
    describe_object,
)
from services.gateway.flags import FLAGS

__all__ = ["GatewayService", "main"]

_TICK_S = 0.02

_LIVELINESS_SETTLE_S = 1.0
"""Seconds after start before a missing liveliness token means a service that is not alive."""


class GatewayService(Service):
    """Answer TBS commands from chat clients: parse, publish, collect grounding and plan (or a search's
    result from the executive), reply."""

    flags = FLAGS

    name = "gateway"

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        settings: ConversationSettings | None = None,
        *,
        delay_grounding_s: float = 0.0,
    ) -> None:
        super().__init__(session, keys)
        needed = [s.name for s in load_system().required if s.name != self.name]
        self.conversation = Conversation(settings, services=needed, log=self.log, source=self.name)
        self.responders: dict[str, Responder] = {}
        self.delay_grounding_s = delay_grounding_s
        self._delayed_groundings: deque[tuple[float, messages.Grounding]] = deque()
        self._descriptions: dict[str, str] = {}
        self._described_in: tuple[World, Pose] | None = None
        self._pose_checked: tuple[tuple[object, float, float], SceneObject | None] | None = None

    @classmethod
    def from_arguments(cls, session: zenoh.Session, keys: Keys, args: argparse.Namespace) -> Self:
        if args.deadline <= 0 or args.search_deadline <= 0 or args.clarify_ratio <= 0 or args.candidates < 1:
            raise ValueError(
                "--deadline, --search-deadline and --clarify-ratio must be positive "
                "and --candidates at least 1"
            )
        if args.debug_delay_grounding < 0:
            raise ValueError("--debug-delay-grounding must not be negative")
        settings = ConversationSettings(
            deadline_s=args.deadline,
            search_deadline_s=args.search_deadline,
            clarify_ratio=args.clarify_ratio,
            candidates=args.candidates,
            in_the_loop=args.in_the_loop,
        )
        return cls(session, keys, settings, delay_grounding_s=args.debug_delay_grounding)

    def declare(self) -> None:
        self.commands = self.publisher("command")
        self.search_requests = self.publisher("search")
        self.requests = self.publisher("gateway_request")
        self.latest = WorldAndPose(self)
        self.subscribe("grounding", self.on_grounding)
        self.subscribe("plan", self.on_plan)
        self.subscribe("view", self.on_view)
        self.subscribe("search_result", self.on_search_result)
        self.subscribe("error_all", self.on_error, with_key=True)
        self.watch_liveliness(self.on_liveliness)
        self.answer(
            "gateway_command",
            self.on_request,
            envelope=False,
            on_malformed=self.malformed_reply,
            copy_replies="gateway_reply",
        )
        self.every(_TICK_S, self.on_tick)

    def on_start(self) -> None:
        # The tokens present at start arrive soon after the watch is declared; until then a missing
        # one is no news, and a command waits for its deadline rather than being refused.
        self.conversation.liveliness_settles_at(time.monotonic() + _LIVELINESS_SETTLE_S)

    def on_stop(self) -> None:
        self._send(self.conversation.abandon("the gateway is shutting down", time.monotonic()))

    # -- inputs --
    def on_liveliness(self, service: str, alive: bool) -> None:
        self._send(self.conversation.liveliness(service, alive))

    def on_request(
        self, request: messages.CommandRequest, responder: Responder
    ) -> messages.CommandReply | None:
        world_ids = self.latest.world.ids if self.latest.world is not None else []
        text, client = request.text, request.client
        now = time.monotonic()
        outcome = self.conversation.receive(text, client, now, world_ids, pose_problem=self.pose_problem())
        sent = isinstance(outcome, Dispatch | SearchDispatch)
        command_id = outcome.command_id if sent else outcome.message.command_id
        self.requests.put(self.conversation.request_message(command_id, text, client))
        if isinstance(outcome, SearchDispatch):
            self.responders[outcome.command_id] = responder
            self.search_requests.put(outcome.message)
            return None
        if not isinstance(outcome, Dispatch):
            return outcome.message
        self.responders[outcome.command_id] = responder
        self.conversation.dispatched(outcome.command_id, self.commands.put(outcome.message))
        return None

    def on_grounding(self, message: messages.Grounding) -> None:
        if self.delay_grounding_s > 0:
            self.log.debug(
                "command %s: grounding held %g s (--debug-delay-grounding)",
                message.command_id,
                self.delay_grounding_s,
            )
            self._delayed_groundings.append((time.monotonic() + self.delay_grounding_s, message))
            return
        self._ground(message)

    def _ground(self, message: messages.Grounding) -> None:
        self._send(self.conversation.on_grounding(message, time.monotonic(), self.describe))

    def on_plan(self, message: messages.Plan) -> None:
        self._send(self.conversation.on_plan(message, time.monotonic(), self.describe))

    def on_view(self, message: messages.View) -> None:
        self._send(self.conversation.on_view(message, time.monotonic(), self.describe))

    def on_search_result(self, message: messages.SearchResult) -> None:
        self._send(self.conversation.on_search_result(message, time.monotonic()))

    def on_error(self, message: messages.ServiceError, key: str) -> None:
        attributed = self.attributed(message, key)
        self._send(self.conversation.on_error(attributed, time.monotonic(), self.describe))

    def on_tick(self) -> None:
        now = time.monotonic()
        while self._delayed_groundings and self._delayed_groundings[0][0] <= now:
            self._ground(self._delayed_groundings.popleft()[1])
        self._send(self.conversation.expire(time.monotonic()))

    def malformed_reply(self, error: MessageError) -> messages.CommandReply:
        """The CommandReply for a request that is not ``{"text": str, "client": str}``."""
        message = f"malformed request ({error}); send a msgpack map {{'text': str, 'client': str}}"
        command_id = uuid.uuid4().hex
        copy = self.conversation.request_message(command_id, "", "", malformed=str(error)[:10000])
        self.requests.put(copy)
        return self.conversation.refusal(command_id, message)

    def pose_problem(self) -> str | None:
        """Why no path can start from the robot's latest pose (inside an obstacle), or ``None``."""
        world, pose = self.latest.world, self.latest.pose
        if world is None or pose is None:
            return None
        checked = (world, pose.x, pose.y)
        if self._pose_checked is None or self._pose_checked[0] != checked:
            # Once per world and pose: a thousand footprints are not tested again for every command.
            self._pose_checked = (checked, obstacle_at(world, pose.x, pose.y))
        inside = self._pose_checked[1]
        if inside is None:
            return None
        what = label_words(inside.most_likely_label())
        return (
            f"the robot's pose ({pose.x:.1f}, {pose.y:.1f}) is inside {what} {inside.id}: no path can start "
            "there; place the robot outside it (pose/set) first"
        )

    # -- outputs --
    def describe(self, object_id: str) -> str:
        """Words for an object, from the latest world and pose (kept until either changes: the same
        candidates come back command after command, and each description reads the whole world)."""
        world, pose = self.latest.world, self.latest.pose
        if world is None or pose is None:
            return f"object {object_id}"
        described_in = self._described_in
        if described_in is None or described_in[0] is not world or described_in[1] != pose:
            self._described_in = (world, pose)  # held, so its id is not another world's
            self._descriptions.clear()
        words = self._descriptions.get(object_id)
        if words is None:
            try:
                words = describe_object(world, pose, object_id)
            except Exception:  # words are a courtesy: a describer's failure must not cost the answer
                self.log.exception("describing object %s failed", object_id)
                words = f"object {object_id}"
            self._descriptions[object_id] = words
        return words

    def _send(self, replies: dict[str, messages.CommandReply]) -> None:
        for command_id, reply in replies.items():
            responder = self.responders.pop(command_id, None)
            if responder is None:
                self.log.warning("command %s: answered %s; its query is gone", command_id, reply.status)
                continue
            responder.reply(reply)


def main(argv: list[str] | None = None) -> int:
    """``tbsnav gateway``: run the gateway service."""
    return service_main(GatewayService, argv)


if __name__ == "__main__":
    sys.exit(main())
