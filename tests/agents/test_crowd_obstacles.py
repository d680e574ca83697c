"""Policies driving the crowd in scenes with static obstacles: ORCA avoids the walls as
the env's own ORCA crowd does; value policies, whose joint states hold no obstacles, are
refused rather than let walk through them."""

import gymnasium as gym
import numpy as np
import pytest

import agents
import crowdnav_gym  # noqa: F401
from agents.rollout import simulate
from crowdnav_gym import Case
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.maps import clearance, segment


def _deepest_wall_overlap(env, seeds) -> float:
    worst = 0.0
    for seed in seeds:
        env.reset(seed=seed)
        w = env.unwrapped.world
        while True:
            *_, term, trunc, _ = env.step(45)  # agent 0 stands: the crowd walks
            others = w.active[1:]
            overlap = w.radius[1:] - clearance(w.pos[1:], w.polygons)
            worst = max(worst, float(overlap[others].max(initial=0.0)))
            if term or trunc:
                break
    return worst


def test_orca_policy_as_the_crowd_keeps_clear_of_the_walls():
    env = gym.make("CrowdNav-v0", scenario="doorway", crowd=agents.load_policy("orca"))
    # Before, 0.48 m deep into the wall over these seeds.
    assert _deepest_wall_overlap(env, range(3)) <= 1e-6


@pytest.mark.parametrize("name", ["cadrl", "sa-cadrl-right"])
def test_a_value_policy_crowd_is_refused_where_there_are_walls(name):
    crowd = agents.load_policy(name)
    env = gym.make("CrowdNav-v0", scenario="doorway", crowd=crowd)
    with pytest.raises(ValueError, match=rf"crowd '{name}' does not see static obstacles"):
        env.reset(seed=0)
    # In open space it drives the crowd as before.
    open_env = gym.make("CrowdNav-v0", num_agents=3, crowd=crowd)
    open_env.reset(seed=0)
    open_env.step(0)


def test_rollouts_refuse_a_value_policy_among_obstacles_and_take_orca():
    wall = segment((3.0, -0.5), (3.0, 0.5))
    case = Case(
        [[0.0, 0.0], [6.0, 2.0]],
        [[6.0, 0.0], [0.0, 2.0]],
        [0.3, 0.3],
        [1.0, 1.0],
        obstacles=(wall,),
    )
    config = CrowdNavConfig(num_agents=2)
    with pytest.raises(ValueError, match="does not see static obstacles.*'noncooperative'"):
        simulate(case, agents.load_policy("sa-cadrl-none", config), config)
    traj = simulate(case, agents.load_policy("orca", config), config).trajectory
    assert traj.reached.all() and not traj.collided.any()
    assert (clearance(traj.position[:, 0], (wall,)) >= 0.3 - 1e-6).all()


def test_one_noisy_crowd_object_shared_by_a_vector_of_envs_keeps_each_envs_seed():
    """gym.make_vec passes one crowd= object to every env: each env's ORCA noise must
    still come from its own seed, as when it runs alone."""
    import agents.orca

    def run(env, steps=30):
        out = [env.reset(seed=0)[0]]
        out += [env.step(45)[0] for _ in range(steps)]
        return np.array(out)

    alone = run(gym.make("CrowdNav-v0", crowd=agents.orca.ORCAPolicy(perturb=0.2)))
    shared = agents.orca.ORCAPolicy(perturb=0.2)
    vec = gym.make_vec("CrowdNav-v0", num_envs=2, vectorization_mode="sync", crowd=shared)
    first = [vec.reset(seed=0)[0][0]]
    first += [vec.step(np.array([45, 45]))[0][0] for _ in range(30)]
    assert np.array_equal(np.array(first), alone)


def test_one_noisy_orca_policy_shared_by_envs_on_different_maps_keeps_each_envs_seed():
    """The policy builds an ORCA crowd per map: stepping another env on another map with
    the same crowd object changes nothing in this one's episode."""
    import agents.orca

    def episode(crowd, other=None, steps=40):
        env = gym.make("CrowdNav-v0", crowd=crowd, scenario="pillars")
        side = None if other is None else gym.make("CrowdNav-v0", crowd=crowd, scenario=other)
        if side is not None:
            side.reset(seed=1)
        out = [env.reset(seed=0)[1]["positions"]]
        for _ in range(steps):
            out.append(env.step(45)[4]["positions"])
            if side is not None:
                side.step(45)
        return np.array(out)

    alone = episode(agents.orca.ORCAPolicy(perturb=0.2))
    assert np.array_equal(episode(agents.orca.ORCAPolicy(perturb=0.2), other="corridor"), alone)
