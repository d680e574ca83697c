"""What drives the other agents: a small protocol, and the simplest behaviours.

The env never imports a policy. Whatever moves the crowd (ORCA, the built-in default, or
a learned policy from ``agents``) is an object with ``velocities(world, agents)``, which
returns the velocity (m/s, world frame) of each listed agent for the coming step, all
agents in one call.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from crowdnav_gym.world import World


@runtime_checkable
class Crowd(Protocol):
    """Batched behaviour of a set of agents."""

    def reset(self, world: World, rng: np.random.Generator) -> None:
        """Called once per episode, after the world is built (optional state)."""

    def velocities(self, world: World, agents: np.ndarray) -> np.ndarray:
        """Velocities (len(agents), 2) in m/s for the agents with indices ``agents``."""


class NonCooperative:
    """Straight to the goal at preferred speed, ignoring everybody."""

    def reset(self, world: World, rng: np.random.Generator) -> None:
        pass

    def velocities(self, world: World, agents: np.ndarray) -> np.ndarray:
        return world.preferred_velocities(agents)


class Static:
    """Never moves."""

    def reset(self, world: World, rng: np.random.Generator) -> None:
        pass

    def velocities(self, world: World, agents: np.ndarray) -> np.ndarray:
        return np.zeros((len(agents), 2))


def make_crowd(spec: object) -> Crowd:
    """A crowd from a name (``"orca" | "noncooperative" | "static"``) or an object."""
    if not isinstance(spec, str):
        return spec  # type: ignore[return-value]
    if spec == "noncooperative":
        return NonCooperative()
    if spec == "static":
        return Static()
    if spec == "orca":
        from crowdnav_gym.orca import ORCACrowd

        return ORCACrowd()
    raise ValueError(f"crowd {spec!r}; allowed: 'orca' | 'noncooperative' | 'static' or an object")
