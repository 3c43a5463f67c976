"""Key expressions and the system declaration: one place for keys, every subscription has a publisher."""

from __future__ import annotations

import importlib.util
import inspect

import pytest
import zenoh
from hypothesis import example, given, settings
from hypothesis import strategies as st

import schemas
from common.keys import Keys, check_key_expression, key_matches, validate_robot_id
from common.system import DeclarationError, load_system, parse_system

pytestmark = pytest.mark.unit


def every_key(keys: Keys) -> list[str]:
    names = [
        n
        for n, v in inspect.getmembers(Keys)
        if isinstance(v, property) and n not in ("prefix", "all_robots")
    ]
    found = [getattr(keys, n) for n in names]
    found += [keys.alive("perception"), keys.error("planning")]
    return found


def test_every_key_lives_under_the_robot_and_no_chunk_starts_with_at():
    keys = Keys("husky-2")
    for key in every_key(keys):
        assert key.startswith("tbsnav/husky-2/"), key
        assert not any(chunk.startswith("@") for chunk in key.split("/")), key


def test_contract_keys():
    keys = Keys()
    assert keys.gateway_command == "tbsnav/robot1/gateway/command"
    assert keys.all_robots == "tbsnav/**" and keys.everything == "tbsnav/robot1/**"
    assert keys.alive("grounding") == "tbsnav/robot1/alive/grounding"
    assert keys.service_from_alive("tbsnav/robot1/alive/grounding") == "grounding"
    with pytest.raises(ValueError):
        keys.service_from_alive("tbsnav/robot2/alive/grounding")


@pytest.mark.parametrize("bad", ["", "@robot", "a/b", "a*", "-x", "x" * 65, "r$"])
def test_bad_robot_ids_are_refused(bad):
    with pytest.raises(ValueError, match="robot id"):
        validate_robot_id(bad)


key_chunks = st.sampled_from(["a", "b", "ab", "ba", "abc", "@x", "@y"])
pattern_chunks = st.one_of(
    key_chunks, st.sampled_from(["*", "**", "$*", "a$*", "$*b", "a$*c", "$*a$*", "@$*"])
)


@settings(max_examples=400, deadline=None)
@given(st.lists(pattern_chunks, min_size=1, max_size=5), st.lists(key_chunks, min_size=1, max_size=5))
def test_key_expressions_match_as_zenoh_intersects_them(pattern, key):
    expression, concrete = "/".join(pattern), "/".join(key)
    canonical = str(zenoh.KeyExpr.autocanonize(expression))
    expected = zenoh.KeyExpr(canonical).intersects(zenoh.KeyExpr(concrete))
    assert key_matches(canonical, concrete) == expected
    assert key_matches(expression, concrete) == expected  # the same, before canonisation


def zenoh_accepts(expression: str) -> bool:
    if "$*$*" in expression:
        # autocanonize rewrites "$*$*" to "*" but panics on "a$*$*" (zenoh 1.10); the strict parser,
        # whose grammar we follow, refuses every $*$*.
        try:
            zenoh.KeyExpr(expression)
        except zenoh.ZError:
            return False
        return True
    try:
        zenoh.KeyExpr.autocanonize(expression)
    except zenoh.ZError:
        return False
    return True


@settings(max_examples=400, deadline=None)
@given(st.text(alphabet="ab/*$#?@ ", max_size=12))
@example("a$*$*")
@example("$*$*")
@example("$*a$*$*")
def test_key_expressions_are_refused_exactly_when_zenoh_refuses_them(expression):
    try:
        check_key_expression(expression)
    except ValueError as error:
        assert not zenoh_accepts(expression), f"refused what Zenoh takes: {error}"
    else:
        assert zenoh_accepts(expression), f"took what Zenoh refuses: {expression!r}"


def test_every_subscription_has_a_publisher_and_every_query_an_answerer():
    assert load_system().dangling() == []


