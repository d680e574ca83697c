"""Known-answer tests for behaviour that the rest of the suite left unpinned.

Each test fixes one property of the paper's definitions (eq. 4-8, the Table 1 metrics,
the test-case generators) with values worked out by hand, so that a plausible slip in
the code (a flipped sign, a dropped term, a wrong bound or percentile) makes it fail.
"""

import math

import numpy as np
import pytest

from crowdnav_gym import metrics
from crowdnav_gym import scenarios as sc
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.joint_state import (
    BON,
    DA,
    DG,
    EGO_DIM,
    OR,
    OTHER_DIM,
    OVX,
    PHI,
    PSI,
    PX,
    PY,
    goal_frames,
    joint_states,
    mirror_joint_states,
    split,
)
from crowdnav_gym.norms import in_norm_set, mirror, violations
from crowdnav_gym.rewards import collision_reward, norm_charge, norm_reward
from crowdnav_gym.world import Trajectory

# --------------------------------------------------------------------------- helpers


def _ego(d_g=6.0, vx=1.0, vy=0.0, psi=0.0):
    """Ego block [d_g, v_pref, v_x, v_y, psi, r] of an agent walking toward its goal."""
    return np.array([d_g, 1.0, vx, vy, psi, 0.3])


def _nb(px, py, vx=-1.0, vy=0.0, phi=math.pi, bon=1.0):
    """Neighbour block [p~x, p~y, v~x, v~y, r~, d~a, phi~, b~on]."""
    return np.array([px, py, vx, vy, 0.3, math.hypot(px, py), phi, bon])


def _in(e, o, norm, kind):
    return bool(violations(e, o, norm)[kind])


def _case_metrics(success, collision, extra=math.nan, sep=math.nan):
    zero = {"passing": 0, "overtaking": 0, "crossing": 0}
    return metrics.CaseMetrics(
        success=success,
        collision=collision,
        timeout=not success and not collision,
        extra_time=extra,
        min_separation=sep,
        left_violations=dict(zero),
        right_violations=dict(zero),
    )


def _trajectory(case, position, velocity, heading, active, reached, time_to_goal, dt=0.1):
    steps = position.shape[0]
    return Trajectory(
        time=np.arange(steps) * dt,
        position=position,
        velocity=velocity,
        heading=heading,
        active=active,
        case=case,
        reached=reached,
        collided=np.zeros(case.num_agents, bool),
        time_to_goal=time_to_goal,
        dt=dt,
    )


def _one_by_one(pos, vel, radius, goal, v_pref, heading, visible, k):
    """Each agent's joint state alone (the env's one-agent path), stacked."""
    rows = [
        joint_states(pos, vel, radius, goal, v_pref, heading, visible, np.array([i]), k)[0]
        for i in range(len(pos))
    ]
    return np.stack(rows)


# --------------------------------------------------------------------------- metrics


def test_extra_time_is_the_mean_over_agents_of_time_beyond_the_straight_run():
    """t_e = mean_i (t_g - |p0 - p_g| / v_pref_i): agent 0 needs 4 s straight and takes
    5 s (+1 s), agent 1 needs 3 m / 0.5 m/s = 6 s and takes 6.4 s (+0.4 s): 0.7 s."""
    case = sc.Case([[0.0, 0.0], [0.0, 5.0]], [[4.0, 0.0], [3.0, 5.0]], [0.3, 0.3], [1.0, 0.5])
    pos = np.broadcast_to(case.goal, (2, 2, 2)).copy()
    traj = _trajectory(
        case,
        pos,
        np.zeros((2, 2, 2)),
        np.zeros((2, 2)),
        np.zeros((2, 2), bool),
        np.ones(2, bool),
        np.array([5.0, 6.4]),
    )
    assert metrics.extra_time(traj) == pytest.approx(0.7, abs=1e-12)


