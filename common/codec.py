"""The message envelope on the bus: msgpack encode and decode, validated against ``schemas/``."""

from __future__ import annotations

import math
import time
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from typing import Any

import msgpack

import schemas

__all__ = [
    "ENVELOPE_FIELDS",
    "MAX_DEPTH",
    "MAX_PAYLOAD_BYTES",
    "Message",
    "MessageError",
    "decode",
    "encode",
    "now_ns",
]

MAX_PAYLOAD_BYTES = 16 * 1024 * 1024
"""Largest payload decoded; larger ones are refused before unpacking."""

MAX_DEPTH = 160
"""Deepest nesting of maps and lists accepted in a message.

A Command carries a TBS constraint tree of up to 64 levels (``common.tbs.MAX_CONSTRAINT_DEPTH``),
two nestings (map and ``args`` list) per level; a chain of 16 "and"s already passes 32.
"""

ENVELOPE_FIELDS = ("schema", "stamp_ns", "source")
"""The fields every message carries besides its own (C4)."""

_SCALARS = (str, int, bool, type(None))


class MessageError(ValueError):
    """A payload that is not a valid message: the one error decoding raises.

    ``reason`` is a short code (``not_msgpack``, ``too_large``, ``too_deep``,
    ``not_a_map``, ``bad_value``, ``no_schema``, ``unexpected_schema``,
    ``unknown_schema``, ``invalid``), ``detail`` says what and where in words,
    and ``schema`` is the message's schema id when it could be read.
    """

    def __init__(self, reason: str, detail: str, schema: str | None = None) -> None:
        self.reason = reason
        self.detail = detail
        self.schema = schema
        super().__init__(f"{reason}: {detail}")


@dataclass(frozen=True)
class Message:
    """A decoded message: the envelope and the message's own fields (a plain dict)."""

    schema: str
    stamp_ns: int
    source: str
    fields: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, name: str) -> Any:
        return self.fields[name]

    def get(self, name: str, default: Any = None) -> Any:
        """A field of the message, or ``default`` when it is absent."""
        return self.fields.get(name, default)

    def to_dict(self) -> dict[str, Any]:
        """The message as one map, envelope included, as it travels on the bus."""
        return {
            "schema": self.schema,
            "stamp_ns": self.stamp_ns,
            "source": self.source,
            **self.fields,
        }


def now_ns() -> int:
    """The sender's wall clock in nanoseconds, for ``stamp_ns``."""
    return time.time_ns()


def _first_bad_value(document: Any, max_depth: int) -> tuple[str, str] | None:
    """Return ``(reason, detail)`` for the first too-deep or non-plain value, or ``None``."""
    stack: list[tuple[Any, int]] = [(document, 0)]
    while stack:
        value, depth = stack.pop()
        if isinstance(value, dict):
            if depth >= max_depth:
                return _locate(document, max_depth)
            for key, item in value.items():
                if not isinstance(key, str):
                    return _locate(document, max_depth)
                stack.append((item, depth + 1))
        elif isinstance(value, list):
            if depth >= max_depth:
                return _locate(document, max_depth)
            stack.extend((item, depth + 1) for item in value)
        elif isinstance(value, float):
            if not math.isfinite(value):
                return _locate(document, max_depth)
        elif not isinstance(value, _SCALARS):
            return _locate(document, max_depth)
    return None


def _locate(document: Any, max_depth: int) -> tuple[str, str]:
    # The slow walk, with field paths, runs only once something is known to be wrong.
    stack: list[tuple[Any, int, str]] = [(document, 0, "")]
    while stack:
        value, depth, path = stack.pop()
        where = path or "the message"
        if isinstance(value, dict | list):
            if depth >= max_depth:
                return "too_deep", f"{where}: nested deeper than {max_depth} levels"
            if isinstance(value, dict):
                for key, item in value.items():
                    if not isinstance(key, str):
                        return "bad_value", f"{where}: map key {key!r} is not a string"
                    stack.append((item, depth + 1, f"{path}.{key}" if path else key))
            else:
                stack.extend((item, depth + 1, f"{path}[{i}]") for i, item in enumerate(value))
        elif isinstance(value, float) and not math.isfinite(value):
            return "bad_value", f"{where}: {value} is not a finite number"
        elif not isinstance(value, (float, *_SCALARS)):
            return "bad_value", f"{where}: values of type {type(value).__name__} are not allowed"
    return "bad_value", "unlocated bad value"


