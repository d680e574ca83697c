"""R = R_col + R_norm: the CADRL collision reward and the norm-inducing reward (eq. 6).

Both work on numpy arrays or torch tensors, so the env and the value lookahead score a
step with the same code.
"""

from __future__ import annotations

from typing import Any

from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.geometry import clip
from crowdnav_gym.norms import in_norm_set

Array = Any


def collision_reward(
    min_gap: Array, reached: Array, config: CrowdNavConfig, duration: float | None = None
) -> Array:
    """R_col of CADRL (Chen et al., ICRA 2017), judged on the step's least surface gap.

    ``reward_collision`` (-0.25) if the gap fell below 0 m during the step; else
    ``reward_goal`` (+1) on arrival; else, if the gap came within the
    ``comfort_distance`` c (0.2 m), ``-0.1 - (c - gap) / 2`` (``proximity_penalty``
    "monotone") or ``-0.1 - gap / 2`` ("literal", as CADRL prints it); else 0.
    ``min_gap`` in m, ``reached`` boolean.

    The proximity penalty is counted per ``config.penalty_interval`` seconds: a step of
    ``duration`` seconds (default: one whole interval) pays ``duration / interval`` of
    it, so the penalty for lingering close does not grow with the step rate. Arrival
    and collision are events, paid in full. Works on numpy arrays, torch tensors and
    Python floats alike.
    """
    share = 1.0 if duration is None else duration / config.penalty_interval
    collided = min_gap < 0.0
    close = min_gap < config.comfort_distance
    # Clipping first keeps an infinite gap (nobody around) from making 0 * inf = NaN.
    gap = clip(min_gap, 0.0, config.comfort_distance)
    if config.proximity_penalty == "monotone":
        gap = config.comfort_distance - gap
    r = close * (-0.1 - gap / 2.0) * share
    # "r + flag * (value - r)" selects without negating the flag, so the same line
    # serves numpy and torch masks and plain Python bools.
    r = r + reached * (config.reward_goal - r)
    return r + collided * (config.reward_collision - r)


def norm_reward(
    ego: Array, closest: Array, config: CrowdNavConfig, duration: float | None = None
) -> Array:
    """R_norm = q_n * I(s^jn in S_norm) (eq. 6), against the closest neighbour's block;
    like the proximity penalty, counted per ``config.penalty_interval`` seconds."""
    inside = in_norm_set(ego, closest, config.norm)
    if hasattr(inside, "to"):
        # A torch bool mask times a Python float is float32: -0.05 would become
        # -0.05000000075. Scale it in the state's own dtype.
        inside = inside.to(ego.dtype)
    return inside * norm_charge(config, duration)


def norm_charge(config: CrowdNavConfig, duration: float | None = None) -> float:
    """What ``duration`` seconds in a norm penalty set pay: q_n per penalty interval
    (default: one whole interval)."""
    share = 1.0 if duration is None else duration / config.penalty_interval
    return config.norm_penalty * share