def test_min_separation_counts_the_arrival_record_but_not_later_ones():
    """An agent is in the scene at the record where it arrives (its last active step is
    the one before), not afterwards: the gap at that record counts (0.4 m), the gap at
    a later record, when it has left, does not (0.05 m)."""
    case = sc.Case([[0.0, 0.0], [3.0, 0.0]], [[9.0, 0.0], [1.5, 0.0]], [0.3, 0.3], [1.0, 1.0])
    centre = [3.0, 2.0, 1.0, 0.65]  # agent 1's x at records 0..3; agent 0 stays at 0
    pos = np.zeros((4, 2, 2))
    pos[:, 1, 0] = centre
    active = np.array([[1, 1], [1, 1], [1, 0], [1, 0]], bool)
    traj = _trajectory(
        case,
        pos,
        np.zeros((4, 2, 2)),
        np.zeros((4, 2)),
        active,
        np.array([False, True]),
        np.array([np.nan, 0.2]),
    )
    assert metrics.min_separation(traj) == pytest.approx(1.0 - 0.6, abs=1e-12)


def _passing_run(agent0_active: bool) -> Trajectory:
    """Agent 1 holds 2.5 m ahead of agent 0 and 1 m to its right, walking head-on (the
    right-handed passing set of eq. 7) for 10 records of 0.1 s; agent 0 walks +x."""
    case = sc.Case([[0.0, 0.0], [2.5, -1.0]], [[20.0, 0.0], [-20.0, -1.0]], [0.3, 0.3], [1, 1])
    steps = 11
    pos = np.zeros((steps, 2, 2))
    pos[:, 0, 0] = 0.1 * np.arange(steps)
    pos[:, 1] = pos[:, 0] + [2.5, -1.0]
    vel = np.zeros((steps, 2, 2))
    vel[:, 0] = [1.0, 0.0]
    vel[:, 1] = [-1.0, 0.0]
    heading = np.zeros((steps, 2))
    heading[:, 1] = math.pi
    active = np.ones((steps, 2), bool)
    active[:, 0] = agent0_active
    return _trajectory(
        case, pos, vel, heading, active, np.zeros(2, bool), np.full(2, np.nan), dt=0.1
    )


def test_an_agent_out_of_the_scene_is_not_charged_norm_time():
    """Time in a penalty set is counted only while the agent is in the scene: 1.0 s when
    agent 0 walks, none when it has left (collided or arrived) and a neighbour goes by."""
    walking = metrics.norm_violation_times(_passing_run(True), "right")["passing"]
    gone = metrics.norm_violation_times(_passing_run(False), "right")["passing"]
    assert walking[0] == pytest.approx(1.0)
    assert gone[0] == 0.0


def test_summary_percentiles_and_averages_by_hand():
    """Table 1 figures over six cases: extra time avg / 75th / 90th percentile over the
    successes only, minimum separation 10th percentile / average over every case without
    a collision that has a pair of agents (a time-out counts, a one-agent case does not).

    Extra times 0.1, 0.2, 0.3, 0.3, 0.4, 0.5 (the one-agent case adds a 0.3): mean 0.3,
    75th percentile 0.375, 90th 0.45 (linear interpolation between order statistics).
    Separations 0.05 (time-out), 0.1, 0.2, 0.3, 0.4, 1.0: mean 2.05 / 6, 10th 0.075.
    Rates over the eight cases: 6 successes, 1 collision, 1 time-out."""
    cases = [
        _case_metrics(True, False, extra, sep)
        for extra, sep in ((0.1, 0.1), (0.2, 0.2), (0.3, 0.3), (0.4, 0.4), (0.5, 1.0))
    ]
    cases.append(_case_metrics(False, False, sep=0.05))  # time-out
    cases.append(_case_metrics(False, True))  # collision: no extra time, no separation
    cases.append(_case_metrics(True, False, extra=0.3, sep=math.inf))  # one agent
    s = metrics.summarize(cases)
    assert s["extra_time_avg"] == pytest.approx(1.8 / 6)
    assert s["extra_time_p75"] == pytest.approx(0.375)
    assert s["extra_time_p90"] == pytest.approx(0.45)
    assert s["min_sep_avg"] == pytest.approx(2.05 / 6)
    assert s["min_sep_p10"] == pytest.approx(0.075)
    assert s["success_rate"] == pytest.approx(75.0)
    assert s["collision_rate"] == pytest.approx(12.5)
    assert s["timeout_rate"] == pytest.approx(12.5)


