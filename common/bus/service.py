"""The ``Service`` lifecycle: declare, follow latest values, serve handlers on one worker, drain and stop."""

from __future__ import annotations

import argparse
import logging
import queue
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from functools import partial
from typing import Any, ClassVar, Self

import zenoh

import schemas
from common import codec, messages
from common.bus.endpoints import Asker, Publisher, QueryFailed, ReplyError, Responder
from common.bus.node import Node
from common.codec import MessageError
from common.fair import FairQueue
from common.keys import Keys
from common.messages import Message
from common.scene import Pose
from common.service_flags import DEFAULT_START_TIMEOUT_S, ServiceFlags
from common.system import DeclarationError, Participant, load_system
from common.world import LatestWorld, World, WorldError, pose_from_message

__all__ = [
    "DEFAULT_QUEUE_SIZE",
    "DEFAULT_START_TIMEOUT_S",
    "RawHandler",
    "RawKind",
    "Service",
    "StartError",
    "WorldAndPose",
]

DEFAULT_QUEUE_SIZE = 10_000
"""Work items a service holds before it reports itself overloaded."""

DEFAULT_PER_SHARE = 64
"""Messages one client may have waiting in a fair subscription (:meth:`Service.subscribe_fair`)."""

_IDLE_WAIT_S = 0.05
"""Longest wait of the worker loop, so that a stop request is seen promptly."""


_FOLLOW_RETRY_S = (0.05, 0.5)
"""First and longest pause between two queries for a followed key's value at start."""


class RawKind(StrEnum):
    """What a raw sample (:meth:`Service.tap`) is: a put, a delete, or a liveliness token coming or going."""

    PUT = "put"
    DELETE = "delete"
    ALIVE = "alive"
    GONE = "gone"


RawHandler = Callable[[str, bytes, RawKind], None]
"""Takes a raw sample as ``(key, payload bytes, kind)`` on Zenoh's receive thread."""


class StartError(RuntimeError):
    """A service that cannot become ready: what it waited for never arrived before its start deadline."""


@dataclass(frozen=True)
class _Work:
    run: Callable[[], None]
    what: str


@dataclass(frozen=True)
class _Follow:
    asker: Asker
    handler: Callable[[Message], None]
    key_name: str
    required: bool


@dataclass
class _Timer:
    period_s: float
    action: Callable[[], None]
    due: float


