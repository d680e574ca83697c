"""Scripts of the repository loaded as modules, for tests of their parts."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[1]


def load_script(script: str, prefix: str) -> ModuleType:
    """``script`` (a path from the repository's root) loaded as a module named
    ``prefix + its stem``, not run as a script: its constants and functions. Each test
    file gives its own prefix, so that its monkeypatches stay in its own copy."""
    name = prefix + Path(script).stem
    spec = importlib.util.spec_from_file_location(name, ROOT / script)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
