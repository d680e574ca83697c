"""The env's frames (``render_mode="rgb_array"``) show their tick labels and title in
full wherever the scene is: labels of a scene near +-1000 m were once cut off by the
frame's edge, where those of a scene at the origin fitted."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from matplotlib.text import Text

import crowdnav_gym  # noqa: F401  (registers CrowdNav-v0)
from crowdnav_gym.config import MAX_COORD
from crowdnav_gym.render import FrameRenderer
from crowdnav_gym.scenarios import Case


def _swap(start: list[list[float]]) -> Case:
    """Two agents that swap places, from ``start``."""
    return Case(start=start, goal=start[::-1], radius=[0.3, 0.3], v_pref=[1.0, 1.0])


def _near(x: float, y: float) -> Case:
    return _swap([[x - 2.0, y], [x + 2.0, y]])


def _drawn_texts(renderer: FrameRenderer) -> list[Text]:
    """The texts of the last frame: the title, the offsets and the labels of the ticks
    inside the limits (matplotlib keeps a label for a tick beyond them, undrawn)."""
    ax = renderer.ax
    texts = [ax.title, ax.xaxis.offsetText, ax.yaxis.offsetText]
    for axis, (lo, hi) in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
        tol = 1e-9 * (hi - lo)
        drawn = [t for t in axis.get_major_ticks() if lo - tol <= t.get_loc() <= hi + tol]
        assert len(drawn) >= 3, f"{axis.axis_name}: only {len(drawn)} ticks in {lo, hi}"
        texts += [t.label1 for t in drawn]
    return [t for t in texts if t.get_visible() and t.get_text()]


def _cut_off(renderer: FrameRenderer) -> list[str]:
    """Each drawn text that reaches beyond the frame, with its extent (pixels)."""
    frame = renderer.fig.bbox
    r = renderer.canvas.get_renderer()
    out = []
    for text in _drawn_texts(renderer):
        e = text.get_window_extent(r)
        if e.x0 < 0 or e.y0 < 0 or e.x1 > frame.width or e.y1 > frame.height:
            out.append(f"{text.get_text()!r} at {np.round(e.extents, 1).tolist()}")
    return out


@pytest.mark.parametrize(
    "case",
    [
        _near(990.0, 990.0),
        _near(-990.0, -990.0),
        _near(-990.0, 990.0),
        _near(990.0, -990.0),
        _near(0.0, 0.0),
        # Across the whole allowed square: labels such as "-1000".
        _swap([[-MAX_COORD + 1, -MAX_COORD + 1], [MAX_COORD - 1, MAX_COORD - 1]]),
        # A small scene at the edge: labels of many digits, or an offset.
        _swap([[MAX_COORD - 1.6, -MAX_COORD + 0.8], [MAX_COORD - 0.8, -MAX_COORD + 0.8]]),
    ],
    ids=["+990,+990", "-990,-990", "-990,+990", "+990,-990", "origin", "whole", "edge"],
)
def test_a_frames_labels_lie_inside_it_wherever_the_scene_is(case: Case) -> None:
    env = gym.make("CrowdNav-v0", render_mode="rgb_array", num_agents=2)
    env.reset(seed=0, options={"case": case})
    assert env.render().shape == (480, 480, 3)  # the frame keeps its size
    renderer = FrameRenderer()
    renderer.draw(env.unwrapped.world)
    assert not _cut_off(renderer)
    env.step(0)
    renderer.draw(env.unwrapped.world)  # later frames of the case too
    assert not _cut_off(renderer)


def test_labels_fit_a_random_scene_and_then_one_far_away_in_the_same_renderer() -> None:
    env = gym.make("CrowdNav-v0", render_mode="rgb_array", num_agents=4)
    renderer = FrameRenderer()
    for case in (None, _near(-990.0, 990.0), None):
        env.reset(seed=1, options=None if case is None else {"case": case})
        renderer.draw(env.unwrapped.world)
        assert not _cut_off(renderer)


def test_a_frame_is_the_same_whichever_case_its_renderer_drew_before() -> None:
    env = gym.make("CrowdNav-v0", render_mode="rgb_array", num_agents=2)
    env.reset(seed=0, options={"case": _near(0.0, 0.0)})
    fresh = FrameRenderer().draw(env.unwrapped.world)
    used = FrameRenderer()
    env.reset(seed=0, options={"case": _near(990.0, -990.0)})
    used.draw(env.unwrapped.world)
    env.reset(seed=0, options={"case": _near(0.0, 0.0)})
    assert np.array_equal(used.draw(env.unwrapped.world), fresh)


def test_a_frame_too_small_for_its_labels_is_drawn_without_a_warning() -> None:
    env = gym.make("CrowdNav-v0", render_mode="rgb_array", num_agents=2)
    env.reset(seed=0, options={"case": _near(990.0, 990.0)})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert FrameRenderer(32).draw(env.unwrapped.world).shape == (32, 32, 3)
