"""The public API as README.md shows it, written as a user would, for mypy --strict.

Type-checked by tests/test_typing.py, never run nor collected: each function only has
to be well typed. Annotations on the left-hand sides pin the types users rely on.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from matplotlib.figure import Figure
from numpy.typing import NDArray
from stable_baselines3 import PPO

import agents
import crowdnav_gym
from agents import evaluation
from agents.base import Policy
from agents.lookahead import Lookahead
from agents.networks import (
    CADRLValueNet,
    SymmetricFeaturesExtractor,
    SymmetricValueNet,
    fresh_network,
)
from agents.orca import ORCAPolicy
from agents.rollout import Rollout, simulate, simulate_many
from agents.sb3 import ValueNetPolicy, VLearning
from agents.value_policy import CADRLPolicy, SACADRLPolicy, ValuePolicy
from agents.weights_io import load_network, save_network
from crowdnav_gym import CrowdNavConfig, CrowdNavEnv, Trajectory, maps, metrics, scenarios
from crowdnav_gym.crowd import NonCooperative, make_crowd
from crowdnav_gym.render import plot_trajectory
from crowdnav_gym.world import World


class Standing:
    """A crowd as the Crowd protocol allows one: velocities alone, no reset."""

    def velocities(self, world: World, agents: NDArray[Any]) -> NDArray[Any]:
        return np.zeros((len(agents), 2))


def the_environment() -> None:
    env = gym.make("CrowdNav-v0", num_agents=4, norm="right", render_mode="rgb_array")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    positions: NDArray[Any] = info["positions"]
    print(positions, info["velocities"], info["reward_col"], info["event"], reward)
    frame = env.render()
    print(frame, terminated or truncated)

    # The unwrapped env is the package's: its config and episode record.
    inner = env.unwrapped
    assert isinstance(inner, CrowdNavEnv)
    config: CrowdNavConfig = inner.config
    low: NDArray[Any] = inner.observation_space.low
    traj: Trajectory = inner.trajectory()
    fig: Figure = plot_trajectory(traj, "episode.png", title="episode")
    plot_trajectory(inner.trajectory(), Path("episode.png"), label_every=1.0)
    print(config.obs_dim + 1, fig, low)

    # A case for one episode, and the canonical and random ones.
    case: crowdnav_gym.Case = scenarios.passing()
    obs, info = env.reset(options={"case": case})
    cases: list[crowdnav_gym.Case] = scenarios.test_set(10, 2, 0)
    print(cases[0].num_agents, case.reflected(), scenarios.swap(4), scenarios.circle(6))
    # A hand-made case, from lists as the README writes one; read back as arrays.
    own = crowdnav_gym.Case(
        [[-4.0, 0.0], [4.0, 0.0]],
        [[4.0, 0.0], [-4.0, 0.0]],
        [0.3, 0.3],
        [1.0, 1.0],
        name="swap",
        obstacles=[[(0.0, 2.0), (1.0, 2.0)]],
    )
    start: NDArray[Any] = own.start
    env.reset(options={"case": own})
    print(start.shape)

    # The env class directly, with a config and keywords.
    direct = CrowdNavEnv(CrowdNavConfig(num_agents=2), render_mode=None, scenario="passing")
    obs2, _ = direct.reset(seed=1)
    obs2, r, done, cut, _ = direct.step(0)
    total: float = r + 1.0
    print(obs2.shape, total, done, cut, direct.action_mask(), direct.observation_space)
    direct.close()


def configs() -> None:
    config = CrowdNavConfig(
        num_agents=2,
        scenario="random",
        norm="left",
        time_limit=20.0,
        radius_range=(0.2, 0.4),
        action_speeds=(0.5, 1.0),
        obstacles=(maps.box(0.0, 0.0, 1.0, 1.0), maps.segment((-3.0, 2.0), (3.0, 2.0))),
    )
    other = config.replace(dt=0.2, crowd="static")
    also = CrowdNavConfig.from_kwargs(num_agents=3)
    fields: dict[str, Any] = other.to_dict()
    print(also.obs_dim, fields, config.reward()["norm_penalty"])
    env = gym.make("CrowdNav-v0", config=config, crowd=agents.load_policy("orca"))
    env2 = gym.make("CrowdNavObstacles-v0", config=CrowdNavConfig(scenario="doorway"))
    print(env, env2, crowdnav_gym.ENV_IDS)


def policies(batch_of_obs: NDArray[Any]) -> None:
    env = gym.make("CrowdNav-v0")
    obs, _ = env.reset(seed=0)
    policy: Policy = agents.load_policy("sa-cadrl-right")
    action = policy.act(obs)
    actions = policy.act(batch_of_obs)
    env.step(action)
    print(actions)
    crowd_env = gym.make("CrowdNav-v0", crowd=policy)
    print(crowd_env)
    policy = agents.load_policy("sa-cadrl-right", weights="runs/sa-cadrl-right.pt")
    policy = agents.load_policy("sa-cadrl-right", weights=Path("runs/sa-cadrl-right.pt"))
    inner = env.unwrapped
    assert isinstance(inner, CrowdNavEnv)
    policy = agents.load_policy("cadrl", inner.config)
    policy = agents.load_policy(
        "sa-cadrl-right", lookahead_reward={"norm_penalty": -0.1}, norm_window=0.5
    )
    fresh = agents.load_policy("sa-cadrl-none", untrained=True, seed=3)
    print(fresh.name, agents.POLICY_NAMES, agents.weights_path("cadrl"))
    orca = agents.load_policy("orca")
    assert isinstance(orca, ORCAPolicy)
    noise: float = orca.crowd.perturb
    print(noise)

    # Value policies: their costs, scores and network.
    sa = agents.load_policy("sa-cadrl-right")
    assert isinstance(sa, SACADRLPolicy)
    sa.turn_cost, sa.speed_cost = 0.0, 0.5
    scores = sa.action_values(obs)
    greedy: NDArray[Any] = sa.greedy(np.asarray(batch_of_obs, dtype=np.float64))
    print(scores, greedy, sa.lookahead.horizon)
    net, meta = load_network(agents.weights_path("sa-cadrl-right"))
    reward: dict[str, Any] = meta["reward"]
    assert isinstance(net, SymmetricValueNet)
    own = SACADRLPolicy(net, horizon_distance=None, horizon=2.0)
    print(own.act(obs), reward, net.num_slots)
    cadrl_net, _ = load_network("runs/cadrl.pt", num_slots=1)
    assert isinstance(cadrl_net, CADRLValueNet)
    print(CADRLPolicy(cadrl_net).act(obs), save_network(net, "runs/copy.pt", {"note": 1}))
    # Fresh networks of either kind, for the policy of that kind.
    print(CADRLPolicy(fresh_network(True)), SACADRLPolicy(fresh_network(False, 3, seed=1)))
    weights: torch.Tensor = net.encoder.norm.ego_scale
    print(weights)
    look = Lookahead(CrowdNavConfig(), free_run_clearance=0.5, bound_values=False)
    print(look.gamma)

    # Among obstacles, the env's mask of feasible actions.
    env = gym.make("CrowdNavDiffDrive-v0")
    env = gym.make("CrowdNavObstacles-v0")
    env = gym.make("CrowdNav-v0", vehicle="diff_drive", scenario="doorway")
    obs, info = env.reset(seed=0)
    action = policy.act(obs, action_mask=info["action_mask"])
    print(action, info["free_range"], info["subgoal"])


def stable_baselines(obs: NDArray[Any]) -> None:
    env = gym.make("CrowdNav-v0")
    model = VLearning("ValueNetPolicy", env, tensorboard_log="runs", seed=0)
    model = model.learn(100, progress_bar=True)
    model.save("sa_cadrl.zip")
    action, state = VLearning.load("sa_cadrl.zip").predict(obs)
    print(action, state)
    loaded = VLearning.load("sa_cadrl.zip", env=env)
    loaded.set_env(env)
    loaded.learn(10, reset_num_timesteps=False)
    loaded.update_settings(batch_size=128, eval_interval=5)
    history: list[dict[str, Any]] = loaded.eval_history
    value_policy: ValuePolicy = loaded.value_policy
    value_policy.turn_cost = 0.5
    sb3_policy: ValueNetPolicy = loaded.policy
    steps: int = loaded.cases_per_episode + loaded.batch_size + loaded.max_agents
    gamma: float = loaded.gamma * loaded.exploration_final_eps
    n_step: int | None = loaded.n_step
    print(history, value_policy.name, steps, gamma, n_step, loaded.mirror_both)
    save_network(sb3_policy.value_net, "runs/trained.pt", {"episodes": 10})
    model = VLearning(
        ValueNetPolicy,
        env,
        learning_rate=lambda progress: 1e-3 * progress,
        policy_kwargs={"network": "symmetric", "horizon": 2.0},
        max_agents=4,
        n_step=None,
        device=torch.device("cpu"),
    )
    print(model.evaluate()["success_rate"], model.validation_loss())

    ppo = PPO(
        "MlpPolicy", env, policy_kwargs={"features_extractor_class": SymmetricFeaturesExtractor}
    )
    ppo.learn(1000)
    again = PPO.load(
        "ppo.zip", env=env, custom_objects={"observation_space": env.observation_space}
    )
    print(again.predict(obs))


def evaluating() -> None:
    cases = scenarios.test_set(100, 2, 0)
    result = evaluation.evaluate("sa-cadrl-right", cases, processes=2, seed=0)
    result = evaluation.evaluate(
        "sa-cadrl-right", cases, policy_options={"lookahead_reward": {"norm_penalty": -0.1}}
    )
    result = evaluation.evaluate(agents.load_policy("orca"), cases, CrowdNavConfig(num_agents=2))
    name: str = result["policy"]
    summary = result["summary"]
    rate: float = summary["success_rate"]
    left, right = summary["norm_preference"]["passing"]
    extra: float = summary["extra_time_avg"] + summary["min_sep_p10"]
    again = metrics.summarize(result["cases"])
    count: int = again["cases"] + again["passing_trajectories"]
    print(name, rate + left + right, extra, count)
    print(evaluation.markdown_row("ORCA", 2, again), evaluation.TABLE_HEADER)
    # Any crowd object, the protocol's reset left out.
    result = evaluation.evaluate(Standing(), cases)


def measuring(case: crowdnav_gym.Case) -> None:
    config = CrowdNavConfig(num_agents=case.num_agents)
    ro: Rollout = simulate(case, agents.load_policy("orca"), config)
    traj = ro.trajectory
    m = metrics.case_metrics(traj)
    ok: bool = m.success and not m.collision
    t: float = metrics.extra_time(traj) + metrics.min_separation(traj)
    side: str = metrics.passing_side(traj)
    times: dict[str, NDArray[Any]] = metrics.norm_violation_times(traj, "right")
    summary = metrics.summarize([m, metrics.case_metrics(traj)])
    rate: float = summary["timeout_rate"] + summary["success_rate"]
    lefty, righty = summary["norm_preference"]["crossing"]
    print(ok, t, side, times, rate, lefty > righty, m.left_violations["passing"])
    report(summary)  # a user's own helper for any dict of figures
    for key in ["success_rate", "collision_rate"]:  # names held in a variable
        print(summary[key])
    loaded = agents.load_policy("sa-cadrl-right")
    if isinstance(loaded, SACADRLPolicy):
        save_network(loaded.net, "runs/copy.pt", {})  # a loaded policy's own network
    make_crowd("orca").reset(World(config, case), np.random.default_rng(0))
    print(simulate(case, NonCooperative(), config, np.random.default_rng(1), record_states=True))
    rollouts: list[Rollout] = simulate_many([case], Standing(), config)
    print(rollouts, CrowdNavConfig(crowd=Standing()), gym.make("CrowdNav-v0", crowd=Standing()))


def report(figures: dict[str, Any]) -> None:
    print(figures)
