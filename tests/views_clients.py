"""Clients of the operator's views, as their users' programs speak to them: a browser page and the
Foxglove protocol. Tests use them in-process; ``python -c`` runs :func:`main` in another host's
network namespace (see tests/netns.py)."""

from __future__ import annotations

import asyncio
import base64
import json
import re
import struct
import sys
import tempfile
import time
from pathlib import Path

import websockets
from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory
from playwright.sync_api import Locator, Page, expect, sync_playwright

from bench.views import chromium

SUBPROTOCOLS = ["foxglove.websocket.v1", "foxglove.sdk.v1"]
"""What Foxglove's apps offer: the protocol's first name, and the name foxglove-sdk's server answers to
(the same protocol, renamed; Lichtblick and Foxglove offer both)."""

WAIT_S = 30.0
"""Deadline (s) for each answer of the Foxglove bridge."""

REPLY_MS = 30_000
"""Deadline (ms) for a reply to show on the console's page (two shared cores; usually well under a second)."""

MESSAGE_DATA, SERVICE_CALL_REQUEST, SERVICE_CALL_RESPONSE = 0x01, 0x02, 0x03
"""Binary opcodes of the protocol: server message data, client service call, server service response."""


class FoxgloveClient:
    """The client side of the Foxglove WebSocket protocol, just enough for a test."""

    def __init__(self, socket: websockets.ClientConnection) -> None:
        self.socket = socket
        self.server_info: dict = {}
        self.channels: dict[str, dict] = {}
        self.services: dict[str, dict] = {}
        self._decoders = DecoderFactory()
        self._subscribed: dict[int, dict] = {}
        self._calls = 0
        self._held: list[bytes] = []  # message data that came while a call waited for its answer

    async def handshake(self) -> None:
        """Read the server's info and advertisements (channels and services)."""
        while not (self.server_info and self.channels and self.services):
            message = json.loads(await asyncio.wait_for(self.socket.recv(), WAIT_S))
            if message["op"] == "serverInfo":
                self.server_info = message
            elif message["op"] == "advertise":
                self.channels.update({c["topic"]: c for c in message["channels"]})
            elif message["op"] == "advertiseServices":
                self.services.update({s["name"]: s for s in message["services"]})

    async def subscribe(self, *topics: str) -> None:
        subscriptions = []
        for topic in topics:
            channel = self.channels[topic]
            subscription = len(self._subscribed) + 1
            self._subscribed[subscription] = channel
            subscriptions.append({"id": subscription, "channelId": channel["id"]})
        await self.socket.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    def _decode(self, channel: dict, payload: bytes):
        schema = Schema(
            id=channel["id"],
            name=channel["schemaName"],
            encoding=channel["schemaEncoding"],
            data=base64.b64decode(channel["schema"]),
        )
        decoder = self._decoders.decoder_for(channel["encoding"], schema)
        assert decoder is not None, channel
        return decoder(payload)

    async def _frame(self, deadline: float, what: str) -> str | bytes:
        try:
            return await asyncio.wait_for(self.socket.recv(), max(0.0, deadline - time.monotonic()))
        except TimeoutError:
            raise AssertionError(f"no {what} within {WAIT_S:g} s") from None

    async def next_message(self, topic: str, where=lambda message: True):
        """The next message on a subscribed topic satisfying ``where``, decoded from its protobuf."""
        deadline = time.monotonic() + WAIT_S
        while True:
            frame = self._held.pop(0) if self._held else await self._frame(deadline, f"message on {topic}")
            if isinstance(frame, str) or frame[0] != MESSAGE_DATA:
                continue
            subscription, _log_time = struct.unpack_from("<IQ", frame, 1)
            channel = self._subscribed[subscription]
            if channel["topic"] == topic:
                message = self._decode(channel, frame[13:])
                if where(message):
                    return message

    async def call(self, service: str, request: dict) -> dict:
        """Call a service with a JSON request; its JSON response (a failure raises AssertionError)."""
        self._calls += 1
        call_id, service_id, encoding = self._calls, self.services[service]["id"], b"json"
        body = json.dumps(request).encode()
        header = struct.pack("<BIII", SERVICE_CALL_REQUEST, service_id, call_id, len(encoding))
        await self.socket.send(header + encoding + body)
        deadline = time.monotonic() + WAIT_S
        while True:
            frame = await self._frame(deadline, f"answer from {service}")
            if isinstance(frame, str):
                message = json.loads(frame)
                if message["op"] == "serviceCallFailure" and message["callId"] == call_id:
                    raise AssertionError(message["message"])
                continue
            if frame[0] == MESSAGE_DATA:
                self._held.append(frame)
            elif frame[0] == SERVICE_CALL_RESPONSE:
                _, answered, length = struct.unpack_from("<III", frame, 1)
                if answered == call_id:
                    assert frame[13 : 13 + length] == b"json"
                    return json.loads(frame[13 + length :])


