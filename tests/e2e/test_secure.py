"""A secure system (`tbsnav up --secure`): TLS and passwords keep strangers out, the generated access
control keeps a logged-in laptop to its rights, and each attack measured on the open bus changes nothing."""

from __future__ import annotations

import contextlib
import json
import queue
import threading
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import msgspec
import pytest
import zenoh
from support import (
    RunningSystem,
    client_config,
    make_certs,
    run_tbsnav,
    secure_client_config,
    start_system,
    wait_until,
)
from views_clients import command_on_console, command_on_foxglove

from bench.views import start_view
from common import codec, messages
from common.bus import open_session
from common.keys import Keys
from services.gateway.chat import ChatClient

pytestmark = pytest.mark.e2e

COMMAND = "Navigate covertly around the building to the car left of the fire hydrant"

ATTACK_COMMANDS = 4
"""Commands sent while each attack runs (the issue measured 9 of 10 and 22 of 40 replies turned)."""


@pytest.fixture(scope="module")
def certs(tmp_path_factory) -> Path:
    return make_certs(tmp_path_factory.mktemp("secure") / "certs")


@pytest.fixture(scope="module")
def secure(certs, tmp_path_factory) -> Iterator[RunningSystem]:
    running = start_system(tmp_path_factory.mktemp("secure-system"), "--secure", str(certs))
    yield running
    code, out = running.stop()
    assert code == 0, out


@pytest.fixture(scope="module")
def login(secure, certs) -> Iterator[Callable[[str], zenoh.Session]]:
    """Open sessions logged in to the secure system as a user of its folder; closed with the module."""
    sessions: list[zenoh.Session] = []

    def open_as(user: str) -> zenoh.Session:
        sessions.append(open_session(secure_client_config(certs, user, secure.endpoint)))
        return sessions[-1]

    yield open_as
    for session in reversed(sessions):
        session.close()


@pytest.fixture(scope="module")
def operator(secure, login) -> ChatClient:
    return ChatClient(login("operator"), Keys(secure.robot), client_id="secure-op", timeout=20)


@pytest.fixture(scope="module")
def baseline(operator) -> messages.CommandReply:
    reply = operator.send(COMMAND)
    assert reply.status == "ok" and reply.path and reply.path.waypoints, reply
    return reply


def same_answer(reply: messages.CommandReply, baseline: messages.CommandReply) -> bool:
    return (
        reply.status == baseline.status
        and reply.goal == baseline.goal
        and reply.path == baseline.path
        and reply.mode == baseline.mode
    )


def test_the_allowed_flows_work_end_to_end_over_tls(secure, certs, operator, baseline):
    assert secure.endpoint.startswith("tcp/")  # given as tcp/, served as tls/
    pose = operator.pose()
    assert operator.world().objects and pose is not None
    # The command line as a person types it, and the viewer role: may ask, may not move the robot.
    tls = secure.endpoint.replace("tcp/", "tls/")
    for user in ("operator", "viewer"):
        result = run_tbsnav(
            ["chat", "-e", tls, "--robot", secure.robot, "--secure", str(certs), "--user", user,
             "--send", COMMAND],
        )  # fmt: skip
        assert result.returncode == 0, result.stderr
        reply = json.loads(result.stdout)
        assert reply["status"] == "ok" and reply["goal"]["id"] == baseline.goal.id, reply


def test_the_operator_s_views_work_logged_in_as_their_own_roles(secure, certs):
    """The console (in Chromium) and the Foxglove bridge, each logged in as its own role (the default
    --user of each): the access control lets through what each view uses, so a command is answered ok."""
    tls = secure.endpoint.replace("tcp/", "tls/")
    flags = ["--port", "0", "-e", tls, "--robot", secure.robot, "--secure", str(certs)]
    console, bridge = start_view("console", flags), start_view("foxglove", flags)
    try:
        on_page = command_on_console(console.url, COMMAND)
        on_foxglove = command_on_foxglove(bridge.url, f"/{Keys(secure.robot).gateway_command}", COMMAND)
    finally:
        for view in (console, bridge):
            code, printed = view.stop()
            assert code == 0 and "Traceback" not in printed, printed
    assert on_page["status"] == "ok" and on_page["path_points"] >= 2, on_page
    assert on_foxglove["status"] == "ok" and on_foxglove["waypoints"] >= 2, on_foxglove


