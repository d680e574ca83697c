"""The paper's agent-centric joint state (eq. 4-5) with virtual-agent padding.

For agent i, in its own frame (origin at the agent, x-axis toward its goal):

- ego block (eq. 4): ``[d_g, v_pref, v_x, v_y, psi, r]``: distance to goal (m), preferred
  speed (m/s), velocity (m/s), heading relative to the goal direction (rad, in
  [-pi, pi)), radius (m);
- one block per neighbour slot (eq. 5): ``[p~x, p~y, v~x, v~y, r~, d~a, phi~, b~on]``:
  relative position (m), velocity (m/s), radius (m), centre distance (m), heading
  direction of its motion (rad; its body heading when it stands still) and 1 for a real
  agent, 0 for a virtual one.

Neighbours are the other active agents, nearest first (ties in index order). With fewer
neighbours than slots, the empty slots hold virtual agents replicating the closest
neighbour with ``b~on = 0`` (paper, Sec. III-B). An agent with no neighbour at all sees
virtual agents standing still ``virtual_distance`` metres straight behind it, with its own
radius, so neither collision nor norm terms can fire on them.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from crowdnav_gym.geometry import wrap_angle

if TYPE_CHECKING:  # for annotations only: this module needs nothing but numpy
    import torch

    from crowdnav_gym.config import CrowdNavConfig
    from crowdnav_gym.world import World

#: numpy arrays or torch tensors: whatever slices and reshapes as numpy does.
ArrayT = TypeVar("ArrayT", np.ndarray, "torch.Tensor")

EGO_DIM = 6
OTHER_DIM = 8
# Indices into the ego block and a neighbour block.
DG, VPREF, VX, VY, PSI, R = range(EGO_DIM)
PX, PY, OVX, OVY, OR, DA, PHI, BON = range(OTHER_DIM)

#: Speeds below this (m/s) have no direction; the body heading stands in for it.
STILL_SPEED = 1e-6


def goal_frames(pos: np.ndarray, goal: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Angle (rad) of each agent's x-axis: toward its goal, or its heading when on it."""
    d = goal - pos
    theta = np.arctan2(d[:, 1], d[:, 0])
    return np.where(np.hypot(d[:, 0], d[:, 1]) > 1e-9, theta, heading)


def joint_states(
    pos: np.ndarray,
    vel: np.ndarray,
    radius: np.ndarray,
    goal: np.ndarray,
    v_pref: np.ndarray,
    heading: np.ndarray,
    visible: np.ndarray,
    agents: np.ndarray,
    num_slots: int,
    virtual_distance: float = 10.0,
    seen_vel: np.ndarray | None = None,
) -> np.ndarray:
    """Joint states of the ``agents`` listed, all at once: (len(agents), 6 + 8 * num_slots).

    ``pos``, ``vel``, ``goal`` (n, 2), ``radius``, ``v_pref``, ``heading`` (n,) describe
    the whole scene; ``visible`` (n,) marks who can be a neighbour. An agent never sees
    itself. ``seen_vel`` (n, 2), if given, is the velocity the others see of each agent
    (:attr:`crowdnav_gym.world.World.seen_vel`); an agent's own is ``vel``.
    """
    agents = np.asarray(agents, dtype=np.intp)
    if seen_vel is None:
        seen_vel = vel
    if len(agents) == 1:
        return _joint_state_of_one(
            pos,
            vel,
            seen_vel,
            radius,
            goal,
            v_pref,
            heading,
            visible,
            int(agents[0]),
            num_slots,
            virtual_distance,
        )[None]
    m, n, k = len(agents), len(pos), num_slots
    p0, v0 = pos[agents], vel[agents]
    gx, gy = goal[agents, 0] - p0[:, 0], goal[agents, 1] - p0[:, 1]
    d_g = np.hypot(gx, gy)
    theta = np.arctan2(gy, gx)
    if (d_g <= 1e-9).any():
        theta = np.where(d_g > 1e-9, theta, heading[agents])
    c, s = np.cos(theta), np.sin(theta)
    out = np.empty((m, EGO_DIM + OTHER_DIM * k))
    out[:, DG] = d_g
    out[:, VPREF] = v_pref[agents]
    out[:, VX] = c * v0[:, 0] + s * v0[:, 1]
    out[:, VY] = c * v0[:, 1] - s * v0[:, 0]
    out[:, PSI] = wrap_angle(heading[agents] - theta)
    out[:, R] = radius[agents]

    # Every other agent's block, then the nearest k gathered in one indexing step.
    cc, ss = c[:, None], s[:, None]
    dx = pos[:, 0] - p0[:, :1]
    dy = pos[:, 1] - p0[:, 1:]
    ovx, ovy = seen_vel[:, 0], seen_vel[:, 1]
    vx_rot = cc * ovx + ss * ovy
    vy_rot = cc * ovy - ss * ovx
    dist = np.hypot(dx, dy)
    phi = np.arctan2(vy_rot, vx_rot)
    still = np.hypot(ovx, ovy) <= STILL_SPEED
    if still.any():
        phi = np.where(still, heading - theta[:, None], phi)
    every = np.empty((m, n, OTHER_DIM))
    every[..., PX] = cc * dx + ss * dy
    every[..., PY] = cc * dy - ss * dx
    every[..., OVX] = vx_rot
    every[..., OVY] = vy_rot
    every[..., OR] = radius
    every[..., DA] = dist
    every[..., PHI] = wrap_angle(phi)
    hidden = ~visible | (np.arange(n) == agents[:, None])
    dist = np.where(hidden, np.inf, dist)
    order = np.argsort(dist, axis=1, kind="stable")[:, :k]
    rows = np.arange(m)[:, None]
    real = dist[rows, order] < np.inf
    if n < k:
        order = np.concatenate([order, np.repeat(order[:, :1], k - n, axis=1)], axis=1)
        real = np.concatenate([real, np.zeros((m, k - n), dtype=bool)], axis=1)
    # Virtual slots replicate the closest neighbour (slot 0), with b~on = 0.
    src = np.where(real, order, order[:, :1])
    blocks = every[rows, src]
    blocks[..., BON] = real
    if not real[:, 0].all():
        alone = ~real[:, 0]
        blocks[alone] = 0.0
        blocks[alone, :, PX] = -virtual_distance
        blocks[alone, :, DA] = virtual_distance
        blocks[alone, :, OR] = radius[agents[alone], None]
    out[:, EGO_DIM:] = blocks.reshape(m, k * OTHER_DIM)
    return out


