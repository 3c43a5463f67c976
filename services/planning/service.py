"""The planning service: the planner core on the bus (plans, path costs, cost maps, replanning)."""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Self

import numpy as np
import zenoh

from common import messages
from common.bus import ReplyError, Responder, Service, WorldAndPose, service_main
from common.codec import now_ns
from common.keys import Keys
from common.pathcost import costs_to_rows, query_from_message
from common.route import Route
from common.scene import Pose
from common.world import World, pose_from_message
from services.planning.costmap import PlanningConfig
from services.planning.errors import NoPathError, PlanningError
from services.planning.flags import FLAGS
from services.planning.modes import load_model, terms_for
from services.planning.options import view_config_from_arguments
from services.planning.pathcost import path_costs
from services.planning.planner import PlannedPath, Planner, warm_up
from services.planning.vantage import Vantage, ViewConfig, choose_vantage

__all__ = ["ActivePlan", "PlanningService", "main", "plan_message", "view_message"]


@dataclass(frozen=True)
class ActivePlan:
    """The command being executed, kept to replan it when the world changes."""

    command_id: str
    goal: str
    route: Route
    world_seq: int
    observe: bool = False
    """An observe command: planned to a vantage pose that sees the goal, announced by a View first."""


class PlanningService(Service):
    """Planning: plans each grounding, answers path costs and cost maps, replans when the world changes."""

    flags = FLAGS

    name = "planning"

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        planner: Planner | None = None,
        view: ViewConfig | None = None,
    ) -> None:
        super().__init__(session, keys)
        self.planner = planner or Planner()
        self.view = view or ViewConfig()
        self.active: ActivePlan | None = None

    @classmethod
    def from_arguments(cls, session: zenoh.Session, keys: Keys, args: argparse.Namespace) -> Self:
        """The service with the planner the flags describe; a bad value is a ``ValueError`` (exit 2)."""
        config = PlanningConfig(args.resolution, args.radius)
        if args.weights is not None:
            load_model(args.weights)
        planner = Planner(config, weights_path=args.weights)
        return cls(session, keys, planner, view_config_from_arguments(args))

    def on_start(self) -> None:
        """Compile the planner's kernels, and prepare the world from the robot's pose (both fetched by
        now), before the token goes up: alive means ready."""
        self.log.info("planner kernels ready in %.1f s", warm_up())
        if self.latest.world is not None:
            with contextlib.suppress(PlanningError):  # reported when the world arrived
                self.planner.prepare(self.latest.world, self.latest.pose)

    def declare(self) -> None:
        """Plan publisher; grounding, world and pose subscriptions; path-cost and cost-map answers."""
        self.plans = self.publisher("plan")
        self.views = self.publisher("view")
        # Groundings are planned in turns per client (the command's): a flood waits behind itself.
        self.subscribe_fair("grounding", self.on_grounding, share=lambda grounding: grounding.share)
        self.latest = WorldAndPose(self, on_new_world=self.on_world)
        self.answer("path_cost", self.on_path_cost)
        self.answer("costmap", self.on_costmap)

    # -- inputs --
    def on_world(self, world: World) -> None:
        """A new world: prepare its maps and features now (not in the next command), and replan the
        active plan if the world's sequence number moved on."""
        try:
            self.planner.prepare(world, self.latest.pose)
        except PlanningError as error:
            # Such as a grid too large for the resolution: each command will be told; say it once here.
            self.report(
                "unsupported", f"world {world.seq} cannot be planned on: {error}", key=self.keys.world
            )
            return
        if self.active is not None and self.active.world_seq != world.seq:
            self._replan(self.active)

    def on_grounding(self, message: messages.Grounding) -> None:
        """Plan the grounded command: to its goal, with its mode and path relation to its landmark."""
        command_id = message.command_id
        if self.expired(message.deadline_ns, f"the grounding of command {command_id}"):
            return
        if self.latest.world is None:
            self.report("no_world", "no world model yet; is perception running?", command_id=command_id)
            return
        landmark = message.path_landmark
        active = ActivePlan(
            command_id=command_id,
            goal=message.goal.id,
            route=Route.of(message.command, None if landmark is None else landmark.id),
            world_seq=self.latest.world.seq,
            observe=message.command.action == "observe",
        )
        # Planned from where the command was grounded; later replans start from the latest pose.
        grounded_at = pose_from_message(message.pose)
        if self.latest.pose is None:
            self.latest.pose = grounded_at
        self._plan(active, grounded_at)

    # -- planning --
    def _plan(self, active: ActivePlan, pose: Pose) -> None:
        world = self.latest.world
        assert world is not None
        vantage: Vantage | None = None
        try:
            if active.observe:
                vantage = choose_vantage(
                    self.planner, world, pose, active.goal, route=active.route, config=self.view
                )
                path = vantage.path
            else:
                path = self.planner.plan(world, pose, active.goal, active.route)
        except NoPathError as error:
            self.active = None
            self.report("no_path", str(error), command_id=active.command_id)
            return
        except PlanningError as error:
            self.active = None
            self.report("unsupported", str(error), command_id=active.command_id)
            return
        replanned = self.active is not None and self.active.command_id == active.command_id
        self.active = replace(active, world_seq=world.seq)
        self.stats["plans"] += 1
        if vantage is not None:
            # Before the plan: the gateway answers an observe command once both are in.
            self.views.put(view_message(vantage, active, world.seq, self.view, source=self.name))
        self.plans.put(plan_message(path, active, world.seq, source=self.name, replanned=replanned))

    def _replan(self, active: ActivePlan) -> None:
        if self.latest.pose is None:
            return
        self.stats["replans"] += 1
        self._plan(active, self.latest.pose)

    # -- queries --
    def _world_or_fail(self) -> World:
        if self.latest.world is None:
            raise ReplyError("no_world", "planning has no world model yet; is perception running?")
        return self.latest.world

    def on_path_cost(self, request: messages.PathCostRequest, responder: Responder) -> messages.PathCostReply:
        """c_ij for the request's goals and landmarks, from the request's pose."""
        if self.expired(request.deadline_ns, f"path-cost request {request.request_id}"):
            raise ReplyError("overloaded", "the request's deadline passed before planning could take it up")
        world = self._world_or_fail()
        query = query_from_message(request)
        try:
            costs = path_costs(world, pose_from_message(request.pose), query, planner=self.planner)
        except PlanningError as error:
            raise ReplyError("unsupported", str(error)) from None
        return messages.PathCostReply(
            stamp_ns=now_ns(),
            source=self.name,
            request_id=request.request_id,
            costs=costs_to_rows(costs),
            world_seq=world.seq,
        )

    def on_costmap(self, request: messages.CostMapRequest, responder: Responder) -> messages.CostMap:
        """The cost map of a mode and path relation (to a landmark) for the robot's current pose."""
        world = self._world_or_fail()
        pose = self.latest.pose or Pose(*np.mean(np.reshape(world.bounds, (2, 2)), axis=0))
        try:
            terms = terms_for(request.mode, request.path_relation)
            landmark = request.landmark if request.path_relation else None
            field = self.planner.cost_field(world, pose.xy, terms, landmark, pose.yaw)
        except PlanningError as error:
            raise ReplyError("unsupported", str(error)) from None
        return field.to_message(request.request_id, source=self.name)


