"""Stop requests (SIGINT, SIGTERM, SIGHUP): at once while nothing needs draining, else at a safe point."""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType
from typing import ParamSpec

__all__ = [
    "STOP_SIGNALS",
    "Stopped",
    "default_on_signal",
    "exit_on_signal",
    "flag_on_signal",
    "reason",
    "request",
    "requested",
    "restoring_handlers",
    "run_until_signal",
    "signal_name",
]

STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""Ctrl-C, a supervisor's stop, and a closed terminal: each means "stop now, cleanly"."""

requested = threading.Event()
"""Set by the first stop signal (or :func:`request`) of the process, and never cleared."""

_reasons: list[str] = []

_P = ParamSpec("_P")


class Stopped(SystemExit):
    """Raised in the main thread by a stop signal while :func:`exit_on_signal` is in force.

    A ``SystemExit`` with status 0: ``finally`` blocks and ``with`` statements
    run (sessions close), and Python prints no traceback.
    """

    def __init__(self) -> None:
        super().__init__(0)


def signal_name(signum: int) -> str:
    """``"SIGTERM"`` for 15, and so on."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def request(reason: str) -> None:
    """Ask the process to stop (as a signal would), e.g. because its output was closed."""
    _reasons.append(reason)
    requested.set()


def reason() -> str | None:
    """Why the process was asked to stop first (``"SIGINT"``, ``"stdout closed"``, ...), if it was."""
    return _reasons[0] if _reasons else None


def _flag(signum: int, frame: FrameType | None) -> None:
    request(signal_name(signum))


def _raise(signum: int, frame: FrameType | None) -> None:
    request(signal_name(signum))
    if frame is not None and frame.f_code.co_filename.startswith("<frozen importlib"):
        # Raised inside the import machinery's own bookkeeping (a module lock's callback), the exception is
        # "ignored" and the lock it held stays taken: a later fork then waits for it for ever. Ask again in
        # a moment, when the main thread is back in code of its own.
        threading.Timer(0.005, os.kill, (os.getpid(), signum)).start()
        return
    raise Stopped


def _install(handler: signal.Handlers | object) -> bool:
    if threading.current_thread() is not threading.main_thread():
        return False  # only the main thread may set handlers; an embedding program keeps its own
    for sig in STOP_SIGNALS:
        signal.signal(sig, handler)  # type: ignore[arg-type]
    # The ``tbsnav`` command holds the stop signals blocked while it imports (services/cli.py): one sent
    # then is pending, and arrives here, to the handler just set, rather than as a traceback.
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
    return True


def exit_on_signal() -> None:
    """From now on a stop signal raises :class:`Stopped` wherever the main thread is.

    For phases with nothing to drain (imports, opening a session, a service's
    start before its token is up): the process ends at once with status 0.
    Raises at once if a stop was already requested.
    """
    _install(_raise)
    if requested.is_set():
        raise Stopped


def flag_on_signal() -> threading.Event:
    """From now on a stop signal only sets :data:`requested`, which the caller checks at safe points.

    For phases that must finish what they hold (a serving service drains its
    queue; ``tbsnav up`` stops its children). Returns :data:`requested`.
    """
    _install(_flag)
    return requested


def default_on_signal() -> None:
    """Python's own handling again: SIGINT raises KeyboardInterrupt; SIGTERM and SIGHUP end the process."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGHUP, signal.SIG_DFL)


@contextmanager
def restoring_handlers() -> Iterator[None]:
    """Put back, when the block ends, the stop signals' handlers from before it.

    For mains that a program (a test) may run in-process: the handlers they
    install do not outlive them.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.getsignal(sig) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def run_until_signal(main: Callable[_P, int], *args: _P.args, **kwargs: _P.kwargs) -> int:
    """Run a program's ``main`` with the stop signals handled; their earlier handlers come back after it.

    The one way every tbsnav process (the ``tbsnav`` command, the router, each
    service, the supervisor and the demo through the command) meets SIGINT,
    SIGTERM and SIGHUP: until ``main`` calls :func:`flag_on_signal` (once it
    holds something to drain or stop) a stop signal ends it at once with
    status 0, its ``finally`` blocks run; from then on the signal only sets
    :data:`requested`, which ``main`` watches. Returns ``main``'s status.
    """
    with restoring_handlers():
        exit_on_signal()
        return main(*args, **kwargs)
