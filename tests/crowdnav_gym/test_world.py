from dataclasses import replace

import numpy as np
import pytest

from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.crowd import NonCooperative
from crowdnav_gym.scenarios import Case, passing, random_case
from crowdnav_gym.world import World


def two(start, goal, radius=(0.3, 0.3), v_pref=(2.0, 2.0)):
    return Case(np.array(start, float), np.array(goal, float), np.array(radius), np.array(v_pref))


def test_collision_between_sampled_positions_is_caught():
    # Head-on at 2 m/s each with dt = 1 s: they swap sides within one step, never
    # overlapping at either sampled end (4 m apart before, 0.4 m past after).
    cfg = CrowdNavConfig(num_agents=2, dt=1.0)
    w = World(cfg, two([[-1.0, 0], [1.0, 0]], [[10, 0], [-10, 0]], v_pref=(2.2, 2.2)))
    ev = w.step(np.array([[2.2, 0.0], [-2.2, 0.0]]))
    assert abs(w.pos[0, 0] - w.pos[1, 0]) > 0.6  # far apart at both sampled ends
    assert ev.collided.all() and ev.min_gap[0] == pytest.approx(-0.6)
    assert w.collided.all() and not w.active.any()
    assert np.all(w.vel == 0)


def test_near_miss_is_not_a_collision_and_reports_the_gap():
    cfg = CrowdNavConfig(num_agents=2, dt=1.0)
    w = World(cfg, two([[-1.0, 0], [1.0, 0.7]], [[10, 0], [-10, 0.7]]))
    ev = w.step(np.array([[1.0, 0.0], [-1.0, 0.0]]))
    assert not ev.collided.any()
    assert ev.min_gap[0] == pytest.approx(0.1)


def test_speed_is_capped_at_v_pref_and_heading_follows_motion():
    cfg = CrowdNavConfig(num_agents=2)
    w = World(cfg, two([[0.0, 0], [5, 5]], [[10, 0], [5, 9]], v_pref=(1.0, 0.5)))
    w.step(np.array([[0.0, 3.0], [0.0, 0.0]]))
    assert np.allclose(w.vel[0], [0.0, 1.0]) and np.allclose(w.pos[0], [0.0, 0.1])
    assert np.isclose(w.heading[0], np.pi / 2)
    assert np.isclose(w.heading[1], np.pi / 2)  # standing still keeps the heading


def test_goal_reached_along_the_step_and_agent_leaves():
    cfg = CrowdNavConfig(num_agents=2, dt=1.0, goal_tolerance=0.05)
    # Moves 1 m per step and passes right over its goal at x = 0.5.
    w = World(cfg, two([[0.0, 0], [5, 5]], [[0.5, 0], [5, 9]], v_pref=(1.0, 1.0)))
    ev = w.step(np.array([[1.0, 0.0], [0.0, 0.0]]))
    assert ev.reached[0] and w.reached[0] and not w.active[0]
    assert w.time_to_goal[0] == pytest.approx(0.5) and np.isnan(w.time_to_goal[1])  # mid-step
    w.step(np.array([[1.0, 0.0], [0.0, 1.0]]))
    assert np.allclose(w.pos[0], [1.0, 0.0])  # gone: it no longer moves


def test_agents_that_left_cannot_collide():
    cfg = CrowdNavConfig(num_agents=2, dt=0.5)
    w = World(cfg, two([[0.0, 0], [3, 0]], [[0.05, 0], [-5, 0]]))
    w.step(np.array([[0.1, 0.0], [0.0, 0.0]]))
    assert w.reached[0]
    for _ in range(6):
        ev = w.step(np.array([[0.0, 0.0], [-1.0, 0.0]]))
        assert not ev.collided.any()


def test_trajectory_record_and_time_limit():
    cfg = CrowdNavConfig(num_agents=2)
    case = passing()
    w = World(cfg, case)
    assert w.time_limit == pytest.approx(3 * 8.0 / 1.0 + 5)
    crowd = NonCooperative()
    for _ in range(5):
        w.step(crowd.velocities(w, np.arange(2)))
    tr = w.trajectory()
    assert tr.position.shape == (6, 2, 2) and tr.active.shape == (6, 2)
    assert np.allclose(tr.position[0], case.start)
    assert np.allclose(tr.time, np.arange(6) * 0.1)
    assert np.allclose(tr.position[-1, 0], [-4 + 0.5, 0])


