"""The chat client: people type TBS commands, the robot answers (``tbsnav chat``)."""

from __future__ import annotations

import json
import math
import queue
import sys
import threading
import uuid
from collections.abc import Callable
from pathlib import Path

import zenoh

from common import codec, messages
from common.bus import DEFAULT_SEARCH_TIMEOUT_S, Node, QueryFailed
from common.codec import MessageError
from common.geometry import centroid
from common.keys import Keys
from common.labels import label_words
from common.scene import Pose
from common.tbs import is_search
from common.world import World, WorldError, pose_from_message, world_from_message

__all__ = ["HELP", "PROMPT", "ChatClient", "ChatSession", "format_reply"]

HELP = """\
Type a command, e.g.:  navigate covertly around the building to the car left of the fire hydrant
  /scene          what the robot sees: each object, its labels and position
  /scene FILE.png the same, as a picture
  /stop           stop the robot: a running command ends and says what it covered (Ctrl-C too)
  /home           stop, and drive the robot back to where it started
  /help           this help
  /quit           leave (Ctrl-D works too)
After a question ("Which car do you mean?") answer with a number, "the first one" or an object id.
A search ("search for the person behind the building") runs while you type: its progress is shown,
its answer comes when it ends; a new command or /stop cancels it. When the robot senses as it drives,
every command runs that way."""


class ChatClient(Node):
    """A client of the gateway: sends text, returns the CommandReply."""

    name = "chat"

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        *,
        client_id: str | None = None,
        timeout: float = 10.0,
        via: str | None = None,
        search_timeout: float = DEFAULT_SEARCH_TIMEOUT_S,
    ):
        super().__init__(session, keys, via=via)
        self.client_id = client_id or f"chat-{uuid.uuid4().hex[:8]}"
        self.timeout = timeout
        self.search_timeout = search_timeout
        self._world = self.asker("world")
        self._pose = self.asker("pose")
        self.declare_stop()
        self.progress: queue.Queue[messages.SearchProgress] = queue.Queue()
        """This client's searches' progress, as it arrives (see :meth:`follow_progress`)."""
        self._progress_subscriber: zenoh.Subscriber | None = None

    def follow_progress(self) -> None:
        """Subscribe the progress of this client's searches; each goes into :attr:`progress`."""
        if self._progress_subscriber is not None:
            return
        _, key = self._endpoint("subscribes", "search_progress")

        def on_sample(sample: zenoh.Sample) -> None:
            try:
                message = codec.decode(sample.payload.to_bytes(), messages.SearchProgress)
            except MessageError:
                return
            if message.client == self.client_id:
                self.progress.put(message)

        self._progress_subscriber = self.session.declare_subscriber(key, on_sample)

    def close(self) -> None:
        """Undeclare the progress subscription and the publishers."""
        if self._progress_subscriber is not None:
            self._progress_subscriber.undeclare()
            self._progress_subscriber = None
        super().close()

    def stop(self, *, home: bool = False) -> None:
        """Stop the robot: the running search is cancelled and answers what it covered; ``home``: then
        drive it back to its start."""
        self.stop_robot(self.client_id, home=home)

    def senses(self) -> bool:
        """Whether perception senses as the robot drives (then every command runs with the robot in the
        loop and answers when it ends); False when the world cannot be had."""
        try:
            return self.world().mode == "sensed"
        except QueryFailed:
            return False

    def send(self, text: str, *, search: bool | None = None) -> messages.CommandReply:
        """Send one line to the gateway and return its reply, or the ``error`` reply made here when the
        gateway did not give one (:meth:`common.bus.Node.send_command`; see :meth:`answered`).

        A search waits up to ``search_timeout`` (its answer comes when it
        ends), and so does every command when perception senses as the robot
        drives (:meth:`senses`: the robot is in the loop); anything else
        ``timeout``; ``search`` says which, when the caller knows already.
        """
        if search is None and not is_search(text) and self.senses():
            search = True
        return self.send_command(
            text, self.client_id, self.timeout, search_timeout=self.search_timeout, search=search
        )

    def answered(self, reply: messages.CommandReply) -> bool:
        """Whether a reply of :meth:`send` came from the gateway (rather than made here for a failure)."""
        return reply.source != self.name

    def world(self) -> World:
        """The world perception currently publishes; raises ``QueryFailed`` without perception."""
        message = self._world.ask(timeout=self.timeout)
        assert isinstance(message, messages.WorldModel)
        try:
            return world_from_message(message)
        except WorldError as error:
            raise QueryFailed(self._world.key, "malformed", str(error)) from None

    def pose(self) -> Pose:
        """The robot's pose as perception reports it; raises ``QueryFailed`` without perception."""
        message = self._pose.ask(timeout=self.timeout)
        assert isinstance(message, messages.RobotPose)
        return pose_from_message(message)


