"""Figures of a front. Each figure is two halves: `*_data` extracts plain arrays from a Front (unit
tested), `draw_*` draws them on an Axes it is given and returns it."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hybridplan.io.atomic import atomic_path
from hybridplan.io.frames import MapFrame
from hybridplan.io.maps import rows_to_occupancy
from hybridplan.model.grid import FieldConstants, Grid

if TYPE_CHECKING:  # fronts are read and written above the reports (front.py) and handed in; annotations only
    from hybridplan.front import Front

# Okabe-Ito: distinguishable with the common colour-vision deficiencies.
PALETTE = ["#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442", "#000000"]
MAX_ARROWS = 12  # more refined members than this are drawn as the points they came from, not arrows
SOURCE_MARKERS = {"random": "s", "nsga2": "o", "refined": "*", "seed": "^", "perturbed": "v"}


def grid_of(front: Front) -> Grid:
    """The grid a front was computed on, rebuilt from the rows and constants in front.json."""
    scen = front.scenario
    return _grid(tuple(scen["rows"]), tuple(sorted(scen.get("constants", {}).items())))


@lru_cache(maxsize=1)
def _grid(rows: tuple[str, ...], constants: tuple) -> Grid:
    """One grid (and its fields) for the figures of one front: front.png, front.html and the report each
    draw the map, and on a 2048 x 2048 map rebuilding it took 2 s each time."""
    return Grid(rows_to_occupancy(list(rows), "front.json scenario.rows"), FieldConstants(**dict(constants)))


@dataclass(frozen=True)
class MapData:
    occupancy: np.ndarray  # (H, W) bool
    field: np.ndarray  # (H, W) float, the safety measure's per-cell field, NaN on obstacles
    field_label: str
    start: tuple[float, float]
    goal: tuple[float, float]
    view: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # x0, x1, y0, y1 shown, in cells
    frame: MapFrame | None = None  # labels the axes in metres (maps with a resolution, origin yaw 0)


CROP_MARGIN = 10  # cells around a map's free cells that its figures show


def map_view(occupancy: np.ndarray, cropped: bool) -> tuple[float, float, float, float]:
    """The part of the map a figure shows, in cells: the whole map, or (`cropped`, for ROS maps, whose
    SLAM images are mostly unknown space around the building) the free cells' bounding box and a
    margin of CROP_MARGIN cells."""
    h, w = occupancy.shape
    jj, ii = np.nonzero(~occupancy)
    if not cropped or len(ii) == 0:
        return 0.0, float(w), 0.0, float(h)
    return (float(max(0, ii.min() - CROP_MARGIN)), float(min(w, ii.max() + 1 + CROP_MARGIN)),
            float(max(0, jj.min() - CROP_MARGIN)), float(min(h, jj.max() + 1 + CROP_MARGIN)))


def map_data(front: Front) -> MapData:
    """The map under the field of the (first) safety measure."""
    grid = grid_of(front)
    safety = front.names[1]
    if safety == "potential":
        values, label = grid.potential.copy(), "potential P per cell"
    elif safety == "visibility":
        values, label = grid.visibility.copy(), "local visibility (mean ray length)"
    elif safety == "clearance":
        values, label = grid.centre_distance.copy(), "distance from each cell's centre to the nearest obstacle's"
    else:
        values, label = grid.obstacle_neighbours.astype(np.float64), "obstacle neighbours per cell"
    values[grid.occupancy] = np.nan
    frame = front.scenario.get("map_frame")
    frame = MapFrame.from_dict(frame) if frame else None
    metres = frame if frame is not None and frame.origin[2] == 0.0 else None  # a rotated frame: cells
    return MapData(grid.occupancy, values, label, tuple(front.scenario["start"]), tuple(front.scenario["goal"]),
                   map_view(grid.occupancy, cropped=frame is not None), metres)


MAX_FIGURE_CELLS = 1024  # blocks per side a figure's map is drawn with: more than a page or a screen shows


def block_reduced(occupancy: np.ndarray, field: np.ndarray, cells: int) -> tuple[np.ndarray, np.ndarray]:
    """The map in blocks of `cells` x `cells` cells (padded with obstacle to whole blocks): a block with any
    obstacle cell is an obstacle, else its field's mean (`field` NaN on obstacles stays NaN there)."""
    if cells <= 1:
        return occupancy, field
    h, w = (math.ceil(n / cells) * cells for n in occupancy.shape)
    occ = np.pad(occupancy, ((0, h - occupancy.shape[0]), (0, w - occupancy.shape[1])), constant_values=True)
    values = np.pad(field, ((0, h - field.shape[0]), (0, w - field.shape[1])), constant_values=np.nan)
    return (occ.reshape(h // cells, cells, w // cells, cells).any(axis=(1, 3)),
            values.reshape(h // cells, cells, w // cells, cells).mean(axis=(1, 3)))


def draw_map(ax, data: MapData, colorbar: bool = True):
    """Safety field as a heat map, obstacles black, start and goal marked; cell units, y up. A map larger
    than MAX_FIGURE_CELLS a side is drawn in blocks (matplotlib resampled all 4M cells of a 2048 x 2048
    map for a few hundred pixels)."""
    cells = max(1, math.ceil(max(data.occupancy.shape) / MAX_FIGURE_CELLS))
    occupancy, field = block_reduced(data.occupancy, data.field, cells)
    h, w = occupancy.shape[0] * cells, occupancy.shape[1] * cells
    im = ax.imshow(field, origin="lower", extent=(0, w, 0, h), cmap="viridis", interpolation="nearest")
    obstacles = np.where(occupancy, 1.0, np.nan)
    ax.imshow(obstacles, origin="lower", extent=(0, w, 0, h), cmap="gray_r", vmin=0, vmax=1,
              interpolation="nearest")
    ax.plot(*data.start, marker="o", color="white", markeredgecolor="black", markersize=8, linestyle="none")
    ax.plot(*data.goal, marker="*", color="white", markeredgecolor="black", markersize=12, linestyle="none")
    whole = (0.0, data.occupancy.shape[1], 0.0, data.occupancy.shape[0])
    x0, x1, y0, y1 = data.view if data.view[1] > data.view[0] else whole
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    if data.frame is None:
        ax.set_xlabel("x (cells)")
        ax.set_ylabel("y (cells)")
    else:  # drawn in cells, labelled in map-frame metres: origin + resolution x cell point
        from matplotlib.ticker import FuncFormatter

        frame = data.frame
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{frame.origin[0] + frame.resolution * v:g}"))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{frame.origin[1] + frame.resolution * v:g}"))
        ax.set_xlabel("x (m, map frame)")
        ax.set_ylabel("y (m, map frame)")
    if colorbar:
        ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label=data.field_label)
    return ax


