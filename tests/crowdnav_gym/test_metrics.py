import math

import numpy as np
import pytest

from crowdnav_gym import metrics
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.crowd import NonCooperative
from crowdnav_gym.scenarios import Case
from crowdnav_gym.world import Trajectory, World


def straight_run(case, cfg):
    w = World(cfg, case)
    crowd = NonCooperative()
    while w.active.any() and not w.timed_out:
        w.step(crowd.velocities(w, np.arange(w.n)))
    return w.trajectory()


def test_extra_time_of_a_straight_run_is_zero():
    cfg = CrowdNavConfig(num_agents=2)
    case = Case([[0.0, 0.0], [0.0, 5.0]], [[7.3, 0.0], [-4.1, 5.0]], [0.3, 0.4], [1.3, 0.7])
    tr = straight_run(case, cfg)
    assert tr.reached.all()
    assert metrics.extra_time(tr) == pytest.approx(0.0, abs=1e-9)
    m = metrics.case_metrics(tr)
    assert m.success and not m.collision and m.min_separation == pytest.approx(5 - 0.7)


def hand_built(steps_in_region: int, kind: str = "passing") -> Trajectory:
    """Agent 0 walks +x at 1 m/s from x = 0 toward a goal at x = 20; agent 1 walks
    toward it (passing) on its right, inside the right-handed passing set of eq. 6 for
    ``steps_in_region`` steps, far away (out of every set) otherwise."""
    dt, steps = 0.1, 30
    pos = np.zeros((steps + 1, 2, 2))
    vel = np.zeros((steps + 1, 2, 2))
    for t in range(steps + 1):
        pos[t, 0] = [0.1 * t, 0.0]
        vel[t, 0] = [1.0, 0.0]
        inside = 5 <= t < 5 + steps_in_region
        pos[t, 1] = pos[t, 0] + ([2.5, -1.0] if inside else [9.0, -9.0])
        vel[t, 1] = [-1.0, 0.0]
    heading = np.zeros((steps + 1, 2))
    heading[:, 1] = math.pi
    case = Case([[0.0, 0.0], [9.0, -9.0]], [[20.0, 0.0], [-20.0, -1.0]], [0.3, 0.3], [1.0, 1.0])
    return Trajectory(
        time=np.arange(steps + 1) * dt,
        position=pos,
        velocity=vel,
        heading=heading,
        active=np.ones((steps + 1, 2), bool),
        case=case,
        reached=np.zeros(2, bool),
        collided=np.zeros(2, bool),
        time_to_goal=np.full(2, np.nan),
        dt=dt,
    )


@pytest.mark.parametrize(("steps", "counts"), [(6, True), (4, False), (0, False)])
def test_a_passing_violation_counts_only_after_half_a_second(steps, counts):
    tr = hand_built(steps)
    times = metrics.norm_violation_times(tr, "right")
    assert times["passing"][0] == pytest.approx(0.1 * steps)
    assert metrics.norm_violation_times(tr, "left")["passing"][0] == 0.0
    m = metrics.case_metrics(tr)
    assert (m.right_violations["passing"] >= 1) == counts
    assert m.left_violations["passing"] == 0
    assert m.timeout and not m.success and math.isnan(m.extra_time)


def _standing_in_the_passing_set(dt: float, records_in: int) -> Trajectory:
    """Agent 1 stands 2 m ahead of agent 0, 1 m to its right, facing it (the right-handed
    passing set) at records 1..records_in, and faces across (out of every set) else."""
    case = Case([[0.0, 0.0], [2.0, -1.0]], [[10.0, 0.0], [2.0, -2.5]], [0.3, 0.3], [1.0, 1.0])
    steps = records_in + 3
    inside = np.zeros(steps, bool)
    inside[1 : records_in + 1] = True
    vel = np.zeros((steps, 2, 2))
    vel[:, 0] = [1.0, 0.0]
    vel[:, 1] = np.where(inside[:, None], [-1.0, 0.0], [0.0, 0.5])
    heading = np.zeros((steps, 2))
    heading[:, 1] = np.where(inside, math.pi, math.pi / 2)
    active = np.ones((steps, 2), bool)
    active[-1] = False
    pos = np.broadcast_to(case.start, (steps, 2, 2)).copy()
    times = np.arange(steps) * dt
    reached, collided = np.ones(2, bool), np.zeros(2, bool)
    return Trajectory(times, pos, vel, heading, active, case, reached, collided, times[-1:] * 2, dt)


