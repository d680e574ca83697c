"""One-step lookahead of eq. 3, batched in torch over agents and candidate actions.

For a batch of joint states (B, 6 + 8K) and the env's k candidate actions, one call
builds every next joint state (B, k, 6 + 8K), the reward of the step R_col + R_norm
(with the least surface gap over the step, judged as the world judges it) and the
discount gamma^(dt * v_pref); the value of an action is then
``reward + discount * V(next state)``, with no future value after arrival or collision.

Neighbours are propagated at their observed velocity (the paper's constant-velocity
model of the others for the lookahead); virtual agents stay virtual.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from crowdnav_gym.actions import unit_actions
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.geometry import min_distance_over_step, point_segment_distance, wrap_angle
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

#: Discount per metre travelled at preferred speed: 0.97 per 0.5 m, as the lab's public
#: SA-CADRL labels its values (gamma^(t * v_pref / 0.5) with gamma = 0.97).
GAMMA_PER_METRE = 0.97**2


@dataclass
class Lookahead:
    """Scores every candidate action of every joint state in one batch."""

    config: CrowdNavConfig
    gamma: float = GAMMA_PER_METRE

    def __post_init__(self) -> None:
        self.actions = torch.as_tensor(unit_actions(self.config), dtype=torch.float32)
        self.num_actions = self.actions.shape[0]

    def step(
        self, js: torch.Tensor, actions: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Next joint states (B, A, D), rewards (B, A), discounts (B, A) and terminal
        flags (B, A) for joint states ``js`` (B, D) under unit-velocity ``actions`` (A, 2)
        (goal frame, units of v_pref; default: the env's candidate set)."""
        cfg, dt = self.config, self.config.dt
        u = self.actions if actions is None else actions
        b, d = js.shape
        k = (d - EGO_DIM) // OTHER_DIM
        ego = js[:, None, :EGO_DIM]  # (B, 1, 6)
        nb = js[:, None, EGO_DIM:].reshape(b, 1, k, OTHER_DIM)  # (B, 1, K, 8)
        vp = ego[..., VPREF]
        ux, uy = u[None, :, 0] * vp, u[None, :, 1] * vp  # (B, A) m/s, old goal frame
        qx, qy = ux * dt, uy * dt
        gx, gy = ego[..., DG] - qx, -qy
        new_dg = (gx * gx + gy * gy) ** 0.5
        theta = torch.atan2(gy, gx)  # new frame's angle in the old frame
        c, s = torch.cos(theta), torch.sin(theta)

        moving = (ux * ux + uy * uy) > 1e-12
        heading = torch.where(moving, torch.atan2(uy, ux), ego[..., PSI].expand_as(ux))
        new_ego = torch.stack(
            [
                new_dg,
                vp.expand_as(ux),
                c * ux + s * uy,
                c * uy - s * ux,
                wrap_angle(heading - theta),
                ego[..., R].expand_as(ux),
            ],
            dim=-1,
        )

        px, py = nb[..., PX], nb[..., PY]  # (B, 1, K)
        ovx, ovy = nb[..., OVX], nb[..., OVY]
        rx = px + ovx * dt - qx[..., None]
        ry = py + ovy * dt - qy[..., None]
        cc, ss = c[..., None], s[..., None]
        rx, ry, ovx_n, ovy_n = (
            cc * rx + ss * ry,
            cc * ry - ss * rx,
            cc * ovx + ss * ovy,
            cc * ovy - ss * ovx,
        )
        shape = rx.shape  # (B, A, K)
        new_nb = torch.stack(
            [
                rx,
                ry,
                ovx_n,
                ovy_n,
                nb[..., OR].expand(shape),
                (rx * rx + ry * ry) ** 0.5,
                wrap_angle(nb[..., PHI] - theta[..., None]),
                nb[..., BON].expand(shape),
            ],
            dim=-1,
        )
        nxt = torch.cat([new_ego, new_nb.reshape(b, -1, k * OTHER_DIM)], dim=-1)

        # Least surface gap over the step to every real neighbour (old frame).
        dist = min_distance_over_step(px, py, ovx - ux[..., None], ovy - uy[..., None], dt)
        gap = dist - nb[..., OR] - ego[..., R][..., None]
        gap = torch.where(nb[..., BON] > 0.5, gap, torch.full_like(gap, float("inf")))
        min_gap = gap.min(dim=-1).values
        zero = torch.zeros_like(qx)
        to_goal = point_segment_distance(zero, zero, qx, qy, ego[..., DG].expand_as(qx), zero)
        reached = (to_goal <= cfg.goal_tolerance) & ~(min_gap < 0)
        reward = collision_reward(min_gap, reached, cfg)
        if cfg.norm != "none":
            closest = new_nb[..., DA].argmin(dim=-1)  # (B, A)
            idx = closest[..., None, None].expand(b, shape[1], 1, OTHER_DIM)
            reward = reward + norm_reward(new_ego, new_nb.gather(2, idx)[..., 0, :], cfg)
        discount = self.gamma ** (dt * vp).expand_as(ux)
        terminal = reached | (min_gap < 0)
        return nxt, reward, discount, terminal

    def action_values(self, value_net: torch.nn.Module, js: torch.Tensor) -> torch.Tensor:
        """R(s, u) + gamma^(dt v_pref) V(s_next) for every candidate action: (B, A)."""
        nxt, reward, discount, terminal = self.step(js)
        v = value_net(nxt)
        return reward + torch.where(terminal, torch.zeros_like(v), discount * v)
