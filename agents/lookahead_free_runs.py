"""What a next state is worth without the network: the straight run to the goal where it
meets nobody (:meth:`FreeRuns.free_run_values`), and the run's value as a bound on every
state's (:meth:`FreeRuns.value_bound`)."""

from __future__ import annotations

import numpy as np
import torch

from agents.lookahead_base import Array, LookaheadBase
from agents.lookahead_norm import NORM_REACH
from crowdnav_gym.geometry import clip
from crowdnav_gym.joint_state import (
    BON,
    DA,
    DG,
    EGO_DIM,
    OR,
    OTHER_DIM,
    OVX,
    OVY,
    PHI,
    PX,
    PY,
    VPREF,
    R,
)
from crowdnav_gym.norms import GOAL_MARGIN, SIDES, straight_run_meets_sets


class FreeRuns(LookaheadBase):
    """The values of next states that the network is not asked for, and their bound."""

    def free_run_values(self, nxt: Array) -> tuple[Array, Array] | None:
        """Where the value of a joint state is known without the network: (mask, values)
        over joint states ``nxt`` (..., D), numpy or torch, or None when the option is off.

        Holonomic agents may take any velocity at once, so an agent whose straight run to
        the goal at preferred speed meets nobody reaches it in d_g / v_pref, and no way is
        worth more than that run: gamma^(max(d_g - goal tolerance, 0)), arriving within
        the tolerance as the world judges arrival, with no penalty on the way. The run is
        taken as meeting nobody when its least surface gap to every real neighbour, held
        at the observed velocity (the lookahead's model of the others), is at least
        ``free_run_clearance``, and, under a norm, it meets no neighbour in a penalty set
        of eq. 6-8 on the way (:func:`crowdnav_gym.norms.straight_run_meets_sets`): a run
        clear of contact may still cross within the 2 m of the crossing set or pass on
        the wrong side (with a 1 m gap alone, SA-CADRL(rh) crossed right-handed in 73 %
        of Table 1's 2-agent trajectories instead of 79 %). Before that test, a run
        under a norm had to keep its centre NORM_REACH (4.5 m) from every neighbour while
        farther than 3 m from the goal, which left twice as many next states to the
        network (6,670 against 3,365 of the 17,202 that the rollout states of
        ``benchmarks/policy_speed.py`` lead to, SA-CADRL(rh)).
        Where it holds, the network's estimate is only noise on that value: a lone agent
        with the then-shipped SA-CADRL(rh) weights lost 0.27 s on average on 80 straight runs
        (0.66 s for v_pref < 0.6 m/s, holding a heading 15 degrees off its goal, worth
        0.003 more to the network), and 0.06 s with the run's value (nothing once arrival was
        timed at the goal tolerance, :meth:`_arrival`)."""
        if self.free_run_clearance is None:
            return None
        k = (nxt.shape[-1] - EGO_DIM) // OTHER_DIM
        if self._kernel_ready((nxt,), kernel="step") and (
            self.config.norm == "none" or self._kernel_ready((nxt,))
        ):
            return self._compiled_free_runs(nxt, k)
        nb = nxt[..., EGO_DIM:].reshape(*nxt.shape[:-1], k, OTHER_DIM)
        dg, vp, r = nxt[..., DG, None], nxt[..., VPREF, None], nxt[..., R, None]
        run = clip(dg - self.config.goal_tolerance, 0.0, None)
        # The centre distance each real neighbour must keep.
        reach = self.free_run_clearance + nb[..., OR] + r
        virtual = nb[..., BON] <= 0.5
        values = self.value_bound(nxt)
        # A run that starts too near a neighbour is not free: in a query among neighbours
        # that is every row, and this settles it before the run's geometry.
        starts_clear = ((nb[..., DA] >= reach) | virtual).all(-1)
        if not bool(starts_clear.any()):
            return starts_clear, values
        # Relative to the agent running along +x at v_pref for run / v_pref seconds: the
        # closest approach at t = -(p . w) / |w|^2, within the run.
        px, py, wy = nb[..., PX], nb[..., PY], nb[..., OVY]
        wx = nb[..., OVX] - vp
        t = clip(-(px * wx + py * wy) / clip(wx * wx + wy * wy, 1e-18, None), 0.0, None)
        t = (np.minimum if isinstance(t, np.ndarray) else torch.minimum)(t, run / vp)
        x, y = px + wx * t, py + wy * t
        dist = (x * x + y * y) ** 0.5
        clear = ((dist >= reach) | virtual).all(-1)
        if self.config.norm == "none":
            return clear, values
        if self._kernel_ready((nxt, dist), (clear,)):
            # The same test in C, row by row (agents/_norm_kernel.c).
            self._compiled_run_sets(nxt, dist, clear)
            return clear, values
        # Nor may R_norm fire on the way. Only a neighbour that comes within NORM_REACH
        # of a clear run can be in a set, and only a real one while the agent is farther
        # than GOAL_MARGIN from its goal; the exact test runs on those alone.
        near = clear[..., None] & (dist < NORM_REACH) & ~virtual & (dg > GOAL_MARGIN)
        if not bool(near.any()):
            return clear, values
        o, per_slot = nb[near], 0.0 * px
        meets = straight_run_meets_sets(
            (dg + per_slot)[near],
            (vp + per_slot)[near],
            o[:, PX],
            o[:, PY],
            o[:, OVX],
            o[:, OVY],
            o[:, PHI],
            o[:, BON],
            SIDES[self.config.norm],
        )
        hit = near & False  # all False, numpy or torch alike
        hit[near] = meets
        return clear & ~hit.any(-1), values

    def value_bound(self, nxt: Array) -> Array:
        """gamma^(max(d_g - goal tolerance, 0)) of joint states ``nxt`` (..., D), numpy or
        torch: what the straight run to the goal at preferred speed is worth, and an
        upper bound on the value of any state (eq. 2, V = E[sum gamma^(t v_pref) R_t]):
        the goal's reward of 1 comes no sooner than that run arrives, and every other
        reward is a penalty (R_col, R_norm <= 0).

        The networks' regression exceeds it for 1-8 % of the next states they score on
        2- and 4-agent test cases. Where every candidate is over its bound, the bound
        ranks them by how near they leave the goal, and the network's error no longer
        does: SA-CADRL(none) stood 3.6 s in a 2-agent crossing with nobody in its way,
        valuing standing 0.003 above walking on, both 0.03 above the bound."""
        run = clip(nxt[..., DG] - self.config.goal_tolerance, 0.0, None)
        return self.gamma**run