@pytest.mark.parametrize("dt", [0.01, 0.02, 0.025, 0.05, 0.1, 0.125])
def test_exactly_half_a_second_in_a_set_is_no_violation_at_any_step_length(dt):
    # A running sum of dt had made 0.5 s count at dt 0.01, 0.02 and 0.025, not at 0.1.
    k = round(0.5 / dt)
    exactly = metrics.case_metrics(_standing_in_the_passing_set(dt, k))
    assert exactly.right_violations["passing"] == 0
    assert metrics.norm_violation_times(_standing_in_the_passing_set(dt, k), "right")["passing"][
        0
    ] == pytest.approx(0.5, abs=1e-12)
    assert (
        metrics.case_metrics(_standing_in_the_passing_set(dt, k + 1)).right_violations["passing"]
        == 1
    )


def test_an_agent_timed_out_in_a_set_is_charged_no_time_past_the_limit():
    # Agent 1 comes head-on 1 m to agent 0's right for the whole 0.5 s episode: 0.5 s in
    # the set, no violation. The record at the time limit had been charged a whole step.
    case = Case([[0.0, 0.0], [3.5, -1.0]], [[10.0, 0.0], [-6.5, -1.0]], [0.3, 0.3], [0.5, 0.5])
    tr = straight_run(case, CrowdNavConfig(num_agents=2, time_limit=0.5))
    assert tr.time[-1] == pytest.approx(0.5) and tr.active[-1].all()
    times = metrics.norm_violation_times(tr, "right")["passing"]
    assert times.tolist() == pytest.approx([0.5, 0.5])
    m = metrics.case_metrics(tr)
    assert m.timeout and m.right_violations["passing"] == 0


def test_summary_reports_left_handed_behaviour_for_right_set_violations():
    left_handed = metrics.case_metrics(hand_built(8))  # passes on the left of agent 1
    clean = metrics.case_metrics(hand_built(0))
    s = metrics.summarize([left_handed, clean])
    assert s["norm_preference"]["passing"] == [100.0, 0.0]
    assert s["passing_trajectories"] >= 1
    assert math.isnan(s["norm_preference"]["overtaking"][0])
    assert s["timeout_rate"] == 100.0 and s["success_rate"] == 0.0


def test_collision_cases_count_as_collisions_not_separations():
    cfg = CrowdNavConfig(num_agents=2)
    case = Case([[0.0, 0.0], [4.0, 0.0]], [[8.0, 0.0], [-4.0, 0.0]], [0.3, 0.3], [1.0, 1.0])
    tr = straight_run(case, cfg)
    m = metrics.case_metrics(tr)
    assert m.collision and math.isnan(m.min_separation) and math.isnan(m.extra_time)
    s = metrics.summarize([m, metrics.case_metrics(straight_run(case.reflected(), cfg))])
    assert s["collision_rate"] == 100.0 and math.isnan(s["min_sep_p10"])


def test_passing_side_is_judged_while_both_agents_are_in_the_scene():
    # Agent 1 walks past agent 0 on its left; after agent 0 has arrived and stopped at
    # (3, 0), agent 1 walks over that point, 5 cm to its right.
    cfg = CrowdNavConfig(num_agents=2)
    case = Case([[0.0, 0.0], [-1.0, 2.0]], [[3.0, 0.0], [7.0, -2.1]], [0.3, 0.3], [1.0, 1.0])
    tr = straight_run(case, cfg)
    assert tr.reached.all()
    rel = tr.position[:, 1] - tr.position[:, 0]
    assert np.hypot(rel[:, 0], rel[:, 1]).min() < 0.1  # over the stopped agent
    assert metrics.passing_side(tr) == "right"  # agent 1 was on its left


