"""Known answers for the world's stepping, the env's step, the action set, the rollouts,
the Table 1 harness and the value policies' greedy choice: small scenes whose outcome
is worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from agents.base import Policy
from agents.evaluation import TABLE_HEADER, evaluate, format_cell, markdown_row
from agents.rollout import simulate, simulate_many
from agents.value_policy import SACADRLPolicy
from crowdnav_gym import CrowdNavConfig, CrowdNavEnv, actions, maps
from crowdnav_gym.joint_state import DG, EGO_DIM, OVY, VX, VY
from crowdnav_gym.scenarios import Case
from crowdnav_gym.world import World


def _world(start, goal, radius, v_pref, **config):
    case = Case(np.array(start, float), np.array(goal, float), radius, v_pref)
    return World(CrowdNavConfig(num_agents=len(start), **config), case)


# -- the world ---------------------------------------------------------------------------
def test_default_time_limit_is_set_by_the_slowest_agent():
    """Three times the longest straight-line time to goal over all agents, plus 5 s:
    agent 0 needs 4 m / 1 m/s = 4 s, agent 1 3 m / 0.5 m/s = 6 s, so 3 * 6 + 5 = 23 s."""
    w = _world([[0, 0], [0, 3]], [[4, 0], [3, 3]], [0.3, 0.3], [1.0, 0.5])
    assert w.time_limit == pytest.approx(23.0)


def test_preferred_velocity_slows_so_as_to_stop_on_the_goal():
    """Full v_pref far from the goal; within one step of it, the speed that lands on
    it: 0.05 m away at dt = 0.1 s is 0.5 m/s, not v_pref."""
    w = _world([[0, 0], [0, 2]], [[0.05, 0], [0, 7]], [0.3, 0.3], [1.0, 1.2])
    assert np.allclose(w.preferred_velocities(), [[0.5, 0.0], [0.0, 1.2]])


def test_the_slightest_overlap_within_a_step_is_a_collision():
    """Discs 0.005 m apart, one closing by 0.01 m in the step: they end 0.005 m into
    each other, and both collide, with that (negative) least gap."""
    w = _world([[0, 0], [0.605, 0]], [[5, 0], [5, 3]], [0.3, 0.3], [1.0, 1.0])
    ev = w.step(np.array([[0.1, 0.0], [0.0, 0.0]]))
    assert ev.collided.tolist() == [True, True]
    assert ev.min_gap == pytest.approx([-0.005, -0.005])
    assert not w.active.any() and not w.reached.any()


def test_an_agent_that_collides_in_the_step_it_would_arrive_has_not_arrived():
    """Agent 0 ends the step 0.05 m from its goal (within the 0.1 m tolerance) but
    0.02 m into agent 1: a collision, not an arrival, and no arrival time."""
    w = _world([[0, 0], [0.68, 0]], [[0.15, 0], [5, 0]], [0.3, 0.3], [1.0, 1.0])
    ev = w.step(np.array([[1.0, 0.0], [0.0, 0.0]]))
    assert ev.collided[0] and not ev.reached[0]
    assert w.collided[0] and not w.reached[0] and math.isnan(w.time_to_goal[0])


@pytest.mark.parametrize(("miss", "arrives"), [(0.08, True), (0.12, False)])
def test_arrival_is_passing_within_the_goal_tolerance(miss, arrives):
    """An agent driven past its goal at 1 m/s, ``miss`` m to the side of it, arrives
    iff it passes within the 0.1 m tolerance: at 0.08 m in step 5 (its closest approach,
    at the step's end), at (5 steps) * 0.1 s + 0.08 m / (1 m/s) = 0.58 s."""
    w = _world([[-0.5, miss]], [[0, 0]], [0.3], [1.0])
    for _ in range(10):
        if not w.active[0]:
            break
        w.step(np.array([[1.0, 0.0]]))
    assert bool(w.reached[0]) is arrives
    if arrives:
        assert w.steps == 5 and w.time_to_goal[0] == pytest.approx(0.58)
    else:
        assert w.steps == 10 and w.active[0]


def test_a_trajectory_is_a_snapshot_that_later_steps_leave_alone():
    """A trajectory taken mid-episode keeps what was true then: the arrival that
    happens later does not show up in it."""
    w = _world([[0, 0]], [[0.25, 0]], [0.3], [1.0])
    w.step(np.array([[1.0, 0.0]]))
    early = w.trajectory()
    w.step(np.array([[1.0, 0.0]]))
    assert w.reached[0] and not early.reached[0]
    assert np.isnan(early.time_to_goal[0]) and early.active[-1, 0]


def test_a_vehicle_commanded_beyond_its_speed_moves_as_at_its_speed():
    """Speeds are capped at v_pref, for the differential drive too: commanding three
    times the preferred velocity gives the same run, arrival step included, as
    commanding it."""
    cfg = CrowdNavConfig(num_agents=1, vehicle="diff_drive")
    case = Case([[0.0, 0.0]], [[2.0, 0.0]], [0.3], [1.0])
    runs = []
    for factor in (1.0, 3.0):
        w = World(cfg, case)
        while w.active[0] and not w.timed_out:
            w.step(w.preferred_velocities() * factor)
        runs.append(w.trajectory())
    assert runs[0].reached[0] and runs[1].reached[0]
    assert len(runs[0].time) == len(runs[1].time)
    assert np.allclose(runs[0].position, runs[1].position)


# -- the env ----------------------------------------------------------------------------
STRAIGHT = 40  # full speed toward the goal (speed 5 of 5, the middle of 9 headings)


def _env(start, goal, radius, v_pref, **config):
    case = Case(np.array(start, float), np.array(goal, float), radius, v_pref)
    env = CrowdNavEnv(config=CrowdNavConfig(num_agents=len(start), **config), case=case)
    return env, env.reset(seed=0)


def test_arriving_on_the_last_step_terminates_without_truncating():
    """1.05 m at 1 m/s: 0.05 m from the goal after 10 steps, at t = 1.0 s, the time
    limit. The episode ends by arrival: terminated, not truncated."""
    env, _ = _env([[0, 0]], [[1.05, 0]], [0.3], [1.0], time_limit=1.0)
    for k in range(1, 11):
        _, r, term, trunc, info = env.step(STRAIGHT)
        if k < 10:
            assert not term and not trunc
    assert term and not trunc and info["event"] == "goal" and r == pytest.approx(1.0)


def test_info_min_gap_is_the_least_gap_over_the_step():
    """Agent 0 drives past a standing agent 1 m to its side, from 0.05 m before to
    0.05 m after abeam: the least centre distance is 1 m, mid-step, so the gap is
    1 - 0.6 = 0.4 m, not the end's sqrt(1 + 0.05^2) - 0.6."""
    env, (_, info) = _env(
        [[-0.05, 0], [0, 1]], [[10, 0], [0, 5]], [0.3, 0.3], [1.0, 1.0], crowd="static"
    )
    assert info["min_gap"] == pytest.approx(math.hypot(0.05, 1.0) - 0.6)
    *_, info = env.step(STRAIGHT)
    assert info["min_gap"] == pytest.approx(0.4)


def test_info_reports_true_velocities_and_the_time_in_seconds():
    """``info["velocities"]`` are what the agents did (m/s), not the windowed mean the
    others observe; ``info["time"]`` is seconds: k * dt after k steps."""
    env, _ = _env(
        [[0, 0], [3, -3]],
        [[6, 0], [3, 3]],
        [0.3, 0.3],
        [1.0, 0.5],
        crowd="noncooperative",
        velocity_window=2,
    )
    for k in (1, 2):
        *_, info = env.step(STRAIGHT)
        assert info["time"] == pytest.approx(0.1 * k)
        # After the first step the observed mean is half of it (the start was at rest).
        assert np.allclose(info["velocities"], [[1.0, 0.0], [0.0, 0.5]])


def test_out_of_range_array_actions_are_refused_with_a_value_error():
    """A discrete action given as a numpy array or a list is range-checked as an int
    is: index k (one past the last) is a ValueError, not an IndexError."""
    env, _ = _env([[0, 0]], [[5, 0]], [0.3], [1.0])
    n = env.action_space.n
    for action in (np.array(n), np.array([n]), np.array(float(n))):
        with pytest.raises(ValueError, match="out of range"):
            env.step(action)


def test_ray_angles_cover_the_full_circle_evenly():
    """Among obstacles, ``info["ray_angles"]`` are 2 pi k / num_rays, and ``free_range``
    is judged along them: a wall 0.8 m ahead (0.5 m from the disc) is reached after
    0.5 / cos(45 deg) m on the 45-degree ray (index 9 of 72)."""
    wall = (maps.segment((0.8, -3), (0.8, 3)),)
    case = Case([[0.0, 0.0]], [[6.0, 0.0]], [0.3], [1.0], obstacles=wall)
    env = CrowdNavEnv(num_agents=1, case=case, use_subgoals=False)
    _, info = env.reset(seed=0)
    assert np.allclose(info["ray_angles"], 2 * np.pi * np.arange(72) / 72)
    assert info["free_range"][9] == pytest.approx(0.5 * math.sqrt(2))
    assert info["free_range"][36] == pytest.approx(5.0)


def test_the_distance_to_goal_observed_with_subgoals_is_the_path_length():
    """With a navigator, agent 0 observes a virtual goal along the subgoal direction
    at the remaining path length: the goal 8 m straight ahead in sight, a subgoal
    pulled in to the 5 m planning horizon, and still 8 m to go in the observation."""
    far = (maps.box(4.0, 6.0, 1.0, 1.0),)
    case = Case([[0.0, 0.0]], [[8.0, 0.0]], [0.3], [1.0], obstacles=far)
    env = CrowdNavEnv(num_agents=1, case=case)
    obs, info = env.reset(seed=0)
    assert np.allclose(info["subgoal"], [5.0, 0.0])
    assert obs[DG] == pytest.approx(8.0)
    obs, *_ = env.step(STRAIGHT)
    assert obs[DG] == pytest.approx(7.9)


# -- the action set ---------------------------------------------------------------------
def test_discrete_actions_are_speed_major_from_right_to_left_then_stop():
    """The default set: 5 speeds x 9 headings from -60 to +60 degrees (right to left
    of the goal direction), then stopping; a single heading is straight at the goal."""
    cfg = CrowdNavConfig()
    ua = actions.unit_actions(cfg)
    assert ua.shape == (46, 2)
    s3 = math.sqrt(3) / 2
    assert np.allclose(
        ua[[0, 4, 8, 36, 40, 44, 45]],
        [
            [0.1, -0.2 * s3],
            [0.2, 0.0],
            [0.1, 0.2 * s3],
            [0.5, -s3],
            [1.0, 0.0],
            [0.5, s3],
            [0.0, 0.0],
        ],
    )
    one = actions.unit_actions(cfg.replace(action_headings=1))
    assert np.allclose(one, [[0.2, 0], [0.4, 0], [0.6, 0], [0.8, 0], [1.0, 0], [0, 0]])


def test_a_continuous_action_beyond_unit_norm_is_clipped_to_v_pref():
    """A goal-frame continuous action is a velocity in units of v_pref with its norm
    clipped to 1: (1, 1) is v_pref at 45 degrees left of the goal, (0.3, 0.4) half of
    v_pref, as ``action_velocity`` says (goal straight up, v_pref 2 m/s)."""
    env, _ = _env([[0, 0]], [[0, 5]], [0.3], [2.0], action_type="continuous")
    v = env.unwrapped.action_velocity(np.array([1.0, 1.0]))
    assert np.allclose(v, [-math.sqrt(2), math.sqrt(2)])
    assert np.allclose(env.unwrapped.action_velocity(np.array([0.3, 0.4])), [-0.8, 0.6])
    assert np.allclose(actions.clip_continuous(np.array([[0.8, 0.8]])), [[0.5**0.5] * 2])


# -- rollouts ---------------------------------------------------------------------------
class _Straight:
    """Every agent straight to its goal at its preferred speed; records each reset's
    first draw from the rollout's generator."""

    name = "straight-walker"

    def __init__(self) -> None:
        self.draws: list[float] = []

    def reset(self, world, rng) -> None:
        self.draws.append(float(rng.random()))

    def velocities(self, world, agents):
        return world.preferred_velocities(agents)


class _Creeper(Policy):
    """A value-free policy for the lockstep rollouts: straight at the goal at 0.2 v_pref
    (action 4); records the width of the joint states it is given and its resets."""

    name = "creeper"

    def __init__(self, config: CrowdNavConfig) -> None:
        super().__init__(config)
        self.widths: set[int] = set()
        self.draws: list[float] = []

    def reset(self, world, rng) -> None:
        self.draws.append(float(rng.random()))

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        self.widths.add(obs.shape[1])
        return np.full(len(obs), 4)


def test_a_head_on_rollout_collides_in_the_step_worked_out_by_hand():
    """Two discs of 0.3 m, 8.05 m apart, walking at each other at 1 m/s: the gap of
    7.45 m closes by 0.2 m a step, is 0.05 m after 37 steps and negative in step 38,
    where both collide; nobody arrives. The first step's least gap is 7.25 m."""
    case = Case([[-4.025, 0], [4.025, 0]], [[4.025, 0], [-4.025, 0]], [0.3, 0.3], [1.0, 1.0])
    crowd = _Straight()
    ro = simulate(case, crowd, CrowdNavConfig(num_agents=2), np.random.default_rng(3))
    assert ro.collided.shape == ro.reached.shape == (38, 2)
    assert ro.collided[-1].all() and not ro.collided[:-1].any() and not ro.reached.any()
    assert ro.min_gap[0] == pytest.approx([7.25, 7.25])
    assert ro.trajectory.position[37, 0] == pytest.approx([-4.025 + 3.7, 0.0])
    # The crowd was reset once, with the generator given.
    assert crowd.draws == [np.random.default_rng(3).random()]


def test_a_straight_rollout_arrives_in_the_step_worked_out_by_hand():
    """1.05 m at 1 m/s: 0.1 m a step, within the 0.1 m tolerance after 10 steps, at
    1.05 s (distance / v_pref)."""
    case = Case([[0.0, 0.0]], [[1.05, 0.0]], [0.3], [1.0])
    ro = simulate(case, _Straight(), CrowdNavConfig(num_agents=1))
    assert ro.reached.shape == (10, 1) and ro.reached[-1, 0] and not ro.reached[:-1].any()
    assert not ro.collided.any()
    assert np.allclose(ro.trajectory.position[:, 0, 0], 0.1 * np.arange(11))
    assert ro.trajectory.time_to_goal[0] == pytest.approx(1.05)


def test_lockstep_rollouts_stop_at_the_time_limit_and_feed_the_policy_its_own_slots():
    """``simulate_many`` ends each case at the time limit (1 s: 10 steps of 0.02 m),
    gives a one-slot policy one-slot joint states in a three-slot world, and resets the
    policy per case with the generator given, in case order."""
    world_cfg = CrowdNavConfig(num_agents=2, num_slots=3, time_limit=1.0)
    policy = _Creeper(world_cfg.replace(num_slots=1))
    cases = [
        Case([[0.0, 0.0]], [[8.0, 0.0]], [0.3], [1.0]),
        Case([[0.0, 0.0], [0.0, 2.0]], [[8.0, 0.0], [8.0, 2.0]], [0.3, 0.3], [1.0, 1.0]),
    ]
    runs = simulate_many(cases, policy, world_cfg, np.random.default_rng(11))
    for ro in runs:
        tr = ro.trajectory
        assert len(tr.time) == 11 and not tr.reached.any() and tr.active[-1].all()
        assert np.allclose(tr.position[:, 0, 0], 0.02 * np.arange(11))
    assert policy.widths == {policy.config.obs_dim} and policy.config.obs_dim == 14
    rng = np.random.default_rng(11)
    assert policy.draws == [rng.random(), rng.random()]


# -- the Table 1 harness ----------------------------------------------------------------
def test_evaluate_keeps_case_order_per_case_seeds_the_name_and_the_config():
    """Case i's record is case i's (a lone straight run succeeds with no extra time, a
    head-on walk collides), case i runs with generator seed + i, the result is named
    by the crowd's ``name``, and a given config is the one run (a 1 s limit times the
    8 m run out)."""
    lone = Case([[0.0, 0.0]], [[1.05, 0.0]], [0.3], [1.0])
    head_on = Case([[-2.0, 0], [2.0, 0]], [[2.0, 0], [-2.0, 0]], [0.3, 0.3], [1.0, 1.0])
    crowd = _Straight()
    out = evaluate(crowd, [lone, head_on], seed=7)
    assert out["policy"] == "straight-walker"
    first, second = out["cases"]
    assert first["success"] and not first["collision"] and first["extra_time"] == pytest.approx(0)
    assert second["collision"] and not second["success"]
    assert out["summary"]["success_rate"] == 50.0 and out["summary"]["collision_rate"] == 50.0
    assert crowd.draws == [np.random.default_rng(7).random(), np.random.default_rng(8).random()]
    long = Case([[0.0, 0.0]], [[8.0, 0.0]], [0.3], [1.0])
    short = evaluate(_Straight(), [long], config=CrowdNavConfig(num_agents=1, time_limit=1.0))
    assert short["cases"][0]["timeout"] and short["summary"]["timeout_rate"] == 100.0


def _summary(**changes):
    s = {
        "extra_time_avg": 0.123,
        "extra_time_p75": 0.456,
        "extra_time_p90": 0.789,
        "min_sep_p10": 0.1234,
        "min_sep_avg": 0.5678,
        "norm_preference": {
            "passing": [25.0, 75.0],
            "crossing": [float("nan"), float("nan")],
            "overtaking": [60.4, 39.6],
        },
        "success_rate": 90.0,
        "collision_rate": 7.5,
        "timeout_rate": 2.5,
    }
    s.update(changes)
    return s


def test_a_table_row_is_formatted_cell_by_cell():
    """A Table 1 row: extra time avg / 75th / 90th to 2 decimals, separation 10th /
    avg to 3, left / right shares per kind to whole percent ("-" where no trajectory met
    the kind), success / collision / time-out to 1; NaN figures print as "-"; the
    header has as many columns as a row."""
    row = markdown_row("SA-CADRL", 4, _summary())
    assert row == (
        "| 4 | SA-CADRL | 0.12 / 0.46 / 0.79 | 0.123 / 0.568 | 25 / 75 | - | 60 / 40 "
        "| 90.0 / 7.5 / 2.5 |"
    )
    nan = float("nan")
    empty = markdown_row(
        "x", 2, _summary(extra_time_avg=nan, extra_time_p75=nan, extra_time_p90=nan)
    )
    assert empty.split(" | ")[2] == "- / - / -"
    assert format_cell(None) == format_cell(nan) == "-" and format_cell(1.0, 1) == "1.0"
    header, rule = TABLE_HEADER.split("\n")
    assert header.count("|") == rule.count("|") == row.count("|") == 9


# -- the value policies' greedy choice --------------------------------------------------
class _ConstantNet(torch.nn.Module):
    """Values every joint state at ``value``."""

    def __init__(self, value: float, num_slots: int) -> None:
        super().__init__()
        self.value, self.num_slots = value, num_slots

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.full(x.shape[:-1], self.value, dtype=x.dtype)


class _StillNet(torch.nn.Module):
    """Values a joint state at 1 less twice the agent's speed in it: an agent at rest
    is worth more than any of its ways on."""

    def __init__(self, num_slots: int) -> None:
        super().__init__()
        self.num_slots = num_slots

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return 1.0 - 2.0 * torch.hypot(x[..., VX], x[..., VY])


def _joint_state(start, goal, v_pref, **config):
    n = len(start)
    case = Case(np.array(start, float), np.array(goal, float), [0.3] * n, v_pref)
    cfg = CrowdNavConfig(num_agents=n, num_slots=n - 1, crowd="static", **config)
    obs, _ = CrowdNavEnv(config=cfg, case=case).reset(seed=0)
    return cfg, obs[None].astype(np.float64)


def _half_ring():
    """Agent 0 at the origin heading for (6, 0), seven standing agents 1.5 m from it
    (0.9 m gaps) every 30 degrees from -90 to 90, too close together to pass between:
    the faster ways on meet one within the 2 s lookahead, none within 0.5 s (0.5 m at
    1 m/s)."""
    angles = np.radians([-90, -60, -30, 0, 30, 60, 90])
    ring = [[1.5 * math.cos(a), 1.5 * math.sin(a)] for a in angles]
    goals = [[6.0, 0.0]] + [[x, y + 1e-3] for x, y in ring]
    return _joint_state([[0.0, 0.0], *ring], goals, [1.0] + [0.5] * 7)


def test_a_contact_predicted_beyond_half_a_second_does_not_rule_an_action_out():
    """Moving at 1 m/s into the half ring with every state valued at -1, the best score
    is a step that meets a neighbour about a second on: beyond the imminent-contact
    time (0.5 s), so the greedy choice keeps it."""
    cfg, js = _half_ring()
    js[0, VX] = 1.0
    policy = SACADRLPolicy(_ConstantNet(-1.0, cfg.num_slots), cfg)
    q = policy.action_values(js)[0]
    assert q.max() < 0 and not policy.lookahead.collisions(js, 0.5).any()
    chosen = policy.act(js[0])
    assert chosen == int(q.argmax()) and policy.lookahead.collisions(js, 2.0)[0, chosen]


def test_at_rest_the_greedy_choice_stands_where_waiting_beats_every_way_on():
    """At rest in the half ring (everybody at rest, every score negative), standing is
    scored by its step and the best way on discounted, which here beats every way on:
    the greedy choice is the argmax of the scores, standing."""
    cfg, js = _half_ring()
    policy = SACADRLPolicy(_ConstantNet(-1.0, cfg.num_slots), cfg)
    q = policy.action_values(js)[0]
    stand = 45
    assert q.argmax() == stand and np.delete(q, stand).max() < 0
    assert policy.act(js[0]) == stand


def test_standing_is_rescored_by_the_best_other_way_on_even_where_it_scored_best():
    """At rest with the way to the goal blocked by a standing agent, a network that
    values the agent at rest above any way on makes standing score best; rescored, it
    is worth its step's reward plus the discounted best of the *other* actions, so the
    agent sets off (at the slowest speed, which the network values most) instead of
    standing for good."""
    cfg, js = _joint_state([[0, 0], [3, 0]], [[6, 0], [3, 0.001]], [1.0, 0.5])
    policy = SACADRLPolicy(_StillNet(cfg.num_slots), cfg)
    stand = 45
    before = policy.lookahead_values(js) - policy.smoothness_cost(js)
    assert before[0].argmax() == stand
    q = policy.action_values(js)[0]
    _, reward, discount, _ = policy.lookahead.step(js)
    others = np.delete(before[0], stand).max()
    assert q[stand] == pytest.approx(reward[0, stand] + discount[0, stand] * others)
    chosen = policy.act(js[0])
    assert chosen != stand and math.isclose(np.hypot(*policy.unit_actions[chosen]), 0.2)


def test_a_neighbour_moving_sideways_keeps_standings_score():
    """Standing is rescored only where nobody moves: a neighbour crossing the agent's
    goal direction (velocity across it only) leaves every score the lookahead's value
    less the smoothness cost."""
    cfg, js = _joint_state([[0, 0], [3, 0]], [[6, 0], [3, 0.001]], [1.0, 0.5])
    js[0, EGO_DIM + OVY] = 0.5
    policy = SACADRLPolicy(_StillNet(cfg.num_slots), cfg)
    expected = policy.lookahead_values(js) - policy.smoothness_cost(js)
    assert np.allclose(policy.action_values(js), expected)


def test_epsilon_greedy_explores_every_action_at_the_rate_epsilon():
    """With epsilon 1 every pick is uniform over all 46 actions, stopping included;
    with epsilon 0.25 about 0.25 * 45 / 46 of the picks leave the greedy action."""
    cfg, js = _joint_state([[0, 0], [3, 0]], [[6, 0], [3, 0.001]], [1.0, 0.5])
    policy = SACADRLPolicy(_StillNet(cfg.num_slots), cfg)
    rows = np.repeat(js, 1000, axis=0)
    greedy = policy.act(js[0])
    policy.rng = np.random.default_rng(5)
    policy.epsilon = 1.0
    counts = np.bincount(policy.act_batch(rows), minlength=46)
    assert len(counts) == 46 and counts.min() > 0 and counts.max() < 50
    policy.epsilon = 0.25
    off = np.mean(policy.act_batch(rows) != greedy)
    assert 0.19 < off < 0.3