class Service(Node):
    """A long-running process on the bus, with the lifecycle of docs/bus.md.

    Subclasses set ``name``, declare their endpoints in :meth:`declare` with
    :meth:`publisher`, :meth:`subscribe`, :meth:`answer`, :meth:`asker` and
    :meth:`every`, and may override :meth:`on_start` and :meth:`on_stop`.

    Zenoh callbacks only decode, validate and enqueue; one worker thread (the
    one that calls :meth:`serve`) runs every handler in the order they were
    enqueued, so handlers need no locks. (zenoh-python runs each subscription's
    callback on a thread of its own, so messages on two different keys may be
    enqueued in another order than they arrived; on one key the order holds.)
    Malformed input is logged, counted, reported on the service's error key
    (and, for a query, answered with an error) and the service serves on.
    Start: declare everything (each validator compiled), fetch the followed
    values, run :meth:`on_start`, then declare the liveliness token, so that
    alive means ready. Stop: the token first, then the inputs, then the queue
    is drained, then :meth:`on_stop`, then the publishers.
    """

    flags: ClassVar[ServiceFlags | None] = None
    """The service's command line, from its light ``flags`` module (which names its description and
    adds its own flags) so that ``tbsnav NAME --help`` answers without loading the service; ``None``:
    the class's first docstring line and :meth:`add_arguments`."""

    follow_timeout_s: float = 1.0
    """How long one query of :meth:`start` for a followed key's latest value waits."""

    start_timeout_s: float | None = None
    """With a number, :meth:`start` insists on the value of every required followed key.

    It asks again until the value arrives, and raises :class:`StartError`
    naming the key and its answerer after this many seconds. ``None`` (the
    default of a service built in-process) asks once and starts anyway;
    :func:`service_main` sets :data:`DEFAULT_START_TIMEOUT_S` or ``--start-timeout``.
    """

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        *,
        queue_size: int = DEFAULT_QUEUE_SIZE,
        declaration: Participant | None = None,
    ) -> None:
        super().__init__(session, keys, declaration=declaration)
        self._inbox: queue.Queue[_Work] = queue.Queue(maxsize=queue_size)
        self._timers: list[_Timer] = []
        self._follows: list[_Follow] = []
        self._token: Any = None
        self._error_publisher = Publisher(session, keys.error(self.name), schemas.SERVICE_ERROR, self.name)

    # -- entry point hooks (argparse stays in service_main) --
    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        """Add the service's own command-line flags: its :attr:`flags`' when it has them; none by default."""
        if cls.flags is not None:
            cls.flags.add_arguments(parser)

    @classmethod
    def check_installed(cls) -> None:
        """Raise ``ValueError`` naming what to install when the service cannot run on this machine (an
        optional extra missing); checked after the flags, so ``--help`` and a wrong flag need nothing."""

    @classmethod
    def from_arguments(cls, session: zenoh.Session, keys: Keys, args: argparse.Namespace) -> Self:
        """Build the service from parsed flags; override when :meth:`add_arguments` adds any."""
        return cls(session, keys)

    # -- declaration helpers --
    def declare(self) -> None:
        """Declare publishers, subscribers, queryables and timers. Override."""

    def on_start(self) -> None:
        """Run after the declarations and the followed values, before the token (e.g. warm-up). Override."""

    def on_stop(self) -> None:
        """Run after the queue is drained, before publishers go. Override."""

    @property
    def exit_status(self) -> int:
        """The process's status after a clean stop: 0, unless the service knows its work is incomplete
        (the recorder, when it had to drop samples). Override."""
        return 0

    def subscribe(self, key_name: str, handler: Callable[..., None], *, with_key: bool = False) -> None:
        """Subscribe a declared key: each valid message (a record of the key's schema) goes to ``handler``
        on the worker; with ``with_key`` as ``handler(message, key)``, the key it came on (who sent it,
        on a wildcard key: see :meth:`common.bus.node.Node.listen`)."""
        what, key = f"{key_name} message", self.keys.by_name(key_name)

        def take(message: Message, received: str | None = None) -> None:
            run = partial(handler, message, received) if with_key else partial(handler, message)
            self._enqueue(_Work(run, what), received or key)

        def refuse(received: str, error: MessageError) -> None:
            self._enqueue(_Work(partial(self._malformed, received, error), "malformed"), received)

        self.listen(key_name, take, refuse, with_key=with_key)

    def subscribe_fair(
        self,
        key_name: str,
        handler: Callable[[Any], None],
        share: Callable[[Any], str],
        *,
        per_share: int = DEFAULT_PER_SHARE,
    ) -> None:
        """:meth:`subscribe`, with the messages taken in fair turns: each is queued under
        ``share(message)`` (the client it serves) and the worker takes the shares in turn
        (:class:`common.fair.FairQueue`), so one client's flood delays another's message by one of
        its own at most. A share with ``per_share`` messages waiting has the next refused as
        ``overloaded``, said on the error key with the message's command id."""
        what, key = f"{key_name} message", self.keys.by_name(key_name)
        turns: FairQueue[Any] = FairQueue(per_share)

        def take_in_turn() -> None:
            message = turns.pop()
            if message is not None:
                handler(message)

        def take(message: Message) -> None:
            owner = share(message)
            if not turns.push(owner, message):
                self.stats["overloaded"] += 1
                text = (
                    f"{per_share} {key_name} messages of {owner[:64]!r} are waiting already, the most one "
                    "client may have; this one is dropped"
                )
                self.report("overloaded", text, key=key, command_id=getattr(message, "command_id", None))
                return
            self._enqueue(_Work(take_in_turn, what), key)

        def refuse(received: str, error: MessageError) -> None:
            self._enqueue(_Work(partial(self._malformed, received, error), "malformed"), received)

        self.listen(key_name, take, refuse)

    def tap(
        self,
        key_name: str,
        handler: RawHandler,
        *,
        expression: str | None = None,
        liveliness: bool = False,
    ) -> None:
        """Take every sample of a raw subscription (declared without a schema) as bytes, unchecked.

        Unlike :meth:`subscribe`, ``handler(key, payload, kind)`` runs on
        Zenoh's receive thread, not the worker, with nothing decoded: it must
        only hand the sample on (to a bounded queue) at once, or delivery
        stalls. ``expression``, a key expression of the user's (the
        recorder's ``--keys``), replaces the declared key's. With
        ``liveliness``, tokens appearing and going under it are taken too
        (``ALIVE`` and ``GONE``, empty payloads; those present at once as ``ALIVE``), which the service
        must declare as watching ``key_name`` too.
        """
        endpoint, key = self._endpoint("subscribes", key_name)
        if not endpoint.raw:
            raise DeclarationError(f"{self.name}: subscribes {key_name} as {endpoint.schema}: subscribe() it")
        if liveliness:
            self._endpoint("watches", key_name)
        chosen = zenoh.KeyExpr.autocanonize(expression or key)
        put = zenoh.SampleKind.PUT

        def on_sample(sample: zenoh.Sample) -> None:
            kind = RawKind.PUT if sample.kind == put else RawKind.DELETE
            handler(str(sample.key_expr), sample.payload.to_bytes(), kind)

        self._inputs.append(self.session.declare_subscriber(chosen, on_sample))
        if liveliness:

            def on_token(sample: zenoh.Sample) -> None:
                handler(str(sample.key_expr), b"", RawKind.ALIVE if sample.kind == put else RawKind.GONE)

            self._inputs.append(self.session.liveliness().declare_subscriber(chosen, on_token, history=True))

    def answer(
        self,
        key_name: str,
        handler: Callable[[Any, Responder], Message | None],
        *,
        envelope: bool = True,
        on_malformed: Callable[[MessageError], Message] | None = None,
        copy_replies: str | None = None,
    ) -> None:
        """Answer queries on a declared key.

        ``handler(request, responder)`` runs on the worker with the decoded
        request record (``None`` for a bare query) and returns the reply
        record, or ``None`` after keeping ``responder`` to reply later. Raising
        :class:`ReplyError` answers with that error. A malformed request gets
        ``on_malformed(error)`` as a normal reply when given, else an error reply.
        ``envelope=False`` accepts requests without the envelope fields (the gateway's).
        ``copy_replies`` names a declared publication of the reply's schema on
        which every reply is published too, byte for byte: queries are
        invisible to subscribers, and a recording should hold the conversation.
        """
        endpoint, key = self._endpoint("answers", key_name)
        reply_schema = endpoint.reply
        if reply_schema is None:
            raise DeclarationError(f"{self.name}: answers {key_name} without a reply schema")
        request_record = None if endpoint.request is None else messages.record_type(endpoint.request)
        copy = None
        if copy_replies is not None:
            copies = self.publisher(copy_replies)
            if copies.schema != reply_schema:
                raise DeclarationError(
                    f"{self.name}: replies on {key_name} are {reply_schema}, "
                    f"but {copy_replies} carries {copies.schema}"
                )
            copy = copies.put_encoded

        def on_query(query: zenoh.Query) -> None:
            responder = Responder(query, reply_schema, self.error_payload, copy)
            received = str(query.key_expr)
            request: Message | None = None
            if request_record is not None:
                payload = query.payload.to_bytes() if query.payload is not None else b""
                try:
                    request = codec.decode(payload, request_record, envelope=envelope)
                except MessageError as error:
                    work = _Work(
                        partial(self._malformed_query, received, error, responder, on_malformed),
                        "malformed query",
                    )
                    self._enqueue(work, received, responder)
                    return
            work = _Work(partial(self._answer, handler, request, responder, received), f"{key_name} query")
            self._enqueue(work, received, responder)

        self._inputs.append(self.session.declare_queryable(key, on_query))

    def follow(self, key_name: str, handler: Callable[[Any], None], *, required: bool = True) -> None:
        """Subscribe a latest-value topic (the world, the pose) and fetch its current value at start.

        Once everything is declared, :meth:`start` asks the key's answerer for
        the latest message (the declaration must list the key under ``asks``)
        and hands it to ``handler``, so a late-joining service needs no
        republish. A ``required`` value (the default: a service that follows
        a key cannot answer without it) is asked for until it arrives when the
        service has a :attr:`start_timeout_s`, so that its token means it has
        it; otherwise, or when not required, the service starts after one
        unanswered query and waits for the next message.
        """
        self.subscribe(key_name, handler)
        self._follows.append(_Follow(self.asker(key_name), handler, key_name, required))

    def watch_liveliness(self, handler: Callable[[str, bool], None]) -> None:
        """Follow the robot's liveliness tokens: ``handler(service, alive)`` runs on the worker.

        Tokens already present are reported at once (``alive=True``).
        """

        def on_change(service: str, alive: bool) -> None:
            work = _Work(partial(handler, service, alive), "liveliness change")
            self._enqueue(work, self.keys.alive(service))

        self.listen_liveliness(on_change)

    def hand_on(self, run: Callable[[], None], what: str, received: str) -> None:
        """Queue work from outside the bus (a ROS callback, another thread) to run on the worker, in order.

        ``what`` and ``received`` (where it came from) name it if the queue is full.
        """
        self._enqueue(_Work(run, what), received)

    def every(self, period_s: float, action: Callable[[], None]) -> None:
        """Run ``action`` on the worker every ``period_s`` seconds."""
        self._timers.append(_Timer(period_s, action, time.monotonic() + period_s))

    def report(
        self,
        reason: str,
        message: str,
        *,
        key: str | None = None,
        command_id: str | None = None,
        level: int = logging.WARNING,
    ) -> bytes:
        """Publish a ServiceError on this service's error key (and log it at ``level``); returns the
        payload sent."""
        self.log.log(level, "%s: %s%s", reason, message, f" (command {command_id})" if command_id else "")
        payload = self.error_payload(reason, message, key, command_id)
        self._error_publisher.put_encoded(payload)
        return payload

    def expired(self, deadline_ns: int | None, what: str) -> bool:
        """Whether the asker of some work has given up on it (its ``deadline_ns`` passed): such work is
        dropped, counted as ``expired`` and logged as ``what`` dropped."""
        if deadline_ns is None:
            return False
        late_ns = codec.now_ns() - deadline_ns
        if late_ns <= 0:
            return False
        self.stats["expired"] += 1
        self.log.info("%s dropped: its deadline passed %.0f ms ago", what, late_ns / 1e6)
        return True

    # -- internals --
    def _enqueue(self, work: _Work, received: str, responder: Responder | None = None) -> None:
        try:
            self._inbox.put_nowait(work)
        except queue.Full:
            # Called on Zenoh's thread: say so at once rather than stall delivery.
            self.stats["overloaded"] += 1
            text = f"queue of {self._inbox.maxsize} items full; dropped {work.what} from {received}"
            payload = self.report("overloaded", text, key=received)
            if responder is not None:
                responder.fail_with(payload)

    def _malformed(self, key: str, error: MessageError) -> bytes:
        self.stats["malformed"] += 1
        return self.report("malformed", str(error), key=key)

    def _malformed_query(
        self,
        key: str,
        error: MessageError,
        responder: Responder,
        on_malformed: Callable[[MessageError], Message] | None,
    ) -> None:
        payload = self._malformed(key, error)
        if on_malformed is not None:
            responder.reply(on_malformed(error))
        else:
            responder.fail_with(payload)

    def _answer(
        self,
        handler: Callable[[Any, Responder], Message | None],
        request: Message | None,
        responder: Responder,
        key: str,
    ) -> None:
        try:
            reply = handler(request, responder)
        except ReplyError as error:
            responder.fail_with(
                self.report(error.reason, error.message, key=key, command_id=error.command_id)
            )
            return
        except Exception as error:  # a handler's bug: answer at once, not at the asker's timeout
            self.stats["failed"] += 1
            self.log.error("query on %s failed:\n%s", key, traceback.format_exc())
            text = f"query failed: {type(error).__name__}: {error}"
            responder.fail_with(self.report("internal", text, key=key))
            return
        if reply is not None:
            responder.reply(reply)

    def _run(self, work: _Work) -> None:
        try:
            work.run()
            self.stats["handled"] += 1
        except Exception as error:  # a handler's bug must not end the service
            self.stats["failed"] += 1
            self.log.error("%s failed:\n%s", work.what, traceback.format_exc())
            self.report("internal", f"{work.what} failed: {type(error).__name__}: {error}")

    def _run_due_timers(self) -> float:
        now = time.monotonic()
        for timer in self._timers:
            if timer.due <= now:
                self._run(_Work(timer.action, "timer"))
                timer.due = max(timer.due + timer.period_s, now)
        upcoming = min((t.due for t in self._timers), default=now + _IDLE_WAIT_S)
        return max(0.0, min(upcoming - time.monotonic(), _IDLE_WAIT_S))

    # -- lifecycle --
    def start(self) -> None:
        """Declare everything, fetch what is followed, run :meth:`on_start`, then declare the token.

        Raises :class:`StartError` when a required followed value does not
        arrive within :attr:`start_timeout_s`.
        """
        self.declare()
        deadline = None if self.start_timeout_s is None else time.monotonic() + self.start_timeout_s
        for follow in self._follows:
            self._fetch(follow, deadline if follow.required else None)
        self.on_start()
        self._token = self.session.liveliness().declare_token(self.keys.alive(self.name))
        self.log.info("alive as %s", self.keys.alive(self.name))

    def _fetch(self, follow: _Follow, deadline: float | None) -> None:
        pause, longest = _FOLLOW_RETRY_S
        while True:
            timeout = self.follow_timeout_s
            if deadline is not None:
                timeout = max(0.01, min(timeout, deadline - time.monotonic()))
            try:
                message = follow.asker.ask(timeout=timeout)
            except QueryFailed as error:
                if deadline is None:
                    self.log.info(
                        "no answer on %s at start (%s); waiting for a message", error.key, error.reason
                    )
                    return
                if time.monotonic() >= deadline:
                    raise StartError(self._never_arrived(follow, error)) from None
                # Nobody answers yet (perception still starting): ask again soon, within the deadline.
                time.sleep(min(pause, max(0.0, deadline - time.monotonic())))
                pause = min(pause * 2, longest)
                continue
            follow.handler(message)
            return

    def _never_arrived(self, follow: _Follow, error: QueryFailed) -> str:
        services = load_system().services
        answerers = [s.name for s in services if any(e.key == follow.key_name for e in s.answers)]
        who = f"is {' or '.join(answerers)} running?" if answerers else "nothing is declared to answer it"
        what = follow.asker.reply.removeprefix("tbsnav.").split("/")[0]
        return (
            f"gave up after {self.start_timeout_s:g} s waiting for the latest {what} on {follow.asker.key} "
            f"(last try: {error.reason.replace('_', ' ')}); {who}"
        )

    def serve(self, stop: threading.Event) -> None:
        """Run handlers and timers on this thread until ``stop`` is set."""
        while not stop.is_set():
            wait = self._run_due_timers()
            try:
                work = self._inbox.get(timeout=wait)
            except queue.Empty:
                continue
            self._run(work)

    def stop(self) -> None:
        """Token first, then inputs, then drain the queue, then :meth:`on_stop`, then publishers."""
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        for endpoint in reversed(self._inputs):
            endpoint.undeclare()
        self._inputs.clear()
        drained = 0
        while True:
            try:
                work = self._inbox.get_nowait()
            except queue.Empty:
                break
            self._run(work)
            drained += 1
        self.on_stop()
        self.close()
        self._error_publisher.undeclare()
        self.log.info("stopped after draining %d queued items (%s)", drained, dict(self.stats))


