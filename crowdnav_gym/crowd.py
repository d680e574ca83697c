"""What drives the other agents: a small protocol, and the simplest behaviours.

The env never imports a policy. Whatever moves the crowd (ORCA, the built-in default, or
a learned policy from ``agents``) is an object with ``velocities(world, agents)``, which
returns the velocity (m/s, world frame) of each listed agent for the coming step, all
agents in one call, and, if it keeps per-episode state, ``reset(world, rng)``, which the
env calls once per episode where the object has it (:func:`reset_crowd`).
"""

from __future__ import annotations

from typing import Any, Protocol, overload, runtime_checkable

import numpy as np

from crowdnav_gym.config import check_crowd
from crowdnav_gym.world import World


@runtime_checkable
class Crowd(Protocol):
    """Batched behaviour of a set of agents.

    ``reset`` is optional: an object with ``velocities`` alone drives a crowd (the env
    calls ``reset`` only where it exists). ``isinstance(obj, Crowd)`` checks both.
    A crowd whose velocities take no account of static obstacles says so with a class
    attribute ``sees_obstacles = False``; it is then refused in scenes with obstacles
    (:func:`reset_crowd`), where its agents would walk through the walls."""

    def reset(self, world: World, rng: np.random.Generator) -> None:
        """Called once per episode, after the world is built (optional: for objects that
        keep per-episode state)."""

    def velocities(self, world: World, agents: np.ndarray) -> np.ndarray:
        """Velocities (len(agents), 2) in m/s for the agents with indices ``agents``."""


class SupportsVelocities(Protocol):
    """What every crowd has: :class:`Crowd`'s ``velocities`` without its optional
    ``reset``. Functions that take any crowd are typed with it, since a protocol cannot
    mark a method optional, and with :class:`Crowd` a velocities-only crowd, which the env
    and the rollouts run, would fail a type checker."""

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


def _name(crowd: Any) -> str:
    """A crowd's name for messages: its ``name``, else its class's."""
    return getattr(crowd, "name", None) or type(crowd).__name__


def crowd_velocities(crowd: Any, world: World, agents: np.ndarray) -> np.ndarray:
    """``crowd.velocities(world, agents)``, checked: ``ValueError`` naming the crowd for
    anything but finite numbers of shape (len(agents), 2), which the world would
    otherwise broadcast (one row for every agent) or fail on deep inside numpy."""
    out = crowd.velocities(world, agents)
    try:
        # None would become a NaN scalar, and be reported as a shape.
        vel = None if out is None else np.asarray(out, dtype=np.float64)
    except (TypeError, ValueError):
        vel = None
    want = (len(agents), 2)
    if vel is None or vel.shape != want or not np.isfinite(vel).all():
        got = (
            f"shape {vel.shape}"
            if vel is not None and vel.shape != want
            else ("non-finite values" if vel is not None else type(out).__name__)
        )
        raise ValueError(
            f"crowd {_name(crowd)!r}: velocities(world, agents) returned {got}; allowed: finite "
            f"velocities (m/s) of shape (len(agents), 2) = {want}"
        )
    return vel


def reset_crowd(crowd: Any, world: World, rng: np.random.Generator) -> None:
    """``crowd.reset(world, rng)`` where the crowd has a ``reset``: the protocol makes it
    optional, for crowds that keep no per-episode state. First, ``ValueError`` for a
    crowd with ``sees_obstacles = False`` in a world with static obstacles: nothing
    stops its agents at a wall, nor counts them as colliding with one."""
    if world.polygons and not getattr(crowd, "sees_obstacles", True):
        raise ValueError(
            f"crowd {_name(crowd)!r} does not see static obstacles, and this scene has "
            f"{len(world.polygons)}: its agents would walk through the walls; allowed in "
            "scenes with obstacles: crowd='orca' (the default), agents.load_policy('orca'), "
            "'noncooperative' (on the shortest way round them) or 'static'. A value policy "
            "drives agent 0 there, with info['action_mask']"
        )
    reset = getattr(crowd, "reset", None)
    if reset is not None:
        reset(world, rng)


@overload
def make_crowd(spec: str) -> Crowd: ...
@overload
def make_crowd(spec: object) -> SupportsVelocities: ...
def make_crowd(spec: object) -> SupportsVelocities:
    """A crowd from a name (``"orca" | "noncooperative" | "static"``) or an object;
    ``ValueError`` for a class (not an instance) or an object without ``velocities``."""
    if not isinstance(spec, str):
        check_crowd(spec)  # the config's own test of a crowd object
        return spec  # type: ignore[return-value]
    if spec == "noncooperative":
        return NonCooperative()
    if spec == "static":
        return Static()
    if spec == "orca":
        from crowdnav_gym.orca import ORCACrowd

        return ORCACrowd()
    raise ValueError(f"crowd {spec!r}; allowed: 'orca' | 'noncooperative' | 'static' or an object")