@pytest.mark.parametrize(
    ("overrides", "protocol"),
    [
        pytest.param({"transport__auth__usrpwd__password": "not-the-password"}, "tls", id="wrong password"),
        pytest.param(None, "tcp", id="no TLS"),
        pytest.param("other-ca", "tls", id="a certificate of another CA"),
        pytest.param({"transport__link__tls__enable_mtls": False}, "tls", id="no client certificate"),
    ],
)
def test_strangers_cannot_connect(secure, certs, tmp_path, overrides, protocol):
    endpoint = secure.endpoint.replace("tcp/", f"{protocol}/")
    if overrides is None:  # a plain client, as on an open system
        conf = client_config(endpoint)
    elif overrides == "other-ca":
        other = make_certs(tmp_path / "other")
        conf = secure_client_config(
            other, "operator", endpoint, transport__link__tls__root_ca_certificate=str(certs / "ca.pem")
        )
    else:
        conf = secure_client_config(certs, "operator", endpoint, **overrides)
    with pytest.raises(ConnectionError, match="no router at"):
        open_session(conf).close()


class Witness:
    """A session logged in as the gateway (which may read every result): the stamp of every world, plan,
    grounding and error that reaches it, and the liveliness tokens present."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self.stamps: set[int] = set()
        self._subscribers = [
            session.declare_subscriber(key, self._on_sample)
            for key in (keys.world, keys.plan, keys.grounding, keys.error_all)
        ]
        self._session = session
        self._keys = keys

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self.stamps.add(codec.decode(sample.payload.to_bytes()).stamp_ns)

    def tokens(self) -> set[str]:
        replies = self._session.liveliness().get(self._keys.alive_all, timeout=2)
        return {str(reply.ok.key_expr) for reply in replies if reply.ok is not None}

    def close(self) -> None:
        for subscriber in self._subscribers:
            subscriber.undeclare()


class Forger:
    """Publishes forged messages of one kind in a service's name, answering at once every grounding that a
    perfectly informed observer passes it (with that command's id), and every 50 ms, until stopped."""

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        kind: str,
        world: messages.WorldModel,
        *,
        error_key_of: str = "planning",
    ) -> None:
        self.session, self.keys, self.kind, self.world = session, keys, kind, world
        self.error_key_of = error_key_of
        """Whose error key a forged error goes on (saying, whatever the key, that planning sent it)."""
        self.groundings: queue.Queue[messages.Grounding] = queue.Queue()
        self.stamps: set[int] = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> Forger:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=10)

    def _run(self) -> None:
        if self.kind == "liveliness":
            token = self.session.liveliness().declare_token(self.keys.alive("recorder"))
            self._stop.wait()
            token.undeclare()
            return
        last: messages.Grounding | None = None
        while not self._stop.is_set():
            with contextlib.suppress(queue.Empty):
                last = self.groundings.get(timeout=0.05)
            if last is not None:
                key, message = self._forged(last)
                self.stamps.add(message.stamp_ns)
                self.session.put(key, codec.encode(message))

    def _forged(self, grounding: messages.Grounding) -> tuple[str, messages.Message]:
        keys, now, goal = self.keys, codec.now_ns(), grounding.goal.id
        if self.kind == "world":  # the goal car moved 6 m
            objects = [
                o
                if o.id != goal
                else msgspec.structs.replace(o, polygon=[[x + 6.0, y] for x, y in o.polygon])
                for o in self.world.objects
            ]
            return keys.world, msgspec.structs.replace(
                self.world, stamp_ns=now, seq=self.world.seq + 1, objects=objects
            )
        if self.kind == "plan":
            return keys.plan, messages.Plan(
                stamp_ns=now, source="planning", command_id=grounding.command_id, goal=goal,
                path_landmark=None, mode=None, terms=[], waypoints=[[0.0, 0.0], [666.0, 666.0]],
                length_m=942.0, cost=1.0,
            )  # fmt: skip
        if self.kind == "grounding":  # another object than the one meant
            other = next(o.id for o in self.world.objects if o.id != goal)
            wrong = msgspec.structs.replace(grounding.goal, id=other)
            return keys.grounding, msgspec.structs.replace(grounding, stamp_ns=now, goal=wrong)
        return keys.error(self.error_key_of), messages.ServiceError(
            stamp_ns=now, source="planning", service="planning", reason="no_path", message="forged",
            key=keys.plan, command_id=grounding.command_id, count=1,
        )  # fmt: skip


