"""The simulated world: every agent as arrays, advanced one step at a time.

Agents move holonomically at the commanded velocity (speed capped at v_pref) for one
step of ``dt`` seconds. Collisions and goal arrival are judged along the whole step, so
two agents that pass through each other between two sampled positions still collide.

With static obstacles (``case.obstacles`` and ``config.obstacles``) or a
differential-drive agent 0 (``config.vehicle``), agent 0 is simulated in pymunk
(:mod:`crowdnav_gym.vehicle`): touching a wall is a collision. Its motion over a step is
then an arc, not a segment; collisions with the (holonomic) crowd and arrival are judged
on the straight segment between its positions, which is off the arc by less than
v * dt * omega * dt / 8 (3 mm at 1.2 m/s and 2 rad/s). With obstacles and
``config.use_subgoals``, :meth:`World.preferred_velocities` heads for each agent's
subgoal on the shortest path around them (:mod:`crowdnav_gym.navigation`).

An agent that reaches its goal leaves the scene: it stops, and from then on it is no
neighbour, no obstacle and collides with nobody. An agent that collides stops where it is
and is likewise removed. Agents still moving at the time limit have timed out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, cast

import numpy as np

from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.geometry import min_distance_over_step, segment_fraction
from crowdnav_gym.scenarios import Case


@dataclass(frozen=True)
class StepEvents:
    """What happened to each agent during one step (arrays of length n)."""

    min_gap: np.ndarray  # least surface gap to any other active agent over the step (m)
    reached: np.ndarray  # arrived at the goal during this step
    collided: np.ndarray  # collided during this step
    #: agent 0 touched a static obstacle during this step (False without obstacles)
    hit_obstacle: bool = False


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A finished (or running) episode: arrays over time steps 0..T."""

    time: np.ndarray  # (T+1,) s
    position: np.ndarray  # (T+1, n, 2) m
    velocity: np.ndarray  # (T+1, n, 2) m/s
    heading: np.ndarray  # (T+1, n) rad
    active: np.ndarray  # (T+1, n) bool
    case: Case
    reached: np.ndarray  # (n,) bool
    collided: np.ndarray  # (n,) bool
    time_to_goal: np.ndarray  # (n,) s, NaN where the goal was not reached
    dt: float
    #: The world's time limit (s); None where unknown (a hand-built trajectory).
    time_limit: float | None = None

    def __eq__(self, other: object) -> bool:
        # The generated __eq__ compares the arrays with ==, whose truth is ambiguous;
        # NaN (a goal not reached) equals NaN, so that a rerun equals its original.
        if other.__class__ is not self.__class__:
            return NotImplemented
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                a, b = np.asarray(a), np.asarray(b)
                nan = a.dtype.kind == "f" and b.dtype.kind == "f"
                if not np.array_equal(a, b, equal_nan=nan):
                    return False
            elif a != b:
                return False
        return True

    #: Arrays are mutable: a trajectory is compared by value but not hashed (with
    #: eq=False, the dataclass leaves this and __eq__ as they are).
    __hash__ = None  # type: ignore[assignment]