def foxglove_session(bridge_url: str, scenario) -> object:
    """Connect, shake hands, run ``scenario(client)``; what it returns."""

    async def main():
        async with websockets.connect(bridge_url, subprotocols=SUBPROTOCOLS, open_timeout=WAIT_S) as socket:
            client = FoxgloveClient(socket)
            await client.handshake()
            return socket.subprotocol, await scenario(client)

    return asyncio.run(main())


def gateway_chip(page: Page) -> Locator:
    """The console's status chip of the gateway (class ``alive`` while it is up)."""
    return page.locator('#status [data-service="gateway"]')


def type_on_page(page: Page, text: str) -> Locator:
    """Type ``text`` in the Command box and press Enter; the history's entry it made (that one, even when
    more come after it)."""
    entries = page.locator("#history .entry")
    before = entries.count()
    box = page.get_by_role("textbox", name="Command")
    box.fill(text)
    box.press("Enter")
    expect(entries).to_have_count(before + 1)
    return entries.nth(before)


def send_on_page(page: Page, text: str) -> Locator:
    """Type ``text`` in the Command box and press Enter; the reply's box once it is no longer sending."""
    reply = type_on_page(page, text).locator(".reply")
    expect(reply).not_to_have_class(re.compile(r"\bsending\b"), timeout=REPLY_MS)
    return reply


def command_on_console(url: str, text: str) -> dict:
    """Send ``text`` on the console's page at ``url`` in Chromium: its status and its path's point count."""
    with sync_playwright() as playwright, tempfile.TemporaryDirectory() as profile:
        context = chromium(playwright, Path(profile))
        try:
            page = context.new_page()
            page.goto(url)
            expect(gateway_chip(page)).to_have_class(re.compile(r"\balive\b"), timeout=REPLY_MS)
            reply = send_on_page(page, text)
            status = (reply.locator(".status").text_content() or "").strip()
            path = page.locator("#path polyline.path")
            if status == "ok":
                expect(path).to_have_count(1, timeout=REPLY_MS)
            points = path.get_attribute("points") if status == "ok" else None
            return {"status": status, "path_points": len(points.split()) if points else 0}
        finally:
            context.close()


def command_on_foxglove(url: str, service: str, text: str) -> dict:
    """Call the bridge's command ``service`` at ``url`` with ``text``: its status and waypoint count."""

    async def command(client: FoxgloveClient) -> dict:
        reply = await client.call(service, {"text": text})
        return {"status": reply["status"], "waypoints": len((reply.get("path") or {}).get("waypoints", []))}

    _, answer = foxglove_session(url, command)
    return answer


def main(argv: list[str]) -> int:
    """``console URL TEXT`` or ``foxglove URL SERVICE TEXT``: send one command through that view and
    print one JSON line (``{"view", "status", ...}``)."""
    view, url, *rest = argv
    answer = command_on_console(url, *rest) if view == "console" else command_on_foxglove(url, *rest)
    print(json.dumps({"view": view, **answer}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