@dataclass(frozen=True)
class FrontData:
    values: np.ndarray  # (K, M) natural objectives, sorted by length
    paths: tuple[np.ndarray, ...]
    sources: tuple[str, ...]  # the kind only: random, seed, perturbed, nsga2, refined
    classes: tuple[str, ...]  # homotopy label of each solution ("?" where none was given)
    class_colours: dict[str, str]  # one colour per class, the same on every page
    names: tuple[str, ...]
    senses: tuple[str, ...]
    refined_from: tuple[tuple[float, ...] | None, ...] = ()  # each solution's original, if refined


def class_colours(labels) -> dict[str, str]:
    ordered = sorted(set(labels), key=lambda h: (len(h), h))
    return {h: PALETTE[k % len(PALETTE)] for k, h in enumerate(ordered)}


def front_data(front: Front) -> FrontData:
    values = front.values
    idx = np.argsort(values[:, 0], kind="stable")
    classes = tuple(front.solutions[i].homotopy or "?" for i in idx)
    return FrontData(values[idx], tuple(front.solutions[i].path for i in idx),
                     tuple(front.solutions[i].source.split(":")[0] for i in idx), classes, class_colours(classes),
                     front.names, front.senses, tuple(front.solutions[i].refined_from for i in idx))


def objective_pairs(n_obj: int) -> list[tuple[int, int]]:
    """The pairwise projections a front of `n_obj` objectives is drawn in: (0, 1) alone for two."""
    return [(i, j) for i in range(n_obj) for j in range(i + 1, n_obj)]