def format_reply(reply: messages.CommandReply) -> str:
    """A reply as a person reads it in the chat."""
    status = reply.status
    lines = [f"[{status}] {reply.message}"]
    if status == "clarify":
        return lines[0]
    path = reply.path
    if status == "ok" and path is not None and path.waypoints:
        points = path.waypoints
        if len(points) == 1:  # already there: a path of one point goes nowhere
            lines.append(f"  path: 1 waypoint, at {_point(points[0])}")
        else:
            lines.append(f"  path: {len(points)} waypoints from {_point(points[0])} to {_point(points[-1])}")
    if status == "ok" and reply.candidates:
        others = ", ".join(f"{c.id} ({c.probability:.2f})" for c in reply.candidates)
        lines.append(f"  next candidates: {others}")
    if status == "timeout" and reply.missing_services:
        lines.append(f"  start the missing services: {', '.join(reply.missing_services)}")
    return "\n".join(lines)


def _point(point: list[float]) -> str:
    return f"({point[0]:.1f}, {point[1]:.1f})"


def world_listing(world: World) -> str:
    """The objects of a world as a table a person reads."""
    rows = [f"{len(world.objects)} objects (world {world.seq}, {world.mode}):"]
    for obj in world.objects:
        x, y = centroid(obj.points)
        labels = ", ".join(
            f"{label_words(k)} {v:.2f}" for k, v in sorted(obj.labels.items(), key=lambda kv: -kv[1])
        )
        rows.append(f"  {obj.id:>4}  at ({x:5.1f}, {y:5.1f})  {labels or 'unknown (no labels)'}")
    return "\n".join(rows)


PROMPT = "tbsnav> "


def _erase_prompt() -> None:
    """Clear the terminal line holding the prompt, so that a line printed meanwhile takes its place."""
    if sys.stdout.isatty():
        sys.stdout.write("\r\x1b[K")


def _show_prompt() -> None:
    """Show the prompt again, with what the person had typed so far (where readline knows it)."""
    typed = ""
    try:
        import readline

        typed = readline.get_line_buffer()
    except ImportError:  # pragma: no cover - platforms without readline
        pass
    sys.stdout.write(PROMPT + typed)
    sys.stdout.flush()


