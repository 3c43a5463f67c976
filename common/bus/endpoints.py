"""Typed endpoints of the bus: a publisher, a query sender and a query's reply side, each for one record."""

from __future__ import annotations

import time
from collections.abc import Callable

import zenoh

from common import codec, messages
from common.codec import MessageError
from common.messages import Message

__all__ = ["Asker", "ErrorPayload", "Publisher", "QueryFailed", "ReplyError", "Responder"]

ErrorPayload = Callable[[str, str, str | None, str | None], bytes]
"""Makes an encoded ServiceError of (reason, message, key, command id), as ``Node.error_payload`` does."""


def _check_record(record: Message, expected: type[Message], where: str) -> None:
    # A programming error: the declaration of deploy/system.toml says what travels on this key.
    if type(record) is not expected:
        raise MessageError(
            "unexpected_schema",
            f"{where} carries {messages.schema_of(expected)}, not {messages.schema_of(record)}",
            messages.schema_of(record),
        )


class QueryFailed(RuntimeError):
    """A query without a usable answer: ``reason`` is ``unreachable`` (nobody to ask: no answerer, or no
    router; Zenoh ends such a query at once, with no reply at all), ``no_reply`` (an answerer that did not
    answer in time), ``error`` or ``malformed``."""

    def __init__(self, key: str, reason: str, message: str) -> None:
        self.key = key
        self.reason = reason
        super().__init__(f"{key}: {message}")


class ReplyError(Exception):
    """Raised by an answer handler to refuse a request; sent back as a ServiceError reply.

    ``reason`` is one of the ServiceError reasons (``no_world``, ``no_path``, ...).
    """

    def __init__(self, reason: str, message: str, command_id: str | None = None) -> None:
        self.reason = reason
        self.message = message
        self.command_id = command_id
        super().__init__(message)


class Publisher:
    """Publishes one record type on one key (each message decoded again before it leaves only when
    :data:`common.codec.CHECK_SENT`: the receivers validate it)."""

    def __init__(self, session: zenoh.Session, key: str, schema: str, source: str) -> None:
        self.key = key
        self.schema = schema
        self.record = messages.record_type(schema)
        self.source = source
        self._publisher = session.declare_publisher(key)

    def put(self, message: Message) -> int:
        """Encode and publish a message of this publisher's record type; returns its ``stamp_ns``.

        Raises :class:`~common.codec.MessageError` for a message of another
        type, or (with :data:`common.codec.CHECK_SENT`) one that does not
        validate: both programming errors.
        """
        _check_record(message, self.record, self.key)
        self._publisher.put(codec.encode(message))
        return message.stamp_ns  # type: ignore[attr-defined]

    @property
    def matched(self) -> bool:
        """Whether some subscriber currently matches this publisher's key."""
        return self._publisher.matching_status.matching

    def put_encoded(self, payload: bytes) -> None:
        """Publish a payload already encoded by :func:`common.codec.encode`."""
        self._publisher.put(payload)

    def undeclare(self) -> None:
        """Stop publishing."""
        self._publisher.undeclare()


class Asker:
    """Sends queries on one key and returns the one decoded reply."""

    def __init__(
        self, session: zenoh.Session, key: str, request: str | None, reply: str, source: str
    ) -> None:
        self.key = key
        self.request = request
        self.reply = reply
        self.request_record = None if request is None else messages.record_type(request)
        self.reply_record = messages.record_type(reply)
        self.source = source
        self._session = session

    def ask(self, request: Message | None = None, *, timeout: float = 2.0) -> Message:
        """Send a query (with its request message when the endpoint has one) and wait for the reply.

        Raises :class:`QueryFailed` when no answerer is reachable (reason
        ``unreachable``), when nobody answers within ``timeout`` seconds, when
        the answer is an error, or when it does not decode; a request of the
        wrong type (or none where one is declared) raises
        :class:`~common.codec.MessageError`.
        """
        payload = None
        if self.request_record is not None:
            if request is None:
                raise MessageError("invalid", f"{self.key} takes a {self.request} request")
            _check_record(request, self.request_record, self.key)
            # Checked before it leaves, in production too: a request carries a person's text (its
            # length limit), and the asker, not the answerer, is the one to tell them.
            payload = codec.encode(request, validate=True)
        started = time.monotonic()
        replies = self._session.get(self.key, payload=payload, timeout=timeout)
        replied = False
        for reply in replies:
            replied = True
            if reply.ok is not None:
                try:
                    return codec.decode(reply.ok.payload.to_bytes(), self.reply_record)
                except MessageError as error:
                    raise QueryFailed(self.key, "malformed", f"reply does not decode: {error}") from None
            error = _service_error(reply.err.payload.to_bytes())
            if error is None:
                # Zenoh's own error replies (a timeout of an answerer that never replied) are bare text.
                break
            raise QueryFailed(self.key, "error", error)
        if not replied:
            waited = time.monotonic() - started
            text = f"nobody reachable answers it (the query ended unanswered after {waited * 1000:.0f} ms)"
            raise QueryFailed(self.key, "unreachable", text)
        raise QueryFailed(self.key, "no_reply", f"no answer within {timeout:g} s")


def _service_error(payload: bytes) -> str | None:
    try:
        error = codec.decode(payload, messages.ServiceError)
    except MessageError:
        return None
    return f"{error.service}: {error.reason}: {error.message}"


class Responder:
    """The reply side of one query; an answer handler may keep it and reply later (once)."""

    def __init__(
        self,
        query: zenoh.Query,
        reply_schema: str,
        error_payload: ErrorPayload,
        copy: Callable[[bytes], None] | None = None,
    ) -> None:
        self._query = query
        self._record = messages.record_type(reply_schema)
        self._error_payload = error_payload
        self._copy = copy
        self._done = False

    def reply(self, message: Message) -> None:
        """Send the reply message (of the endpoint's reply record), and its copy when the answer copies
        replies; later calls are ignored."""
        if self._done:
            return
        _check_record(message, self._record, str(self._query.key_expr))
        self._done = True
        payload = codec.encode(message)
        self._query.reply(self._query.key_expr, payload)
        self._query.drop()
        if self._copy is not None:
            self._copy(payload)

    def fail(self, reason: str, message: str, command_id: str | None = None) -> None:
        """Send an error reply carrying a new ServiceError; later calls are ignored."""
        self.fail_with(self._error_payload(reason, message, str(self._query.key_expr), command_id))

    def fail_with(self, payload: bytes) -> None:
        """Send an error reply carrying an encoded ServiceError (one already reported); once."""
        if self._done:
            return
        self._done = True
        self._query.reply_err(payload)
        self._query.drop()
