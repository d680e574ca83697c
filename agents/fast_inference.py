"""numpy forward passes of the value networks, for action queries.

A query scores a few dozen to a few hundred joint states; at that size torch's
per-operation overhead, not arithmetic, dominates, and numpy's float32 matmuls are
several times quicker. These mirrors are rebuilt from the torch module whenever its
parameters change (tracked by their in-place version counters), so they always
compute what the torch network computes (tests hold them to float32 rounding).
"""

from __future__ import annotations

import numpy as np
import torch

from agents.networks import CADRLValueNet, SymmetricValueNet
from crowdnav_gym.joint_state import EGO_DIM, OTHER_DIM


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().cpu().numpy().astype(np.float32)


class NumpyValueNet:
    """Callable ``(..., D) float32 -> (...)`` mirror of a SymmetricValueNet or a
    CADRLValueNet."""

    def __init__(self, net: torch.nn.Module) -> None:
        if not isinstance(net, (SymmetricValueNet, CADRLValueNet)):
            raise TypeError(f"no numpy mirror for {type(net).__name__}")
        self.net = net
        # Parameter objects persist (optimisers update them in place); listing them
        # once keeps the per-call staleness check to a few microseconds.
        self._params = list(net.parameters())
        self._version: tuple[int, ...] | None = None

    @staticmethod
    def supports(net: torch.nn.Module) -> bool:
        return isinstance(net, (SymmetricValueNet, CADRLValueNet))

    def _versions(self) -> tuple[int, ...]:
        return tuple(p._version for p in self._params)

    def _export(self) -> None:
        net = self.net
        norm = net.encoder.norm if isinstance(net, SymmetricValueNet) else net.norm
        self.ego_off, self.ego_scale = _np(norm.ego_offset), _np(norm.ego_scale)
        self.nb_off, self.nb_scale = _np(norm.other_offset), _np(norm.other_scale)
        head = net.head if isinstance(net, SymmetricValueNet) else net.mlp
        self.head = [
            (_np(m.weight).T.copy(), _np(m.bias)) for m in head if isinstance(m, torch.nn.Linear)
        ]
        self.layers = []
        if isinstance(net, SymmetricValueNet):
            for layer in net.encoder.layers:
                self.layers.append(
                    (
                        _np(layer.ego.weight),
                        _np(layer.ego.bias),
                        _np(layer.self_nb.weight),
                        _np(layer.pool_nb.weight),
                        layer.units,
                    )
                )
        self._k_cache: dict[int, list] = {}
        self._version = self._versions()

    def _layer_weights(self, k: int) -> list:
        # The same algebra as SymmetricLayer.forward: means folded into the weights.
        if k not in self._k_cache:
            out = []
            for w_ego, b_ego, w_self, w_pool, u in self.layers:
                w_b, w_f = w_pool[:u], w_pool[u:]
                pool = np.concatenate([w_b / k, w_f / (k - 1) if k > 1 else 0 * w_f])
                w = np.concatenate([w_ego, pool], axis=1).T.copy()
                ws = (w_self - w_f / (k - 1) if k > 1 else w_self).T.copy()
                out.append((w, b_ego, ws, u))
            self._k_cache[k] = out
        return self._k_cache[k]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self._version != self._versions():
            self._export()
        x = np.asarray(x, dtype=np.float32)
        lead = x.shape[:-1]
        x = x.reshape(-1, x.shape[-1])
        e = (x[:, :EGO_DIM] - self.ego_off) / self.ego_scale
        k = (x.shape[1] - EGO_DIM) // OTHER_DIM
        n = (x[:, EGO_DIM:].reshape(-1, k, OTHER_DIM) - self.nb_off) / self.nb_scale
        if self.layers:
            for w, b, ws, u in self._layer_weights(k):
                both = np.concatenate([e, n.sum(axis=1)], axis=1) @ w + b
                e, shared = both[:, :u], both[:, u:]
                # A 2-D matmul: numpy loops over the leading axis of a 3-D one.
                n = (n.reshape(-1, n.shape[-1]) @ ws).reshape(len(x), k, u) + shared[:, None, :]
                np.maximum(e, 0.0, out=e)
                np.maximum(n, 0.0, out=n)
            h = np.concatenate([e, n.max(axis=1)], axis=1)
        else:
            h = np.concatenate([e, n.reshape(len(x), -1)], axis=1)
        for i, (w, b) in enumerate(self.head):
            h = h @ w + b
            if i < len(self.head) - 1:
                np.maximum(h, 0.0, out=h)
        return h[:, 0].reshape(lead)
