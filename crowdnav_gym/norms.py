"""The norm penalty sets of eq. 6-8, one implementation for rewards, lookahead and metrics.

Right-handed sets are eq. 6-8 exactly; the left-handed sets are their mirror image in
the x-axis, computed by mirroring the joint state and applying the right-handed test,
so left is the mirror of right by construction. The functions take numpy arrays or
torch tensors of any batch shape.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from crowdnav_gym.geometry import wrap_angle
from crowdnav_gym.joint_state import BON, DA, DG, OVX, OVY, PHI, PSI, PX, PY, VX, VY

Array = Any
NORM_KINDS = ("passing", "overtaking", "crossing")
#: The sets of eq. 6-8 apply only while the agent is farther than this from its goal (m).
GOAL_MARGIN = 3.0


def _is_torch(x: Array) -> bool:
    return type(x).__module__.startswith("torch")


def _arctan(x: Array) -> Array:
    if _is_torch(x):
        import torch

        return torch.arctan(x)
    return np.arctan(x)


def mirror(ego: Array, other: Array) -> tuple[Array, Array]:
    """Reflect an ego block (..., 6) and a neighbour block (..., 8) in the x-axis."""
    ego, other = ego * 1.0, other * 1.0  # copies, numpy or torch alike
    ego[..., VY] = -ego[..., VY]
    ego[..., PSI] = wrap_angle(-ego[..., PSI])
    other[..., PY] = -other[..., PY]
    other[..., OVY] = -other[..., OVY]
    other[..., PHI] = wrap_angle(-other[..., PHI])
    return ego, other


def right_handed_violations(ego: Array, other: Array) -> dict[str, Array]:
    """Membership of the right-handed penalty sets S_pass, S_ovtk, S_cross (eq. 6-8).

    ``ego`` (..., 6) is the agent's block, ``other`` (..., 8) the closest neighbour's
    block of the joint state. Only a real neighbour (b~on = 1) counts.
    """
    far = (ego[..., DG] > GOAL_MARGIN) & (other[..., BON] > 0.5)
    px, py = other[..., PX], other[..., PY]
    dphi = wrap_angle(other[..., PHI] - ego[..., PSI])
    speed = (ego[..., VX] ** 2 + ego[..., VY] ** 2) ** 0.5
    other_speed = (other[..., OVX] ** 2 + other[..., OVY] ** 2) ** 0.5
    passing = far & (px > 1) & (px < 4) & (py > -2) & (py < 0) & (abs(dphi) > 3 * math.pi / 4)
    overtaking = (
        far
        & (px > 0)
        & (px < 3)
        & (speed > other_speed)
        & (py > 0)
        & (py < 1)
        & (abs(dphi) < math.pi / 4)
    )
    # phi~_rot = atan((v~x - v_x) / (v~y - v_y)), the paper's one-argument arctangent;
    # 0/0 gives NaN, which fails the comparison, as no relative rotation should.
    with np.errstate(divide="ignore", invalid="ignore"):
        phi_rot = _arctan((other[..., OVX] - ego[..., VX]) / (other[..., OVY] - ego[..., VY]))
    crossing = (
        far
        & (other[..., DA] < 2)
        & (phi_rot > 0)
        & (dphi > -3 * math.pi / 4)
        & (dphi < -math.pi / 4)
    )
    return {"passing": passing, "overtaking": overtaking, "crossing": crossing}


def violations(ego: Array, other: Array, norm: str) -> dict[str, Array]:
    """Penalty-set membership for ``norm`` = ``"right"`` or ``"left"``, per kind."""
    if norm == "right":
        return right_handed_violations(ego, other)
    if norm == "left":
        return right_handed_violations(*mirror(ego, other))
    raise ValueError(f"norm {norm!r}; allowed: 'left' | 'right'")


def in_norm_set(ego: Array, other: Array, norm: str) -> Array:
    """I(s^jn in S_norm) of eq. 6 (False everywhere for ``norm="none"``)."""
    if norm == "none":
        return ego[..., DG] != ego[..., DG]  # all False, numpy or torch alike
    v = violations(ego, other, norm)
    return v["passing"] | v["overtaking"] | v["crossing"]
