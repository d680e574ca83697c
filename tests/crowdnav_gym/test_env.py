import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import crowdnav_gym
from crowdnav_gym import CrowdNavEnv, scenarios

STRAIGHT = 40  # full speed toward the goal: speed index 4 (of 5) x 9 + heading index 4


def run(env, action=STRAIGHT, seed=0, steps=1000):
    obs, info = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(action)
        out.append(obs)
        if term or trunc:
            break
    return np.array(out), r, term, trunc, info


def test_straight_action_is_full_speed_toward_goal():
    env = CrowdNavEnv(num_agents=1)
    env.reset(seed=0)
    assert np.allclose(env.unwrapped._unit_actions[STRAIGHT], [1.0, 0.0])
    assert np.allclose(env.unwrapped._unit_actions[-1], [0.0, 0.0])


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"crowd": "noncooperative"},
        {"crowd": "static", "norm": "right"},
        {"action_type": "continuous", "norm": "left"},
        {"num_agents": 1},
        {"num_agents": 6, "min_agents": 2, "num_slots": 4},
    ],
)
def test_gymnasium_and_sb3_checkers_pass(kwargs):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    for env_id in crowdnav_gym.ENV_IDS:
        env = gym.make(env_id, **kwargs)
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(gym.make(env_id, **kwargs), warn=True)


def test_registered_under_both_names():
    assert gym.make("CrowdNav-v0").unwrapped.config.num_agents == 4
    env = gym.make("crowdnav_gym:CrowdNav-v0", num_agents=3, norm="right")
    assert env.unwrapped.config.num_agents == 3 and env.unwrapped.config.norm == "right"


def test_reaching_the_goal_terminates_with_the_goal_reward():
    env = CrowdNavEnv(num_agents=1)
    _, r, term, trunc, info = run(env)
    assert term and not trunc and info["event"] == "goal" and r == pytest.approx(1.0)
    assert isinstance(r, float)


def test_collision_terminates_with_the_collision_reward():
    env = CrowdNavEnv(num_agents=2, crowd="static", case=scenarios.passing())
    _, r, term, _, info = run(env)
    assert term and info["event"] == "collision" and r == pytest.approx(-0.25)
    assert env.unwrapped.world.collided[0]


def test_time_limit_truncates():
    env = CrowdNavEnv(num_agents=1, time_limit=1.0)
    obs, r, term, trunc, info = run(env, action=45)  # stand still
    assert trunc and not term and info["event"] == "timeout"
    assert len(obs) == 11


@pytest.mark.parametrize(
    ("norm", "offset", "fires"),
    [
        ("right", -0.6, True),
        ("left", -0.6, False),
        ("left", 0.6, True),
        ("right", 0.6, False),
        ("none", -0.6, False),
    ],
)
def test_norm_reward_fires_for_the_wrong_passing_side(norm, offset, fires):
    case = scenarios.passing(distance=10.0, offset=offset)
    env = CrowdNavEnv(
        num_agents=2, crowd="noncooperative", norm=norm, norm_penalty=-0.05, case=case
    )
    env.reset(seed=0)
    kinds, total = set(), []
    for _ in range(60):
        _, r, term, trunc, info = env.step(STRAIGHT)
        kinds.add(info["norm_violation"])
        assert r == pytest.approx(info["reward_col"] + info["reward_norm"])
        total.append(info["reward_norm"])
        if term or trunc:
            break
    assert ("passing" in kinds) == fires
    assert (min(total) == pytest.approx(-0.05 * 0.1 / 0.5)) == fires  # dt / interval


def test_same_seed_same_episode_bit_for_bit_and_seeds_differ():
    a = run(CrowdNavEnv(crowd="noncooperative"), seed=5)[0]
    b = run(CrowdNavEnv(crowd="noncooperative"), seed=5)[0]
    c = run(CrowdNavEnv(crowd="noncooperative"), seed=6)[0]
    assert a.shape == b.shape and np.array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_observations_stay_in_the_space_and_info_describes_the_scene():
    env = CrowdNavEnv(num_agents=5, crowd="noncooperative")
    obs, info = env.reset(seed=2)
    for _ in range(200):
        assert env.observation_space.contains(obs)
        assert info["positions"].shape == (5, 2) and info["velocities"].shape == (5, 2)
        obs, _, term, trunc, info = env.step(env.action_space.sample())
        assert np.allclose(info["positions"], env.unwrapped.world.pos)
        if term or trunc:
            break


def test_an_agent_driven_away_from_its_goal_stays_in_the_space():
    # 20 m/s for 600 s: 12 km from the start, past any bound the scene itself suggests.
    env = gym.make(
        "CrowdNav-v0",
        action_type="continuous",
        v_pref_range=(20.0, 20.0),
        dt=1.0,
        time_limit=1e5,
        crowd="static",
        num_agents=2,
    )
    obs, _ = env.reset(seed=0)
    away = np.array([-1.0, 0.0], dtype=np.float32)
    for _ in range(600):
        obs, _, terminated, truncated, _ = env.step(away)
        assert not (terminated or truncated)
        assert env.observation_space.contains(obs), obs[:8]
    assert obs[0] > 1.2e4 and obs[6 + 5] > 1.2e4  # d_g and the neighbour's distance


def test_explicit_case_per_episode():
    env = CrowdNavEnv(num_agents=2, crowd="static")
    case = scenarios.crossing()
    env.reset(seed=0, options={"case": case})
    assert np.array_equal(env.unwrapped.world.pos, case.start)
    with pytest.raises(ValueError, match="case"):
        env.reset(options={"case": "crossing"})


