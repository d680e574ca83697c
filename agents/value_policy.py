"""Policies that act by one-step lookahead on a learned value network (eq. 3).

:class:`SACADRLPolicy` scores every candidate action with the symmetric multiagent
network (all neighbours at once); :class:`CADRLPolicy` scores it with the two-agent
CADRL network against each neighbour separately and keeps the worst (minimax), as CADRL
scales to n > 2 agents. Both act for any number of agents in one batched forward pass.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from agents import lookahead as lookahead_module
from agents.base import Policy
from agents.fast_inference import NumpyValueNet
from agents.lookahead import Lookahead
from agents.networks import CADRLValueNet, SymmetricValueNet, fresh_network
from crowdnav_gym.config import CrowdNavConfig, is_finite_number, is_integer
from crowdnav_gym.geometry import TWO_PI, clip, wrap_angle
from crowdnav_gym.joint_state import BON, DG, EGO_DIM, OTHER_DIM, OVX, OVY, PSI, VPREF, VX, VY

#: The greedy choice first computes R_norm for this many of each row's best actions
#: (:meth:`ValuePolicy._with_norm_where_it_counts`): numpy's per-operation cost makes a few cost
#: little more than one, and the best of several is seldom beaten by the rest, which
#: would take a second round.
FIRST_ROUND = 8
#: A contact the lookahead predicts within this time (s) is imminent
#: (``ValuePolicy._without_collisions``): beyond it, the others' constant velocity is too
#: crude a prediction to rule an action out by (over the whole horizon, a diff-drive
#: vehicle among ORCA agents met agents it had met nobody with before).
IMMINENT_CONTACT = 0.5
#: Lookahead distance of the value policies (m): each agent looks ahead for the time it
#: takes to travel this far at its preferred speed (:attr:`Lookahead.horizon_distance`),
#: within [``DEFAULT_SHORTEST_HORIZON``, ``DEFAULT_HORIZON``], so that candidate steps are
#: about equally long and equally discounted. A fixed 2 s horizon had a fast agent plan
#: 3.1-3.6 m straight runs, which in a tight pass left it creeping round the other at
#: 0.4 v_pref, and gave a slow agent 0.6 m steps whose values differ little. Measured
#: with the then-shipped weights on the gate sets (``test_set(400, n, 4037 + n, interacting,
#: 30 % symmetric)`` with reflections), extra time / 10th-percentile separation /
#: collisions / time-outs, fixed 2 s -> 2 m within [1.5, 4] s:
#: CADRL 2 agents 0.312 s / 0.261 m / 0.12 % / 0.12 % -> 0.301 / 0.285 / 0 / 0, 4 agents
#: 0.493 / 0.246 / 0.12 -> 0.457 / 0.258 / 0; SA-CADRL(none) 2 agents 0.304 / 0.264 /
#: 0.25 / 0 -> 0.289 / 0.285 / 0.38 / 0.12, 4 agents 0.473 / 0.254 / 0 -> 0.443 / 0.263 /
#: 0.50; SA-CADRL(lh) 2 agents 0.550 / 0.265 / 0.12 / 0.50 -> 0.512 / 0.283 / 0.12 /
#: 0.75, 4 agents 0.938 / 0.224 / 0.62 -> 0.890 / 0.231 / 0.50; SA-CADRL(rh) 2 agents
#: 0.614 / 0.258 / 0.12 / 0.12 -> 0.580 / 0.286 / 0.12 / 0.12, 4 agents 1.066 / 0.217 /
#: 0.38 -> 0.987 / 0.238 / 0.75 (no 4-agent time-outs either way); rh's right-handed
#: passing / crossing / overtaking at 2 agents 94 / 85 / 91 -> 90 / 80 / 83 %.
#: SA-CADRL(none) at 2 agents with 1.5 m (no floor): 0.311 s, 2.5 m: 0.300 s; 2 m within
#: [1.1, 2] s: 0.298 s, [1.1, 3] s: 0.292 s; one fixed horizon of 1 s: 0.427 s, 2.5 s:
#: 0.341 s, 3 s: 0.354 s.
DEFAULT_HORIZON_DISTANCE = 2.0
#: Shortest lookahead of the value policies (s), the horizon of agents faster than
#: 1.33 m/s. With no floor (1.1 s at 1.8 m/s) the gate sets' figures were within 0.015 s
#: and 0.01 m of these, but on a second draw of Table 1's 4-agent cases (``--seed
#: 3000``) CADRL, lh and rh collided in 15 of 1,200 trajectories, against 6 with the
#: floor and 5 with a fixed 2 s (at a 2 s floor, 4, with SA-CADRL(none)'s 2-agent gate
#: time back at 0.305 s).
DEFAULT_SHORTEST_HORIZON = 1.5
#: Longest lookahead of the value policies (s), the horizon of agents slower than
#: 0.5 m/s; with no lookahead distance, every agent's (see :mod:`agents.lookahead`).
DEFAULT_HORIZON = 4.0
#: Turning cost of the value policies: seconds of travel per radian of turn beyond
#: ``FREE_TURN``. With none, two candidate headings of nearly equal value can alternate
#: from one 0.1 s step to the next (3-4 % of the steps of our self-play turned by more
#: than 45 degrees), each agent's constant-velocity model of the others then fails, and
#: close encounters end in contact. Measured with SA-CADRL(rh) weights trained without
#: it, on interacting random cases (30 % symmetric) and their reflections: collisions
#: 9.2 % -> 0.8 % on 60 four-agent cases at 1 s/rad (2.5 % at 2 s/rad), 3.0 % -> 2.0 %
#: on 100 two-agent cases; extra time unchanged (0.89 s at 4 agents). The paper's eq. 3
#: has no such term; the lab's public CADRL code adds a smoothness cost to its choice.
DEFAULT_TURN_COST = 1.0
#: Turns up to this angle (rad) are free: one step of the candidate headings' grid
#: (15 degrees), so an agent may steer steadily, and only jumps across the grid pay (the
#: lab's smoothness cost has the same free band of pi/12).
FREE_TURN = math.pi / 12.0
#: Speed-change cost of the value policies: seconds of travel per v_pref of change in
#: speed beyond ``FREE_SPEED_CHANGE``. The turning cost leaves stopping and setting off
#: free, and without this two agents that each predict the other at its last velocity
#: can fall into a stop-and-go cycle, one agent stopping and starting on alternate
#: 0.1 s steps for seconds (a 2-agent circle case: 3.05 s extra time against ORCA's
#: 0.33 s). Measured with the then-shipped weights on the gate sets (``test_set(100, 2, 2019)``
#: and ``test_set(100, 4, 2031)``, interacting, 30 % symmetric, with reflections), extra
#: time / 10th-percentile separation / collisions, without -> with 1 s per v_pref:
#: SA-CADRL(none) 0.36 s / 0.223 m / 0 % -> 0.31 s / 0.224 m / 0 % at 2 agents, 0.49 s /
#: 0.068 m / 1.5 % -> 0.46 s / 0.084 m / 1.0 % at 4; SA-CADRL(rh) 0.83 s / 0.159 m /
#: 0.5 % -> 0.80 s / 0.170 m / 0.5 % and 1.02 s / 0.059 m / 5.0 % -> 1.06 s / 0.051 m /
#: 2.0 %; CADRL at 4 agents 0.55 s / 0.089 m / 1.0 % (and 1.0 % time-outs) -> 0.55 s /
#: 0.079 m / 0.5 % (none). At 0.5 s SA-CADRL(none) took 0.34 s at 2 agents, at 2 s 0.45 s.
#: On 400 four-agent cases (``test_set(400, 4, 4041)``, with reflections), collisions
#: without -> with: rh 2.4 -> 1.1 %, lh 2.1 -> 1.6 %, CADRL 1.6 -> 0.8 %, none 1.1 ->
#: 1.3 %; extra time -0.03 to +0.01 s; and on 400 two-agent cases (seed 4039) extra time
#: 0.324 -> 0.300 s (none), 0.367 -> 0.355 s (CADRL), collisions rh 2.0 -> 1.6 %,
#: CADRL 1.0 -> 0.6 %, lh 1.1 -> 1.2 %, none 1.0 -> 1.1 %.
DEFAULT_SPEED_COST = 1.0
#: Speed changes up to this (in units of v_pref) are free: one step of the candidate
#: speeds' grid (0.2 v_pref), so an agent may ease its speed step by step.
FREE_SPEED_CHANGE = 0.2
#: Comfort distance (m) within which a loaded value policy's lookahead charges the
#: proximity penalty: the env's reward, and so the training, uses 0.2 m (the paper's), but
#: the lookahead predicts the others at constant velocity, and a pass it plans at 0.2 m
#: ends closer when they turn. Weight files record it as their ``lookahead_reward``
#: (:func:`agents.load_policy`). 0.3 m is the widest at which the monotone penalty at
#: contact, -0.1 - c / 2, is no worse than the collision reward (-0.25), so that a near
#: miss never costs more than a collision. Measured with the then-shipped weights on the
#: 2-agent gate set (``test_set(100, 2, 2019, interacting, 30 % symmetric)`` with
#: reflections): 10th-percentile separation SA-CADRL(rh) 0.103 -> 0.159 m, (none)
#: 0.082 -> 0.155 m, CADRL 0.138 -> 0.180 m, at 0.03-0.05 s more extra time.
LOOKAHEAD_COMFORT_DISTANCE = 0.3


class ValuePolicy(Policy):
    """Greedy (or epsilon-greedy) in R(s, u) + gamma^(horizon v_pref) V(s_next).

    Each agent looks ahead ``horizon_distance / v_pref`` seconds, at least
    ``shortest_horizon`` and at most ``horizon`` (``horizon_distance=None``: ``horizon``
    for every agent); ``norm_window`` limits R_norm to the first seconds of the horizon
    (:attr:`Lookahead.norm_window`).

    With an ``action_mask`` (the env's ``info["action_mask"]`` among static obstacles),
    the greedy action is the best feasible one, as SA-CADRL chooses among the feasible
    directions on the paper's vehicle; exploration draws among feasible actions too.
    """

    supports_action_mask = True

    def __init__(
        self,
        net: torch.nn.Module,
        config: CrowdNavConfig | None = None,
        name: str = "value",
        horizon: float = DEFAULT_HORIZON,
        turn_cost: float = DEFAULT_TURN_COST,
        speed_cost: float = DEFAULT_SPEED_COST,
        horizon_distance: float | None = DEFAULT_HORIZON_DISTANCE,
        shortest_horizon: float | None = DEFAULT_SHORTEST_HORIZON,
        norm_window: float | None = None,
    ) -> None:
        super().__init__(config)
        _check_network(name, net)
        self.name = name
        # Through their setters: the constructor and a later assignment share one check.
        self.turn_cost = turn_cost
        self.speed_cost = speed_cost
        self.net = net
        self.horizon = horizon
        self.horizon_distance = horizon_distance
        self.shortest_horizon = shortest_horizon
        self.norm_window = norm_window
        self.lookahead = self._lookahead(self.config)
        # The turning cost's per-action terms: each candidate's heading in the goal frame
        # and whether it moves at all (stopping turns nothing).
        ua = self.lookahead.actions_np
        self._action_heading = np.arctan2(ua[:, 1], ua[:, 0])
        self._action_speed = np.hypot(ua[:, 0], ua[:, 1])  # in units of v_pref
        self._action_moves = (self._action_speed > 0.0).astype(np.float64)
        still = np.flatnonzero(self._action_speed == 0.0)
        self._stand = int(still[0]) if still.size else None
        self._rate_per_metre = -math.log(self.lookahead.gamma)
        self.epsilon = 0.0
        self.rng = np.random.default_rng(0)
        self.numpy_net = NumpyValueNet(net) if NumpyValueNet.supports(net) else None

    @property
    def turn_cost(self) -> float:
        """Seconds of travel charged per radian of turn beyond ``FREE_TURN`` (0: none);
        settable, checked as the constructor checks it."""
        return self._turn_cost

    @turn_cost.setter
    def turn_cost(self, value: float) -> None:
        # Unchecked, NaN made every score NaN (argmax: action 0 at every step) and a
        # negative cost rewarded sharp turns.
        self._turn_cost = _checked_cost(self.name, "turn_cost", value, "s/rad")

    @property
    def speed_cost(self) -> float:
        """Seconds of travel charged per v_pref of speed change beyond
        ``FREE_SPEED_CHANGE`` (0: none); settable, checked as the constructor checks it."""
        return self._speed_cost

    @speed_cost.setter
    def speed_cost(self, value: float) -> None:
        self._speed_cost = _checked_cost(
            self.name, "speed_cost", value, "s per v_pref of speed change"
        )

    def _lookahead(self, config: CrowdNavConfig) -> Lookahead:
        """A lookahead of this policy's horizons for ``config``."""
        return Lookahead(
            config,
            horizon=self.horizon,
            horizon_distance=self.horizon_distance,
            shortest_horizon=self.shortest_horizon,
            norm_window=self.norm_window,
        )

    def value_fn(self, like: Any) -> Callable[[Any], Any]:
        """The value network for inputs like ``like``: torch module for tensors, its
        numpy mirror for arrays (a torch call wrapped in numpy for other networks)."""
        if isinstance(like, torch.Tensor):
            return self.net
        if self.numpy_net is not None:
            return self.numpy_net

        def via_torch(x: np.ndarray) -> np.ndarray:
            with torch.inference_mode():
                return self.net(torch.from_numpy(x)).numpy()

        return via_torch

    def action_values(self, obs: Any) -> Any:
        """(B, A) scores of the candidate actions of joint states (B, D), or (A,) of one
        joint state (D,): the lookahead's R(s, u) + gamma^(horizon v_pref) V(s_next),
        less the smoothness cost, with standing still in a state it leaves as it is
        scored by what follows it (:meth:`_score_standing`). numpy (or any array-like)
        in, numpy out (fast path; checked and read as float64, as :meth:`act` reads
        observations, so its argmax is the choice :meth:`act` scores); torch in, torch
        out (differentiable; its shape checked)."""
        if isinstance(obs, torch.Tensor):
            d = self.config.obs_dim
            if obs.ndim not in (1, 2) or obs.shape[-1] != d:
                raise ValueError(
                    f"{self.name}: observation shape {tuple(obs.shape)}; allowed: ({d},) "
                    f"or (batch, {d})"
                )
            if obs.ndim == 1:
                return self.action_values(obs[None])[0]
            return self._score_standing(obs, self._scores(obs))
        js, single = self.check_observations(obs)
        q = self._score_standing(js, self._scores(js))
        return q[0] if single else q

    def _scores(self, obs: Any) -> Any:
        """:meth:`action_values` before :meth:`_score_standing`."""
        if isinstance(obs, torch.Tensor) or not self._adds_norm_last():
            return self._less_smoothness_cost(self.lookahead_values(obs), obs)
        return self._values_before_norm(obs) + self.lookahead.norm_penalty(obs)

    def _at_rest_among_resting(self, obs: Any) -> Any:
        """(B,) whether the agent and every real neighbour have zero observed velocity:
        then standing still leaves the joint state exactly as it is, since the
        lookahead holds the others at their observed velocity."""
        k = (obs.shape[-1] - EGO_DIM) // OTHER_DIM
        nb = obs[:, EGO_DIM:].reshape(obs.shape[0], k, OTHER_DIM)
        still = ((nb[..., OVX] == 0) & (nb[..., OVY] == 0)) | (nb[..., BON] <= 0.5)
        return (obs[:, VX] == 0) & (obs[:, VY] == 0) & still.all(-1)

    def _score_standing(self, obs: Any, q: Any) -> Any:
        """Scores ``q`` (B, A) with standing still rescored where it leaves the state as
        it is (:meth:`_at_rest_among_resting`): its next state is then the state
        itself, and what the agent can get from there is not the network's value of
        it but what acting from it is worth, the best score of the other candidates
        (-inf for infeasible ones). Standing is scored as its step's reward plus that
        best score discounted over its horizon, so it wins only where every way on is
        worth less than waiting; scored with the network's value, it can stay a hair
        above setting off, which pays the speed-change cost, step after step while
        nothing changes. Two SA-CADRL(rh) agents 2.3 m apart in a swap, each with its
        goal where the other stands, stood for good that way (2 of the 800 trajectories
        of the 2-agent gate set timed out)."""
        stand = self._stand
        if stand is None:
            return q
        static = self._at_rest_among_resting(obs)
        if not bool(static.any()):
            return q
        torch_in = isinstance(q, torch.Tensor)
        rows = torch.nonzero(static)[:, 0] if torch_in else np.flatnonzero(static)
        standing: np.ndarray | torch.Tensor = self.lookahead.actions_np[stand : stand + 1]
        if torch_in:
            standing = torch.as_tensor(standing, dtype=obs.dtype)
        _, reward, discount, _ = self.lookahead.step(obs[rows], standing)
        others = q[rows].clone() if torch_in else q[rows].copy()
        others[:, stand] = -math.inf
        best = others.max(dim=1).values if torch_in else others.max(axis=1)
        after = reward[:, 0] + discount[:, 0] * best
        if torch_in:
            after = after.to(q.dtype)
        # Where standing is the only feasible action it keeps its score, and where it
        # is not feasible (a mask's -inf) it stays so.
        xp: Any = torch if torch_in else np
        keep = xp.isinf(best) | xp.isneginf(q[rows, stand])
        out = q.clone() if torch_in else q.copy()
        out[rows, stand] = xp.where(keep, q[rows, stand], after)
        return out

    def _adds_norm_last(self) -> bool:
        """Whether R_norm is added to the action values as the last term (numpy):
        then the greedy choice needs it for few actions only."""
        return self.config.norm != "none" and type(self).lookahead_values is (
            ValuePolicy.lookahead_values
        )

    def _values_before_norm(self, obs: np.ndarray) -> np.ndarray:
        """:meth:`action_values` without R_norm (numpy), in the same arithmetic."""
        q = self.lookahead.action_values(self.value_fn(obs), obs, norm=False)
        return self._less_smoothness_cost(q, obs)

    def _less_smoothness_cost(self, q: Any, obs: Any) -> Any:
        if self.turn_cost == 0.0 and self.speed_cost == 0.0:
            return q
        return q - self.smoothness_cost(obs)

    def lookahead_values(self, obs: Any) -> Any:
        """R(s, u) + gamma^(horizon v_pref) V(s_next) for every candidate action (B, A)."""
        return self.lookahead.action_values(self.value_fn(obs), obs)

    def smoothness_cost(self, obs: Any) -> Any:
        """(B, A) :meth:`turning_cost` plus :meth:`speed_change_cost`, sharing their terms;
        by the compiled kernel (``agents/_step_kernel.c``) where it is built, with the same
        values."""
        if self.lookahead.compiled_step_for(obs):
            b, na = obs.shape[0], self._action_speed.shape[0]
            out = np.empty((b, na))
            lookahead_module.built(lookahead_module._step_kernel).smoothness_cost(
                obs,
                self._action_heading,
                self._action_moves,
                self._action_speed,
                out,
                (b, na, obs.shape[1]),
                (VX, VY, PSI, VPREF, DG),
                (
                    self.turn_cost,
                    self.speed_cost,
                    FREE_TURN,
                    FREE_SPEED_CHANGE,
                    self._rate_per_metre,
                    float(self.lookahead.gamma),
                    math.pi,
                    TWO_PI,
                ),
            )
            return out
        now = self._speed_now(obs)
        seconds = 0.0
        if self.turn_cost != 0.0:
            seconds = self.turn_cost * self._turn_beyond_free(obs, now)
        if self.speed_cost != 0.0:
            seconds = seconds + self.speed_cost * self._speed_change_beyond_free(obs, now)
        return seconds * self._value_per_second(obs)[:, None]

    def turning_cost(self, obs: Any) -> Any:
        """(B, A) cost of turning from the current heading to each candidate's.

        ``turn_cost`` seconds of travel per radian of turn beyond ``FREE_TURN``, valued
        at the rate the discounted goal value gamma^(d_g) falls per second at preferred
        speed, -ln(gamma) v_pref gamma^(d_g); nothing for an agent at rest or for
        stopping.
        """
        turn = self._turn_beyond_free(obs, self._speed_now(obs))
        return self.turn_cost * turn * self._value_per_second(obs)[:, None]

    def speed_change_cost(self, obs: Any) -> Any:
        """(B, A) cost of changing from the current speed to each candidate's.

        ``speed_cost`` seconds of travel per v_pref of change beyond
        ``FREE_SPEED_CHANGE``, valued as the turning cost is; stopping from full speed
        and setting off again each pay it."""
        change = self._speed_change_beyond_free(obs, self._speed_now(obs))
        return self.speed_cost * change * self._value_per_second(obs)[:, None]

    @staticmethod
    def _speed_now(obs: Any) -> Any:
        """(B,) each agent's current speed (m/s)."""
        hypot = torch.hypot if isinstance(obs, torch.Tensor) else np.hypot
        return hypot(obs[:, VX], obs[:, VY])

    def _turn_beyond_free(self, obs: Any, now: Any) -> Any:
        """(B, A) radians of turn beyond ``FREE_TURN`` to each moving candidate, for a
        moving agent."""
        heading, moves = self._action_heading, self._action_moves
        if isinstance(obs, torch.Tensor):
            heading = torch.as_tensor(heading, dtype=obs.dtype)
            moves = torch.as_tensor(moves, dtype=obs.dtype)
        turn = clip(abs(wrap_angle(heading - obs[:, PSI, None])), FREE_TURN, None) - FREE_TURN
        return turn * moves * (now > 1e-3)[:, None]

    def _speed_change_beyond_free(self, obs: Any, now: Any) -> Any:
        """(B, A) change of speed (in units of v_pref) beyond ``FREE_SPEED_CHANGE``."""
        speed = self._action_speed
        if isinstance(obs, torch.Tensor):
            speed = torch.as_tensor(speed, dtype=obs.dtype)
        # The grid's own rounding must not push a one-step change past the free band.
        change = abs(speed - (now / obs[:, VPREF])[:, None]) - FREE_SPEED_CHANGE
        return clip(change, 1e-9, None) - 1e-9

    def _value_per_second(self, obs: Any) -> Any:
        """(B,) the rate at which the discounted goal value gamma^(d_g) falls per second
        of travel at preferred speed: -ln(gamma) v_pref gamma^(d_g)."""
        return self._rate_per_metre * obs[:, VPREF] * self.lookahead.gamma ** obs[:, DG]

    def act_batch(self, obs: np.ndarray, action_mask: Any = None) -> np.ndarray:
        greedy = self.greedy(obs, action_mask)
        if self.epsilon > 0.0:
            na = self.lookahead.num_actions
            mask = None if action_mask is None else self._check_mask(action_mask, (len(obs), na))
            explore = self.rng.random(len(greedy)) < self.epsilon
            if mask is None:
                pick = self.rng.integers(0, na, len(greedy))
            else:
                # A uniformly random feasible action: argmax of masked random keys.
                pick = np.where(mask, self.rng.random(mask.shape), -1.0).argmax(axis=1)
            greedy = np.where(explore, pick, greedy)
        return greedy

    def greedy(self, obs: np.ndarray, action_mask: Any = None) -> np.ndarray:
        """The best feasible action (B,) of each joint state (B, D), without exploration:
        argmax of :meth:`action_values`, except where that is a step into an imminent
        collision and another way avoids it (:meth:`_without_collisions`). R_norm is
        computed only for the actions that can still win
        (:meth:`_with_norm_where_it_counts`)."""
        pruned = self._adds_norm_last()
        # Standing is rescored below, only where that can change the choice.
        q = self._values_before_norm(obs) if pruned else self._scores(obs)
        mask = None if action_mask is None else self._check_mask(action_mask, q.shape)
        if mask is not None:
            q = np.where(mask, q, -np.inf)
        if pruned:
            q = self._with_norm_where_it_counts(obs, q)
        if self.lookahead.compiled_step_for(q) and self._stand is not None:
            # The tests below at once, compiled; in the common case none applies and the
            # argmax stands. A row whose best score is not positive sets may_win, so no
            # row is left where the collision rule could apply either.
            best = np.empty(len(q), dtype=np.int64)
            kernel = lookahead_module.built(lookahead_module._step_kernel)
            may_win, tied = kernel.scan(q, self._stand, best, q.shape)
            if not (may_win or tied):
                return best
        q, mask = self._without_collisions(obs, q, mask, complete=not pruned)
        return self._break_ties(obs, self._rescore_standing(obs, q, mask, complete=not pruned))

    def _without_collisions(
        self, obs: np.ndarray, q: np.ndarray, mask: np.ndarray | None, complete: bool
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """The greedy choice's scores ``q`` (B, A) and feasibility ``mask``, with the
        actions that the lookahead predicts to meet a neighbour within
        ``IMMINENT_CONTACT`` (:meth:`Lookahead.collisions`) ruled out of each row whose
        best action is one of them while some feasible action is not; ``complete`` as
        in :meth:`_rescore_standing`.

        R_col makes a collision the worst outcome of a step (-0.25; a near miss costs at
        most -0.2), but over a horizon of seconds the proximity penalty and R_norm add
        up: in a doorway crowd, standing scored -0.75 to -1.3, below a step into the
        agent ahead at -0.25, and the agent took the collision. Only such rows change:
        a colliding action scores below zero (its reward alone, never positive), so a
        row whose best score is not negative keeps its choice."""
        rows = np.flatnonzero(q.max(axis=1) < 0.0)
        if not rows.size:
            return q, mask
        hits = self.lookahead.collisions(obs[rows], IMMINENT_CONTACT)
        free = ~hits if mask is None else mask[rows] & ~hits
        best = q[rows].argmax(axis=1)
        change = hits[np.arange(rows.size), best] & free.any(axis=1)
        if not change.any():
            return q, mask
        rows, free = rows[change], free[change]
        mask = np.ones(q.shape, dtype=bool) if mask is None else mask.copy()
        mask[rows] = free
        q = q.copy()
        q[rows] = np.where(free, q[rows] if complete else self._scores(obs[rows]), -np.inf)
        return q, mask

    def _rescore_standing(
        self, obs: np.ndarray, q: np.ndarray, mask: np.ndarray | None, complete: bool
    ) -> np.ndarray:
        """The greedy choice's scores ``q`` (B, A) with :meth:`_score_standing` applied
        over every (feasible, ``mask``) score of the rows where standing may win in a
        state it leaves as it is; ``complete``: ``q`` already holds every score, else
        (R_norm computed for few actions) those rows' scores are computed whole.
        Rescored, standing can reach the best way on b only if its step's reward r
        (never positive before arrival) is at least (1 - discount) b, so only where it
        is already best or b <= 0."""
        if self._stand is None:
            return q
        top = q.max(axis=1)
        may_win = (q[:, self._stand] == top) | (top <= 0.0)
        if not may_win.any():
            return q
        rows = np.flatnonzero(may_win & self._at_rest_among_resting(obs))
        if rows.size:
            full = q[rows] if complete else self._scores(obs[rows])
            if mask is not None and not complete:
                full = np.where(mask[rows], full, -np.inf)
            q[rows] = self._score_standing(obs[rows], full)
        return q

    def _break_ties(self, obs: np.ndarray, q: np.ndarray) -> np.ndarray:
        """argmax of each row of scores ``q`` (B, A); where several actions share the best
        score, the one whose next state the network values most (then the first).

        Exact ties come from free runs (:meth:`Lookahead.free_run_values`), which are
        worth their run's value whatever the network says: two mirror-image steps of a
        symmetric scene that both leave the way to the goal free score the same, and the
        first in the action list would win, whatever the norm. The network's estimate
        carries what it learnt about the scene beyond the lookahead's model, e.g. that
        overtaking a slower agent on the norm's side is worth more than on the other
        (at the start of the canonical overtaking case, where the walker ahead has no
        observed velocity yet, both wide steps are free runs)."""
        best = q.argmax(axis=1)
        tied = q == q.max(axis=1, keepdims=True)
        if np.count_nonzero(tied) > len(q):  # some row has more than one best action
            rows = np.flatnonzero(tied.sum(axis=1) > 1)
            r, a = np.nonzero(tied[rows])
            est = np.full((rows.size, q.shape[1]), -np.inf)
            est[r, a] = self.next_state_values(obs[rows], r, a)
            best[rows] = est.argmax(axis=1)
        return best

    def next_state_values(self, obs: np.ndarray, rows: np.ndarray, acts: np.ndarray) -> np.ndarray:
        """The network's estimate (N,) of the next state that action ``acts[i]`` leads to
        from joint state ``obs[rows[i]]`` (numpy)."""
        nxt = self.lookahead.step(obs, norm=False)[0]
        return self.value_fn(obs)(nxt[rows, acts].astype(np.float32))

    def _with_norm_where_it_counts(self, obs: np.ndarray, q: np.ndarray) -> np.ndarray:
        """``q + R_norm`` (B, A) from the scores ``q`` before R_norm, where it can be the
        best of its row, -inf elsewhere; R_norm computed for few actions: it is never
        positive, so an action whose score before it is below the best score found after
        it cannot win. The score after R_norm is computed for each row's ``FIRST_ROUND``
        best actions before it, then for every other action scoring at least the best of
        those. Same best score and the same actions sharing it as over every action.
        Rows where R_norm is zero for every action (:meth:`Lookahead.norm_possible`)
        keep their scores. With the compiled R_norm (:meth:`Lookahead.compiled_norm_for`)
        every action's is cheaper than the pruning: all are computed in one call."""
        if self.lookahead.compiled_norm_for(obs):
            return q + self.lookahead.norm_penalty(obs)
        live = self.lookahead.norm_possible(obs)
        if not live.all():
            if not live.any():
                return q
            out = q.copy()
            out[live] = self._with_norm_where_it_counts(obs[live], q[live])
            return out
        b, na = q.shape
        m = min(FIRST_ROUND, na)
        # Each row's m best actions before R_norm (in any order), then the rest that
        # could still beat the best of them after it.
        top = np.argpartition(q, na - m, axis=1)[:, na - m :]
        rows = np.repeat(np.arange(b), m)
        top = top.ravel()
        final = np.full(q.shape, -np.inf)
        final[rows, top] = q[rows, top] + self.lookahead.norm_penalty(obs, rows, top)
        rest = q >= final.max(axis=1)[:, None]
        rest[rows, top] = False
        r, a = np.nonzero(rest)
        if r.size:
            final[r, a] = q[r, a] + self.lookahead.norm_penalty(obs, r, a)
        return final

    def _check_mask(self, action_mask: Any, shape: tuple[int, int]) -> np.ndarray:
        """The mask as bool (B, A); raises ``ValueError`` for a wrong shape or a row
        with no feasible action."""
        mask = np.asarray(action_mask)
        if mask.ndim == 1:
            mask = mask[None]
        if mask.dtype != bool or mask.shape[1] != shape[1] or mask.shape[0] not in (1, shape[0]):
            raise ValueError(
                f"{self.name}: action_mask {mask.dtype} {np.shape(action_mask)}; allowed: "
                f"bool ({shape[1]},) or ({shape[0]}, {shape[1]})"
            )
        if not mask.any(axis=1).all():
            raise ValueError(f"{self.name}: action_mask rules out every action of a row")
        return np.broadcast_to(mask, shape)


def _checked_cost(owner: str, field: str, value: Any, unit: str) -> float:
    """A smoothness cost (``turn_cost``, ``speed_cost``) as a float; ``ValueError`` naming
    ``owner`` (the policy), the field and its range otherwise."""
    if not (is_finite_number(value) and 0.0 <= value <= 100.0):
        raise ValueError(
            f"{owner}: {field} {value!r}; allowed: a number in [0, 100] {unit} (0 turns it off)"
        )
    # float() as before: a numpy number keeps the value it had (np.float32 widened).
    return float(value)


def _check_network(owner: str, net: Any) -> None:
    """``TypeError`` naming ``owner`` (the policy) for a value network that is not a torch
    module: it would fail later, at its first use, with an unrelated message."""
    if not isinstance(net, torch.nn.Module):
        shown = repr(net)
        if len(shown) > 80:  # a state dict's repr runs to pages
            shown = shown[:77] + "..."
        hint = (
            "; for a weight file, agents.weights_io.load_network(path)[0] is its network"
            if isinstance(net, (str, os.PathLike))
            else ""
        )
        raise TypeError(
            f"{owner}: net: got {type(net).__name__} {shown}; allowed: None (a fresh "
            "network) or a value network (torch.nn.Module), e.g. agents.networks."
            f"fresh_network(...) or agents.load_policy(name).net{hint}"
        )


class SACADRLPolicy(ValuePolicy):
    """SA-CADRL: lookahead on the symmetric multiagent value network (Fig. 4)."""

    def __init__(
        self,
        net: SymmetricValueNet | None = None,
        config: CrowdNavConfig | None = None,
        name: str = "sa-cadrl",
        **options: Any,
    ) -> None:
        """``net`` defaults to a fresh network for ``config``'s slots (initial weights
        from seed 0, :func:`agents.networks.fresh_network`); ``options`` are
        :class:`ValuePolicy`'s lookahead and smoothness settings, by keyword."""
        config = config or CrowdNavConfig()
        net = net if net is not None else fresh_network(False, config.num_slots)
        _check_network(name, net)
        slots = getattr(net, "num_slots", None)
        if not is_integer(slots):
            # CADRL's network has num_slots None (one neighbour at a time); a module
            # without the attribute would fail here with a bare AttributeError.
            has = f"num_slots {slots!r}" if hasattr(net, "num_slots") else "no num_slots"
            raise ValueError(
                f"{name}: net: got {type(net).__name__} with {has}; allowed: a multiagent "
                "value network with an integer num_slots (SymmetricValueNet, e.g. "
                "agents.networks.fresh_network(False, num_slots)); a two-agent "
                "CADRLValueNet acts in CADRLPolicy"
            )
        if net.num_slots != config.num_slots:
            raise ValueError(
                f"{name}: network built for {net.num_slots} neighbour slots, env config has "
                f"num_slots={config.num_slots}; make the env with num_slots={net.num_slots}"
            )
        super().__init__(net, config, name, **options)


class CADRLPolicy(ValuePolicy):
    """CADRL: two-agent network, minimax over neighbours for n > 2 (ICRA 2017).

    For each action, the value against each real neighbour is computed as if that
    neighbour were alone; the action whose worst neighbour value is best is chosen.
    """

    def __init__(
        self,
        net: CADRLValueNet | None = None,
        config: CrowdNavConfig | None = None,
        name: str = "cadrl",
        **options: Any,
    ) -> None:
        """``net`` defaults to a fresh network (initial weights from seed 0,
        :func:`agents.networks.fresh_network`); ``options`` are :class:`ValuePolicy`'s
        lookahead and smoothness settings, by keyword."""
        config = config or CrowdNavConfig()
        net = net if net is not None else fresh_network(True)
        _check_network(name, net)
        slots = getattr(net, "num_slots", None)
        if slots is not None and slots != 1:
            # Scored one neighbour at a time, a network of K > 1 slots would get inputs of
            # one slot: its torch forward refuses them, its numpy mirror would take them.
            raise ValueError(
                f"{name}: net: got {type(net).__name__} with num_slots {slots!r}; allowed: "
                "a two-agent network (CADRLValueNet, or num_slots 1), as CADRL scores each "
                "neighbour alone; a multiagent SymmetricValueNet acts in SACADRLPolicy"
            )
        super().__init__(net, config, name, **options)
        self.pair_lookahead = self._lookahead(self.config.replace(num_slots=1))

    def _pairs(self, obs: Any) -> tuple[Any, Any]:
        """Each agent's joint state with each neighbour slot alone (B K, 14), and which
        slots count in the minimum (B, K): the real ones; an agent with no real
        neighbour keeps slot 0 (far virtual agents). Virtual slots copy the closest
        neighbour, so they never change the minimum."""
        b, k = obs.shape[0], self.config.num_slots
        nb = obs[:, EGO_DIM:].reshape(b, k, OTHER_DIM)
        ego = obs[:, None, :EGO_DIM]
        pairs: torch.Tensor | np.ndarray
        if isinstance(obs, torch.Tensor):
            pairs = torch.cat([ego.expand(b, k, EGO_DIM), nb], dim=-1)
        else:
            # Two block writes cost a fraction of concatenating a broadcast view.
            pairs = np.empty((b, k, EGO_DIM + OTHER_DIM))
            pairs[..., :EGO_DIM], pairs[..., EGO_DIM:] = ego, nb
        real = nb[..., BON] > 0.5
        real[:, 0] = True
        return pairs.reshape(b * k, -1), real

    def lookahead_values(self, obs: Any) -> Any:
        pairs, real = self._pairs(obs)
        q = self.pair_lookahead.action_values(self.value_fn(obs), pairs)
        q = q.reshape(*real.shape, -1)
        if isinstance(obs, torch.Tensor):
            return torch.where(real[..., None], q, torch.full_like(q, float("inf"))).amin(1)
        return _min_over_real_slots(q, real)

    def next_state_values(self, obs: np.ndarray, rows: np.ndarray, acts: np.ndarray) -> np.ndarray:
        """The worst over the real neighbours of the network's estimate (N,) of the next
        pair state that action ``acts[i]`` leads to from ``obs[rows[i]]``."""
        pairs, real = self._pairs(obs)
        nxt = self.pair_lookahead.step(pairs, norm=False)[0]
        nxt = nxt.reshape(*real.shape, *nxt.shape[1:])[rows, :, acts]  # (N, K, 14)
        v = self.value_fn(obs)(nxt.astype(np.float32))
        return np.where(real[rows], v, np.inf).min(axis=1)


def _min_over_real_slots(q: np.ndarray, real: np.ndarray) -> np.ndarray:
    """Minimum over the real slots of q (B, K, A) -> (B, A): no mask where every slot is
    real, and K - 1 element-wise calls on slot blocks rather than a middle-axis reduction."""
    if not real.all():
        q = np.where(real[..., None], q, np.inf)
    worst = q[:, 0].copy()
    for j in range(1, q.shape[1]):
        np.minimum(worst, q[:, j], out=worst)
    return worst
