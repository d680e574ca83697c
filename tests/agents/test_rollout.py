"""Cases run in lockstep (``simulate_many``) against the same cases run one by one."""

from __future__ import annotations

import numpy as np
import pytest

import agents
from agents.base import Policy
from agents.rollout import Rollout, simulate, simulate_many
from crowdnav_gym import scenarios
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.joint_state import DG


class TowardGoal(Policy):
    """The candidate heading nearest the goal direction, slowing near the goal: a pure
    function of each row, so any batch composition chooses the same actions."""

    name = "toward-goal"

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        ua = self.unit_actions
        heading = np.arctan2(ua[:, 1], ua[:, 0])
        speed = np.hypot(ua[:, 0], ua[:, 1])
        # Full speed far from the goal, the slowest moving action within 1 m.
        want = np.where(obs[:, DG] > 1.0, speed.max(), speed[speed > 0].min())
        score = -np.abs(heading)[None] - np.abs(speed[None] - want[:, None])
        return score.argmax(axis=1)


def cases(num: int, seed: int, config: CrowdNavConfig) -> list[scenarios.Case]:
    rng = np.random.default_rng(seed)
    return [
        scenarios.mixed_case(rng, int(rng.integers(2, config.num_agents + 1)), config, True, 0.3)
        for _ in range(num)
    ]


def assert_same(a: Rollout, b: Rollout) -> None:
    np.testing.assert_array_equal(a.trajectory.position, b.trajectory.position)
    np.testing.assert_array_equal(a.trajectory.velocity, b.trajectory.velocity)
    np.testing.assert_array_equal(a.trajectory.active, b.trajectory.active)
    np.testing.assert_array_equal(a.trajectory.time_to_goal, b.trajectory.time_to_goal)
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.min_gap, b.min_gap)
    np.testing.assert_array_equal(a.reached, b.reached)
    np.testing.assert_array_equal(a.collided, b.collided)


@pytest.mark.parametrize("record", [True, False])
def test_lockstep_equals_one_by_one_for_a_row_wise_policy(record):
    cfg = CrowdNavConfig(num_agents=4, num_slots=3)
    policy = TowardGoal(cfg)
    batch = cases(12, 0, cfg)
    many = simulate_many(batch, policy, cfg, np.random.default_rng(0), record_states=record)
    one = [simulate(c, policy, cfg, np.random.default_rng(0), record_states=record) for c in batch]
    assert len(many) == len(batch)
    # The cases end at different steps: the batch shrinks as they finish.
    assert len({len(r.trajectory.time) for r in one}) > 1
    for a, b in zip(one, many, strict=True):
        assert_same(a, b)
    if not record:
        for r, c in zip(many, batch, strict=True):
            assert r.states.shape == (0, c.num_agents, cfg.obs_dim)


def test_lockstep_uses_the_policys_own_joint_states_when_its_slots_differ():
    world_cfg = CrowdNavConfig(num_agents=4, num_slots=3)
    policy = TowardGoal(world_cfg.replace(num_slots=1))
    batch = cases(6, 1, world_cfg)
    many = simulate_many(batch, policy, world_cfg, record_states=True)
    for case, rollout in zip(batch, many, strict=True):
        assert_same(simulate(case, policy, world_cfg, record_states=True), rollout)
        assert rollout.states.shape[-1] == world_cfg.obs_dim


def test_lockstep_sa_cadrl_matches_one_by_one_on_these_cases():
    cfg = CrowdNavConfig(num_agents=4, num_slots=3)
    policy = agents.load_policy("sa-cadrl-right", cfg)
    batch = cases(8, 2, cfg)
    many = simulate_many(batch, policy, cfg, record_states=True)
    for case, rollout in zip(batch, many, strict=True):
        assert_same(simulate(case, policy, cfg, record_states=True), rollout)


def test_lockstep_exploration_is_seeded():
    cfg = CrowdNavConfig(num_agents=3, num_slots=2)
    policy = agents.load_policy("sa-cadrl-none", cfg, untrained=True)
    policy.epsilon = 0.3
    batch = cases(5, 3, cfg)
    runs = []
    for _ in range(2):
        policy.rng = np.random.default_rng(7)
        runs.append(simulate_many(batch, policy, cfg, record_states=True))
    for a, b in zip(*runs, strict=True):
        assert_same(a, b)
    greedy = agents.load_policy("sa-cadrl-none", cfg, untrained=True)
    greedy.net.load_state_dict(policy.net.state_dict())
    plain = simulate_many(batch, greedy, cfg, record_states=True)
    assert any(
        a.trajectory.position.shape != b.trajectory.position.shape
        or not np.array_equal(a.trajectory.position, b.trajectory.position)
        for a, b in zip(runs[0], plain, strict=True)
    ), "exploration at 0.3 changed no trajectory"


def test_orca_runs_case_by_case():
    cfg = CrowdNavConfig(num_agents=3, num_slots=2)
    orca = agents.load_policy("orca", cfg)
    batch = cases(3, 4, cfg)
    many = simulate_many(batch, orca, cfg, np.random.default_rng(5), record_states=True)
    rng = np.random.default_rng(5)
    for case, rollout in zip(batch, many, strict=True):
        assert_same(simulate(case, orca, cfg, rng, record_states=True), rollout)


def test_no_cases():
    cfg = CrowdNavConfig(num_agents=2, num_slots=1)
    assert simulate_many([], TowardGoal(cfg), cfg) == []
