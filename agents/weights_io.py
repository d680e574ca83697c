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
import re
import tempfile
from pathlib import Path
from typing import Any

import torch
from torch import nn

from agents.networks import CADRLValueNet, SymmetricValueNet

__all__ = [
    "FORMAT",
    "NETWORK_CLASSES",
    "VERSION",
    "SlotCountError",
    "check_slots",
    "load_network",
    "save_network",
]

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
        ValueError: ``path`` is a folder, the file is corrupt or not a weight file (a
            JSON training record, text, another program's pickle), names an unknown
            network class, its kwargs or state dict do not fit the class, its weights
            are not finite, or its slot count differs from ``num_slots``.
    """
    path = Path(path)
    if path.is_dir():
        # Not "not found": the folder is there, it is just not a file.
        raise ValueError(f"{path} is a folder (directory), not a weight file; {_ALLOWED}")
    if not path.is_file():
        raise FileNotFoundError(f"weight file not found: {path}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types for bad bytes; all mean "unreadable"
        raise ValueError(
            f"{path} is not a readable weight file: {_why_unreadable(path, err)}"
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


#: What :func:`load_network` reads, for its messages.
_ALLOWED = "allowed: a .pt weight file written by agents.weights_io.save_network"
#: Bytes of a file that :func:`_why_unreadable` looks at to tell what it is.
_HEAD = 4096


def _why_unreadable(path: Path, err: Exception) -> str:
    """Why ``torch.load`` failed on ``path`` with ``err``, in a line: what the file looks
    like where that is clear (a JSON record, text, pickled objects), else torch's reason.
    Torch's own text for the weights-only unpickler advises ``weights_only=False``, which
    would run any code the file pickles: it is never passed on."""
    try:
        with path.open("rb") as f:
            head = f.read(_HEAD)
    except OSError as e:
        return f"it cannot be read ({e.strerror}); {_ALLOWED}"
    if not head:
        return f"it is empty (0 bytes); {_ALLOWED}"
    text = _as_text(head)
    if text is not None:
        if path.suffix.lower() == ".json" or text.lstrip().startswith(("{", "[")):
            # The training script writes its record as NAME.json beside NAME.pt.
            beside = path.with_suffix(".pt")
            record = (
                "it is JSON text, which looks like the training record written beside a "
                "weight file, not a weight file"
            )
            if beside.is_file():
                return f"{record}; pass the .pt beside it: {beside}"
            return f"{record}; {_ALLOWED}"
        return f"it is a text file, not one written by save_network; {_ALLOWED}"
    message = str(err)
    # Torch words it "Unsupported global: GLOBAL x.y" or "unsupported GLOBAL x.y whose
    # module x is blocked".
    found = re.search(r"unsupported (?:global: )?GLOBAL (\S+)", message, re.IGNORECASE)
    if found:
        return (
            f"it pickles Python objects ({found.group(1)}) that a weight file never holds "
            "(a whole module or optimizer saved with torch.save?), which are not unpickled "
            f"here since that could run code from the file; {_ALLOWED}"
        )
    reason = type(err).__name__
    first = message.strip().split(". ")[0].splitlines()[0] if message.strip() else ""
    if first and not first.startswith("Weights only load failed") and len(first) <= 120:
        reason += f": {first}"
    return f"corrupt, truncated or not written by save_network ({reason}); {_ALLOWED}"


def _as_text(head: bytes) -> str | None:
    """``head`` (a file's first bytes) as text where it reads as UTF-8 with no NUL
    (torch's zip and pickle files have both), else None."""
    if b"\0" in head:
        return None
    try:
        return head.decode("utf-8")
    except UnicodeDecodeError as e:
        # The read may have cut a character in two at its end.
        if e.start < len(head) - 3:
            return None
        return head[: e.start].decode("utf-8")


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
    raise SlotCountError(
        f"{type(net).__name__}{where} has {have} neighbour slots but the env has "
        f"num_slots={num_slots}; use a weight file trained with {num_slots} slots or set "
        f"the env's num_slots to {have}",
        have=int(have),
        wanted=int(num_slots),
    )


class SlotCountError(ValueError):
    """A network built for another neighbour-slot count than the env's
    (:func:`check_slots`); ``have`` and ``wanted`` are the two counts, for callers whose
    env's count is fixed and which word the advice otherwise."""

    def __init__(self, message: str, have: int, wanted: int) -> None:
        super().__init__(message)
        self.have, self.wanted = have, wanted
