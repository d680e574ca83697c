"""Saving and loading value-network weight files.

A weight file is ``torch.save`` of one plain dict::

    {"format": "crowdnav-gym-weights", "version": 1,
     "class": "SymmetricValueNet",          # a name in NETWORK_CLASSES
     "kwargs": {...},                       # JSON-able constructor kwargs (net.config())
     "state_dict": {name: tensor, ...},     # includes the normalisation buffers
     "metadata": {...}}                     # JSON-able, free-form (training info etc.)

Only tensors and JSON types are stored, so files load with ``torch.load(...,
weights_only=True)``: loading never runs pickled code.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import torch
from torch import nn

from agents.networks import CADRLValueNet, SymmetricValueNet

__all__ = ["FORMAT", "NETWORK_CLASSES", "VERSION", "check_slots", "load_network", "save_network"]

FORMAT = "crowdnav-gym-weights"
VERSION = 1
#: Networks a weight file may hold, by class name.
NETWORK_CLASSES: dict[str, type[SymmetricValueNet] | type[CADRLValueNet]] = {
    "SymmetricValueNet": SymmetricValueNet,
    "CADRLValueNet": CADRLValueNet,
}
_KEYS = ("format", "version", "class", "kwargs", "state_dict", "metadata")


def _json_roundtrip(value: Any, what: str) -> Any:
    # Round-tripping turns tuples into lists, so the file holds JSON types only.
    try:
        return json.loads(json.dumps(value, allow_nan=False))
    except (TypeError, ValueError) as err:
        raise ValueError(f"{what} must be JSON-serialisable (no NaN/inf): {err}") from err


def _new_file_mode() -> int:
    """The mode ``open(path, "w")`` gives a new file: 0o666 less the process's umask."""
    if os.name != "posix":
        return 0o666
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def save_network(
    # Any module: a policy's network is typed as one, and others are refused by name.
    net: nn.Module,
    path: str | os.PathLike[str],
    metadata: dict[str, Any] | None = None,
) -> Path:
    """Write ``net`` (a :data:`NETWORK_CLASSES` network) and ``metadata`` to ``path``.

    The file is written to a temporary name and renamed, so a reader never sees half a
    file. Parent directories are created. Returns the path.

    Raises:
        ValueError: unsupported network class, or metadata that is not JSON-able.
    """
    name = type(net).__name__
    if NETWORK_CLASSES.get(name) is not type(net):
        raise ValueError(f"cannot save a {name}: weight files hold only {sorted(NETWORK_CLASSES)}")
    meta = _json_roundtrip({} if metadata is None else metadata, "metadata")
    if not isinstance(meta, dict):
        raise ValueError(f"metadata must be a dict, got {type(metadata).__name__}")
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "class": name,
        "kwargs": _json_roundtrip(net.config(), "network config"),
        "state_dict": {k: v.detach().cpu().clone() for k, v in net.state_dict().items()},
        "metadata": meta,
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(payload, f)
        # mkstemp makes the file private (0600); a weight file is shared as its record
        # and checkpoint beside it are, with the mode a plain open would give it.
        os.chmod(tmp, _new_file_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_network(
    path: str | os.PathLike[str], num_slots: int | None = None
) -> tuple[SymmetricValueNet | CADRLValueNet, dict[str, Any]]:
    """Rebuild the network saved in ``path``; returns ``(net, metadata)``, net in eval mode.

    With ``num_slots`` given, also :func:`check_slots` against it.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: the file is corrupt or not a weight file, names an unknown network
            class, its kwargs or state dict do not fit the class, its weights are not
            finite, or its slot count differs from ``num_slots``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"weight file not found: {path}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types for bad bytes; all mean "unreadable"
        raise ValueError(
            f"{path} is not a readable weight file (corrupt, truncated or not written by "
            f"save_network): {type(err).__name__}: {err}"
        ) from err
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{path} is not a {FORMAT} file (no '{FORMAT}' format tag)")
    missing = [k for k in _KEYS if k not in data]
    if missing:
        raise ValueError(f"{path} is an incomplete weight file: missing {missing}")
    if data["version"] != VERSION:
        raise ValueError(
            f"{path} has weight-file version {data['version']!r}; this code reads {VERSION}"
        )
    name = data["class"]
    cls = NETWORK_CLASSES.get(name) if isinstance(name, str) else None
    if cls is None:
        raise ValueError(
            f"{path} holds an unknown network class {name!r}; known: {sorted(NETWORK_CLASSES)}"
        )
    kwargs, state, metadata = data["kwargs"], data["state_dict"], data["metadata"]
    if (
        not isinstance(kwargs, dict)
        or not isinstance(state, dict)
        or not isinstance(metadata, dict)
    ):
        raise ValueError(f"{path}: 'kwargs', 'state_dict' and 'metadata' must be dicts")
    try:
        net = cls(**kwargs)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: cannot build {name} from kwargs {kwargs}: {err}") from err
    try:
        net.load_state_dict(state, strict=True)
    except (RuntimeError, TypeError, KeyError) as err:
        # torch's message spans several lines; one line reads better in logs.
        detail = " ".join(str(err).split())
        raise ValueError(f"{path}: state dict does not match {name}({kwargs}): {detail}") from err
    for key, value in state.items():
        if (
            isinstance(value, torch.Tensor)
            and value.is_floating_point()
            and not bool(torch.isfinite(value).all())
        ):
            # The lookahead would score every action NaN, and argmax would silently
            # choose action 0 at every step.
            raise ValueError(
                f"{path}: state dict entry {key!r} holds NaN or inf; allowed: finite "
                "weights (a run whose training diverged?)"
            )
    net.eval()
    if num_slots is not None:
        check_slots(net, num_slots, source=path)
    return net, metadata


def check_slots(
    net: nn.Module, num_slots: int, source: str | os.PathLike[str] | None = None
) -> None:
    """Raise :class:`ValueError` if ``net`` was built for another neighbour-slot count.

    ``num_slots`` is the env's (``CrowdNavConfig.num_slots``). Networks whose
    ``num_slots`` is ``None`` (:class:`CADRLValueNet`, one neighbour at a time) fit any
    count. ``source`` (e.g. the weight file) is named in the message.
    """
    have = getattr(net, "num_slots", None)
    if have is None or int(have) == int(num_slots):
        return
    where = f" (from {source})" if source is not None else ""
    raise ValueError(
        f"{type(net).__name__}{where} has {have} neighbour slots but the env has "
        f"num_slots={num_slots}; use a weight file trained with {num_slots} slots or set "
        f"the env's num_slots to {have}"
    )
