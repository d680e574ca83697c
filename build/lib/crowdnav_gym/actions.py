"""What the env's actions mean: the candidate velocity set behind ``Discrete(k)``.

Discrete action ``a`` is a velocity in the agent's goal frame (x toward the goal):
speed ``action_speeds[j] * v_pref`` at heading ``offsets[h]`` from the goal direction,
ordered speed-major; the last action is stopping. The default set (5 speeds x 9
headings within +-pi/3, plus stop: 46 actions) follows the lab's public CADRL, whose
candidate set (about 47) is headings within +-pi/3 of the goal direction at several
speeds plus the zero action. The continuous option takes a velocity in the goal frame in units of
v_pref, in [-1, 1]^2, its norm clipped to 1.
"""

from __future__ import annotations

import numpy as np

from crowdnav_gym.config import CrowdNavConfig


def heading_offsets(config: CrowdNavConfig) -> np.ndarray:
    """Heading offsets from the goal direction (rad) of the discrete set."""
    span = config.action_heading_span
    if config.action_headings == 1:
        return np.zeros(1)
    return np.linspace(-span, span, config.action_headings)


def unit_actions(config: CrowdNavConfig) -> np.ndarray:
    """The discrete set as goal-frame velocities in units of v_pref: (k, 2)."""
    offs = heading_offsets(config)
    speeds = np.asarray(config.action_speeds, dtype=np.float64)
    vx = (speeds[:, None] * np.cos(offs)[None, :]).ravel()
    vy = (speeds[:, None] * np.sin(offs)[None, :]).ravel()
    grid = np.stack([vx, vy], axis=1)
    return np.concatenate([grid, np.zeros((1, 2))], axis=0)


def num_actions(config: CrowdNavConfig) -> int:
    return len(config.action_speeds) * config.action_headings + 1


def to_world(unit_vel: np.ndarray, theta: np.ndarray, v_pref: np.ndarray) -> np.ndarray:
    """Goal-frame velocities in units of v_pref (m, 2) to world-frame m/s, for agents
    whose goal directions are ``theta`` (rad) and preferred speeds ``v_pref`` (m/s)."""
    c, s = np.cos(theta), np.sin(theta)
    ux, uy = unit_vel[:, 0] * v_pref, unit_vel[:, 1] * v_pref
    return np.stack([c * ux - s * uy, s * ux + c * uy], axis=1)


def clip_continuous(action: np.ndarray) -> np.ndarray:
    """Continuous actions (m, 2) with their norm clipped to 1 (at most v_pref)."""
    norm = np.hypot(action[:, 0], action[:, 1])
    return action / np.maximum(norm, 1.0)[:, None]
