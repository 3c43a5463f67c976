"""The generated access control against deploy/system.toml: every declared flow allowed, nothing else."""

from __future__ import annotations

import itertools

import pytest

from common.access import (
    DECLARATIONS,
    EGRESS,
    INGRESS,
    MESSAGES,
    access_control,
    grants,
    host_share,
    identities,
    logins,
)
from common.keys import Keys, key_matches
from common.system import HOSTS, load_system, parse_system

pytestmark = pytest.mark.unit

SYSTEM = load_system()
KEYS = Keys("robot7")
"""A robot id of its own: the rules hold for every robot (``*`` in the robot's place)."""


def permitted(acl: dict, subject: str, flow: str, message: str, key: str) -> bool:
    """Whether Zenoh's access control ``acl`` lets ``subject`` send (ingress) or receive (egress) ``message``
    on the concrete ``key``: some rule of one of its policies names that flow, that message and a key
    expression that matches; otherwise the default (deny)."""
    rules = {rule["id"]: rule for rule in acl["rules"]}
    for policy in acl["policies"]:
        if subject not in policy["subjects"]:
            continue
        for rule in (rules[rule_id] for rule_id in policy["rules"]):
            if (
                rule["permission"] == "allow"
                and flow in rule["flows"]
                and message in rule["messages"]
                and any(key_matches(expression, key) for expression in rule["key_exprs"])
            ):
                return True
    return acl["default_permission"] == "allow"


def every_key() -> list[str]:
    """Each concrete key of the declaration (and each service's error and alive key) for robot7."""
    names = {e.key for p in SYSTEM.participants.values() for kind in ("publishes", "subscribes", "answers",
             "asks", "watches") for e in getattr(p, kind)}  # fmt: skip
    keys = {KEYS.by_name(name) for name in names if "*" not in KEYS.by_name(name)}
    for service in SYSTEM.services:
        keys |= {KEYS.error(service.name), KEYS.alive(service.name)}
    return sorted(keys)


def declared(participant, flow: str, message: str, key: str) -> bool:
    """What the declaration says ``participant`` does, read the plain way (the oracle of these tests)."""

    def on(kind: str) -> bool:
        return any(key_matches(KEYS.by_name(e.key), key) for e in getattr(participant, kind))

    own = participant.is_service and key in (KEYS.error(participant.name), KEYS.alive(participant.name))
    table = {
        (INGRESS, "put"): on("publishes") or (own and key == KEYS.error(participant.name)),
        (INGRESS, "declare_subscriber"): on("subscribes"),
        (EGRESS, "put"): on("subscribes"),
        (INGRESS, "declare_queryable"): on("answers"),
        (EGRESS, "query"): on("answers"),
        (INGRESS, "reply"): on("answers"),
        (INGRESS, "query"): on("asks"),
        (EGRESS, "reply"): on("asks"),
        (INGRESS, "liveliness_token"): own and key == KEYS.alive(participant.name),
        (INGRESS, "declare_liveliness_subscriber"): on("watches"),
        (INGRESS, "liveliness_query"): on("watches"),
        (EGRESS, "liveliness_token"): on("watches"),
        (EGRESS, "declare_subscriber"): True,  # declarations of others, never data
        (EGRESS, "declare_queryable"): True,
    }
    return table.get((flow, message), False)


def test_every_declared_flow_is_allowed_and_everything_else_denied_on_the_one_router():
    acl = access_control(SYSTEM, None)
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    users = [p for p in SYSTEM.participants.values() if p.user is not None]
    assert {p.user for p in users} >= {"perception", "planning", "grounding", "gateway", "operator"}
    wrong = [
        (p.user, flow, message, key, declared(p, flow, message, key))
        for p in users
        for flow, message, key in itertools.product((INGRESS, EGRESS), MESSAGES, every_key())
        if permitted(acl, p.user, flow, message, key) != declared(p, flow, message, key)
    ]
    assert wrong == [], f"{len(wrong)} differences (user, flow, message, key, declared): {wrong[:10]}"


def test_the_issue_s_rules_hold_one_publisher_per_result_and_only_the_operator_and_searches_move_the_robot():
    acl = access_control(SYSTEM, None)
    only = {
        KEYS.world: "perception",
        KEYS.pose: "perception",
        KEYS.grounding: "grounding",
        KEYS.plan: "planning",
        KEYS.command: "gateway",
        KEYS.scan: "ros2",
    }
    for service in SYSTEM.services:
        only[KEYS.error(service.name)] = service.name
    users = [p.user for p in SYSTEM.participants.values() if p.user is not None]
    for key, publisher in only.items():
        allowed = [user for user in users if permitted(acl, user, INGRESS, "put", key)]
        assert allowed == [publisher], (key, allowed)
    # The operator places the robot, and so does the ROS 2 bridge, whose odometry is the real robot's pose.
    placers = [user for user in users if permitted(acl, user, INGRESS, "put", KEYS.pose_set)]
    assert sorted(placers) == ["operator", "ros2"], placers
    # The operator drives the robot, and so does the executive, whose searches drive it from view to view.
    drivers = [user for user in users if permitted(acl, user, INGRESS, "put", KEYS.drive)]
    assert sorted(drivers) == ["executive", "operator"], drivers
    for service in SYSTEM.services:
        key = KEYS.alive(service.name)
        holders = [user for user in users if permitted(acl, user, INGRESS, "liveliness_token", key)]
        assert holders == [service.name], (key, holders)
    # The operator asks the gateway and reads the world; the viewer does too, but never moves the robot.
    for user in ("operator", "viewer"):
        assert permitted(acl, user, INGRESS, "query", KEYS.gateway_command)
        assert permitted(acl, user, EGRESS, "reply", KEYS.world)
    assert not permitted(acl, "viewer", INGRESS, "put", KEYS.drive)
    # The views: the console may stop the robot (its Stop button) but not move it; Foxglove may do neither.
    assert permitted(acl, "console", INGRESS, "put", KEYS.stop)
    assert not permitted(acl, "foxglove", INGRESS, "put", KEYS.stop)
    for view in ("console", "foxglove"):
        assert permitted(acl, view, INGRESS, "query", KEYS.gateway_command)
        assert permitted(acl, view, EGRESS, "put", KEYS.plan), view
        assert not permitted(acl, view, INGRESS, "put", KEYS.drive), view
    # Nobody without a user (replay) is a subject: what it would send is denied by default.
    assert "replay" not in {s["id"] for s in acl["subjects"]}


