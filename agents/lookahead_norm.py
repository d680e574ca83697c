"""R_norm over the lookahead's horizon (eq. 6-8), numpy: the penalty sets tested at every
norm sample time of each agent's horizon, and the cheap test of where R_norm is zero."""

from __future__ import annotations

import math
from typing import Any, cast

import numpy as np

from agents.lookahead_base import LookaheadBase, _ActionTerms
from crowdnav_gym.geometry import wrap_angle
from crowdnav_gym.joint_state import (
    BON,
    DA,
    DG,
    EGO_DIM,
    OTHER_DIM,
    OVX,
    OVY,
    PHI,
    PSI,
    PX,
    PY,
    VPREF,
)
from crowdnav_gym.norms import GOAL_MARGIN, SIDES, violations_of
from crowdnav_gym.rewards import norm_charge

#: No penalty set of eq. 6-8 reaches beyond this distance (m): max |p~| over the sets.
NORM_REACH = math.hypot(4.0, 2.0)
#: Up to this many neighbour slots, the norm sampling skips the test of which of them
#: can come within reach: for a query's few slots the test costs more than it saves.
_FEW_SLOTS = 3
#: The neighbour fields that stay as observed over the horizon and that eq. 6-8 read.
_HELD_FIELDS = [OVX, OVY, PHI, BON]


