"""The norm penalty sets of eq. 6-8, one implementation for rewards, lookahead and metrics.

Right-handed sets are eq. 6-8 exactly; the left-handed sets are their mirror image in
the x-axis: the same tests on the joint state reflected in the x-axis (tests hold them
to :func:`mirror` followed by the right-handed test). The functions take numpy arrays or
torch tensors of any batch shape.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from crowdnav_gym.geometry import clip, min_distance_over_step, segment_meets_box, wrap_angle
from crowdnav_gym.joint_state import BON, DA, DG, OVX, OVY, PHI, PSI, PX, PY, VX, VY

Array = Any
NORM_KINDS = ("passing", "overtaking", "crossing")
#: The sets of eq. 6-8 apply only while the agent is farther than this from its goal (m).
GOAL_MARGIN = 3.0


def mirror(ego: Array, other: Array) -> tuple[Array, Array]:
    """Reflect an ego block (..., 6) and a neighbour block (..., 8) in the x-axis."""
    ego, other = ego * 1.0, other * 1.0  # copies, numpy or torch alike
    ego[..., VY] = -ego[..., VY]
    ego[..., PSI] = wrap_angle(-ego[..., PSI])
    other[..., PY] = -other[..., PY]
    other[..., OVY] = -other[..., OVY]
    other[..., PHI] = wrap_angle(-other[..., PHI])
    return ego, other


#: Strict bounds on p~y of the passing (eq. 7) and overtaking (eq. 8) sets, per side. The
#: left sets test -p~y against the right sets' bounds, which is the test of p~y against
#: those bounds negated and swapped, exactly.
PY_BOUNDS = {1.0: ((-2.0, 0.0), (0.0, 1.0)), -1.0: ((0.0, 2.0), (-1.0, 0.0))}
#: Eq. 8's -3 pi / 4 < phi~ - psi < -pi / 4, per side (the left side reflects phi~ - psi).
CROSSING_DPHI = {1.0: (-3 * math.pi / 4, -math.pi / 4), -1.0: (math.pi / 4, 3 * math.pi / 4)}
#: A lateral offset p~y (m) or lateral velocity difference v~y - v_y (m/s) this small is
#: the goal frame's rounding (sin(pi) is 1.2e-16, not 0), not a side: it counts as 0, in
#: neither strict set of eq. 6-7 and with no sense of rotation for eq. 8. Without it, a
#: neighbour dead ahead fell in the left or the right passing set by the scene's
#: orientation, and a standing one in the crossing set by the sign of a zero.
ROUNDING = 1e-9


def _violations(ego: Array, other: Array, side: float) -> dict[str, Array]:
    """Eq. 6-8 on the blocks of a joint state (see :func:`violations_of`)."""
    return violations_of(
        ego[..., DG],
        ego[..., VX],
        ego[..., VY],
        other[..., PX],
        other[..., PY],
        other[..., OVX],
        other[..., OVY],
        other[..., DA],
        wrap_angle(other[..., PHI] - ego[..., PSI]),
        other[..., BON],
        side,
    )


def violations_of(
    dg: Array,
    vx: Array,
    vy: Array,
    px: Array,
    py: Array,
    ovx: Array,
    ovy: Array,
    da: Array,
    dphi: Array,
    bon: Array,
    side: float,
    speeds: tuple[Array, Array] | None = None,
) -> dict[str, Array]:
    """Eq. 6-8 from the fields they read: the agent's d_g and velocity, the closest
    neighbour's position, velocity, distance and b~on, and the heading difference
    ``dphi`` = phi~ - psi (wrapped); on the joint state reflected in the x-axis when
    ``side`` is -1. A caller that predicts joint states can pass just these fields.
    Eq. 6-8 read the velocities only as the two speeds and the relative velocity: with
    ``speeds`` = (|v|^2, |v~|^2) given, the velocities may be the neighbour's relative
    to the agent's (``vx = vy = 0``).

    The reflection negates the lateral coordinates (p~y, v_y, v~y) and the headings
    (psi, phi~); rather than copy and negate the blocks, the tests below use bounds
    mirrored for the quantities they read: p~y, the heading difference phi~ - psi and
    the lateral relative velocity of phi~_rot. The comparisons are those of eq. 6-8 with
    the paper's strict bounds, so the left sets are the right sets' mirror image exactly.
    """
    far = (dg > GOAL_MARGIN) & (bon > 0.5)
    py = py * (abs(py) > ROUNDING)  # rounding is 0, signed (see ROUNDING)
    # Where nobody is in front (passing, overtaking) or within 2 m (crossing), the
    # remaining tests cannot hold: skipping them is most of the saving on a query.
    ahead = far & (px > 0) & (px < 4)
    passing = overtaking = ahead
    if bool(ahead.any()):
        (pass_lo, pass_hi), (ovtk_lo, ovtk_hi) = PY_BOUNDS[side]
        adphi = abs(dphi)
        passing = ahead & (px > 1) & (py > pass_lo) & (py < pass_hi) & (adphi > 3 * math.pi / 4)
        # |v| > |v~| compared as squares: the square root is monotone.
        speed2, other_speed2 = speeds or (vx**2 + vy**2, ovx**2 + ovy**2)
        overtaking = (
            ahead
            & (px < 3)
            & (py > ovtk_lo)
            & (py < ovtk_hi)
            & (adphi < math.pi / 4)
            & (speed2 > other_speed2)
        )
    lo_phi, hi_phi = CROSSING_DPHI[side]
    crossing = far & (da < 2) & (dphi > lo_phi) & (dphi < hi_phi)
    if bool(crossing.any()):
        # phi~_rot = atan((v~x - v_x) / (v~y - v_y)) > 0 exactly when the ratio is > 0
        # (atan is odd and increasing; the paper's one-argument form). 0/0 gives NaN,
        # which fails the comparison, as no relative rotation should. The reflected
        # lateral velocity difference is formed as the mirror forms it, signed zeros
        # included.
        with np.errstate(divide="ignore", invalid="ignore"):
            dvy = ovy - vy if side > 0 else vy - ovy
            crossing = crossing & (abs(dvy) > ROUNDING) & ((ovx - vx) / dvy > 0)
    return {"passing": passing, "overtaking": overtaking, "crossing": crossing}


def straight_run_meets_sets(
    dg: Array,
    vp: Array,
    px: Array,
    py: Array,
    ovx: Array,
    ovy: Array,
    phi: Array,
    bon: Array,
    side: float,
) -> Array:
    """Whether an agent's straight run to its goal at preferred speed ``vp`` may meet
    each neighbour in a penalty set of eq. 6-8 (``side`` as :func:`violations_of`)
    while it is farther than ``GOAL_MARGIN`` from the goal: (..., K) from the agent's
    ``dg``, ``vp`` (..., 1) and the neighbours' fields (..., K), numpy or torch.

    On the run the agent's goal frame does not turn, its velocity is (v_pref, 0) and its
    heading 0, and the neighbour is held at its observed velocity (the lookahead's model
    of the others). So each set's heading, speed and phi~_rot conditions hold for the
    whole run or not at all, and its position conditions bound a box (passing,
    overtaking) or the 2 m disc (crossing) that the neighbour's relative motion, a
    straight line, either meets within the run or does not. The test may err only
    towards meeting: its bounds are closed, the sign of phi~_rot's ratio is read from
    the product of its terms, and every neighbour is taken as the closest."""
    far = (dg > GOAL_MARGIN) & (bon > 0.5)
    run = clip(dg - GOAL_MARGIN, 0.0, None) / vp
    wx, dphi = ovx - vp, wrap_angle(phi)
    adphi = abs(dphi)
    (pass_lo, pass_hi), (ovtk_lo, ovtk_hi) = PY_BOUNDS[side]
    lo_phi, hi_phi = CROSSING_DPHI[side]
    # The heading conditions pick at most one kind per neighbour, so one box test serves
    # passing and overtaking, each neighbour with its kind's box; the geometry of a kind
    # no neighbour has is skipped.
    passing = adphi >= 3 * math.pi / 4
    boxed = far & (passing | ((adphi <= math.pi / 4) & (vp * vp >= ovx * ovx + ovy * ovy)))
    if bool(boxed.any()):
        x_bounds = (passing * 1.0, 3.0 + passing * 1.0)  # passing (1, 4), overtaking (0, 3)
        y_bounds = (
            ovtk_lo + passing * (pass_lo - ovtk_lo),
            ovtk_hi + passing * (pass_hi - ovtk_hi),
        )
        boxed = boxed & segment_meets_box(px, py, wx, ovy, run, x_bounds, y_bounds)
    # phi~_rot > 0 needs side (v~x - v_x) (v~y - v_y) > 0.
    crossing = far & (dphi >= lo_phi) & (dphi <= hi_phi) & (wx * ovy * side >= 0.0)
    if bool(crossing.any()):
        crossing = crossing & (min_distance_over_step(px, py, wx, ovy, run) <= 2.0)
    return boxed | crossing


#: The ``side`` argument of :func:`violations_of` per norm.
SIDES = {"right": 1.0, "left": -1.0}


def violations(ego: Array, other: Array, norm: str) -> dict[str, Array]:
    """Membership of the penalty sets S_pass, S_ovtk, S_cross (eq. 6-8) of ``norm`` =
    ``"right"`` or ``"left"``, per kind. ``ego`` (..., 6) is the agent's block, ``other``
    (..., 8) the closest neighbour's block of the joint state; only a real neighbour
    (b~on = 1) counts."""
    if norm not in SIDES:
        raise ValueError(f"norm {norm!r}; allowed: 'left' | 'right'")
    return _violations(ego, other, SIDES[norm])


def in_norm_set(ego: Array, other: Array, norm: str) -> Array:
    """I(s^jn in S_norm) of eq. 6 (False everywhere for ``norm="none"``)."""
    if norm == "none":
        return ego[..., DG] != ego[..., DG]  # all False, numpy or torch alike
    v = violations(ego, other, norm)
    return v["passing"] | v["overtaking"] | v["crossing"]