def test_each_host_s_router_holds_its_own_services_and_the_other_router_to_what_is_behind_it():
    for host in HOSTS:
        acl = access_control(SYSTEM, host)
        here = {s.name for s in SYSTEM.on_host(host)}
        other = next(h for h in HOSTS if h != host)
        subjects = {s["id"]: s for s in acl["subjects"]}
        assert here <= set(subjects) and other in subjects
        assert not ({s.name for s in SYSTEM.on_host(other)} & set(subjects))
        assert subjects[other]["cert_common_names"] == [other]
        # The other router may publish what the other host's services publish, and nothing of this host's.
        for service in SYSTEM.on_host(other):
            for endpoint in service.publishes:
                assert permitted(acl, other, INGRESS, "put", KEYS.by_name(endpoint.key)), (host, endpoint)
        for service in SYSTEM.on_host(host):
            for endpoint in service.publishes:
                key = KEYS.by_name(endpoint.key)
                behind = [p for p in SYSTEM.on_host(other) if declared(p, INGRESS, "put", key)]
                roles = [p for p in SYSTEM.participants.values() if not p.is_service and p.user]
                if not behind and not any(declared(p, INGRESS, "put", key) for p in roles):
                    assert not permitted(acl, other, INGRESS, "put", key), (host, key)
    # Only the laptop's router logs in (to the robot's), so only the robot's router knows its password.
    assert "usernames" in {s["id"]: s for s in access_control(SYSTEM, "robot")["subjects"]}["laptop"]
    assert "usernames" not in {s["id"]: s for s in access_control(SYSTEM, "laptop")["subjects"]}["robot"]


def test_the_names_that_need_certificates_and_passwords():
    names = identities(SYSTEM)
    assert names[:2] == ["robot", "laptop"] and len(set(names)) == len(names)
    assert {"perception", "planning", "grounding", "gateway", "operator", "supervisor"} <= set(names)
    assert "robot" not in logins(SYSTEM) and "laptop" in logins(SYSTEM)
    assert all(grant in grants(SYSTEM.service("perception")) for grant in DECLARATIONS)


def _declaration(**chat):
    return {
        "start_order": ["perception"],
        "services": {"perception": {"module": "m", "publishes": [{"key": "world"}]}},
        "clients": {"chat": chat},
    }


@pytest.mark.parametrize(
    ("chat", "words"),
    [
        ({"user": "perception"}, "user 'perception' is declared by more than one"),
        ({"colour": "red"}, "clients.chat: unknown field 'colour'"),
    ],
)
def test_a_declaration_whose_users_clash_or_that_has_unknown_fields_is_refused(chat, words):
    with pytest.raises(ValueError, match=words):
        parse_system(_declaration(**chat))


def test_a_service_on_an_unknown_host_is_refused():
    data = _declaration()
    data["services"]["perception"]["host"] = "moon"
    with pytest.raises(ValueError, match=r"services\.perception\.host: 'moon' is not one of robot, laptop"):
        parse_system(data)


@pytest.mark.parametrize("niceness", [-1, 20, 2.5, True, "10"])
def test_a_service_niceness_outside_0_to_19_is_refused(niceness):
    data = _declaration()
    data["services"]["perception"]["niceness"] = niceness
    with pytest.raises(
        ValueError, match=r"services\.perception\.niceness: .* is not a whole number from 0 to 19"
    ):
        parse_system(data)


def test_each_host_s_share_holds_its_own_identities_and_nothing_of_the_other_host_s_services():
    shares = {host: host_share(SYSTEM, host) for host in HOSTS}
    for host, share in shares.items():
        other = {s.name for s in SYSTEM.services if s.host not in (None, host)}
        assert not (other & set(share.certificates)) and not (other & set(share.passwords)), host
        assert share.certificates[0] == host and "supervisor" in share.certificates
        # Everyone who logs in to this host's router has a password in its dictionary.
        subjects = access_control(SYSTEM, host)["subjects"]
        assert {u for s in subjects for u in s.get("usernames", [])} <= set(share.passwords), host
    assert "operator" in shares["laptop"].certificates and "operator" not in shares["robot"].certificates
    assert "laptop" in shares["laptop"].passwords  # it logs in to the robot's router with it
