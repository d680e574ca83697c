"""``CrowdNav-v0``: one controlled agent (agent 0) among a crowd.

Observation: agent 0's flattened joint state (eq. 4-5), float32, length 6 + 8 * slots.
Action: an index into the candidate velocity set (``Discrete(k)``, default) or a
goal-frame velocity in units of v_pref (``Box([-1, 1]^2)``).
Reward: R_col + R_norm for agent 0 (Python float), parts in ``info``.
``terminated`` when agent 0 reaches its goal or collides (with an agent or a static
obstacle); ``truncated`` at the time limit.

Static obstacles and the vehicle (:mod:`crowdnav_gym.vehicle`) change what the env does
only when a scene has obstacles or ``vehicle != "holonomic"``; the plain holonomic env
runs exactly the code it always ran. With obstacles:

- the ORCA crowd (``crowd="orca"``) avoids them (RVO2's obstacle lines);
- with ``use_subgoals``, agent 0 observes and acts toward its subgoal
  (:mod:`crowdnav_gym.navigation`) instead of its goal: the observation's goal frame
  points at the subgoal, and its distance to goal is the remaining path length, i.e.
  the joint state is that of a virtual goal straight through the subgoal at the path's
  length. The action set fans around the subgoal direction. Arrival is still judged at
  the real goal;
- ``info`` adds ``"subgoal"`` (2,) m, ``"ray_angles"`` (num_rays,) rad (world frame)
  and ``"free_range"`` (num_rays,) m: how far agent 0's disc can move along each
  heading before touching a wall, capped at ``planning_horizon`` (the feasible
  directions); and ``"action_mask"`` (A,) bool, for discrete and continuous actions
  alike: the candidate actions agent 0 could hold for ``obstacle_time_horizon`` without
  touching a wall, the differential drive then braking to a halt (stopping is always
  allowed; :meth:`CrowdNavEnv.action_mask`). Value policies take it as
  ``act(obs, action_mask=...)``.
  The default observation is unchanged, so checkpoints fit either env.

Wherever agent 0 has a vehicle model (obstacles or ``vehicle="diff_drive"``), ``info``
also holds ``"heading"``, agent 0's heading (rad, world frame).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, ClassVar, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from crowdnav_gym import actions as act
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.crowd import SupportsVelocities, crowd_velocities, make_crowd, reset_crowd
from crowdnav_gym.geometry import disc_entry_fraction, segment_fraction
from crowdnav_gym.joint_state import (
    BON,
    DA,
    DG,
    EGO_DIM,
    OR,
    OTHER_DIM,
    PHI,
    PSI,
    PX,
    PY,
    VPREF,
    R,
    joint_states,
    world_joint_states,
)
from crowdnav_gym.norms import violations
from crowdnav_gym.rewards import collision_reward
from crowdnav_gym.scenarios import Case, case_from_config
from crowdnav_gym.world import Trajectory, World

if TYPE_CHECKING:  # pymunk is loaded only for scenes that need it
    from crowdnav_gym.render import FrameRenderer
    from crowdnav_gym.vehicle import DiffDriveVehicle

_AGENT0 = np.zeros(1, dtype=np.intp)
#: Bound of the joint state's speeds and radii (m/s, m); cases keep speeds within
#: crowdnav_gym.scenarios.MAX_SPEED and radii within 5 m, far inside it.
OBS_BOUND = 1e4
#: Bound of its distances and relative positions (m): any finite float32. Nothing keeps
#: an agent driven away from its goal within a given distance before the time limit
#: (up to 1e5 s, and longer by default for slow agents in a large area), and an infinite
#: bound would draw gymnasium's checker's "probably too high" warning.
DISTANCE_BOUND = float(np.finfo(np.float32).max)


def observation_space(config: CrowdNavConfig) -> spaces.Box:
    """The Box of flattened joint states: angles in [-pi, pi], b_on in [0, 1],
    distances, radii and speeds non-negative, speeds and radii within +-OBS_BOUND,
    distances and relative positions within +-DISTANCE_BOUND (any finite float32)."""
    low = np.full(config.obs_dim, -OBS_BOUND, dtype=np.float32)
    high = np.full(config.obs_dim, OBS_BOUND, dtype=np.float32)
    for i in (DG, VPREF, R):
        low[i] = 0.0
    high[DG] = DISTANCE_BOUND
    low[PSI], high[PSI] = -math.pi, math.pi
    for k in range(config.num_slots):
        base = EGO_DIM + OTHER_DIM * k
        low[base + PX], high[base + PX] = -DISTANCE_BOUND, DISTANCE_BOUND
        low[base + PY], high[base + PY] = -DISTANCE_BOUND, DISTANCE_BOUND
        low[base + OR] = 0.0
        low[base + DA], high[base + DA] = 0.0, DISTANCE_BOUND
        low[base + PHI], high[base + PHI] = -math.pi, math.pi
        low[base + BON], high[base + BON] = 0.0, 1.0
    return spaces.Box(low, high, dtype=np.float32)


class CrowdNavEnv(gym.Env[np.ndarray, Any]):
    """Socially aware navigation among a crowd (Chen et al., IROS 2017).

    Construct with a :class:`CrowdNavConfig` (``config=``) or its fields as keyword
    arguments; ``case=`` fixes the scene (a :class:`crowdnav_gym.scenarios.Case`) for
    every reset, and ``reset(options={"case": case})`` sets it for one episode
    (``{"case": None}`` is the same as no option).

    Where the fields come from, the first that sets them wins: keyword arguments, then
    ``config=``, then the class's :attr:`id_defaults` (a registered id's own defaults:
    ``CrowdNavDiffDrive-v0`` is :class:`CrowdNavDiffDriveEnv`), then the config's
    defaults. An explicit config is whole: the id's defaults do not apply to it, so
    ``gym.make("CrowdNavObstacles-v0", config=CrowdNavConfig(scenario="doorway"))`` is
    the doorway, and ``gym.make("CrowdNavDiffDrive-v0", config=CrowdNavConfig())`` is
    holonomic.

    With ``render_mode="human"`` where matplotlib cannot open a window (its Agg
    backend, as on a machine without a display), the env warns once, when it is made,
    and renders nothing (as ``plt.show()`` does there), so that tools that try every
    declared render mode (gymnasium's ``check_env``) run headless.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}
    #: Config fields that this env class sets unless ``config=`` is given (a
    #: registered id's defaults, see :data:`crowdnav_gym.ENV_IDS`).
    id_defaults: ClassVar[dict[str, Any]] = {}
    # Always a Box of joint states; gymnasium declares only a Space.
    observation_space: spaces.Box

    def __init__(
        self,
        config: CrowdNavConfig | None = None,
        render_mode: str | None = None,
        case: Case | None = None,
        **kwargs: Any,
    ) -> None:
        if config is not None and not isinstance(config, CrowdNavConfig):
            # A dict here would fail later as "'dict' object has no attribute 'dt'".
            raise TypeError(
                f"config: got {type(config).__name__} {config!r}; allowed: None or a "
                "crowdnav_gym.CrowdNavConfig (or its fields as keyword arguments, e.g. "
                "gym.make('CrowdNav-v0', num_agents=2))"
            )
        if config is not None and kwargs:
            config = config.replace(**kwargs)
        elif config is None:
            config = CrowdNavConfig.from_kwargs(**{**self.id_defaults, **kwargs})
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode {render_mode!r}; allowed: None | 'human' | 'rgb_array'")
        if case is not None and not isinstance(case, Case):
            raise ValueError(f"case: {type(case).__name__}; allowed: crowdnav_gym.Case")
        self.config = config
        self.render_mode = render_mode
        self.fixed_case = case
        self.metadata = {**self.metadata, "render_fps": round(1.0 / config.dt)}
        self.crowd: SupportsVelocities = make_crowd(config.crowd)
        self.observation_space = observation_space(config)
        if config.action_type == "discrete":
            self.action_space = spaces.Discrete(act.num_actions(config))
        else:
            self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._unit_actions = act.unit_actions(config)
        # Candidate actions: their heading offsets (rad) and speed fractions, for the mask.
        self._action_offsets = np.arctan2(self._unit_actions[:, 1], self._unit_actions[:, 0])
        self._action_speeds = np.hypot(self._unit_actions[:, 0], self._unit_actions[:, 1])
        self._ray_angles = 2.0 * math.pi * np.arange(config.num_rays) / config.num_rays
        # The built-in ORCA crowd, per obstacle map (its obstacles are fixed at creation).
        builtin_orca = isinstance(config.crowd, str) and config.crowd == "orca"
        self._orca_by_map: dict[tuple, SupportsVelocities] = (
            {(): self.crowd} if builtin_orca else {}
        )
        self._edges_of: tuple[tuple, np.ndarray] | None = None
        self.world: World | None = None
        self._renderer: FrameRenderer | None = None
        self._window: Any = None
        # Decided at once, not at the first frame. Without a window, a warning instead
        # of an error: gymnasium's check_env makes the env in every declared mode, and
        # matplotlib's own plt.show() warns and shows nothing there too.
        self._can_show = self._human_window_opens()

    def _human_window_opens(self) -> bool:
        if self.render_mode != "human":
            return False
        from crowdnav_gym.render import warn_if_windowless

        return warn_if_windowless()

    # -- Gymnasium API -------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        case = _reset_options(options).get("case")
        if case is None:  # None as good as absent: the env's fixed case, if any
            case = self.fixed_case
        if case is None:
            case = case_from_config(self.np_random, self.config)
        elif not isinstance(case, Case):
            raise ValueError(f"options['case']: {type(case).__name__}; allowed: Case")
        self.world = World(self.config, case)
        self._use_map_crowd(self.world.polygons)
        # reset is optional in the Crowd protocol: a velocities-only object is a crowd too.
        reset_crowd(self.crowd, self.world, self.np_random)
        obs = self._observe()
        if self.render_mode == "human":
            self.render()
        info = self._info(obs, None, 0.0, 0.0, None)
        info["min_gap"] = float(self.world.gaps()[0])  # the same keys as a step's info
        return obs, info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        w = self.world
        if w is None:
            raise RuntimeError("step() before reset(): call env.reset() first")
        if not w.active[0]:
            raise RuntimeError("step() after the episode ended: call env.reset()")
        vel = np.zeros((w.n, 2))
        vel[0] = self.action_velocity(action)
        others = np.flatnonzero(w.active[1:]) + 1
        if len(others):
            vel[others] = crowd_velocities(self.crowd, w, others)
        events = w.step(vel)
        js = world_joint_states(w, _AGENT0)[0] if not w.polygons else self._joint_state()
        obs = js.astype(np.float32)
        r_col = float(
            # Python scalars: the shared formula, without the cost of 1-element arrays
            collision_reward(float(events.min_gap[0]), bool(events.reached[0]), self.config, w.dt)
        )
        if events.hit_obstacle:
            r_col = float(self.config.reward_collision)
        kind, r_norm = self._norm_term(js)
        terminated = bool(w.reached[0] or w.collided[0])
        truncated = (not terminated) and w.timed_out
        event = (
            "collision"
            if w.collided[0]
            else "goal"
            if w.reached[0]
            else ("timeout" if truncated else None)
        )
        info = self._info(obs, kind, r_col, r_norm, event)
        info["min_gap"] = float(events.min_gap[0])
        if self.render_mode == "human":
            self.render()
        return obs, r_col + r_norm, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """The scene as an RGB array (H, W, 3) of uint8 for ``render_mode="rgb_array"``;
        for ``"human"``, shown in a matplotlib window (at each reset and step too, at the
        env's ``render_fps``) and None, or only None where no window can open (the env
        warned when it was made); None without a render mode."""
        if self.render_mode is None:
            # As gymnasium's own envs do: a call that can draw nothing says why.
            gym.logger.warn(
                "render() without a render_mode draws nothing; make the env with "
                'render_mode="rgb_array" (frames) or "human" (a window)'
            )
            return None
        if self.world is None:
            return None
        if self.render_mode == "human" and not self._can_show:
            return None  # warned when the env was made; drawing would be for nobody
        if self._renderer is None:
            from crowdnav_gym.render import FrameRenderer

            self._renderer = FrameRenderer()
        frame = self._renderer.draw(self.world)
        if self.render_mode == "rgb_array":
            return frame
        if self._window is None:
            from crowdnav_gym.render import HumanWindow

            self._window = HumanWindow(self.metadata["render_fps"])
        self._window.show(frame)
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._window is not None:
            self._window.close()
            self._window = None

    def __getstate__(self) -> dict[str, Any]:
        # The frame renderer is a cache (a frame depends on the world alone, and a new
        # renderer draws the same one), and a window belongs to this process's display:
        # neither is pickled (a SubprocVecEnv sends its envs to other processes).
        state = self.__dict__.copy()
        state["_renderer"] = None
        state["_window"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        # The process it is unpickled in may have a display, or none, of its own; the
        # user was warned when the env was made, once.
        if self.render_mode == "human":
            from crowdnav_gym.render import windowless_backend

            self._can_show = windowless_backend() is None

    # -- helpers -------------------------------------------------------------------
    def _live_world(self, caller: str) -> World:
        """The episode's world; before reset() there is none, and ``caller`` (the public
        method that needs it) gets the error ``step`` gives, not Python's words for an
        attribute of None."""
        if self.world is None:
            raise RuntimeError(f"{caller}() before reset(): call env.reset() first")
        return self.world

    def action_velocity(self, action: Any) -> np.ndarray:
        """World-frame velocity (m/s) of agent 0 for ``action``; bad actions raise."""
        if self.config.action_type == "discrete":
            # A Discrete space in discrete mode (gymnasium declares only a Space)
            n = cast("spaces.Discrete[Any]", self.action_space).n
            ux, uy = self._unit_actions[_discrete_index(action, n)]
        else:
            ux, uy = act.clip_continuous(_continuous_action(action))[0]
        w = self._live_world("action_velocity")
        # One agent: scalar math is several times faster than (1, 2) array ops here.
        if w.navigator is None:
            gx, gy = w.goal[0, 0] - w.pos[0, 0], w.goal[0, 1] - w.pos[0, 1]
        else:
            goal = self._virtual_goal()
            gx, gy = goal[0] - w.pos[0, 0], goal[1] - w.pos[0, 1]
        theta = math.atan2(gy, gx) if gx * gx + gy * gy > 1e-18 else w.heading[0]
        c, s, vp = math.cos(theta), math.sin(theta), w.v_pref[0]
        return np.array([(c * ux - s * uy) * vp, (s * ux + c * uy) * vp])

    def _observe(self) -> np.ndarray:
        w = self._live_world("_observe")
        if w.polygons:
            return self._joint_state().astype(np.float32)
        return world_joint_states(w, _AGENT0)[0].astype(np.float32)

    # -- static obstacles ----------------------------------------------------------
    def _use_map_crowd(self, polygons: tuple) -> None:
        """Give the built-in ORCA crowd this scene's obstacles (one crowd per map)."""
        if not self._orca_by_map:
            return
        if polygons not in self._orca_by_map:
            from crowdnav_gym.orca import ORCACrowd

            self._orca_by_map[polygons] = ORCACrowd(obstacles=list(polygons))
        self.crowd = self._orca_by_map[polygons]

    def _virtual_goal(self) -> np.ndarray:
        """Agent 0's goal as it observes it: along the subgoal direction, as far as the
        remaining path (its real goal when the goal is in sight and near)."""
        w = self._live_world("_virtual_goal")
        sub, length = w.subgoals(_AGENT0)
        d = sub[0] - w.pos[0]
        dist = math.hypot(d[0], d[1])
        if dist < 1e-9:
            return w.goal[0]
        return w.pos[0] + d * (length[0] / dist)

    def _joint_state(self) -> np.ndarray:
        """Agent 0's float64 joint state, toward its virtual goal when navigating."""
        w = self._live_world("_joint_state")
        goal = w.goal
        if w.navigator is not None and w.active[0]:
            goal = goal.copy()
            goal[0] = self._virtual_goal()
        return joint_states(
            w.pos,
            w.vel,
            w.radius,
            goal,
            w.v_pref,
            w.heading,
            w.active,
            _AGENT0,
            self.config.num_slots,
            self.config.virtual_distance,
            w.seen_vel,
        )[0]

    def feasible_directions(self) -> tuple[np.ndarray, np.ndarray]:
        """World-frame headings (num_rays,) rad and how far (m) agent 0's disc can move
        along each before touching a static obstacle, capped at ``planning_horizon``."""
        from crowdnav_gym.raycast import disc_free_range

        w = self._live_world("feasible_directions")
        free = disc_free_range(
            w.pos[:1], w.radius[0], self._ray_angles, self._edges(), self.config.planning_horizon
        )[0]
        return self._ray_angles.copy(), free

    def action_mask(self) -> np.ndarray:
        """(A,) bool: the candidate actions (:mod:`crowdnav_gym.actions`) agent 0 could
        hold for ``obstacle_time_horizon`` seconds (or up to ``planning_horizon``)
        without touching a static obstacle, each judged as a straight run from where the
        agent is. Every action is allowed without obstacles; stopping always is.

        For the differential-drive vehicle the run is the vehicle's own: steering toward
        the action's velocity for that long from its current heading, speed and turn
        rate, within its limits, and then braking to a halt
        (:meth:`~crowdnav_gym.vehicle.DiffDriveVehicle.stopping_paths`), so the turn and
        the braking distance (0.72 m from 1.2 m/s at 1 m/s^2) are counted; the path
        after one env step must be clear as well, which keeps stopping safe from every
        state the vehicle reaches by keeping to the mask (:meth:`_vehicle_mask`)."""
        from crowdnav_gym.raycast import disc_free_range
        from crowdnav_gym.vehicle import DiffDriveVehicle

        n = len(self._unit_actions)
        w = self._live_world("action_mask")
        if not w.polygons:
            return np.ones(n, dtype=bool)
        goal = w.goal[0] if w.navigator is None else self._virtual_goal()
        g = goal - w.pos[0]
        theta = math.atan2(g[1], g[0]) if g @ g > 1e-18 else w.heading[0]
        speed = self._action_speeds * w.v_pref[0]
        horizon = self.config.planning_horizon
        if isinstance(w.vehicle, DiffDriveVehicle):
            mask = self._vehicle_mask(w.vehicle, theta, speed)
        else:
            heads, inverse = np.unique(self._action_offsets, return_inverse=True)
            free = disc_free_range(w.pos[:1], w.radius[0], theta + heads, self._edges(), horizon)
            run = free[0][inverse]
            mask = run >= np.minimum(speed * self.config.obstacle_time_horizon, horizon) - 1e-9
            mask |= self._arrives_clear(theta + self._action_offsets, speed, run)
        mask[self._action_speeds < 1e-12] = True
        return mask

    def _arrives_clear(
        self, headings: np.ndarray, speed: np.ndarray, free: np.ndarray
    ) -> np.ndarray:
        """(A,) bool: the straight runs (``headings``, ``speed`` m/s) that end by arriving
        at agent 0's goal within ``free`` m of clear travel: the step in which the disc's
        centre comes within ``goal_tolerance`` of the goal, whole, keeps off the walls.

        A goal nearer a wall than the radius is reachable when the tolerance lets the disc
        stop short of it (the world's test, :func:`scenarios.goals_too_near`), but a full
        hold toward it would touch the wall: without these runs, agent 0 stood 0.14-0.18 m
        from such a goal with only "stop" allowed until its time ran out."""
        w = self._live_world("_arrives_clear")
        tol = self.config.goal_tolerance
        (px, py), (gx, gy) = w.pos[0], w.goal[0]
        # Where along its clear stretch each run's centre first comes within the
        # tolerance, if it does.
        dx, dy = np.cos(headings) * free, np.sin(headings) * free
        near = segment_fraction(px, py, dx, dy, gx, gy)
        # Short of the tolerance's very edge, which the world's own sums may round past.
        reaches = np.hypot(px + dx * near - gx, py + dy * near - gy) <= tol - 1e-9
        frac = disc_entry_fraction(px, py, dx, dy, gx, gy, tol)
        step = speed * self.config.dt
        moving = step > 0.0
        # The step in which it does must end within the stretch: the world scores arrival
        # on the step's whole segment, and a collision anywhere on it first. A step that
        # would end on the tolerance's very edge may round outside it: the next counts.
        steps = np.ones_like(step)
        steps[moving] = np.maximum(np.ceil(frac[moving] * free[moving] / step[moving] + 1e-9), 1)
        return reaches & moving & (steps * step <= free + 1e-9)

    def _vehicle_mask(self, car: DiffDriveVehicle, theta: float, speed: np.ndarray) -> np.ndarray:
        """action_mask for the differential drive: each candidate's stopping path
        (steer toward its velocity, then brake) must stay clear of the walls, first
        with one env step of steering and then with the holonomic test's hold.

        The first makes stopping safe at every step: the halt it checks is what the stop
        action does from the next state, so a vehicle that keeps to the mask can always
        still stop short of a wall. Where it cannot (driven off the mask), the first is
        skipped and the mask keeps the actions whose hold still gets away."""
        from crowdnav_gym.raycast import paths_clear

        edges = self._edges()
        v_pref = self._live_world("_vehicle_mask").v_pref
        vel = act.to_world(self._unit_actions, np.array([theta]), v_pref[0])
        # Held as long as the holonomic run: the time horizon, or the planning horizon's
        # distance at the action's speed.
        with np.errstate(divide="ignore"):
            hold = np.minimum(
                self.config.obstacle_time_horizon, self.config.planning_horizon / speed
            )
        mask = np.ones(len(speed), dtype=bool)
        step = np.full(len(speed), self.config.dt)
        sure_step, sure_hold = car.surely_clear(speed, np.stack([step, hold]), edges)
        # The stop row (speed 0) is the halt from here. If even that touches a wall (the
        # vehicle came too fast to one, off the mask), the step test would rule out the
        # turns that still get away, so only the hold test is left.
        rows = ~sure_step
        if rows.any():
            clear = paths_clear(car.stopping_paths(vel[rows], step[rows]), car.radius, edges)
            if clear[speed[rows] == 0.0].all():
                mask[rows] = clear
        rows = mask & (speed > 0.0) & ~sure_hold
        if rows.any():
            mask[rows] = paths_clear(car.stopping_paths(vel[rows], hold[rows]), car.radius, edges)
        rows = ~mask & (speed > 0.0)
        if rows.any():
            mask[rows] = self._vehicle_arrives_clear(car, vel[rows], hold[rows], edges)
        return mask

    def _vehicle_arrives_clear(
        self, car: DiffDriveVehicle, vel: np.ndarray, hold: np.ndarray, edges: np.ndarray
    ) -> np.ndarray:
        """(R,) bool: the vehicle's runs (:meth:`DiffDriveVehicle.stopping_paths` of
        ``vel`` held ``hold`` s) that arrive at agent 0's goal before touching a wall: some
        env step's segment comes within ``goal_tolerance`` of the goal, and every substep up
        to that step's end is clear (:meth:`_arrives_clear`, for the holonomic run)."""
        from crowdnav_gym.raycast import paths_clear

        w = self._live_world("_vehicle_arrives_clear")
        tol = self.config.goal_tolerance
        out = np.zeros(len(vel), dtype=bool)
        paths = car.stopping_paths(vel, hold)
        ends = paths[:, :: car.substeps]  # where each env step starts and ends
        if ends.shape[1] < 2:
            return out
        start, seg = ends[:, :-1], np.diff(ends, axis=1)
        (gx, gy), (sx, sy), (dx, dy) = w.goal[0], start.transpose(2, 0, 1), seg.transpose(2, 0, 1)
        frac = segment_fraction(sx, sy, dx, dy, gx, gy)  # as the world scores arrival
        # Short of the tolerance's very edge, which the world's own sums may round past.
        arrives = np.hypot(sx + dx * frac - gx, sy + dy * frac - gy) <= tol - 1e-9
        for r in np.flatnonzero(arrives.any(axis=1)):
            step = int(np.argmax(arrives[r])) + 1  # the first arriving step
            prefix = paths[r : r + 1, : step * car.substeps + 1]
            out[r] = bool(paths_clear(prefix, car.radius, edges)[0])
        return out

    def _edges(self) -> np.ndarray:
        w = self._live_world("_edges")
        if self._edges_of is None or self._edges_of[0] is not w.polygons:
            from crowdnav_gym.maps import edges

            self._edges_of = (w.polygons, edges(w.polygons))
        return self._edges_of[1]

    def _norm_term(self, js: np.ndarray) -> tuple[str | None, float]:
        """Which penalty set (if any) agent 0's float64 joint state is in, and R_norm."""
        if self.config.norm == "none" or js[EGO_DIM + BON] < 0.5:
            return None, 0.0
        ego, closest = js[:EGO_DIM], js[EGO_DIM : EGO_DIM + OTHER_DIM]
        for kind, hit in violations(ego, closest, self.config.norm).items():
            if hit:
                return kind, float(
                    self.config.norm_penalty
                    * self._live_world("_norm_term").dt
                    / self.config.penalty_interval
                )
        return None, 0.0

    def _info(
        self,
        obs: np.ndarray,
        kind: str | None,
        r_col: float,
        r_norm: float,
        event: str | None,
    ) -> dict[str, Any]:
        w = self._live_world("_info")
        info = {
            "positions": w.pos.copy(),
            "velocities": w.vel.copy(),
            "active": w.active.copy(),
            "time": w.t,
            "reward_col": r_col,
            "reward_norm": r_norm,
            "norm_violation": kind,
            "event": event,
        }
        if w.vehicle is not None:  # a vehicle model runs iff obstacles or diff drive
            info["heading"] = float(w.heading[0])
            if w.polygons:
                info["subgoal"] = w.subgoals(_AGENT0)[0][0].copy()
                info["ray_angles"], info["free_range"] = self.feasible_directions()
                # Over the candidate actions, which policies choose among in a
                # continuous env too (policy.act(obs, action_mask=...)).
                info["action_mask"] = self.action_mask()
        return info

    def trajectory(self) -> Trajectory:
        """The current episode's record (positions, velocities, ... of every agent)."""
        if self.world is None:
            raise RuntimeError("trajectory() before reset()")
        return self.world.trajectory()


class CrowdNavDiffDriveEnv(CrowdNavEnv):
    """``CrowdNavDiffDrive-v0``: :class:`CrowdNavEnv` with ``vehicle="diff_drive"``
    unless ``config=`` is given."""

    id_defaults: ClassVar[dict[str, Any]] = {"vehicle": "diff_drive"}


class CrowdNavObstaclesEnv(CrowdNavEnv):
    """``CrowdNavObstacles-v0``: :class:`CrowdNavEnv` with ``scenario="pillars"`` unless
    ``config=`` is given."""

    id_defaults: ClassVar[dict[str, Any]] = {"scenario": "pillars"}


#: The keys ``reset(options=...)`` takes.
RESET_OPTIONS = ("case",)


def _reset_options(options: Any) -> dict[str, Any]:
    """``reset``'s options as a dict; a ``TypeError`` for anything but None or a dict, a
    ``ValueError`` for an unknown key (which would otherwise be ignored silently)."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise TypeError(
            f"reset options: got {type(options).__name__} {options!r}; allowed: None or a "
            f"dict with keys {', '.join(map(repr, RESET_OPTIONS))}, e.g. "
            "options={'case': case}"
        )
    unknown = sorted(map(repr, set(options) - set(RESET_OPTIONS)))
    if unknown:
        raise ValueError(
            f"reset options: unknown key(s) {', '.join(unknown)}; allowed: "
            f"{', '.join(map(repr, RESET_OPTIONS))}"
        )
    return options


#: What a refused action of the other action type most likely is: a policy's, loaded with
#: a config of that type (the default config is discrete).
_OTHER_ACTION_TYPE = (
    "; it looks like a {kind} action: a policy acts in the action type of the config it "
    "was loaded with: agents.load_policy(name, env.unwrapped.config)"
)


def _discrete_index(action: Any, n: int | np.integer[Any]) -> int:
    if isinstance(action, (int, np.integer)) and not isinstance(action, bool):
        if 0 <= action < n:  # the common case, without building an array
            return int(action)
        raise ValueError(f"action {action}: out of range; allowed: integers in [0, {n})")
    a = np.asarray(action)
    if a.size != 1 or a.dtype.kind not in "iuf":
        velocity = a.shape == (2,) and a.dtype.kind == "f"
        hint = _OTHER_ACTION_TYPE.format(kind="continuous") if velocity else ""
        raise ValueError(f"action {action!r}: allowed: one integer in [0, {n}){hint}")
    value = a.reshape(()).item()
    if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
        raise ValueError(f"action {action!r}: allowed: one integer in [0, {n})")
    value = int(value)
    if not 0 <= value < n:
        raise ValueError(f"action {value}: out of range; allowed: integers in [0, {n})")
    return value


def _continuous_action(action: Any) -> np.ndarray:
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"action {action!r}: allowed: 2 numbers in [-1, 1]") from None
    if a.shape == ():
        hint = _OTHER_ACTION_TYPE.format(kind="discrete")
        raise ValueError(f"action {action!r}: one number; allowed: 2 numbers in [-1, 1]{hint}")
    if a.shape != (2,):
        raise ValueError(f"action shape {a.shape}: allowed: (2,) in [-1, 1]")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action {a}: contains NaN or inf; allowed: finite, in [-1, 1]")
    if np.any(np.abs(a) > 1.0 + 1e-6):
        raise ValueError(f"action {a}: out of range; allowed: each component in [-1, 1]")
    return a[None, :]
