"""Validated configuration of the CrowdNav world and env.

Every field carries its unit and default. A bad value raises ``ValueError`` naming the
field, the value and what is allowed, at construction, never later inside a step.
"""

from __future__ import annotations

import functools
import math
import numbers
from dataclasses import dataclass, fields, replace
from functools import cached_property
from typing import Any

import numpy as np

#: Every case coordinate (m) lies within +-MAX_COORD (crowdnav_gym.scenarios.Case).
MAX_COORD = 1e3
#: Least value (s, m, m/s^2, rad/s, ...) of the config's positive physical quantities:
#: smaller ones are no physical setting, and near the float range's end their quotients
#: overflow (dt / penalty_interval: NaN rewards) or underflow (a braking distance of 0).
SMALLEST = 1e-3

NORMS = ("none", "left", "right")
PROXIMITY_PENALTIES = ("monotone", "literal")
ACTION_TYPES = ("discrete", "continuous")
VEHICLES = ("holonomic", "diff_drive")
#: Scenarios with walls (their maps are in :mod:`crowdnav_gym.maps`).
MAP_SCENARIOS = ("corridor", "doorway", "pillars")
#: The canonical cases of the paper's Fig. 3, of two agents each.
TWO_AGENT_SCENARIOS = ("passing", "crossing", "overtaking")
SCENARIOS = ("random", *TWO_AGENT_SCENARIOS, "circle", "swap", *MAP_SCENARIOS)
CROWDS = ("orca", "noncooperative", "static")
#: The fields that define the reward a value network learns (R_col and R_norm's
#: magnitudes; the norm itself is the policy's name). A weight file records them, so that
#: its policy's lookahead scores actions with the reward it was trained on.
REWARD_FIELDS = (
    "goal_tolerance",
    "comfort_distance",
    "reward_goal",
    "reward_collision",
    "proximity_penalty",
    "norm_penalty",
    "penalty_interval",
)


def is_integer(value: Any) -> bool:
    """Whether ``value`` is an integer of any integer type (Python's or numpy's), and not
    a bool: the counts that callers pass in (cases, processes)."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def is_number(value: Any) -> bool:
    """Whether ``value`` is a real number of any type (Python's or numpy's, integer or
    floating), and not a bool: the values callers pass for lengths, times and rewards."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def is_finite_number(value: Any) -> bool:
    """:func:`is_number` and finite. An int beyond a float's range (``10**400``) counts
    as not finite: ``math.isfinite`` would raise ``OverflowError`` on it, and no setting
    allows it."""
    if not is_number(value):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def plain_value(value: Any) -> Any:
    """The Python value a numpy scalar stands for (``int``, ``float``, ``bool`` or
    ``str``); anything else as it is.

    Settings often come out of numpy (``for n in np.arange(2, 6)``); stored as they are,
    they would change a config's repr and break its JSON records. A numpy float becomes
    the Python float of its shortest decimal repr, so ``np.float32(0.1)`` is the 0.1 it
    was written as, not 0.10000000149 (its value widened to float64): a config built from
    it equals the one built from the Python literal."""
    if type(value) in (int, float, bool, str):  # the common case, nothing to convert
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        return int(value)
    if isinstance(value, np.floating):
        return float(str(value))
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, np.str_):
        return str(value)
    return value


def _plain_sequence(value: Any) -> Any:
    """A tuple, list or 1-D numpy array of numbers as a tuple of Python values (the
    frozen config keeps tuples, which hash and compare as the defaults do); anything
    else as it is, for the field's check to refuse."""
    if isinstance(value, np.ndarray) and value.ndim == 1:
        value = value.tolist()
    if isinstance(value, (tuple, list)):
        return tuple(plain_value(v) for v in value)
    return value


def _fail(name: str, value: Any, allowed: str) -> None:
    raise ValueError(f"config field {name!r}: got {value!r}; allowed: {allowed}")


