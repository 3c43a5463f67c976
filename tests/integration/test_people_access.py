"""The teach and study pages behind the console's token, and their requests' bad input, over HTTP."""

from __future__ import annotations

import json
import urllib.error
import urllib.request
import uuid

import pytest
from support import bus_flags

from bench.views import start_view

pytestmark = pytest.mark.integration

TOKEN = "s3cret-" + uuid.uuid4().hex


def call(url: str, body: object = None, headers: dict[str, str] | None = None) -> tuple[int, dict, str]:
    """Status, headers and body of a GET (or a JSON POST when ``body`` is given); errors returned."""
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(
        url, data=data, headers={"Content-Type": "application/json", **(headers or {})}
    )
    try:
        with urllib.request.urlopen(request, timeout=10) as response:
            return response.status, dict(response.headers), response.read().decode()
    except urllib.error.HTTPError as error:
        return error.code, dict(error.headers), error.read().decode()


def test_the_pages_need_the_token_and_keep_it_for_their_requests(router_endpoint, tmp_path):
    console = start_view(
        "console",
        ["--host", "0.0.0.0", "--port", "0", "--profiles", str(tmp_path), *bus_flags(router_endpoint, "rp1")],
        env={"TBSNAV_CONSOLE_TOKEN": TOKEN},
    )
    try:
        base = console.url.split("?")[0].rstrip("/")
        assert call(f"{base}/study")[0] == 401
        assert call(f"{base}/teach/prompt?profile=alice")[0] == 401
        status, headers, page = call(f"{base}/study?token={TOKEN}")
        assert status == 200 and 'data-page="study"' in page
        cookie = headers["Set-Cookie"].split(";")[0]
        assert cookie.endswith(TOKEN)
        auth = {"Cookie": cookie}
        # No study given to this console: the page is told how to make one.
        status, _, body = call(f"{base}/study/state?participant=p1&device=abcdefgh1234", headers=auth)
        assert status == 400 and "tbsnav study new" in json.loads(body)["error"]
        # No world yet and no scene file: the teach page says what it waits for.
        status, _, body = call(f"{base}/teach/prompt?profile=alice", headers=auth)
        assert status == 400 and "--teach-scene" in json.loads(body)["error"]
        status, _, body = call(f"{base}/teach/prompt?profile=../x", headers=auth)
        assert status == 400 and "not a profile name" in json.loads(body)["error"]
        # Answers come as JSON from the console's own pages only.
        answer = {"profile": "alice", "token": "x", "answer": "1", "seconds": 1}
        status, _, body = call(f"{base}/teach/answer", answer, {**auth, "Origin": "http://evil.example"})
        assert status == 403
        status, _, body = call(f"{base}/teach/answer", answer, {**auth, "Content-Type": "text/plain"})
        assert status == 415
        status, _, body = call(f"{base}/teach/answer", answer, auth)
        assert status == 400 and "no longer known" in json.loads(body)["error"]
        status, _, body = call(f"{base}/teach/train", {"profile": "alice"}, auth)
        assert status == 400 and "no relation has 10 training answers" in json.loads(body)["error"]
        assert list(tmp_path.iterdir()) == []  # nothing was written
    finally:
        code, printed = console.stop()
    assert code == 0 and "Traceback" not in printed, printed
