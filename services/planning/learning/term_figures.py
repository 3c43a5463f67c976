"""The pictures of ``tbsnav train modes --figures``: like the paper's Figs. 3 and 4, and every term."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from matplotlib.axes import Axes

from common.pictures import draw_key, draw_path, draw_world, new_figure, save, set_title
from common.scene import Pose, Scene, SceneObject
from common.world import world_from_scene
from services.planning.learning.demonstrations import Demonstration
from services.planning.learning.training import plan_demonstration
from services.planning.modes import TERMS, ModeModel, unit_model
from services.planning.plan_picture import draw_costs
from services.planning.planner import Planner, heading

__all__ = ["left_of_scene", "term_figures"]


def left_of_scene() -> Scene:
    """Fig. 3's setting: one building in the middle, the robot south of it, its goal north of it."""
    building = SceneObject("1", ((11.0, 12.0), (19.0, 12.0), (19.0, 18.0), (11.0, 18.0)), {"Building": 1.0})
    return Scene(Pose(15.0, 3.0, 1.5708), (building,), (0.0, 0.0, 30.0, 30.0), "fig3")


def _fig3(out: Path, model: ModeModel) -> Path:
    scene = left_of_scene()
    world = world_from_scene(scene)
    planner = Planner(model=model)
    start, end = (15.0, 3.0), (15.0, 27.0)
    figure, axes = new_figure(2, 5.0)
    for ax, term in zip(axes, ("left", "right"), strict=True):
        cost_field = planner.cost_field(world, start, (term,), "1", 1.5708)
        path = planner.plan_between(cost_field, start, end, tidy_path=False)
        draw_costs(ax, cost_field.grid, cost_field.costs, cost_field.occupancy.blocked)
        draw_world(ax, world, labels=False)
        draw_path(ax, path.waypoints, colour="white", label="optimal path under the learned cost")
        set_title(ax, f'learned cost map for "{term} of" the building, and its optimal path', width=60)
    draw_key(axes[-1], world, blocked=True)
    return save(figure, out / "fig3_left_of.png")


def _fig4(out: Path, model: ModeModel, demos: Sequence[Demonstration]) -> Path:
    covert = [d for d in demos if d.term == "covertly"]
    train = [d for d in covert if d.split == "train"][:4]
    heldout = [d for d in covert if d.split == "heldout"][:2]
    learned, shortest = Planner(model=model), Planner(model=unit_model())
    figure, axes = new_figure(len(train) + len(heldout), 4.0)
    for ax, demo in zip(axes, train, strict=False):
        draw_world(ax, world_from_scene(demo.scene), labels=False)
        draw_path(ax, demo.path)
        set_title(ax, "(a) a covert demonstration")
    for ax, demo in zip(axes[len(train) :], heldout, strict=True):
        world = world_from_scene(demo.scene)
        cost_field = learned.cost_field(world, demo.path[0], ("covertly",), None, heading(demo.path))
        draw_costs(ax, cost_field.grid, cost_field.costs, cost_field.occupancy.blocked)
        draw_world(ax, world, labels=False)
        _three_paths(ax, learned, shortest, demo)
        set_title(ax, "(b) learned covert cost on a held-out scene", width=45)
    draw_key(axes[-1], world, blocked=True, columns=6)
    return save(figure, out / "fig4_covertly.png")


def _every_term(out: Path, model: ModeModel, demos: Sequence[Demonstration]) -> Path:
    learned, shortest = Planner(model=model), Planner(model=unit_model())
    figure, axes = new_figure(3, 4.0, rows=3)
    for ax, term in zip(axes, TERMS, strict=True):
        demo = next(d for d in demos if d.term == term and d.split == "heldout")
        world = world_from_scene(demo.scene)
        cost_field = learned.cost_field(world, demo.path[0], (term,), demo.landmark, heading(demo.path))
        draw_costs(ax, cost_field.grid, cost_field.costs, cost_field.occupancy.blocked)
        draw_world(ax, world, labels=False, highlight=[demo.landmark] if demo.landmark else [])
        _three_paths(ax, learned, shortest, demo)
        set_title(ax, f"{term}" + (f" (landmark {demo.landmark})" if demo.landmark else ""), fontsize=10)
    draw_key(axes[-1], world, landmark=True, blocked=True, columns=6)
    return save(figure, out / "modes_held_out.png")


def _three_paths(ax: Axes, learned: Planner, shortest: Planner, demo: Demonstration) -> None:
    """The shortest path (grey), the demonstration (black) and the learned term's path (white)."""
    shortest_path = plan_demonstration(shortest, demo, "quickly").waypoints
    draw_path(ax, shortest_path, colour="grey", width=1.2, label="shortest path")
    draw_path(ax, demo.path, colour="black", width=1.5, label="demonstration")
    draw_path(ax, plan_demonstration(learned, demo).waypoints, colour="white", label="learned term's path")


def term_figures(out: str | Path, model: ModeModel, demos: Sequence[Demonstration]) -> list[Path]:
    """Draw Fig. 3 (left of a building), Fig. 4 (covert) and every term on a held-out demonstration."""
    folder = Path(out)
    return [_fig3(folder, model), _fig4(folder, model, demos), _every_term(folder, model, demos)]
