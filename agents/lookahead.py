"""One-step lookahead of eq. 3, batched over agents and candidate actions.

For a batch of joint states (B, 6 + 8K) and the env's A candidate actions, one call
builds every next joint state (B, A, 6 + 8K), the reward of the step R_col + R_norm
(with the least surface gap over the step, judged as the world judges it) and the
discount gamma^(horizon * v_pref), over each agent's lookahead time
(:meth:`Lookahead.horizons`); the value of an action is then
``reward + discount * V(next state)``, with no future value after arrival or collision.

Neighbours are propagated at their observed velocity (the paper's constant-velocity
model of the others for the lookahead); virtual agents stay virtual.

Where the agent's straight run to its goal meets nobody (under that same model), the next
state's value is that run's, not the network's estimate (:meth:`Lookahead.free_run_values`).

The lookahead horizon may be longer than the env's time step. The lab's public CADRL
looks 1 s ahead; the policies here look ahead for the time each agent takes to travel
2 m at its preferred speed, within [1.5, 4] s (``DEFAULT_HORIZON_DISTANCE`` of
:mod:`agents.value_policy`; about 2 s at the test cases' mean speed): the value
differences between candidate actions are then twenty times those of a 0.1 s step, well
above the value network's approximation error, while the agent still re-plans every
step (measured on 30 random 4-agent cases with the ORCA-initialised network and one
horizon for all: 0.77 s extra time at 2 s against 1.4 s at 1 s, and fewer collisions).
With ``horizon = dt`` the predicted next state is exactly the env's next observation.
Over a longer horizon the proximity penalty is charged for the time actually spent
within the comfort distance (charged for the whole horizon, a near miss would cost more
than a collision), R_norm
for the time spent in a penalty set, sampled every env step (judged at the end of the
horizon only, a pass on the wrong side that is over within 2 s would cost nothing, one
just beginning the whole horizon's penalty), and arrival and collision are worth
gamma^(t v_pref) at the time t they happen. An agent that arrives leaves where it enters
the goal tolerance: the gaps and near misses of its step count until then, and the +1
of arrival comes on top of the proximity penalty of its way in, as the env's steps
before arrival would charge it. Every estimate of the network is capped at the free-run
value, which no state's value exceeds (:meth:`Lookahead.value_bound`).

The lookahead runs on torch tensors (differentiable, any device; the generic path) or
on numpy arrays (the query path of the policies, :meth:`Lookahead._step_numpy`): for the
few hundred elements of a query, numpy's per-operation cost is several times lower than
torch's, and the float64 geometry reproduces the env's next observation exactly. Tests
hold the two paths to the same results. Where the optional C kernels are built
(``agents/_step_kernel.c``, ``agents/_norm_kernel.c``; see ``setup.py``), the numpy
path's step, free runs and R_norm run in them, element by element, with the numpy
path's values (:meth:`Lookahead.compiled_step_for`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from agents.fast_inference import fold
from crowdnav_gym.actions import unit_actions
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.geometry import (
    REST_SPEED_SQ,
    TWO_PI,
    clip,
    disc_entry_fraction,
    min_distance_over_step,
    relative_motion,
    segment_fraction,
    time_to_contact,
    time_within,
    wrap_angle,
)
from crowdnav_gym.joint_state import (
    BON,
    DA,
    DG,
    EGO_DIM,
    OR,
    OTHER_DIM,
    OVX,
    OVY,
    PHI,
    PSI,
    PX,
    PY,
    VPREF,
    VX,
    VY,
    R,
)
from crowdnav_gym.norms import (
    CROSSING_DPHI,
    GOAL_MARGIN,
    PY_BOUNDS,
    ROUNDING,
    SIDES,
    straight_run_meets_sets,
    violations_of,
)
from crowdnav_gym.rewards import collision_reward, norm_charge, norm_reward

try:  # the compiled R_norm (setup.py); without it the numpy path, with the same results
    from agents import _norm_kernel
except ImportError:  # pragma: no cover - depends on the install
    _norm_kernel = None
try:  # the compiled step and free runs (setup.py); likewise optional
    from agents import _step_kernel
except ImportError:  # pragma: no cover - depends on the install
    _step_kernel = None

#: Discount per metre travelled at preferred speed: 0.97 per 0.5 m, as the lab's public
#: SA-CADRL labels its values (gamma^(t * v_pref / 0.5) with gamma = 0.97).
GAMMA_PER_METRE = 0.97**2
#: No penalty set of eq. 6-8 reaches beyond this distance (m): max |p~| over the sets.
NORM_REACH = math.hypot(4.0, 2.0)
#: Up to this many neighbour slots, the norm sampling skips the test of which of them
#: can come within reach: for a query's few slots the test costs more than it saves.
_FEW_SLOTS = 3
#: The neighbour fields that stay as observed over the horizon and that eq. 6-8 read.
_HELD_FIELDS = [OVX, OVY, PHI, BON]
#: The compiled kernels' arguments that never change: the per-agent horizons where every
#: agent has the same one (``_NO_DT``, unread), no network estimates for
#: ``_step_kernel.scores`` where none are asked for (``_NO_ESTIMATES``), the joint-state
#: fields the R_norm kernel's functions and its free-run test read, and per side the
#: bounds of eq. 6-8 as :func:`crowdnav_gym.norms.violations_of` tests them, with its
#: constants.
_NO_DT = np.empty(0)
_NO_ESTIMATES = np.empty(0)
_KERNEL_FIELDS = (PX, PY, OVX, OVY, DA, PHI, BON, DG)
_FREE_RUN_FIELDS = (PX, PY, OVX, OVY, PHI, BON, DG, VPREF)
#: The fields the compiled step and free runs read and write.
_STEP_EGO_FIELDS = (DG, VPREF, VX, VY, PSI, R)
_STEP_NB_FIELDS = (PX, PY, OVX, OVY, OR, DA, PHI, BON)
_CLEAR_FIELDS = (DG, VPREF, R, PX, PY, OVX, OVY, OR, DA, BON)
_KERNEL_CONSTANTS = {
    side: (*PY_BOUNDS[side][0], *PY_BOUNDS[side][1], *CROSSING_DPHI[side])
    + (3 * math.pi / 4, math.pi / 4, math.pi, TWO_PI, GOAL_MARGIN, NORM_REACH, ROUNDING)
    for side in SIDES.values()
}
#: Surface gap (m) that an agent's straight run to its goal must keep from every real
#: neighbour, held at its observed velocity, for the run's own value to stand in for the
#: network's (:meth:`Lookahead.free_run_values`): above the 0.3 m within which the
#: policies' lookahead charges the proximity penalty, with room for the others to turn.
#: Measured with the then-shipped weights on the 4-agent gate set (``test_set(100, 4, 2031,
#: interacting, 30 % symmetric)`` with reflections), extra time / collisions: SA-CADRL
#: (none) 0.56 s / 1.5 % at 0.5 m, 0.71 s / 1.0 % at 1 m; CADRL 0.61 s / 1.0 % and
#: 0.69 s / 1.5 %; on 100 two-agent cases (seed 2019) none 0.42 s, 0.46 s and 0.47 s at
#: 0.5, 1 and 2 m, with 0.223, 0.152 and 0.156 m 10th-percentile separation.
FREE_RUN_CLEARANCE = 0.5

Array = Any


def _check_optional(name: str, value: Any, hi: float, unit: str) -> None:
    """``value`` is None or a number in (0, ``hi``]; a ``ValueError`` naming both otherwise."""
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if value is not None and not (number and 0.0 < value <= hi):
        raise ValueError(f"{name} {value!r}; allowed: None or (0, {hi:g}] {unit}")


def check_norm_window(value: Any) -> float | None:
    """``value`` as a valid :attr:`Lookahead.norm_window` (None, or the Python number it
    stands for); a ``ValueError`` naming it otherwise.

    numpy numbers are taken (windows are often swept with ``np.arange``) and returned as
    Python values, which weight-file records can hold as JSON; bools are refused."""
    from crowdnav_gym.config import is_number, plain_value

    if value is not None and not (is_number(value) and 0.0 < value <= 10.0):
        raise ValueError(
            f"norm_window {value!r}; allowed: None or a number of seconds in (0, 10] "
            "(Python or numpy, not a bool)"
        )
    return plain_value(value)


def _kernel_ready(
    floats: tuple[Any, ...], flags: tuple[Any, ...] = (), kernel: Any = "norm"
) -> bool:
    """Whether the compiled ``kernel`` ("norm": ``_norm_kernel``, "step": ``_step_kernel``)
    is built and can read (and write) these arrays as they are: C-ordered numpy arrays of
    float64 (``floats``) and bool (``flags``). Other input (float32 joint states, whose
    numpy arithmetic rounds in float32 in places) takes the numpy path."""
    if (_norm_kernel if kernel == "norm" else _step_kernel) is None:
        return False
    # Plain loops: this runs several times per query, where a generator costs microseconds.
    for arrays, dtype in ((floats, _FLOAT64), (flags, _BOOL)):
        for a in arrays:
            if not (
                isinstance(a, np.ndarray)
                and (a.dtype is dtype or a.dtype == dtype)
                and a.flags.c_contiguous
            ):
                return False
    return True


_FLOAT64, _BOOL = np.dtype(np.float64), np.dtype(np.bool_)


@dataclass(frozen=True)
class _ActionTerms:
    """What the query path needs of a candidate set beyond the velocities themselves."""

    ax: np.ndarray  # (A,) contiguous x and y components of the unit velocities
    ay: np.ndarray
    heading: np.ndarray  # (A,) each action's direction in the goal frame (rad)
    moving: np.ndarray  # (A,) False for the stop action, which keeps the agent's heading
    max_speed: float  # the largest speed in the set, in units of v_pref

    @classmethod
    def of(cls, actions: np.ndarray) -> _ActionTerms:
        ax, ay = np.ascontiguousarray(actions[:, 0]), np.ascontiguousarray(actions[:, 1])
        speed = float(np.hypot(ax, ay).max(initial=0.0))
        return cls(ax, ay, np.arctan2(ay, ax), (ax * ax + ay * ay) > 0.0, speed)


@dataclass
class Lookahead:
    """Scores every candidate action of every joint state in one batch."""

    config: CrowdNavConfig
    gamma: float = GAMMA_PER_METRE
    horizon: float | None = None  # s; None means one env step (config.dt)
    #: R_norm is sampled every this many seconds of the horizon (see
    #: :meth:`_norm_over_horizon`); None means every env step (``config.dt``), so that
    #: the lookahead charges what the env would charge were every velocity held.
    #: Measured with the then-shipped SA-CADRL(rh) weights on 100 two-agent cases
    #: (interacting, 30 % symmetric, with reflections): judged at the end of the 2 s
    #: horizon only, 74 / 53 / 44 % right-handed passing / crossing / overtaking and
    #: 2.0 % collisions; sampled every 0.5 s, 89 / 62 / 59 % and 0.5 %; every 0.25 s,
    #: 92 / 68 / 69 % and 0.5 %; every 0.1 s, 94 / 76 / 73 % and 0 %.
    norm_interval: float | None = None
    #: Where the straight run to the goal at preferred speed keeps this surface gap (m)
    #: from every real neighbour held at its observed velocity, the next state is worth
    #: what that run is worth, gamma^(d_g - goal tolerance), not the network's estimate
    #: (:meth:`free_run_values`); None leaves every value to the network.
    free_run_clearance: float | None = FREE_RUN_CLEARANCE
    #: Cap the network's estimate of every next state at the free-run value
    #: gamma^(max(d_g - goal tolerance, 0)), which no state's true value exceeds
    #: (:meth:`value_bound`).
    bound_values: bool = True
    #: Where set (m), each agent looks ahead for the time it takes to travel this far at
    #: its preferred speed, in whole norm intervals (env steps by default), at most
    #: ``horizon`` and at least ``shortest_horizon`` (:meth:`horizons`); None: every agent
    #: looks ``horizon`` ahead.
    horizon_distance: float | None = None
    #: The shortest per-agent horizon (s), with ``horizon_distance``, in whole norm
    #: intervals (rounded up); None: one interval. ``horizon`` wins where they cross.
    shortest_horizon: float | None = None
    #: R_norm is charged only for the time in a penalty set within this many seconds of
    #: the horizon (whole norm intervals, at least one); None: over the whole horizon.
    #: The constant-velocity prediction of the others is least sure late in a horizon of
    #: up to 4 s, and a pass on the wrong side predicted there may never come. Measured
    #: on the gate sets (``test_set(400, n, 4037 + n, interacting, 30 % symmetric)`` with
    #: reflections), shipped weights, extra time and norm's side passing / crossing /
    #: overtaking, whole horizon at q_n -0.1 -> 0.5 s at q_n -0.25: SA-CADRL(rh) 2 agents
    #: 0.465 s, 92 / 79 / 96 % -> 0.442 s, 91 / 81 / 94 %, 4 agents 0.735 s, 83 / 77 / 90 %
    #: -> 0.656 s, 86 / 77 / 90 % (collisions 0.25 -> 0.50 %); SA-CADRL(lh) 2 agents
    #: 0.503 s, 89 / 80 / 85 % -> 0.464 s, 89 / 80 / 91 %. The shipped SA-CADRL(lh) and
    #: (rh) weight files record 0.5 s (:func:`agents.load_policy` applies it).
    norm_window: float | None = None

    def __post_init__(self) -> None:
        if self.horizon is None:
            self.horizon = self.config.dt
        if not 0.0 < self.horizon <= 10.0:
            raise ValueError(f"lookahead horizon {self.horizon!r}; allowed: (0, 10] s")
        _check_optional("horizon_distance", self.horizon_distance, 100.0, "m")
        _check_optional("shortest_horizon", self.shortest_horizon, 10.0, "s")
        check_norm_window(self.norm_window)
        self.actions_np = unit_actions(self.config)
        self.actions = torch.as_tensor(self.actions_np)  # float64; cast per call
        self.num_actions = self.actions_np.shape[0]
        self._ranges: dict[int, np.ndarray] = {}
        if self.norm_interval is None:
            self.norm_interval = self.config.dt
        step = self.norm_interval
        ok = isinstance(step, (int, float)) and not isinstance(step, bool)
        if not (ok and 0.0 < step <= 10.0):
            raise ValueError(f"norm_interval {self.norm_interval!r}; allowed: (0, 10] s")
        clear = self.free_run_clearance
        if clear is not None and not (
            isinstance(clear, (int, float)) and not isinstance(clear, bool) and 0.0 <= clear
        ):
            raise ValueError(f"free_run_clearance {clear!r}; allowed: None or a gap >= 0 m")
        # R_norm is sampled every norm interval of the horizon (at least at its end),
        # each sample in a penalty set charged for its share of the horizon. Per-agent
        # horizons are whole numbers of norm intervals, so that the samples of every agent
        # lie on one grid, each agent's up to its own horizon.
        samples = max(1, round(self.horizon / step))
        if self.horizon_distance is None:
            self._norm_times = [self.horizon * (j + 1) / samples for j in range(samples)]
        else:
            # At most ``horizon``: whole intervals rounded down (1e-9 for the division's
            # rounding), and at least ``shortest_horizon``, rounded up.
            samples = max(1, math.floor(self.horizon / step + 1e-9))
            self._norm_times = [step * (j + 1) for j in range(samples)]
            self.horizon = self._norm_times[-1]
        self._norm_share = self.horizon / samples if self.horizon_distance is None else step
        # The samples within the norm window, each with its share of the horizon; the
        # horizons themselves stay as they are.
        window = self.norm_window
        self._window_samples = None if window is None else max(1, math.floor(window / step + 1e-9))
        short = self.shortest_horizon
        self._fewest_steps = 1.0 if short is None else float(max(1, math.ceil(short / step - 1e-9)))
        self._norm_times_np = np.array(self._norm_times)
        self._norm_t = self._norm_times_np[:, None, None]  # (T, 1, 1)
        # A horizon longer than one env step times arrival, contact and near misses within
        # it (see the module docstring); per-agent horizons are always taken as long.
        self._long = self.horizon_distance is not None or self.horizon > self.config.dt
        self._terms: _ActionTerms | None = None

    @property
    def compiled_norm(self) -> bool:
        """Whether the compiled kernel (``agents/_norm_kernel.c``, built by the install
        where a C compiler is found) computes R_norm rather than numpy: the same values
        bit for bit, in a few microseconds instead of a few hundred."""
        return _norm_kernel is not None

    def compiled_norm_for(self, js: np.ndarray) -> bool:
        """Whether the compiled kernel computes R_norm of the joint states ``js``: where
        it is built, for C-ordered float64 arrays (:func:`_kernel_ready`)."""
        return _kernel_ready((js,))

    def horizons(self, vp: Array) -> Array:
        """Each agent's lookahead time (s) from its preferred speed ``vp`` (B, 1), numpy or
        torch: ``horizon_distance / vp`` in whole norm intervals, at least
        ``shortest_horizon`` (one interval by default), at most ``horizon``; ``horizon``
        itself when ``horizon_distance`` is None."""
        if self.horizon_distance is None:
            return self.horizon
        steps = self.horizon_distance / (vp * self.norm_interval)
        steps = np.rint(steps) if isinstance(steps, np.ndarray) else steps.round()
        return clip(steps, self._fewest_steps, float(len(self._norm_times))) * self.norm_interval

    def _sample_count(self, dt: Array) -> int:
        """How many of the norm sample times any agent of horizons ``dt`` reaches within
        the norm window."""
        if self.horizon_distance is None:
            count = len(self._norm_times)
        else:
            count = round(float(dt.max()) / self.norm_interval)
        return count if self._window_samples is None else min(count, self._window_samples)

    def step(
        self, js: Array, actions: Array | None = None, norm: bool = True
    ) -> tuple[Array, Array, Array, Array]:
        """Next joint states (B, A, D), rewards (B, A), discounts (B, A) and terminal
        flags (B, A) for joint states ``js`` (B, D) under unit-velocity ``actions`` (A, 2)
        (goal frame, units of v_pref; default: the env's candidate set). numpy in,
        numpy out; torch in, torch out. ``norm=False`` leaves R_norm out of the numpy
        rewards (see :meth:`norm_penalty`)."""
        if not isinstance(js, torch.Tensor):
            return self._step_numpy(js, self.actions_np if actions is None else actions, norm)
        return self._step_torch(js, self.actions.to(js.dtype) if actions is None else actions)

    def _step_torch(
        self, js: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`step` on torch tensors: differentiable, on any device."""
        cfg = self.config
        b, d = js.shape
        k = (d - EGO_DIM) // OTHER_DIM
        ego = js[:, None, :EGO_DIM]  # (B, 1, 6)
        nb = js[:, None, EGO_DIM:].reshape(b, 1, k, OTHER_DIM)  # (B, 1, K, 8)
        vp, dg, r = ego[..., VPREF], ego[..., DG], ego[..., R]
        dt = self.horizons(vp)  # a number, or (B, 1)
        # The horizon against (B, A, K) blocks.
        dt_k = dt[..., None] if isinstance(dt, torch.Tensor) else dt
        ux, uy = actions[:, 0] * vp, actions[:, 1] * vp  # (B, A) m/s in the old frame
        qx, qy = ux * dt, uy * dt
        full = 0.0 * ux  # (B, A) zeros, to broadcast (B, 1) columns
        new_ego, new_nb = self._blocks_torch(ego, nb, ux, uy, dt)
        nxt = torch.cat([new_ego, new_nb.reshape(b, ux.shape[1], k * OTHER_DIM)], -1)
        px, py, ovx, ovy = nb[..., PX], nb[..., PY], nb[..., OVX], nb[..., OVY]  # (B, 1, K)
        zk = 0.0 * new_nb[..., PX]  # (B, A, K) zeros

        frac = segment_fraction(full, full, qx, qy, dg + full, full)
        to_goal = ((qx * frac - dg) ** 2 + (qy * frac) ** 2) ** 0.5
        arrives = to_goal <= cfg.goal_tolerance
        # Over a horizon of several steps an arriving agent leaves where it enters the
        # goal tolerance: its gaps count until then (as in the numpy path).
        until: Any = dt_k
        if self._long:
            entry = disc_entry_fraction(full, full, qx, qy, dg + full, full, cfg.goal_tolerance)
            if bool(arrives.any()):
                until = torch.where(arrives, entry * dt, full + dt)[..., None]  # (B, A, 1)
        # Least surface gap over the step to every real neighbour (old frame).
        dist = min_distance_over_step(px, py, ovx - ux[..., None], ovy - uy[..., None], until)
        gap = torch.where(nb[..., BON] > 0.5, dist - nb[..., OR] - r[..., None], zk + np.inf)
        min_gap = gap.min(-1).values
        collided = min_gap < 0.0
        reached = arrives & ~collided
        close_for = dt
        if self._long and bool((min_gap < cfg.comfort_distance).any()):
            # A near miss lasts only part of a long horizon: charged for the whole of
            # it, the proximity penalty (-0.1 - (c - gap)/2 per penalty interval, -0.25 at
            # contact with the policies' c = 0.3 m) would reach -1.0 over 2 s and outweigh
            # a collision (-0.25), so the lookahead would prefer contact to a close pass.
            # Charge the time actually spent close.
            near = time_within(
                px,
                py,
                ovx - ux[..., None],
                ovy - uy[..., None],
                nb[..., OR] + r[..., None] + cfg.comfort_distance,
                until,
            )
            close_for = torch.where(nb[..., BON] > 0.5, near, zk).max(-1).values
        if self._long:
            # Over a horizon of several steps, arrival and collision are worth
            # gamma^(t v_pref) at the time t they happen: the faster way to the goal
            # wins, and where every action is predicted to collide, the latest contact.
            # The goal's reward comes on top of what the way there costs.
            reward = collision_reward(min_gap, False, cfg, close_for)
            reward = reward + reached * (cfg.reward_goal * self.gamma ** (entry * dt * vp))
        else:
            reward = collision_reward(min_gap, reached, cfg, close_for)
        if self._long and bool(collided.any()):
            contact = time_to_contact(
                px, py, ovx - ux[..., None], ovy - uy[..., None], nb[..., OR] + r[..., None], until
            )
            # Virtual slots: later than any contact of any horizon.
            contact = torch.where(nb[..., BON] > 0.5, contact, zk + self.horizon + 1.0)
            contact = contact.min(-1).values
            reward = reward * (1.0 + collided * (self.gamma ** (contact * vp) - 1.0))
        if cfg.norm != "none":
            per_agent = isinstance(dt, torch.Tensor)
            for t in self._norm_times[: self._sample_count(dt)]:
                at_ego, at_nb = (
                    (new_ego, new_nb)
                    if not per_agent and t == dt
                    else self._blocks_torch(ego, nb, ux, uy, t)
                )
                # Every penalty set lies within 4.5 m (eq. 6-8): skip when nobody can be.
                if bool((at_nb[..., DA] < NORM_REACH).any()):
                    idx = at_nb[..., DA].argmin(dim=-1)[..., None, None]
                    closest = at_nb.gather(-2, idx.expand(*idx.shape[:-1], OTHER_DIM))[..., 0, :]
                    charge = norm_reward(at_ego, closest, cfg, self._norm_share)
                    # Only the agents whose horizon reaches the sample pay it.
                    reward = reward + (charge * (t <= dt) if per_agent else charge)
        discount = self.gamma ** (dt * vp) + full
        return nxt, reward, discount, reached | collided

    def _blocks_torch(
        self, ego: torch.Tensor, nb: torch.Tensor, ux: torch.Tensor, uy: torch.Tensor, t: float
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The ego blocks (B, A, 6) and neighbour blocks (B, A, K, 8) predicted ``t`` s
        ahead, every action (velocity ``ux``, ``uy`` (B, A), old frame) held and the
        neighbours moving at their observed velocity, in the new goal frame."""
        vp, dg, r = ego[..., VPREF], ego[..., DG], ego[..., R]
        qx, qy = ux * t, uy * t
        gx, gy = dg - qx, -qy
        theta = torch.atan2(gy, gx)  # the new goal frame's angle in the old one
        c, s = torch.cos(theta), torch.sin(theta)
        moving = (ux * ux + uy * uy) > 1e-12
        heading = torch.where(moving, torch.atan2(uy, ux), ego[..., PSI] + 0.0 * ux)
        full = 0.0 * ux
        new_ego = torch.stack(
            [
                (gx * gx + gy * gy) ** 0.5,
                vp + full,
                c * ux + s * uy,
                c * uy - s * ux,
                wrap_angle(heading - theta),
                r + full,
            ],
            -1,
        )

        px, py, ovx, ovy = nb[..., PX], nb[..., PY], nb[..., OVX], nb[..., OVY]  # (B, 1, K)
        cc, ss, qxx, qyy = c[..., None], s[..., None], qx[..., None], qy[..., None]
        tk = t[..., None] if isinstance(t, torch.Tensor) else t
        rx, ry = px + ovx * tk - qxx, py + ovy * tk - qyy  # (B, A, K), old frame
        zk = 0.0 * rx
        new_nb = torch.stack(
            [
                cc * rx + ss * ry,
                cc * ry - ss * rx,
                cc * ovx + ss * ovy,
                cc * ovy - ss * ovx,
                nb[..., OR] + zk,
                (rx * rx + ry * ry) ** 0.5,
                wrap_angle(nb[..., PHI] - theta[..., None]),
                nb[..., BON] + zk,
            ],
            -1,
        )
        return new_ego, new_nb

    def _step_numpy(
        self, js: np.ndarray, actions: np.ndarray, norm: bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`step` for numpy input: the same quantities as the generic path (tests
        hold the two together) with the same floating-point operations, arranged for
        numpy's per-operation cost, which on a query's few hundred elements sets the
        time. Every quantity is a contiguous block, fields first: (B, A) per action,
        (K, B, A) per action and neighbour slot, so that element-wise operations meet
        operands of one shape or broadcast along a leading axis (several times cheaper
        than broadcasting along a trailing one or striding through interleaved fields);
        the blocks are interleaved into the joint-state layout once, at the end. The
        relative motion's quadratic is shared, and each term is computed only where it
        can occur."""
        terms = self._action_terms(actions)
        if _kernel_ready((js, terms.ax, terms.ay, terms.heading), (terms.moving,), kernel="step"):
            nxt, reward, discount, terminal = self._compiled_step(js, terms)
            if norm and self.config.norm != "none":
                vp = js[:, VPREF, None]
                reward = self._plus_norm(reward, js, terms, vp, None, self.horizons(vp))
            return nxt, reward, discount, terminal
        cfg = self.config
        b, d = js.shape
        k = (d - EGO_DIM) // OTHER_DIM
        na = actions.shape[0]
        vp, dg, r = js[:, VPREF, None], js[:, DG, None], js[:, R, None]  # (B, 1)
        dt = self.horizons(vp)  # a number, or (B, 1)
        ux, uy = terms.ax * vp, terms.ay * vp  # (B, A) m/s in the old frame
        qx, qy = ux * dt, uy * dt
        gx = dg - qx
        ego = np.empty((EGO_DIM, b, na))
        np.hypot(gx, qy, out=ego[DG])
        theta = np.arctan2(-qy, gx)  # the new goal frame's angle in the old one
        c, s = np.cos(theta), np.sin(theta)
        ego[VPREF], ego[R] = vp, r
        np.add(c * ux, s * uy, out=ego[VX])
        np.subtract(c * uy, s * ux, out=ego[VY])
        # A unit action's own heading; standing still keeps the agent's heading.
        ego[PSI] = wrap_angle(np.where(terms.moving, terms.heading, js[:, PSI, None]) - theta)

        old = js[:, EGO_DIM:].reshape(b, k, OTHER_DIM).transpose(2, 1, 0)[..., None]
        px, py, ovx, ovy = old[PX], old[PY], old[OVX], old[OVY]  # (K, B, 1)
        rx = (px + ovx * dt) - qx  # (K, B, A), old frame
        ry = (py + ovy * dt) - qy
        nb = np.empty((OTHER_DIM, k, b, na))
        np.add(c * rx, s * ry, out=nb[PX])
        np.subtract(c * ry, s * rx, out=nb[PY])
        np.add(c * ovx, s * ovy, out=nb[OVX])
        np.subtract(c * ovy, s * ovx, out=nb[OVY])
        nb[OR], nb[BON] = old[OR], old[BON]
        np.hypot(rx, ry, out=nb[DA])
        nb[PHI] = wrap_angle(old[PHI] - theta)
        nxt = np.empty((b, na, d))
        nxt[..., :EGO_DIM] = ego.transpose(1, 2, 0)
        nxt[..., EGO_DIM:].reshape(b, na, k, OTHER_DIM)[:] = nb.transpose(2, 3, 1, 0)

        reward, terminal = self._step_reward(qx, qy, dg, vp, r, old, ux, uy, terms.max_speed, dt)
        if norm and cfg.norm != "none":
            reward = self._plus_norm(reward, js, terms, vp, old, dt)
        discount = np.empty((b, na))
        discount[:] = self.gamma ** (dt * vp)
        return nxt, reward, discount, terminal

    def _plus_norm(
        self,
        reward: np.ndarray,
        js: np.ndarray,
        terms: _ActionTerms,
        vp: np.ndarray,
        old: np.ndarray | None,
        dt: Any,
    ) -> np.ndarray:
        """The step's rewards ``reward`` (B, A) plus R_norm over the horizons ``dt``."""
        heading = np.where(terms.moving, terms.heading, js[:, PSI, None])
        ux, uy = terms.ax * vp, terms.ay * vp
        penalty = self._norm_over_horizon(heading, ux, uy, js[:, DG, None], old, dt, js)
        return reward if penalty is None else reward + penalty

    def compiled_step_for(self, js: np.ndarray) -> bool:
        """Whether the compiled kernel (``agents/_step_kernel.c``) computes the step and
        the free runs of the joint states ``js``: where it is built, for C-ordered float64
        arrays (:func:`_kernel_ready`); the same values as the numpy path, at a few
        microseconds instead of a few hundred."""
        return _kernel_ready((js,), kernel="step")

    def _horizon_args(self) -> tuple[float, float, float, float, float]:
        """What the compiled kernels need to derive each agent's horizon as
        :meth:`horizons` does: the horizon, the lookahead distance (0 for none), the norm
        interval, and the fewest and most intervals."""
        distance = 0.0 if self.horizon_distance is None else float(self.horizon_distance)
        return (
            float(self.horizon),
            distance,
            float(self.norm_interval),
            self._fewest_steps,
            float(len(self._norm_times)),
        )

    def _compiled_step(
        self, js: np.ndarray, terms: _ActionTerms
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_step_numpy` without R_norm, by the compiled kernel."""
        cfg = self.config
        b, d = js.shape
        na = terms.ax.shape[0]
        nxt = np.empty((b, na, d))
        reward, discount = np.empty((b, na)), np.empty((b, na))
        terminal = np.empty((b, na), dtype=bool)
        per_agent = self.horizon_distance is not None
        _step_kernel.step(
            js,
            terms.ax,
            terms.ay,
            terms.heading,
            terms.moving,
            nxt,
            reward,
            discount,
            terminal,
            (b, na, (d - EGO_DIM) // OTHER_DIM, d, EGO_DIM, OTHER_DIM),
            _STEP_EGO_FIELDS,
            _STEP_NB_FIELDS,
            (per_agent, self._long, cfg.proximity_penalty == "monotone"),
            (
                *self._horizon_args(),
                float(terms.max_speed),
                float(cfg.goal_tolerance),
                cfg.goal_tolerance + 1e-9,
                float(cfg.comfort_distance),
                float(cfg.penalty_interval),
                float(cfg.reward_goal),
                float(cfg.reward_collision),
                float(self.gamma),
                REST_SPEED_SQ,
                math.pi,
                TWO_PI,
            ),
        )
        return nxt, reward, discount, terminal

    def _step_reward(
        self,
        qx: np.ndarray,
        qy: np.ndarray,
        dg: np.ndarray,
        vp: np.ndarray,
        r: np.ndarray,
        old: np.ndarray,
        ux: np.ndarray,
        uy: np.ndarray,
        max_speed: float,
        dt: Any,
    ) -> tuple[np.ndarray, np.ndarray]:
        """R_col of every action (B, A) and whether it ends the episode, from the step
        ``q`` (B, A) over the horizons ``dt`` (a number or (B, 1)) and the neighbours'
        blocks ``old`` (8, K, B, 1), fields first."""
        cfg = self.config
        px, py, ovx, ovy = old[PX], old[PY], old[OVX], old[OVY]
        # Least surface gap over the step to every real neighbour (old frame), w the
        # neighbour's velocity relative to the agent; the relative motion's quadratic
        # serves the contact and proximity times below too.
        wx, wy = ovx - ux, ovy - uy  # (K, B, A)
        motion = relative_motion(px, py, wx, wy)
        reach = old[OR] + r  # (K, B, 1)
        real = old[BON] > 0.5
        # With every slot real (in a crowd), masking out virtual slots is the identity.
        every = bool(real.all())
        arrives, frac = self._arrival(qx, qy, dg, vp, max_speed, dt)
        # Over a horizon of several steps, an agent that arrives leaves the scene where it
        # enters the goal tolerance: the gaps, near misses and contacts of its step count
        # until then, as the env's steps would count them.
        until: Any = dt
        if self._long and arrives is not None and bool(arrives.any()):
            until = np.where(arrives, frac * dt, dt)
        dist = min_distance_over_step(px, py, wx, wy, until, motion)
        # A virtual slot's reach of -inf makes its gap +inf, out of every minimum.
        min_gap = fold(np.minimum, dist - (reach if every else np.where(real, reach, -np.inf)))
        collided = min_gap < 0.0
        reached = np.zeros(min_gap.shape, dtype=bool) if arrives is None else arrives & ~collided
        any_close = bool((min_gap < cfg.comfort_distance).any())
        any_reached = arrives is not None and bool(reached.any())
        close_for: Any = dt
        if self._long and any_close:
            near = time_within(px, py, wx, wy, reach + cfg.comfort_distance, until, motion)
            close_for = fold(np.maximum, near if every else np.where(real, near, 0.0))
        if self._long:
            # The goal's reward, worth gamma^(t v_pref) at the time t of arrival, comes on
            # top of what the way there costs: a pass within the comfort distance on the
            # way to the goal pays its penalty as the env's steps before arrival would.
            reward = (
                collision_reward(min_gap, False, cfg, close_for)
                if any_close
                else np.zeros(min_gap.shape)
            )
            if any_reached:
                reward = reward + reached * (cfg.reward_goal * self.gamma ** (frac * dt * vp))
        elif any_close or any_reached:
            reward = collision_reward(min_gap, reached, cfg, close_for)
        else:
            reward = np.zeros(min_gap.shape)
        # A collision is a near miss too: without one, no action collides.
        if self._long and any_close and bool(collided.any()):
            contact = time_to_contact(px, py, wx, wy, reach, until, motion)
            contact = fold(np.minimum, contact if every else np.where(real, contact, dt + 1.0))
            reward = reward * (1.0 + collided * (self.gamma ** (contact * vp) - 1.0))
        return reward, reached | collided

    def collisions(self, js: np.ndarray, within: float) -> np.ndarray:
        """(B, A) whether each candidate action of the joint states ``js`` (B, D, numpy)
        meets a real neighbour within ``within`` seconds of its horizon, the neighbours
        held at their velocity, before its step arrives at the goal (as :meth:`step`
        judges contact and arrival)."""
        terms = self._action_terms(self.actions_np)
        vp, dg, r = js[:, VPREF, None], js[:, DG, None], js[:, R, None]
        dt = self.horizons(vp)
        # The step's own arithmetic (_step_numpy), so that arrival is judged as there.
        ux, uy = terms.ax * vp, terms.ay * vp
        arrives, frac = self._arrival(ux * dt, uy * dt, dg, vp, terms.max_speed, dt)
        b, k = js.shape[0], (js.shape[1] - EGO_DIM) // OTHER_DIM
        old = js[:, EGO_DIM:].reshape(b, k, OTHER_DIM).transpose(2, 1, 0)[..., None]
        wx, wy = old[OVX] - ux, old[OVY] - uy  # (K, B, A)
        until = np.minimum(dt, within) + np.zeros_like(ux)
        # As _step_reward: only over a horizon of several steps does arrival end it.
        if arrives is not None and self._long:
            until = np.where(arrives, np.minimum(frac * dt, until), until)
        contact = time_to_contact(old[PX], old[PY], wx, wy, old[OR] + r, until)
        return ((contact <= until) & (old[BON] > 0.5)).any(axis=0)

    def norm_possible(self, js: np.ndarray) -> np.ndarray:
        """(B,) whether R_norm may be nonzero for some candidate action of joint state
        ``js[i]`` (numpy); where False it is zero for every action, bit for bit as
        :meth:`norm_penalty` computes it, at a few array operations instead of a few
        dozen. The sets of eq. 6-8 need a real closest neighbour and an agent farther
        than ``GOAL_MARGIN`` from its goal. On the states agent 0 meets in the rollouts
        of ``benchmarks/policy_speed.py``, 48 % are settled so (209 of 435, nearly all
        within 3 m of the goal)."""
        if self.config.norm == "none":
            return np.zeros(js.shape[0], dtype=bool)
        k = (js.shape[1] - EGO_DIM) // OTHER_DIM
        possible = (js[:, EGO_DIM + BON :: OTHER_DIM][:, :k] > 0.5).any(axis=1)
        near = possible & (js[:, DG] < GOAL_MARGIN - 1e-9)
        if bool(near.any()):
            # Only agents already within the margin need their actions' reach.
            terms = self._action_terms(self.actions_np)
            vp, dg = js[near, VPREF, None], js[near, DG, None]
            ux, uy = terms.ax * vp, terms.ay * vp
            possible[near] = self._may_leave_goal_margin(dg, ux, uy, self.horizons(vp))[:, 0]
        return possible

    def _may_leave_goal_margin(
        self, dg: np.ndarray, ux: np.ndarray, uy: np.ndarray, dt: Any
    ) -> np.ndarray:
        """(B, 1) whether an agent at ``dg`` (B, 1) under some action of velocities
        ``ux``, ``uy`` (B, A) can be farther than ``GOAL_MARGIN`` from its goal at a
        norm sample time within horizons ``dt``. Its distance to the goal is convex in
        time along a held velocity, so over the samples it is at most the larger of d_g
        and the distance at the last sample time; the margin covers the rounding."""
        far = dg >= GOAL_MARGIN - 1e-9
        if bool(far.all()):
            return far
        t = self._norm_times[self._sample_count(dt) - 1]
        last = np.hypot(dg - ux * t, uy * t).max(axis=1, keepdims=True)
        return far | (last >= GOAL_MARGIN - 1e-9)

    def norm_penalty(
        self, js: np.ndarray, rows: np.ndarray | None = None, acts: np.ndarray | None = None
    ) -> np.ndarray:
        """R_norm over the horizon (numpy): of every candidate action of every joint
        state (B, A), or of the env's candidate ``acts[i]`` in state ``js[rows[i]]`` (N,).
        The same values, bit for bit, as those :meth:`step` adds to its rewards."""
        if self.config.norm == "none":
            return np.zeros(js.shape[0] if rows is None else (len(rows),))
        terms = self._action_terms(self.actions_np)
        if rows is None and self.compiled_norm_for(js):
            return self._compiled_penalties(js, terms)
        if rows is None:
            ax, ay, heading, moving = terms.ax, terms.ay, terms.heading, terms.moving
        else:
            # Each (state, action) pair is a state of its own with one action.
            js = js[rows]
            ax, ay = terms.ax[acts][:, None], terms.ay[acts][:, None]
            heading, moving = terms.heading[acts][:, None], terms.moving[acts][:, None]
        vp = js[:, VPREF, None]
        ux, uy = ax * vp, ay * vp
        heading = np.where(moving, heading, js[:, PSI, None])
        dt = self.horizons(vp)
        penalty = self._norm_over_horizon(heading, ux, uy, js[:, DG, None], None, dt, js)
        if penalty is None:
            penalty = np.zeros(ux.shape)
        return penalty if rows is None else penalty[:, 0]

    def _norm_over_horizon(
        self,
        heading: np.ndarray,
        ux: np.ndarray,
        uy: np.ndarray,
        dg: np.ndarray,
        old: np.ndarray | None,
        dt: Any,
        js: np.ndarray,
    ) -> np.ndarray | None:
        """R_norm of every action (B, A) over the horizons ``dt`` (a number or (B, 1)),
        from each action's heading (standing still keeps the agent's) and velocity
        (B, A), d_g (B, 1) and the neighbours' blocks ``old`` (8, K, B, 1), fields first,
        of the joint states ``js`` (B, D) (None: taken from ``js`` where needed):
        at each sample time t within the agent's horizon the
        joint state with the closest neighbour is predicted (action held, neighbours at
        their observed velocity, the goal frame of time t) and tested against the
        penalty sets; each sample in a set pays q_n for its share of the horizon. None
        when no neighbour comes within reach of a set.

        Judged at the end of the horizon only, a pass on the wrong side that is over
        within the horizon would cost nothing, and one that is just beginning would
        cost the whole horizon's penalty. All sample times go through each array
        operation at once (a leading axis), and only the closest neighbour's block is
        rotated into the new frame. Where the compiled kernel is built, it does the same
        arithmetic element by element (:meth:`_compiled_norm_penalty`)."""
        if self.compiled_norm_for(js):
            return self._compiled_norm_penalty(heading, ux, uy, dt, js)
        if old is None:
            b, k = js.shape[0], (js.shape[1] - EGO_DIM) // OTHER_DIM
            old = js[:, EGO_DIM:].reshape(b, k, OTHER_DIM).transpose(2, 1, 0)[..., None]
        cfg, t = self.config, self._norm_t[: self._sample_count(dt)]  # (T, 1, 1)
        live = self._may_leave_goal_margin(dg, ux, uy, dt) & (old[BON] > 0.5).any(axis=0)
        if not bool(live.any()):
            return None
        if old.shape[1] > _FEW_SLOTS:
            speed = math.sqrt(float((ux * ux + uy * uy).max()))
            # Only slots that can come within reach of a set over the horizon matter:
            # the closest neighbour, if beyond reach, is in no set, whoever it is.
            reach = NORM_REACH + self.horizon * (speed + float(np.hypot(old[OVX], old[OVY]).max()))
            slots = (old[DA][..., 0] < reach).any(axis=1)
            if not bool(slots.any()):
                return None
            if not bool(slots.all()):
                old = old[:, slots]
        qx, qy = ux * t, uy * t  # (T, B, A)
        k, b = old.shape[1], ux.shape[0]
        shape = qx.shape
        # Relative positions (old frame) and squared distances in one block, so that one
        # gather picks all three for the closest neighbour.
        rel = np.empty((3, k, *shape))
        np.subtract(old[PX][:, None] + old[OVX][:, None] * t, qx, out=rel[0])  # (K, T, B, A)
        np.subtract(old[PY][:, None] + old[OVY][:, None] * t, qy, out=rel[1])
        np.add(rel[0] * rel[0], rel[1] * rel[1], out=rel[2])
        if not bool((rel[2] < NORM_REACH**2).any()):
            return None
        # The closest neighbour at each time, by linear index into the flattened blocks.
        n = qx.size
        pick = rel[2].reshape(k, n).argmin(axis=0)
        rxc, ryc, da2 = np.take(rel.reshape(3, k * n), pick * n + self._range(n), axis=1)
        slot = (pick.reshape(shape) * b + self._range(b)[:, None]).ravel()  # slot * B + row
        held = old[_HELD_FIELDS, :, :, 0].reshape(len(_HELD_FIELDS), k * b)
        cvx, cvy, cphi, cbon = np.take(held, slot, axis=1).reshape(-1, *shape)
        rxc, ryc = rxc.reshape(shape), ryc.reshape(shape)
        # Positions and velocities in the goal frame of time t, whose x-axis points from
        # the predicted position to the goal; the heading difference phi~ - psi is the
        # same in every frame.
        gx = dg - qx
        dgt = np.hypot(gx, qy)
        # cos and sin of the frame's angle; at the goal itself atan2's angle 0.
        at_goal = dgt == 0.0
        c = np.divide(gx, dgt, out=np.ones(shape), where=~at_goal)
        s = np.divide(-qy, dgt, out=np.zeros(shape), where=~at_goal)
        wx, wy = cvx - ux, cvy - uy  # the neighbour's velocity relative to the agent's
        sets = violations_of(
            dgt,
            0.0,
            0.0,
            c * rxc + s * ryc,
            c * ryc - s * rxc,
            c * wx + s * wy,
            c * wy - s * wx,
            np.sqrt(da2).reshape(shape),
            wrap_angle(cphi - heading),
            cbon,
            SIDES[cfg.norm],
            speeds=(ux * ux + uy * uy, cvx * cvx + cvy * cvy),
        )
        inside = sets["passing"] | sets["overtaking"] | sets["crossing"]
        if self.horizon_distance is not None:
            inside &= t <= dt  # each agent's samples up to its own horizon
        return inside.sum(axis=0) * norm_charge(cfg, self._norm_share)

    def _compiled_norm_penalty(
        self, heading: np.ndarray, ux: np.ndarray, uy: np.ndarray, dt: Any, js: np.ndarray
    ) -> np.ndarray | None:
        """:meth:`_norm_over_horizon` by the compiled kernel (``agents/_norm_kernel.c``),
        which counts each action's norm samples in a penalty set as the numpy path
        does, bit for bit; None where there are none."""
        b, na = ux.shape
        k = (js.shape[1] - EGO_DIM) // OTHER_DIM
        per_agent = self.horizon_distance is not None
        samples = self._sample_count(dt)
        out = np.empty((b, na))
        side = SIDES[self.config.norm]
        total = _norm_kernel.counts(
            js,
            np.ascontiguousarray(heading, dtype=np.float64),
            np.ascontiguousarray(ux, dtype=np.float64),
            np.ascontiguousarray(uy, dtype=np.float64),
            self._norm_times_np[:samples],
            np.ascontiguousarray(dt, dtype=np.float64).ravel() if per_agent else _NO_DT,
            out,
            (b, na, k, samples, js.shape[1], EGO_DIM, OTHER_DIM),
            _KERNEL_FIELDS,
            side,
            per_agent,
            k > _FEW_SLOTS,
            float(self.horizon),
            _KERNEL_CONSTANTS[side],
        )
        return out * norm_charge(self.config, self._norm_share) if total else None

    def _compiled_penalties(self, js: np.ndarray, terms: _ActionTerms) -> np.ndarray:
        """:meth:`norm_penalty` of every candidate action by the compiled kernel, which
        also derives each action's velocity, heading and horizon as the numpy path
        does: the same values, bit for bit."""
        b, na = js.shape[0], terms.ax.shape[0]
        k = (js.shape[1] - EGO_DIM) // OTHER_DIM
        out = np.empty((b, na))
        side = SIDES[self.config.norm]
        per_agent = self.horizon_distance is not None
        _norm_kernel.penalties(
            js,
            terms.ax,
            terms.ay,
            terms.heading,
            terms.moving,
            self._norm_times_np,
            out,
            (b, na, k, js.shape[1], EGO_DIM, OTHER_DIM, VPREF, PSI),
            _KERNEL_FIELDS,
            side,
            per_agent,
            k > _FEW_SLOTS,
            (*self._horizon_args(), float(self._window_samples or 0)),
            norm_charge(self.config, self._norm_share),
            _KERNEL_CONSTANTS[side],
        )
        return out

    def _range(self, n: int) -> np.ndarray:
        """np.arange(n), cached."""
        if n not in self._ranges:
            self._ranges[n] = np.arange(n)
        return self._ranges[n]

    def _arrival(
        self,
        qx: np.ndarray,
        qy: np.ndarray,
        dg: np.ndarray,
        vp: np.ndarray,
        max_speed: float,
        dt: Any,
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Whether each step (B, A) comes within the goal tolerance, as the world judges
        arrival (the point of the step nearest the goal), and the fraction of the step at
        which the tolerance disc is entered; (None, None) when no state is near enough its
        goal for any action to arrive (the common case, at a few array operations instead
        of a dozen). A step that collides first does not arrive (the caller's test).

        Arrival is timed at the disc's edge, as the values beyond the horizon are (the
        env pays +1 in the step that enters it; :meth:`free_run_values`). Timed at the
        point nearest the goal instead, a step aimed past the goal would pass that point
        sooner than a straight one and win: a lone agent veered off in its last metre
        and lost 0.05 s at 1 m/s, 0.13 s at 0.34 m/s."""
        # No point of a step of length <= max_speed * vp * dt comes nearer the goal than
        # dg - max_speed * vp * dt; the margin covers the rounding of these bounds.
        if bool((dg - vp * (max_speed * dt) > self.config.goal_tolerance + 1e-9).all()):
            return None, None
        frac = segment_fraction(0.0, 0.0, qx, qy, dg, 0.0)
        tol = self.config.goal_tolerance
        arrives = np.hypot(qx * frac - dg, qy * frac) <= tol
        return arrives, disc_entry_fraction(0.0, 0.0, qx, qy, dg, 0.0, tol)

    def _action_terms(self, actions: np.ndarray) -> _ActionTerms:
        """Per-action constants of a candidate set; cached for the env's own set."""
        if actions is self.actions_np:
            if self._terms is None:
                self._terms = _ActionTerms.of(actions)
            return self._terms
        return _ActionTerms.of(actions)

    def free_run_values(self, nxt: Array) -> tuple[Array, Array] | None:
        """Where the value of a joint state is known without the network: (mask, values)
        over joint states ``nxt`` (..., D), numpy or torch, or None when the option is off.

        Holonomic agents may take any velocity at once, so an agent whose straight run to
        the goal at preferred speed meets nobody reaches it in d_g / v_pref, and no way is
        worth more than that run: gamma^(max(d_g - goal tolerance, 0)), arriving within
        the tolerance as the world judges arrival, with no penalty on the way. The run is
        taken as meeting nobody when its least surface gap to every real neighbour, held
        at the observed velocity (the lookahead's model of the others), is at least
        ``free_run_clearance``, and, under a norm, it meets no neighbour in a penalty set
        of eq. 6-8 on the way (:func:`crowdnav_gym.norms.straight_run_meets_sets`): a run
        clear of contact may still cross within the 2 m of the crossing set or pass on
        the wrong side (with a 1 m gap alone, SA-CADRL(rh) crossed right-handed in 73 %
        of Table 1's 2-agent trajectories instead of 79 %). Before that test, a run
        under a norm had to keep its centre NORM_REACH (4.5 m) from every neighbour while
        farther than 3 m from the goal, which left twice as many next states to the
        network (6,670 against 3,365 of the 17,202 that the rollout states of
        ``benchmarks/policy_speed.py`` lead to, SA-CADRL(rh)).
        Where it holds, the network's estimate is only noise on that value: a lone agent
        with the then-shipped SA-CADRL(rh) weights lost 0.27 s on average on 80 straight runs
        (0.66 s for v_pref < 0.6 m/s, holding a heading 15 degrees off its goal, worth
        0.003 more to the network), and 0.06 s with the run's value (nothing once arrival was
        timed at the goal tolerance, :meth:`_arrival`)."""
        if self.free_run_clearance is None:
            return None
        k = (nxt.shape[-1] - EGO_DIM) // OTHER_DIM
        if _kernel_ready((nxt,), kernel="step") and (
            self.config.norm == "none" or _kernel_ready((nxt,))
        ):
            return self._compiled_free_runs(nxt, k)
        nb = nxt[..., EGO_DIM:].reshape(*nxt.shape[:-1], k, OTHER_DIM)
        dg, vp, r = nxt[..., DG, None], nxt[..., VPREF, None], nxt[..., R, None]
        run = clip(dg - self.config.goal_tolerance, 0.0, None)
        # The centre distance each real neighbour must keep.
        reach = self.free_run_clearance + nb[..., OR] + r
        virtual = nb[..., BON] <= 0.5
        values = self.value_bound(nxt)
        # A run that starts too near a neighbour is not free: in a query among neighbours
        # that is every row, and this settles it before the run's geometry.
        starts_clear = ((nb[..., DA] >= reach) | virtual).all(-1)
        if not bool(starts_clear.any()):
            return starts_clear, values
        # Relative to the agent running along +x at v_pref for run / v_pref seconds: the
        # closest approach at t = -(p . w) / |w|^2, within the run.
        px, py, wy = nb[..., PX], nb[..., PY], nb[..., OVY]
        wx = nb[..., OVX] - vp
        t = clip(-(px * wx + py * wy) / clip(wx * wx + wy * wy, 1e-18, None), 0.0, None)
        t = (np.minimum if isinstance(t, np.ndarray) else torch.minimum)(t, run / vp)
        x, y = px + wx * t, py + wy * t
        dist = (x * x + y * y) ** 0.5
        clear = ((dist >= reach) | virtual).all(-1)
        if self.config.norm == "none":
            return clear, values
        if _kernel_ready((nxt, dist), (clear,)):
            # The same test in C, row by row (agents/_norm_kernel.c).
            side = SIDES[self.config.norm]
            _norm_kernel.free_runs_meet_sets(
                nxt,
                dist,
                clear,
                (clear.size, dist.shape[-1], nxt.shape[-1], EGO_DIM, OTHER_DIM),
                _FREE_RUN_FIELDS,
                side,
                REST_SPEED_SQ,
                _KERNEL_CONSTANTS[side],
            )
            return clear, values
        # Nor may R_norm fire on the way. Only a neighbour that comes within NORM_REACH
        # of a clear run can be in a set, and only a real one while the agent is farther
        # than GOAL_MARGIN from its goal; the exact test runs on those alone.
        near = clear[..., None] & (dist < NORM_REACH) & ~virtual & (dg > GOAL_MARGIN)
        if not bool(near.any()):
            return clear, values
        o, per_slot = nb[near], 0.0 * px
        meets = straight_run_meets_sets(
            (dg + per_slot)[near],
            (vp + per_slot)[near],
            o[:, PX],
            o[:, PY],
            o[:, OVX],
            o[:, OVY],
            o[:, PHI],
            o[:, BON],
            SIDES[self.config.norm],
        )
        hit = near & False  # all False, numpy or torch alike
        hit[near] = meets
        return clear & ~hit.any(-1), values

    def _compiled_free_runs(self, nxt: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`free_run_values` by the compiled kernels (``agents/_step_kernel.c``, and
        ``agents/_norm_kernel.c`` for the norm's test)."""
        lead, d = nxt.shape[:-1], nxt.shape[-1]
        n = math.prod(lead)
        clear, values = np.empty(lead, dtype=bool), np.empty(lead)
        dist = np.empty((*lead, k))
        started = _step_kernel.free_runs(
            nxt,
            clear,
            values,
            dist,
            (n, k, d, EGO_DIM, OTHER_DIM),
            _CLEAR_FIELDS,
            (
                float(self.config.goal_tolerance),
                float(self.free_run_clearance),
                float(self.gamma),
            ),
        )
        if started and self.config.norm != "none":
            side = SIDES[self.config.norm]
            _norm_kernel.free_runs_meet_sets(
                nxt,
                dist,
                clear,
                (n, k, d, EGO_DIM, OTHER_DIM),
                _FREE_RUN_FIELDS,
                side,
                REST_SPEED_SQ,
                _KERNEL_CONSTANTS[side],
            )
        return clear, values

    def _compiled_scores(
        self,
        value_fn: Any,
        nxt: np.ndarray,
        reward: np.ndarray,
        discount: np.ndarray,
        terminal: np.ndarray,
        free: tuple[np.ndarray, np.ndarray],
    ) -> np.ndarray:
        """:meth:`action_values`' scores before R_norm, with the selection of the states
        the network values and the sum around its estimates done by the compiled kernel:
        the same values as numpy's."""
        n, d = terminal.size, nxt.shape[-1]
        rows, index = np.empty((n, d), dtype=np.float32), np.empty(n, dtype=np.int64)
        m = _step_kernel.asked(nxt, terminal, free[0], rows, index, (n, d))
        est = value_fn(rows[:m]) if m else _NO_ESTIMATES
        q = np.empty(terminal.shape)
        # float32 estimates widen exactly, as numpy's minimum with the float64 bound does.
        est = np.ascontiguousarray(est, dtype=np.float64)
        _step_kernel.scores(reward, discount, terminal, free[1], index, est, q, m)
        return q

    def value_bound(self, nxt: Array) -> Array:
        """gamma^(max(d_g - goal tolerance, 0)) of joint states ``nxt`` (..., D), numpy or
        torch: what the straight run to the goal at preferred speed is worth, and an
        upper bound on the value of any state (eq. 2, V = E[sum gamma^(t v_pref) R_t]):
        the goal's reward of 1 comes no sooner than that run arrives, and every other
        reward is a penalty (R_col, R_norm <= 0).

        The networks' regression exceeds it for 1-8 % of the next states they score on
        2- and 4-agent test cases. Where every candidate is over its bound, the bound
        ranks them by how near they leave the goal, and the network's error no longer
        does: SA-CADRL(none) stood 3.6 s in a 2-agent crossing with nobody in its way,
        valuing standing 0.003 above walking on, both 0.03 above the bound."""
        run = clip(nxt[..., DG] - self.config.goal_tolerance, 0.0, None)
        return self.gamma**run

    def action_values(self, value_fn: Any, js: Array, norm: bool = True) -> Array:
        """R(s, u) + gamma^(horizon v_pref) V(s_next) for every candidate action: (B, A).

        ``value_fn`` maps next joint states (..., D) to values (...): a torch network
        for torch input, a numpy callable (:class:`agents.fast_inference.NumpyValueNet`)
        for numpy input, which is given the (N, D) states of the non-terminal actions.
        ``norm=False`` (numpy) leaves R_norm out: :meth:`norm_penalty` is the rest."""
        if isinstance(js, torch.Tensor):
            nxt, reward, discount, terminal = self.step(js)
            v = value_fn(nxt)
            free = self.free_run_values(nxt)
            if free is not None:
                v = torch.where(free[0], free[1].to(v.dtype), v)
            if self.bound_values:
                bound = free[1] if free is not None else self.value_bound(nxt)
                v = torch.minimum(v, bound.to(v.dtype))
            return reward + ~terminal * discount * v
        nxt, reward, discount, terminal = self.step(js, norm=False)
        free = self.free_run_values(nxt)
        if self.bound_values and free is not None and self.compiled_step_for(nxt):
            q = self._compiled_scores(value_fn, nxt, reward, discount, terminal, free)
            return q + self.norm_penalty(js) if norm and self.config.norm != "none" else q
        live = ~terminal
        # Only the states whose value is unknown go through the network: a terminal
        # action has no future value (in a crowded scene, a fifth of the rows collide or
        # arrive), and a free run has its own.
        ask = live if free is None else live & ~free[0]
        bound = free[1] if free is not None else None
        if self.bound_values and bound is None:
            bound = self.value_bound(nxt)
        if ask.all():
            v = value_fn(nxt.astype(np.float32)).astype(np.float64)
            if self.bound_values:
                v = np.minimum(v, bound)
        else:
            # The rows not asked are free runs, worth their bound, or terminal, whose
            # value does not count.
            v = np.zeros(live.shape) if bound is None else bound.copy()
            if ask.any():
                est = value_fn(nxt[ask].astype(np.float32))
                v[ask] = np.minimum(est, bound[ask]) if self.bound_values else est
        q = reward + live * discount * v
        return q + self.norm_penalty(js) if norm and self.config.norm != "none" else q