def thinned(path: np.ndarray, spacing: float = 0.25) -> np.ndarray:
    """Every k-th point of a dense path (both ends kept), about `spacing` cells apart: what a figure
    can show of a curve, at a fraction of the drawing time of its 0.05-cell points."""
    if len(path) < 3:
        return path
    step = max(1, int(spacing / max(float(np.median(np.linalg.norm(np.diff(path, axis=0), axis=1))), 1e-9)))
    keep = np.append(np.arange(0, len(path) - 1, step), len(path) - 1)
    return path[keep]


def draw_paths(ax, data: FrontData, legend: bool = True):
    """The front's paths on a map, coloured by homotopy class: one collection of lines per class (a line
    each cost matplotlib about 2 ms; 200 paths took most of front.png's drawing)."""
    from matplotlib.collections import LineCollection

    for cls in sorted(set(data.classes), key=data.classes.index):
        lines = [thinned(path) for path, c in zip(data.paths, data.classes) if c == cls]
        ax.add_collection(LineCollection(lines, colors=data.class_colours[cls], linewidths=1.1, alpha=0.8,
                                         label=f"class {cls}"))
    if legend and data.classes:
        ax.legend(fontsize=8, loc="upper left", framealpha=0.85)
    return ax


def draw_front(ax, data: FrontData, pair: tuple[int, int] = (0, 1), legend: bool = True):
    """The front in objective space, objectives `pair` (a projection when there are more than two):
    colour = homotopy class, marker = where the solution came from."""
    i, j = pair
    v = data.values[:, [i, j]]
    if data.values.shape[1] == 2:  # the staircase line only means something in two objectives
        ax.plot(v[:, 0], v[:, 1], color="0.75", linewidth=0.8, zorder=1)
    for cls, colour in data.class_colours.items():
        for source in sorted(set(data.sources)):
            mask = np.array([c == cls and s == source for c, s in zip(data.classes, data.sources)])
            if mask.any():
                ax.scatter(v[mask, 0], v[mask, 1], color=colour, s=26, zorder=2,
                           marker=SOURCE_MARKERS.get(source, "o"), edgecolors="black", linewidths=0.4,
                           label=f"{cls} / {source}")
    moved = [(value, original) for value, original in zip(v, data.refined_from) if original is not None]
    if 0 < len(moved) <= MAX_ARROWS:  # a few refined members: an arrow from where each was
        for value, original in moved:
            ax.annotate("", xy=value, xytext=(original[i], original[j]), zorder=3,
                        arrowprops={"arrowstyle": "->", "color": "#D55E00", "linewidth": 1.0})
    elif moved:  # a refined front: the members it came from, as small points behind it
        before = np.unique(np.array([[o[i], o[j]] for _, o in moved]), axis=0)
        ax.scatter(before[:, 0], before[:, 1], s=6, color="#D55E00", alpha=0.6, zorder=1,
                   label="refined from")
    ax.set_xlabel(f"{data.names[i]} ({data.senses[i]}imise)")
    ax.set_ylabel(f"{data.names[j]} ({data.senses[j]}imise)")
    ax.grid(True, linewidth=0.3)
    if legend:
        ax.legend(fontsize=7, title="class / source", title_fontsize=7)
    return ax


def write_front_png(front: Front, path: str | Path) -> None:
    """front.png: the map with its safety field and the front's paths, beside the front in objective space."""
    # A Figure of its own, drawn by Agg: pyplot (its backends and state) is a quarter of a second to import,
    # which a run without a report would pay for this one image.
    from matplotlib.figure import Figure

    data = front_data(front)
    pairs = objective_pairs(data.values.shape[1])
    width = 6.0 * (1 + len(pairs))
    fig = Figure(figsize=(width, 5.2))
    axes = fig.subplots(1, 1 + len(pairs))
    draw_map(axes[0], map_data(front))
    draw_paths(axes[0], data)
    axes[0].set_title(f"{front.scenario['name']}: {len(data.paths)} front paths by homotopy class", fontsize=10)
    for k, (ax, pair) in enumerate(zip(axes[1:], pairs)):
        draw_front(ax, data, pair, legend=k == 0)
        ax.set_title("front in objective space" if len(pairs) == 1 else "front, projected", fontsize=10)
    # Margins fixed in inches: tight_layout measured every label by drawing the figure once more (a third
    # of the time front.png took).
    fig.subplots_adjust(left=0.8 / width, right=1.0 - 0.15 / width, bottom=0.55 / 5.2, top=1.0 - 0.35 / 5.2,
                        wspace=0.3)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
