"""A goal nearer a wall than agent 0's radius, which the world accepts since the goal
tolerance lets the disc stop short of the wall: the action mask allows the runs that
arrive before touching it, so agent 0 gets there (it stood short of such a goal with
only "stop" allowed until its time ran out)."""

import gymnasium as gym
import numpy as np
import pytest

import agents
import crowdnav_gym  # noqa: F401  (registers the envs)
from crowdnav_gym import Case


def _block(face_x: float) -> tuple:
    """A solid 0.5 m square whose left face is at ``face_x``, across y = 0."""
    return ((face_x, -0.25), (face_x + 0.5, -0.25), (face_x + 0.5, 0.25), (face_x, 0.25))


def _env(vehicle: str, gap: float) -> gym.Env:
    # Agent 0's goal (3, 0) is ``gap`` m from the wall; its radius is 0.3 m.
    return gym.make("CrowdNav-v0", num_agents=2, vehicle=vehicle, obstacles=(_block(3.0 + gap),))


@pytest.mark.parametrize("vehicle", ["holonomic", "diff_drive"])
@pytest.mark.parametrize("gap", [0.21, 0.25, 0.3])
def test_the_shipped_policy_reaches_a_goal_nearer_a_wall_than_its_radius(vehicle, gap):
    case = Case([[-3, 0], [3, 3]], [[3, 0], [-3, 3]], [0.3, 0.3], [1.0, 1.0])
    env = _env(vehicle, gap)
    obs, info = env.reset(seed=0, options={"case": case})
    policy = agents.load_policy("sa-cadrl-right", env.unwrapped.config)
    for _ in range(200):
        obs, _, terminated, truncated, info = env.step(
            policy.act(obs, action_mask=info["action_mask"])
        )
        if terminated or truncated:
            break
    assert info["event"] == "goal"
    assert np.hypot(*(info["positions"][0] - [3.0, 0.0])) <= 0.1


def _hold(env: gym.Env, case: Case, action: int) -> str | None:
    env.reset(seed=0, options={"case": case})
    for _ in range(30):
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    return info["event"]


def test_a_run_toward_such_a_goal_is_allowed_exactly_when_it_arrives_before_the_wall():
    # 0.215 m from the goal, facing it: the centre comes within the 0.1 m tolerance
    # after 0.115 m and the disc touches the wall after 0.125 m, so a step that ends in
    # that centimetre arrives and one that overshoots it collides. By hand, for the
    # step lengths of the five speeds (0.02, 0.04, 0.06, 0.08, 0.1 m at 1 m/s): 6, 3, 2,
    # 2 and 2 steps to come within the tolerance, ending 0.12, 0.12, 0.12, 0.16 and
    # 0.2 m on: the three slowest arrive.
    case = Case([[2.785, 0], [-3, 3]], [[3, 0], [-3, 4]], [0.3, 0.3], [1.0, 1.0])
    env = _env("holonomic", 0.21)
    _, info = env.reset(seed=0, options={"case": case})
    mask = info["action_mask"]
    units = env.unwrapped._unit_actions
    straight = np.flatnonzero((np.abs(units[:, 1]) < 1e-12) & (units[:, 0] > 0))
    assert np.allclose(units[straight, 0], [0.2, 0.4, 0.6, 0.8, 1.0])
    expected = [True, True, True, False, False]
    assert list(mask[straight]) == expected
    # The world agrees: held, each allowed one arrives and each refused one collides.
    for action, allowed in zip(straight, expected, strict=True):
        assert _hold(env, case, int(action)) == ("goal" if allowed else "collision")
    # (Straight at the goal, the goal frame's heading stays the world's, so holding the
    # index holds the run the mask judged.)
