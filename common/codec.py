"""The bus's payloads: message records (``common.messages``) to msgpack and back, validated in one pass."""

from __future__ import annotations

import os
import re
import time
from collections.abc import Collection
from functools import cache
from typing import Any, TypeVar, Union, overload

import msgspec

from common import messages
from common.messages import Message

__all__ = [
    "CHECK_SENT",
    "CHECK_SENT_VARIABLE",
    "ENVELOPE_FIELDS",
    "MAX_PAYLOAD_BYTES",
    "REASONS",
    "MessageError",
    "decode",
    "encode",
    "now_ns",
    "own_fields",
    "to_builtins",
]

MAX_PAYLOAD_BYTES = 16 * 1024 * 1024
"""Largest payload decoded; larger ones are refused before unpacking."""

ENVELOPE_FIELDS = ("schema", "stamp_ns", "source")
"""The fields every message carries besides its own."""

REASONS = (
    "not_msgpack",
    "too_large",
    "too_deep",
    "not_a_map",
    "no_schema",
    "unexpected_schema",
    "unknown_schema",
    "invalid",
)
"""The reasons a payload is refused, as :attr:`MessageError.reason` names them."""

M = TypeVar("M", bound=Message)

CHECK_SENT_VARIABLE = "TBSNAV_CHECK_SENT"
"""The environment variable that, set to ``1``, makes every sender decode what it sends (the tests set it)."""

CHECK_SENT = os.environ.get(CHECK_SENT_VARIABLE) == "1"
"""Whether :func:`encode` decodes each payload again by default.

Off in production: every receiver decodes and validates what it takes (one
pass, in C), so a sender decoding its own payload again only doubles the
work on the hot path. The tests turn it on (for their processes and the
services they start), so that a service's message that no receiver would
accept fails there, at its sender.
"""


class MessageError(ValueError):
    """A payload that is not a valid message: the one error decoding raises.

    ``reason`` is one of :data:`REASONS`; ``detail`` says what and where in
    words (``objects[2].id: expected a string, got an integer``); ``schema``
    is the message's schema id when it could be read.
    """

    def __init__(self, reason: str, detail: str, schema: str | None = None) -> None:
        self.reason = reason
        self.detail = detail
        self.schema = schema
        super().__init__(f"{reason}: {detail}")


def now_ns() -> int:
    """The sender's wall clock in nanoseconds, for ``stamp_ns``."""
    return time.time_ns()


_ENCODER = msgspec.msgpack.Encoder(enc_hook=messages.enc_hook)
# Decodes any message: the tagged union needs the ``schema`` field, and it picks the record.
_ANY_MESSAGE = msgspec.msgpack.Decoder(
    Union[tuple(messages.RECORDS.values())],  # noqa: UP007 - a union built from a tuple
    dec_hook=messages.dec_hook,
)
_PLAIN = msgspec.msgpack.Decoder()
_TOP_LEVEL = msgspec.msgpack.Decoder(dict[Any, msgspec.Raw])
_GOT = re.compile(r"got `([^`]+)`")
_SMALL_BYTES = 64 * 1024


@cache
def _decoder(record: type[Message]) -> msgspec.msgpack.Decoder[Any]:
    # One record alone: msgspec then takes a map without the ``schema`` field as that record.
    return msgspec.msgpack.Decoder(record, dec_hook=messages.dec_hook)


def encode(record: Message, *, validate: bool | None = None) -> bytes:
    """The msgpack payload of a message record.

    With ``validate`` (by default :data:`CHECK_SENT`) the payload is decoded
    again against its record, so that nothing is sent that no receiver would
    accept; a fault raises :class:`MessageError` with reason ``invalid``.
    """
    if validate is None:
        validate = CHECK_SENT
    schema = messages.schema_of(record)
    try:
        payload = _ENCODER.encode(messages.wire_form(record))
    except (OverflowError, TypeError, ValueError, NotImplementedError) as error:
        raise MessageError("invalid", f"cannot encode: {error}", schema) from None
    if validate:
        try:
            _decoder(type(record)).decode(payload)
        except msgspec.ValidationError as error:
            raise MessageError("invalid", _in_words(str(error)), schema) from None
    return payload


def to_builtins(record: Message) -> dict[str, Any]:
    """The message as plain Python values, as it travels (``schema`` first): for JSON output and tests."""
    return msgspec.to_builtins(messages.wire_form(record), enc_hook=messages.enc_hook)


def own_fields(record: Message) -> dict[str, Any]:
    """The message's own fields as plain Python values, without the envelope (:data:`ENVELOPE_FIELDS`)."""
    return {k: v for k, v in to_builtins(record).items() if k not in ENVELOPE_FIELDS}


