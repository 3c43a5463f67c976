"""``tbsnav demo``: the whole system on the default scene, a short chat, and a picture of the answer."""

from __future__ import annotations

import argparse
import socket
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from common import stopping
from common.bus import open_session
from common.keys import Keys
from services.system.supervisor import (
    Launcher,
    LaunchError,
    Output,
    StartInterrupted,
    client_config,
    router_endpoint,
    service_args_from,
)

if TYPE_CHECKING:
    from common.messages import CommandReply

__all__ = ["DEMO_SCRIPT", "DemoStep", "demo", "run_script"]


@dataclass(frozen=True)
class DemoStep:
    """One line the demo types, and the reply status it expects."""

    text: str
    expect: str
    why: str


DEMO_SCRIPT: tuple[DemoStep, ...] = (
    DemoStep("Navigate to Building right of Traffic Cone", "ok", "Table I of the paper: object 9"),
    DemoStep("Navigate to the car behnid the grass", "error", "a typo: the reply points at it"),
    DemoStep("Navigate to the car", "clarify", "there are five cars"),
    DemoStep("the first one", "ok", "the answer to the question"),
    DemoStep(
        "Navigate covertly around the building to the car left of the fire hydrant",
        "ok",
        "the introduction's command",
    ),
)
"""What the demo types: a Table I command, a typo, an ambiguous command and its answer, a mode."""


def run_script(
    send: Any, steps: Sequence[DemoStep] = DEMO_SCRIPT, output: Any = print
) -> tuple[list[CommandReply], list[str]]:
    """Send each step through ``send(text) -> reply``; returns the replies and the surprises in words.

    Stops early, between two steps, when the process is asked to stop (a signal, a closed output).
    """
    from services.gateway.chat import format_reply

    replies, surprises = [], []
    for step in steps:
        if stopping.requested.is_set():
            break
        output(f"\n> {step.text}      ({step.why})")
        reply = send(step.text)
        output(format_reply(reply))
        replies.append(reply)
        if reply.status != step.expect:
            surprises.append(f"{step.text!r}: expected {step.expect}, got {reply.status}")
    return replies, surprises


def _free_endpoint() -> str:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{sock.getsockname()[1]}"


def demo(args: argparse.Namespace) -> int:
    """Start everything, chat, draw the last answer, stop everything; exit 0 if each reply was as expected.

    SIGINT, SIGTERM, SIGHUP or a closed stdout (``tbsnav demo | head -1``) stop it early with exit 0.
    """
    from services.gateway.chat import ChatClient
    from services.gateway.pictures import draw_answer_png

    stop = stopping.flag_on_signal()
    endpoint, start_router = router_endpoint(args, default=_free_endpoint())
    output = Output()
    launcher = Launcher(
        endpoint=endpoint,
        robot=args.robot,
        log_dir=Path(args.log_dir),
        service_args=service_args_from(args.service_flags, args.scene, args.sensed),
        start_router=start_router,
        stop_event=stop,
    )
    output(f"tbsnav demo: starting the system on {endpoint} (logs in {Path(args.log_dir).resolve()})")
    surprises: list[str] = []
    code = 0
    try:
        launcher.start(announce=output)
        with open_session(client_config(endpoint)) as session:
            client = ChatClient(session, Keys(args.robot), client_id="demo")
            replies, surprises = run_script(client.send, output=output)
            if replies and not stop.is_set():
                last = replies[-1]
                picture = draw_answer_png(client.world(), client.pose(), last, Path(args.png))
                output(f"\nPicture of the last answer: {picture}")
                if last.path is not None:
                    points = " → ".join(f"({x:.1f}, {y:.1f})" for x, y in last.path.waypoints)
                    output(f"Its path ({last.path.length_m:.1f} m): {points}")
    except StartInterrupted:
        pass
    except (LaunchError, ConnectionError) as error:
        output.error(f"tbsnav demo: {error}")
        code = 1
    finally:
        output(f"\ntbsnav demo: stopping{f' ({stopping.reason()})' if stopping.reason() else ''}")
        launcher.stop(announce=output)
    if code or stop.is_set():
        return code
    if surprises:
        output.error("tbsnav demo: unexpected replies:\n  " + "\n  ".join(surprises))
        return 1
    return 0
