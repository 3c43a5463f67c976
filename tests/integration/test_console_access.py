"""Who may use the web console: loopback, or a token off loopback; a page's bad messages are refused."""

from __future__ import annotations

import asyncio
import json
import urllib.error
import urllib.request
import uuid

import pytest
import websockets
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support import bus_flags, run_tbsnav

from bench.views import start_view

pytestmark = pytest.mark.integration

TOKEN = "s3cret-" + uuid.uuid4().hex


def get(url: str, headers: dict[str, str] | None = None) -> tuple[int, dict[str, str], str]:
    """Status, headers and body of a GET (an HTTP error status is returned, not raised)."""
    request = urllib.request.Request(url, headers=headers or {})
    try:
        with urllib.request.urlopen(request, timeout=10) as response:
            return response.status, dict(response.headers), response.read().decode()
    except urllib.error.HTTPError as error:
        return error.code, dict(error.headers), error.read().decode()


async def socket_messages(url: str, *, send: list[str] = (), want: int = 1, **options) -> list[dict]:
    """Open the page's socket, send ``send``, return the first ``want`` messages after the snapshot's."""
    async with websockets.connect(url, open_timeout=10, **options) as socket:
        for text in send:
            await socket.send(text)
        got = []
        while len(got) < want:
            message = json.loads(await asyncio.wait_for(socket.recv(), timeout=10))
            if message["type"] not in ("hello", "services", "world", "pose"):
                got.append(message)
        return got


def socket_refused(url: str, **options) -> int:
    """The HTTP status with which the console refuses to open a socket."""

    async def attempt() -> int:
        with pytest.raises(websockets.InvalidStatus) as refused:
            async with websockets.connect(url, open_timeout=10, **options):
                pass
        return refused.value.response.status_code

    return asyncio.run(attempt())


def test_off_loopback_without_a_token_it_refuses_to_start(router_endpoint):
    result = run_tbsnav(["console", "--host", "0.0.0.0", "--port", "0", *bus_flags(router_endpoint, "r1")])
    assert result.returncode == 2
    assert "--host 0.0.0.0" in result.stderr and "--token" in result.stderr
    assert "TBSNAV_CONSOLE_TOKEN" in result.stderr and "Traceback" not in result.stderr


def test_off_loopback_the_page_and_its_socket_need_the_token(router_endpoint):
    console = start_view(
        "console",
        ["--host", "0.0.0.0", "--port", "0", *bus_flags(router_endpoint, f"r{uuid.uuid4().hex[:6]}")],
        env={"TBSNAV_CONSOLE_TOKEN": TOKEN},
    )
    try:
        assert console.url.endswith(f"/?token={TOKEN}")
        base = console.url.split("?")[0]
        socket_url = base.replace("http://", "ws://") + "ws"
        status, _, body = get(base)
        assert status == 401 and "token" in body
        assert get(base + "?token=wrong")[0] == 401
        assert get(base + "console.js")[0] == 401
        status, headers, body = get(console.url)
        assert status == 200 and 'for="command">Command<' in body
        cookie = headers["Set-Cookie"].split(";")[0]
        assert TOKEN in cookie and "HttpOnly" in headers["Set-Cookie"]
        assert get(base + "console.js", {"Cookie": cookie})[0] == 200
        assert socket_refused(socket_url) == 401
        assert socket_refused(socket_url + "?token=wrong") == 401
        # With the cookie the page got, the socket opens and says hello.
        hello = asyncio.run(_first(socket_url, additional_headers={"Cookie": cookie}))
        assert hello["type"] == "hello" and hello["client"].startswith("console-")
    finally:
        code, printed = console.stop()
    assert code == 0 and "Traceback" not in printed, printed


async def _first(url: str, **options) -> dict:
    async with websockets.connect(url, open_timeout=10, **options) as socket:
        return json.loads(await asyncio.wait_for(socket.recv(), timeout=10))


@pytest.fixture(scope="module")
def loopback_console(router_endpoint):
    console = start_view("console", ["--port", "0", *bus_flags(router_endpoint, f"r{uuid.uuid4().hex[:6]}")])
    yield console
    code, printed = console.stop()
    assert code == 0 and "Traceback" not in printed, printed