class World:
    """All agents of one case as arrays; ``step`` advances them together."""

    def __init__(self, config: CrowdNavConfig, case: Case) -> None:
        self.config = config
        case = _scene_case(config, case)
        self.case = case
        self.dt = config.dt
        n = case.num_agents
        self.n = n
        self.pos = case.start.copy()
        self.vel = np.zeros((n, 2))
        self.radius = case.radius.copy()
        self.goal = case.goal.copy()
        self.v_pref = case.v_pref.copy()
        to_goal = self.goal - self.pos
        self.heading = np.arctan2(to_goal[:, 1], to_goal[:, 0])
        self.active = np.ones(n, dtype=bool)
        self.reached = np.zeros(n, dtype=bool)
        self.collided = np.zeros(n, dtype=bool)
        self.time_to_goal = np.full(n, np.nan)
        self.t = 0.0
        self.steps = 0
        self.time_limit = config.time_limit or self.default_time_limit(case)
        self._eye = np.eye(n, dtype=bool)
        #: static obstacle polygons of the scene (m); () for none
        self.polygons = case.obstacles
        if self.polygons:
            _check_goals_reachable(case, config.goal_tolerance)
        self.vehicle = None
        self.navigator = None
        self._subgoal_cache: tuple[int, np.ndarray, np.ndarray] | None = None
        if self.polygons or config.vehicle != "holonomic":
            from crowdnav_gym.vehicle import make_vehicle

            self.vehicle = make_vehicle(
                config, self.polygons, self.pos[0], self.heading[0], self.radius[0], self.v_pref[0]
            )
        if self.polygons and config.use_subgoals:
            from crowdnav_gym.navigation import Navigator

            self.navigator = Navigator(
                self.polygons, self.radius, self.goal, config.planning_horizon
            )
        self._log: list[tuple[np.ndarray, ...]] = []
        #: what the others see of each agent's velocity (m/s): the mean over its last
        #: ``config.velocity_window`` steps (:attr:`CrowdNavConfig.velocity_window`)
        self.seen_vel = self.vel.copy()
        self._record()

    @staticmethod
    def default_time_limit(case: Case) -> float:
        """Three times the slowest straight-line time to goal, plus 5 s."""
        straight = np.hypot(*(case.goal - case.start).T) / case.v_pref
        return float(3.0 * straight.max() + 5.0)

    def _record(self) -> None:
        self._log.append(
            (self.pos.copy(), self.vel.copy(), self.heading.copy(), self.active.copy())
        )
        window = self.config.velocity_window
        if window > 1 and len(self._log) > 1:
            recent = self._log[-window:]
            # An array: recent holds two or more (the sum's 0 start is never alone)
            total = cast(np.ndarray, sum(entry[1] for entry in recent))
            self.seen_vel = total / len(recent)
        else:
            self.seen_vel = self.vel

    @property
    def timed_out(self) -> bool:
        """The time limit has passed (an agent still active then has timed out)."""
        return self.t >= self.time_limit - 1e-9

    def subgoals(self, idx: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Subgoals (m, 2) in m and remaining path lengths (m,) in m of agents ``idx``
        (default all): their goals and straight distances without a navigator.
        Computed once per step for every agent."""
        if self.navigator is None:
            sel = slice(None) if idx is None else idx
            g = self.goal[sel]
            return g, np.hypot(*(g - self.pos[sel]).T)
        if self._subgoal_cache is None or self._subgoal_cache[0] != self.steps:
            sub, length = self.navigator.subgoals(self.pos, np.arange(self.n))
            self._subgoal_cache = (self.steps, sub, length)
        _, sub, length = self._subgoal_cache
        sel = slice(None) if idx is None else idx
        return sub[sel], length[sel]

    def preferred_velocities(self, idx: np.ndarray | None = None) -> np.ndarray:
        """Straight toward the goal (the subgoal, with a navigator) at v_pref, slowing
        so as to stop on the goal (m/s), as RVO2's examples set an agent's preferred
        velocity. An agent that keeps to it (ORCA's, the noncooperative crowd's) so
        arrives up to one step later than distance / v_pref: by 0.0017 s on average at
        dt = 0.1 s (600 random straight runs), at most 0.036 s."""
        sel = slice(None) if idx is None else idx
        if self.navigator is not None:
            sub, length = self.subgoals(idx)
            d = sub - self.pos[sel]
            speed = np.minimum(self.v_pref[sel], length / self.dt)
            return d * (speed / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12))[:, None]
        d = self.goal[sel] - self.pos[sel]
        dist = np.hypot(d[:, 0], d[:, 1])
        speed = np.minimum(self.v_pref[sel], dist / self.dt)
        return d * (speed / np.maximum(dist, 1e-12))[:, None]

    def step(self, velocities: np.ndarray) -> StepEvents:
        """Advance every active agent by ``dt`` at ``velocities`` ((n, 2), m/s).

        Speeds above v_pref are scaled down to v_pref; inactive agents do not move.
        """
        v = np.array(velocities, dtype=np.float64)
        if v.shape != (self.n, 2):
            raise ValueError(f"velocities: shape {v.shape}; allowed: ({self.n}, 2)")
        if not np.isfinite(v).all():
            raise ValueError("velocities: contains NaN or inf; allowed: finite m/s")
        speed = np.hypot(v[:, 0], v[:, 1])
        scale = np.minimum(1.0, self.v_pref / np.maximum(speed, 1e-12))
        v *= (scale * self.active)[:, None]
        hit = False
        if self.vehicle is not None and self.active[0]:
            # The vehicle model decides where agent 0 goes; its mean velocity over the
            # step stands in for its velocity everywhere else.
            hit = self.vehicle.advance(float(v[0, 0]), float(v[0, 1]))
            v[0] = (self.vehicle.pos - self.pos[0]) / self.dt
            speed[0], scale[0] = math.hypot(v[0, 0], v[0, 1]), 1.0

        gap = self._min_gaps(v)
        collided_now = self.active & (gap < 0.0)
        if hit:
            collided_now[0] = True
        d = v * self.dt
        p, g = self.pos, self.goal
        # Only an agent within one step (plus the tolerance) of its goal can arrive; most
        # steps have none, and the segment test is then skipped.
        tol = self.config.goal_tolerance
        near = np.hypot(g[:, 0] - p[:, 0], g[:, 1] - p[:, 1]) <= speed * scale * self.dt + tol
        if near.any():
            frac = segment_fraction(p[:, 0], p[:, 1], d[:, 0], d[:, 1], g[:, 0], g[:, 1])
            to_goal = np.hypot(
                p[:, 0] + d[:, 0] * frac - g[:, 0], p[:, 1] + d[:, 1] * frac - g[:, 1]
            )
            reached_now = near & self.active & ~collided_now & (to_goal <= tol)
        else:
            reached_now = near

        self.pos += d
        moving = speed * scale > 1e-9
        self.heading = np.where(moving, np.arctan2(v[:, 1], v[:, 0]), self.heading)
        if self.vehicle is not None:
            self.pos[0] = self.vehicle.pos
            self.heading[0] = self.vehicle.heading
        self.t = (self.steps + 1) * self.dt
        self.steps += 1
        # Arrival time: the closest approach to the goal within the step, plus the
        # remaining (within tolerance) distance at v_pref, so that a straight run at
        # v_pref takes exactly distance / v_pref.
        r = reached_now
        if r.any():
            self.time_to_goal[r] = (self.steps - 1 + frac[r]) * self.dt + to_goal[r] / self.v_pref[
                r
            ]
        self.reached |= reached_now
        self.collided |= collided_now
        done = reached_now | collided_now
        self.active &= ~done
        v[done] = 0.0
        self.vel = v
        self._record()
        return StepEvents(gap, reached_now, collided_now, hit)

    def gaps(self) -> np.ndarray:
        """Least surface gap (m) of each agent to any other active agent now (inf alone):
        :meth:`_min_gaps` over a step with nobody moving."""
        return self._min_gaps(np.zeros((self.n, 2)))

    def _min_gaps(self, v: np.ndarray) -> np.ndarray:
        """Least surface gap (m) of each agent to any other active agent over the step."""
        dp = self.pos[None, :, :] - self.pos[:, None, :]
        dv = v[None, :, :] - v[:, None, :]
        dist = min_distance_over_step(dp[..., 0], dp[..., 1], dv[..., 0], dv[..., 1], self.dt)
        gap = dist - (self.radius[None, :] + self.radius[:, None])
        pair = self.active[None, :] & self.active[:, None] & ~self._eye
        gap = np.where(pair, gap, np.inf)
        return gap.min(axis=1) if self.n > 1 else np.full(self.n, np.inf)

    def trajectory(self) -> Trajectory:
        """The record of every step so far."""
        pos, vel, heading, active = (np.array(x) for x in zip(*self._log, strict=True))
        return Trajectory(
            time=np.arange(len(self._log)) * self.dt,
            position=pos,
            velocity=vel,
            heading=heading,
            active=active,
            case=self.case,
            reached=self.reached.copy(),
            collided=self.collided.copy(),
            time_to_goal=self.time_to_goal.copy(),
            dt=self.dt,
            time_limit=self.time_limit,
        )


def _check_goals_reachable(case: Case, tolerance: float) -> None:
    """``ValueError`` for a goal an agent's disc cannot come within ``tolerance`` (m) of
    without touching an obstacle: the case could only end in a time-out or a collision.
    (A goal inside a solid polygon is refused by the case itself.)"""
    from crowdnav_gym.maps import clearance
    from crowdnav_gym.scenarios import goals_too_near

    short = np.flatnonzero(goals_too_near(case.goal, case.radius, case.obstacles, tolerance))
    if short.size:
        i = int(short[0])
        room = clearance(case.goal[i : i + 1], case.obstacles)[0]
        raise ValueError(
            f"case field 'goal': agent {i}'s goal {case.goal[i].tolist()} is "
            f"{room:.6g} m from an obstacle, so its disc (radius {case.radius[i]:.6g} m) "
            f"cannot come within the goal tolerance ({tolerance:.6g} m) of it; allowed: goals "
            "at least radius - goal_tolerance from every obstacle"
        )


def _scene_case(config: CrowdNavConfig, case: Case) -> Case:
    """``case`` as this world runs it: with ``config.obstacles`` added to its own, and,
    for a differential-drive agent 0, its preferred speed capped at the vehicle's top
    speed (so that time limits, arrival times and metrics use the speed it can hold)."""
    changes: dict[str, Any] = {}
    if config.obstacles:
        changes["obstacles"] = case.obstacles + config.obstacles
    if config.vehicle == "diff_drive" and case.v_pref[0] > config.max_linear_speed:
        v_pref = case.v_pref.copy()
        v_pref[0] = config.max_linear_speed
        changes["v_pref"] = v_pref
    return replace(case, **changes) if changes else case