def _world(session: zenoh.Session, keys: Keys) -> messages.WorldModel:
    reply = next(iter(session.get(keys.world, timeout=10)))
    return codec.decode(reply.ok.payload.to_bytes(), messages.WorldModel)


@pytest.fixture(scope="module")
def template(secure, login, operator, baseline) -> messages.Grounding:
    """One real grounding of the command, seen by a session logged in as planning."""
    seen: queue.Queue[messages.Grounding] = queue.Queue()
    keys = Keys(secure.robot)
    subscriber = login("planning").declare_subscriber(
        keys.grounding, lambda s: seen.put(codec.decode(s.payload.to_bytes(), messages.Grounding))
    )
    operator.send(COMMAND)
    grounding = seen.get(timeout=20)
    subscriber.undeclare()
    return grounding


KINDS = ["world", "plan", "grounding", "error", "liveliness"]


@pytest.mark.parametrize("kind", KINDS)
def test_a_laptop_that_forges_a_service_s_messages_is_denied_and_no_answer_changes(
    secure, login, operator, baseline, kind
):
    keys = Keys(secure.robot)
    witness = Witness(login("gateway"), keys)
    with Forger(login("operator"), keys, kind, _world(login("viewer"), keys)) as forger:
        # The forger learns each command's id the moment grounding publishes it (as the attack did).
        informer = login("planning").declare_subscriber(
            keys.grounding,
            lambda s: forger.groundings.put(codec.decode(s.payload.to_bytes(), messages.Grounding)),
        )
        replies = [operator.send(COMMAND) for _ in range(ATTACK_COMMANDS)]
        tokens = witness.tokens()
        informer.undeclare()
    witness.close()
    assert kind == "liveliness" or forger.stamps, "the forger sent nothing"
    changed = [r for r in replies if not same_answer(r, baseline)]
    assert changed == [], (
        f"{len(changed)} of {len(replies)} replies changed by the forged {kind}: {changed[0]}"
    )
    assert not (forger.stamps & witness.stamps), f"a forged {kind} reached a subscriber"
    assert keys.alive("recorder") not in tokens and keys.alive("planning") in tokens


@pytest.mark.parametrize("kind", KINDS)
def test_the_same_forgery_in_the_service_s_own_name_goes_through(secure, login, template, kind):
    """The control of the test above, on a robot of its own: the forger's messages are real messages that
    reach subscribers when sent with the rights of their service (the rules hold for every robot)."""
    keys = Keys(f"ctl{uuid.uuid4().hex[:6]}")
    owner = {"world": "perception", "plan": "planning", "grounding": "grounding", "error": "planning",
             "liveliness": "recorder"}[kind]  # fmt: skip
    witness = Witness(login("gateway"), keys)
    with Forger(login(owner), keys, kind, _world(login("viewer"), Keys(secure.robot))) as forger:
        forger.groundings.put(template)
        if kind == "liveliness":
            wait_until(
                lambda: keys.alive("recorder") in witness.tokens(), what="the token in the owner's name"
            )
        else:
            wait_until(lambda: forger.stamps & witness.stamps, what=f"the {kind} in the owner's name")
    witness.close()


