"""render_mode="human" in a matplotlib window (no pygame), warned about at once and
drawing nothing where no window can open; and drawing leaves pyplot's backend, the
user's, as it was."""

import os
import subprocess
import sys
import warnings

import gymnasium as gym
import matplotlib.pyplot as plt
import numpy as np
import pytest

import crowdnav_gym  # noqa: F401  (registers CrowdNav-v0)
from crowdnav_gym import render


def test_human_mode_without_a_window_warns_when_the_env_is_made_and_shows_nothing():
    # The suite runs on Agg, as a machine without a display does.
    assert plt.get_backend().lower() == "agg"
    with pytest.warns(
        UserWarning, match=r"(?i)backend 'agg' cannot open a window.*render_mode='rgb_array'"
    ) as caught:
        env = gym.make("CrowdNav-v0", render_mode="human")
    # Pointed at the line that made it, not into gymnasium or the env.
    assert [w.filename for w in caught] == [__file__]
    figures = plt.get_fignums()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nor a warning per frame
        env.reset(seed=0)
        env.step(0)
        assert env.render() is None
    assert env.unwrapped._window is None and env.unwrapped._renderer is None
    assert plt.get_fignums() == figures
    env.close()
    # The window itself, asked for directly, still refuses.
    with pytest.raises(RuntimeError, match=r"(?i)backend 'agg' cannot open"):
        render.HumanWindow(10)


def test_gymnasiums_check_env_passes_headless_with_its_default_arguments():
    # It makes the env in every declared render mode, "human" included.
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        for env_id in crowdnav_gym.ENV_IDS:
            check_env(gym.make(env_id).unwrapped)


def test_human_mode_shows_each_reset_and_step_at_the_envs_rate(monkeypatch):
    # Agg taken as a backend that can show: the window's frames are then inspectable.
    monkeypatch.setattr(render, "_non_interactive_backends", set)
    pauses = []
    monkeypatch.setattr(plt, "pause", pauses.append)
    kw = {"num_agents": 3, "crowd": "noncooperative"}
    shown = gym.make("CrowdNav-v0", render_mode="human", **kw)
    frames = gym.make("CrowdNav-v0", render_mode="rgb_array", **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # Agg's "cannot be shown"
        shown.reset(seed=4)
        frames.reset(seed=4)
        window = shown.unwrapped._window
        assert np.array_equal(window.image.get_array(), frames.render())
        for _ in range(3):
            shown.step(0)
            frames.step(0)
            assert np.array_equal(window.image.get_array(), frames.render())
        assert shown.render() is None
    # One pause per frame, each one env step long: the episode plays in real time.
    assert pauses == [0.1] * 5
    number = window.fig.number
    assert plt.fignum_exists(number)
    shown.close()
    assert not plt.fignum_exists(number) and shown.unwrapped._window is None


def test_drawing_frames_and_episodes_keeps_the_users_pyplot_backend(tmp_path):
    """A user on a display who renders frames must still see their own plt.show()."""
    probe = (
        "import matplotlib, gymnasium as gym, crowdnav_gym\n"
        "from crowdnav_gym.render import plot_trajectory\n"
        "env = gym.make('CrowdNav-v0', render_mode='rgb_array')\n"
        "env.reset(seed=0); env.step(0); env.render()\n"
        f"plot_trajectory(env.unwrapped.trajectory(), {str(tmp_path / 'e.png')!r})\n"
        "print(matplotlib.get_backend())\n"
    )
    env = {**os.environ, "MPLBACKEND": "svg"}
    out = subprocess.run(
        [sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=False
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "svg"


def test_render_without_a_render_mode_says_why_it_draws_nothing():
    env = gym.make("CrowdNav-v0")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match=r'without a render_mode draws nothing.*"rgb_array"'):
        assert env.render() is None
