"""The policy interface shared by ORCA, CADRL and SA-CADRL.

A policy maps env observations (joint states) to env actions with ``act``, for one
observation or a batch, and drives a crowd: it implements the env's
:class:`crowdnav_gym.crowd.Crowd` protocol, so passing it as ``crowd=`` makes every
agent of a scene run the same policy.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from crowdnav_gym.actions import to_world, unit_actions
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.joint_state import (
    BON,
    DG,
    EGO_DIM,
    OR,
    OTHER_DIM,
    VPREF,
    R,
    goal_frames,
    world_joint_states,
)
from crowdnav_gym.world import World


class Policy(ABC):
    """Chooses the env's actions from joint states (flattened, as the env observes)."""

    name: str = "policy"
    #: whether ``act_batch`` takes ``action_mask`` (value policies do)
    supports_action_mask: bool = False
    #: whether, driving a crowd (:meth:`velocities`), its agents avoid static obstacles:
    #: a policy chooses from joint states, which hold none, so by default not, and the
    #: env and rollouts refuse it in scenes with obstacles
    #: (:func:`crowdnav_gym.crowd.reset_crowd`)
    sees_obstacles: bool = False

    def __init__(self, config: CrowdNavConfig | None = None) -> None:
        self.config = config or CrowdNavConfig()
        self.unit_actions = unit_actions(self.config)

    # -- the public API -----------------------------------------------------------
    def act(self, observations: Any, action_mask: Any = None) -> int | np.ndarray:
        """Env actions for one observation (returns an ``int``) or a batch (B, D)
        (returns int64 (B,)). For a continuous env, goal-frame velocities in units of
        v_pref ((2,) or (B, 2)).

        ``action_mask``: bool (A,) or (B, A), the feasible candidate actions (the env's
        ``info["action_mask"]`` among static obstacles); the policy picks the best
        feasible one. Only policies with ``supports_action_mask`` take it."""
        obs, single = self.check_observations(observations)
        if action_mask is not None and not self.supports_action_mask:
            raise ValueError(f"{self.name}: action_mask given; allowed: None for this policy")
        if len(obs) == 0:  # an empty batch (a scene with nobody left to act)
            a = np.zeros(0, dtype=np.int64)
        elif action_mask is None:
            a = self.act_batch(obs)
        else:
            # Only policies with supports_action_mask get here, and their act_batch takes
            # it; the abstract signature leaves it out so that subclasses need not.
            a = self.act_batch(obs, action_mask=action_mask)  # type: ignore[call-arg]
        if len(obs):
            self.check_actions(a, len(obs))
        if self.config.action_type == "continuous":
            vel = self.unit_actions[a] if a.ndim == 1 else a
            return vel[0].astype(np.float32) if single else vel.astype(np.float32)
        return int(a[0]) if single else a.astype(np.int64)

    @abstractmethod
    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """Discrete action indices (B,) for joint states (B, D) (float64); for a
        continuous config, goal-frame velocities (B, 2) in units of v_pref instead may
        be returned (as :class:`agents.orca.ORCAPolicy` does), see :meth:`check_actions`."""

    # -- the Crowd protocol -------------------------------------------------------
    def reset(self, world: World, rng: np.random.Generator) -> None:  # noqa: B027
        """Nothing to prepare by default (value policies keep no per-episode state)."""

    def velocities(self, world: World, agents: np.ndarray) -> np.ndarray:
        """World-frame velocities (m/s) of ``agents`` chosen by this policy."""
        if len(agents) == 0:
            return np.zeros((0, 2))
        a = self.act_batch(self.joint_states(world, agents))
        return self.world_velocities(world, agents, a)

    def world_velocities(self, world: World, agents: np.ndarray, a: np.ndarray) -> np.ndarray:
        """World-frame velocities (m/s) of ``agents`` for the outputs ``a`` of
        ``act_batch``: action indices, or goal-frame velocities in units of v_pref
        (checked, :meth:`check_actions`)."""
        self.check_actions(a, len(agents))
        return self.world_velocities_unchecked(world, agents, a)

    def world_velocities_unchecked(
        self, world: World, agents: np.ndarray, a: np.ndarray
    ) -> np.ndarray:
        """:meth:`world_velocities` for outputs ``a`` already checked (a batch checked
        whole before it is split among worlds)."""
        unit = self.unit_actions[a] if a.ndim == 1 else a
        theta = goal_frames(world.pos[agents], world.goal[agents], world.heading[agents])
        return to_world(unit, theta, world.v_pref[agents])

    def joint_states(self, world: World, agents: np.ndarray) -> np.ndarray:
        """Joint states of ``agents`` with this policy's slot count."""
        return world_joint_states(world, agents, self.config)

    # -- validation ---------------------------------------------------------------
    def check_actions(self, a: Any, batch: int) -> None:
        """``ValueError`` naming this policy for outputs ``a`` of ``act_batch`` for
        ``batch`` joint states that are not action indices: integers of shape (batch,) in
        [0, num_actions); or, for a continuous config, goal-frame velocities (units of
        v_pref) of shape (batch, 2) with each component in [-1, 1]. Unchecked, a negative
        index picks a candidate from the end of the set, a short array drives the wrong
        agents, and the rest fail deep inside numpy, where nothing names the policy."""
        n = len(self.unit_actions)
        if isinstance(a, np.ndarray) and a.shape == (batch,) and a.dtype.kind in "iu":
            # Single queries and small batches: Python comparisons cost a fraction of
            # numpy's min and max (a few us each), which a value policy's act would feel.
            if batch <= 16:
                if all(0 <= i < n for i in a.tolist()):
                    return
            elif a.min() >= 0 and a.max() < n:
                return
        continuous = self.config.action_type == "continuous"
        if (
            continuous
            and isinstance(a, np.ndarray)
            and a.shape == (batch, 2)
            and a.dtype.kind == "f"
            # NaN compares false: one reduction tests finiteness and range together.
            and (batch == 0 or np.abs(a).max() <= 1.0 + 1e-6)
        ):
            return
        raise ValueError(self._bad_actions(a, batch, n, continuous))

    def _bad_actions(self, a: Any, batch: int, n: int, continuous: bool) -> str:
        """The message of :meth:`check_actions` for outputs ``a`` that fail it."""
        name = self.name if self.name and self.name != Policy.name else type(self).__name__
        allowed = f"integer action indices of shape ({batch},) in [0, {n})"
        if continuous:
            allowed += (
                f", or goal-frame velocities in units of v_pref, floats of shape ({batch}, 2) "
                "with each component in [-1, 1]"
            )
        if not isinstance(a, np.ndarray):
            got = f"type {type(a).__name__}"
            allowed = f"a numpy array of {allowed}"
        elif continuous and a.shape == (batch, 2) and a.dtype.kind == "f":
            row = int(np.flatnonzero(~(np.abs(a) <= 1.0 + 1e-6).all(axis=1))[0])
            got = f"velocity {a[row].tolist()} for joint state {row}"
        elif a.shape != (batch,):
            got = f"shape {a.shape} for {batch} joint states"
        elif a.dtype.kind not in "iu":
            got = f"dtype {a.dtype}"
        else:
            row = int(np.flatnonzero((a < 0) | (a >= n))[0])
            got = f"action {int(a[row])} for joint state {row}"
        return f"{name}: act_batch returned {got}; allowed: {allowed}"

    def check_observations(self, observations: Any) -> tuple[np.ndarray, bool]:
        """Observations as float64 (B, D); raises ``ValueError`` naming what is wrong."""
        try:
            obs = np.asarray(observations, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(
                f"{self.name}: observations must be numeric arrays of joint states "
                f"(length {self.config.obs_dim})"
            ) from None
        single = obs.ndim == 1
        obs = obs[None] if single else obs
        d = self.config.obs_dim
        if obs.ndim != 2 or obs.shape[1] != d:
            raise ValueError(
                f"{self.name}: observation shape {np.shape(observations)}; allowed: ({d},) "
                f"or (batch, {d}) (6 + 8 * {self.config.num_slots} neighbour slots)"
            )
        if not np.isfinite(obs).all():
            raise ValueError(f"{self.name}: observation contains NaN or inf")
        check_joint_state_fields(self.name, obs, self.config.num_slots)
        return obs, single


def check_joint_state_fields(name: str, obs: np.ndarray, num_slots: int) -> None:
    """A ``ValueError`` naming the observation, block and field of joint states (B, D)
    that no live agent has: an ego block with radius or v_pref <= 0 or d_g < 0, a b~on
    other than 0 or 1, or a real neighbour (b~on = 1) with radius <= 0. A value network
    would score such a state without complaint, and ORCA would report only ``radius: got
    [0.0]``; either way the caller would not learn the observation is at fault. Virtual
    neighbours (b~on = 0) copy the closest one and are not read as agents."""
    if _fields_ok(obs, num_slots):
        return
    for index, field, allowed in (
        (R, "radius r", "> 0 m"),
        (VPREF, "v_pref", "> 0 m/s"),
        (DG, "d_g", ">= 0 m"),
    ):
        bad = np.flatnonzero(obs[:, index] < 0.0 if index == DG else obs[:, index] <= 0.0)
        if len(bad):
            b = int(bad[0])
            raise ValueError(
                f"{name}: observation {b}'s ego block has {field} (entry {index}) "
                f"{float(obs[b, index])!r}; allowed: {allowed} (a live agent's joint state, "
                "as the env observes it)"
            )
    nb = obs[:, EGO_DIM:].reshape(len(obs), num_slots, OTHER_DIM)
    flag = nb[:, :, BON]
    for bad_rows, note, field, index, allowed in (
        (
            (flag != 0.0) & (flag != 1.0),
            "",
            "b~on",
            BON,
            "1 (a real neighbour) or 0 (a virtual one)",
        ),
        (
            (flag == 1.0) & (nb[:, :, OR] <= 0.0),
            " (b~on = 1)",
            "radius r~",
            OR,
            "> 0 m for a real neighbour",
        ),
    ):
        bad_at = np.argwhere(bad_rows)
        if len(bad_at):
            b, slot = (int(i) for i in bad_at[0])
            raise ValueError(
                f"{name}: observation {b}'s neighbour block {slot}{note} has {field} (entry "
                f"{EGO_DIM + OTHER_DIM * slot + index}) {float(nb[b, slot, index])!r}; "
                f"allowed: {allowed}"
            )


def _fields_ok(obs: np.ndarray, num_slots: int) -> bool:
    """Whether every joint state passes :func:`check_joint_state_fields`, tested first as
    cheaply as the query's size allows: its messages' searches cost more than a
    compiled query's lookahead, and valid input never needs them."""
    if len(obs) <= 16:  # single queries and small batches: Python comparisons
        for row in obs.tolist():
            if not (row[R] > 0.0 and row[VPREF] > 0.0 and row[DG] >= 0.0):
                return False
            for k in range(EGO_DIM, EGO_DIM + OTHER_DIM * num_slots, OTHER_DIM):
                flag = row[k + BON]
                if not (flag == 0.0 or (flag == 1.0 and row[k + OR] > 0.0)):
                    return False
        return True
    flag = obs[:, EGO_DIM + BON :: OTHER_DIM]
    ok = (flag == 0.0) | ((flag == 1.0) & (obs[:, EGO_DIM + OR :: OTHER_DIM] > 0.0))
    return bool(
        ok.all()
        and (obs[:, R] > 0.0).all()
        and (obs[:, VPREF] > 0.0).all()
        and (obs[:, DG] >= 0.0).all()
    )
