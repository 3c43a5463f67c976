"""The recorder's bounded queue and its one writer thread: bus callbacks only offer samples."""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from services.recorder.writer import Sample, SampleKind, SampleSink

__all__ = [
    "DEFAULT_CAPACITY",
    "DEFAULT_CAPACITY_BYTES",
    "DEFAULT_TICK_S",
    "PumpStats",
    "SamplePump",
]

DEFAULT_CAPACITY = 200_000
"""Samples the queue holds before it drops: ten seconds of 20,000 samples a second."""
DEFAULT_CAPACITY_BYTES = 512 * 1024 * 1024
"""Payload bytes the queue holds before it drops, so that large samples cannot exhaust memory."""
DEFAULT_TICK_S = 0.025
"""How often the writer thread wakes when nothing arrives, to close chunks by age and report drops: half
the chunk age, so that a quiet moment's chunk is on disk within 75 ms of its first sample."""

_REPORT_EVERY_S = 1.0
log = logging.getLogger("tbsnav.recorder")


@dataclass(frozen=True)
class PumpStats:
    """The pump's counts: ``offered`` = ``written`` + ``dropped`` + still queued.

    ``largest_backlog`` is the most samples ever waiting; ``error`` is why
    writing stopped (the sink raised), ``None`` while all is well.
    """

    offered: int
    written: int
    dropped: int
    queued: int
    largest_backlog: int
    error: str | None = None

    def as_metadata(self) -> dict[str, str]:
        """The counts as the ``tbsnav.recorder`` metadata record of the recording."""
        counts = {
            "offered": self.offered,
            "written": self.written,
            "dropped": self.dropped,
            "largest_backlog": self.largest_backlog,
        }
        fields = {name: str(value) for name, value in counts.items()}
        if self.error is not None:
            fields["error"] = self.error
        return fields