def _joint_state_of_one(
    pos, vel, seen_vel, radius, goal, v_pref, heading, visible, i, k, virtual_distance
) -> np.ndarray:
    """:func:`joint_states` of one agent: the env's observation, every step. The same
    quantities as the batched path, with scalar maths for the agent itself and 1-D
    arrays for the others, which is several times cheaper for a single agent."""
    px, py = float(pos[i, 0]), float(pos[i, 1])
    gx, gy = float(goal[i, 0]) - px, float(goal[i, 1]) - py
    d_g = math.hypot(gx, gy)
    theta = math.atan2(gy, gx) if d_g > 1e-9 else float(heading[i])
    c, s = math.cos(theta), math.sin(theta)
    out = np.empty(EGO_DIM + OTHER_DIM * k)
    vx, vy = float(vel[i, 0]), float(vel[i, 1])
    psi = (float(heading[i]) - theta + math.pi) % (2 * math.pi) - math.pi
    out[:EGO_DIM] = (d_g, v_pref[i], c * vx + s * vy, c * vy - s * vx, psi, radius[i])

    dist = np.hypot(pos[:, 0] - px, pos[:, 1] - py)
    seen = visible.copy()
    seen[i] = False
    ranked = np.where(seen, dist, np.inf)
    order = np.argsort(ranked, kind="stable")[:k]
    real = ranked[order] < np.inf
    if len(order) < k:
        order = np.concatenate([order, np.repeat(order[:1], k - len(order))])
        real = np.concatenate([real, np.zeros(k - len(real), dtype=bool)])
    blocks = out[EGO_DIM:].reshape(k, OTHER_DIM)  # a view: out is 1-D and contiguous
    if not real[0]:
        blocks[:] = 0.0
        blocks[:, PX], blocks[:, DA], blocks[:, OR] = -virtual_distance, virtual_distance, radius[i]
        return out
    src = np.where(real, order, order[0])
    rx, ry = pos[src, 0] - px, pos[src, 1] - py
    ovx, ovy = seen_vel[src, 0], seen_vel[src, 1]
    blocks[:, PX] = c * rx + s * ry
    blocks[:, PY] = c * ry - s * rx
    blocks[:, OVX] = c * ovx + s * ovy
    blocks[:, OVY] = c * ovy - s * ovx
    blocks[:, OR] = radius[src]
    blocks[:, DA] = dist[src]
    phi = np.arctan2(blocks[:, OVY], blocks[:, OVX])
    still = np.hypot(ovx, ovy) <= STILL_SPEED
    if still.any():
        phi = np.where(still, heading[src] - theta, phi)
    blocks[:, PHI] = wrap_angle(phi)
    blocks[:, BON] = real
    return out


def world_joint_states(
    world: World, agents: np.ndarray, config: CrowdNavConfig | None = None
) -> np.ndarray:
    """:func:`joint_states` of a :class:`crowdnav_gym.world.World` for ``agents``, with
    the slot count and virtual distance of ``config`` (default: the world's)."""
    config = config or world.config
    return joint_states(
        world.pos,
        world.vel,
        world.radius,
        world.goal,
        world.v_pref,
        world.heading,
        world.active,
        agents,
        config.num_slots,
        config.virtual_distance,
        world.seen_vel,
    )


def split(js: ArrayT) -> tuple[ArrayT, ArrayT]:
    """Ego block (..., 6) and neighbour blocks (..., K, 8) of flattened joint states
    (numpy arrays or torch tensors; views of the same kind)."""
    k = (js.shape[-1] - EGO_DIM) // OTHER_DIM
    return js[..., :EGO_DIM], js[..., EGO_DIM:].reshape(*js.shape[:-1], k, OTHER_DIM)


def mirror_joint_states(js: np.ndarray) -> np.ndarray:
    """Joint states (..., 6 + 8K) of the scene reflected in the x-axis: every lateral
    coordinate and every angle changes sign (wrapped back into [-pi, pi))."""
    out = np.array(js, dtype=np.float64, copy=True)
    k = (out.shape[-1] - EGO_DIM) // OTHER_DIM
    out[..., VY] = -out[..., VY]
    out[..., PSI] = wrap_angle(-out[..., PSI])
    nb = out[..., EGO_DIM:].reshape(*out.shape[:-1], k, OTHER_DIM)
    nb[..., PY] = -nb[..., PY]
    nb[..., OVY] = -nb[..., OVY]
    nb[..., PHI] = wrap_angle(-nb[..., PHI])
    out[..., EGO_DIM:] = nb.reshape(*out.shape[:-1], k * OTHER_DIM)
    return out
