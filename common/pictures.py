"""Pictures of a world: numbered objects coloured by label, goal probabilities, paths, cost maps."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from common.geometry import centroid
from common.scene import Pose
from common.world import World

__all__ = ["LABEL_COLOURS", "draw_world", "new_figure", "save_figure"]

LABEL_COLOURS: dict[str | None, str] = {
    "Building": "#d62728",
    "Car": "#1f77b4",
    "TrafficCone": "#ff7f0e",
    "TrafficBarrel": "#ff7f0e",
    "FireHydrant": "#e377c2",
    "Grass": "#2ca02c",
    "Asphalt": "#7f7f7f",
    "Concrete": "#c5b0a0",
    "Wall": "#8c564b",
    "GasPump": "#bcbd22",
    "Person": "#17becf",
    None: "#9467bd",
}
"""Fill colour of an object by its most likely label (``None``: unknown)."""


def new_figure(size: float = 7.0) -> tuple[Figure, Axes]:
    """A square figure with one axis; pyplot is never used, so no display or global state is involved."""
    figure = Figure(figsize=(size, size))
    return figure, figure.subplots()


def draw_world(
    axes: Axes,
    world: World,
    pose: Pose | None = None,
    *,
    probabilities: Mapping[str, float] | None = None,
    path: Sequence[Sequence[float]] | None = None,
    highlight: Sequence[str] = (),
    costmap: tuple[np.ndarray, tuple[float, float, float, float]] | None = None,
    title: str | None = None,
) -> None:
    """Draw objects with their ids, the robot, and optionally goal probabilities, a path and a cost map.

    ``probabilities`` maps object ids to probabilities, shown as the label
    ``id: p`` and an outline whose width grows with p. ``costmap`` is an array
    (rows from ``ymin`` up) and its extent ``(xmin, xmax, ymin, ymax)``;
    infinite cells (obstacles) are left blank.
    """
    if costmap is not None:
        values, extent = costmap
        shown = np.where(np.isfinite(values), values, np.nan)
        image = axes.imshow(shown, origin="lower", extent=extent, cmap="viridis", alpha=0.75, zorder=0)
        axes.figure.colorbar(image, ax=axes, fraction=0.046, pad=0.04, label="cost per metre")
    for obj in world.objects:
        points = obj.points
        colour = LABEL_COLOURS.get(obj.most_likely_label(), LABEL_COLOURS[None])
        axes.fill(points[:, 0], points[:, 1], color=colour, alpha=0.45, zorder=1)
        p = (probabilities or {}).get(obj.id)
        width = 0.8 + 4.0 * p if p is not None else 0.8
        edge = "black" if obj.id in highlight or (p is not None and p >= 0.05) else colour
        closed = np.vstack([points, points[:1]])
        axes.plot(closed[:, 0], closed[:, 1], color=edge, linewidth=width, zorder=2)
        x, y = centroid(points)
        text = obj.id if p is None else f"{obj.id}: {p:.2f}"
        axes.text(
            x, y, text, ha="center", va="center", fontsize=8, zorder=4, fontweight="bold" if p else None
        )
    if path is not None and len(path) > 0:
        line = np.asarray(path, dtype=float)
        axes.plot(line[:, 0], line[:, 1], color="black", linewidth=2.0, zorder=3)
        axes.plot(*line[-1], marker="*", color="gold", markersize=14, markeredgecolor="black", zorder=5)
    if pose is not None:
        axes.plot(pose.x, pose.y, marker="o", color="black", markersize=8, zorder=5)
        axes.arrow(
            pose.x,
            pose.y,
            1.5 * np.cos(pose.yaw),
            1.5 * np.sin(pose.yaw),
            width=0.15,
            color="black",
            zorder=5,
        )
    xmin, ymin, xmax, ymax = world.bounds
    axes.set_xlim(xmin, xmax)
    axes.set_ylim(ymin, ymax)
    axes.set_aspect("equal")
    axes.grid(alpha=0.25)
    axes.set_xlabel("x (m, east)")
    axes.set_ylabel("y (m, north)")
    if title:
        axes.set_title(title, fontsize=10)


def save_figure(figure: Figure, path: str | Path, **metadata: Any) -> Path:
    """Write the figure as a PNG (creating folders); returns the path."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.tight_layout()
    figure.savefig(out, dpi=110, metadata={k: str(v) for k, v in metadata.items()} or None)
    return out
