"""ORCA (van den Berg et al., 2011) as a baseline policy.

Driving a crowd (every agent of a scene, as in the paper's ORCA rows) it runs
:class:`crowdnav_gym.orca.ORCACrowd` on the world itself. Acting from an observation, it
rebuilds the local scene from the joint state (the agent at the origin of its goal
frame, the real neighbours around it), takes ORCA's new velocity for the agent and
returns the env action closest to it (or the velocity itself in a continuous env).
"""

from __future__ import annotations

import numpy as np

from agents.base import Policy, check_joint_state_fields
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.joint_state import (
    BON,
    DG,
    EGO_DIM,
    OR,
    OTHER_DIM,
    OVX,
    OVY,
    PX,
    PY,
    VPREF,
    VX,
    VY,
    R,
)
from crowdnav_gym.orca import ORCACrowd, ORCAParams, orca_velocities
from crowdnav_gym.world import World

#: The baseline's safety margin (m, added to each radius): ORCA then keeps the 0.2 m
#: desired minimum separation the learned policies are rewarded for. The env's ORCA
#: crowd keeps RVO2's settings with only a 1 cm margin
#: (:data:`crowdnav_gym.orca.CROWD_SAFETY_MARGIN`), which keeps its agents out of exact
#: contact.
BASELINE_MARGIN = 0.1


class ORCAPolicy(Policy):
    """ORCA for one agent (from its joint state) or for a whole crowd (from the world).

    Default parameters: RVO2's (:class:`ORCAParams`) with a ``BASELINE_MARGIN`` safety
    margin."""

    name = "orca"

    def __init__(
        self,
        config: CrowdNavConfig | None = None,
        params: ORCAParams | None = None,
        perturb: float = 0.0,
        backend: str = "numpy",
    ) -> None:
        super().__init__(config)
        self.params = params or ORCAParams(safety_margin=BASELINE_MARGIN)
        self.crowd = ORCACrowd(self.params, perturb=perturb, backend=backend)
        # One ORCA crowd per set of static obstacles, kept: rebuilding one when the map
        # changed dropped the worlds' generators it held, and with them each env's own
        # noise where several envs share this policy as their crowd.
        self._crowds: dict[tuple, ORCACrowd] = {(): self.crowd}

    #: Driving a crowd it runs ORCA on the world itself, with the world's obstacles.
    sees_obstacles = True

    def reset(self, world: World, rng: np.random.Generator) -> None:
        self._crowd_for(world).reset(world, rng)

    def velocities(self, world: World, agents: np.ndarray) -> np.ndarray:
        return self._crowd_for(world).velocities(world, agents)

    def _crowd_for(self, world: World) -> ORCACrowd:
        """The ORCA crowd with ``world``'s static obstacles (one per set of them), so
        that its agents avoid walls as the env's own ORCA crowd does."""
        crowd = self._crowds.get(world.polygons)
        if crowd is None:
            crowd = self._crowds[world.polygons] = ORCACrowd(
                self.params,
                perturb=self.crowd.perturb,
                backend=self.crowd.backend,
                obstacles=list(world.polygons),
            )
        self.crowd = crowd
        return self.crowd

    def goal_frame_velocities(self, obs: np.ndarray) -> np.ndarray:
        """ORCA's new velocity (B, 2) of each observing agent, in its goal frame (m/s)."""
        k = self.config.num_slots
        # act() checks its input; act_batch, called directly, may not have been.
        check_joint_state_fields(self.name, obs, k)
        out = np.zeros((len(obs), 2))
        for b, js in enumerate(obs):
            nb = js[EGO_DIM:].reshape(k, OTHER_DIM)
            real = nb[nb[:, BON] > 0.5]
            pos = np.concatenate([[[0.0, 0.0]], real[:, [PX, PY]]])
            vel = np.concatenate([[[js[VX], js[VY]]], real[:, [OVX, OVY]]])
            radius = np.concatenate([[js[R]], real[:, OR]])
            pref = np.zeros_like(pos)
            pref[0, 0] = min(js[VPREF], js[DG] / self.config.dt)
            vmax = np.concatenate([[js[VPREF]], np.maximum(np.hypot(*real[:, [OVX, OVY]].T), 1e-3)])
            new, _ = orca_velocities(pos, vel, radius, pref, vmax, self.config.dt, self.params)
            out[b] = new[0]
        return out

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        vel = self.goal_frame_velocities(obs) / obs[:, VPREF : VPREF + 1]
        if self.config.action_type == "continuous":
            return vel
        # The candidate velocity nearest to ORCA's choice.
        d = np.linalg.norm(self.unit_actions[None, :, :] - vel[:, None, :], axis=-1)
        return d.argmin(axis=1)
