"""The settings of :class:`agents.lookahead.Lookahead`, checked, and what every part of
the lookahead derives from them: the norm sample times, each agent's horizon and the
candidate actions' per-action terms."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from crowdnav_gym.actions import unit_actions
from crowdnav_gym.config import CrowdNavConfig, is_number
from crowdnav_gym.geometry import clip

#: Discount per metre travelled at preferred speed: 0.97 per 0.5 m, as the lab's public
#: SA-CADRL labels its values (gamma^(t * v_pref / 0.5) with gamma = 0.97).
GAMMA_PER_METRE = 0.97**2
#: Surface gap (m) that an agent's straight run to its goal must keep from every real
#: neighbour, held at its observed velocity, for the run's own value to stand in for the
#: network's (:meth:`agents.lookahead.Lookahead.free_run_values`): above the 0.3 m within
#: which the policies' lookahead charges the proximity penalty, with room for the others
#: to turn.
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
    """``value`` as a valid :attr:`agents.lookahead.Lookahead.norm_window` (None, or the
    Python number it stands for); a ``ValueError`` naming it otherwise.

    numpy numbers are taken (windows are often swept with ``np.arange``) and returned as
    Python values, which weight-file records can hold as JSON; bools are refused."""
    from crowdnav_gym.config import is_number, plain_value

    if value is not None and not (is_number(value) and 0.0 < value <= 10.0):
        raise ValueError(
            f"norm_window {value!r}; allowed: None or a number of seconds in (0, 10] "
            "(Python or numpy, not a bool)"
        )
    return plain_value(value)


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
class LookaheadBase:
    """The lookahead's settings; :class:`agents.lookahead.Lookahead` adds what it does
    with them."""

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

    if TYPE_CHECKING:
        # What the parts call of one another, and of the compiled glue in
        # :mod:`agents.lookahead`, declared for the type checker only.
        @staticmethod
        def _kernel_ready(
            floats: tuple[Any, ...], flags: tuple[Any, ...] = (), kernel: Any = "norm"
        ) -> bool: ...
        def compiled_norm_for(self, js: np.ndarray) -> bool: ...
        def _compiled_penalties(self, js: np.ndarray, terms: _ActionTerms) -> np.ndarray: ...
        def _compiled_norm_penalty(
            self, heading: np.ndarray, ux: np.ndarray, uy: np.ndarray, dt: Any, js: np.ndarray
        ) -> np.ndarray | None: ...
        def _compiled_free_runs(self, nxt: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]: ...
        def _compiled_run_sets(
            self, nxt: np.ndarray, dist: np.ndarray, clear: np.ndarray
        ) -> None: ...
        def _compiled_step(
            self, js: np.ndarray, terms: _ActionTerms
        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ...
        def _step_torch(
            self, js: torch.Tensor, actions: torch.Tensor
        ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]: ...
        def _plus_norm(
            self,
            reward: np.ndarray,
            js: np.ndarray,
            terms: _ActionTerms,
            vp: np.ndarray,
            old: np.ndarray | None,
            dt: Any,
        ) -> np.ndarray: ...

    def __post_init__(self) -> None:
        if self.horizon is None:
            self.horizon = self.config.dt
        if not (is_number(self.horizon) and 0.0 < self.horizon <= 10.0):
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
        # it (see :mod:`agents.lookahead`); per-agent horizons are always taken as long.
        self._long = self.horizon_distance is not None or self.horizon > self.config.dt
        self._terms: _ActionTerms | None = None

    @property
    def _horizon_s(self) -> float:
        """``horizon`` (s) as :meth:`__post_init__` resolved it (None: one env step)."""
        assert self.horizon is not None  # resolved in __post_init__
        return self.horizon

    @property
    def _norm_interval_s(self) -> float:
        """``norm_interval`` (s) as :meth:`__post_init__` resolved it (None: one env step)."""
        assert self.norm_interval is not None  # resolved in __post_init__
        return self.norm_interval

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
            count = round(float(dt.max()) / self._norm_interval_s)
        return count if self._window_samples is None else min(count, self._window_samples)

    def _action_terms(self, actions: np.ndarray) -> _ActionTerms:
        """Per-action constants of a candidate set; cached for the env's own set."""
        if actions is self.actions_np:
            if self._terms is None:
                self._terms = _ActionTerms.of(actions)
            return self._terms
        return _ActionTerms.of(actions)
