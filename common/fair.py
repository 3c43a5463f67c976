"""Fair shares of a service's work: items queued per share (the client they serve), taken in turn."""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict, deque
from typing import Generic, TypeVar

__all__ = ["FairQueue", "share_of"]

T = TypeVar("T")


def share_of(client: str) -> str:
    """An opaque name of a client's share, to pass on in messages others read: its digest, not the id
    (a client's id continues its dialogue with the gateway, so it is not shown to other services)."""
    return hashlib.blake2b(client.encode(), digest_size=8).hexdigest()


class FairQueue(Generic[T]):
    """Items queued under a share name and taken one share at a time, in turn (round robin).

    A flood from one share (a thousand commands of one client) waits behind itself only: another
    share's item is taken after at most one item of each share queued before it. ``per_share``
    bounds what one share may have waiting; :meth:`push` refuses beyond it. Safe to push from
    Zenoh's threads while the worker takes.
    """

    def __init__(self, per_share: int) -> None:
        if per_share < 1:
            raise ValueError(f"per_share must be at least 1, got {per_share}")
        self.per_share = per_share
        self._lock = threading.Lock()
        self._shares: OrderedDict[str, deque[T]] = OrderedDict()

    def push(self, share: str, item: T) -> bool:
        """Queue ``item`` under ``share``; ``False`` (nothing queued) when that share's queue is full."""
        with self._lock:
            waiting = self._shares.get(share)
            if waiting is None:
                waiting = self._shares[share] = deque()
            elif len(waiting) >= self.per_share:
                return False
            waiting.append(item)
            return True

    def pop(self) -> T | None:
        """The next item in turn (the oldest of the share whose turn it is), or ``None`` when empty."""
        with self._lock:
            if not self._shares:
                return None
            share, waiting = next(iter(self._shares.items()))
            item = waiting.popleft()
            if waiting:
                self._shares.move_to_end(share)
            else:
                del self._shares[share]
            return item

    def waiting(self, share: str) -> int:
        """How many items of ``share`` are queued."""
        with self._lock:
            return len(self._shares.get(share, ()))

    def __len__(self) -> int:
        with self._lock:
            return sum(len(waiting) for waiting in self._shares.values())