class SamplePump:
    """A bounded queue of samples and the one thread that drains it into a sink.

    ``offer`` is for the bus callbacks: it stamps the sample's arrival number
    (so that a drop leaves a gap in the recording's sequence numbers) and
    queues it, or drops it when ``capacity`` samples or ``capacity_bytes``
    payload bytes are waiting. Drops are counted in :attr:`stats`, passed to
    ``on_overflow(total_dropped, newly_dropped)`` from the writer thread at
    most once a second (by default a logged error), and written in the
    recording's ``tbsnav.recorder`` metadata by :meth:`stop`. A sink that
    raises stops the writing: ``on_error(message)`` is called once, the rest
    is counted as dropped.
    """

    def __init__(
        self,
        sink: SampleSink,
        *,
        capacity: int = DEFAULT_CAPACITY,
        capacity_bytes: int = DEFAULT_CAPACITY_BYTES,
        tick_s: float = DEFAULT_TICK_S,
        on_overflow: Callable[[int, int], None] | None = None,
        on_error: Callable[[str], None] | None = None,
        clock_ns: Callable[[], int] = time.time_ns,
    ) -> None:
        if capacity <= 0 or capacity_bytes <= 0:
            raise ValueError("capacity and capacity_bytes must be positive")
        self.sink = sink
        self.capacity = capacity
        self.capacity_bytes = capacity_bytes
        self.tick_s = tick_s
        self.on_overflow = on_overflow or _log_overflow
        self.on_error = on_error or _log_error
        self.clock_ns = clock_ns
        self._lock = threading.Lock()
        self._ready = threading.Condition(self._lock)
        self._queue: deque[Sample] = deque()
        self._queued_bytes = 0
        self._offered = 0
        self._dropped = 0
        self._written = 0
        self._largest = 0
        self._error: str | None = None
        self._stopping = False
        self._refusing = False  # stopping, or writing failed: offers are dropped
        self._thread: threading.Thread | None = None
        self._reported_drops = 0
        self._last_report = float("-inf")
        self._finished = False

    @property
    def stats(self) -> PumpStats:
        """A snapshot of the counts."""
        with self._lock:
            return PumpStats(
                self._offered, self._written, self._dropped, len(self._queue), self._largest, self._error
            )

    def start(self) -> None:
        """Start the writer thread."""
        if self._thread is not None:
            raise RuntimeError("the pump is already started")
        self._thread = threading.Thread(target=self._run, name="recorder-writer", daemon=True)
        self._thread.start()

    def offer(self, key: str, payload: bytes, receive_ns: int, kind: SampleKind = SampleKind.PUT) -> bool:
        """Queue a sample for writing; returns ``False`` (and counts it) when it had to be dropped.

        Never blocks and never raises for a full queue: safe in a bus callback.
        """
        size = len(payload)
        with self._lock:
            self._offered += 1
            queue = self._queue
            if (
                self._refusing
                or len(queue) >= self.capacity
                or self._queued_bytes + size > self.capacity_bytes
            ):
                self._dropped += 1
                return False
            queue.append(Sample(key, payload, receive_ns, kind, self._offered))
            self._queued_bytes += size
            if len(queue) == 1:
                self._ready.notify()
        return True

    def stop(self, timeout: float | None = None) -> PumpStats:
        """Refuse new samples, write every queued one, finish the sink with the counts; return them.

        Raises ``TimeoutError`` if the writer thread has not drained the
        queue within ``timeout`` seconds (it goes on draining).
        """
        with self._lock:
            self._stopping = self._refusing = True
            self._ready.notify()
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                raise TimeoutError(f"the recorder's writer thread is still draining after {timeout} s")
        else:
            self._drain()
        self._finish()
        return self.stats

    def _run(self) -> None:
        while True:
            with self._lock:
                if not self._queue and not self._stopping:
                    self._ready.wait(self.tick_s)
                stopping = self._stopping
            self._drain()
            self._report_drops()
            if stopping and not self.stats.queued:
                return

    def _drain(self) -> None:
        """Write every sample queued now, then let the sink close an old chunk."""
        with self._lock:
            batch, self._queue = self._queue, deque()
            self._queued_bytes = 0
            # The queue only grows between two drains, so its largest backlog is a batch's size.
            self._largest = max(self._largest, len(batch))
        sink = self.sink
        before = sink.message_count
        try:
            if self._error is None:  # after a failure, what is queued is only counted
                sink.write_all(batch)
                sink.tick(self.clock_ns())
        except Exception as error:  # the sink's fault (a full disk): stop writing, say so once
            self._fail(f"writing the recording failed: {type(error).__name__}: {error}")
        written = sink.message_count - before
        with self._lock:
            self._written += written
            self._dropped += len(batch) - written

    def _fail(self, message: str) -> None:
        with self._lock:
            first = self._error is None
            self._error = self._error or message
            self._refusing = True
        if first:
            try:
                self.on_error(message)
            except Exception:
                log.exception("the error reporter failed")

    def _report_drops(self) -> None:
        with self._lock:
            dropped = self._dropped
        if dropped > self._reported_drops and self._due():
            self._tell_overflow(dropped)

    def _tell_overflow(self, dropped: int) -> None:
        new, self._reported_drops = dropped - self._reported_drops, dropped
        try:
            self.on_overflow(dropped, new)
        except Exception:  # a faulty reporter must not stop the writing
            log.exception("the overflow reporter failed")

    def _due(self) -> bool:
        now = time.monotonic()
        if now - self._last_report < _REPORT_EVERY_S:
            return False
        self._last_report = now
        return True

    def _finish(self) -> None:
        if self._finished:
            return
        self._finished = True
        stats = self.stats
        if stats.dropped > self._reported_drops:
            self._tell_overflow(stats.dropped)
        try:
            self.sink.finish(stats.as_metadata())
        except Exception as error:
            self._fail(f"finishing the recording failed: {type(error).__name__}: {error}")


def _log_overflow(total: int, new: int) -> None:
    log.error("recorder overflow: %d more samples dropped (%d in all): the recording lacks them", new, total)


def _log_error(message: str) -> None:
    log.error("%s; samples from now on are dropped", message)