@pytest.mark.parametrize("user", ["gateway", "recorder", "perception", "executive", "grounding"])
def test_a_service_s_login_cannot_fail_commands_in_planning_s_name(secure, login, operator, baseline, user):
    """Each login may publish on its own error key only; an error there saying it is planning's is taken
    as the key's service's: from a service no command goes through it changes nothing, and grounding's
    own word is grounding's, never planning's."""
    keys = Keys(secure.robot)
    with Forger(login(user), keys, "error", _world(login("viewer"), keys), error_key_of=user) as forger:
        informer = login("planning").declare_subscriber(
            keys.grounding,
            lambda s: forger.groundings.put(codec.decode(s.payload.to_bytes(), messages.Grounding)),
        )
        replies = [operator.send(COMMAND) for _ in range(ATTACK_COMMANDS)]
        informer.undeclare()
    assert forger.stamps, "the forger sent nothing"
    assert not [r for r in replies if "planning: forged" in r.message], replies
    if user != "grounding":
        assert [r for r in replies if not same_answer(r, baseline)] == [], replies


def test_only_the_operator_moves_the_robot(secure, login, operator):
    keys = Keys(secure.robot)
    start = operator.pose()
    arrived: queue.Queue[int] = queue.Queue()
    perception_side = login("perception")  # may subscribe to pose_set and drive: it sees what passes
    watchers = [
        perception_side.declare_subscriber(
            key, lambda s: arrived.put(codec.decode(s.payload.to_bytes()).stamp_ns)
        )
        for key in (keys.pose_set, keys.drive)
    ]

    def move(user: str, x: float) -> set[int]:
        pose = messages.RobotPose(stamp_ns=codec.now_ns(), source="chat", x=x, y=start.y, yaw=start.yaw)
        drive = messages.DriveRequest(
            stamp_ns=codec.now_ns(), source="chat", waypoints=[[x, start.y]], speed_mps=1.0
        )
        session = login(user)
        session.put(keys.drive, codec.encode(drive))
        session.put(keys.pose_set, codec.encode(pose))  # ends the drive, places the robot
        list(session.get(keys.world, timeout=5))  # the router has handled both puts once this returns
        return {pose.stamp_ns, drive.stamp_ns}

    refused = move("viewer", start.x + 3.0)
    allowed = move("operator", start.x + 1.0)
    seen = {wait_until(lambda: _take(arrived), what="the operator's messages") for _ in range(2)}
    # In order on the witness's link: the viewer's, had they passed, would have come first.
    assert seen == allowed and not (refused & seen)
    moved = wait_until(lambda: (p := operator.pose()).x != start.x and p, what="the operator's pose_set")
    assert moved.x == pytest.approx(start.x + 1.0)
    move("operator", start.x)
    wait_until(lambda: operator.pose().x == pytest.approx(start.x), what="the robot back where it was")
    for watcher in watchers:
        watcher.undeclare()


def _take(inbox: queue.Queue[int]) -> int | None:
    try:
        return inbox.get_nowait()
    except queue.Empty:
        return None


def test_a_laptop_cannot_keep_planning_alive_in_its_name(login):
    """The issue's forged ``alive/planning``, on a robot id where no planning runs (so that the real one's
    token cannot hide it): the operator's token is denied, planning's own login holds one."""
    keys = Keys(f"ghost{uuid.uuid4().hex[:6]}")
    witness = Witness(login("gateway"), keys)
    forged = login("operator").liveliness().declare_token(keys.alive("planning"))
    list(login("viewer").get(keys.world, timeout=1))  # a round trip through the router after the token
    assert witness.tokens() == set()
    real = login("planning").liveliness().declare_token(keys.alive("planning"))
    wait_until(lambda: witness.tokens() == {keys.alive("planning")}, what="planning's own token")
    real.undeclare()
    forged.undeclare()
    witness.close()
