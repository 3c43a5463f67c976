"""The robot in the loop: one loop step (sense, reground, replan), and metres driven against going straight to
the oracle's goal and against a robot that never revises its first guess."""

from __future__ import annotations

import statistics
from functools import partial
from pathlib import Path

from bench.harness import measure, table, write_section
from common.scene import load_scene
from common.tbs import parse
from common.world import world_from_scene
from services.executive.drive import DriveConfig, run_command
from services.executive.robot_runs import load_robot_runs
from services.executive.search import SimulatedRobot
from services.grounding.inference import GroundingError, ground
from services.perception.sensing import Perceiver
from services.planning.errors import PlanningError
from services.planning.pathcost import planner_path_costs
from services.planning.planner import Planner

SCENES = Path(__file__).parents[1] / "tests" / "data" / "actions"
REVEALED = SCENES / "car_revealed.json"
TEXT = "navigate to the car behind the building"
RUN_SCENES = ("parking", "street")
"""The robot runs' scenes driven here (all 50 runs are `tbsnav evaluate --sensed`)."""


def step_rows(planner: Planner) -> list:
    """Time the loop's three parts on the sensed world at the start, and the oracle's plan as the peer."""
    scene = load_scene(REVEALED)
    perceiver = Perceiver(scene, sensed=True, seed=0)
    world, pose = perceiver.world, perceiver.pose
    command = parse(TEXT)
    costs = planner_path_costs(planner)
    result = ground(command, world, pose, path_costs=costs)
    sense = measure(
        "sense: one LADAR scan, clustered and tracked", partial(perceiver.set_pose, perceiver.pose), repeat=20
    )
    reground = measure(
        "reground: the command on the sensed world, path costs included",
        partial(ground, command, world, pose, path_costs=costs),
        repeat=20,
    )
    replan = measure(
        "replan: Field D* to the goal on the sensed world",
        partial(planner.plan, world, pose, result.goal.id, result.route),
        repeat=20,
    )
    oracle = world_from_scene(scene)
    peer = measure(
        "peer: ground and plan once on the whole world",
        lambda: planner.plan(
            oracle, scene.robot, ground(command, oracle, scene.robot, path_costs=costs).goal.id
        ),
        repeat=20,
    )
    return [sense, reground, replan, peer]


def drive_lines(planner: Planner) -> list[str]:
    """Each case driven in the loop, beside the oracle's straight plan and the first guess never revised."""
    rows = [
        "| case | in the loop | straight to the oracle's goal | first guess, never revised |",
        "|---|---|---|---|",
    ]
    ratios, first_ratios = [], []
    right = {"loop": 0, "first": 0}
    cases = [c for c in load_robot_runs() if c.scene_name in RUN_SCENES]
    for case in cases:
        command = parse(case.text)
        perceiver = Perceiver(case.scene, sensed=True, seed=0)
        start_world = perceiver.world
        outcome = run_command(command, SimulatedRobot(perceiver), planner=planner, config=DriveConfig())
        goal = None if outcome.goal is None else perceiver.sources().get(outcome.goal.id)
        oracle = world_from_scene(case.scene)
        costs = planner_path_costs(planner)
        try:
            known = ground(command, oracle, case.scene.robot, path_costs=costs)
            straight = planner.plan(oracle, case.scene.robot, known.goal.id, known.route).length_m
        except (GroundingError, PlanningError):
            straight = float("nan")
        # The robot that grounds once, on what it sees at the start, and drives there whatever appears.
        try:
            first = ground(command, start_world, case.scene.robot, path_costs=costs)
            first_goal = Perceiver(case.scene, sensed=True, seed=0).sources().get(first.goal.id)
            first_m = (
                planner.plan(oracle, case.scene.robot, first_goal, first.route).length_m
                if first_goal
                else None
            )
        except (GroundingError, PlanningError):
            first_goal, first_m = None, None
        right["loop"] += goal in case.best
        right["first"] += first_goal in case.best
        if straight > 0 and outcome.length_m > 0:
            ratios.append(outcome.length_m / straight)
        if first_m:
            first_ratios.append(first_m / straight)
        mark = "best" if goal in case.best else "valid" if goal in case.valid else "miss"
        first_mark = "best" if first_goal in case.best else "valid" if first_goal in case.valid else "miss"
        first_cell = "no goal" if first_m is None else f"{first_goal} ({first_mark}), {first_m:.1f} m"
        rows.append(
            f"| {case.id} | {goal} ({mark}), {outcome.length_m:.1f} m | {straight:.1f} m | {first_cell} |"
        )
    n = len(cases)
    return [
        *rows,
        "",
        f"- Best goal: in the loop {right['loop']}/{n}, first guess never revised {right['first']}/{n}.",
        f"- Metres driven in the loop over the oracle's straight path (median of {len(ratios)}): "
        f"{statistics.median(ratios):.2f}×; the first guess driven straight: "
        f"{statistics.median(first_ratios):.2f}× (it knows the way, not the goal).",
    ]


def run() -> str:
    """Time a loop step against planning once on the whole world; drive the robot runs of two scenes."""
    planner = Planner()
    rows = step_rows(planner)
    body = "\n".join(
        [
            table(rows),
            "",
            f"- On `tests/data/actions/car_revealed.json` from the start ({TEXT!r}): a loop step is a scan, "
            "then (only when the world's signature changed) a grounding, then a plan.",
            "",
            "The robot runs of two scenes (`services/executive/data/robot_runs.json`), seed 0:",
            "",
            *drive_lines(planner),
            "",
            "Reproduce: `.venv/bin/python -m bench drive`.",
        ]
    )
    write_section("drive", "The robot in the loop (bench/bench_drive.py)", body)
    return body
