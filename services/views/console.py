"""The web console's server (aiohttp): the page, its files, and one WebSocket per page for chat and map."""

from __future__ import annotations

import asyncio
import contextlib
import functools
import hmac
import ipaddress
import json
import logging
import math
import uuid
from collections.abc import Awaitable, Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from importlib import resources
from typing import Any, Protocol

from aiohttp import WSMsgType, web

from common import codec, messages
from common.tbs import is_search
from services.views.handoff import Handoff
from services.views.link import LATEST
from services.views.state import Update, ViewState, cost_map_request_of

__all__ = [
    "COOKIE",
    "SOURCE",
    "STATIC_FILES",
    "Bus",
    "Console",
    "ConsoleSettings",
    "is_loopback",
    "page_files",
]

log = logging.getLogger("tbsnav.console")

SOURCE = "console"
"""The name the console's own messages carry (its declaration in deploy/system.toml)."""

COOKIE = "tbsnav_console"
"""The cookie that carries the token after the first page load (so the page's files and socket carry it)."""

STATIC_FILES = {"console.css": "text/css", "console.js": "text/javascript", "map.js": "text/javascript"}
"""The page's files besides index.html, and their content types."""

MAX_SOCKET_MESSAGE = 256 * 1024
"""Largest message a page may send (a command is at most 100,000 characters)."""

OUTBOX = 1000
"""Updates queued for one page; a page that falls this far behind is closed (it reconnects afresh)."""

_COMMAND_WORKERS = 8
"""Commands (and cost-map queries) in flight at once; each waits on the bus in a thread (a search for as
long as it runs: one at a time runs, a new command cancels it)."""


class Bus(Protocol):
    """What the console asks of the system (the link of :mod:`services.views.link`)."""

    def send(self, text: str, client: str, *, search: bool | None = None) -> messages.CommandReply:
        """Send a command as ``client`` (``search``: whether it is one, as read already); the gateway's
        reply (or one saying it did not answer)."""
        ...

    def cost_map(self, request: messages.CostMapRequest) -> messages.CostMap:
        """Planning's cost map; raises when there is none."""
        ...

    def stop(self, client: str) -> None:
        """Stop the robot as ``client``: the running search is cancelled and answers what it covered."""
        ...


def is_loopback(host: str) -> bool:
    """Whether ``host`` (a name or an address to bind to) is this machine only."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def page_files() -> dict[str, bytes]:
    """The page as shipped: ``index.html`` and :data:`STATIC_FILES`, by name."""
    folder = resources.files("services.views") / "static"
    return {name: (folder / name).read_bytes() for name in ("index.html", *STATIC_FILES)}


@dataclass(frozen=True)
class ConsoleSettings:
    """Where the console listens and who may use it: a ``token`` (required off loopback) that the page's
    address carries once (``/?token=…``) and a cookie after."""

    host: str = "127.0.0.1"
    port: int = 8080
    token: str | None = None

    def __post_init__(self) -> None:
        if not is_loopback(self.host) and not self.token:
            raise ValueError(
                f"--host {self.host} lets other machines reach the console (and command the robot): "
                "give a token with --token or TBSNAV_CONSOLE_TOKEN (e.g. `openssl rand -hex 16`)"
            )


@dataclass(eq=False)
class _Page:
    """One connected page: its socket, its dialogue's client id, what it still has to be sent."""

    socket: web.WebSocketResponse
    client: str
    outbox: asyncio.Queue[str]
    wants_cost_map: bool = False


def _json(update: Update) -> str:
    return json.dumps(update, separators=(",", ":"), allow_nan=False)


def _page_json(text: str) -> Any:
    """A page's message as JSON whose numbers are all finite, so that an answer echoing one (its ``id``)
    is JSON too; NaN, Infinity and numbers beyond a float raise ``ValueError``."""

    def refuse(word: str) -> float:
        raise ValueError(f"{word} is not a JSON number")

    def finite(digits: str) -> float:
        value = float(digits)
        if not math.isfinite(value):
            raise ValueError(f"{digits} is beyond a float")
        return value

    return json.loads(text, parse_constant=refuse, parse_float=finite)


