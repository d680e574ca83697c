"""What ``examples/plot_training.py`` draws: a record of one validation (a run trained for
one evaluation period) once drew an empty panel, a line through a single point being
nothing, on a sliver of episodes around it (24 to 26)."""

from __future__ import annotations

import json
import runpy
from pathlib import Path
from typing import Any

import pytest
from matplotlib.axes import Axes

import agents

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def script() -> dict[str, Any]:
    """The script's functions, as importing it would give them (it does not run)."""
    return runpy.run_path(str(ROOT / "examples" / "plot_training.py"))


@pytest.fixture(scope="module")
def curve() -> list[dict[str, Any]]:
    """A shipped training curve (25 episodes between validations)."""
    path = agents.weights_path("cadrl").with_suffix(".json")
    return json.loads(path.read_text())["training_curve"]


def _panel(script: dict[str, Any], curve: list[dict[str, Any]]) -> Axes:
    fig = script["build_figure"]([Path("run.json")], [curve])
    (ax,) = fig.axes
    assert ax.get_title() == "run"
    return ax


def _has_markers(ax: Axes) -> bool:
    return all(line.get_marker() not in (None, "", " ", "None") for line in ax.lines)


def test_a_curve_of_one_validation_shows_its_point_on_sensible_axes(script, curve) -> None:
    ax = _panel(script, curve[:1])
    assert len(ax.lines) == 5 and _has_markers(ax)
    episode = curve[0]["episode"]
    lo, hi = ax.get_xlim()
    for line in ax.lines:
        (x,), (y,) = line.get_xdata(), line.get_ydata()
        assert x == episode and lo < x < hi
        assert ax.get_ylim()[0] < y < ax.get_ylim()[1]
    # From the start of training, not 24 to 26 with ticks at 24.5.
    assert lo <= 0
    ticks = [t for t in ax.get_xticks() if lo <= t <= hi]
    assert len(ticks) >= 3 and all(float(t).is_integer() for t in ticks)


def test_a_few_validations_are_marked_and_a_long_curve_stays_plain_lines(script, curve) -> None:
    assert _has_markers(_panel(script, curve[:3]))
    long = _panel(script, curve)
    assert len(curve) > script["MARKED_UP_TO"]
    assert all(line.get_marker() in (None, "", " ", "None") for line in long.lines)


def test_episode_ticks_are_whole_where_matplotlib_would_put_fractions(script, curve) -> None:
    first = [{**c, "episode": i + 1} for i, c in enumerate(curve[:2])]  # episodes 1 and 2
    ax = _panel(script, first)
    lo, hi = ax.get_xlim()
    ticks = [t for t in ax.get_xticks() if lo <= t <= hi]
    assert ticks and all(float(t).is_integer() for t in ticks)


def test_a_curve_of_no_validation_says_so(script) -> None:
    ax = _panel(script, [])
    assert [t.get_text() for t in ax.texts] == ["no validation yet"]
    assert not list(ax.get_xticks())


def test_building_a_figure_of_no_records_or_unpaired_curves_is_refused(script, curve) -> None:
    build = script["build_figure"]
    with pytest.raises(ValueError, match=r"0 records and 0 curves; allowed: one curve per"):
        build([], [])
    with pytest.raises(ValueError, match=r"1 records and 2 curves; allowed: one curve per"):
        build([Path("a.json")], [curve, curve])
