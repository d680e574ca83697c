"""Static obstacles: polygon helpers and the scenarios with walls.

An obstacle is a polygon of (x, y) vertices in m, in the RVO2 convention that
:mod:`crowdnav_gym.orca_obstacles` uses: counter-clockwise polygons are solid, two
vertices make a wall segment (both faces blocked). ``Polygons`` is a tuple of such
vertex tuples, hashable, as :class:`crowdnav_gym.config.CrowdNavConfig` stores them.

Scenarios (``scenario=`` in the config), each drawing random starts and goals in the free
space of its map with ``rng``:

- ``"corridor"``: two parallel walls 3 m apart and ``area_size + 4`` m long; each agent
  walks from one end to the other, in either direction.
- ``"doorway"``: a square hall of side ``area_size`` walled in, split at x = 0 by a wall
  with a 1.2 m door in its middle; each agent starts on one side and has its goal on the
  other, so every agent goes through the door.
- ``"pillars"``: the same walled-in hall with a 3 x 3 grid of 0.6 m square pillars;
  starts and goals anywhere free, as in the random cases.
"""

from __future__ import annotations

import numpy as np

from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.scenarios import Case, obstacle_conflicts, place_agents

Polygons = tuple[tuple[tuple[float, float], ...], ...]

#: Least gap (m) between a generated start or goal disc and any wall: room to turn.
WALL_CLEARANCE = 0.3
CORRIDOR_WIDTH = 3.0  # m
DOOR_WIDTH = 1.2  # m
PILLAR_SIDE = 0.6  # m
#: Gap (m) between the area starts and goals are drawn in and a hall's walls.
HALL_MARGIN = 1.0


def segment(a: tuple[float, float], b: tuple[float, float]) -> tuple[tuple[float, float], ...]:
    """A wall segment from ``a`` to ``b`` (m)."""
    return ((float(a[0]), float(a[1])), (float(b[0]), float(b[1])))


def box(cx: float, cy: float, width: float, height: float) -> tuple[tuple[float, float], ...]:
    """A solid axis-aligned rectangle centred on (cx, cy), ``width`` x ``height`` (m),
    vertices counter-clockwise."""
    hw, hh = width / 2.0, height / 2.0
    return ((cx - hw, cy - hh), (cx + hw, cy - hh), (cx + hw, cy + hh), (cx - hw, cy + hh))


def edges(polygons: Polygons) -> np.ndarray:
    """Every edge of ``polygons`` as (E, 4) rows ``[x1, y1, x2, y2]`` (m); a segment
    polygon gives one edge, an m-gon m edges."""
    rows = []
    for poly in polygons:
        v = np.asarray(poly, dtype=np.float64)
        if len(v) == 2:
            rows.append(v.reshape(1, 4))
        else:
            rows.append(np.concatenate([v, np.roll(v, -1, axis=0)], axis=1))
    return np.concatenate(rows) if rows else np.zeros((0, 4))