@overload
def decode(
    payload: bytes | bytearray | memoryview,
    expect: type[M],
    *,
    envelope: bool = True,
    max_bytes: int = MAX_PAYLOAD_BYTES,
) -> M: ...


@overload
def decode(
    payload: bytes | bytearray | memoryview,
    expect: Collection[type[Message]] | None = None,
    *,
    envelope: bool = True,
    max_bytes: int = MAX_PAYLOAD_BYTES,
) -> Message: ...


def decode(
    payload: bytes | bytearray | memoryview,
    expect: type[Message] | Collection[type[Message]] | None = None,
    *,
    envelope: bool = True,
    max_bytes: int = MAX_PAYLOAD_BYTES,
) -> Message:
    """Decode and validate a payload into its record; raises :class:`MessageError`, never anything else.

    ``expect`` is the record type (or types) the receiver accepts; a message
    of another schema is refused with ``unexpected_schema``. With
    ``envelope=False`` and one expected record (the gateway's request, which
    may be a bare ``{"text", "client"}`` map) a map without ``schema`` is
    taken as that record, its own defaults filling the envelope.
    """
    size = len(payload)
    if size > max_bytes:
        raise MessageError("too_large", f"payload of {size} bytes exceeds {max_bytes}")
    expected = (expect,) if isinstance(expect, type) else (tuple(expect) if expect is not None else None)
    bare = not envelope and expected is not None and len(expected) == 1
    decoder = _decoder(expected[0]) if bare and expected is not None else _ANY_MESSAGE
    try:
        record = decoder.decode(payload)
    except msgspec.ValidationError as error:
        raise _refusal(payload, str(error), expected, bare=bare) from None
    except msgspec.DecodeError as error:
        raise MessageError("not_msgpack", _not_msgpack(str(error))) from None
    except RecursionError:
        raise MessageError("too_deep", "nested too deep to unpack") from None
    except Exception as error:  # a decoding hook's fault must not escape as anything else
        raise MessageError("invalid", f"cannot decode: {type(error).__name__}: {error}") from None
    if expected is not None and not isinstance(record, expected):
        raise _unexpected(messages.schema_of(record), expected)
    return record


def _unexpected(schema: str, expected: tuple[type[Message], ...]) -> MessageError:
    names = " or ".join(sorted(messages.schema_of(e) for e in expected))
    return MessageError("unexpected_schema", f"got {schema!r}, expected {names}", schema)


def _refusal(
    payload: bytes | bytearray | memoryview,
    problem: str,
    expected: tuple[type[Message], ...] | None,
    *,
    bare: bool,
) -> MessageError:
    """Why a payload the records refused is no message: the plain structure is looked at only now."""
    # Only the top level is unpacked (its values skipped over as raw bytes): a refused 100,000-object
    # world unpacked whole took 2.7 s here, stalling the service that refused it.
    try:
        document = _TOP_LEVEL.decode(payload)
    except msgspec.ValidationError as error:
        if len(payload) <= _SMALL_BYTES:  # small enough to unpack whole and say how deep it goes
            return _not_a_map(payload, problem)
        got = _GOT.search(str(error))
        kind = _kinds(got.group(1)) if got else "something else"
        return MessageError("not_a_map", f"expected a msgpack map, got {kind}")
    except RecursionError:
        return MessageError("too_deep", "nested too deep to unpack")
    except Exception:  # such as an unhashable map key: the records' words stand
        return MessageError("invalid", _in_words(problem))
    raw = document.get("schema")
    try:
        schema = None if raw is None else _PLAIN.decode(raw)
    except Exception:
        schema = None
    if schema is None and bare and expected is not None:
        schema = messages.schema_of(expected[0])  # a bare map is taken as the expected record
    if not isinstance(schema, str):
        return MessageError("no_schema", "the map has no string field 'schema'")
    if schema not in messages.RECORDS:
        if expected is not None:
            return _unexpected(schema, expected)
        return MessageError("unknown_schema", f"no message record for {schema!r}", schema)
    if expected is not None and messages.RECORDS[schema] not in expected:
        return _unexpected(schema, expected)
    return MessageError("invalid", _in_words(problem), schema)


def _not_a_map(payload: bytes | bytearray | memoryview, problem: str) -> MessageError:
    try:
        document = _PLAIN.decode(payload)
    except RecursionError:
        return MessageError("too_deep", "nested too deep to unpack")
    except Exception:  # such as an unhashable map key: the records' words stand
        return MessageError("invalid", _in_words(problem))
    return MessageError("not_a_map", f"expected a msgpack map, got {_kind(document)}")