# --------------------------------------------------------------------------- norms


@pytest.mark.parametrize(
    ("o", "kind", "inside"),
    [
        (_nb(2.5, 1.0), "passing", True),
        (_nb(2.5, 2.01), "passing", False),
        (_nb(2.5, -0.01), "passing", False),
        (_nb(1.5, -0.5, vx=0.5, phi=0.0), "overtaking", True),
        (_nb(1.5, -1.01, vx=0.5, phi=0.0), "overtaking", False),
        (_nb(1.5, 0.01, vx=0.5, phi=0.0), "overtaking", False),
        (_nb(1.0, -1.0, vx=0.0, vy=1.0, phi=math.pi / 2), "crossing", True),
        (_nb(1.0, -1.0, vx=0.0, vy=1.0, phi=math.pi / 4 - 0.01), "crossing", False),
        (_nb(1.0, -1.0, vx=0.0, vy=1.0, phi=3 * math.pi / 4 + 0.01), "crossing", False),
    ],
)
def test_left_handed_sets_are_eq_6_to_8_mirrored_bound_by_bound(o, kind, inside):
    """The left-handed sets mirror eq. 6-8 in the x-axis: passing 0 < p~y < 2, overtaking
    -1 < p~y < 0, crossing pi/4 < phi~ - psi < 3 pi/4, each with strict bounds."""
    assert _in(_ego(), o, "left", kind) == inside
    # and the right-handed set never holds the left one's configurations
    if inside:
        assert not _in(_ego(), o, "right", kind)


def test_overtaking_needs_the_agent_strictly_faster():
    """Eq. 8's |v| > |v~|: a neighbour ahead at the agent's own speed is followed, not
    overtaken; a slightly slower one is overtaken."""
    assert not _in(_ego(vx=1.0), _nb(1.5, 0.5, vx=1.0, phi=0.0), "right", "overtaking")
    # the same speed in other directions: (0.6, 0.8) against (0.8, 0.6)
    e = _ego(vx=0.6, vy=0.8, psi=math.atan2(0.8, 0.6))
    o = _nb(1.5, 0.5, vx=0.8, vy=0.6, phi=math.atan2(0.6, 0.8))
    assert not _in(e, o, "right", "overtaking")
    assert _in(_ego(vx=1.0), _nb(1.5, 0.5, vx=0.99, phi=0.0), "right", "overtaking")


@pytest.mark.parametrize(
    "o",
    [
        _nb(2.5, -1.0),  # passing
        _nb(1.5, 0.5, vx=0.5, phi=0.0),  # overtaking
        _nb(1.0, 1.0, vx=0.0, vy=-1.0, phi=-math.pi / 2),  # crossing
    ],
)
def test_every_kind_of_right_handed_violation_pays_q_n(o):
    """R_norm = q_n * I(s in S_pass u S_ovtk u S_cross): each of the three sets pays the
    penalty under the right-handed norm, none of them under the left-handed one."""
    right = CrowdNavConfig(norm="right", norm_penalty=-0.25)
    left = CrowdNavConfig(norm="left", norm_penalty=-0.25)
    assert bool(in_norm_set(_ego(), o, "right"))
    assert norm_reward(_ego(), o, right) == pytest.approx(-0.25)
    assert norm_reward(_ego(), o, left) == 0.0


