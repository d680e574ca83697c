"""A frame depends on its case alone, however many cases the renderer saw before."""

import gymnasium as gym
import numpy as np

import crowdnav_gym  # noqa: F401
from crowdnav_gym.render import FrameRenderer


def last_frame(draw_every: int, episodes: int = 4) -> tuple[np.ndarray, np.ndarray]:
    env = gym.make("CrowdNav-v0", render_mode="rgb_array")
    env.reset(seed=0)
    for ep in range(episodes):
        if ep % draw_every == 0:
            env.render()
        env.reset()
    return env.render(), FrameRenderer().draw(env.unwrapped.world)


def test_frames_do_not_depend_on_which_earlier_episodes_were_drawn():
    """Some episodes drawn, some skipped: the last frame is what a fresh renderer draws.
    The renderer once keyed its limits on id(case), and a new case, allocated where a
    freed one was, kept the old case's limits."""
    for _ in range(6):
        for every in (1, 2, 3):
            got, want = last_frame(every)
            assert np.array_equal(got, want)
