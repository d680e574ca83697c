"""Validated configuration of the CrowdNav world and env.

Every field carries its unit and default. A bad value raises ``ValueError`` naming the
field, the value and what is allowed, at construction, never later inside a step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

NORMS = ("none", "left", "right")
ACTION_TYPES = ("discrete", "continuous")
VEHICLES = ("holonomic",)
SCENARIOS = ("random", "passing", "crossing", "overtaking", "circle", "swap")
CROWDS = ("orca", "noncooperative", "static")


def _fail(name: str, value: Any, allowed: str) -> None:
    raise ValueError(f"config field {name!r}: got {value!r}; allowed: {allowed}")


def _check_number(name: str, value: Any, lo: float, hi: float, *, lo_open: bool = False) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = (value > lo if lo_open else value >= lo) and value <= hi
    if not ok:
        bracket = "(" if lo_open else "["
        _fail(name, value, f"a finite number in {bracket}{lo}, {hi}]")


def _check_int(name: str, value: Any, lo: int, hi: int) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or not lo <= value <= hi:
        _fail(name, value, f"an integer in [{lo}, {hi}]")


def _check_range(name: str, value: Any, lo: float, hi: float) -> None:
    if (
        not isinstance(value, (tuple, list))
        or len(value) != 2
        or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in value)
        or not lo <= value[0] <= value[1] <= hi
    ):
        _fail(name, value, f"a pair (low, high) with {lo} <= low <= high <= {hi}")


def _check_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        _fail(name, value, " | ".join(repr(c) for c in choices))


@dataclass(frozen=True)
class CrowdNavConfig:
    """Configuration of one CrowdNav world and its env.

    Scene
        num_agents: agents in a scene, the controlled agent 0 included (default 4, the
            paper's four-agent system). 1..200.
        min_agents: if set, each random scene draws its agent count uniformly from
            [min_agents, num_agents] (Algorithm 1 draws p ~ U(2, n)); default None.
        scenario: ``"random"`` (the paper's random test cases), or one of the canonical
            cases ``"passing" | "crossing" | "overtaking" | "circle" | "swap"``.
        area_size: side of the square in which random starts and goals are drawn (m,
            default 10).
        min_travel: least start-to-goal distance of a random agent (m, default 4).
        circle_radius: radius of the ``"circle"`` scenario and half-length of the
            canonical cases (m, default 4).
        scenario_noise: std of the Gaussian jitter added to canonical starts (m,
            default 0); ORCA deadlocks for good on exactly symmetric starts.
        radius_range: agent radius range of random cases (m, default (0.2, 0.5), paper).
        v_pref_range: preferred speed range of random cases (m/s, default (0.3, 1.8),
            paper).

    Time
        dt: time step (s, default 0.1: the paper's vehicle runs at 10 Hz).
        time_limit: episode length (s); None (default) means three times the slowest
            agent's straight-line time to goal, plus 5 s.

    Joint state
        num_slots: neighbour slots of the joint state (default 3: the paper's
            four-agent network, ego + 3 neighbours).
        virtual_distance: where an agent that sees no neighbour at all places its
            virtual agents, straight behind it (m, default 10).

    Reward (R = R_col + R_norm)
        goal_tolerance: an agent has arrived when its path over a step comes within this
            distance of its goal (m, default 0.1).
        comfort_distance: desired minimum separation (m, default 0.2, paper).
        reward_goal: R_col on arrival (default 1, CADRL).
        reward_collision: R_col on collision (default -0.25, CADRL).
        norm: ``"none" | "left" | "right"`` (default ``"none"``).
        norm_penalty: q_n of eq. 6, paid while the joint state with the closest
            neighbour is inside S_norm (default -0.1; the paper gives no value). <= 0.
        penalty_interval: the proximity penalty of R_col and R_norm are counted per this
            many seconds (default 1 s, the lab's CADRL decision interval): a step of dt
            pays dt / penalty_interval of them, so that their weight against the goal
            and collision rewards does not depend on the step rate.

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
        vehicle: ``"holonomic"`` (default).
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
    goal_tolerance: float = 0.1
    comfort_distance: float = 0.2
    reward_goal: float = 1.0
    reward_collision: float = -0.25
    norm: str = "none"
    norm_penalty: float = -0.1
    penalty_interval: float = 1.0
    action_type: str = "discrete"
    action_speeds: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8, 1.0)
    action_headings: int = 9
    action_heading_span: float = math.pi / 3
    crowd: Any = "orca"
    robot_visible: bool = True
    vehicle: str = "holonomic"

    def __post_init__(self) -> None:
        _check_int("num_agents", self.num_agents, 1, 200)
        if self.min_agents is not None:
            _check_int("min_agents", self.min_agents, 1, self.num_agents)
        _check_choice("scenario", self.scenario, SCENARIOS)
        if self.scenario in ("passing", "crossing", "overtaking") and self.num_agents != 2:
            _fail("num_agents", self.num_agents, f"2 for scenario {self.scenario!r}")
        _check_number("area_size", self.area_size, 1.0, 1e4)
        _check_number("min_travel", self.min_travel, 0.0, self.area_size * math.sqrt(2))
        _check_number("circle_radius", self.circle_radius, 0.5, 1e4)
        _check_number("scenario_noise", self.scenario_noise, 0.0, 10.0)
        _check_range("radius_range", self.radius_range, 0.01, 5.0)
        _check_range("v_pref_range", self.v_pref_range, 0.01, 20.0)
        _check_number("dt", self.dt, 0.0, 1.0, lo_open=True)
        if self.time_limit is not None:
            _check_number("time_limit", self.time_limit, 0.0, 1e5, lo_open=True)
        _check_int("num_slots", self.num_slots, 1, 64)
        _check_number("virtual_distance", self.virtual_distance, 1.0, 1e4)
        _check_number("goal_tolerance", self.goal_tolerance, 0.0, 10.0, lo_open=True)
        _check_number("comfort_distance", self.comfort_distance, 0.0, 10.0)
        _check_number("reward_goal", self.reward_goal, -100.0, 100.0)
        _check_number("reward_collision", self.reward_collision, -100.0, 100.0)
        _check_choice("norm", self.norm, NORMS)
        _check_number("norm_penalty", self.norm_penalty, -100.0, 0.0)
        _check_number("penalty_interval", self.penalty_interval, 0.0, 100.0, lo_open=True)
        _check_choice("action_type", self.action_type, ACTION_TYPES)
        speeds = self.action_speeds
        if (
            not isinstance(speeds, (tuple, list))
            or len(speeds) == 0
            or not all(isinstance(s, (int, float)) and 0.0 < s <= 1.0 for s in speeds)
        ):
            _fail("action_speeds", speeds, "a non-empty tuple of speed fractions in (0, 1]")
        _check_int("action_headings", self.action_headings, 1, 360)
        _check_number("action_heading_span", self.action_heading_span, 0.0, math.pi)
        if isinstance(self.crowd, str):
            _check_choice("crowd", self.crowd, CROWDS)
        elif not (callable(getattr(self.crowd, "velocities", None))):
            _fail("crowd", self.crowd, " | ".join(CROWDS) + " or an object with velocities()")
        if not isinstance(self.robot_visible, bool):
            _fail("robot_visible", self.robot_visible, "True or False")
        _check_choice("vehicle", self.vehicle, VEHICLES)

    @property
    def obs_dim(self) -> int:
        """Length of the flattened joint state: 6 + 8 * num_slots."""
        from crowdnav_gym.joint_state import EGO_DIM, OTHER_DIM

        return EGO_DIM + OTHER_DIM * self.num_slots

    def to_dict(self) -> dict[str, Any]:
        """Plain (JSON-able) fields; a crowd object is recorded as its default name."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        if not isinstance(out["crowd"], str):
            out["crowd"] = "orca"
        for key in ("radius_range", "v_pref_range", "action_speeds"):
            out[key] = list(out[key])
        return out

    def replace(self, **changes: Any) -> CrowdNavConfig:
        """A copy with ``changes`` applied (and validated)."""
        return replace(self, **changes)

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> CrowdNavConfig:
        """Build from keyword arguments, rejecting unknown names with the allowed list."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(kwargs) - names)
        if unknown:
            raise ValueError(
                f"unknown config field(s) {unknown}; allowed: {', '.join(sorted(names))}"
            )
        for key in ("radius_range", "v_pref_range", "action_speeds"):
            if isinstance(kwargs.get(key), list):
                kwargs[key] = tuple(kwargs[key])
        return cls(**kwargs)