class Console:
    """The web console: serves the page and keeps every connected page up to date.

    The bus side offers records to :attr:`handoff` from Zenoh's threads
    (``deliver``); one task on the event loop takes them into the
    :class:`~services.views.state.ViewState` and sends each update to every
    page. Commands and cost-map queries wait on the bus in worker threads.
    """

    def __init__(self, state: ViewState, settings: ConsoleSettings, bus: Bus | None = None) -> None:
        self.state = state
        self.settings = settings
        self.bus = bus
        """Where commands and cost-map queries go; set before :meth:`start`."""
        self.files = page_files()
        self.pages: set[_Page] = set()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._arrived = asyncio.Event()
        self.handoff = Handoff(self._wake, latest=LATEST)
        self._workers = ThreadPoolExecutor(_COMMAND_WORKERS, thread_name_prefix="console-bus")
        self._tasks: set[asyncio.Future[Any]] = set()
        self._runner: web.AppRunner | None = None
        self.port: int | None = None
        self.mounts: list[Callable[[web.Application], None]] = []
        """Further pages to add to the application (the teach and study pages), each given the app."""

    # -- the hand-off from the bus --
    def deliver(self, kind: str, record: Any) -> None:
        """Take a record from the bus (any thread; returns at once)."""
        if not self.handoff.offer(kind, record):
            log.warning("dropped a %s: the console is %d items behind", kind, len(self.handoff))

    def _wake(self) -> None:
        loop = self._loop
        if loop is not None and not loop.is_closed():
            loop.call_soon_threadsafe(self._arrived.set)

    async def _consume(self) -> None:
        while True:
            await self._arrived.wait()
            self._arrived.clear()
            for kind, record in self.handoff.take():
                try:
                    updates = self._apply(kind, record)
                except Exception:  # a bug in one message's handling must not stop the pages' updates
                    log.exception("taking a %s failed", kind)
                    continue
                for update in updates:
                    self.broadcast(update)

    def _apply(self, kind: str, record: Any) -> list[Update]:
        state = self.state
        takers: dict[str, Callable[[Any], Update | list[Update] | None]] = {
            "world": state.take_world,
            "pose": state.take_pose,
            "grounding": state.take_grounding,
            "plan": state.take_plan,
            "view": state.take_view,
            "search": state.take_search_request,
            "search_progress": state.take_search_progress,
            "search_result": state.take_search_result,
            "error_all": state.take_error,
            "alive": lambda change: state.take_liveliness(*change),
        }
        if kind not in takers:  # pragma: no cover - the link delivers only the kinds above
            raise ValueError(f"unknown kind {kind!r}")
        update = takers[kind](record)
        if kind == "plan" and update is not None and any(page.wants_cost_map for page in self.pages):
            self._spawn(self._fetch_cost_map(record))
        if update is None:
            return []
        return update if isinstance(update, list) else [update]

    def broadcast(self, update: Update) -> None:
        """Queue an update for every page; a page too far behind is closed (it reconnects afresh)."""
        text = _json(update)
        for page in list(self.pages):
            self._queue(page, text)

    def _queue(self, page: _Page, text: str) -> None:
        try:
            page.outbox.put_nowait(text)
        except asyncio.QueueFull:
            log.warning("page of %s fell %d updates behind; closing it", page.client, OUTBOX)
            self.pages.discard(page)
            self._spawn(page.socket.close(code=1013, message=b"too far behind; reconnect"))

    def _spawn(self, work: Awaitable[Any]) -> None:
        task = asyncio.ensure_future(work)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def _fetch_cost_map(self, plan: messages.Plan) -> None:
        request = cost_map_request_of(plan, source=SOURCE)
        loop = asyncio.get_running_loop()
        assert self.bus is not None, "the console has no bus"
        try:
            cost_map = await loop.run_in_executor(self._workers, self.bus.cost_map, request)
        except Exception as error:  # no planning, or it refused: the page says so
            self.broadcast({"type": "costmap_failed", "command_id": plan.command_id, "message": str(error)})
            return
        update = self.state.take_cost_map(cost_map, plan)
        if update is not None:
            self.broadcast(update)

    # -- the web side --
    def app(self) -> web.Application:
        """The aiohttp application: ``/`` (the page), ``/console.css``, ``/console.js`` and ``/ws``."""
        app = web.Application(middlewares=[self._guard], client_max_size=MAX_SOCKET_MESSAGE)
        app.router.add_get("/", self._index)
        for name in STATIC_FILES:
            app.router.add_get(f"/{name}", self._static)
        app.router.add_get("/ws", self._socket)
        for mount in self.mounts:
            mount(app)
        return app

    def _allowed_hosts(self) -> set[str] | None:
        """The Host headers accepted on loopback (against DNS rebinding); ``None``: any."""
        if not is_loopback(self.settings.host):
            return None
        port = self.port or self.settings.port
        return {f"{name}:{port}" for name in ("127.0.0.1", "localhost", "[::1]")}

    def _token_ok(self, request: web.Request) -> bool:
        token = self.settings.token
        if not token:
            return True
        given = request.query.get("token") or request.cookies.get(COOKIE) or ""
        return hmac.compare_digest(given.encode(), token.encode())

    @web.middleware
    async def _guard(
        self, request: web.Request, handler: Callable[[web.Request], Awaitable[web.StreamResponse]]
    ) -> web.StreamResponse:
        allowed = self._allowed_hosts()
        if allowed is not None and request.host not in allowed:
            return web.Response(status=421, text=f"this console answers only as {sorted(allowed)[0]}\n")
        if not self._token_ok(request):
            return web.Response(
                status=401,
                text="This console needs its token: open the address `tbsnav console` printed "
                "(it ends in ?token=...).\n",
            )
        origin = request.headers.get("Origin")
        if request.path == "/ws" and origin is not None and origin != f"{request.scheme}://{request.host}":
            return web.Response(status=403, text=f"a page from {origin} may not use this console\n")
        response = await handler(request)
        if self.settings.token and request.query.get("token") and isinstance(response, web.Response):
            # Any page opened with the token (/teach?token=…, /study?token=…) keeps it for its requests.
            response.set_cookie(COOKIE, self.settings.token, httponly=True, samesite="Strict")
        response.headers["Cache-Control"] = "no-store"
        response.headers["X-Content-Type-Options"] = "nosniff"
        response.headers["Referrer-Policy"] = "no-referrer"
        return response

    async def _index(self, request: web.Request) -> web.Response:
        response = web.Response(body=self.files["index.html"], content_type="text/html", charset="utf-8")
        response.headers["Content-Security-Policy"] = (
            "default-src 'self'; img-src 'self' data:; connect-src 'self'; frame-ancestors 'none'"
        )
        if self.settings.token:
            response.set_cookie(COOKIE, self.settings.token, httponly=True, samesite="Strict")
        return response

    async def _static(self, request: web.Request) -> web.Response:
        name = request.path.lstrip("/")
        return web.Response(body=self.files[name], content_type=STATIC_FILES[name], charset="utf-8")

    async def _socket(self, request: web.Request) -> web.WebSocketResponse:
        socket = web.WebSocketResponse(heartbeat=20, max_msg_size=MAX_SOCKET_MESSAGE)
        await socket.prepare(request)
        page = _Page(socket, f"console-{uuid.uuid4().hex[:8]}", asyncio.Queue(OUTBOX))
        self.pages.add(page)
        self._queue(page, _json({"type": "hello", "client": page.client, "robot": self.state.robot}))
        for update in self.state.snapshot():
            self._queue(page, _json(update))
        writer = asyncio.ensure_future(self._write(page))
        try:
            async for frame in socket:
                if frame.type == WSMsgType.TEXT:
                    self._take(page, frame.data)
                elif frame.type == WSMsgType.BINARY:
                    self._queue(page, _json({"type": "problem", "message": "send text frames of JSON"}))
                elif frame.type == WSMsgType.ERROR:
                    break
        finally:
            self.pages.discard(page)
            writer.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await writer
        return socket

    async def _write(self, page: _Page) -> None:
        while True:
            text = await page.outbox.get()
            try:
                await page.socket.send_str(text)
            except ConnectionError:
                return

    def _take(self, page: _Page, data: str) -> None:
        """One message from a page: a command, a stop, or the cost-map overlay switched on or off."""
        try:
            message = _page_json(data)
        except (ValueError, RecursionError) as error:
            self._queue(
                page, _json({"type": "problem", "message": f"not a console message (expected JSON): {error}"})
            )
            return
        if not isinstance(message, dict) or "type" not in message:
            self._queue(
                page, _json({"type": "problem", "message": 'not a console message (expected {"type": …})'})
            )
            return
        kind = message["type"]
        if kind == "command" and isinstance(message.get("text"), str):
            self._spawn(self._command(page, message.get("id"), message["text"]))
        elif kind == "stop":
            self._spawn(self._stop(page, message.get("id")))
        elif kind == "costmap" and isinstance(message.get("on"), bool):
            page.wants_cost_map = message["on"]
            plan = self.state.plan
            if page.wants_cost_map and plan is not None and self.state.cost_map is None:
                self._spawn(self._fetch_cost_map(plan))
        else:
            self._queue(page, _json({"type": "problem", "message": f"unknown console message {kind!r}"}))

    async def _command(self, page: _Page, command_id: Any, text: str) -> None:
        loop = asyncio.get_running_loop()
        assert self.bus is not None, "the console has no bus"
        search = is_search(text)
        if search:  # its answer comes when it ends: the page shows its progress meanwhile
            self._queue(page, _json({"type": "searching", "id": command_id}))
        send = functools.partial(self.bus.send, text, page.client, search=search)
        reply = await loop.run_in_executor(self._workers, send)
        if page in self.pages:
            self._queue(page, _json({"type": "reply", "id": command_id, "reply": codec.to_builtins(reply)}))

    async def _stop(self, page: _Page, request_id: Any) -> None:
        loop = asyncio.get_running_loop()
        assert self.bus is not None, "the console has no bus"
        answer = {"type": "stopped", "id": request_id, "sent": True, "message": "stop sent"}
        try:
            await loop.run_in_executor(self._workers, self.bus.stop, page.client)
        except Exception as error:  # the publisher is gone (the console stopping): the page says so
            answer.update(sent=False, message=f"stop not sent: {error}")
        self._queue(page, _json(answer))

    # -- lifecycle --
    async def start(self) -> None:
        """Listen on the configured host and port (port 0: any free one, see :attr:`port`)."""
        self._loop = asyncio.get_running_loop()
        self._spawn(self._consume())
        if len(self.handoff):
            self._arrived.set()
        self._runner = web.AppRunner(self.app(), access_log=None, handle_signals=False)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.settings.host, self.settings.port)
        await site.start()
        server = site._server
        sockets = getattr(server, "sockets", None) or []
        self.port = sockets[0].getsockname()[1] if sockets else self.settings.port

    def url(self) -> str:
        """The page's address, with the token when there is one."""
        host = self.settings.host
        shown = "127.0.0.1" if host in ("0.0.0.0", "::") else host
        shown = f"[{shown}]" if ":" in shown else shown
        query = f"?token={self.settings.token}" if self.settings.token else ""
        return f"http://{shown}:{self.port}/{query}"

    async def stop(self) -> None:
        """Close every page's socket, stop listening, end the tasks and the workers."""
        for page in list(self.pages):
            with contextlib.suppress(Exception):
                await page.socket.close(code=1001, message=b"console stopping")
        if self._runner is not None:
            await self._runner.cleanup()
        for task in list(self._tasks):
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        self._workers.shutdown(wait=False, cancel_futures=True)
