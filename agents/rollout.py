"""Run a whole case with every agent driven by the same policy (as in the paper)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.base import Policy
from crowdnav_gym.actions import to_world
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.crowd import Crowd
from crowdnav_gym.joint_state import goal_frames, world_joint_states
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


def simulate(
    case: Case,
    crowd: Crowd,
    config: CrowdNavConfig,
    rng: np.random.Generator | None = None,
    record_states: bool = False,
) -> Rollout:
    """Drive every agent of ``case`` with ``crowd`` until all have arrived or collided,
    or the time limit passes. ``record_states`` keeps every agent's joint state (with
    ``config.num_slots`` slots) at every step."""
    rng = rng if rng is not None else np.random.default_rng(0)
    world = World(config, case)
    crowd.reset(world, rng)
    everyone = np.arange(world.n)
    states, gaps, reached, collided = [], [], [], []
    if record_states:
        states.append(world_joint_states(world, everyone))
    while world.active.any() and not world.timed_out:
        idx = np.flatnonzero(world.active)
        vel = np.zeros((world.n, 2))
        vel[idx] = crowd.velocities(world, idx)
        ev = world.step(vel)
        gaps.append(ev.min_gap)
        reached.append(ev.reached)
        collided.append(ev.collided)
        if record_states:
            states.append(world_joint_states(world, everyone))
    return _rollout(world, config, states if record_states else None, gaps, reached, collided)


def _rollout(
    world: World,
    config: CrowdNavConfig,
    states: list | None,
    gaps: list,
    reached: list,
    collided: list,
) -> Rollout:
    n = world.n
    return Rollout(
        trajectory=world.trajectory(),
        states=np.array(states) if states is not None else np.zeros((0, n, config.obs_dim)),
        min_gap=np.array(gaps).reshape(-1, n),
        reached=np.array(reached, dtype=bool).reshape(-1, n),
        collided=np.array(collided, dtype=bool).reshape(-1, n),
    )


def simulate_many(
    cases: list[Case],
    crowd: Crowd,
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
    worlds = [World(config, c) for c in cases]
    for world in worlds:
        crowd.reset(world, rng)
    # The recorded joint states serve as the policy's input where both are built alike.
    reuse = (crowd.config.num_slots, crowd.config.virtual_distance) == (
        config.num_slots,
        config.virtual_distance,
    )
    record = record_states or reuse
    logs = [([], [], [], []) for _ in worlds]
    if record:
        for world, log in zip(worlds, logs, strict=True):
            log[0].append(world_joint_states(world, np.arange(world.n)))
    running = [i for i, w in enumerate(worlds) if w.active.any() and not w.timed_out]
    while running:
        idx = [np.flatnonzero(worlds[i].active) for i in running]
        if reuse:
            js = np.concatenate([logs[i][0][-1][a] for i, a in zip(running, idx, strict=True)])
        else:
            js = np.concatenate(
                [crowd.joint_states(worlds[i], a) for i, a in zip(running, idx, strict=True)]
            )
        a = crowd.act_batch(js)
        unit = crowd.unit_actions[a] if a.ndim == 1 else a
        start = 0
        for i, ids in zip(running, idx, strict=True):
            world, log = worlds[i], logs[i]
            theta = goal_frames(world.pos[ids], world.goal[ids], world.heading[ids])
            vel = np.zeros((world.n, 2))
            vel[ids] = to_world(unit[start : start + len(ids)], theta, world.v_pref[ids])
            start += len(ids)
            ev = world.step(vel)
            log[1].append(ev.min_gap)
            log[2].append(ev.reached)
            log[3].append(ev.collided)
            if record:
                log[0].append(world_joint_states(world, np.arange(world.n)))
        running = [i for i in running if worlds[i].active.any() and not worlds[i].timed_out]
    return [
        _rollout(w, config, log[0] if record_states else None, *log[1:])
        for w, log in zip(worlds, logs, strict=True)
    ]
