"""The numpy step of :class:`agents.lookahead.Lookahead` (the policies' query path): next
joint states, R_col with arrival and contact timed within the horizon, and which actions
collide soon."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from agents.fast_inference import fold
from agents.lookahead_base import Array, LookaheadBase
from crowdnav_gym.geometry import (
    disc_entry_fraction,
    min_distance_over_step,
    relative_motion,
    segment_fraction,
    time_to_contact,
    time_within,
    wrap_angle,
)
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
    PSI,
    PX,
    PY,
    VPREF,
    VX,
    VY,
    R,
)
from crowdnav_gym.rewards import collision_reward


class NumpyStep(LookaheadBase):
    """:meth:`step`, and on numpy input its query path."""

    def step(
        self, js: Array, actions: Array | None = None, norm: bool = True
    ) -> tuple[Array, Array, Array, Array]:
        """Next joint states (B, A, D), rewards (B, A), discounts (B, A) and terminal
        flags (B, A) for joint states ``js`` (B, D) under unit-velocity ``actions`` (A, 2)
        (goal frame, units of v_pref; default: the env's candidate set). numpy in,
        numpy out; torch in, torch out. ``norm=False`` leaves R_norm out of the numpy
        rewards (see :meth:`norm_penalty`)."""
        if not isinstance(js, torch.Tensor):
            return self._step_numpy(js, self.actions_np if actions is None else actions, norm)
        return self._step_torch(js, self.actions.to(js.dtype) if actions is None else actions)

    def _step_numpy(
        self, js: np.ndarray, actions: np.ndarray, norm: bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`step` for numpy input: the same quantities as the generic path (tests
        hold the two together) with the same floating-point operations, arranged for
        numpy's per-operation cost, which on a query's few hundred elements sets the
        time. Every quantity is a contiguous block, fields first: (B, A) per action,
        (K, B, A) per action and neighbour slot, so that element-wise operations meet
        operands of one shape or broadcast along a leading axis (several times cheaper
        than broadcasting along a trailing one or striding through interleaved fields);
        the blocks are interleaved into the joint-state layout once, at the end. The
        relative motion's quadratic is shared, and each term is computed only where it
        can occur."""
        terms = self._action_terms(actions)
        if self._kernel_ready(
            (js, terms.ax, terms.ay, terms.heading), (terms.moving,), kernel="step"
        ):
            nxt, reward, discount, terminal = self._compiled_step(js, terms)
            if norm and self.config.norm != "none":
                vp = js[:, VPREF, None]
                reward = self._plus_norm(reward, js, terms, vp, None, self.horizons(vp))
            return nxt, reward, discount, terminal
        cfg = self.config
        b, d = js.shape
        k = (d - EGO_DIM) // OTHER_DIM
        na = actions.shape[0]
        vp, dg, r = js[:, VPREF, None], js[:, DG, None], js[:, R, None]  # (B, 1)
        dt = self.horizons(vp)  # a number, or (B, 1)
        ux, uy = terms.ax * vp, terms.ay * vp  # (B, A) m/s in the old frame
        qx, qy = ux * dt, uy * dt
        gx = dg - qx
        ego = np.empty((EGO_DIM, b, na))
        np.hypot(gx, qy, out=ego[DG])
        theta = np.arctan2(-qy, gx)  # the new goal frame's angle in the old one
        c, s = np.cos(theta), np.sin(theta)
        ego[VPREF], ego[R] = vp, r
        np.add(c * ux, s * uy, out=ego[VX])
        np.subtract(c * uy, s * ux, out=ego[VY])
        # A unit action's own heading; standing still keeps the agent's heading.
        ego[PSI] = wrap_angle(np.where(terms.moving, terms.heading, js[:, PSI, None]) - theta)

        old = js[:, EGO_DIM:].reshape(b, k, OTHER_DIM).transpose(2, 1, 0)[..., None]
        px, py, ovx, ovy = old[PX], old[PY], old[OVX], old[OVY]  # (K, B, 1)
        rx = (px + ovx * dt) - qx  # (K, B, A), old frame
        ry = (py + ovy * dt) - qy
        nb = np.empty((OTHER_DIM, k, b, na))
        np.add(c * rx, s * ry, out=nb[PX])
        np.subtract(c * ry, s * rx, out=nb[PY])
        np.add(c * ovx, s * ovy, out=nb[OVX])
        np.subtract(c * ovy, s * ovx, out=nb[OVY])
        nb[OR], nb[BON] = old[OR], old[BON]
        np.hypot(rx, ry, out=nb[DA])
        nb[PHI] = wrap_angle(old[PHI] - theta)
        nxt = np.empty((b, na, d))
        nxt[..., :EGO_DIM] = ego.transpose(1, 2, 0)
        nxt[..., EGO_DIM:].reshape(b, na, k, OTHER_DIM)[:] = nb.transpose(2, 3, 1, 0)

        reward, terminal = self._step_reward(qx, qy, dg, vp, r, old, ux, uy, terms.max_speed, dt)
        if norm and cfg.norm != "none":
            reward = self._plus_norm(reward, js, terms, vp, old, dt)
        discount = np.empty((b, na))
        discount[:] = self.gamma ** (dt * vp)
        return nxt, reward, discount, terminal

    def _step_reward(
        self,
        qx: np.ndarray,
        qy: np.ndarray,
        dg: np.ndarray,
        vp: np.ndarray,
        r: np.ndarray,
        old: np.ndarray,
        ux: np.ndarray,
        uy: np.ndarray,
        max_speed: float,
        dt: Any,
    ) -> tuple[np.ndarray, np.ndarray]:
        """R_col of every action (B, A) and whether it ends the episode, from the step
        ``q`` (B, A) over the horizons ``dt`` (a number or (B, 1)) and the neighbours'
        blocks ``old`` (8, K, B, 1), fields first."""
        cfg = self.config
        px, py, ovx, ovy = old[PX], old[PY], old[OVX], old[OVY]
        # Least surface gap over the step to every real neighbour (old frame), w the
        # neighbour's velocity relative to the agent; the relative motion's quadratic
        # serves the contact and proximity times below too.
        wx, wy = ovx - ux, ovy - uy  # (K, B, A)
        motion = relative_motion(px, py, wx, wy)
        reach = old[OR] + r  # (K, B, 1)
        real = old[BON] > 0.5
        # With every slot real (in a crowd), masking out virtual slots is the identity.
        every = bool(real.all())
        arrives, frac = self._arrival(qx, qy, dg, vp, max_speed, dt)
        # Over a horizon of several steps, an agent that arrives leaves the scene where it
        # enters the goal tolerance: the gaps, near misses and contacts of its step count
        # until then, as the env's steps would count them.
        until: Any = dt
        if self._long and arrives is not None and bool(arrives.any()):
            until = np.where(arrives, frac * dt, dt)
        dist = min_distance_over_step(px, py, wx, wy, until, motion)
        # A virtual slot's reach of -inf makes its gap +inf, out of every minimum.
        min_gap = fold(np.minimum, dist - (reach if every else np.where(real, reach, -np.inf)))
        collided = min_gap < 0.0
        reached = np.zeros(min_gap.shape, dtype=bool) if arrives is None else arrives & ~collided
        any_close = bool((min_gap < cfg.comfort_distance).any())
        any_reached = arrives is not None and bool(reached.any())
        close_for: Any = dt
        if self._long and any_close:
            near = time_within(px, py, wx, wy, reach + cfg.comfort_distance, until, motion)
            close_for = fold(np.maximum, near if every else np.where(real, near, 0.0))
        if self._long:
            # The goal's reward, worth gamma^(t v_pref) at the time t of arrival, comes on
            # top of what the way there costs: a pass within the comfort distance on the
            # way to the goal pays its penalty as the env's steps before arrival would.
            reward = (
                collision_reward(min_gap, False, cfg, close_for)
                if any_close
                else np.zeros(min_gap.shape)
            )
            if any_reached:
                reward = reward + reached * (cfg.reward_goal * self.gamma ** (frac * dt * vp))
        elif any_close or any_reached:
            reward = collision_reward(min_gap, reached, cfg, close_for)
        else:
            reward = np.zeros(min_gap.shape)
        # A collision is a near miss too: without one, no action collides.
        if self._long and any_close and bool(collided.any()):
            contact = time_to_contact(px, py, wx, wy, reach, until, motion)
            contact = fold(np.minimum, contact if every else np.where(real, contact, dt + 1.0))
            reward = reward * (1.0 + collided * (self.gamma ** (contact * vp) - 1.0))
        return reward, reached | collided

    def _arrival(
        self,
        qx: np.ndarray,
        qy: np.ndarray,
        dg: np.ndarray,
        vp: np.ndarray,
        max_speed: float,
        dt: Any,
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Whether each step (B, A) comes within the goal tolerance, as the world judges
        arrival (the point of the step nearest the goal), and the fraction of the step at
        which the tolerance disc is entered; (None, None) when no state is near enough its
        goal for any action to arrive (the common case, at a few array operations instead
        of a dozen). A step that collides first does not arrive (the caller's test).

        Arrival is timed at the disc's edge, as the values beyond the horizon are (the
        env pays +1 in the step that enters it; :meth:`free_run_values`). Timed at the
        point nearest the goal instead, a step aimed past the goal would pass that point
        sooner than a straight one and win: a lone agent veered off in its last metre
        and lost 0.05 s at 1 m/s, 0.13 s at 0.34 m/s."""
        # No point of a step of length <= max_speed * vp * dt comes nearer the goal than
        # dg - max_speed * vp * dt; the margin covers the rounding of these bounds.
        if bool((dg - vp * (max_speed * dt) > self.config.goal_tolerance + 1e-9).all()):
            return None, None
        frac = segment_fraction(0.0, 0.0, qx, qy, dg, 0.0)
        tol = self.config.goal_tolerance
        arrives = np.hypot(qx * frac - dg, qy * frac) <= tol
        return arrives, disc_entry_fraction(0.0, 0.0, qx, qy, dg, 0.0, tol)

    def collisions(self, js: np.ndarray, within: float) -> np.ndarray:
        """(B, A) whether each candidate action of the joint states ``js`` (B, D, numpy)
        meets a real neighbour within ``within`` seconds of its horizon, the neighbours
        held at their velocity, before its step arrives at the goal (as :meth:`step`
        judges contact and arrival)."""
        terms = self._action_terms(self.actions_np)
        vp, dg, r = js[:, VPREF, None], js[:, DG, None], js[:, R, None]
        dt = self.horizons(vp)
        # The step's own arithmetic (_step_numpy), so that arrival is judged as there.
        ux, uy = terms.ax * vp, terms.ay * vp
        arrives, frac = self._arrival(ux * dt, uy * dt, dg, vp, terms.max_speed, dt)
        b, k = js.shape[0], (js.shape[1] - EGO_DIM) // OTHER_DIM
        old = js[:, EGO_DIM:].reshape(b, k, OTHER_DIM).transpose(2, 1, 0)[..., None]
        wx, wy = old[OVX] - ux, old[OVY] - uy  # (K, B, A)
        until = np.minimum(dt, within) + np.zeros_like(ux)
        # As _step_reward: only over a horizon of several steps does arrival end it.
        if arrives is not None and self._long:
            until = np.where(arrives, np.minimum(frac * dt, until), until)
        contact = time_to_contact(old[PX], old[PY], wx, wy, old[OR] + r, until)
        return ((contact <= until) & (old[BON] > 0.5)).any(axis=0)