def test_on_loopback_no_token_but_only_its_own_host_name_and_origin(loopback_console):
    url = loopback_console.url
    assert "token" not in url
    assert get(url)[0] == 200
    port = url.rsplit(":", 1)[1].strip("/")
    # A page of another site that resolves its name to 127.0.0.1 (DNS rebinding) is refused.
    status, _, body = get(url, {"Host": f"attacker.example:{port}"})
    assert status == 421 and f"127.0.0.1:{port}" in body
    socket_url = url.replace("http://", "ws://") + "ws"
    assert socket_refused(socket_url, origin="http://attacker.example") == 403


def test_a_pages_bad_messages_are_answered_and_the_console_carries_on(loopback_console):
    socket_url = loopback_console.url.replace("http://", "ws://") + "ws"
    # Numbers that JSON cannot say back (an id is echoed in the answer) are refused as they come.
    unsayable = [
        '{"type": "stop", "id": Infinity}',
        '{"type": "stop", "id": 1e999}',
        '{"type": "costmap", "on": NaN}',
    ]
    bad = [
        "not json",
        json.dumps([1, 2]),
        json.dumps({"type": "launch"}),
        json.dumps({"type": "command"}),
        "[" * 100_000,
        *unsayable,
    ]
    problems = asyncio.run(socket_messages(socket_url, send=bad, want=len(bad)))
    assert [p["type"] for p in problems] == ["problem"] * len(bad)
    assert "expected JSON" in problems[0]["message"] and "'launch'" in problems[2]["message"]
    assert 'expected {"type"' in problems[1]["message"] and "expected JSON" in problems[4]["message"]
    assert [p["message"].split(": ")[-1] for p in problems[5:]] == [
        "Infinity is not a JSON number",
        "1e999 is beyond a float",
        "NaN is not a JSON number",
    ]
    # The same socket still takes a command: no gateway on this bus, so the console says so itself.
    command = json.dumps({"type": "command", "id": 7, "text": "navigate to the car"})
    (reply,) = asyncio.run(socket_messages(socket_url, send=[command]))
    assert reply["type"] == "reply" and reply["id"] == 7
    assert reply["reply"]["status"] == "error" and "gateway" in reply["reply"]["message"]
    assert reply["reply"]["source"] == "console"
    # A stop is published (nobody listens on this bus: it is still sent) and said to have been.
    (stopped,) = asyncio.run(socket_messages(socket_url, send=[json.dumps({"type": "stop", "id": 8})]))
    assert stopped == {"type": "stopped", "id": 8, "sent": True, "message": "stop sent"}


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20),  # NaN, ±Infinity too
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4)
    ),
    max_leaves=12,
)
frames = st.one_of(
    st.text(max_size=200),
    st.binary(max_size=200),
    json_values.map(json.dumps),
    st.fixed_dictionaries(
        {"type": st.sampled_from(["command", "costmap", "stop"])},
        optional={"text": json_values, "on": json_values, "id": json_values},
    ).map(json.dumps),
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(frame=frames)
def test_any_frame_gets_at_most_one_answer_and_the_console_carries_on(loopback_console, frame):
    socket_url = loopback_console.url.replace("http://", "ws://") + "ws"

    async def exchange() -> list[dict]:
        async with websockets.connect(socket_url, open_timeout=10) as socket:
            await socket.send(frame)
            got = []
            # A cost-map switch is answered only when there is a plan: a command after it is answered.
            await socket.send(json.dumps({"type": "command", "id": "last", "text": ""}))
            while not got or got[-1].get("id") != "last":
                message = json.loads(await asyncio.wait_for(socket.recv(), timeout=10))
                if message["type"] in ("problem", "reply", "stopped"):
                    got.append(message)
            return got

    answers = asyncio.run(exchange())
    assert answers[-1]["type"] == "reply" and answers[-1]["reply"]["status"] == "error"
    assert len(answers) <= 2 and all(a["type"] in ("problem", "reply", "stopped") for a in answers[:-1])
    assert loopback_console.process.poll() is None
