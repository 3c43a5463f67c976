"""Pictures of the planner: scene, cost map, goal distribution and paths (matplotlib, Agg, no display)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import Colormap
from matplotlib.figure import Figure
from matplotlib.patches import Polygon as PolygonPatch
from numpy.typing import ArrayLike, NDArray

from common.geometry import centroid
from common.labels import label_key
from common.world import World
from services.planning.grid import Grid
from services.planning.planner import CostField

__all__ = ["draw_costs", "draw_path", "draw_world", "new_figure", "plan_picture", "save"]

_COLOURS = {
    "building": "#c0392b",
    "wall": "#922b21",
    "car": "#e377c2",
    "trafficcone": "#f39c12",
    "trafficbarrel": "#f39c12",
    "firehydrant": "#f1c40f",
    "gaspump": "#8e44ad",
    "grass": "#7fbf7b",
    "asphalt": "#7f7f7f",
    "concrete": "#c7c7c7",
}
_TERRAIN = {"grass", "asphalt", "concrete"}


def new_figure(columns: int = 1, size: float = 5.0, rows: int = 1) -> tuple[Figure, list[Axes]]:
    """A figure of ``rows`` × ``columns`` square panels, drawn off-screen."""
    figure = Figure(figsize=(size * columns, size * rows), layout="constrained")
    FigureCanvasAgg(figure)
    axes = [figure.add_subplot(rows, columns, i + 1) for i in range(rows * columns)]
    for ax in axes:
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    return figure, axes


def draw_world(
    ax: Axes,
    world: World,
    *,
    probabilities: Mapping[str, float] | None = None,
    highlight: Sequence[str] = (),
    labels: bool = True,
) -> None:
    """Objects as filled polygons by most likely label; ids; the goal distribution as bold outlines."""
    for obj in world.objects:
        label = obj.most_likely_label()
        key = label_key(label) if label else ""
        terrain = key in _TERRAIN
        patch = PolygonPatch(
            obj.points,
            closed=True,
            facecolor=_COLOURS.get(key, "#bbbbbb"),
            edgecolor="black" if obj.id in highlight else "#333333",
            linewidth=2.5 if obj.id in highlight else 0.6,
            alpha=0.35 if terrain else 0.9,
            zorder=1 if terrain else 3,
        )
        ax.add_patch(patch)
        if labels:
            cx, cy = centroid(obj.points)
            text = obj.id
            if probabilities and probabilities.get(obj.id, 0.0) >= 0.005:
                text += f"\n{probabilities[obj.id]:.2f}"
            ax.text(cx, cy, text, ha="center", va="center", fontsize=7, zorder=6)
    if probabilities:
        for obj in world.objects:
            p = probabilities.get(obj.id, 0.0)
            if p >= 0.005:
                ring = PolygonPatch(
                    obj.points, closed=True, fill=False, edgecolor="#1f77b4", linewidth=1 + 5 * p, zorder=4
                )
                ax.add_patch(ring)
    xmin, ymin, xmax, ymax = world.bounds
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)


def draw_costs(
    ax: Axes,
    grid: Grid,
    costs: NDArray[np.float64],
    blocked: NDArray[np.bool_] | None = None,
    *,
    log: bool = True,
) -> None:
    """The cost per metre of every cell as an image (log scale), blocked cells in black."""
    shown = np.log(costs) if log else np.asarray(costs, dtype=np.float64)
    image = np.ma.masked_array(shown, mask=blocked if blocked is not None else np.zeros(costs.shape, bool))
    cmap = _colormap()
    xmin, ymin, xmax, ymax = grid.bounds
    artist = ax.imshow(
        image, origin="lower", extent=(xmin, xmax, ymin, ymax), cmap=cmap, interpolation="nearest", zorder=0
    )
    ax.figure.colorbar(artist, ax=ax, shrink=0.8, label="log cost per metre" if log else "cost per metre")
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)


def _colormap() -> Colormap:
    return colormaps["viridis"].with_extremes(bad="black")


def draw_path(
    ax: Axes, points: ArrayLike, *, colour: str = "black", label: str | None = None, width: float = 2.0
) -> None:
    """A path with a pink cross at its start and a green one at its end (as the paper's Fig. 4)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    ax.plot(pts[:, 0], pts[:, 1], color=colour, linewidth=width, label=label, zorder=7)
    ax.plot(*pts[0], marker="x", color="#ff69b4", markersize=10, markeredgewidth=3, zorder=8)
    ax.plot(*pts[-1], marker="x", color="#2ca02c", markersize=10, markeredgewidth=3, zorder=8)


def save(figure: Figure, path: str | Path) -> Path:
    """Write the figure as a PNG (parents created)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=110)
    return out


def plan_picture(
    world: World,
    cost_field: CostField,
    path: ArrayLike,
    out: str | Path,
    *,
    probabilities: Mapping[str, float] | None = None,
    title: str = "",
    label: str = "planned path",
    others: Sequence[tuple[ArrayLike, str, str]] = (),
) -> Path:
    """One panel: the cost map, the objects (goal distribution as blue outlines), the path; as a PNG."""
    figure, (ax,) = new_figure(1, 7.0)
    draw_costs(ax, cost_field.grid, cost_field.costs, cost_field.occupancy.blocked)
    draw_world(ax, world, probabilities=probabilities)
    for points, colour, name in others:
        draw_path(ax, points, colour=colour, label=name, width=1.5)
    draw_path(ax, path, colour="white", label=label, width=2.5)
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title(title, fontsize=9)
    return save(figure, out)
