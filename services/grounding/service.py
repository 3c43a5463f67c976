"""The grounding service: Command in, Grounding out, from the latest world and pose and planning's costs."""

from __future__ import annotations

import argparse
import sys
import uuid
from collections.abc import Sequence
from typing import Self

import numpy as np
import zenoh
from numpy.typing import NDArray

from common import messages
from common.bus import QueryFailed, Service, WorldAndPose, service_main
from common.codec import now_ns
from common.fair import share_of
from common.keys import Keys
from common.pathcost import PathCostQuery, costs_from_rows, query_to_message
from common.scene import Pose
from common.system import Participant
from common.world import World
from services.grounding.flags import DEFAULT_PATH_COST_TIMEOUT_S, FLAGS
from services.grounding.footprints import compile_kernels
from services.grounding.inference import (
    GroundingError,
    GroundingSettings,
    PathCostUnavailable,
    ground,
    prepare_world,
)
from services.grounding.options import settings_from_arguments
from services.grounding.relations import RelationWeights, resolve_weights

__all__ = ["GroundingService", "main"]

MIN_PATH_COST_WAIT_S = 0.01
"""A command whose deadline leaves less than this for path costs is grounded without them."""


class GroundingService(Service):
    """Grounds each Command in the latest WorldModel from the latest RobotPose and publishes a Grounding."""

    flags = FLAGS

    name = "grounding"

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        *,
        weights: RelationWeights | None = None,
        settings: GroundingSettings | None = None,
        path_cost_timeout: float = DEFAULT_PATH_COST_TIMEOUT_S,
        declaration: Participant | None = None,
    ) -> None:
        super().__init__(session, keys, declaration=declaration)
        self.weights = weights or resolve_weights()
        self.settings = settings or GroundingSettings()
        self.path_cost_timeout = path_cost_timeout
        self._deadline_ns: int | None = None

    @classmethod
    def from_arguments(cls, session: zenoh.Session, keys: Keys, args: argparse.Namespace) -> Self:
        """Build the service from its flags; a bad profile or setting raises ``ValueError`` (exit 2)."""
        if not args.path_cost_timeout > 0:
            raise ValueError(f"--path-cost-timeout must be positive, got {args.path_cost_timeout}")
        return cls(
            session,
            keys,
            weights=resolve_weights(args.profile, args.feature_set),
            settings=settings_from_arguments(args),
            path_cost_timeout=args.path_cost_timeout,
        )

    def on_start(self) -> None:
        """Compile the footprint kernels, and prepare the world fetched by now, before the token goes up:
        alive means that the first command pays for neither."""
        self.log.info("grounding kernels ready in %.2f s", compile_kernels())
        if self.latest.world is not None:
            prepare_world(self.latest.world)

    def declare(self) -> None:
        """Publish groundings; take commands, worlds and poses; ask perception and planning."""
        self._groundings = self.publisher("grounding")
        self._path_costs = self.asker("path_cost")
        # Each new world's geometry is computed on arrival, not in the next command.
        self.latest = WorldAndPose(self, on_new_world=prepare_world)
        # Commands are taken in turns per client: one client's flood delays no other's by more than one.
        self.subscribe_fair("command", self._on_command, share=lambda command: command.client)

    def _ask_path_costs(self, world: World, pose: Pose, query: PathCostQuery) -> NDArray[np.float64]:
        timeout = self.path_cost_timeout
        if self._deadline_ns is not None:
            timeout = min(timeout, (self._deadline_ns - now_ns()) / 1e9)
            if timeout < MIN_PATH_COST_WAIT_S:
                raise PathCostUnavailable("no time left before the command's deadline")
        request = query_to_message(
            query,
            pose,
            uuid.uuid4().hex,
            source=self.name,
            world_seq=world.seq,
            deadline_ns=self._deadline_ns,
        )
        try:
            reply = self._path_costs.ask(request, timeout=timeout)
            return costs_from_rows(reply.costs, query)
        except (QueryFailed, ValueError) as error:
            raise PathCostUnavailable(f"planning: {error}") from None

    def _on_command(self, message: messages.Command) -> None:
        command_id = message.command_id
        if self.expired(message.deadline_ns, f"command {command_id} before grounding"):
            return
        if self.latest.world is None:
            self.report("no_world", "no world model yet: is perception running?", command_id=command_id)
            return
        if self.latest.pose is None:
            self.report("no_world", "no robot pose yet: is perception running?", command_id=command_id)
            return
        self._deadline_ns = message.deadline_ns
        try:
            result = ground(
                message.command,
                self.latest.world,
                self.latest.pose,
                path_costs=self._ask_path_costs,
                settings=self.settings,
                weights=self.weights,
                goal_id=message.goal_id,
            )
        except GroundingError as error:
            self.report(error.reason, str(error), command_id=command_id)
            return
        finally:
            self._deadline_ns = None
        if self.expired(message.deadline_ns, f"command {command_id} after grounding"):
            return
        self._groundings.put(
            result.to_message(
                command_id,
                message.text,
                source=self.name,
                deadline_ns=message.deadline_ns,
                share=share_of(message.client),
            )
        )


def main(argv: Sequence[str] | None = None) -> int:
    """``tbsnav grounding [flags]``."""
    return service_main(GroundingService, argv)


if __name__ == "__main__":
    sys.exit(main())
