"""The interactive chat's screen: a search's progress and answer arrive while the prompt waits."""

from __future__ import annotations

import queue
import threading

import pytest
from support import wait_until

from common import messages
from services.gateway.chat import PROMPT, ChatSession

pytestmark = pytest.mark.unit


class _Gateway:
    """Stands in for the ChatClient in this one unit test: a search answered when the test says so."""

    client_id = "chat-test"
    timeout = 5.0

    def __init__(self) -> None:
        self.progress: queue.Queue[messages.SearchProgress] = queue.Queue()
        self.answer = threading.Event()

    def follow_progress(self) -> None:
        pass

    def senses(self) -> bool:
        return False

    def send(self, text: str, *, search: bool | None = None) -> messages.CommandReply:
        assert self.answer.wait(10)
        return messages.CommandReply(
            stamp_ns=1, source="gateway", status="ok", message="found a person", command_id="s1", text=text
        )

    def stop(self, *, home: bool = False) -> None:
        pass


def _progress(command_id: str, step: int) -> messages.SearchProgress:
    pose = messages.Pose(x=0.0, y=0.0, yaw=0.0)
    return messages.SearchProgress(
        stamp_ns=step,
        source="executive",
        command_id=command_id,
        client="chat-test",
        step=step,
        pose=pose,
        covered=0.5,
        driven_m=1.0,
        next=None,
        message=f"step {step} of {command_id}",
    )


def test_a_prompt_follows_every_line_printed_while_it_waits_and_no_progress_follows_the_answer():
    gateway = _Gateway()
    screen: list[str] = []
    lock = threading.Lock()

    def shown(line: str) -> bool:
        with lock:
            return line in screen

    def output(text: str) -> None:
        with lock:
            screen.append(text)

    def show_prompt() -> None:
        output(PROMPT)

    reads = iter(["search for the person behind the building", None])

    def read(prompt: str) -> str:
        output(prompt)
        line = next(reads)
        if line is not None:
            return line
        gateway.progress.put(_progress("s1", 1))
        wait_until(lambda: shown("  step 1 of s1"), 10, "the first progress line")
        gateway.answer.set()
        wait_until(lambda: shown("[ok] found a person"), 10, "the answer")
        gateway.progress.put(_progress("s1", 2))  # late: it was sent before the answer, it came after
        gateway.progress.put(_progress("s2", 1))  # the next search's, so printed: the late one was handled
        wait_until(lambda: shown("  step 1 of s2"), 10, "the next search's progress")
        raise EOFError

    session = ChatSession(gateway, output=output, erase_prompt=lambda: None, show_prompt=show_prompt)  # type: ignore[arg-type]
    session.run(read)
    answer = screen.index("[ok] found a person")
    assert screen[answer + 1] == PROMPT, screen
    assert screen[screen.index("  step 1 of s1") + 1] == PROMPT, screen
    assert "  step 2 of s1" not in screen, screen


def test_a_reply_says_how_many_waypoints_in_words_that_agree_with_the_count():
    from services.gateway.chat import format_reply

    def reply(points: list[tuple[float, float]]) -> messages.CommandReply:
        path = messages.PathSummary(waypoints=points, length_m=0.0, cost=0.0)
        return messages.command_reply("gateway", "ok", "Navigating.", path=path)

    assert "path: 1 waypoint, at (10.0, 0.0)" in format_reply(reply([(10.0, 0.0)]))
    many = format_reply(reply([(10.0, 0.0), (10.0, 5.0)]))
    assert "path: 2 waypoints from (10.0, 0.0) to (10.0, 5.0)" in many