def _not_msgpack(problem: str) -> str:
    if "truncated" in problem:
        return "not msgpack: incomplete, the data ends early"
    if "trailing characters" in problem:
        return "not msgpack: extra bytes after the first msgpack value"
    return f"not msgpack: {problem.removeprefix('MessagePack data is malformed: ')}"


# --- msgspec's words into ours -----------------------------------------------------------------

_KINDS = {
    "str": "a string",
    "int": "an integer",
    "float": "a number",
    "bool": "true or false",
    "array": "a list",
    "object": "a map",
    "null": "null",
    "None": "null",
    "bytes": "bytes",
}
_PYTHON_KINDS = {list: "a list", dict: "a map", str: "a string", bool: "true or false", int: "an integer"}
_LARGEST = "1.7976931348623157e+308"
_AT = re.compile(r"^(?P<what>.*?)(?: - at (?:`(?P<key>key)` in )?`(?P<path>\$[^`]*)`)?$", re.DOTALL)
_EXPECTED = re.compile(r"^Expected `(?P<kind>[^`]+)`(?:, got `(?P<got>[^`]+)`)?$")
_BOUND = re.compile(r"^Expected `(?P<kind>[^`]+)` (?P<op>>=|<=|>|<) (?P<bound>\S+)$")
_LENGTH = re.compile(r"^Expected `(?P<kind>[^`]+)` of length (?P<op>>=|<=) (?P<count>\d+)$")
_FIELD = re.compile(r"^Object (?P<how>missing required|contains unknown) field `(?P<name>[^`]+)`$")
_NESTED_PATH = re.compile(r"^(?P<path>[A-Za-z_][\w.\[\]]*): (?P<rest>.+)$", re.DOTALL)


def _kind(value: Any) -> str:
    for python, words in _PYTHON_KINDS.items():
        if isinstance(value, python):
            return words
    return type(value).__name__


def _kinds(names: str) -> str:
    return " or ".join(_KINDS.get(name, name) for name in names.split(" | "))


def _in_words(problem: str) -> str:
    """msgspec's ``Expected `str`, got `int` - at `$.objects[2].id``` as ``objects[2].id: expected a string,
    got an integer``."""
    match = _AT.match(problem)
    assert match is not None  # the pattern matches any text
    what, path = match.group("what"), (match.group("path") or "$").removeprefix("$").removeprefix(".")
    if match.group("key"):
        path = f"{path} (a key)" if path else "a key"
    field = _FIELD.match(what)
    if field:
        name = field.group("name")
        if field.group("how") == "missing required":
            return f"{path}.{name}: missing" if path else f"{name}: missing"
        return f"{path or 'the message'}: unknown field {name!r}"
    nested = _NESTED_PATH.match(what)
    if nested and path:  # a decoding hook's own path, inside the field (the TBS command's)
        return f"{path}.{nested.group('path')}: {nested.group('rest')}"
    return f"{path}: {_said(what)}" if path else _said(what)


def _number(text: str) -> str:
    """A bound as people read it: ``1,000,000``, ``0.5``, ``1e+15``."""
    if text.lstrip("-").isdigit():
        return f"{int(text):,}"  # a count or stamp, exactly
    try:
        value = float(text)
    except ValueError:
        return text
    return f"{value:,.15g}" if abs(value) < 1e9 else f"{value:g}"


def _said(what: str) -> str:
    expected = _EXPECTED.match(what)
    if expected:
        got = expected.group("got")
        return f"expected {_kinds(expected.group('kind'))}" + (f", got {_kinds(got)}" if got else "")
    bound = _BOUND.match(what)
    if bound:
        if bound.group("bound").lstrip("-") == _LARGEST:
            return "expected a finite number"
        words = {">=": "at least", "<=": "at most", ">": "above", "<": "below"}[bound.group("op")]
        return f"expected {_kinds(bound.group('kind'))} {words} {_number(bound.group('bound'))}"
    length = _LENGTH.match(what)
    if length:
        kind = length.group("kind")
        count = int(length.group("count"))
        unit = {"str": "character", "object": "entry"}.get(kind, "item")
        unit = unit if count == 1 else ("entries" if unit == "entry" else unit + "s")
        words = "at least" if length.group("op") == ">=" else "at most"
        return f"expected {_kinds(kind)} of {words} {count} {unit}"
    if what.startswith("Invalid enum value "):
        return f"{what.removeprefix('Invalid enum value ')} is not an allowed value"
    if what.startswith("Invalid value "):
        return f"{what.removeprefix('Invalid value ')} is not an allowed value"
    return what[:1].lower() + what[1:]
