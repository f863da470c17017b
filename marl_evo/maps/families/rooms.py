"""The paper's room and corridor generator ("Training Environment Generation"), family "rooms".

How each map variable is realised:

- ``room_number`` N: N rectangular rooms, one per cell of a grid of square cells of side
  ``arena_size / 2`` (so about ``arena_size``^2 per four rooms). The occupied cells form a random
  4-connected set of a ceil(sqrt(N)) x ceil(N / ceil(sqrt(N))) grid; rooms keep half of
  ``ROOM_GAP`` (4 m) from the cell borders, so they never overlap and every corridor has room to
  bend. N = 0 is one open square arena of side ``arena_size`` (and no rooms).
- ``room_size`` s in [0, 1]: one side of each room is drawn uniformly in [lo(s), hi(s)], both ends
  growing linearly with s (see `room_side_range`; 4.2..6 m at s = 1, 3.6..4.95 m at s = 0.5 and
  3..3.9 m at s = 0 for the default 20 m arena), the other within a factor ``MAX_ASPECT`` of it and
  in the same range. The smallest side always fits the widest corridor and the robot.
- ``corridor_width`` c in [0, 1]: every corridor's width is drawn in
  ``w_min + (w_max - w_min) * c * [0.75, 1]`` with ``w_min = 2 * robot_radius + 0.4`` (1.4 m for
  the default robot: it still fits with margin) and ``w_max = 3 m`` (see `corridor_width_range`).
- ``convexity``: corridors follow a random spanning tree over neighbouring cells; each is a
  rectilinear staircase between a door of one room and a door of the other. With convexity inf it is
  straight (doors face each other) or a single perpendicular turn (an L). With a finite convexity
  k, its inner legs are about ``LEG_PER_CONVEXITY * k`` metres long (0.5 m at k = 1: many short
  steps, nearly diagonal; 2 m at k = 4: few long legs and sharp 90-degree turns; k = 100 behaves
  like inf, an L or a single Z, but never runs straight through facing doors unless there is no room
  to bend). Where both fit, a zig-zag between facing doors is twice as likely as each L.

Rooms are placed in the order the cell set grew, each where the corridor to its parent room fits
(lined up with it as a last resort); corridors avoid rooms other than the two they join where they
can. Free space is the union of rooms and corridors, closed by ``CLOSING`` metres so that no wall is
thinner than twice that. Every map is checked to be connected for a disc of radius
``robot_radius + 0.1`` (the eroded free space is one polygon, and one component on the map's
clearance grid); failures are retried with the same generator and, past ``MAX_TRIES``, raise
`MapGenerationError`.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon, box

from marl_evo.config import EnvConfig
from marl_evo.maps.base import Map
from marl_evo.maps.families.common import MapGenerationError, connection_clearance, is_connected_map
from marl_evo.maps.registry import register_map_family

ROOM_GAP = 4.0
"""Smallest distance [m] between two rooms (each keeps half of it from its cell's border)."""
MIN_ROOM_SIDE = 3.0
"""Smallest room side [m] (raised to the widest corridor where that is larger)."""
STAGGER = 0.5
"""Columns (or rows) of the room grid are shifted by up to this fraction of a cell."""
MAX_ASPECT = 1.4
"""Largest ratio of a room's long side to its short side (before clipping to the side range)."""
LEG_PER_CONVEXITY = 0.5
"""Length [m] of a staircase's inner legs per unit of convexity."""
MIN_LEG = 0.25
"""Shortest staircase leg [m]."""
DOOR_DEPTH = 0.5
"""How far [m] a corridor's centre line reaches into the rooms it joins."""
STUB_MARGIN = 0.3
"""A corridor's first and last legs clear the other walls of its rooms by this much [m]."""
THIRD_ROOM_MARGIN = 0.3
"""Corridors keep this far [m] from rooms other than the two they join, where they can."""
CLOSING = 0.2
"""Gaps in the walls narrower than twice this [m] are closed (no slivers of wall)."""
MAX_TRIES = 20
CORRIDOR_TRIES = 12


def room_side_range(config: EnvConfig) -> tuple[float, float]:
    """(lo, hi) [m] of the room sides drawn for ``config.room_size``."""
    cell = _cell_side(config)
    smallest = _min_room_side(config)
    span = cell - _room_gap(config) - smallest
    s = config.room_size
    return smallest + span * 0.4 * s, smallest + span * (0.3 + 0.7 * s)


def corridor_width_range(config: EnvConfig) -> tuple[float, float]:
    """(lo, hi) [m] of the corridor widths drawn for ``config.corridor_width``."""
    w_min, w_max = _width_limits(config)
    c = config.corridor_width
    return w_min + (w_max - w_min) * c * 0.75, w_min + (w_max - w_min) * c


def _width_limits(config: EnvConfig) -> tuple[float, float]:
    w_min = 2.0 * config.robot_radius + 0.4
    return w_min, max(3.0, w_min + 1.0)


def _min_room_side(config: EnvConfig) -> float:
    return max(MIN_ROOM_SIDE, _width_limits(config)[1])


def _room_gap(config: EnvConfig) -> float:
    return max(ROOM_GAP, _width_limits(config)[1] + 1.0)


def _cell_side(config: EnvConfig) -> float:
    return max(config.arena_size / 2.0, _min_room_side(config) + _room_gap(config) + 1.0)


# ---------------------------------------------------------------------------------------------
# corridor shapes in a canonical frame: room A on the left, room B on the right
# ---------------------------------------------------------------------------------------------

Box = tuple[float, float, float, float]


def _flip_y(b: Box) -> Box:
    return (b[0], -b[3], b[2], -b[1])


def _rot180(b: Box) -> Box:
    return (-b[2], -b[3], -b[0], -b[1])


def _straight(a: Box, b: Box, w: float, rng: np.random.Generator) -> np.ndarray | None:
    h = w / 2.0
    lo, hi = max(a[1], b[1]) + h, min(a[3], b[3]) - h
    if lo > hi:
        return None
    y = lo + (hi - lo) * rng.random()
    return np.array([[a[2] - DOOR_DEPTH, y], [b[0] + DOOR_DEPTH, y]])


def _steps(total: float, leg: float) -> int:
    return max(1, round(total / (2.0 * leg)))


def _zigzag(a: Box, b: Box, w: float, leg: float, rng: np.random.Generator) -> np.ndarray | None:
    """A staircase from A's right wall to B's left wall: H, V, H, ..., V, H (n vertical legs)."""
    h = w / 2.0
    s = h + STUB_MARGIN
    dx = b[0] - a[2]
    if dx < 2.0 * s or a[3] - a[1] < w or b[3] - b[1] < w:
        return None
    for _ in range(4):
        ya = a[1] + h + (a[3] - a[1] - w) * rng.random()
        yb = b[1] + h + (b[3] - b[1] - w) * rng.random()
        if abs(yb - ya) >= 2.0 * MIN_LEG:
            break
    else:
        return None
    dy = yb - ya
    n = _steps(dx - 2.0 * s + abs(dy), leg)
    n = max(1, min(n, int(abs(dy) // MIN_LEG), int((dx - 2.0 * s) // MIN_LEG) or 1))
    hx = (dx - 2.0 * s) / n
    x, y = a[2] + s + hx / 2.0, ya
    pts = [(a[2] - DOOR_DEPTH, ya), (x, y)]
    for k in range(n):
        y += dy / n
        pts.append((x, y))
        if k < n - 1:
            x += hx
            pts.append((x, y))
    pts.append((b[0] + DOOR_DEPTH, y))
    return np.asarray(pts)


def _right_up(a: Box, b: Box, w: float, leg: float | None, rng: np.random.Generator) -> np.ndarray | None:
    """Out of A's right wall, into B's bottom wall: H, V, H, V, ..., H, V (an L when n = 1)."""
    h = w / 2.0
    s = h + STUB_MARGIN
    ya_lo, ya_hi = a[1] + h, min(a[3] - h, b[1] - s)
    xb_lo, xb_hi = b[0] + h, b[2] - h
    if ya_lo > ya_hi or xb_lo > xb_hi:
        return None
    ya = ya_lo + (ya_hi - ya_lo) * rng.random()
    xb = xb_lo + (xb_hi - xb_lo) * rng.random()
    dx, dy = xb - a[2], b[1] - ya
    if leg is None:
        n = 1
    else:
        n = _steps(dx + dy - 2.0 * s, leg)
        n = max(1, min(n, int((dx - s) // MIN_LEG), int((dy - s) // MIN_LEG)))
    hx = (dx - s) / (n - 0.5) if n > 1 else 0.0
    hy = (dy - s) / (n - 0.5) if n > 1 else 0.0
    x, y = (a[2] + s + hx / 2.0, ya) if n > 1 else (xb, ya)
    pts = [(a[2] - DOOR_DEPTH, ya), (x, y)]
    for k in range(n):
        y = y + hy if k < n - 1 else b[1] + DOOR_DEPTH
        pts.append((x, y))
        if k < n - 1:
            x += hx
            pts.append((x, y))
    return np.asarray(pts)


def _canonical_options(a: Box, b: Box, w: float, convexity: float):
    """Feasible corridor shapes, each a function rng -> polyline (canonical frame) or None."""
    finite = math.isfinite(convexity)
    leg = LEG_PER_CONVEXITY * convexity if finite else None
    flip = np.array([1.0, -1.0])

    def right_up(rng):
        return _right_up(a, b, w, leg, rng)

    def right_down(rng):
        p = _right_up(_flip_y(a), _flip_y(b), w, leg, rng)
        return None if p is None else p * flip

    def up_right(rng):  # out of A's top wall, into B's left wall: B->A turned by 180 degrees
        p = _right_up(_rot180(b), _rot180(a), w, leg, rng)
        return None if p is None else -p[::-1]

    def down_right(rng):
        p = _right_up(_flip_y(_rot180(b)), _flip_y(_rot180(a)), w, leg, rng)
        return None if p is None else -(p * flip)[::-1]

    def straight(rng):
        return _straight(a, b, w, rng)

    def zigzag(rng):
        return _zigzag(a, b, w, leg, rng)

    h = w / 2.0
    s = h + STUB_MARGIN
    options = []  # (weight, shape)
    if min(a[3] - h, b[1] - s) >= a[1] + h:
        options.append((1.0, right_up))
    if a[3] - h >= max(a[1] + h, b[3] + s):
        options.append((1.0, right_down))
    if b[3] - h >= max(b[1] + h, a[3] + s):
        options.append((1.0, up_right))
    if min(b[3] - h, a[1] - s) >= b[1] + h:
        options.append((1.0, down_right))
    can_straight = max(a[1], b[1]) + h <= min(a[3], b[3]) - h
    if not finite:
        if can_straight:
            options.append((1.0, straight))
    elif b[0] - a[2] >= 2.0 * s:
        options.append((2.0, zigzag))
    if not options and can_straight:
        options.append((1.0, straight))  # a finite convexity with no room to bend: a straight corridor
    return options


# frames: canonical (x', y') -> world (x, y)
def _to_world(points: np.ndarray, vertical: bool) -> np.ndarray:
    if not vertical:
        return points
    return np.stack([-points[:, 1], points[:, 0]], axis=1)


def _to_canonical_box(b: Box, vertical: bool) -> Box:
    if not vertical:
        return b
    x0, y0, x1, y1 = b
    return (y0, -x1, y1, -x0)  # (x, y) -> (y, -x)


def _leg_boxes(path: np.ndarray, w: float) -> np.ndarray:
    """Axis-aligned rectangles [L, 4] covering each leg's band (a little generous at the ends)."""
    h = w / 2.0
    p, q = path[:-1], path[1:]
    lo = np.minimum(p, q) - h
    hi = np.maximum(p, q) + h
    return np.concatenate([lo, hi], axis=1)


def _hits(legs: np.ndarray, rooms: np.ndarray) -> bool:
    m = THIRD_ROOM_MARGIN
    if len(rooms) == 0:
        return False
    overlap = (
        (legs[:, None, 0] < rooms[None, :, 2] + m)
        & (legs[:, None, 2] > rooms[None, :, 0] - m)
        & (legs[:, None, 1] < rooms[None, :, 3] + m)
        & (legs[:, None, 3] > rooms[None, :, 1] - m)
    )
    return bool(overlap.any())


# ---------------------------------------------------------------------------------------------
# the generator
# ---------------------------------------------------------------------------------------------


def _layout(n: int, rng: np.random.Generator) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """A random 4-connected set of n grid cells and a spanning tree over it (pairs of indices)."""
    cols = math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    if rng.random() < 0.5:
        cols, rows = rows, cols
    start = (int(rng.integers(rows)), int(rng.integers(cols)))
    cells = [start]
    where = {start: 0}
    edges: list[tuple[int, int]] = []
    while len(cells) < n:
        frontier = sorted(
            {
                (nb, where[c])
                for c in cells
                for nb in ((c[0] + 1, c[1]), (c[0] - 1, c[1]), (c[0], c[1] + 1), (c[0], c[1] - 1))
                if 0 <= nb[0] < rows and 0 <= nb[1] < cols and nb not in where
            }
        )
        cell, parent = frontier[int(rng.integers(len(frontier)))]
        where[cell] = len(cells)
        cells.append(cell)
        edges.append((parent, where[cell]))
    return cells, edges


def _pair(cells, rooms, i: int, j: int):
    """(vertical, A index, B index, A box, B box) in the canonical frame: A left of B."""
    (ri, ci), (rj, cj) = cells[i], cells[j]
    vertical = ci == cj
    a_idx, b_idx = (i, j) if (rj > ri or cj > ci) else (j, i)  # A: the lower or left room
    a = _to_canonical_box(tuple(rooms[a_idx]), vertical)
    b = _to_canonical_box(tuple(rooms[b_idx]), vertical)
    return vertical, a_idx, b_idx, a, b


def _try_build(config: EnvConfig, rng: np.random.Generator, stagger: float = STAGGER) -> Map | None:
    n = config.room_number
    cell = _cell_side(config)
    gap = _room_gap(config)
    lo, hi = room_side_range(config)
    w_lo, w_hi = corridor_width_range(config)
    cells, edges = _layout(n, rng)
    parent_of = {child: parent for parent, child in edges}
    # stagger the grid: shift every column up (or every row sideways) by a random fraction of a cell,
    # so that neighbouring rooms are offset and corridors have to bend (L's, long zig-zags)
    shift_columns = rng.random() < 0.5
    count = 1 + max(c for _, c in cells) if shift_columns else 1 + max(r for r, _ in cells)
    shifts = rng.random(count) * stagger * cell

    # Rooms in growth order; each is placed so that the corridor to its parent room can be built.
    rooms = np.empty((n, 4))
    widths = np.empty(len(edges))
    for k, (r, c) in enumerate(cells):
        u = rng.random(3)
        w = lo + (hi - lo) * u[0]  # one side in [lo, hi], the other within MAX_ASPECT of it
        h = float(np.clip(w * MAX_ASPECT ** (2.0 * u[1] - 1.0), lo, hi))
        if u[2] < 0.5:
            w, h = h, w
        x_lo = c * cell + gap / 2.0 + (0.0 if shift_columns else shifts[r])
        y_lo = r * cell + gap / 2.0 + (shifts[c] if shift_columns else 0.0)
        x_span, y_span = cell - gap - w, cell - gap - h
        if k > 0:
            widths[k - 1] = w_lo + (w_hi - w_lo) * rng.random()
        for _ in range(8):
            x, y = x_lo + x_span * rng.random(), y_lo + y_span * rng.random()
            rooms[k] = (x, y, x + w, y + h)
            if k == 0:
                break
            _, _, _, a, b = _pair(cells, rooms, parent_of[k], k)
            if _canonical_options(a, b, widths[k - 1], config.convexity):
                break
        else:  # line the room up with its parent: a straight corridor then fits
            p = rooms[parent_of[k]]
            if cells[parent_of[k]][0] == r:
                y = float(np.clip(p[1], y_lo, y_lo + y_span))
            else:
                x = float(np.clip(p[0], x_lo, x_lo + x_span))
            rooms[k] = (x, y, x + w, y + h)

    paths = []
    for e, (i, j) in enumerate(edges):
        vertical, a_idx, b_idx, a, b = _pair(cells, rooms, i, j)
        others = np.delete(rooms, [a_idx, b_idx], axis=0)
        width = float(widths[e])
        options = _canonical_options(a, b, width, config.convexity)
        weights = np.array([wt for wt, _ in options])
        best = None
        for _ in range(CORRIDOR_TRIES if options else 0):
            shape = options[int(rng.choice(len(options), p=weights / weights.sum()))][1]
            path = shape(rng)
            if path is None:
                continue
            path = _to_world(path, vertical)
            best = path
            if not _hits(_leg_boxes(path, width), others):
                break
        if best is None:
            path = _straight(a, b, width, rng)
            if path is None:
                return None
            best = _to_world(path, vertical)
        paths.append(best)

    room_polys = list(shapely.box(rooms[:, 0], rooms[:, 1], rooms[:, 2], rooms[:, 3]))
    corridor_polys = list(
        shapely.buffer(
            [LineString(p) for p in paths], np.asarray(widths) / 2.0, cap_style="flat", join_style="mitre"
        )
    )
    union = shapely.union_all(room_polys + corridor_polys)
    closed = union.buffer(CLOSING, join_style="mitre").buffer(-CLOSING, join_style="mitre")
    # GEOS simplifies buffer input below about 1 % of the distance; the union puts such bits back
    free = shapely.union_all([closed, union])
    if not isinstance(free, Polygon) or not free.is_valid or free.is_empty:
        return None
    m = Map(
        free,
        "rooms",
        rooms=room_polys,
        corridors=corridor_polys,
        corridor_paths=paths,
        corridor_widths=[float(w) for w in widths],
    )
    if not is_connected_map(m, connection_clearance(config)):
        return None
    return m


@register_map_family("rooms")
def build_rooms(config: EnvConfig, rng: np.random.Generator) -> Map:
    """The paper's generator: ``room_number`` rooms joined by corridors (0: one open arena)."""
    if config.room_number == 0:
        a = config.arena_size
        return Map(box(0.0, 0.0, a, a), "rooms")
    for attempt in range(MAX_TRIES):
        m = _try_build(config, rng, STAGGER if attempt < MAX_TRIES // 2 else 0.0)
        if m is not None:
            return m
    raise MapGenerationError(
        f"rooms: no connected map in {MAX_TRIES} tries for room_number={config.room_number}, "
        f"room_size={config.room_size}, corridor_width={config.corridor_width}, "
        f"convexity={config.convexity}, arena_size={config.arena_size}, robot_radius={config.robot_radius}"
    )