class NormOverHorizon(LookaheadBase):
    """R_norm of :meth:`step`'s numpy path, and :meth:`norm_penalty` on its own."""

    def norm_penalty(
        self, js: np.ndarray, rows: np.ndarray | None = None, acts: np.ndarray | None = None
    ) -> np.ndarray:
        """R_norm over the horizon (numpy): of every candidate action of every joint
        state (B, A), or of the env's candidate ``acts[i]`` in state ``js[rows[i]]`` (N,).
        The same values, bit for bit, as those :meth:`step` adds to its rewards."""
        if self.config.norm == "none":
            return np.zeros((js.shape[0], self.num_actions) if rows is None else (len(rows),))
        terms = self._action_terms(self.actions_np)
        if rows is None and self.compiled_norm_for(js):
            return self._compiled_penalties(js, terms)
        if rows is None:
            ax, ay, heading, moving = terms.ax, terms.ay, terms.heading, terms.moving
        else:
            # Each (state, action) pair is a state of its own with one action.
            js = js[rows]
            ax, ay = terms.ax[acts][:, None], terms.ay[acts][:, None]
            heading, moving = terms.heading[acts][:, None], terms.moving[acts][:, None]
        vp = js[:, VPREF, None]
        ux, uy = ax * vp, ay * vp
        heading = np.where(moving, heading, js[:, PSI, None])
        dt = self.horizons(vp)
        penalty = self._norm_over_horizon(heading, ux, uy, js[:, DG, None], None, dt, js)
        if penalty is None:
            penalty = np.zeros(ux.shape)
        return penalty if rows is None else penalty[:, 0]

    def _norm_over_horizon(
        self,
        heading: np.ndarray,
        ux: np.ndarray,
        uy: np.ndarray,
        dg: np.ndarray,
        old: np.ndarray | None,
        dt: Any,
        js: np.ndarray,
    ) -> np.ndarray | None:
        """R_norm of every action (B, A) over the horizons ``dt`` (a number or (B, 1)),
        from each action's heading (standing still keeps the agent's) and velocity
        (B, A), d_g (B, 1) and the neighbours' blocks ``old`` (8, K, B, 1), fields first,
        of the joint states ``js`` (B, D) (None: taken from ``js`` where needed):
        at each sample time t within the agent's horizon the
        joint state with the closest neighbour is predicted (action held, neighbours at
        their observed velocity, the goal frame of time t) and tested against the
        penalty sets; each sample in a set pays q_n for its share of the horizon. None
        when no neighbour comes within reach of a set.

        Judged at the end of the horizon only, a pass on the wrong side that is over
        within the horizon would cost nothing, and one that is just beginning would
        cost the whole horizon's penalty. All sample times go through each array
        operation at once (a leading axis), and only the closest neighbour's block is
        rotated into the new frame. Where the compiled kernel is built, it does the same
        arithmetic element by element (:meth:`_compiled_norm_penalty`)."""
        if self.compiled_norm_for(js):
            return self._compiled_norm_penalty(heading, ux, uy, dt, js)
        if old is None:
            b, k = js.shape[0], (js.shape[1] - EGO_DIM) // OTHER_DIM
            old = js[:, EGO_DIM:].reshape(b, k, OTHER_DIM).transpose(2, 1, 0)[..., None]
        cfg, t = self.config, self._norm_t[: self._sample_count(dt)]  # (T, 1, 1)
        live = self._may_leave_goal_margin(dg, ux, uy, dt) & (old[BON] > 0.5).any(axis=0)
        if not bool(live.any()):
            return None
        if old.shape[1] > _FEW_SLOTS:
            speed = math.sqrt(float((ux * ux + uy * uy).max()))
            # Only slots that can come within reach of a set over the horizon matter:
            # the closest neighbour, if beyond reach, is in no set, whoever it is.
            reach = NORM_REACH + self._horizon_s * (
                speed + float(np.hypot(old[OVX], old[OVY]).max())
            )
            slots = (old[DA][..., 0] < reach).any(axis=1)
            if not bool(slots.any()):
                return None
            if not bool(slots.all()):
                old = old[:, slots]
        qx, qy = ux * t, uy * t  # (T, B, A)
        k, b = old.shape[1], ux.shape[0]
        shape = qx.shape
        # Relative positions (old frame) and squared distances in one block, so that one
        # gather picks all three for the closest neighbour.
        rel = np.empty((3, k, *shape))
        np.subtract(old[PX][:, None] + old[OVX][:, None] * t, qx, out=rel[0])  # (K, T, B, A)
        np.subtract(old[PY][:, None] + old[OVY][:, None] * t, qy, out=rel[1])
        np.add(rel[0] * rel[0], rel[1] * rel[1], out=rel[2])
        if not bool((rel[2] < NORM_REACH**2).any()):
            return None
        # The closest neighbour at each time, by linear index into the flattened blocks.
        n = qx.size
        pick = rel[2].reshape(k, n).argmin(axis=0)
        rxc, ryc, da2 = np.take(rel.reshape(3, k * n), pick * n + self._range(n), axis=1)
        slot = (pick.reshape(shape) * b + self._range(b)[:, None]).ravel()  # slot * B + row
        held = old[_HELD_FIELDS, :, :, 0].reshape(len(_HELD_FIELDS), k * b)
        cvx, cvy, cphi, cbon = np.take(held, slot, axis=1).reshape(-1, *shape)
        rxc, ryc = rxc.reshape(shape), ryc.reshape(shape)
        # Positions and velocities in the goal frame of time t, whose x-axis points from
        # the predicted position to the goal; the heading difference phi~ - psi is the
        # same in every frame.
        gx = dg - qx
        dgt = np.hypot(gx, qy)
        # cos and sin of the frame's angle; at the goal itself atan2's angle 0.
        at_goal = dgt == 0.0
        c = np.divide(gx, dgt, out=np.ones(shape), where=~at_goal)
        s = np.divide(-qy, dgt, out=np.zeros(shape), where=~at_goal)
        wx, wy = cvx - ux, cvy - uy  # the neighbour's velocity relative to the agent's
        sets = violations_of(
            dgt,
            0.0,
            0.0,
            c * rxc + s * ryc,
            c * ryc - s * rxc,
            c * wx + s * wy,
            c * wy - s * wx,
            np.sqrt(da2).reshape(shape),
            wrap_angle(cphi - heading),
            cbon,
            SIDES[cfg.norm],
            speeds=(ux * ux + uy * uy, cvx * cvx + cvy * cvy),
        )
        inside = sets["passing"] | sets["overtaking"] | sets["crossing"]
        if self.horizon_distance is not None:
            inside &= t <= dt  # each agent's samples up to its own horizon
        return inside.sum(axis=0) * norm_charge(cfg, self._norm_share)

    def _plus_norm(
        self,
        reward: np.ndarray,
        js: np.ndarray,
        terms: _ActionTerms,
        vp: np.ndarray,
        old: np.ndarray | None,
        dt: Any,
    ) -> np.ndarray:
        """The step's rewards ``reward`` (B, A) plus R_norm over the horizons ``dt``."""
        heading = np.where(terms.moving, terms.heading, js[:, PSI, None])
        ux, uy = terms.ax * vp, terms.ay * vp
        penalty = self._norm_over_horizon(heading, ux, uy, js[:, DG, None], old, dt, js)
        return reward if penalty is None else reward + penalty

    def norm_possible(self, js: np.ndarray) -> np.ndarray:
        """(B,) whether R_norm may be nonzero for some candidate action of joint state
        ``js[i]`` (numpy); where False it is zero for every action, bit for bit as
        :meth:`norm_penalty` computes it, at a few array operations instead of a few
        dozen. The sets of eq. 6-8 need a real closest neighbour and an agent farther
        than ``GOAL_MARGIN`` from its goal. On the states agent 0 meets in the rollouts
        of ``benchmarks/policy_speed.py``, 48 % are settled so (209 of 435, nearly all
        within 3 m of the goal)."""
        if self.config.norm == "none":
            return np.zeros(js.shape[0], dtype=bool)
        k = (js.shape[1] - EGO_DIM) // OTHER_DIM
        # An array (numpy's stubs allow a scalar for any axis)
        possible = cast(np.ndarray, (js[:, EGO_DIM + BON :: OTHER_DIM][:, :k] > 0.5).any(axis=1))
        near = possible & (js[:, DG] < GOAL_MARGIN - 1e-9)
        if bool(near.any()):
            # Only agents already within the margin need their actions' reach.
            terms = self._action_terms(self.actions_np)
            vp, dg = js[near, VPREF, None], js[near, DG, None]
            ux, uy = terms.ax * vp, terms.ay * vp
            possible[near] = self._may_leave_goal_margin(dg, ux, uy, self.horizons(vp))[:, 0]
        return possible

    def _may_leave_goal_margin(
        self, dg: np.ndarray, ux: np.ndarray, uy: np.ndarray, dt: Any
    ) -> np.ndarray:
        """(B, 1) whether an agent at ``dg`` (B, 1) under some action of velocities
        ``ux``, ``uy`` (B, A) can be farther than ``GOAL_MARGIN`` from its goal at a
        norm sample time within horizons ``dt``. Its distance to the goal is convex in
        time along a held velocity, so over the samples it is at most the larger of d_g
        and the distance at the last sample time; the margin covers the rounding."""
        far = dg >= GOAL_MARGIN - 1e-9
        if bool(far.all()):
            return far
        t = self._norm_times[self._sample_count(dt) - 1]
        last = np.hypot(dg - ux * t, uy * t).max(axis=1, keepdims=True)
        return far | (last >= GOAL_MARGIN - 1e-9)

    def _range(self, n: int) -> np.ndarray:
        """np.arange(n), cached."""
        if n not in self._ranges:
            self._ranges[n] = np.arange(n)
        return self._ranges[n]