def test_an_env_episode_cut_short_by_agent_0_is_not_scored_as_time_outs():
    """The env ends an episode when agent 0 arrives; the others, still walking, must not
    be counted as timed out (extra time NaN) without a word."""
    import gymnasium as gym

    env = gym.make("CrowdNav-v0", num_agents=4, crowd="noncooperative")
    env.reset(seed=1)
    while True:  # action 40: straight for the goal at preferred speed
        *_, term, trunc, _ = env.step(40)
        if term or trunc:
            break
    traj = env.unwrapped.trajectory()
    assert traj.reached[0] and not traj.reached[1:].all()
    with pytest.raises(ValueError, match=r"before its time limit .* still on their way"):
        metrics.case_metrics(traj)
    # A case run to its end is scored; so is a one-agent episode, and a hand-built
    # trajectory (no time limit known) as before.
    from crowdnav_gym.world import World

    world = World(env.unwrapped.config, traj.case)
    while world.active.any() and not world.timed_out:
        world.step(world.preferred_velocities())
    ended = metrics.case_metrics(world.trajectory())  # straight runs: two of them collide
    assert ended.collision and not ended.timeout
    single = gym.make("CrowdNav-v0", num_agents=1)
    single.reset(seed=0)
    while True:
        *_, term, trunc, _ = single.step(40)
        if term or trunc:
            break
    assert metrics.case_metrics(single.unwrapped.trajectory()).success
    assert metrics.case_metrics(hand_built(4)).timeout


_QUARTER_TURNS = {
    0: np.array([[1.0, 0.0], [0.0, 1.0]]),
    90: np.array([[0.0, -1.0], [1.0, 0.0]]),
    180: np.array([[-1.0, 0.0], [0.0, -1.0]]),
    270: np.array([[0.0, 1.0], [-1.0, 0.0]]),
}


@pytest.mark.parametrize("deg", sorted(_QUARTER_TURNS))
def test_a_neighbour_dead_ahead_is_on_neither_side_at_any_orientation(deg):
    # Agent 1 walks head-on at agent 0, which stops 0.5 m short of the meeting (it
    # arrives and leaves): p~y = 0, in neither strict passing set. The goal frame's
    # rounding (sin(pi) = 1.2e-16) had put it in the left or the right set by the
    # scene's orientation.
    rot = _QUARTER_TURNS[deg]
    start = np.array([[-4.0, 0.0], [4.0, 0.0]]) @ rot.T + 0.0
    goal = np.array([[-0.5, 0.0], [-4.0, 0.0]]) @ rot.T + 0.0
    case = Case(start, goal, [0.3, 0.3], [1.0, 1.0])
    w = World(CrowdNavConfig(num_agents=2), case)
    while w.active.any() and not w.timed_out:
        w.step(w.preferred_velocities())
    for traj in (w.trajectory(), straight_run(case.reflected(), CrowdNavConfig(num_agents=2))):
        for norm in ("left", "right"):
            assert not metrics.norm_violation_times(traj, norm)["passing"].any()


@pytest.mark.parametrize("deg", sorted(_QUARTER_TURNS))
def test_a_standing_neighbour_gives_no_sense_of_rotation_at_any_orientation(deg):
    # Agent 0 walks straight on; agent 1 stands 1 m to its left, facing across its path.
    # eq. 8's phi~_rot divided by v~y - v_y = +-0 (or 6e-17), whose sign had decided the
    # crossing verdict by the scene's orientation.
    rot, steps, dt = _QUARTER_TURNS[deg], 11, 0.1
    start = np.array([[0.0, 0.0], [0.5, 1.0]]) @ rot.T + 0.0
    goal = np.array([[8.0, 0.0], [0.5, -1.5]]) @ rot.T + 0.0
    case = Case(start, goal, [0.2, 0.2], [1.0, 1.0])
    vel = np.zeros((steps, 2, 2))
    vel[:, 0] = np.array([1.0, 0.0]) @ rot.T + 0.0
    heading = np.zeros((steps, 2))
    heading[:, 0] = math.atan2(vel[0, 0, 1], vel[0, 0, 0])
    across = np.array([0.0, -1.0]) @ rot.T
    heading[:, 1] = math.atan2(across[1], across[0])
    traj = Trajectory(
        np.arange(steps) * dt,
        np.broadcast_to(start, (steps, 2, 2)).copy(),
        vel,
        heading,
        np.ones((steps, 2), bool),
        case,
        np.zeros(2, bool),
        np.zeros(2, bool),
        np.full(2, np.nan),
        dt,
        time_limit=(steps - 1) * dt,
    )
    for norm in ("left", "right"):
        assert not metrics.norm_violation_times(traj, norm)["crossing"].any()
