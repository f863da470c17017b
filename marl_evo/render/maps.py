"""Pictures of maps: one map, or the paper's map-comparison figure (one row per map variable).

matplotlib is imported inside the functions, with the non-interactive "Agg" backend.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from marl_evo.config import paper_ranges
from marl_evo.maps import generate_map
from marl_evo.maps.base import polygons_of

if TYPE_CHECKING:
    from marl_evo.config import VariableRanges
    from marl_evo.maps.base import Map

FREE_COLOUR = "#f7f5ef"
OCCUPIED_COLOUR = "#8c8c8c"
WALL_COLOUR = "#1f1f1f"
CORRIDOR_COLOUR = "#e3ecf5"
PATH_COLOUR = "#1565c0"
MAP_VARIABLES = ("room_number", "room_size", "corridor_width", "convexity")


def _pyplot():
    import matplotlib

    if matplotlib.get_backend().lower() != "agg":
        matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _polygon_path(polygons):
    from matplotlib.path import Path as MplPath

    verts, codes = [], []
    for poly in polygons:
        for ring in (poly.exterior, *poly.interiors):
            xy = np.asarray(ring.coords)[:, :2]
            verts.append(xy)
            codes.append([MplPath.MOVETO] + [MplPath.LINETO] * (len(xy) - 2) + [MplPath.CLOSEPOLY])
    return MplPath(np.concatenate(verts), np.concatenate(codes))


def draw_map(
    ax: Any, map: Map, *, path: np.ndarray | None = None, wall_width: float = 1.2, parts: bool = True
) -> Any:
    """Draw ``map`` on a matplotlib axes: occupied space grey, free space light, walls dark.

    With ``parts`` the corridors of a rooms map are tinted, so they read apart from the rooms.
    ``path`` [P, 2], if given, is drawn as a line from a green start to a red goal.
    """
    from matplotlib.collections import LineCollection
    from matplotlib.patches import PathPatch, Rectangle

    x0, y0, x1, y1 = map.bounds
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor=OCCUPIED_COLOUR, edgecolor="none", zorder=0))
    ax.add_patch(
        PathPatch(_polygon_path(polygons_of(map.free)), facecolor=FREE_COLOUR, edgecolor="none", zorder=1)
    )
    if parts and map.corridors:
        import shapely

        halls = shapely.difference(shapely.union_all(map.corridors), shapely.union_all(map.rooms))
        halls = shapely.intersection(halls, map.free)
        hall_polys = polygons_of(halls)
        if hall_polys:
            ax.add_patch(
                PathPatch(_polygon_path(hall_polys), facecolor=CORRIDOR_COLOUR, edgecolor="none", zorder=1.5)
            )
    walls = map.walls
    ax.add_collection(
        LineCollection(walls.reshape(-1, 2, 2), colors=WALL_COLOUR, linewidths=wall_width, zorder=2)
    )
    if path is not None:
        p = np.asarray(path, dtype=float).reshape(-1, 2)
        ax.plot(p[:, 0], p[:, 1], color=PATH_COLOUR, linewidth=1.6, zorder=3)
        ax.plot(*p[0], marker="o", color="#2e7d32", markersize=6, zorder=4)
        ax.plot(*p[-1], marker="*", color="#c62828", markersize=9, zorder=4)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    return ax


def save_map_png(
    map: Map, path: str | Path, title: str | None = None, *, route: np.ndarray | None = None, dpi: int = 120
) -> Path:
    """Write one map (and optionally a route [P, 2]) to a PNG file; returns the path."""
    plt = _pyplot()
    x0, y0, x1, y1 = map.bounds
    scale = 6.0 / max(x1 - x0, y1 - y0)
    fig, ax = plt.subplots(
        figsize=(max(2.0, (x1 - x0) * scale), max(2.0, (y1 - y0) * scale) + (0.4 if title else 0.0))
    )
    try:
        draw_map(ax, map, path=route)
        if title:
            ax.set_title(title, fontsize=11)
        fig.tight_layout()
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=dpi)
    finally:
        plt.close(fig)
    return path


def _value_text(name: str, value: float) -> str:
    if isinstance(value, float) and math.isinf(value):
        return f"{name} = inf"
    if name == "room_number":
        return f"{name} = {int(value)}"
    if name == "convexity":
        return f"{name} = {value:g}"
    return f"{name} = {value:.3g}"


def save_gallery(out: str | Path, ranges: VariableRanges | None = None, seed: int = 0, n: int = 5) -> Path:
    """The paper's map-comparison figure: one row per map variable swept over its range.

    Each row sweeps one of room_number, room_size, corridor_width and convexity over ``n`` values
    of its range (``ranges.grid``; the paper's training ranges by default) with the other variables
    at ``ranges.moderate()``, every panel of a row built from the same ``seed`` and drawn at the same
    scale. ``out`` is a PNG path, or a folder to write ``map_gallery.png`` into. Returns the path.
    """
    if ranges is None:
        ranges = paper_ranges()
    out = Path(out)
    if out.suffix.lower() != ".png":
        out = out / "map_gallery.png"
    base = ranges.moderate()
    rows = []
    for name in MAP_VARIABLES:
        values = ranges.grid(name, n)
        rows.append((name, [(v, generate_map(base.replace(**{name: v}), seed)) for v in values]))
    cols = max(len(maps) for _, maps in rows)

    plt = _pyplot()
    fig, axes = plt.subplots(len(rows), cols, figsize=(2.7 * cols + 0.6, 2.9 * len(rows)), squeeze=False)
    try:
        for r, (name, maps) in enumerate(rows):
            span = max(max(m.bounds[2] - m.bounds[0], m.bounds[3] - m.bounds[1]) for _, m in maps)
            for c in range(cols):
                ax = axes[r][c]
                if c >= len(maps):
                    ax.axis("off")
                    continue
                value, m = maps[c]
                draw_map(ax, m, wall_width=0.9)
                cx = (m.bounds[0] + m.bounds[2]) / 2.0
                cy = (m.bounds[1] + m.bounds[3]) / 2.0
                ax.set_xlim(cx - span / 2.0, cx + span / 2.0)
                ax.set_ylim(cy - span / 2.0, cy + span / 2.0)
                ax.set_facecolor("white")
                ax.set_title(_value_text(name, value), fontsize=10)
                for spine in ax.spines.values():
                    spine.set_visible(False)
            axes[r][0].set_ylabel(name.replace("_", " "), fontsize=11, fontweight="bold")
        others = ", ".join(
            f"{v}={getattr(base, v):g}"
            if not isinstance(getattr(base, v), int)
            else f"{v}={getattr(base, v)}"
            for v in MAP_VARIABLES
        )
        fig.suptitle(f"Map variables, one row each (others moderate: {others}; seed {seed})", fontsize=11)
        fig.tight_layout(rect=(0, 0, 1, 0.97))
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=110)
    finally:
        plt.close(fig)
    return out