def _check_number(name: str, value: Any, lo: float, hi: float, *, lo_open: bool = False) -> None:
    ok = is_finite_number(value)
    if ok:
        ok = (value > lo if lo_open else value >= lo) and value <= hi
    if not ok:
        bracket = "(" if lo_open else "["
        _fail(name, value, f"a finite number in {bracket}{lo}, {hi}]")


def _check_int(name: str, value: Any, lo: int, hi: int) -> None:
    if not is_integer(value) or not lo <= value <= hi:
        _fail(name, value, f"an integer in [{lo}, {hi}]")


def _check_range(name: str, value: Any, lo: float, hi: float) -> None:
    if (
        not isinstance(value, (tuple, list))
        or len(value) != 2
        or not all(is_finite_number(v) for v in value)
        or not lo <= value[0] <= value[1] <= hi
    ):
        _fail(name, value, f"a pair (low, high) with {lo} <= low <= high <= {hi}")


#: What a polygon of three or more vertices must be (the RVO2 convention).
SOLID_POLYGON = (
    "a solid polygon with its vertices listed counter-clockwise (reverse a clockwise "
    "list: tuple(reversed(polygon))) whose edges meet only at their shared vertices, "
    "or two vertices for a wall segment"
)


class ObstacleError(ValueError):
    """A polygon of three or more vertices that is not solid: clockwise (RVO2 would
    make it an enclosure, which its agents keep inside, while agent 0's pymunk body
    collides with its edges from either side), of no area, or with edges that cross,
    touch or fold back on each other. Names the obstacle's
    ``index``, the ``polygon``, the ``problem`` and what is ``allowed``."""

    def __init__(self, index: int, polygon: tuple, problem: str) -> None:
        self.index, self.polygon, self.problem = index, polygon, problem
        self.allowed = SOLID_POLYGON
        super().__init__(
            f"config field 'obstacles': obstacle {index} {polygon}: {problem}; "
            f"allowed: {self.allowed}"
        )


def _cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _segments_meet(
    a: tuple[float, float],
    b: tuple[float, float],
    c: tuple[float, float],
    d: tuple[float, float],
    eps: float,
) -> bool:
    """Whether segments ab and cd share a point, touching included (``eps``: the cross
    products' tolerance for collinearity)."""
    d1, d2 = _cross(c, d, a), _cross(c, d, b)
    d3, d4 = _cross(a, b, c), _cross(a, b, d)
    if ((d1 > eps and d2 < -eps) or (d1 < -eps and d2 > eps)) and (
        (d3 > eps and d4 < -eps) or (d3 < -eps and d4 > eps)
    ):
        return True

    def on(p: tuple[float, float], q: tuple[float, float], x: tuple[float, float]) -> bool:
        # x, collinear with pq, lies between them.
        return min(p[0], q[0]) <= x[0] <= max(p[0], q[0]) and min(p[1], q[1]) <= x[1] <= max(
            p[1], q[1]
        )

    return (
        (abs(d1) <= eps and on(c, d, a))
        or (abs(d2) <= eps and on(c, d, b))
        or (abs(d3) <= eps and on(a, b, c))
        or (abs(d4) <= eps and on(a, b, d))
    )


def _self_intersection(verts: tuple[tuple[float, float], ...], eps: float) -> str | None:
    """Where polygon ``verts``'s boundary meets itself other than at the shared vertex
    of two consecutive edges, or None. Edge i runs from vertex i to vertex i + 1."""
    n = len(verts)
    edges = [(verts[i], verts[(i + 1) % n]) for i in range(n)]
    for i in range(n):
        a, b = edges[i]
        c = edges[(i + 1) % n][1]
        # Consecutive edges that fold back on each other overlap beyond their vertex.
        turn = _cross(a, b, c)
        back = (b[0] - a[0]) * (c[0] - b[0]) + (b[1] - a[1]) * (c[1] - b[1])
        if abs(turn) <= eps and back < 0.0:
            k = (i + 1) % n
            return f"self-overlapping (edges {i} and {k} fold back at vertex {k})"
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue  # consecutive through vertex 0
            if _segments_meet(a, b, *edges[j], eps):
                return f"self-intersecting (edges {i} and {j} meet)"
    return None