def test_mirror_negates_exactly_the_lateral_coordinates_and_angles():
    """Reflection in the x-axis: v_y, psi, p~y, v~y, phi~ change sign; d_g, v_pref, v_x,
    r, p~x, v~x, r~, d~a and b~on do not."""
    e = np.array([6.0, 1.2, 0.8, 0.3, 0.4, 0.25])
    o = np.array([2.0, -1.0, -0.5, 0.2, 0.35, math.hypot(2.0, 1.0), 2.8, 1.0])
    me, mo = mirror(e, o)
    assert np.allclose(me, [6.0, 1.2, 0.8, -0.3, -0.4, 0.25], rtol=0, atol=1e-15)
    assert np.allclose(mo, [2.0, 1.0, -0.5, -0.2, 0.35, o[DA], -2.8, 1.0], rtol=0, atol=1e-15)
    assert np.array_equal(e[:2], [6.0, 1.2]) and o[PY] == -1.0  # inputs untouched


# --------------------------------------------------------------------------- rewards


def test_proximity_and_norm_penalties_are_paid_per_penalty_interval():
    """A step of 0.1 s pays 0.1 / 0.5 of the per-interval penalties: gap 0.1 m gives
    (-0.1 - 0.1 / 2) * 0.2 = -0.03 (both forms agree at c / 2), q_n = -0.25 gives -0.05;
    five such steps pay one whole interval; collision and arrival are paid in full."""
    for mode in ("monotone", "literal"):
        cfg = CrowdNavConfig(proximity_penalty=mode, norm="right", penalty_interval=0.5)
        assert collision_reward(0.1, False, cfg, 0.1) == pytest.approx(-0.03)
        assert collision_reward(0.1, False, cfg, 0.5) == pytest.approx(-0.15)
        assert collision_reward(0.1, False, cfg) == pytest.approx(-0.15)
        assert collision_reward(-0.01, False, cfg, 0.1) == pytest.approx(-0.25)
        assert collision_reward(0.1, True, cfg, 0.1) == pytest.approx(1.0)
        assert 5 * collision_reward(0.1, False, cfg, 0.1) == pytest.approx(
            collision_reward(0.1, False, cfg, 0.5)
        )
    cfg = CrowdNavConfig(norm="right", norm_penalty=-0.25, penalty_interval=0.5)
    assert norm_charge(cfg, 0.1) == pytest.approx(-0.05)
    assert norm_charge(cfg) == pytest.approx(-0.25)
    assert norm_reward(_ego(), _nb(2.5, -1.0), cfg, 0.1) == pytest.approx(-0.05)
    assert norm_reward(_ego(), _nb(2.5, -1.0), cfg, 1.0) == pytest.approx(-0.5)


# --------------------------------------------------------------------------- joint state


def test_batched_joint_states_skip_hidden_agents_and_pad_with_the_closest():
    """Four agents, agent 2 out of the scene, five slots (more than agents). Agent 0 at
    the origin, goal along +x: its neighbours are agent 1 (2 m ahead) then agent 3 (3 m
    to its right), never agent 2 although it is nearest; the three empty slots replicate
    agent 1 with b~on = 0. The batched rows equal the one-agent rows."""
    pos = np.array([[0.0, 0.0], [2.0, 0.0], [0.5, 0.5], [0.0, -3.0]])
    vel = np.array([[1.0, 0.0], [-0.5, 0.0], [0.0, 0.0], [0.0, 0.4]])
    radius = np.array([0.3, 0.4, 0.25, 0.35])
    goal = np.array([[5.0, 0.0], [-5.0, 0.0], [0.5, 5.0], [0.0, 5.0]])
    heading = np.array([0.0, math.pi, math.pi / 2, math.pi / 2])
    visible = np.array([True, True, False, True])
    v_pref = np.ones(4)
    k = 5
    batch = joint_states(pos, vel, radius, goal, v_pref, heading, visible, np.arange(4), k)
    _, nb = split(batch)
    a0 = nb[0]
    assert a0[:, PX].tolist() == pytest.approx([2.0, 0.0, 2.0, 2.0, 2.0])
    assert a0[:, PY].tolist() == pytest.approx([0.0, -3.0, 0.0, 0.0, 0.0])
    assert a0[:, OR].tolist() == pytest.approx([0.4, 0.35, 0.4, 0.4, 0.4])
    assert a0[:, BON].tolist() == [1.0, 1.0, 0.0, 0.0, 0.0]
    assert a0[:, OVX].tolist() == pytest.approx([-0.5, 0.0, -0.5, -0.5, -0.5])
    single = _one_by_one(pos, vel, radius, goal, v_pref, heading, visible, k)
    assert np.allclose(batch, single, rtol=0, atol=1e-12)


