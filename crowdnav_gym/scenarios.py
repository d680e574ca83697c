"""Test cases: the paper's random cases, its canonical symmetric cases, reflections.

A :class:`Case` is the whole specification of a scene: starts and goals (m), radii (m)
and preferred speeds (m/s) of every agent, agent 0 first. Generators take an explicit
``numpy.random.Generator`` so the same seed gives the same case.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from crowdnav_gym.config import (
    MAP_SCENARIOS,
    MAX_COORD,
    TWO_AGENT_SCENARIOS,
    CrowdNavConfig,
    is_finite_number,
    is_integer,
    is_number,
    plain_value,
)

#: Least surface gap between any two starts, and any two goals, of a generated case (m):
#: the paper's desired minimum separation, so no case starts in collision or in contact.
MIN_SPACING = 0.2


class PlacementError(ValueError):
    """A scene's generator found no place for its agents: too many for the area (or
    circle) and spacing its config gives. The message names the count and the area."""


#: Largest preferred speed (m/s) a case may hold, as MAX_COORD (m) is the largest
#: coordinate: keeps every joint-state entry inside the env's declared observation space.
MAX_SPEED = 100.0


@dataclass(frozen=True)
class Case:
    """One scene: ``start`` and ``goal`` (n, 2) in m, ``radius`` (n,) in m,
    ``v_pref`` (n,) in m/s. Agent 0 is the controlled agent. ``obstacles``: static
    polygons of the scene (m; see :mod:`crowdnav_gym.maps`), default none: each a
    wall segment (two vertices) or a solid polygon with its vertices listed
    counter-clockwise.

    Two cases are equal when every field is, the arrays by value; equal cases hash
    alike, so cases work in sets, as dict keys and with ``list.index``."""

    start: np.ndarray
    goal: np.ndarray
    radius: np.ndarray
    v_pref: np.ndarray
    name: str = "case"
    obstacles: tuple = ()

    if TYPE_CHECKING:
        # What the constructor takes: array-likes and any iterable of polygons, stored
        # as the read-only arrays and the tuple the fields declare.
        def __init__(
            self,
            start: ArrayLike,
            goal: ArrayLike,
            radius: ArrayLike,
            v_pref: ArrayLike,
            name: str = "case",
            obstacles: Iterable[ArrayLike] | None = (),
        ) -> None: ...

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            # The fifth positional field: obstacles given there would be taken as a name.
            hint = (
                " (obstacles go by keyword: obstacles=...)" if isinstance(self.name, tuple) else ""
            )
            raise TypeError(
                f"case field 'name': got {type(self.name).__name__}; allowed: a string{hint}"
            )
        arrays = {}
        for key, shape in (("start", 2), ("goal", 2), ("radius", 1), ("v_pref", 1)):
            try:
                a = np.array(getattr(self, key), dtype=np.float64)
            except (TypeError, ValueError) as err:
                raise ValueError(f"case field {key!r}: not numeric ({err})") from None
            if shape == 2 and (a.ndim != 2 or a.shape[1] != 2):
                raise ValueError(f"case field {key!r}: shape {a.shape}; allowed: (n, 2)")
            if shape == 1 and a.ndim != 1:
                raise ValueError(f"case field {key!r}: shape {a.shape}; allowed: (n,)")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"case field {key!r}: contains NaN or inf; allowed: finite")
            a.setflags(write=False)
            arrays[key] = a
        n = arrays["start"].shape[0]
        if n < 1:
            raise ValueError("case: no agents; allowed: at least 1")
        for key, a in arrays.items():
            if a.shape[0] != n:
                raise ValueError(f"case field {key!r}: {a.shape[0]} agents, start has {n}")
        for key in ("start", "goal"):
            if np.any(np.abs(arrays[key]) > MAX_COORD):
                raise ValueError(
                    f"case field {key!r}: beyond +-{MAX_COORD} m; allowed: "
                    f"coordinates within +-{MAX_COORD} m"
                )
        if np.any(arrays["radius"] <= 0) or np.any(arrays["radius"] > 10):
            raise ValueError(f"case field 'radius': {arrays['radius']}; allowed: (0, 10] m")
        if np.any(arrays["v_pref"] <= 0) or np.any(arrays["v_pref"] > MAX_SPEED):
            raise ValueError(
                f"case field 'v_pref': {arrays['v_pref']}; allowed: (0, {MAX_SPEED}] m/s"
            )
        _check_physical(arrays["start"], arrays["goal"], arrays["radius"])
        for key, a in arrays.items():
            object.__setattr__(self, key, a)
        if self.obstacles is None or _is_empty(self.obstacles):
            # Stored as the default (), so that equality, hashing and the env's
            # per-map crowds see one value for "no obstacles".
            object.__setattr__(self, "obstacles", ())
        else:
            from crowdnav_gym.config import ObstacleError, _as_obstacles

            try:
                polys = _as_obstacles(self.obstacles)
            except ObstacleError as err:
                raise ValueError(
                    f"case field 'obstacles': obstacle {err.index} {err.polygon}: "
                    f"{err.problem}; allowed: {err.allowed}"
                ) from None
            except ValueError:
                raise ValueError(
                    "case field 'obstacles': allowed: polygons of >= 2 finite (x, y) "
                    "vertices (m) within +-1000 m"
                ) from None
            object.__setattr__(self, "obstacles", polys)
            # Here, not in the world: the world builds its scene as this dataclass with
            # config.obstacles added (dataclasses.replace), which runs this check again
            # on the whole scene.
            _check_clear_of_obstacles(self.start, self.goal, self.radius, polys)

    def __eq__(self, other: object) -> bool:
        # The generated __eq__ compares the arrays with ==, whose truth is ambiguous.
        if other.__class__ is not self.__class__:
            return NotImplemented
        return (
            self.name == other.name
            and self.obstacles == other.obstacles
            and all(np.array_equal(getattr(self, k), getattr(other, k)) for k in _ARRAYS)
        )

    def __hash__(self) -> int:
        # Python floats, not the arrays' bytes: -0.0 == 0.0 must hash alike.
        arrays = (tuple(getattr(self, k).ravel().tolist()) for k in _ARRAYS)
        return hash((self.name, self.obstacles, *arrays))

    @property
    def num_agents(self) -> int:
        return int(self.start.shape[0])

    def reflected(self) -> Case:
        """The mirror image in the x-axis (y -> -y): swaps left- and right-handed paths.
        Named ``NAME-reflected``; the mirror of that is the case itself again, name and
        all."""
        flip = np.array([1.0, -1.0])
        suffix = "-reflected"
        name = self.name[: -len(suffix)] if self.name.endswith(suffix) else self.name + suffix
        # Reversed vertex order keeps solid polygons counter-clockwise in the mirror.
        obstacles = tuple(tuple((x, -y) for x, y in reversed(p)) for p in self.obstacles)
        return Case(
            self.start * flip,
            self.goal * flip,
            self.radius,
            self.v_pref,
            name=name,
            obstacles=obstacles,
        )


#: The array fields of a Case.
_ARRAYS = ("start", "goal", "radius", "v_pref")


def _is_empty(obstacles: object) -> bool:
    """Whether ``obstacles`` is an empty sequence (or array) of polygons."""
    try:
        return len(obstacles) == 0  # type: ignore[arg-type]
    except TypeError:
        return False


#: Slack (m) of the overlap test: starts exactly in contact (gap 0, which the world does
#: not count as a collision) must not be refused for a rounding error in their distance.
CONTACT_SLACK = 1e-9


def _fmt(p: np.ndarray) -> str:
    return f"({p[0]:.6g}, {p[1]:.6g})"


def overlapping_pair(start: np.ndarray, radius: np.ndarray) -> tuple[int, int, float] | None:
    """The two agents (i < j) whose discs at ``start`` overlap most, with their centre
    distance (m); None when no two overlap (touching is allowed)."""
    n = len(start)
    if n < 2:
        return None
    d = np.hypot(start[:, None, 0] - start[None, :, 0], start[:, None, 1] - start[None, :, 1])
    gap = d - radius[:, None] - radius[None, :]
    np.fill_diagonal(gap, np.inf)
    i, j = np.unravel_index(int(np.argmin(gap)), gap.shape)
    if gap[i, j] >= -CONTACT_SLACK:
        return None
    first, second = min(int(i), int(j)), max(int(i), int(j))
    return first, second, float(d[first, second])


def _check_physical(start: np.ndarray, goal: np.ndarray, radius: np.ndarray) -> None:
    """Refuse a case that cannot be run as a scene: two agents that start overlapping
    (the first step ends in a collision nobody caused) or an agent whose goal is its
    start (it arrives at once, with +1 and an extra time that measures nothing)."""
    pair = overlapping_pair(start, radius)
    if pair is not None:
        i, j, d = pair
        raise ValueError(
            f"case field 'start': agents {i} and {j} start overlapping, at {_fmt(start[i])} "
            f"and {_fmt(start[j])} ({d:.6g} m apart, radii {radius[i]:.6g} + "
            f"{radius[j]:.6g} m); allowed: starts at least the sum of the two radii apart"
        )
    # No code path builds such agents on purpose: the 'static' crowd keeps its goals and
    # stands still; the generators keep min_travel (random) or go to the antipode.
    same = np.flatnonzero(np.all(goal == start, axis=1))
    if same.size:
        i = int(same[0])
        raise ValueError(
            f"case field 'goal': agent {i}'s goal {_fmt(goal[i])} is its start; allowed: "
            "a goal away from the start (an agent already at its goal would arrive at once)"
        )


def goals_too_near(
    goal: np.ndarray, radius: np.ndarray, polygons: tuple, tolerance: float
) -> np.ndarray:
    """(n,) bool: goals so near ``polygons`` that the agent's disc (``radius``, m)
    cannot come within ``tolerance`` (m) of them without touching one; the world's
    reachability test, which the draws also keep to."""
    from crowdnav_gym.maps import clearance

    return clearance(goal, polygons) < radius - tolerance - CONTACT_SLACK


def obstacle_conflicts(
    start: np.ndarray,
    goal: np.ndarray,
    radius: np.ndarray,
    polygons: tuple,
    goal_tolerance: float | None = None,
) -> list[tuple[str, int, int]]:
    """Every (field, agent, obstacle) where agent's start disc overlaps obstacle polygon
    k (it would start in collision) or its goal lies inside solid polygon k (it could
    never be reached); with ``goal_tolerance`` (m), also where the goal is too near
    polygon k for the disc to come within that tolerance of it (the world's test);
    empty when the scene is clear."""
    from crowdnav_gym.maps import clearance, inside_solid

    out = []
    for k, poly in enumerate(polygons):
        one = (poly,)
        for i in np.flatnonzero(clearance(start, one) < radius - CONTACT_SLACK):
            out.append(("start", int(i), k))
        unreachable = inside_solid(goal, one)
        if goal_tolerance is not None:
            unreachable = unreachable | goals_too_near(goal, radius, one, goal_tolerance)
        for i in np.flatnonzero(unreachable):
            out.append(("goal", int(i), k))
    return out


def _check_clear_of_obstacles(
    start: np.ndarray, goal: np.ndarray, radius: np.ndarray, polygons: tuple
) -> None:
    bad = obstacle_conflicts(start, goal, radius, polygons)
    if not bad:
        return
    key, i, k = min(bad, key=lambda b: (b[1], b[0] != "start", b[2]))
    where = start[i] if key == "start" else goal[i]
    what = (
        f"its disc (radius {radius[i]:.6g} m) overlaps"
        if key == "start"
        else "it lies inside solid"
    )
    raise ValueError(
        f"case field {key!r}: agent {i}'s {key} {_fmt(where)}: {what} obstacle {k} "
        f"{polygons[k]} (numbered over the case's obstacles, then config.obstacles); "
        f"allowed: starts whose discs clear every obstacle, goals outside solid polygons"
    )


def straight_line_conflicts(case: Case, margin: float = MIN_SPACING) -> np.ndarray:
    """(n, n) bool: pairs whose straight runs to their goals at v_pref (each stopping on
    arrival) would bring them within ``margin`` m of contact, sampled every 0.05 s."""
    span = np.hypot(*(case.goal - case.start).T) / case.v_pref  # s, straight-line times
    t = np.arange(0.0, span.max() + 0.05, 0.05)[:, None]
    frac = np.clip(t / span[None, :], 0.0, 1.0)[..., None]  # (T, n, 1)
    path = case.start[None] + frac * (case.goal - case.start)[None]  # (T, n, 2)
    gap = np.hypot(*(path[:, :, None] - path[:, None, :]).transpose(3, 0, 1, 2)).min(0)
    gap = gap - case.radius[:, None] - case.radius[None, :]
    conflict = gap < margin
    np.fill_diagonal(conflict, False)
    return conflict


def random_case(
    rng: np.random.Generator, num_agents: int, config: CrowdNavConfig, interacting: bool = False
) -> Case:
    """The paper's random test case (its generator is not published; this one is ours).

    Radii ~ U(radius_range), preferred speeds ~ U(v_pref_range). Starts and goals are
    drawn uniformly in a square of side ``area_size`` centred on the origin, by
    rejection: every pair of starts and every pair of goals keeps a surface gap of at
    least ``MIN_SPACING``, and every start lies at least ``min_travel`` from its goal.

    With ``interacting``, cases are drawn until every agent's straight run would come
    within ``MIN_SPACING`` of contact with some other agent's
    (:func:`straight_line_conflicts`): every agent has to avoid someone. The paper's
    Table 1 reports an average minimum separation of 0.13 m for ORCA on its test set,
    which only interacting cases produce; plain random cases in a 10 m square often do
    not interact at all.
    """
    if not interacting:
        return _random_case(rng, num_agents, config)
    for _ in range(10_000):
        case = _random_case(rng, num_agents, config)
        if num_agents < 2 or straight_line_conflicts(case).any(axis=1).all():
            return case
    raise PlacementError(f"no interacting case of {num_agents} agents found in 10,000 draws")


#: Share of symmetric cases (half swaps, half circles) in the lab's public test-case
#: generator (gym-collision-avoidance, ``gen_rand_testcases.py``: 15 % swap, 15 % circle,
#: 70 % random cases whose straight runs conflict), which draws its training cases too.
LAB_SYMMETRIC_FRACTION = 0.3
#: Uniform jitter (m) of the starts and goals of a symmetric case: an exactly symmetric
#: head-on case deadlocks ORCA, and a few centimetres decide its side without changing
#: the encounter for the learned policies (robust to offsets of +-0.2 m by test).
SYMMETRIC_JITTER = 0.05


def symmetric_case(rng: np.random.Generator, num_agents: int, config: CrowdNavConfig) -> Case:
    """A random symmetric case, where only the policy's convention decides the side.

    With equal odds (the lab's generator's 15 % / 15 %):

    * **swap**: agents 0 and 1 swap places head-on, 3-7 m apart; the other agents swap
      antipodal points of a circle of radius U(n/2, n/2 + 2) m whose centre lies
      1 + n/2 + U(0, 2) m to one side of the pair's line;
    * **circle**: every agent bound for the antipode of a random point of a circle of
      radius U(n/2, n/2 + 2) m.

    Radii and speeds are drawn as in :func:`random_case`; starts and goals jitter by
    ``SYMMETRIC_JITTER`` and keep ``MIN_SPACING`` (the circle grows 1 % after every ten
    refusals); the whole case is turned by a random angle.
    """
    n = num_agents
    radius = rng.uniform(*config.radius_range, size=n)
    v_pref = rng.uniform(*config.v_pref_range, size=n)
    swap_pair = bool(rng.random() < 0.5) and n >= 2
    circle_r = rng.uniform(n / 2.0, n / 2.0 + 2.0)
    centre = np.zeros(2)
    starts, goals = np.zeros((n, 2)), np.zeros((n, 2))
    first = 0
    if swap_pair:
        half = rng.uniform(1.5, 3.5)
        starts[:2] = [[-half, 0.0], [half, 0.0]]
        goals[:2] = -starts[:2]
        centre[1] = (1.0 + n / 2.0 + rng.uniform(0.0, 2.0)) * rng.choice([-1.0, 1.0])
        first = 2
    jitter = rng.uniform(-SYMMETRIC_JITTER, SYMMETRIC_JITTER, size=(2, n, 2))
    starts[:first] += jitter[0, :first]
    goals[:first] += jitter[1, :first]
    for i in range(first, n):
        for attempt in range(1, 10_001):
            a = rng.uniform(-math.pi, math.pi)
            s = centre + circle_r * np.array([math.cos(a), math.sin(a)])
            g = 2.0 * centre - s
            s, g = s + jitter[0, i], g + jitter[1, i]
            if _keeps_spacing(starts[:i], goals[:i], radius[:i], s, g, radius[i]):
                break
            if attempt % 10 == 0:
                circle_r *= 1.01
        else:
            raise PlacementError(f"cannot place {n} agents on a circle of {circle_r:.1f} m")
        starts[i], goals[i] = s, g
    turn = rng.uniform(-math.pi, math.pi)
    rot = np.array([[math.cos(turn), math.sin(turn)], [-math.sin(turn), math.cos(turn)]])
    name = "random-swap" if swap_pair else "random-circle"
    return Case(starts @ rot, goals @ rot, radius, v_pref, name=name)


def _keeps_spacing(
    starts: np.ndarray, goals: np.ndarray, radii: np.ndarray, s: np.ndarray, g: np.ndarray, r: float
) -> bool:
    """Whether start ``s`` and goal ``g`` of an agent of radius ``r`` keep a surface gap of
    ``MIN_SPACING`` to every start and every goal already placed."""
    need = radii + r + MIN_SPACING
    return bool(
        np.all(np.hypot(*(starts - s).T) >= need) and np.all(np.hypot(*(goals - g).T) >= need)
    )


def _random_case(rng: np.random.Generator, num_agents: int, config: CrowdNavConfig) -> Case:
    half = config.area_size / 2.0

    def draw(r: float) -> tuple[np.ndarray, np.ndarray]:
        return rng.uniform(-half, half, size=2), rng.uniform(-half, half, size=2)

    avoid = config.obstacles

    def far_enough(s: np.ndarray, g: np.ndarray, r: float) -> bool:
        if not np.hypot(*(g - s)) >= config.min_travel:
            return False
        # The world adds config.obstacles to this case, and the case refuses an agent
        # that starts on one or is bound into one: redrawn here instead. Without
        # obstacles no draw is refused more than before, so the cases are unchanged.
        return not avoid or not obstacle_conflicts(
            s[None], g[None], np.array([r]), avoid, config.goal_tolerance
        )

    where = f"in area_size={config.area_size} m with min_travel={config.min_travel} m"
    if avoid:
        where += " clear of config.obstacles"
    starts, goals, radius, v_pref = place_agents(rng, num_agents, config, draw, far_enough, where)
    return Case(starts, goals, radius, v_pref, name="random")


def place_agents(
    rng: np.random.Generator,
    num_agents: int,
    config: CrowdNavConfig,
    draw: Callable[[float], tuple[np.ndarray, np.ndarray]],
    accept: Callable[[np.ndarray, np.ndarray, float], bool],
    where: str,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Radii and preferred speeds drawn from the config's ranges, then each agent's start
    and goal by rejection: ``draw(radius)`` proposes a pair, ``accept(start, goal,
    radius)`` may refuse it, and every pair of starts and every pair of goals keeps a
    surface gap of at least ``MIN_SPACING``. An agent that finds no place in
    ``PLACEMENT_TRIES`` proposals starts the case afresh, up to ``PLACEMENT_RESTARTS``
    times. Returns starts, goals (n, 2), radii and preferred speeds (n,); raises
    :class:`PlacementError` (a ``ValueError``) naming ``where`` when it cannot."""
    for _ in range(PLACEMENT_RESTARTS + 1):
        placed = _place_once(rng, num_agents, config, draw, accept)
        if placed is not None:
            return placed
    tries = PLACEMENT_RESTARTS + 1
    raise PlacementError(
        f"cannot place {num_agents} agents {where} (no case in {tries} "
        f"attempt{'s' if tries > 1 else ''}); enlarge area_size or lower num_agents"
    )


#: Proposals for one agent's start and goal before :func:`place_agents` starts afresh.
PLACEMENT_TRIES = 10_000
#: Fresh starts of :func:`place_agents`. Crowded scenes fail by the luck of the first
#: agents' places (60 agents in the default 10 m square: 1 reset in 30 failed with
#: none), and a fresh draw of the same distribution succeeds; the draws of a case that
#: places at the first attempt are unchanged.
PLACEMENT_RESTARTS = 20


def _place_once(
    rng: np.random.Generator,
    num_agents: int,
    config: CrowdNavConfig,
    draw: Callable[[float], tuple[np.ndarray, np.ndarray]],
    accept: Callable[[np.ndarray, np.ndarray, float], bool],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    radius = rng.uniform(*config.radius_range, size=num_agents)
    v_pref = rng.uniform(*config.v_pref_range, size=num_agents)
    starts = np.zeros((num_agents, 2))
    goals = np.zeros((num_agents, 2))
    for i in range(num_agents):
        for _ in range(PLACEMENT_TRIES):
            s, g = draw(radius[i])
            if not accept(s, g, radius[i]):
                continue
            if _keeps_spacing(starts[:i], goals[:i], radius[:i], s, g, radius[i]):
                break
        else:
            return None
        starts[i], goals[i] = s, g
    return starts, goals, radius, v_pref


def passing(
    distance: float = 8.0,
    offset: float = 0.0,
    radius: tuple[float, float] = (0.3, 0.3),
    v_pref: tuple[float, float] = (1.0, 1.0),
) -> Case:
    """Head-on swap along the x-axis; ``offset`` (m) shifts agent 1 laterally (+y)."""
    h = distance / 2.0
    start = [[-h, 0.0], [h, offset]]
    goal = [[h, 0.0], [-h, offset]]
    return Case(np.array(start), np.array(goal), np.array(radius), np.array(v_pref), "passing")


def crossing(
    distance: float = 8.0,
    offset: float = 0.0,
    radius: tuple[float, float] = (0.3, 0.3),
    v_pref: tuple[float, float] = (1.0, 1.0),
    from_right: bool = True,
) -> Case:
    """Perpendicular paths crossing at the origin; agent 1 comes from agent 0's right
    (-y, moving +y) when ``from_right``, else from its left. ``offset`` (m) shifts agent 1
    along x."""
    h = distance / 2.0
    sign = -1.0 if from_right else 1.0
    start = [[-h, 0.0], [offset, sign * h]]
    goal = [[h, 0.0], [offset, -sign * h]]
    return Case(np.array(start), np.array(goal), np.array(radius), np.array(v_pref), "crossing")


def overtaking(
    distance: float = 8.0,
    offset: float = 0.0,
    radius: tuple[float, float] = (0.3, 0.3),
    v_pref: tuple[float, float] = (1.0, 0.4),
    lead: float = 1.5,
) -> Case:
    """Same direction, agent 0 faster and ``lead`` (m) behind agent 1; ``offset`` (m)
    shifts agent 1 laterally."""
    if v_pref[0] <= v_pref[1]:
        raise ValueError(f"overtaking: v_pref {v_pref}; allowed: agent 0 faster than agent 1")
    h = distance / 2.0
    start = [[-h, 0.0], [-h + lead, offset]]
    goal = [[h, 0.0], [h + lead, offset]]
    return Case(np.array(start), np.array(goal), np.array(radius), np.array(v_pref), "overtaking")


def circle(
    num_agents: int,
    radius_m: float = 4.0,
    agent_radius: float = 0.3,
    v_pref: float = 1.0,
    noise: float = 0.0,
    rng: np.random.Generator | None = None,
) -> Case:
    """Agents evenly spaced on a circle of ``radius_m`` (m), each bound for the
    antipodal point. ``noise`` (m) jitters the starts (needs ``rng``). ``ValueError``
    when the agents do not fit on the circle without overlapping."""
    _check_count("circle", num_agents)
    _check_length("circle", "radius_m", radius_m)
    _check_length("circle", "agent_radius", agent_radius)
    angles = 2.0 * math.pi * np.arange(num_agents) / num_agents + math.pi
    start = radius_m * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    goal = -start
    r = np.full(num_agents, agent_radius)
    if overlapping_pair(start, r) is not None:
        # Said in the circle's own terms: the case's check would name two agents only.
        fit = _circle_capacity(radius_m, agent_radius)
        need = agent_radius / math.sin(math.pi / num_agents)
        raise ValueError(
            f"circle: num_agents={num_agents} agents of radius {agent_radius:g} m do not "
            f"fit on a circle of radius_m={radius_m:g} m (config circle_radius, for "
            f"scenario 'circle') without overlapping at the start; allowed: num_agents <= "
            f"{fit} for this radius, or radius_m >= {need:.4g} m for {num_agents} agents"
        )
    allowed = "a smaller noise (scenario_noise), a larger radius_m (circle_radius) or fewer agents"
    start = _jittered("circle", start, r, noise, rng, f"radius_m={radius_m:g} m", allowed)
    return Case(start, goal, r, np.full(num_agents, v_pref), name="circle")


def _circle_capacity(radius_m: float, agent_radius: float) -> int:
    """Most agents of ``agent_radius`` that :func:`circle` fits on ``radius_m`` (m)."""
    if agent_radius > radius_m:
        return 1
    n = max(2, int(math.pi / math.asin(agent_radius / radius_m)) + 1)
    # The formula's rounding decides the last agent; the layout itself is the test.
    while n > 1:
        angles = 2.0 * math.pi * np.arange(n) / n + math.pi
        start = radius_m * np.stack([np.cos(angles), np.sin(angles)], axis=1)
        if overlapping_pair(start, np.full(n, agent_radius)) is None:
            return n
        n -= 1
    return 1


def _check_count(where: str, num_agents: Any) -> None:
    # numpy's arange would take 2.5 or "3" and build a scene of the wrong size.
    if not is_integer(num_agents) or num_agents < 1:
        raise ValueError(f"{where}: num_agents {num_agents!r}; allowed: an integer >= 1")


def _check_length(where: str, name: str, value: Any) -> None:
    if not is_finite_number(value) or value <= 0:
        raise ValueError(f"{where}: {name} {value!r}; allowed: a finite number > 0 (m)")


def swap(
    num_agents: int,
    distance: float = 8.0,
    spacing: float = 1.2,
    agent_radius: float = 0.3,
    v_pref: float = 1.0,
    noise: float = 0.0,
    rng: np.random.Generator | None = None,
) -> Case:
    """Two columns facing each other ``distance`` (m) apart swap sides; agents of a
    column are ``spacing`` (m) apart along y. Even agents start on the left.
    ``ValueError`` when the columns or their agents would start overlapping."""
    _check_count("swap", num_agents)
    _check_length("swap", "agent_radius", agent_radius)
    h = distance / 2.0
    left = np.arange(num_agents) % 2 == 0
    rows = np.arange(num_agents) // 2
    n_rows = (num_agents + 1) // 2
    y = (rows - (n_rows - 1) / 2.0) * spacing
    x = np.where(left, -h, h)
    start = np.stack([x, y], axis=1)
    goal = np.stack([-x, y], axis=1)
    r = np.full(num_agents, agent_radius)
    if overlapping_pair(start, r) is not None:
        raise ValueError(
            f"swap: distance={distance:g} m and spacing={spacing:g} m put the starts of "
            f"{num_agents} agents of radius {agent_radius:g} m in overlap; allowed: "
            f"distance >= {2 * agent_radius:g} m (2 x agent_radius) and, with 3 or more "
            f"agents, spacing >= {2 * agent_radius:g} m"
        )
    # Agents of one column are ``spacing`` apart whatever the distance between the
    # columns, so a larger distance would not separate them.
    allowed = "a smaller noise (scenario_noise) or fewer agents"
    start = _jittered("swap", start, r, noise, rng, f"distance={distance:g} m", allowed)
    return Case(start, goal, r, np.full(num_agents, v_pref), name="swap")


#: Draws of a canonical case's jitter before :func:`_jittered` gives up on starts clear
#: of each other.
JITTER_DRAWS = 100


def _jitter(noise: float, rng: np.random.Generator | None, shape: tuple[int, ...]) -> np.ndarray:
    if noise <= 0.0:
        return np.zeros(shape)
    if rng is None:
        raise ValueError("noise > 0 needs an rng (numpy.random.Generator)")
    return rng.normal(0.0, noise, size=shape)


def _jittered(
    where: str,
    start: np.ndarray,
    radius: np.ndarray,
    noise: float,
    rng: np.random.Generator | None,
    layout: str,
    allowed: str,
) -> np.ndarray:
    """``start`` jittered by ``noise`` (m), redrawn while two starts overlap, as the
    random cases redraw theirs: a noise that moves two agents into contact on some draws
    must not make some seeds' resets fail. The first clear draw is taken, so a draw that
    was clear before is kept. ``ValueError`` after ``JITTER_DRAWS`` overlapping draws."""
    if noise <= 0.0:
        return start
    for _ in range(JITTER_DRAWS):
        moved = start + _jitter(noise, rng, start.shape)
        found = overlapping_pair(moved, radius)
        if found is None:
            return moved
        pair = found
    raise PlacementError(
        f"{where}: noise={noise:g} m moved the starts of agents {pair[0]} and {pair[1]} into "
        f"contact in each of {JITTER_DRAWS} draws ({layout}, {len(start)} agents); "
        f"allowed: {allowed}"
    )


def case_from_config(rng: np.random.Generator, config: CrowdNavConfig) -> Case:
    """Draw the configured scenario: ``rng`` draws the random and map cases, the agent
    count with ``min_agents`` and the canonical cases' ``scenario_noise``."""
    n = config.num_agents
    name = config.scenario
    if config.min_agents is not None and name not in TWO_AGENT_SCENARIOS:
        n = int(rng.integers(config.min_agents, config.num_agents + 1))
    if name in MAP_SCENARIOS:
        from crowdnav_gym.maps import map_case

        return map_case(rng, name, n, config)
    if name == "random":
        return random_case(rng, n, config)
    if name == "circle":
        return circle(n, config.circle_radius, noise=config.scenario_noise, rng=rng)
    if name == "swap":
        return swap(n, 2 * config.circle_radius, noise=config.scenario_noise, rng=rng)
    base = {"passing": passing, "crossing": crossing, "overtaking": overtaking}[name](
        distance=2 * config.circle_radius
    )
    if config.scenario_noise > 0:
        layout = f"distance={2 * config.circle_radius:g} m"
        allowed = "a smaller scenario_noise or a larger circle_radius (half the distance)"
        noise = config.scenario_noise
        start = _jittered(name, base.start, base.radius, noise, rng, layout, allowed)
        base = Case(start, base.goal, base.radius, base.v_pref, base.name)
    return base


def test_set(
    num_cases: int,
    num_agents: int,
    seed: int,
    config: CrowdNavConfig | None = None,
    interacting: bool = False,
    symmetric_fraction: float = 0.0,
) -> list[Case]:
    """``num_cases`` random cases followed by their reflections in the x-axis: the
    paper's left-right balanced test set (2 * num_cases cases); ``interacting`` as in
    :func:`random_case`. Each case is a :func:`symmetric_case` with probability
    ``symmetric_fraction`` (the lab's generator: ``LAB_SYMMETRIC_FRACTION``)."""
    # Checked here, by name: numpy would otherwise refuse them in its own words
    # ("negative dimensions are not allowed", SeedSequence errors) or Python compare
    # them with a bare TypeError.
    if not is_integer(num_cases) or num_cases < 0:
        raise ValueError(f"test_set num_cases {num_cases!r}; allowed: an integer >= 0")
    if not is_integer(num_agents) or not 1 <= num_agents <= 200:
        raise ValueError(f"test_set num_agents {num_agents!r}; allowed: an integer in [1, 200]")
    # None (fresh entropy, a set that is not reproducible) is numpy's own default.
    if seed is not None and (not is_integer(seed) or seed < 0):
        raise ValueError(f"test_set seed {seed!r}; allowed: an integer >= 0 (or None)")
    if not (is_number(symmetric_fraction) and 0.0 <= symmetric_fraction <= 1.0):
        raise ValueError(
            f"test_set symmetric_fraction {symmetric_fraction!r}; allowed: a number in [0, 1]"
        )
    if config is not None and not isinstance(config, CrowdNavConfig):
        raise TypeError(
            f"test_set config: got {type(config).__name__} {config!r}; allowed: None or a "
            "crowdnav_gym.CrowdNavConfig"
        )
    # Python values from here on: the cases and their config do not depend on whether
    # the counts came from numpy.
    num_cases, num_agents = int(num_cases), int(num_agents)
    symmetric_fraction = float(plain_value(symmetric_fraction))
    config = config or CrowdNavConfig(num_agents=num_agents)
    rng = np.random.default_rng(None if seed is None else int(seed))
    cases = [
        mixed_case(rng, num_agents, config, interacting, symmetric_fraction)
        for _ in range(num_cases)
    ]
    cases += [c.reflected() for c in cases]
    if config.obstacles:
        _check_set_clear_of(cases, config.obstacles, num_cases, config.goal_tolerance)
    return cases


def _check_set_clear_of(
    cases: list[Case], obstacles: tuple, num_cases: int, tolerance: float
) -> None:
    """Refuse a test set that the world would refuse case by case, part way through an
    evaluation: config.obstacles are not reflected with the cases (nor avoided by the
    symmetric ones), so only obstacles symmetric about the x-axis, or clear of the
    cases, suit a left-right balanced set."""
    for i, case in enumerate(cases):
        bad = obstacle_conflicts(case.start, case.goal, case.radius, obstacles, tolerance)
        if bad:
            field, agent, k = bad[0]
            which = f"the reflection of case {i - num_cases}" if i >= num_cases else f"case {i}"
            raise ValueError(
                f"test_set: {which} ({case.name}) puts agent {agent}'s {field} on "
                f"config.obstacles[{k}]; the obstacles are not reflected with the cases, "
                "nor avoided by the symmetric ones; allowed: obstacles symmetric about the "
                "x-axis or clear of every case, or a config without obstacles"
            )


def mixed_case(
    rng: np.random.Generator,
    num_agents: int,
    config: CrowdNavConfig,
    interacting: bool = False,
    symmetric_fraction: float = 0.0,
) -> Case:
    """A :func:`symmetric_case` with probability ``symmetric_fraction``, else a
    :func:`random_case` (``interacting`` as there). With a zero fraction no extra number
    is drawn, so the sequence of random cases of a seed is unchanged."""
    if symmetric_fraction > 0.0 and num_agents >= 2 and rng.random() < symmetric_fraction:
        return symmetric_case(rng, num_agents, config)
    return random_case(rng, num_agents, config, interacting)


# pytest would otherwise collect ``test_set`` when a test module imports it by name.
test_set.__test__ = False  # type: ignore[attr-defined]