def polygon_orientation_problem(verts: Any) -> str | None:
    """Why polygon ``verts`` (>= 3 (x, y) vertices, m) is not a solid obstacle, or
    None: "of zero area" (all vertices on one line), "self-intersecting" or
    "self-overlapping" (its boundary meets itself: no inside that RVO2's obstacle
    lines and agent 0's pymunk edges would agree on), or "clockwise"."""
    return _polygon_problem(tuple((float(x), float(y)) for x, y in verts))


# Cached: every reset rebuilds its scene's Case, which checks its polygons again, and the
# self-intersection test is quadratic in the vertices (38 ms for 256).
@functools.lru_cache(maxsize=256)
def _polygon_problem(verts: tuple[tuple[float, float], ...]) -> str | None:
    x0, y0 = verts[0]
    twice = 0.0
    # Relative to the first vertex: far from the origin the products would cancel.
    for (xa, ya), (xb, yb) in zip(verts, verts[1:] + verts[:1], strict=True):
        twice += (xa - x0) * (yb - y0) - (xb - x0) * (ya - y0)
    xs, ys = [v[0] for v in verts], [v[1] for v in verts]
    scale = (max(xs) - min(xs)) ** 2 + (max(ys) - min(ys)) ** 2
    # Collinear vertices leave rounding noise, not an exact 0.
    if abs(twice) <= 1e-9 * scale and _collinear(verts, 1e-9 * scale):
        return "of zero area (its vertices lie on one line)"
    crossing = _self_intersection(verts, 1e-12 * scale)
    if crossing is not None:
        return crossing
    if abs(twice) <= 1e-9 * scale:
        # Not on one line and no edges crossing, yet no area: a boundary that doubles
        # back over itself.
        return "of zero area (its boundary doubles back over itself)"
    if twice < 0.0:
        return f"clockwise (signed area {twice / 2:.6g} m^2)"
    return None


def _collinear(verts: tuple[tuple[float, float], ...], tolerance: float) -> bool:
    # Twice the area of the triangle each vertex makes with the first vertex and the
    # one farthest from it, against the same scale as the polygon's area.
    x0, y0 = verts[0]
    fx, fy = max(verts, key=lambda v: (v[0] - x0) ** 2 + (v[1] - y0) ** 2)
    return all(abs((fx - x0) * (y - y0) - (fy - y0) * (x - x0)) <= tolerance for x, y in verts)


def _as_obstacles(value: Any) -> tuple[tuple[tuple[float, float], ...], ...]:
    """Obstacle polygons as nested tuples of floats (hashable, JSON-able as lists);
    :class:`ObstacleError` for a polygon of >= 3 vertices that is not solid
    (:func:`polygon_orientation_problem`)."""
    allowed = (
        "a sequence of polygons, each a sequence of >= 2 (x, y) vertices in m, finite, "
        "within +-1000 m, no repeated consecutive vertex"
    )
    out = []
    try:
        for poly in value:
            verts = tuple((float(x), float(y)) for x, y in poly)
            ok = len(verts) >= 2 and all(
                math.isfinite(c) and abs(c) <= 1e3 for v in verts for c in v
            )
            ok = ok and all(verts[i] != verts[i - 1] for i in range(len(verts)))
            if not ok:
                _fail("obstacles", value, allowed)
            out.append(verts)
    except (TypeError, ValueError, OverflowError) as err:
        # float() of an int beyond a float's range raises OverflowError
        if isinstance(err, ValueError) and str(err).startswith("config field"):
            raise
        _fail("obstacles", value, allowed)
    for k, verts in enumerate(out):
        problem = None if len(verts) == 2 else polygon_orientation_problem(verts)
        if problem is not None:
            raise ObstacleError(k, verts, problem)
    return tuple(out)


#: Candidate actions closer than this (speed fraction, rad) count as the same: float
#: noise (0.1 * 3 against 0.3, pi written out to 16 digits) must not pass as distinct.
ACTION_TOLERANCE = 1e-9


