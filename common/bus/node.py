"""A participant of the system (service or client) whose endpoints are checked against deploy/system.toml."""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable
from typing import Any, ClassVar

import msgspec
import zenoh

from common import codec, messages
from common.bus.endpoints import Asker, Publisher, QueryFailed
from common.codec import MessageError
from common.keys import Keys
from common.messages import Message
from common.system import DeclarationError, Endpoint, Participant, load_system
from common.tbs import is_search
from common.zenoh_flags import DEFAULT_SEARCH_TIMEOUT_S

__all__ = ["DEFAULT_SEARCH_TIMEOUT_S", "Node"]


class Node:
    """A participant of the system (service or client) with endpoints checked against deploy/system.toml."""

    name: ClassVar[str] = "node"

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        name: str | None = None,
        *,
        declaration: Participant | None = None,
        via: str | None = None,
    ) -> None:
        self.via = via
        """The router this node reaches the system through, in words, for the errors it makes itself."""
        if name is not None:
            self.name = name
        elif declaration is not None:
            self.name = declaration.name
        self.session = session
        self.keys = keys
        self.declaration: Participant = declaration or load_system().service(self.name)
        self.log = logging.getLogger(f"tbsnav.{self.name}")
        self.stats: Counter[str] = Counter()
        # What this node has declared, as (kind, key name); tests check it against deploy/system.toml.
        self.declared: set[tuple[str, str]] = set()
        self._publishers: list[Publisher] = []
        self._inputs: list[Any] = []
        self._gateway: Asker | None = None
        self._stop_publisher: Publisher | None = None

    def _endpoint(self, kind: str, key_name: str) -> tuple[Endpoint, str]:
        endpoint = self.declaration.find(kind, key_name)
        self.declared.add((kind, key_name))
        for schema in (endpoint.schema, endpoint.request, endpoint.reply):
            if schema is not None:
                messages.record_type(schema)  # a declared schema without a record fails here, at once
        return endpoint, self.keys.by_name(key_name)

    def publisher(self, key_name: str) -> Publisher:
        """A publisher on a declared key (a ``Keys`` member name such as ``"world"``)."""
        endpoint, key = self._endpoint("publishes", key_name)
        if endpoint.schema is None:
            raise DeclarationError(f"{self.name}: publishes {key_name} without a schema")
        publisher = Publisher(self.session, key, endpoint.schema, self.name)
        self._publishers.append(publisher)
        return publisher

    def asker(self, key_name: str) -> Asker:
        """A query sender on a declared key."""
        endpoint, key = self._endpoint("asks", key_name)
        if endpoint.reply is None:
            raise DeclarationError(f"{self.name}: asks {key_name} without a reply schema")
        return Asker(self.session, key, endpoint.request, endpoint.reply, self.name)

    def send_command(
        self,
        text: str,
        client: str,
        timeout: float,
        *,
        search_timeout: float | None = None,
        search: bool | None = None,
    ) -> messages.CommandReply:
        """Send TBS text to the gateway as ``client`` (whose dialogue it continues) and return its reply.

        A search waits ``search_timeout`` seconds when one is given (its
        answer comes when the search ends), anything else ``timeout``.
        ``search`` says whether the text is one, when the caller has already
        read it; otherwise it is read here (:func:`common.tbs.is_search`).
        The node must declare asking ``gateway_command``. A reply that did not
        come from the gateway is an ``error`` reply made here, whose
        ``source`` is this node's name: a request that could not be sent (a
        text over the request's length limit), a gateway that is not
        reachable (the query ended unanswered at once: no gateway, or no
        router; the message names :attr:`via`), one that did not
        answer within ``timeout`` seconds, or an unusable answer.
        """
        if self._gateway is None:
            self._gateway = self.asker("gateway_command")
        if search_timeout is not None and (is_search(text) if search is None else search):
            timeout = search_timeout
        request = messages.CommandRequest(stamp_ns=codec.now_ns(), source=self.name, text=text, client=client)
        try:
            reply = self._gateway.ask(request, timeout=timeout)
        except MessageError as error:
            return self._failure(f"not sent: {error}", text)
        except QueryFailed as error:
            return self._failure(_gateway_failure(error, timeout, self.via, router=self._has_router()), text)
        assert isinstance(reply, messages.CommandReply)  # the asker decodes only that
        return reply

    def _has_router(self) -> bool:
        """Whether this session is connected to a router now (which the chat's errors name apart)."""
        try:
            return any(True for _ in self.session.info.routers_zid())
        except Exception:  # a closed session: no router either way
            return False

    def declare_stop(self) -> None:
        """Declare the publisher of :meth:`stop_robot` now (a node declares everything when it starts)."""
        if self._stop_publisher is None:
            self._stop_publisher = self.publisher("stop")

    def stop_robot(self, client: str, *, home: bool = False) -> None:
        """Publish a Stop as ``client``: the running search is cancelled (its answer says what it covered)
        and the robot stops (then, with ``home``, drives back to its start). The node must declare
        publishing ``stop``."""
        self.declare_stop()
        assert self._stop_publisher is not None
        self._stop_publisher.put(
            messages.Stop(stamp_ns=codec.now_ns(), source=self.name, client=client, home=home)
        )

    def _failure(self, message: str, text: str) -> messages.CommandReply:
        return messages.command_reply(self.name, "error", message, text=text)

    def listen(
        self,
        key_name: str,
        on_message: Callable[[Any], None],
        on_malformed: Callable[[str, MessageError], None] | None = None,
        *,
        with_key: bool = False,
    ) -> None:
        """Subscribe a declared key; runs on Zenoh's receive thread, so both handlers must only hand on.

        With ``with_key``, ``on_message(message, key)`` gets the key the sample came on as well: of a
        wildcard subscription (every service's errors) the key, which access control ties to the
        logins that may publish there, is who sent it.

        Each valid message (a record of the key's schema) goes to
        ``on_message``; a payload that does not decode goes to
        ``on_malformed(key, error)``, or is logged and counted as
        ``malformed`` when there is none. A service's handlers run on its
        worker instead (:meth:`common.bus.Service.subscribe`).
        """
        endpoint, key = self._endpoint("subscribes", key_name)
        if endpoint.schema is None:
            raise DeclarationError(f"{self.name}: subscribes {key_name} raw (no schema); take it with tap()")
        record = messages.record_type(endpoint.schema)

        def refused(received: str, error: MessageError) -> None:
            self.stats["malformed"] += 1
            self.log.warning("malformed message on %s: %s", received, error)

        malformed = on_malformed or refused

        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind != zenoh.SampleKind.PUT:
                return
            try:
                message: Message = codec.decode(sample.payload.to_bytes(), record)
            except MessageError as error:
                malformed(str(sample.key_expr), error)
                return
            if with_key:
                on_message(message, str(sample.key_expr))
            else:
                on_message(message)

        self._inputs.append(self.session.declare_subscriber(key, on_sample))

    def attributed(self, error: messages.ServiceError, key: str) -> messages.ServiceError:
        """A ServiceError with its ``service`` set from the error key it came on, never the sender's word.

        Access control lets each login publish on its own service's error key only, so the key says
        who reports; a ``service`` field naming another is forgery (or a bug), logged and overruled.
        """
        try:
            origin = self.keys.service_from_error(key)
        except ValueError:
            origin = f"unknown sender on {key}"
        if error.service != origin:
            self.stats["misattributed"] += 1
            self.log.warning(
                "an error on %s says it is from %r; taken as %s's", key, error.service[:64], origin
            )
            error = msgspec.structs.replace(error, service=origin)
        return error

    def listen_liveliness(self, on_change: Callable[[str, bool], None]) -> None:
        """Follow the robot's liveliness tokens: ``on_change(service, alive)`` on Zenoh's receive thread
        (it must only hand on); tokens already present are reported at once as alive. The node must
        declare watching ``alive_all``."""
        _, key = self._endpoint("watches", "alive_all")

        def on_token(sample: zenoh.Sample) -> None:
            try:
                service = self.keys.service_from_alive(str(sample.key_expr))
            except ValueError:
                return
            on_change(service, sample.kind == zenoh.SampleKind.PUT)

        self._inputs.append(self.session.liveliness().declare_subscriber(key, on_token, history=True))

    def error_payload(
        self, reason: str, message: str, key: str | None, command_id: str | None = None
    ) -> bytes:
        """A ServiceError message from this node, counted."""
        self.stats["errors"] += 1
        return codec.encode(
            messages.ServiceError(
                stamp_ns=codec.now_ns(),
                source=self.name,
                service=self.name,
                reason=reason,  # type: ignore[arg-type]
                message=message[:10000],
                key=key,
                command_id=command_id,
                count=self.stats["errors"],
            )
        )

    def close(self) -> None:
        """Undeclare this node's subscriptions, then its publishers."""
        for endpoint in reversed(self._inputs):
            endpoint.undeclare()
        self._inputs.clear()
        for publisher in self._publishers:
            publisher.undeclare()
        self._publishers.clear()
        self._stop_publisher = None


def _gateway_failure(error: QueryFailed, timeout: float, via: str | None, *, router: bool) -> str:
    """Words for a query to the gateway that failed; ``router``: whether this session still has a router."""
    where = via or "no router configured"
    if error.reason == "unreachable":
        if router:
            return (
                f"the gateway is not reachable ({where}): the router is there, but no gateway answers "
                f"{error.key}. Is the gateway running (`tbsnav status`), or did it crash?"
            )
        return (
            f"the gateway is not reachable ({where}): no router there, the connection to it is lost. "
            "Is `tbsnav up` running?"
        )
    if error.reason == "no_reply":
        return f"the gateway did not answer within {timeout:g} s ({where}, {error.key})"
    return f"no usable answer from the gateway: {error}"
