"""Argument types for the project's scripts: a value out of range is a usage error that
names the range, before any work (argparse prints it with the flag's name); and what
their ``--help`` shows: the whole first paragraph of the docstring, and the defaults."""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Callable


def description(doc: str | None) -> str:
    """The first paragraph of a script's docstring (up to its first blank line) as one
    line: the ``description`` of its parser, whole rather than cut at a line's end."""
    first = re.split(r"\n\s*\n", (doc or "").strip())[0]
    return " ".join(line.strip() for line in first.splitlines())


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` with every option's default, but for None, False and [] (not given):
    there the help says what that does."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None or action.default is False or action.default == []:
            return action.help
        return super()._get_help_string(action)


def integer(lo: int, hi: int) -> Callable[[str], int]:
    """An argparse type: an integer in [lo, hi]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{text!r}; allowed: an integer in [{lo}, {hi}]")
        return value

    return parse


def number(lo: float, hi: float, lo_open: bool = False, unit: str = "") -> Callable[[str], float]:
    """An argparse type: a finite number in [lo, hi], or (lo, hi] with ``lo_open``."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        above = lo < value if lo_open else lo <= value
        if not (above and value <= hi):
            interval = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
            raise argparse.ArgumentTypeError(
                f"{text!r}; allowed: {interval}{' ' + unit if unit else ''}"
            )
        return value

    return parse