def _check_distinct_actions(speeds: tuple, headings: int, span: float) -> None:
    """Refuse settings under which two discrete actions are the same velocity
    (:mod:`crowdnav_gym.actions`): a repeated speed, or with several headings a fan of
    zero width (every heading the goal direction) or of +-pi (its two ends both
    straight back). A policy's argmax and the action mask would count them twice."""
    ordered = sorted(speeds)
    if any(b - a <= ACTION_TOLERANCE for a, b in zip(ordered, ordered[1:], strict=False)):
        _fail(
            "action_speeds",
            speeds,
            "distinct speed fractions in (0, 1] (a repeated one repeats its actions)",
        )
    if headings == 1:
        return  # one heading, the goal direction, whatever the span
    step = 2.0 * span / (headings - 1)
    if step <= ACTION_TOLERANCE:
        _fail(
            "action_heading_span",
            span,
            f"a number in (0, pi) with action_headings={headings} (at 0 every heading is "
            "the goal direction), or action_headings=1",
        )
    if 2.0 * (math.pi - span) <= ACTION_TOLERANCE:
        _fail(
            "action_heading_span",
            span,
            f"a number in (0, pi) with action_headings={headings} (at pi the fan's two "
            "ends, -pi and +pi, are the same heading); for headings evenly all round, "
            f"pi * (1 - 1 / action_headings) = {math.pi * (1 - 1 / headings):.10g}",
        )


def _check_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    # Not a str: an array would be compared with each choice elementwise.
    if not isinstance(value, str) or value not in choices:
        _fail(name, value, " | ".join(repr(c) for c in choices))


def check_crowd(crowd: Any) -> None:
    """A crowd name, or an instance of the :class:`crowdnav_gym.crowd.Crowd` protocol:
    ``velocities()`` required, ``reset()`` optional (called only where present)."""
    allowed = " | ".join(repr(c) for c in CROWDS) + (
        " or an object with velocities(world, agents) (reset(world, rng) optional)"
    )
    if isinstance(crowd, str):
        _check_choice("crowd", crowd, CROWDS)
    elif isinstance(crowd, type):
        # A class has velocities() too, unbound: it would fail at the first reset or step
        # with a TypeError about a missing argument.
        name = crowd.__name__
        _fail("crowd", crowd, f"an instance, not the class itself (pass {name}()); {allowed}")
    elif not callable(getattr(crowd, "velocities", None)):
        _fail("crowd", crowd, allowed)
    elif getattr(crowd, "reset", None) is not None and not callable(crowd.reset):
        _fail("crowd", crowd, f"{allowed}; its reset is not callable")


#: Fields that hold a sequence of numbers.
_SEQUENCE_FIELDS = ("radius_range", "v_pref_range", "action_speeds")