def test_batched_joint_states_of_an_agent_alone_see_far_virtual_agents_behind():
    """An agent with nobody visible, scored in a batch: every slot is a standing virtual
    agent 10 m straight behind it, of its own radius, with b~on = 0, as it is alone."""
    pos = np.array([[0.0, 0.0], [1.0, 0.0]])
    radius = np.array([0.3, 0.45])
    goal = np.array([[5.0, 0.0], [1.0, 4.0]])
    visible = np.array([True, False])  # agent 1 has left: agent 0 sees nobody
    args = (pos, np.zeros((2, 2)), radius, goal, np.ones(2), np.zeros(2), visible)
    batch = joint_states(*args, np.arange(2), 3)
    _, nb = split(batch)
    want = np.zeros((3, OTHER_DIM))
    want[:, PX], want[:, DA], want[:, OR] = -10.0, 10.0, 0.3
    assert np.array_equal(nb[0], want)
    assert np.array_equal(batch[0], joint_states(*args, np.array([0]), 3)[0])


def test_a_standing_neighbours_heading_is_taken_in_the_agents_goal_frame():
    """Agent 0's goal lies straight up (+y, frame angle pi/2); agent 1 stands facing +x.
    In agent 0's frame it faces pi/2 clockwise, phi~ = 0 - pi/2 = -pi/2, the direction
    it would move in if it walked: the same phi~ as for a slow walk along +x."""
    pos = np.array([[0.0, 0.0], [1.0, 1.0]])
    goal = np.array([[0.0, 5.0], [6.0, 1.0]])
    radius, v_pref, heading = np.full(2, 0.3), np.ones(2), np.array([math.pi / 2, 0.0])
    visible = np.ones(2, bool)
    for vel in (np.zeros((2, 2)), np.array([[0.0, 0.0], [0.5, 0.0]])):
        for agents in (np.array([0]), np.arange(2)):
            out = joint_states(pos, vel, radius, goal, v_pref, heading, visible, agents, 1)
            assert out[0, EGO_DIM + PHI] == pytest.approx(-math.pi / 2)


def test_an_agent_on_its_goal_takes_its_heading_as_its_frame():
    """With d_g = 0 the x-axis is the agent's heading (here +y): psi = 0, and a neighbour
    2 m straight ahead of it lies at p~ = (2, 0)."""
    pos = np.array([[1.0, 1.0], [1.0, 3.0]])
    goal = np.array([[1.0, 1.0], [1.0, -3.0]])
    heading = np.array([math.pi / 2, -math.pi / 2])
    args = (pos, np.zeros((2, 2)), np.full(2, 0.3), goal, np.ones(2), heading, np.ones(2, bool))
    for agents in (np.array([0]), np.arange(2)):
        out = joint_states(*args, agents, 1)[0]
        assert out[DG] == 0.0 and out[PSI] == pytest.approx(0.0, abs=1e-12)
        assert out[EGO_DIM + PX] == pytest.approx(2.0)
        assert out[EGO_DIM + PY] == pytest.approx(0.0, abs=1e-12)
    frames = goal_frames(pos, goal, heading)
    assert frames.tolist() == pytest.approx([math.pi / 2, -math.pi / 2])
    moved = goal_frames(pos, goal + [[1.0, 0.0], [0.0, 0.0]], np.array([0.7, 0.0]))
    assert moved.tolist() == pytest.approx([0.0, -math.pi / 2])