def plan_message(
    path: PlannedPath, active: ActivePlan, world_seq: int, *, source: str, replanned: bool = False
) -> messages.Plan:
    """The ``tbsnav.Plan/1`` message of a planned path for the active command, stamped now."""
    summary = path.summary()
    return messages.Plan(
        stamp_ns=now_ns(),
        source=source,
        command_id=active.command_id,
        goal=active.goal,
        path_landmark=active.route.landmark,
        mode=active.route.mode,  # type: ignore[arg-type]
        path_relation=active.route.path_relation,  # type: ignore[arg-type]
        terms=list(path.terms),
        waypoints=summary["waypoints"],
        length_m=summary["length_m"],
        cost=summary["cost"] if math.isfinite(summary["cost"]) else 0.0,
        planner=path.planner,
        world_seq=world_seq,
        replanned=replanned,
    )


def view_message(
    vantage: Vantage, active: ActivePlan, world_seq: int, config: ViewConfig, *, source: str
) -> messages.View:
    """The ``tbsnav.View/1`` message of an observe command's vantage pose, stamped now."""
    pose = vantage.pose
    return messages.View(
        stamp_ns=now_ns(),
        source=source,
        command_id=active.command_id,
        target=vantage.target,
        pose=messages.Pose(pose.x, pose.y, pose.yaw),
        visible_fraction=min(1.0, max(0.0, vantage.visible_fraction)),
        distance_m=max(0.0, vantage.distance_m),
        straight_fraction=min(1.0, max(0.0, vantage.straight_fraction)),
        standoff_m=config.standoff_m,
        reason=vantage.reason,
        world_seq=world_seq,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """``tbsnav planning [flags]``."""
    return service_main(PlanningService, argv)


if __name__ == "__main__":
    sys.exit(main())
