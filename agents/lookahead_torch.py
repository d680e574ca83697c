"""The torch step of :class:`agents.lookahead.Lookahead`: the generic, differentiable path
(any device), held by the tests to the numpy path's results."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from agents.lookahead_base import LookaheadBase
from agents.lookahead_norm import NORM_REACH
from crowdnav_gym.geometry import (
    disc_entry_fraction,
    min_distance_over_step,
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
    R,
)
from crowdnav_gym.rewards import collision_reward, norm_reward


class TorchStep(LookaheadBase):
    """:meth:`step` on torch tensors."""

    def _step_torch(
        self, js: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`step` on torch tensors: differentiable, on any device."""
        cfg = self.config
        b, d = js.shape
        k = (d - EGO_DIM) // OTHER_DIM
        ego = js[:, None, :EGO_DIM]  # (B, 1, 6)
        nb = js[:, None, EGO_DIM:].reshape(b, 1, k, OTHER_DIM)  # (B, 1, K, 8)
        vp, dg, r = ego[..., VPREF], ego[..., DG], ego[..., R]
        dt = self.horizons(vp)  # a number, or (B, 1)
        # The horizon against (B, A, K) blocks.
        dt_k = dt[..., None] if isinstance(dt, torch.Tensor) else dt
        ux, uy = actions[:, 0] * vp, actions[:, 1] * vp  # (B, A) m/s in the old frame
        qx, qy = ux * dt, uy * dt
        full = 0.0 * ux  # (B, A) zeros, to broadcast (B, 1) columns
        new_ego, new_nb = self._blocks_torch(ego, nb, ux, uy, dt)
        nxt = torch.cat([new_ego, new_nb.reshape(b, ux.shape[1], k * OTHER_DIM)], -1)
        px, py, ovx, ovy = nb[..., PX], nb[..., PY], nb[..., OVX], nb[..., OVY]  # (B, 1, K)
        zk = 0.0 * new_nb[..., PX]  # (B, A, K) zeros

        frac = segment_fraction(full, full, qx, qy, dg + full, full)
        to_goal = ((qx * frac - dg) ** 2 + (qy * frac) ** 2) ** 0.5
        arrives = to_goal <= cfg.goal_tolerance
        # Over a horizon of several steps an arriving agent leaves where it enters the
        # goal tolerance: its gaps count until then (as in the numpy path).
        until: Any = dt_k
        if self._long:
            entry = disc_entry_fraction(full, full, qx, qy, dg + full, full, cfg.goal_tolerance)
            if bool(arrives.any()):
                until = torch.where(arrives, entry * dt, full + dt)[..., None]  # (B, A, 1)
        # Least surface gap over the step to every real neighbour (old frame).
        dist = min_distance_over_step(px, py, ovx - ux[..., None], ovy - uy[..., None], until)
        gap = torch.where(nb[..., BON] > 0.5, dist - nb[..., OR] - r[..., None], zk + np.inf)
        min_gap = gap.min(-1).values
        collided = min_gap < 0.0
        reached = arrives & ~collided
        close_for = dt
        if self._long and bool((min_gap < cfg.comfort_distance).any()):
            # A near miss lasts only part of a long horizon: charged for the whole of
            # it, the proximity penalty (-0.1 - (c - gap)/2 per penalty interval, -0.25 at
            # contact with the policies' c = 0.3 m) would reach -1.0 over 2 s and outweigh
            # a collision (-0.25), so the lookahead would prefer contact to a close pass.
            # Charge the time actually spent close.
            near = time_within(
                px,
                py,
                ovx - ux[..., None],
                ovy - uy[..., None],
                nb[..., OR] + r[..., None] + cfg.comfort_distance,
                until,
            )
            close_for = torch.where(nb[..., BON] > 0.5, near, zk).max(-1).values
        if self._long:
            # Over a horizon of several steps, arrival and collision are worth
            # gamma^(t v_pref) at the time t they happen: the faster way to the goal
            # wins, and where every action is predicted to collide, the latest contact.
            # The goal's reward comes on top of what the way there costs.
            reward = collision_reward(min_gap, False, cfg, close_for)
            reward = reward + reached * (cfg.reward_goal * self.gamma ** (entry * dt * vp))
        else:
            reward = collision_reward(min_gap, reached, cfg, close_for)
        if self._long and bool(collided.any()):
            contact = time_to_contact(
                px, py, ovx - ux[..., None], ovy - uy[..., None], nb[..., OR] + r[..., None], until
            )
            # Virtual slots: later than any contact of any horizon.
            contact = torch.where(nb[..., BON] > 0.5, contact, zk + self._horizon_s + 1.0)
            contact = contact.min(-1).values
            reward = reward * (1.0 + collided * (self.gamma ** (contact * vp) - 1.0))
        if cfg.norm != "none":
            per_agent = isinstance(dt, torch.Tensor)
            for t in self._norm_times[: self._sample_count(dt)]:
                at_ego, at_nb = (
                    (new_ego, new_nb)
                    if not per_agent and t == dt
                    else self._blocks_torch(ego, nb, ux, uy, t)
                )
                # Every penalty set lies within 4.5 m (eq. 6-8): skip when nobody can be.
                if bool((at_nb[..., DA] < NORM_REACH).any()):
                    idx = at_nb[..., DA].argmin(dim=-1)[..., None, None]
                    closest = at_nb.gather(-2, idx.expand(*idx.shape[:-1], OTHER_DIM))[..., 0, :]
                    charge = norm_reward(at_ego, closest, cfg, self._norm_share)
                    # Only the agents whose horizon reaches the sample pay it.
                    reward = reward + (charge * (t <= dt) if per_agent else charge)
        discount = self.gamma ** (dt * vp) + full
        return nxt, reward, discount, reached | collided

    def _blocks_torch(
        self, ego: torch.Tensor, nb: torch.Tensor, ux: torch.Tensor, uy: torch.Tensor, t: float
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The ego blocks (B, A, 6) and neighbour blocks (B, A, K, 8) predicted ``t`` s
        ahead, every action (velocity ``ux``, ``uy`` (B, A), old frame) held and the
        neighbours moving at their observed velocity, in the new goal frame."""
        vp, dg, r = ego[..., VPREF], ego[..., DG], ego[..., R]
        qx, qy = ux * t, uy * t
        gx, gy = dg - qx, -qy
        theta = torch.atan2(gy, gx)  # the new goal frame's angle in the old one
        c, s = torch.cos(theta), torch.sin(theta)
        moving = (ux * ux + uy * uy) > 1e-12
        heading = torch.where(moving, torch.atan2(uy, ux), ego[..., PSI] + 0.0 * ux)
        full = 0.0 * ux
        new_ego = torch.stack(
            [
                (gx * gx + gy * gy) ** 0.5,
                vp + full,
                c * ux + s * uy,
                c * uy - s * ux,
                wrap_angle(heading - theta),
                r + full,
            ],
            -1,
        )

        px, py, ovx, ovy = nb[..., PX], nb[..., PY], nb[..., OVX], nb[..., OVY]  # (B, 1, K)
        cc, ss, qxx, qyy = c[..., None], s[..., None], qx[..., None], qy[..., None]
        tk = t[..., None] if isinstance(t, torch.Tensor) else t
        rx, ry = px + ovx * tk - qxx, py + ovy * tk - qyy  # (B, A, K), old frame
        zk = 0.0 * rx
        new_nb = torch.stack(
            [
                cc * rx + ss * ry,
                cc * ry - ss * rx,
                cc * ovx + ss * ovy,
                cc * ovy - ss * ovx,
                nb[..., OR] + zk,
                (rx * rx + ry * ry) ** 0.5,
                wrap_angle(nb[..., PHI] - theta[..., None]),
                nb[..., BON] + zk,
            ],
            -1,
        )
        return new_ego, new_nb
