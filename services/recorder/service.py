"""The recorder service: every sample under a key expression, and liveliness changes, into an MCAP file."""

from __future__ import annotations

import argparse
import logging
import sys
import time
from collections.abc import Sequence
from typing import Self

import zenoh

from common.bus import RawKind, Service, service_main
from common.keys import Keys, check_key_expression
from services.recorder.flags import FLAGS
from services.recorder.pump import DEFAULT_CAPACITY, PumpStats, SamplePump
from services.recorder.writer import Recording, Rotation, SampleKind, output_path

__all__ = ["RecorderService", "main"]

_KINDS = {raw: SampleKind(raw.value) for raw in RawKind}


class RecorderService(Service):
    """Record every sample of the bus, byte for byte, and liveliness changes, into an MCAP file.

    Zenoh's callbacks only offer each sample to the pump's bounded queue;
    the pump's one writer thread writes them. A full queue drops the sample
    and says so (in the log, on the recorder's error key, in the file's
    counts); the process then exits 1 when stopped. Stopping (SIGINT,
    SIGTERM) undeclares the subscriptions, writes what is queued, then the
    file's summary and index.
    """

    flags = FLAGS

    name = "recorder"

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        recording: Recording,
        *,
        expression: str | None = None,
        capacity: int = DEFAULT_CAPACITY,
    ) -> None:
        super().__init__(session, keys)
        self.recording = recording
        self.expression = check_key_expression(expression or keys.all_robots)
        self.pump = SamplePump(
            recording, capacity=capacity, on_overflow=self._overflowed, on_error=self._failed
        )
        self.result: PumpStats | None = None

    @classmethod
    def from_arguments(cls, session: zenoh.Session, keys: Keys, args: argparse.Namespace) -> Self:
        """Open the recording's file; a bad value, an existing file, a missing folder: ``ValueError``."""
        expression = check_key_expression(args.keys) if args.keys is not None else keys.all_robots
        if args.queue < 1:
            raise ValueError(f"--queue must be at least 1, got {args.queue}")
        rotation = None
        if args.split_mb is not None or args.split_s is not None:
            for flag, value in (("--split-mb", args.split_mb), ("--split-s", args.split_s)):
                if value is not None and not value > 0:
                    raise ValueError(f"{flag} must be positive, got {value:g}")
            rotation = Rotation(
                max_bytes=None if args.split_mb is None else round(args.split_mb * 1e6),
                max_duration_ns=None if args.split_s is None else round(args.split_s * 1e9),
            )
        try:
            path = output_path(args.output)
            recording = Recording(path, rotation=rotation, metadata={"keys": expression, "robot": keys.robot})
        except OSError as error:
            raise ValueError(f"cannot record into {args.output}: {error.strerror or error}") from None
        return cls(session, keys, recording, expression=expression, capacity=args.queue)

    def declare(self) -> None:
        """The writer thread, then the raw subscription and the liveliness subscription."""
        self.pump.start()
        offer, clock, kinds = self.pump.offer, time.time_ns, _KINDS

        def take(key: str, payload: bytes, kind: RawKind) -> None:
            offer(key, payload, clock(), kinds[kind])

        self.tap("all_robots", take, expression=self.expression, liveliness=True)

    def on_start(self) -> None:
        """Say what goes where."""
        self.log.info("recording %s into %s", self.expression, self.recording.paths[0])

    def on_stop(self) -> None:
        """Write what is queued, then the summary and index; say how it went."""
        self.result = stats = self.pump.stop()
        files = ", ".join(str(path) for path in self.recording.paths)
        if stats.dropped or stats.error:
            self.log.error(
                "recorded %d samples into %s, but %d were DROPPED (offered %d)%s",
                stats.written,
                files,
                stats.dropped,
                stats.offered,
                f": {stats.error}" if stats.error else "",
            )
        else:
            self.log.info("recorded %d samples into %s (none dropped)", stats.written, files)

    @property
    def exit_status(self) -> int:
        """1 when a sample was dropped or writing failed, else 0."""
        stats = self.result
        return 1 if stats is not None and (stats.dropped or stats.error) else 0

    def _overflowed(self, total: int, new: int) -> None:
        # On the writer thread, at most once a second while drops last.
        self.report(
            "overloaded",
            f"the recorder's queue of {self.pump.capacity:,} samples was full: {new:,} more samples dropped "
            f"({total:,} in all); the recording lacks them",
            level=logging.ERROR,
        )

    def _failed(self, message: str) -> None:
        self.report("internal", f"{message}; samples from now on are dropped", level=logging.ERROR)


def main(argv: Sequence[str] | None = None) -> int:
    """``tbsnav record [flags]``."""
    return service_main(RecorderService, argv)


if __name__ == "__main__":
    sys.exit(main())
