"""Value networks for CADRL and SA-CADRL, and an SB3 features extractor.

All networks read the agent-centric joint state of :mod:`crowdnav_gym.joint_state`: a flat
float vector ``[ego (6), neighbour_1 (8), ..., neighbour_K (8)]`` with the ego block
``[d_g, v_pref, v_x, v_y, psi, r]`` and neighbour blocks
``[p~x, p~y, v~x, v~y, r~, d~a, phi~, b~on]`` (metres, m/s, radians; ``b~on`` is 1 for a
real agent and 0 for a virtual one).

- :class:`SymmetricValueNet`: the SA-CADRL symmetric multiagent value network (paper,
  Fig. 4) for any number ``K`` of neighbour slots.
- :class:`CADRLValueNet`: the two-agent CADRL value network (Chen et al., ICRA 2017).
- :class:`SymmetricFeaturesExtractor`: the symmetric layers and max-pool of
  :class:`SymmetricValueNet` as a Stable-Baselines3 features extractor.

Input normalisation
-------------------
The raw features have very different scales (distances up to ~15 m, angles up to pi, a
0/1 flag), which slows training of a plain MLP noticeably. Every network therefore starts
with a fixed, non-learned affine map ``(x - offset) / scale`` per feature, stored as
buffers (so it travels with the state dict but is never touched by the optimiser). The
defaults, chosen so that the paper's test-case ranges (radius in [0.2, 0.5] m, preferred
speed in [0.3, 1.8] m/s, Sec. V) land in about [-1, 1]:

========  ======  =====  =================================================
feature   offset  scale  why
========  ======  =====  =================================================
d_g       0       5 m    goals lie a few metres to ~15 m away
v_pref    1.05    0.75   [0.3, 1.8] m/s -> [-1, 1]
v_x, v_y  0       1 m/s  speeds are at most ~1.8 m/s
psi       0       pi     angle in [-pi, pi) -> [-1, 1)
r         0.35    0.15   [0.2, 0.5] m -> [-1, 1]
p~x, p~y  0       5 m    same scale as the distances
v~x, v~y  0       1 m/s
r~        0.35    0.15
d~a       0       5 m
phi~      0       pi
b~on      0.5     0.5    {0, 1} -> {-1, +1}
========  ======  =====  =================================================

They can be overridden per network (``ego_offset`` etc.); a loaded weight file restores
the values it was trained with.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal, overload

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn
from torch.nn import functional as F

from crowdnav_gym.config import is_integer
from crowdnav_gym.joint_state import EGO_DIM, OTHER_DIM

__all__ = [
    "EGO_OFFSET",
    "EGO_SCALE",
    "OTHER_OFFSET",
    "OTHER_SCALE",
    "CADRLValueNet",
    "JointStateNorm",
    "SymmetricEncoder",
    "SymmetricFeaturesExtractor",
    "SymmetricLayer",
    "SymmetricValueNet",
    "pairwise_joint_states",
    "slots_from_dim",
]

#: Default per-feature offsets / scales for the ego block ``[d_g, v_pref, v_x, v_y, psi, r]``.
EGO_OFFSET: tuple[float, ...] = (0.0, 1.05, 0.0, 0.0, 0.0, 0.35)
EGO_SCALE: tuple[float, ...] = (5.0, 0.75, 1.0, 1.0, math.pi, 0.15)
#: Defaults for a neighbour block ``[p~x, p~y, v~x, v~y, r~, d~a, phi~, b~on]``.
OTHER_OFFSET: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.35, 0.0, 0.0, 0.5)
OTHER_SCALE: tuple[float, ...] = (5.0, 5.0, 1.0, 1.0, 0.15, 5.0, math.pi, 0.5)


def slots_from_dim(dim: int) -> int:
    """Number of neighbour slots ``K`` of a joint state of length ``dim = 6 + 8 K``.

    Raises :class:`ValueError` when ``dim`` has no such form (``K >= 1``).
    """
    k, rest = divmod(int(dim) - EGO_DIM, OTHER_DIM)
    if rest or k < 1:
        raise ValueError(
            f"joint-state length {dim} is not {EGO_DIM} + {OTHER_DIM}*K with K >= 1 "
            f"(ego block of {EGO_DIM}, neighbour blocks of {OTHER_DIM})"
        )
    return k


def pairwise_joint_states(js: torch.Tensor) -> torch.Tensor:
    """Two-agent inputs ``(..., K, 14)`` from joint states ``(..., 6 + 8 K)``.

    Row ``j`` is the ego block followed by neighbour ``j``'s block: the input of
    :class:`CADRLValueNet` for a minimax over neighbours (CADRL's multiagent rule).
    """
    k = slots_from_dim(js.shape[-1])
    ego = js[..., :EGO_DIM]
    nb = js[..., EGO_DIM:].reshape(*js.shape[:-1], k, OTHER_DIM)
    return torch.cat([ego.unsqueeze(-2).expand(*ego.shape[:-1], k, EGO_DIM), nb], dim=-1)


def _floats(values: Sequence[float] | None, default: tuple[float, ...], name: str) -> list:
    out = [float(v) for v in (default if values is None else values)]
    if len(out) != len(default):
        raise ValueError(f"{name} needs {len(default)} values, got {len(out)}")
    return out


class JointStateNorm(nn.Module):
    """Fixed affine normalisation ``(x - offset) / scale`` of ego and neighbour blocks.

    The four vectors are buffers: saved in the state dict, never trained. Scales must be
    positive.
    """

    # Registered as buffers by name, which nn.Module's attribute typing cannot follow.
    ego_offset: torch.Tensor
    ego_scale: torch.Tensor
    other_offset: torch.Tensor
    other_scale: torch.Tensor

    def __init__(
        self,
        ego_offset: Sequence[float] | None = None,
        ego_scale: Sequence[float] | None = None,
        other_offset: Sequence[float] | None = None,
        other_scale: Sequence[float] | None = None,
    ) -> None:
        super().__init__()
        values = {
            "ego_offset": _floats(ego_offset, EGO_OFFSET, "ego_offset"),
            "ego_scale": _floats(ego_scale, EGO_SCALE, "ego_scale"),
            "other_offset": _floats(other_offset, OTHER_OFFSET, "other_offset"),
            "other_scale": _floats(other_scale, OTHER_SCALE, "other_scale"),
        }
        for name in ("ego_scale", "other_scale"):
            if min(values[name]) <= 0.0:
                raise ValueError(f"{name} must be positive, got {values[name]}")
        for name, v in values.items():
            self.register_buffer(name, torch.tensor(v, dtype=torch.float32))

    def config(self) -> dict[str, list[float]]:
        """The current offsets and scales as JSON-able lists (constructor kwargs)."""
        return {
            name: getattr(self, name).tolist()
            for name in ("ego_offset", "ego_scale", "other_offset", "other_scale")
        }

    def forward(self, ego: torch.Tensor, nb: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalised ego ``(..., 6)`` and neighbour blocks ``(..., K, 8)``."""
        return (ego - self.ego_offset) / self.ego_scale, (nb - self.other_offset) / self.other_scale


class SymmetricLayer(nn.Module):
    """One weight-shared symmetric layer (paper, Fig. 4a), permutation equivariant.

    Input: an ego block ``e`` (..., in_ego) and K neighbour blocks ``n_j`` (..., K, in_nb).
    Output: an ego block and K neighbour blocks of ``units`` features each::

        ego_out   = A e + B mean_j n_j                 + b_e
        nb_out_j  = C e + D n_j + F mean_{i != j} n_i  + b_n

    This is Fig. 4a's block weight matrix, which maps ``[e, n_1 .. n_K]`` to
    ``[ego_out, nb_out_1 .. nb_out_K]`` with only five distinct blocks: ego->ego (A),
    neighbour->ego (B, the same for every neighbour), ego->neighbour (C), a neighbour to
    its own output (D, the diagonal) and a neighbour to another's output (F, off the
    diagonal). The sums are divided by the number of terms (K, resp. K - 1) so that
    the layer's activations keep their scale when K changes; for a fixed K this is only
    a rescaling of B and F. Permuting the input neighbours permutes ``nb_out`` the same
    way and leaves ``ego_out`` unchanged. With K = 1 the F term is empty (zero).

    The neighbour terms are evaluated as ``(D - F/(K-1)) n_j + (C e + F sum_i n_i/(K-1))``,
    so a forward pass is two matmuls (one on ``[e, sum_i n_i]``, one on all ``n_j`` at
    once) and no loop over blocks; cost is linear in K.
    """

    def __init__(self, in_ego: int, in_nb: int, units: int) -> None:
        super().__init__()
        self.units = units
        # A and C (with the biases b_e, b_n) fused: both read the ego block.
        self.ego = nn.Linear(in_ego, 2 * units)
        # D: a neighbour block to its own output block.
        self.self_nb = nn.Linear(in_nb, units, bias=False)
        # B and F fused: both read the (scaled) sum of neighbour blocks.
        self.pool_nb = nn.Linear(in_nb, 2 * units, bias=False)

    def forward(self, e: torch.Tensor, n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Ego output ``(..., units)`` and neighbour outputs ``(..., K, units)``; no ReLU."""
        u = self.units
        k = n.shape[-2]
        w_b, w_f = self.pool_nb.weight.split(u, dim=0)
        # The means' 1/K and 1/(K-1) go into the (tiny) weights rather than the (batch-sized)
        # activations, and [A B; C F] acts on [e, sum_i n_i] in a single matmul.
        pool_w = torch.cat([w_b / k, w_f / (k - 1) if k > 1 else torch.zeros_like(w_f)])
        w = torch.cat([self.ego.weight, pool_w], dim=1)
        total = n.sum(dim=-2)
        ego_out, shared = F.linear(torch.cat([e, total], dim=-1), w, self.ego.bias).split(u, dim=-1)
        w_self = self.self_nb.weight - w_f / (k - 1) if k > 1 else self.self_nb.weight
        nb_out = F.linear(n, w_self) + shared.unsqueeze(-2)
        return ego_out, nb_out


class SymmetricEncoder(nn.Module):
    """Normalisation, ``num_layers`` symmetric layers (ReLU; default two, as Fig. 4b)
    and the max-pool of Fig. 4b.

    Maps joint states ``(..., 6 + 8 K)`` to ``(..., 2 * block_units)`` features: the
    last layer's ego block concatenated with the element-wise maximum over its K
    neighbour blocks. The output does not depend on the order of the neighbour slots.
    """

    def __init__(
        self,
        block_units: int = 50,
        num_layers: int = 2,
        norm: JointStateNorm | None = None,
    ) -> None:
        super().__init__()
        block_units = _whole("SymmetricEncoder", "block_units", block_units)
        num_layers = _whole("SymmetricEncoder", "num_layers", num_layers)
        self.norm = norm if norm is not None else JointStateNorm()
        self.block_units = block_units
        self.layers = nn.ModuleList(
            SymmetricLayer(
                EGO_DIM if i == 0 else block_units,
                OTHER_DIM if i == 0 else block_units,
                block_units,
            )
            for i in range(num_layers)
        )

    @property
    def out_dim(self) -> int:
        """Number of output features (``2 * block_units``)."""
        return 2 * self.block_units

    def forward(self, js: torch.Tensor) -> torch.Tensor:
        """Features ``(..., 2 * block_units)`` of joint states ``(..., 6 + 8 K)``."""
        k = (js.shape[-1] - EGO_DIM) // OTHER_DIM
        e = js[..., :EGO_DIM]
        n = js[..., EGO_DIM:].reshape(*js.shape[:-1], k, OTHER_DIM)
        e, n = self.norm(e, n)
        for layer in self.layers:
            e, n = layer(e, n)
            # n is a fresh tensor, so ReLU can run in place; e is a view from split(),
            # which autograd forbids modifying in place.
            e, n = F.relu(e), n.relu_()
        return torch.cat([e, n.amax(dim=-2)], dim=-1)


def _whole(who: str, name: str, value: Any, lo: int = 1) -> int:
    """``value`` as an int, or ``ValueError`` naming it: int() would take 2.7 slots as 2
    and fail on text with its own words."""
    if not (is_integer(value) and value >= lo):
        raise ValueError(f"{who} {name}: got {value!r}; allowed: a whole number >= {lo}")
    return int(value)


def _widths(who: str, hidden: Any) -> list[int]:
    """The hidden layer widths ``hidden`` as ints, or ``ValueError`` naming them."""
    if isinstance(hidden, (str, bytes)) or not isinstance(hidden, Sequence):
        raise ValueError(
            f"{who} hidden: got {hidden!r}; allowed: a sequence of layer widths, whole "
            "numbers >= 1, e.g. (100, 50)"
        )
    if not all(is_integer(h) and h >= 1 for h in hidden):
        raise ValueError(
            f"{who} hidden: got {list(hidden)!r}; allowed: layer widths that are whole "
            "numbers >= 1, e.g. (100, 50)"
        )
    return [int(h) for h in hidden]


def _mlp(in_dim: int, hidden: Sequence[int]) -> nn.Sequential:
    """Fully connected ReLU layers of the given widths followed by a linear scalar head."""
    mods: list[nn.Module] = []
    for width in _widths("value network", hidden):
        mods += [nn.Linear(in_dim, int(width)), nn.ReLU()]
        in_dim = int(width)
    mods.append(nn.Linear(in_dim, 1))
    return nn.Sequential(*mods)


def _as_input(x: torch.Tensor, dim: int, dtype: torch.dtype, who: str) -> torch.Tensor:
    if x.shape[-1:] != (dim,):
        raise ValueError(f"{who} expects inputs of shape (..., {dim}), got {tuple(x.shape)}")
    return x if x.dtype == dtype else x.to(dtype)


class SymmetricValueNet(nn.Module):
    """SA-CADRL's symmetric multiagent value network (Chen et al., IROS 2017, Fig. 4).

    Joint state ``(..., 6 + 8 K)`` -> fixed normalisation -> two weight-shared
    :class:`SymmetricLayer` s of ``block_units`` per block (ReLU) -> max-pool over the K
    neighbour blocks, concatenated with the ego block -> fully connected ReLU layers
    ``hidden`` -> scalar value ``(...)``. Swapping neighbour slots leaves the value
    unchanged (up to float rounding of the sums).

    The defaults (50 units per block, then 100 -> 50 -> 1) follow the lab's public
    SA-CADRL network; the paper itself gives only the structure.

    Virtual agents (``b~on = 0``) are not masked: the env fills empty slots with copies
    of the closest neighbour, so they bring no new geometry into the max-pool or the
    means, and the ``b~on`` input lets the network learn to discount them. (The paper
    feeds them to the network the same way.)

    Args:
        num_slots: neighbour slots K the network is built for (4-agent net: 3). The
            weights themselves fit any K; ``num_slots`` is checked against the input so
            a weight file is not silently used with an env of another slot count.
        block_units: units per block in each symmetric layer.
        hidden: widths of the fully connected layers after the max-pool.
        ego_offset, ego_scale, other_offset, other_scale: normalisation overrides
            (see the module docstring for the defaults).
    """

    def __init__(
        self,
        num_slots: int = 3,
        block_units: int = 50,
        hidden: Sequence[int] = (100, 50),
        ego_offset: Sequence[float] | None = None,
        ego_scale: Sequence[float] | None = None,
        other_offset: Sequence[float] | None = None,
        other_scale: Sequence[float] | None = None,
    ) -> None:
        super().__init__()
        self.num_slots = _whole("SymmetricValueNet", "num_slots", num_slots)
        self.input_dim = EGO_DIM + OTHER_DIM * self.num_slots
        self.block_units = _whole("SymmetricValueNet", "block_units", block_units)
        self.hidden = _widths("SymmetricValueNet", hidden)
        self.encoder = SymmetricEncoder(
            self.block_units,
            norm=JointStateNorm(ego_offset, ego_scale, other_offset, other_scale),
        )
        self.head = _mlp(self.encoder.out_dim, self.hidden)

    def config(self) -> dict[str, Any]:
        """JSON-able constructor kwargs that rebuild this architecture."""
        return {
            "num_slots": self.num_slots,
            "block_units": self.block_units,
            "hidden": list(self.hidden),
            **self.encoder.norm.config(),
        }

    def forward(self, js: torch.Tensor) -> torch.Tensor:
        """Values ``(...)`` of joint states ``(..., 6 + 8 num_slots)`` (cast to float32)."""
        js = _as_input(js, self.input_dim, self.encoder.norm.ego_scale.dtype, "SymmetricValueNet")
        return self.head(self.encoder(js)).squeeze(-1)


class CADRLValueNet(nn.Module):
    """The two-agent CADRL value network (Chen et al., ICRA 2017).

    Input: ego block + one neighbour block, ``(..., 14)`` in the joint-state layout
    (:func:`pairwise_joint_states` builds them from K-slot joint states for a minimax
    over neighbours). Fixed normalisation as in :class:`SymmetricValueNet`, then three
    fully connected ReLU layers and a scalar output ``(...)``. The default widths
    150-100-100 are those CrowdNav (Chen et al., ICRA 2019 code) uses for CADRL; the
    ICRA 2017 paper does not list its widths.

    ``num_slots`` is ``None``: the network takes one neighbour at a time and works with
    any env slot count.
    """

    num_slots: int | None = None
    input_dim: int = EGO_DIM + OTHER_DIM

    def __init__(
        self,
        hidden: Sequence[int] = (150, 100, 100),
        ego_offset: Sequence[float] | None = None,
        ego_scale: Sequence[float] | None = None,
        other_offset: Sequence[float] | None = None,
        other_scale: Sequence[float] | None = None,
    ) -> None:
        super().__init__()
        self.hidden = _widths("CADRLValueNet", hidden)
        self.norm = JointStateNorm(ego_offset, ego_scale, other_offset, other_scale)
        self.mlp = _mlp(self.input_dim, self.hidden)

    def config(self) -> dict[str, Any]:
        """JSON-able constructor kwargs that rebuild this architecture."""
        return {"hidden": list(self.hidden), **self.norm.config()}

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Values ``(...)`` of two-agent joint states ``(..., 14)`` (cast to float32)."""
        x = _as_input(x, self.input_dim, self.norm.ego_scale.dtype, "CADRLValueNet")
        e, n = self.norm(x[..., :EGO_DIM], x[..., EGO_DIM:])
        return self.mlp(torch.cat([e, n], dim=-1)).squeeze(-1)


class SymmetricFeaturesExtractor(BaseFeaturesExtractor):
    """The symmetric layers and max-pool of Fig. 4 as an SB3 features extractor.

    For a flat ``Box`` observation of shape ``(6 + 8 K,)`` (the env's joint state); K is
    read from the space. Use with e.g.
    ``PPO("MlpPolicy", env, policy_kwargs={"features_extractor_class":
    SymmetricFeaturesExtractor, "features_extractor_kwargs": {"features_dim": 128}})``.

    Args:
        observation_space: a 1-D ``gymnasium.spaces.Box`` of length ``6 + 8 K``.
        features_dim: output width. ``None`` (default) gives the raw pooled features,
            ``2 * block_units``; any other value adds a linear layer + ReLU to that width.
        block_units: units per block in each symmetric layer.

    Raises:
        ValueError: the space is not a 1-D Box of length ``6 + 8 K`` with ``K >= 1``.
    """

    def __init__(
        self,
        observation_space: gym.Space,
        features_dim: int | None = None,
        block_units: int = 50,
    ) -> None:
        if not isinstance(observation_space, gym.spaces.Box) or len(observation_space.shape) != 1:
            raise ValueError(
                "SymmetricFeaturesExtractor needs a 1-D Box observation space of length "
                f"{EGO_DIM} + {OTHER_DIM}*K, got {observation_space!r}"
            )
        num_slots = slots_from_dim(observation_space.shape[0])
        pooled = 2 * int(block_units)
        out = pooled if features_dim is None else int(features_dim)
        if out < 1:
            raise ValueError(f"features_dim must be >= 1, got {features_dim}")
        super().__init__(observation_space, out)
        self.num_slots = num_slots
        self.encoder = SymmetricEncoder(int(block_units))
        self.proj: nn.Module = (
            nn.Identity()
            if features_dim is None
            else nn.Sequential(nn.Linear(pooled, out), nn.ReLU())
        )

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """Features ``(B, features_dim)`` of observations ``(B, 6 + 8 K)``."""
        return self.proj(self.encoder(observations.float()))


@overload
def fresh_network(cadrl: Literal[True], num_slots: int = 1, seed: int = 0) -> CADRLValueNet: ...
@overload
def fresh_network(
    cadrl: Literal[False], num_slots: int = 1, seed: int = 0
) -> SymmetricValueNet: ...
@overload
def fresh_network(
    cadrl: bool, num_slots: int = 1, seed: int = 0
) -> CADRLValueNet | SymmetricValueNet: ...
def fresh_network(
    cadrl: bool, num_slots: int = 1, seed: int = 0
) -> CADRLValueNet | SymmetricValueNet:
    """A new, untrained value network: :class:`CADRLValueNet` if ``cadrl``, else a
    :class:`SymmetricValueNet` for ``num_slots``. Its initial weights depend on ``seed``
    alone; torch's global random state is neither used nor changed."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return CADRLValueNet() if cadrl else SymmetricValueNet(num_slots=num_slots)
