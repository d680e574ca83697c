"""Run a whole case with every agent driven by the same policy (as in the paper)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.crowd import Crowd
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
    d = config.obs_dim
    n = world.n
    return Rollout(
        trajectory=world.trajectory(),
        states=np.array(states) if record_states else np.zeros((0, n, d)),
        min_gap=np.array(gaps).reshape(-1, n),
        reached=np.array(reached, dtype=bool).reshape(-1, n),
        collided=np.array(collided, dtype=bool).reshape(-1, n),
    )