def inside_solid(points: np.ndarray, polygons: Polygons) -> np.ndarray:
    """(M,) bool: the point lies inside a solid (counter-clockwise, >= 3 vertices)
    polygon (even-odd crossing test)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    out = np.zeros(len(pts), dtype=bool)
    for poly in polygons:
        v = np.asarray(poly, dtype=np.float64)
        if len(v) < 3 or _signed_area(v) <= 0.0:
            continue
        a, b = v, np.roll(v, -1, axis=0)
        px, py = pts[:, 0:1], pts[:, 1:2]
        straddle = (a[:, 1] > py) != (b[:, 1] > py)
        dy = np.where(b[:, 1] == a[:, 1], 1.0, b[:, 1] - a[:, 1])
        x_cross = a[:, 0] + (py - a[:, 1]) * (b[:, 0] - a[:, 0]) / dy
        out |= (straddle & (px < x_cross)).sum(axis=1) % 2 == 1
    return out


def _signed_area(v: np.ndarray) -> float:
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def clearance(points: np.ndarray, polygons: Polygons) -> np.ndarray:
    """(M,) distance (m) from each point to the nearest obstacle edge; negative inside
    a solid polygon; inf without obstacles."""
    from crowdnav_gym.raycast import point_edge_distance

    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    e = edges(polygons)
    if len(e) == 0:
        return np.full(len(pts), np.inf)
    d = point_edge_distance(pts, e).min(axis=1)
    return np.where(inside_solid(pts, polygons), -d, d)


# -- maps -------------------------------------------------------------------------------
def corridor_map(length: float, width: float = CORRIDOR_WIDTH) -> Polygons:
    """Two wall segments along x, ``width`` (m) apart, ``length`` (m) long, centred."""
    h, w = length / 2.0, width / 2.0
    return (segment((-h, -w), (h, -w)), segment((h, w), (-h, w)))


def hall_walls(size: float) -> Polygons:
    """The four walls of a square hall enclosing a ``size`` (m) area, 1 m beyond it."""
    h = size / 2.0 + HALL_MARGIN
    return tuple(
        segment(a, b)
        for a, b in (((-h, -h), (h, -h)), ((h, -h), (h, h)), ((h, h), (-h, h)), ((-h, h), (-h, -h)))
    )


def doorway_map(size: float, door: float = DOOR_WIDTH) -> Polygons:
    """The hall of :func:`hall_walls` split along the y-axis by a wall from one side wall
    to the other, with a ``door`` (m) gap at y = 0: the door is the only way across."""
    h, d = size / 2.0 + HALL_MARGIN, door / 2.0
    return hall_walls(size) + (segment((0.0, -h), (0.0, -d)), segment((0.0, d), (0.0, h)))


def pillars_map(size: float, side: float = PILLAR_SIDE) -> Polygons:
    """The hall of :func:`hall_walls` with a 3 x 3 grid of square pillars of ``side`` (m)
    at -size/4, 0, size/4."""
    q = size / 4.0
    return hall_walls(size) + tuple(
        box(x, y, side, side) for x in (-q, 0.0, q) for y in (-q, 0.0, q)
    )


def scenario_map(name: str, config: CrowdNavConfig) -> Polygons:
    """The walls of scenario ``name`` (one of ``MAP_SCENARIOS``) for ``config``."""
    if name == "corridor":
        return corridor_map(config.area_size + 4.0)
    if name == "doorway":
        return doorway_map(config.area_size)
    if name == "pillars":
        return pillars_map(config.area_size)
    raise ValueError(f"scenario {name!r}: no map; allowed: 'corridor' | 'doorway' | 'pillars'")


# -- cases ------------------------------------------------------------------------------
def map_case(rng: np.random.Generator, name: str, num_agents: int, config: CrowdNavConfig) -> Case:
    """A random case of scenario ``name``: radii and preferred speeds as the random
    cases draw them, starts and goals where the scenario puts them (module docstring),
    at least ``WALL_CLEARANCE`` from every wall and ``MIN_SPACING`` apart."""
    polys = scenario_map(name, config)
    half = config.area_size / 2.0

    extra = config.obstacles

    def accept(s: np.ndarray, g: np.ndarray, r: float) -> bool:
        if np.hypot(*(g - s)) < min(config.min_travel, half):
            return False
        if clearance(np.stack([s, g]), polys).min() < r + WALL_CLEARANCE:
            return False
        # The world adds config.obstacles to the map's walls, and the case refuses an
        # agent that starts on one or is bound into one: redrawn here instead. Without
        # them no draw is refused more than before, so the cases are unchanged.
        return not extra or not obstacle_conflicts(
            s[None], g[None], np.array([r]), extra, config.goal_tolerance
        )

    starts, goals, radius, v_pref = place_agents(
        rng,
        num_agents,
        config,
        lambda r: _draw_pair(rng, name, half, r),
        accept,
        f"in scenario {name!r} with area_size={config.area_size} m",
    )
    return Case(starts, goals, radius, v_pref, name=name, obstacles=polys)


def _draw_pair(
    rng: np.random.Generator, name: str, half: float, r: float
) -> tuple[np.ndarray, np.ndarray]:
    """One candidate start and goal of scenario ``name`` (checked by the caller)."""
    if name == "corridor":
        lane = CORRIDOR_WIDTH / 2.0 - r - WALL_CLEARANCE
        ends = rng.uniform(half - 2.0, half + 1.0, size=2) * np.array([-1.0, 1.0])
        if rng.random() < 0.5:
            ends = -ends
        y = rng.uniform(-lane, lane, size=2)
        return np.array([ends[0], y[0]]), np.array([ends[1], y[1]])
    if name == "doorway":
        side = 1.0 if rng.random() < 0.5 else -1.0
        s = np.array([side * rng.uniform(0.5, half), rng.uniform(-half, half)])
        g = np.array([-side * rng.uniform(0.5, half), rng.uniform(-half, half)])
        return s, g
    return rng.uniform(-half, half, size=2), rng.uniform(-half, half, size=2)