def encode(
    schema: str,
    fields: Mapping[str, Any],
    *,
    source: str,
    stamp_ns: int | None = None,
    validate: bool = True,
) -> bytes:
    """Build the msgpack payload of a message: the envelope plus ``fields``.

    With ``validate`` (the default) the message is checked against its schema
    first, so that no service sends what no receiver would accept; a fault
    raises :class:`MessageError` with reason ``invalid`` (a programming error).
    """
    document = {
        "schema": schema,
        "stamp_ns": now_ns() if stamp_ns is None else stamp_ns,
        "source": source,
        **fields,
    }
    if validate:
        _validate(document, schema, MAX_DEPTH)
    try:
        return msgpack.packb(document, use_bin_type=True)
    except (OverflowError, TypeError, ValueError) as error:
        raise MessageError("bad_value", f"cannot pack: {error}", schema) from None


def _validate(document: dict[str, Any], schema: str, max_depth: int) -> None:
    bad = _first_bad_value(document, max_depth)
    if bad is not None:
        raise MessageError(*bad, schema=schema)
    try:
        check = schemas.validator(schema)
    except (KeyError, ValueError) as error:
        raise MessageError("unknown_schema", f"no schema file for {schema!r} ({error})", schema) from None
    try:
        check(document)
    except schemas.SchemaViolation as error:
        where = f"{error.path}: " if error.path else ""
        raise MessageError("invalid", f"{where}{error.reason}", schema) from None


def decode(
    payload: bytes | bytearray | memoryview,
    expect: str | Collection[str] | None = None,
    *,
    envelope: bool = True,
    max_bytes: int = MAX_PAYLOAD_BYTES,
    max_depth: int = MAX_DEPTH,
) -> Message:
    """Decode and validate a payload; raises :class:`MessageError`, never anything else.

    ``expect`` is the schema id (or ids) the receiver accepts; a message of
    another schema is refused with ``unexpected_schema``. With
    ``envelope=False`` (the gateway's C4 request, which may be a bare
    ``{"text", "client"}`` map) missing envelope fields are filled in from the
    single expected schema.
    """
    size = len(payload)
    if size > max_bytes:
        raise MessageError("too_large", f"payload of {size} bytes exceeds {max_bytes}")
    try:
        document = msgpack.unpackb(bytes(payload), raw=False, strict_map_key=False, use_list=True)
    except msgpack.StackError:
        raise MessageError("too_deep", "nested too deep to unpack") from None
    except msgpack.ExtraData:
        raise MessageError("not_msgpack", "extra bytes after the first msgpack value") from None
    except msgpack.FormatError:
        raise MessageError("not_msgpack", "not msgpack: invalid format byte") from None
    except Exception as error:  # msgpack raises several unrelated types for broken input
        text = str(error) or type(error).__name__
        raise MessageError("not_msgpack", f"cannot unpack: {text}") from None
    if not isinstance(document, dict):
        raise MessageError("not_a_map", f"expected a msgpack map, got {type(document).__name__}")
    expected = {expect} if isinstance(expect, str) else (set(expect) if expect is not None else None)
    if not envelope and expected is not None and len(expected) == 1:
        (only,) = expected
        document.setdefault("schema", only)
        document.setdefault("stamp_ns", 0)
        document.setdefault("source", "")
    schema = document.get("schema")
    if not isinstance(schema, str):
        raise MessageError("no_schema", "the map has no string field 'schema'")
    if expected is not None and schema not in expected:
        raise MessageError(
            "unexpected_schema", f"got {schema!r}, expected {' or '.join(sorted(expected))}", schema
        )
    _validate(document, schema, max_depth)
    fields = {k: v for k, v in document.items() if k not in ENVELOPE_FIELDS}
    return Message(schema, document["stamp_ns"], document["source"], fields)