class ChatSession:
    """The interactive loop: commands to the gateway, slash commands handled here.

    A search's progress and answer arrive while the person may be typing at
    the prompt: each such line takes the prompt's place (``erase_prompt``)
    and the prompt follows it again (``show_prompt``), so that the last
    thing on screen is always a prompt. Progress of a search already
    answered is not printed: it would come after its answer.
    """

    def __init__(
        self,
        client: ChatClient,
        output: Callable[[str], None] = print,
        draw_scene: Callable[[World, Path], None] | None = None,
        *,
        erase_prompt: Callable[[], None] = _erase_prompt,
        show_prompt: Callable[[], None] = _show_prompt,
    ) -> None:
        self.client = client
        self.output = output
        self.draw_scene = draw_scene
        self.erase_prompt = erase_prompt
        self.show_prompt = show_prompt
        self.searches: list[threading.Thread] = []
        """Searches sent from this session, each waiting for its answer on a thread of its own."""
        self._printer: threading.Thread | None = None
        self._lock = threading.Lock()
        self._prompting = False
        self._answered: set[str] = set()
        """Command ids of the searches already answered: their late progress is dropped."""

    def _print_meanwhile(self, text: str) -> None:
        """Print a line that arrived while the prompt may be waiting (call with the lock held)."""
        if self._prompting:
            self.erase_prompt()
            self.output(text)
            self.show_prompt()
        else:
            self.output(text)

    def handle(self, line: str) -> bool:
        """Handle one line; returns False when the person asked to leave."""
        line = line.strip()
        if not line:
            return True
        if line in ("/quit", "/exit"):
            self._stop_searches()
            return False
        if line == "/help":
            self.output(HELP)
        elif line == "/stop":
            self.client.stop()
            self.output("stop sent")
        elif line == "/home":
            self.client.stop(home=True)
            self.output("stop sent; the robot drives back to its start")
        elif line.startswith("/scene"):
            self._scene(line[len("/scene") :].strip())
        elif line.startswith("/"):
            self.output(f"unknown command {line.split()[0]}; /help lists them")
        elif is_search(line) or self.client.senses():  # the gateway parses the line as it enters
            self._search(line)
        else:
            self.output(format_reply(self.client.send(line, search=False)))
        return True

    def _search(self, line: str) -> None:
        """Send a search and keep the prompt: progress and the answer are printed as they come."""
        self.client.follow_progress()
        if self._printer is None:
            self._printer = threading.Thread(target=self._print_progress, name="chat-progress", daemon=True)
            self._printer.start()

        def answer() -> None:
            reply = self.client.send(line, search=True)
            with self._lock:
                self._answered.add(reply.command_id)
                self._print_meanwhile(format_reply(reply))

        thread = threading.Thread(target=answer, name="chat-search", daemon=True)
        self.searches.append(thread)
        doing = "searching" if is_search(line) else "driving"
        self.output(f"{doing}; progress follows (/stop, Ctrl-C or a new command cancels)")
        thread.start()

    def _print_progress(self) -> None:
        while True:
            progress = self.client.progress.get()
            with self._lock:
                if progress.command_id not in self._answered:
                    self._print_meanwhile(f"  {progress.message}")

    def wait(self, timeout: float | None = None) -> None:
        """Wait for the searches sent from this session to be answered."""
        for thread in self.searches:
            thread.join(timeout)

    def _stop_searches(self) -> None:
        # Leaving must not close the session under a search's query, nor leave the robot searching for
        # nobody: stop it, and wait for its answer (the cancelled search's coverage).
        if any(thread.is_alive() for thread in self.searches):
            self.output("a search is running: stopping it before leaving")
            self.client.stop()
            self.wait(self.client.timeout)

    def _scene(self, target: str) -> None:
        try:
            world = self.client.world()
        except QueryFailed as error:
            self.output(f"cannot see the world: {error}. Is perception running?")
            return
        self.output(world_listing(world))
        try:
            pose = self.client.pose()
        except QueryFailed:
            pass
        else:
            self.output(f"robot at ({pose.x:.1f}, {pose.y:.1f}), facing {math.degrees(pose.yaw):.0f}°")
        if target:
            if self.draw_scene is None:
                self.output("pictures are not available here")
                return
            self.draw_scene(world, Path(target))
            self.output(f"picture written to {target}")

    def run(self, read: Callable[[str], str] = input) -> None:
        """Read lines until /quit or end of input (then wait for the searches still running)."""
        self.output(f"tbsnav chat as {self.client.client_id}; /help for help")
        while True:
            try:
                with self._lock:
                    self._prompting = True
                try:
                    line = read(PROMPT)
                finally:
                    with self._lock:
                        self._prompting = False
            except EOFError:
                self.output("")
                # Lines piped in: their searches still answer before the chat leaves.
                self.wait()
                return
            except KeyboardInterrupt:
                self.output("")
                if any(thread.is_alive() for thread in self.searches):
                    # Ctrl-C ends the running command, as /stop does: the robot must not drive on.
                    self.client.stop()
                    self.output("stop sent")
                continue
            if not self.handle(line):
                return


def reply_json(reply: messages.CommandReply) -> str:
    """One reply as one line of JSON, for scripts: the message as it travels."""
    return json.dumps(codec.to_builtins(reply), separators=(",", ":"))