class WorldAndPose:
    """The latest good world and robot pose a service follows: perception's ``world`` and ``pose``.

    Made in the service's :meth:`Service.declare`: both keys are followed (the
    latest values fetched at start), and a world is loaded only when its
    content changed (:class:`~common.world.LatestWorld`). The loader's
    warnings go to the service's log; a world it refuses is reported as
    ``malformed`` and the last good one stays. ``on_new_world(world)`` runs
    on the worker for every new world (to prepare caches, to replan).
    """

    def __init__(self, service: Service, on_new_world: Callable[[World], None] | None = None) -> None:
        self._service = service
        self._on_new_world = on_new_world
        self._latest = LatestWorld()
        self.pose: Pose | None = None
        """The robot's latest pose (``None`` before the first)."""
        service.follow("world", self._take_world)
        service.follow("pose", self._take_pose)

    @property
    def world(self) -> World | None:
        """The last good world (``None`` before the first)."""
        return self._latest.world

    def _take_world(self, message: messages.WorldModel) -> None:
        service = self._service
        try:
            changed = self._latest.update(message)
        except WorldError as error:
            text = f"world model refused, the last good one kept: {error}"
            service.report("malformed", text, key=service.keys.world)
            return
        world = self._latest.world
        if not changed or world is None:
            return
        for warning in world.warnings:
            service.log.warning("world %d: %s", world.seq, warning)
        if self._on_new_world is not None:
            self._on_new_world(world)

    def _take_pose(self, message: messages.RobotPose) -> None:
        self.pose = pose_from_message(message)