def test_same_inputs_same_trajectory_bit_for_bit():
    cfg = CrowdNavConfig(num_agents=5)
    case = random_case(np.random.default_rng(11), 5, cfg)
    runs = []
    for _ in range(2):
        w = World(cfg, case)
        for _ in range(50):
            w.step(NonCooperative().velocities(w, np.arange(5)))
        runs.append(w.trajectory().position)
    assert np.array_equal(runs[0], runs[1])


def test_trajectories_compare_by_value_nan_times_included():
    cfg = CrowdNavConfig(num_agents=3)
    case = random_case(np.random.default_rng(5), 3, cfg)

    def run(steps: int):
        w = World(cfg, case)
        for _ in range(steps):
            w.step(NonCooperative().velocities(w, np.arange(3)))
        return w.trajectory()

    a, b = run(20), run(20)
    # Nobody has arrived after 2 s: every time to goal is NaN, and a rerun still equals.
    assert np.isnan(a.time_to_goal).all()
    assert a == b and not a != b
    assert a != run(21)
    moved = a.position.copy()
    moved[-1, 2, 0] += 1e-12
    assert a != replace(a, position=moved)
    assert a != replace(a, time_limit=None) and a != "a trajectory"
    with pytest.raises(TypeError, match="unhashable type: 'Trajectory'"):
        hash(a)


@pytest.mark.parametrize(
    ("vel", "match"),
    [(np.zeros((3, 2)), "shape"), (np.array([[np.nan, 0], [0, 0]]), "NaN")],
)
def test_bad_velocities_raise(vel, match):
    w = World(CrowdNavConfig(num_agents=2), passing())
    with pytest.raises(ValueError, match=match):
        w.step(vel)


@pytest.mark.parametrize("window", [1, 2, 3])
def test_the_others_see_an_agents_mean_velocity_over_the_window(window):
    from crowdnav_gym.joint_state import EGO_DIM, OVX, OVY, VX, VY, world_joint_states

    # Agent 0 heads along +x (goal frame = world frame); agent 1 swings its heading on
    # alternate steps, as agents that predict each other at their last velocity can.
    cfg = CrowdNavConfig(num_agents=2, velocity_window=window)
    w = World(cfg, two([[0.0, 0.0], [3.0, 2.0]], [[10.0, 0.0], [3.0, 12.0]], v_pref=(1.0, 1.0)))
    swing = [
        np.array([0.3, 0.9]),
        np.array([-0.3, 0.9]),
        np.array([0.3, 0.9]),
        np.array([0.0, 1.0]),
    ]
    for v1 in swing:
        w.step(np.array([[0.8, 0.0], v1]))
    seen = np.mean(swing[-window:], axis=0)
    assert np.allclose(w.seen_vel[1], seen) and np.allclose(w.seen_vel[0], [0.8, 0.0])
    js = world_joint_states(w, np.array([0, 1]))
    assert np.allclose(js[0, EGO_DIM + np.array([OVX, OVY])], seen)
    # An agent's own velocity is its last, whatever the window.
    assert np.allclose(js[0, [VX, VY]], [0.8, 0.0])
    assert np.allclose(np.hypot(*js[1, [VX, VY]]), 1.0)


def test_before_the_window_fills_the_mean_counts_the_start_at_rest():
    cfg = CrowdNavConfig(num_agents=2, velocity_window=3)
    w = World(cfg, two([[0.0, 0.0], [3.0, 2.0]], [[10.0, 0.0], [3.0, 12.0]], v_pref=(1.0, 1.0)))
    assert np.array_equal(w.seen_vel, np.zeros((2, 2)))
    w.step(np.array([[0.9, 0.0], [0.0, 0.6]]))
    assert np.allclose(w.seen_vel, [[0.45, 0.0], [0.0, 0.3]])


@pytest.mark.parametrize("bad", [0, -1, 2.0, "2", True, 101])
def test_a_bad_velocity_window_is_refused(bad):
    with pytest.raises(ValueError, match="velocity_window"):
        CrowdNavConfig(velocity_window=bad)
