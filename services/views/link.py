"""A view's link to the system over Zenoh: what it follows, handed on as it comes; what it asks."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import zenoh

from common import messages
from common.bus import DEFAULT_SEARCH_TIMEOUT_S, Node, QueryFailed
from common.keys import Keys

__all__ = ["FOLLOWED", "LATEST", "ViewLink"]

FOLLOWED = ("world", "pose", "grounding", "plan", "error_all")
"""The keys a view subscribes (its declaration in deploy/system.toml lists them)."""

LATEST = ("world", "pose")
"""The followed kinds whose next value replaces the last: a hand-off keeps only the newest."""


class ViewLink(Node):
    """A client of the system for one view (``console`` or ``foxglove`` in deploy/system.toml).

    :meth:`start` subscribes the followed keys and the liveliness tokens,
    then asks perception for the current world and pose. Every message is
    handed to ``deliver(kind, record)`` on Zenoh's receive thread (``kind``
    a key its declaration subscribes, at least :data:`FOLLOWED`, or ``"alive"`` with ``(service, alive)``);
    ``deliver`` must only hand it on. :meth:`send` and :meth:`cost_map`
    block until the answer (a search's for up to ``search_timeout``): call
    them off the thread that serves pages. A view whose declaration
    publishes ``stop`` may :meth:`stop` the robot.
    """

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        name: str,
        deliver: Callable[[str, Any], None],
        *,
        timeout: float = 10.0,
        search_timeout: float = DEFAULT_SEARCH_TIMEOUT_S,
        via: str | None = None,
    ) -> None:
        super().__init__(session, keys, name, via=via)
        self.deliver = deliver
        # What the view's declaration subscribes: FOLLOWED, and for a view that draws them, more.
        self.followed = tuple(endpoint.key for endpoint in self.declaration.subscribes)
        self.timeout = timeout
        self.search_timeout = search_timeout
        self._costmap = self.asker("costmap")
        self._latest = {kind: self.asker(kind) for kind in LATEST}
        if any(endpoint.key == "stop" for endpoint in self.declaration.publishes):
            self.declare_stop()

    def start(self) -> None:
        """Subscribe everything, then fetch the current world and pose (none yet is no error)."""
        for kind in self.followed:
            if kind == "error_all":  # who reports an error is its key's service, not its own words
                self.listen(
                    kind,
                    lambda record, key: self.deliver("error_all", self.attributed(record, key)),
                    with_key=True,
                )
                continue
            self.listen(kind, lambda record, kind=kind: self.deliver(kind, record))
        self.listen_liveliness(lambda service, alive: self.deliver("alive", (service, alive)))
        for kind, asker in self._latest.items():
            try:
                self.deliver(kind, asker.ask(timeout=min(self.timeout, 2.0)))
            except QueryFailed as error:
                self.log.info("no %s yet (%s); waiting for one", kind, error.reason)

    def send(self, text: str, client: str, *, search: bool | None = None) -> messages.CommandReply:
        """Send one line to the gateway as ``client``; a gateway that did not answer is an ``error``
        reply made here, from this view (its ``source`` is the view's name), saying so. A search
        (``search``, when the caller has read the text already) waits ``search_timeout``."""
        return self.send_command(
            text, client, self.timeout, search_timeout=self.search_timeout, search=search
        )

    def stop(self, client: str) -> None:
        """Publish a Stop as ``client`` (the chat's /stop): the running search is cancelled."""
        self.stop_robot(client)

    def cost_map(self, request: messages.CostMapRequest) -> messages.CostMap:
        """Planning's cost map for ``request``; raises :class:`~common.bus.QueryFailed` without one."""
        reply = self._costmap.ask(request, timeout=self.timeout)
        assert isinstance(reply, messages.CostMap)
        return reply