def test_declared_keys_and_schemas_exist():
    system = load_system()
    keys = Keys()
    known = set(schemas.message_schemas())
    for participant in system.participants.values():
        for kind in ("publishes", "subscribes", "answers", "asks"):
            for endpoint in getattr(participant, kind):
                keys.by_name(endpoint.key)
                for schema in (endpoint.schema, endpoint.request, endpoint.reply):
                    assert schema is None or schema in known, (participant.name, endpoint)


def test_every_schema_has_a_producer_and_a_consumer():
    system = load_system()
    keys = Keys()
    produced, consumed = {schemas.SERVICE_ERROR}, set()
    raw = [keys.by_name(e.key) for p in system.participants.values() for e in p.subscribes if e.raw]
    assert raw == [keys.all_robots]  # the recorder's: it takes every message type
    for p in system.participants.values():
        produced |= {e.schema for e in p.publishes if not e.raw}
        produced |= {e.reply for e in p.answers} | {e.request for e in p.asks if e.request}
        consumed |= {e.schema for e in p.subscribes if not e.raw}
        consumed |= {e.request for e in p.answers if e.request} | {e.reply for e in p.asks}
    # A copy of the gateway's requests is published for recordings only: the recorder consumes it.
    recorded = {
        e.schema
        for p in system.participants.values()
        for e in p.publishes
        if not e.raw and any(key_matches(expression, keys.by_name(e.key)) for expression in raw)
    }
    assert schemas.GATEWAY_REQUEST in recorded - consumed
    consumed |= recorded
    for schema in schemas.message_schemas():
        assert schema in produced, f"nobody produces {schema}"
        assert schema in consumed, f"nobody consumes {schema}"


def test_services_have_modules_in_start_order():
    system = load_system()
    # The recorder first (so that it sees everything) and optional: `tbsnav up --record` only; the ROS 2
    # bridge last (it needs the gateway) and optional: `tbsnav up --ros2` only.
    assert [s.name for s in system.services] == [
        "recorder",
        "perception",
        "planning",
        "grounding",
        "executive",
        "gateway",
        "ros2",
    ]
    assert [s.name for s in system.required] == [
        "perception",
        "planning",
        "grounding",
        "executive",
        "gateway",
    ]
    assert system.service("recorder").subcommand == "record"
    assert system.service("planning").subcommand == "planning"
    for service in system.services:
        assert service.module and importlib.util.find_spec(service.module.rsplit(".", 1)[0])


def test_dangling_declarations_are_found():
    system = parse_system(
        {
            "start_order": ["a"],
            "services": {"a": {"subscribes": [{"key": "world", "schema": schemas.WORLD_MODEL}]}},
        }
    )
    assert system.dangling() == ["a subscribes world (tbsnav.WorldModel/1) but nobody publishes it"]
    # A raw subscription needs a typed publisher under its key expression; a raw publisher (replay)
    # publishes anything, so it satisfies nothing.
    raw = parse_system(
        {
            "start_order": ["rec", "p"],
            "services": {
                "rec": {"subscribes": [{"key": "everything"}]},
                "p": {"subscribes": [{"key": "plan", "schema": schemas.PLAN}]},
            },
            "clients": {"replay": {"publishes": [{"key": "all_robots"}]}},
        }
    )
    assert raw.dangling() == [
        "rec subscribes everything raw; nobody publishes there",
        "p subscribes plan (tbsnav.Plan/1) but nobody publishes it",
    ]
    published = parse_system(
        {
            "start_order": ["rec", "p"],
            "services": {
                "rec": {"subscribes": [{"key": "everything"}]},
                "p": {"publishes": [{"key": "plan", "schema": schemas.PLAN}]},
            },
        }
    )
    assert published.dangling() == []
    with pytest.raises(DeclarationError, match="start_order"):
        parse_system({"start_order": [], "services": {"a": {}}})
    with pytest.raises(DeclarationError, match="does not declare publishes 'plan'"):
        system.service("a").find("publishes", "plan")
