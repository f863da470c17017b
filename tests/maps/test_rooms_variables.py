"""Each map variable does what the paper says, measured on averages over many seeds."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy import ndimage

from marl_evo.config import EnvConfig
from marl_evo.maps import generate_map
from marl_evo.maps.families.rooms import corridor_width_range, room_side_range

SEEDS = range(30)


def _maps(**changes):
    cfg = EnvConfig(
        **{"room_number": 4, "room_size": 0.75, "corridor_width": 0.75, "convexity": 3.0, **changes}
    )
    return [generate_map(cfg, s) for s in SEEDS]


def _turns(path: np.ndarray) -> int:
    d = np.diff(path, axis=0)
    d = d[np.hypot(d[:, 0], d[:, 1]) > 1e-9]
    cross = d[1:, 0] * d[:-1, 1] - d[1:, 1] * d[:-1, 0]
    return int((np.abs(cross) > 1e-9).sum())


def _legs(path: np.ndarray) -> np.ndarray:
    d = np.diff(path, axis=0)
    return np.hypot(d[:, 0], d[:, 1])


def _room_like_regions(m, core: float, res: float = 0.1) -> int:
    """Components of the free grid eroded so far that corridors vanish and rooms stay."""
    occ, _ = m.occupancy(res)
    deep = ndimage.distance_transform_edt(~occ) * res >= core
    return ndimage.label(deep)[1]


def test_more_rooms_give_more_rooms():
    counts = {}
    for n in (0, 1, 2, 3, 4, 6, 9):
        maps = _maps(room_number=n, room_size=1.0, corridor_width=0.5, convexity=math.inf)
        assert all(len(m.rooms) == n for m in maps)
        # room sides at room_size 1 are at least 4.2 m; corridors at width 0.5 at most 2.2 m, whose
        # widest inscribed disc (at an L's corner) has radius 0.59 * 2.2 = 1.3 m
        regions = [_room_like_regions(m, core=1.5) for m in maps]
        counts[n] = np.mean(regions)
        # where corridors meet, their junction can make one more wide region now and then
        assert np.median(regions) == max(n, 1), (n, regions)
        assert np.mean(np.asarray(regions) == max(n, 1)) >= 0.75, (n, regions)
        assert min(regions) >= max(n, 1), (n, regions)
    values = [counts[n] for n in sorted(counts) if n > 0]
    assert all(b > a for a, b in itertools.pairwise(values))


def test_larger_room_size_gives_larger_rooms():
    means = {}
    for s in (0.0, 0.5, 0.75, 1.0):
        areas = [r.area for m in _maps(room_size=s) for r in m.rooms]
        means[s] = np.mean(areas)
        lo, hi = room_side_range(EnvConfig(room_size=s))
        assert lo * lo - 1e-9 <= min(areas) and max(areas) <= hi * hi + 1e-9
        sides = [
            side
            for m in _maps(room_size=s)[:5]
            for r in m.rooms
            for side in np.ptp(np.asarray(r.exterior.coords), axis=0)
        ]
        assert min(sides) >= 3.0 - 1e-9  # a robot of radius 0.5 fits
    assert means[0.0] < means[0.5] < means[0.75] < means[1.0]
    assert means[1.0] > 1.3 * means[0.5]
    # the free space as a whole grows too
    assert np.mean([m.area for m in _maps(room_size=1.0)]) > np.mean([m.area for m in _maps(room_size=0.5)])


def _measured_widths(m, step: float = 0.1) -> list[float]:
    """Twice the distance to the walls along each corridor's centre line, away from the rooms."""
    import shapely

    rooms = shapely.union_all([r.buffer(2.0) for r in m.rooms])
    widths = []
    for path, width in zip(m.corridor_paths, m.corridor_widths):
        line = shapely.LineString(path)
        pts = shapely.line_interpolate_point(line, np.arange(0.0, line.length, step))
        pts = [p for p in pts if not rooms.contains(p)]
        if len(pts) < 5:
            continue
        xy = np.array([[p.x, p.y] for p in pts])
        widths.append(float(np.median(2.0 * m.distance_to_walls(xy))))
    return widths


def test_wider_corridor_width_gives_wider_corridors():
    means = {}
    for c in (0.0, 0.5, 1.0):
        maps = _maps(corridor_width=c, convexity=math.inf)
        lo, hi = corridor_width_range(EnvConfig(corridor_width=c))
        recorded = [w for m in maps for w in m.corridor_widths]
        assert lo - 1e-9 <= min(recorded) and max(recorded) <= hi + 1e-9
        measured = [w for m in maps for w in _measured_widths(m)]
        assert len(measured) > 20
        means[c] = np.mean(measured)
        assert abs(np.median(measured) - np.median(recorded)) < 0.15, (
            c,
            np.median(measured),
            np.median(recorded),
        )
    assert means[0.0] < means[0.5] < means[1.0]
    assert means[0.0] >= 2 * (0.5 + 0.1)  # the narrowest corridor still fits the robot with margin
    assert means[1.0] - means[0.5] > 0.5


def test_infinite_convexity_gives_straight_or_single_turn_corridors():
    for n in (4, 9):
        maps = _maps(room_number=n, convexity=math.inf)
        turns = [_turns(p) for m in maps for p in m.corridor_paths]
        assert max(turns) <= 1
        assert 0 in turns and 1 in turns  # both straight corridors and L's occur


def test_lower_convexity_gives_more_turns_and_shorter_legs():
    stats = {}
    for c in (1.0, 2.0, 3.0, 4.0, 100.0):
        maps = _maps(convexity=c)
        paths = [p for m in maps for p in m.corridor_paths]
        turns = np.mean([_turns(p) for p in paths])
        legs = np.concatenate([_legs(p)[1:-1] for p in paths if len(p) > 2])  # inner legs
        stats[c] = (turns, np.mean(legs))
    assert stats[1.0][0] > stats[2.0][0] > stats[4.0][0] >= stats[100.0][0]
    assert stats[1.0][0] > 2.0 * stats[4.0][0]
    assert stats[4.0][1] > stats[1.0][1] * 1.5
    assert stats[1.0][1] < 1.2  # short steps: nearly diagonal
    # convexity 100: an L or a single Z (a straight corridor only where there is no room to bend)
    turns = [_turns(p) for m in _maps(convexity=100.0) for p in m.corridor_paths]
    assert max(turns) <= 2 and np.mean(np.asarray(turns) >= 1) > 0.9


def test_convexity_shows_in_the_walls():
    walls = {c: np.mean([len(m.walls) for m in _maps(convexity=c)]) for c in (1.0, 4.0, math.inf)}
    assert walls[1.0] > walls[4.0] > walls[math.inf]


@pytest.mark.parametrize("n", [1, 2, 5, 9, 16])
def test_any_room_number_gives_a_connected_map(n, check):
    for seed in range(3):
        m = generate_map(EnvConfig(room_number=n, convexity=[1, 4, math.inf][seed]), seed)
        assert len(m.rooms) == n
        _, count, _ = check.reachable(m)
        assert count == 1


def test_extreme_values_still_give_connected_maps(check):
    for seed, (rs, cw, conv) in enumerate(
        [(0.0, 0.0, 1.0), (0.0, 1.0, math.inf), (1.0, 0.0, 4.0), (1.0, 1.0, 100.0)]
    ):
        m = generate_map(EnvConfig(room_number=6, room_size=rs, corridor_width=cw, convexity=conv), seed)
        _, count, _ = check.reachable(m)
        assert count == 1
        assert m.is_connected(0.6)