def test_mirrored_joint_states_are_those_of_the_mirrored_scene():
    """mirror_joint_states (the training's reflection) of a scene's joint states equals
    the joint states of the scene reflected in the x-axis (y, v_y and headings negated);
    and by hand on one row: v_y, psi, p~y, v~y, phi~ negated, the rest kept."""
    rng = np.random.default_rng(11)
    n = 5
    pos, vel = rng.uniform(-4, 4, (n, 2)), rng.uniform(-1, 1, (n, 2))
    goal, heading = rng.uniform(-4, 4, (n, 2)), rng.uniform(-3, 3, n)
    radius, v_pref, visible = rng.uniform(0.2, 0.5, n), rng.uniform(0.3, 1.8, n), np.ones(n, bool)
    flip = np.array([1.0, -1.0])
    a = joint_states(pos, vel, radius, goal, v_pref, heading, visible, np.arange(n), 3)
    b = joint_states(
        pos * flip, vel * flip, radius, goal * flip, v_pref, -heading, visible, np.arange(n), 3
    )
    m = mirror_joint_states(a)
    angles = [PSI] + [EGO_DIM + j * OTHER_DIM + PHI for j in range(3)]
    rest = [i for i in range(a.shape[1]) if i not in angles]
    assert np.allclose(m[:, rest], b[:, rest], rtol=0, atol=1e-9)
    assert np.allclose(np.angle(np.exp(1j * (m[:, angles] - b[:, angles]))), 0.0, atol=1e-9)
    row = np.array([6.0, 1.0, 0.8, 0.3, 0.4, 0.3, 2.0, -1.0, -0.5, 0.2, 0.3, 2.2, 2.8, 1.0])
    want = np.array([6.0, 1.0, 0.8, -0.3, -0.4, 0.3, 2.0, 1.0, -0.5, -0.2, 0.3, 2.2, -2.8, 1.0])
    assert np.allclose(mirror_joint_states(row), want, rtol=0, atol=1e-15)


# --------------------------------------------------------------------------- scenarios


def test_placement_keeps_the_papers_0_2_m_separation():
    """Starts (and goals) keep a surface gap of at least 0.2 m, the paper's desired
    minimum separation: a second agent proposed 0.15 m from the first is redrawn, one
    0.25 m away is kept."""
    cfg = CrowdNavConfig(num_agents=2, radius_range=(0.3, 0.3), v_pref_range=(1.0, 1.0))
    for field in ("start", "goal"):
        near, ok = np.array([0.75, 0.0]), np.array([0.85, 0.0])
        far = np.array([0.0, 4.0])
        if field == "start":
            proposals = iter([(np.zeros(2), np.array([5.0, 0.0])), (near, far), (ok, far)])
        else:
            proposals = iter([(np.array([5.0, 0.0]), np.zeros(2)), (far, near), (far, ok)])
        starts, goals, radius, _ = sc.place_agents(
            np.random.default_rng(0),
            2,
            cfg,
            lambda r, it=proposals: next(it),
            lambda s, g, r: True,
            "here",
        )
        placed = starts[1] if field == "start" else goals[1]
        assert placed.tolist() == [0.85, 0.0] and radius.tolist() == [0.3, 0.3]


def test_reflection_mirrors_obstacles_and_keeps_them_counter_clockwise():
    """A case reflected in the x-axis reflects its obstacles too: a wall at y = 2 goes to
    y = -2 and a counter-clockwise triangle stays counter-clockwise (vertex order
    reversed)."""
    tri = ((2.0, 1.0), (3.0, 1.0), (2.5, 2.0))
    wall = ((-1.0, 2.0), (1.0, 2.0))
    case = sc.Case([[0.0, 0.0]], [[5.0, 0.0]], [0.3], [1.0], obstacles=(tri, wall))
    r = case.reflected()
    assert [tuple(map(tuple, p)) for p in r.obstacles] == [
        ((2.5, -2.0), (3.0, -1.0), (2.0, -1.0)),
        ((1.0, -2.0), (-1.0, -2.0)),
    ]
    p = np.array(r.obstacles[0])
    x, y = p[:, 0], p[:, 1]
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0  # counter-clockwise


