"""Run a whole case with every agent driven by the same policy (as in the paper)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.base import Policy
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.crowd import SupportsVelocities, crowd_velocities, reset_crowd
from crowdnav_gym.joint_state import world_joint_states
from crowdnav_gym.scenarios import Case
from crowdnav_gym.world import Trajectory, World


@dataclass(frozen=True)
class Rollout:
    """A finished case and, per step, what learning needs."""

    trajectory: Trajectory
    states: np.ndarray  # (T+1, n, D) joint states of every agent at every step
    min_gap: np.ndarray  # (T, n) least surface gap over each step (m)
    reached: np.ndarray  # (T, n) arrived during that step
    collided: np.ndarray  # (T, n) collided during that step


class _Episode:
    """One case's world and what its rollout records, step by step."""

    def __init__(
        self,
        case: Case,
        crowd: SupportsVelocities,
        config: CrowdNavConfig,
        rng: np.random.Generator,
    ) -> None:
        self.config = config
        self.world = World(config, case)
        reset_crowd(crowd, self.world, rng)  # the protocol makes reset optional
        self.everyone = np.arange(self.world.n)
        self.states: list[np.ndarray] = []
        self.gaps: list[np.ndarray] = []
        self.reached: list[np.ndarray] = []
        self.collided: list[np.ndarray] = []

    @property
    def running(self) -> bool:
        return bool(self.world.active.any()) and not self.world.timed_out

    def record_states(self) -> None:
        self.states.append(world_joint_states(self.world, self.everyone))

    def advance(self, agents: np.ndarray, vel: np.ndarray, record_states: bool) -> None:
        """One world step with ``agents`` at velocities ``vel`` and the others still."""
        full = np.zeros((self.world.n, 2))
        full[agents] = vel
        ev = self.world.step(full)
        self.gaps.append(ev.min_gap)
        self.reached.append(ev.reached)
        self.collided.append(ev.collided)
        if record_states:
            self.record_states()

    def rollout(self, with_states: bool) -> Rollout:
        n = self.world.n
        return Rollout(
            trajectory=self.world.trajectory(),
            states=np.array(self.states) if with_states else np.zeros((0, n, self.config.obs_dim)),
            min_gap=np.array(self.gaps).reshape(-1, n),
            reached=np.array(self.reached, dtype=bool).reshape(-1, n),
            collided=np.array(self.collided, dtype=bool).reshape(-1, n),
        )


def simulate(
    case: Case,
    crowd: SupportsVelocities,
    config: CrowdNavConfig,
    rng: np.random.Generator | None = None,
    record_states: bool = False,
) -> Rollout:
    """Drive every agent of ``case`` with ``crowd`` until all have arrived or collided,
    or the time limit passes. ``record_states`` keeps every agent's joint state (with
    ``config.num_slots`` slots) at every step."""
    ep = _Episode(case, crowd, config, rng if rng is not None else np.random.default_rng(0))
    if record_states:
        ep.record_states()
    while ep.running:
        idx = np.flatnonzero(ep.world.active)
        ep.advance(idx, crowd_velocities(crowd, ep.world, idx), record_states)
    return ep.rollout(record_states)


def simulate_many(
    cases: list[Case],
    crowd: SupportsVelocities,
    config: CrowdNavConfig,
    rng: np.random.Generator | None = None,
    record_states: bool = False,
) -> list[Rollout]:
    """:func:`simulate` of every case, the cases run in lockstep: at each step, one
    ``act_batch`` call chooses the actions of every active agent of every running case.

    A query's cost is mostly numpy's and torch's per-operation overhead, so one call for
    the agents of a few hundred cases costs a fraction of a call per case (training
    rollouts, :class:`agents.sb3.VLearning`). Crowds that choose velocities some other
    way than ``act_batch`` on their joint states (ORCA) run case by case, as
    :func:`simulate` runs them. Each case's rollout is what :func:`simulate` gives for
    it up to the batch's floating-point rounding (a value network's matmuls on more
    rows), and exploration draws its random numbers per step for all agents at once."""
    rng = rng if rng is not None else np.random.default_rng(0)
    if not (isinstance(crowd, Policy) and type(crowd).velocities is Policy.velocities):
        return [simulate(c, crowd, config, rng, record_states) for c in cases]
    episodes = [_Episode(c, crowd, config, rng) for c in cases]
    # The recorded joint states serve as the policy's input where both are built alike
    # (the two config fields joint states read).
    reuse = (crowd.config.num_slots, crowd.config.virtual_distance) == (
        config.num_slots,
        config.virtual_distance,
    )
    record = record_states or reuse
    if record:
        for ep in episodes:
            ep.record_states()
    running = [ep for ep in episodes if ep.running]
    while running:
        idx = [np.flatnonzero(ep.world.active) for ep in running]
        if reuse:
            js = np.concatenate([ep.states[-1][a] for ep, a in zip(running, idx, strict=True)])
        else:
            js = np.concatenate(
                [crowd.joint_states(ep.world, a) for ep, a in zip(running, idx, strict=True)]
            )
        actions = crowd.act_batch(js)
        # Once, before the per-case slices: a bare int or a short array would fail in
        # them or be reported with one case's counts.
        crowd.check_actions(actions, len(js))
        start = 0
        for ep, ids in zip(running, idx, strict=True):
            mine = actions[start : start + len(ids)]
            start += len(ids)
            ep.advance(ids, crowd.world_velocities_unchecked(ep.world, ids, mine), record)
        running = [ep for ep in running if ep.running]
    return [ep.rollout(record_states) for ep in episodes]
