"""numpy forward passes of the value networks, for action queries.

A query scores a few dozen to a few hundred joint states; at that size torch's
per-operation overhead, not arithmetic, dominates, and numpy's float32 matmuls are
several times quicker. These mirrors are rebuilt from the torch module whenever its
parameters change (tracked by their in-place version counters), so they always
compute what the torch network computes (tests hold them to float32 rounding).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import numpy as np
import torch

from agents.networks import CADRLValueNet, SymmetricValueNet
from crowdnav_gym.joint_state import EGO_DIM, OTHER_DIM

if TYPE_CHECKING:
    from collections.abc import Iterable

    from agents.networks import SymmetricLayer

#: From this many rows (a scene of several agents), the forward pass runs on torch
#: tensors: its matmuls (MKL) and in-place element-wise operations are faster than
#: numpy's at that size, and its higher per-call cost no longer matters.
TORCH_ROWS = 96


def _forward_torch(
    x: torch.Tensor, nbr: torch.Tensor | None, layers: list, head: list, k: int
) -> torch.Tensor:
    """The mirror's forward pass, on torch tensors (N, D) -> (N,), as
    :meth:`NumpyValueNet._symmetric_layers` computes it, but with the neighbour rows
    ``nbr`` (K N, 8) slot-major (slot 0 of every state, then slot 1, ...): the slot sums
    and maxima and the pooled input's broadcast then run on contiguous blocks, at a
    fraction of torch's cost on interleaved slot views. (MKL's matmul rows do not depend
    on their order, so the values are those of the state-major order.)"""
    m = x.shape[0]
    h, n = x, nbr
    for i, (w, b, ws, u) in enumerate(layers):
        both = torch.addmm(b, h, w)
        n = (n @ ws).view(k, m, u)
        pooled = both[:, u:]
        if i + 1 == len(layers):
            pooled.add_(fold(torch.maximum, n))
        else:
            n.add_(pooled).relu_()
            fold(torch.add, n, out=pooled)
            n = n.view(-1, u)
        h = both.relu_()
    for i, (w, b) in enumerate(head):
        h = torch.addmm(b, h, w)
        if i < len(head) - 1:
            h.relu_()
    return h[:, 0]


def fold(op: Any, x: Any, out: Any = None) -> Any:
    """``op`` (a numpy ufunc or a torch function taking ``out=``) folded over the leading
    axis of ``x``: (K, ...) -> (...), into ``out`` if given. K - 1 element-wise calls on
    contiguous blocks cost less than a reduction over a short axis on a query's arrays;
    pass a transposed view to fold another axis."""
    if len(x) == 1:
        if out is None:
            return x[0]
        out[...] = x[0]
        return out
    acc = op(x[0], x[1]) if out is None else op(x[0], x[1], out=out)
    for j in range(2, len(x)):
        op(acc, x[j], out=acc)
    return acc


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
        self._version: list[int] | None = None

    @staticmethod
    def supports(net: torch.nn.Module) -> bool:
        return isinstance(net, (SymmetricValueNet, CADRLValueNet))

    def _versions(self) -> list[int]:
        return [p._version for p in self._params]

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
            # A ModuleList of SymmetricLayers (torch types its items as Modules)
            for layer in cast("Iterable[SymmetricLayer]", net.encoder.layers):
                self.layers.append(
                    (
                        _np(layer.ego.weight),
                        _np(layer.ego.bias),
                        _np(layer.self_nb.weight),
                        _np(layer.pool_nb.weight),
                        layer.units,
                    )
                )
        self._k_cache: dict[int | tuple[str, int], tuple[Any, ...]] = {}
        self._version = self._versions()

    def _layer_weights(self, k: int) -> tuple[list, list]:
        """Per-layer weights for K neighbour slots, the input normalisation folded in.

        The same algebra as SymmetricLayer.forward (means folded into the weights), and
        one step further for the first layer, which is linear in the raw joint state:
        ``[e~, sum_j n~_j] W + b`` with ``e~ = (e - o_e) / s_e`` and
        ``n~_j = (n_j - o_n) / s_n`` equals ``x W' + b'`` on the raw joint state x,
        with W' the ego rows over s_e stacked over K copies of the neighbour rows over
        s_n. Returns (symmetric layers, head) as lists of matrices and biases.
        """
        if k in self._k_cache:
            return self._k_cache[k]
        eo, es = self.ego_off / self.ego_scale, 1.0 / self.ego_scale
        no, ns = self.nb_off / self.nb_scale, 1.0 / self.nb_scale
        layers = []
        for i, (w_ego, b_ego, w_self, w_pool, u) in enumerate(self.layers):
            w_b, w_f = w_pool[:u], w_pool[u:]
            pool = np.concatenate([w_b / k, w_f / (k - 1) if k > 1 else 0 * w_f])
            w = np.concatenate([w_ego, pool], axis=1).T.copy()  # (in_e + in_n, 2u)
            ws = (w_self - w_f / (k - 1) if k > 1 else w_self).T.copy()  # (in_n, u)
            b = b_ego.copy()
            if i == 0:
                we, wn = w[:EGO_DIM], w[EGO_DIM:]
                b -= eo @ we + k * (no @ wn)
                b[u:] -= no @ ws
                w = np.concatenate([we * es[:, None], np.tile(wn * ns[:, None], (k, 1))])
                ws = ws * ns[:, None]
            layers.append((w, b, ws, u))
        head = [(w.copy(), b.copy()) for w, b in self.head]
        if not layers:
            w0, b0 = head[0]
            off = np.concatenate([eo, np.tile(no, k)])
            scale = np.concatenate([es, np.tile(ns, k)])
            head[0] = (w0 * scale[:, None], b0 - off @ w0)
        self._k_cache[k] = (layers, head)
        return layers, head

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self._version != self._versions():
            self._export()
        x = np.asarray(x, dtype=np.float32)
        lead = x.shape[:-1]
        x = x.reshape(-1, x.shape[-1])
        m, k = len(x), (x.shape[1] - EGO_DIM) // OTHER_DIM
        if m >= TORCH_ROWS:
            layers, head = self._torch_weights(k)
            nbr: torch.Tensor | None = None
            if layers:
                # The slot-major neighbour rows are copied out by numpy, several times
                # faster than torch's copy of a strided view.
                rows = x[:, EGO_DIM:].reshape(m, k, OTHER_DIM).transpose(1, 0, 2)
                nbr = torch.from_numpy(rows.reshape(-1, OTHER_DIM))
            with torch.inference_mode():
                out = _forward_torch(torch.from_numpy(x), nbr, layers, head, k)
            return out.numpy().reshape(lead)
        layers, head = self._numpy_weights(k, m)
        h = self._symmetric_layers(x, layers, k) if layers else x
        for i, (w, b) in enumerate(head):
            h = h @ w
            h += b[:m]
            if i < len(head) - 1:
                np.maximum(h, 0.0, out=h)
        return h[:, 0].reshape(lead)

    def _numpy_weights(self, k: int, rows: int) -> tuple[list, list]:
        """:meth:`_layer_weights` with each bias repeated over at least ``rows`` rows:
        on a query's few dozen rows, adding a block of the same shape costs half of
        broadcasting one row."""
        key = ("numpy", k)
        if key not in self._k_cache or self._k_cache[key][0] < rows:
            layers, head = self._layer_weights(k)
            n = max(rows, TORCH_ROWS)
            self._k_cache[key] = (
                n,
                [(w, np.tile(b, (n, 1)), ws, u) for w, b, ws, u in layers],
                [(w, np.tile(b, (n, 1))) for w, b in head],
            )
        return self._k_cache[key][1:]

    def _torch_weights(self, k: int) -> tuple[list, list]:
        """:meth:`_layer_weights` as torch tensors sharing the numpy arrays' memory."""
        key = ("torch", k)
        if key not in self._k_cache:
            layers, head = self._layer_weights(k)
            t = torch.from_numpy
            self._k_cache[key] = (
                [(t(w), t(b), t(ws), u) for w, b, ws, u in layers],
                [(t(w), t(b)) for w, b in head],
            )
        return self._k_cache[key]

    @staticmethod
    def _symmetric_layers(x: np.ndarray, layers: list, k: int) -> np.ndarray:
        """The symmetric layers and the max-pool: (N, D) -> (N, 2u), with the weights of
        :meth:`_numpy_weights`.

        Each layer's matmul output holds the ego half and the pooled-input half; once
        the pooled half has been added to every slot, the slot sum (or, after the last
        layer, the maximum) overwrites it, so the buffer is the next layer's input with
        no copy, and one rectifier serves both halves (slot sums of rectified values are
        already non-negative). The last layer's maximum is taken before its pooled bias
        is added and the rectifier applied: max_j relu(n_j + c) = relu(max_j n_j + c)
        exactly (rounding is monotone), on one slot's elements instead of K.
        """
        m = len(x)
        h, n = x, x[:, EGO_DIM:].reshape(-1, OTHER_DIM)
        for i, (w, b, ws, u) in enumerate(layers):
            both = h @ w
            both += b[:m]
            # A 2-D matmul: numpy loops over the leading axis of a 3-D one.
            n = (n @ ws).reshape(m, k, u)
            pooled = both[:, u:]
            if i + 1 == len(layers):
                pooled += fold(np.maximum, n.swapaxes(0, 1))
            else:
                n += pooled[:, None]
                np.maximum(n, 0.0, out=n)
                fold(np.add, n.swapaxes(0, 1), out=pooled)
                n = n.reshape(-1, u)
            h = np.maximum(both, 0.0, out=both)
        return h