@dataclass(frozen=True)
class CrowdNavConfig:
    """Configuration of one CrowdNav world and its env.

    Scene
        num_agents: agents in a scene, the controlled agent 0 included (default 4, the
            paper's four-agent system). 1..200.
        min_agents: if set, each scene draws its agent count uniformly from
            [min_agents, num_agents] (Algorithm 1 draws p ~ U(2, n)); default None. For
            every scenario but the two-agent canonical ones, where it is None or 2.
        scenario: ``"random"`` (the paper's random test cases), one of the canonical
            cases ``"passing" | "crossing" | "overtaking" | "circle" | "swap"``, or a
            scenario with walls ``"corridor" | "doorway" | "pillars"``
            (:mod:`crowdnav_gym.maps`); default ``"random"``.
        area_size: side of the square in which random starts and goals are drawn (m,
            default 10, at most 2000: cases lie within +-1000 m; with the walls of
            ``"corridor"`` at most 1996, of ``"doorway"`` and ``"pillars"`` 1998).
        min_travel: least start-to-goal distance of a random agent (m, default 4).
        circle_radius: radius of the ``"circle"`` scenario and half-length of the
            canonical cases (m, default 4, at most 500).
        scenario_noise: std of the Gaussian jitter added to canonical starts (m,
            default 0); ORCA deadlocks for good on exactly symmetric starts.
        radius_range: agent radius range of random and map cases (m, default (0.2, 0.5),
            paper; within [0.01, 5], up to 1.2 in ``"corridor"``'s lanes and below 0.6
            for ``"doorway"``'s 1.2 m door).
        v_pref_range: preferred speed range of random cases (m/s, default (0.3, 1.8),
            paper).

    Time
        dt: time step (s, default 0.1: the paper's vehicle runs at 10 Hz). [0.001, 1].
        time_limit: episode length (s); None (default) means three times the slowest
            agent's straight-line time to goal, plus 5 s. [dt, 1e5].

    Joint state
        num_slots: neighbour slots of the joint state (default 3: the paper's
            four-agent network, ego + 3 neighbours).
        virtual_distance: where an agent that sees no neighbour at all places its
            virtual agents, straight behind it (m, default 10).
        velocity_window: the neighbours' velocities in the joint state are the mean of
            their velocities over their last this many steps (default 2; 1 gives the
            last step's): the lab's public SA-CADRL propagates the others at a filtered
            velocity. Agents that each predict the others at their last velocity can
            fall into period-2 cycles, swinging their headings or stopping and starting
            on alternate steps; the mean over two steps reads such a cycle as its
            average. An agent's own velocity is always its last.

    Reward (R = R_col + R_norm)
        goal_tolerance: an agent has arrived when its path over a step comes within this
            distance of its goal (m, default 0.1). [0.001, 10].
        comfort_distance: desired minimum separation (m, default 0.2, paper).
        reward_goal: R_col on arrival (default 1, CADRL).
        reward_collision: R_col on collision (default -0.25, CADRL).
        proximity_penalty: R_col's penalty for a gap d below ``comfort_distance`` c:
            ``"monotone"`` (default) -0.1 - (c - d) / 2, from -0.1 at the comfort distance
            to -0.2 at contact, so that, as the paper says, R_col "penalizes an agent for
            getting too close"; ``"literal"`` -0.1 - d / 2, the formula as CADRL prints it,
            which within the comfort distance pays more the wider the gap (the shipped
            weights were all trained with the monotone default).
        norm: ``"none" | "left" | "right"`` (default ``"none"``).
        norm_penalty: q_n of eq. 6, paid while the joint state with the closest
            neighbour is inside S_norm (default -0.25; the paper gives no value; the
            shipped SA-CADRL(lh) and (rh) learnt -0.05, `--norm-penalty -0.05`). <= 0.
        penalty_interval: the proximity penalty of R_col and R_norm are counted per this
            many seconds (default 0.5 s, with which the shipped policies were trained):
            a step of dt pays dt / penalty_interval of them, so that their weight against
            the goal and collision rewards does not depend on the step rate.
            [0.001, 100].

    Actions
        action_type: ``"discrete"`` (the candidate velocity set, default) or
            ``"continuous"`` (a velocity in the goal frame, in units of v_pref).
        action_speeds: speed fractions of v_pref of the discrete set (default
            0.2, 0.4, 0.6, 0.8, 1.0).
        action_headings: headings of the discrete set, evenly spread over
            [-action_heading_span, +action_heading_span] around the goal direction
            (default 9: 5 x 9 + stop = 46 actions, near the lab's 47).
        action_heading_span: half-width of that fan (rad, default pi/3, as the lab's
            public CADRL).

    Crowd and vehicle
        crowd: behaviour of agents 1..n-1: ``"orca" | "noncooperative" | "static"`` or
            an object implementing :class:`crowdnav_gym.crowd.Crowd` (default
            ``"orca"``).
        robot_visible: whether the crowd reacts to agent 0 (default True).
        vehicle: agent 0's kinematics: ``"holonomic"`` (default; moves at the commanded
            velocity) or ``"diff_drive"`` (a differential-drive vehicle simulated with
            pymunk, :mod:`crowdnav_gym.vehicle`). The crowd is always holonomic.

    Differential drive (``vehicle="diff_drive"`` only)
        max_linear_speed: top forward speed (m/s, default 1.2, the paper's vehicle);
            agent 0's preferred speed is the case's v_pref capped at it. [0.01, 20].
        max_angular_speed: top turn rate (rad/s, default 2.0). [0.001, 20].
        max_linear_accel: |dv/dt| limit (m/s^2, default 1.0). [0.001, 100].
        max_angular_accel: |d(omega)/dt| limit (rad/s^2, default 4.0). [0.001, 1000].
        wheel_base: distance between the two drive wheels (m, default 0.5). [0.001, 5].
        max_wheel_speed: top rim speed of either wheel (m/s, default 1.6): the vehicle
            keeps |v| + |omega| * wheel_base / 2 <= max_wheel_speed, so it turns at most
            1.6 rad/s at full speed. >= max_linear_speed, <= 40.

    Physics and static obstacles
        physics_substeps: least pymunk substeps per env step (default 4); raised
            automatically so that agent 0 moves at most half its radius per substep (a
            wall cannot be crossed between two substeps). 1..1000.
        obstacles: static polygons (m) added to every scene, each a tuple of (x, y)
            vertices: a solid polygon, its vertices listed counter-clockwise, or two
            vertices for a wall segment (the RVO2 convention, see
            :mod:`crowdnav_gym.orca_obstacles`); default ``()``. A clockwise polygon
            (an enclosure to RVO2, a wall to agent 0), one of zero area and one whose
            edges cross or touch other than at their shared vertices are refused.
            Helpers to build them: :func:`crowdnav_gym.maps.box`,
            :func:`crowdnav_gym.maps.segment`. Scenarios
            ``"corridor" | "doorway" | "pillars"`` bring their own walls.
        planning_horizon: range of the feasible-direction ray cast and the farthest a
            subgoal lies (m, default 5, the paper's vehicle). [0.001, 100].
        num_rays: rays of the feasible-direction scan over 360 deg (default 72). 4..3600.
        obstacle_time_horizon: a candidate action is feasible when agent 0 could keep
            it this long without touching a static obstacle, and the differential drive
            then still brake to a halt (s, default 1.0). [0.001, 60].
        use_subgoals: with obstacles, agents head for a subgoal on the shortest path
            around them instead of straight for the goal (default True).
    """

    num_agents: int = 4
    min_agents: int | None = None
    scenario: str = "random"
    area_size: float = 10.0
    min_travel: float = 4.0
    circle_radius: float = 4.0
    scenario_noise: float = 0.0
    radius_range: tuple[float, float] = (0.2, 0.5)
    v_pref_range: tuple[float, float] = (0.3, 1.8)
    dt: float = 0.1
    time_limit: float | None = None
    num_slots: int = 3
    virtual_distance: float = 10.0
    velocity_window: int = 2
    goal_tolerance: float = 0.1
    comfort_distance: float = 0.2
    reward_goal: float = 1.0
    reward_collision: float = -0.25
    proximity_penalty: str = "monotone"
    norm: str = "none"
    norm_penalty: float = -0.25
    penalty_interval: float = 0.5
    action_type: str = "discrete"
    action_speeds: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8, 1.0)
    action_headings: int = 9
    action_heading_span: float = math.pi / 3
    crowd: Any = "orca"
    robot_visible: bool = True
    vehicle: str = "holonomic"
    max_linear_speed: float = 1.2
    max_angular_speed: float = 2.0
    max_linear_accel: float = 1.0
    max_angular_accel: float = 4.0
    wheel_base: float = 0.5
    max_wheel_speed: float = 1.6
    physics_substeps: int = 4
    obstacles: tuple = ()
    planning_horizon: float = 5.0
    num_rays: int = 72
    obstacle_time_horizon: float = 1.0
    use_subgoals: bool = True

    def __post_init__(self) -> None:
        # numpy scalars are stored as the Python values they stand for (plain_value), so
        # that equality, repr and JSON records do not depend on where a value came from.
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _SEQUENCE_FIELDS:
                plain = _plain_sequence(value)
            elif f.name in ("crowd", "obstacles"):
                continue  # objects and polygons: checked (and converted) below
            else:
                plain = plain_value(value)
            if plain is not value:
                object.__setattr__(self, f.name, plain)
        _check_int("num_agents", self.num_agents, 1, 200)
        if self.min_agents is not None:
            _check_int("min_agents", self.min_agents, 1, self.num_agents)
        _check_choice("scenario", self.scenario, SCENARIOS)
        if self.scenario in TWO_AGENT_SCENARIOS:
            if self.num_agents != 2:
                _fail("num_agents", self.num_agents, f"2 for scenario {self.scenario!r}")
            if self.min_agents not in (None, 2):
                # Its two agents are the case; one of them alone is no such case.
                _fail("min_agents", self.min_agents, f"None or 2 for scenario {self.scenario!r}")
        # Case coordinates stay within +-MAX_COORD m: a larger area or circle would be
        # refused at every reset, naming the case's starts rather than this field.
        _check_number("area_size", self.area_size, 1.0, 2 * MAX_COORD)
        _check_number("min_travel", self.min_travel, 0.0, self.area_size * math.sqrt(2))
        _check_number("circle_radius", self.circle_radius, 0.5, MAX_COORD / 2)
        _check_number("scenario_noise", self.scenario_noise, 0.0, 10.0)
        _check_range("radius_range", self.radius_range, 0.01, 5.0)
        if self.scenario in MAP_SCENARIOS:
            self._check_map_scene()
        _check_range("v_pref_range", self.v_pref_range, 0.01, 20.0)
        _check_number("dt", self.dt, SMALLEST, 1.0)
        if self.time_limit is not None:
            _check_number("time_limit", self.time_limit, 0.0, 1e5, lo_open=True)
            if self.time_limit < self.dt:
                # Shorter than one step, an episode would end before its first step did.
                _fail("time_limit", self.time_limit, f"at least dt ({self.dt:g} s), up to 1e5 s")
        _check_int("num_slots", self.num_slots, 1, 64)
        _check_number("virtual_distance", self.virtual_distance, 1.0, 1e4)
        _check_int("velocity_window", self.velocity_window, 1, 100)
        _check_number("goal_tolerance", self.goal_tolerance, SMALLEST, 10.0)
        _check_number("comfort_distance", self.comfort_distance, 0.0, 10.0)
        _check_number("reward_goal", self.reward_goal, -100.0, 100.0)
        _check_number("reward_collision", self.reward_collision, -100.0, 100.0)
        _check_choice("norm", self.norm, NORMS)
        _check_choice("proximity_penalty", self.proximity_penalty, PROXIMITY_PENALTIES)
        _check_number("norm_penalty", self.norm_penalty, -100.0, 0.0)
        _check_number("penalty_interval", self.penalty_interval, SMALLEST, 100.0)
        _check_choice("action_type", self.action_type, ACTION_TYPES)
        speeds = self.action_speeds
        if (
            not isinstance(speeds, (tuple, list))
            or len(speeds) == 0
            or not all(is_number(s) and 0.0 < s <= 1.0 for s in speeds)
        ):
            _fail("action_speeds", speeds, "a non-empty tuple of speed fractions in (0, 1]")
        _check_int("action_headings", self.action_headings, 1, 360)
        _check_number("action_heading_span", self.action_heading_span, 0.0, math.pi)
        _check_distinct_actions(speeds, self.action_headings, self.action_heading_span)
        check_crowd(self.crowd)
        if not isinstance(self.robot_visible, bool):
            _fail("robot_visible", self.robot_visible, "True or False")
        _check_choice("vehicle", self.vehicle, VEHICLES)
        _check_number("max_linear_speed", self.max_linear_speed, 0.01, 20.0)
        _check_number("max_angular_speed", self.max_angular_speed, SMALLEST, 20.0)
        _check_number("max_linear_accel", self.max_linear_accel, SMALLEST, 100.0)
        _check_number("max_angular_accel", self.max_angular_accel, SMALLEST, 1000.0)
        _check_number("wheel_base", self.wheel_base, SMALLEST, 5.0)
        _check_number("max_wheel_speed", self.max_wheel_speed, self.max_linear_speed, 40.0)
        _check_int("physics_substeps", self.physics_substeps, 1, 1000)
        object.__setattr__(self, "obstacles", _as_obstacles(self.obstacles))
        _check_number("planning_horizon", self.planning_horizon, SMALLEST, 100.0)
        _check_int("num_rays", self.num_rays, 4, 3600)
        _check_number("obstacle_time_horizon", self.obstacle_time_horizon, SMALLEST, 60.0)
        if not isinstance(self.use_subgoals, bool):
            _fail("use_subgoals", self.use_subgoals, "True or False")

    def _check_map_scene(self) -> None:
        """The map scenarios' own bounds: walls within +-MAX_COORD, and agents that fit
        the corridor's lanes and the doorway's door (:mod:`crowdnav_gym.maps`)."""
        from crowdnav_gym import maps

        # The farthest wall lies this far beyond half the area.
        beyond = 2.0 if self.scenario == "corridor" else maps.HALL_MARGIN
        largest = 2.0 * (MAX_COORD - beyond)
        if self.area_size > largest:
            _fail(
                "area_size",
                self.area_size,
                f"a finite number in [1.0, {largest:g}] for scenario {self.scenario!r}, "
                f"whose walls lie {beyond:g} m beyond the area and within +-{MAX_COORD:g} m",
            )
        widest = self.radius_range[1]
        if self.scenario == "corridor":
            lane = maps.CORRIDOR_WIDTH / 2.0 - maps.WALL_CLEARANCE
            if widest > lane:
                _fail(
                    "radius_range",
                    self.radius_range,
                    f"radii up to {lane:g} m for scenario 'corridor' (its walls are "
                    f"{maps.CORRIDOR_WIDTH:g} m apart, and starts and goals keep "
                    f"{maps.WALL_CLEARANCE:g} m from them)",
                )
        elif self.scenario == "doorway" and widest >= maps.DOOR_WIDTH / 2.0:
            _fail(
                "radius_range",
                self.radius_range,
                f"radii below {maps.DOOR_WIDTH / 2.0:g} m for scenario 'doorway' (every "
                f"agent goes through its {maps.DOOR_WIDTH:g} m door)",
            )

    @cached_property
    def obs_dim(self) -> int:
        """Length of the flattened joint state: 6 + 8 * num_slots."""
        # Cached: policies check every observation's length against it.
        from crowdnav_gym.joint_state import EGO_DIM, OTHER_DIM

        return EGO_DIM + OTHER_DIM * self.num_slots

    def to_dict(self) -> dict[str, Any]:
        """Plain (JSON-able) fields; a crowd object is recorded as its default name."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        if not isinstance(out["crowd"], str):
            out["crowd"] = "orca"
        for key in _SEQUENCE_FIELDS:
            out[key] = list(out[key])
        out["obstacles"] = [[list(v) for v in poly] for poly in out["obstacles"]]
        return out

    def reward(self) -> dict[str, Any]:
        """The :data:`REWARD_FIELDS` and their values."""
        return {name: getattr(self, name) for name in REWARD_FIELDS}

    def replace(self, **changes: Any) -> CrowdNavConfig:
        """A copy with ``changes`` applied (and validated), rejecting unknown names with
        the allowed list."""
        _check_field_names(changes)
        return replace(self, **changes)

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> CrowdNavConfig:
        """Build from keyword arguments, rejecting unknown names with the allowed list."""
        _check_field_names(kwargs)
        for key in ("radius_range", "v_pref_range", "action_speeds"):
            if isinstance(kwargs.get(key), list):
                kwargs[key] = tuple(kwargs[key])
        return cls(**kwargs)


def _check_field_names(kwargs: dict[str, Any]) -> None:
    # dataclasses.replace would say only "unexpected keyword argument", without the list.
    names = {f.name for f in fields(CrowdNavConfig)}
    unknown = sorted(set(kwargs) - names)
    if unknown:
        raise ValueError(f"unknown config field(s) {unknown}; allowed: {', '.join(sorted(names))}")
