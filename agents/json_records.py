"""Strict JSON for the records this project writes (evaluation results, Table 1,
training records): an undefined figure, such as the overtaking share of a set with no
overtaking, is written as ``null``, never as the bare ``NaN`` or ``Infinity`` tokens
that Python's ``json`` writes by default and strict parsers (``JSON.parse``, jq) refuse."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np


def json_ready(value: Any) -> Any:
    """``value`` with numpy scalars and arrays as Python values and non-finite floats
    (NaN, +-inf) as None, through dicts, lists and tuples."""
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dumps(value: Any, default: Any = None) -> str:
    """``value`` as strict, indented JSON (``default`` as :func:`json.dumps` takes it,
    for other types)."""
    return json.dumps(json_ready(value), indent=1, allow_nan=False, default=default)


def read_json(path: str | Path, what: str = "record") -> Any:
    """The JSON value in the file at ``path``; ``ValueError`` naming ``what`` and the
    file when it is a folder, missing, not text (a weight file given for its record is
    the usual mix-up), unreadable or not JSON."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{what} {path} is a folder")
    if not path.is_file():
        raise ValueError(f"{what} {path}: no such file")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{what} {path} is not text (a weight file?)") from None
    except OSError as e:
        raise ValueError(f"{what} {path} cannot be read ({e.strerror})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"{what} {path} is not valid JSON ({e})") from None


def write_json(value: Any, path: str | Path) -> None:
    """``value`` written to ``path`` as strict JSON (:func:`dumps`)."""
    Path(path).write_text(dumps(value))