@pytest.mark.parametrize("action", [46, -1, 2.5, np.nan, [1, 2], "a", None])
def test_bad_discrete_actions_raise_clearly(action):
    env = CrowdNavEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"allowed"):
        env.step(action)


@pytest.mark.parametrize("action", [[0.5], [0.1, 0.2, 0.3], [np.nan, 0.0], [1.5, 0.0], "up"])
def test_bad_continuous_actions_raise_clearly(action):
    env = CrowdNavEnv(action_type="continuous")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"allowed"):
        env.step(action)


def test_continuous_action_is_a_goal_frame_velocity_in_v_pref_units():
    env = CrowdNavEnv(num_agents=1, action_type="continuous")
    env.reset(seed=0)
    w = env.unwrapped.world
    before, goal_dir = w.pos[0].copy(), (w.goal[0] - w.pos[0]) / np.hypot(*(w.goal[0] - w.pos[0]))
    env.step(np.array([1.0, 0.0], dtype=np.float32))
    assert np.allclose(w.pos[0] - before, goal_dir * w.v_pref[0] * 0.1)


def test_step_out_of_order_raises():
    env = CrowdNavEnv(num_agents=1)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    run(env)
    with pytest.raises(RuntimeError, match="ended"):
        env.step(0)


@pytest.mark.parametrize("scenario", [None, "doorway"])
def test_the_envs_own_methods_before_reset_say_so(scenario):
    """They read the episode's world, and had failed with Python's AttributeError of
    None."""
    env = CrowdNavEnv(num_agents=2, **({"scenario": scenario} if scenario else {}))
    for name, call in (
        ("action_velocity", lambda: env.action_velocity(0)),
        ("action_mask", env.action_mask),
        ("feasible_directions", env.feasible_directions),
    ):
        with pytest.raises(RuntimeError, match=rf"^{name}\(\) before reset\(\): call env"):
            call()
    env.reset(seed=0)
    assert env.action_mask().shape == (env.action_space.n,)


def test_bad_render_mode_and_bad_kwargs():
    with pytest.raises(ValueError, match="render_mode 'video'; allowed: None | 'human' | 'rgb_a"):
        CrowdNavEnv(render_mode="video")
    with pytest.raises(ValueError, match="unknown config field"):
        gym.make("CrowdNav-v0", agents=3)


def test_rgb_array_frames_and_episode_plot(tmp_path):
    from crowdnav_gym.render import plot_trajectory

    env = gym.make("CrowdNav-v0", render_mode="rgb_array", crowd="noncooperative")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    for _ in range(30):
        _, _, term, trunc, _ = env.step(STRAIGHT)
        if term or trunc:
            break
    later = env.render()
    assert later.shape == frame.shape and not np.array_equal(later, frame)
    path = tmp_path / "episode.png"
    plot_trajectory(env.unwrapped.trajectory(), path, title="test")
    assert path.stat().st_size > 5000 and path.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_ppo_trains_a_few_thousand_steps():
    from stable_baselines3 import PPO

    env = gym.make("CrowdNav-v0", crowd="noncooperative", num_agents=2)
    model = PPO("MlpPolicy", env, n_steps=512, batch_size=128, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=2048)
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(int(action))


@pytest.mark.parametrize("window", [1, 2])
def test_observed_neighbour_velocity_is_the_mean_over_the_window(window):
    from crowdnav_gym.joint_state import EGO_DIM, OVX, OVY, VX, VY

    # The non-cooperative crowd sets off from rest at constant velocity: after one step
    # its mean velocity over two steps is half its velocity.
    env = CrowdNavEnv(
        config=crowdnav_gym.CrowdNavConfig(
            num_agents=2, crowd="noncooperative", num_slots=1, velocity_window=window
        ),
        case=scenarios.crossing(),
    )
    env.reset(seed=0)
    obs, *_ = env.step(STRAIGHT)
    world = env.unwrapped.world
    seen = np.hypot(*obs[EGO_DIM + np.array([OVX, OVY])])
    assert seen == pytest.approx(np.hypot(*world.vel[1]) / window, rel=1e-6)
    assert np.hypot(*obs[[VX, VY]]) == pytest.approx(np.hypot(*world.vel[0]), rel=1e-6)


def test_reset_info_has_the_keys_of_a_steps_info():
    env = gym.make("CrowdNav-v0", num_agents=3)
    _, first = env.reset(seed=0)
    *_, later = env.step(STRAIGHT)
    assert set(first) == set(later)
    assert first["min_gap"] > 0 and math.isfinite(first["min_gap"])
    assert gym.make("CrowdNav-v0", num_agents=1).reset(seed=0)[1]["min_gap"] == math.inf


def test_an_action_of_the_other_action_type_says_how_to_load_the_policy_for_this_env():
    # A policy loaded with the default (discrete) config acting in a continuous env, and
    # the reverse: the refusal names the likely cause and the fix.
    fix = "agents.load_policy(name, env.unwrapped.config)"
    env = CrowdNavEnv(action_type="continuous")
    env.reset(seed=0)
    with pytest.raises(ValueError) as err:
        env.step(17)
    assert str(err.value).startswith("action 17: one number; allowed: 2 numbers in [-1, 1];")
    assert "looks like a discrete action" in str(err.value) and fix in str(err.value)
    env = CrowdNavEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError) as err:
        env.step(np.array([0.5, 0.1]))
    assert "allowed: one integer in [0, 46); it looks like a continuous action" in str(err.value)
    assert fix in str(err.value)
    with pytest.raises(ValueError) as err:  # two integers: no guess
        env.step([1, 2])
    assert str(err.value) == "action [1, 2]: allowed: one integer in [0, 46)"