def test_canonical_cases_exact_layouts():
    """The canonical cases by hand (distance 8 m): agent 0 always walks (-4, 0) -> (4, 0).
    Crossing with offset 1 m: agent 1 walks x = 1 from y = -4 to y = 4. Overtaking: agent
    1 starts 1.5 m ahead and walks the same 8 m. Circle of 4 on 3 m: agent 0 at (-3, 0),
    then counter-clockwise. Swap of 4 (spacing 1.2 m): even agents on the left, the
    columns centred on y = 0; of 3: agent 2 alone in the upper row, on the left."""
    c = sc.crossing(offset=1.0)
    assert c.start.tolist() == [[-4.0, 0.0], [1.0, -4.0]]
    assert c.goal.tolist() == [[4.0, 0.0], [1.0, 4.0]]
    o = sc.overtaking()
    assert o.start.tolist() == [[-4.0, 0.0], [-2.5, 0.0]]
    assert o.goal.tolist() == [[4.0, 0.0], [5.5, 0.0]]
    ci = sc.circle(4, radius_m=3.0)
    assert np.allclose(ci.start, [[-3, 0], [0, -3], [3, 0], [0, 3]], atol=1e-12)
    sw = sc.swap(4)
    assert np.allclose(sw.start, [[-4, -0.6], [4, -0.6], [-4, 0.6], [4, 0.6]])
    assert np.allclose(sw.goal, [[4, -0.6], [-4, -0.6], [4, 0.6], [-4, 0.6]])
    assert np.allclose(sc.swap(3).start, [[-4, -0.6], [4, -0.6], [-4, 0.6]])


def test_overtaking_refuses_equal_speeds():
    """Overtaking needs agent 0 strictly faster (eq. 8's |v| > |v~|)."""
    with pytest.raises(ValueError, match="faster"):
        sc.overtaking(v_pref=(0.8, 0.8))


def test_configured_swap_columns_are_twice_circle_radius_apart():
    """The "swap" scenario's columns stand 2 * circle_radius apart (as the others'
    distance): x = -3 and x = +3 for circle_radius 3."""
    cfg = CrowdNavConfig(num_agents=4, scenario="swap", circle_radius=3.0)
    case = sc.case_from_config(np.random.default_rng(0), cfg)
    assert sorted(set(case.start[:, 0].tolist())) == [-3.0, 3.0]


def test_straight_line_conflict_means_coming_within_0_2_m():
    """Two agents walking side by side in the same direction at the same speed keep their
    gap: 0.15 m (< 0.2 m) is a conflict, 0.25 m is not."""
    for lateral, conflict in ((0.75, True), (0.85, False)):
        case = sc.Case(
            [[0.0, 0.0], [0.0, lateral]], [[5.0, 0.0], [5.0, lateral]], [0.3, 0.3], [1.0, 1.0]
        )
        assert sc.straight_line_conflicts(case).tolist() == [
            [False, conflict],
            [conflict, False],
        ]


def test_symmetric_swaps_are_turned_every_way():
    """Symmetric cases are turned by a random angle: the swapping pairs' lines spread over
    all directions (their doubled angles average out), not along one axis."""
    rng = np.random.default_rng(2)
    cfg = CrowdNavConfig(num_agents=2)
    dirs = []
    while len(dirs) < 30:
        c = sc.symmetric_case(rng, 2, cfg)
        if c.name == "random-swap":
            d = c.goal[0] - c.start[0]
            dirs.append(math.atan2(d[1], d[0]))
    resultant = abs(np.mean(np.exp(2j * np.array(dirs))))
    assert resultant < 0.5


def test_a_case_reflected_twice_is_the_case_again():
    """Reflection is its own inverse, the name included, so a reflected test set
    reflected back compares equal to the set it came from."""
    for case in (sc.passing(), sc.crossing(), sc.swap(4)):
        once = case.reflected()
        assert once != case and once.name == f"{case.name}-reflected"
        assert once.reflected() == case and once.reflected().name == case.name
