"""Checks on the output paths that scripts and training write to, made before any work
so that a path that cannot be written fails at once, not after minutes of it."""

from __future__ import annotations

from pathlib import Path


def file_in_the_way(folder: Path) -> Path | None:
    """The nearest existing one of ``folder`` and the folders above it, if it is a file:
    making ``folder`` would fail there. ``None`` if ``folder`` can be made (or is one)."""
    for above in (folder, *folder.parents):
        if above.exists():
            return None if above.is_dir() else above
    return None
