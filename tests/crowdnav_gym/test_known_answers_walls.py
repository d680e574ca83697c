"""Known-answer tests for the static-obstacle features the rest of the suite left unpinned.

Tiny scenes (one wall, one wall tip, one short wall beside the agent) with answers worked
out by hand: the maps' exact walls, where the map cases put starts and goals, the subgoal
and path length round one wall tip, the action mask's fan and horizon, and what the env
reports. Each pins a plausible slip (a margin dropped, a radius rounded the wrong way, a
mirrored fan, a horizon cap lost) that the other tests would not notice.
"""

import math

import numpy as np
import pytest

from crowdnav_gym import Case, CrowdNavConfig, CrowdNavEnv, maps
from crowdnav_gym import navigation as nav
from crowdnav_gym.joint_state import DG
from crowdnav_gym.navigation import NODE_MARGIN, Navigator
from crowdnav_gym.scenarios import case_from_config

# A wall hanging down from its tip at the origin: the way from x < 0 to x > 0 below it
# goes round the tip. Around the tip (the end beyond v[1]) the graph puts five nodes on
# the half-circle above it, at 0, 45, ..., 180 deg, (r + NODE_MARGIN) / cos(22.5 deg)
# from it, r the radius rounded up to 5 cm.
TIP = (maps.segment((0.0, -5.0), (0.0, 0.0)),)
PUSH = 1.0 / math.cos(math.pi / 8)


def _node_offset(radius_bin_m: float) -> float:
    return (radius_bin_m + NODE_MARGIN) * PUSH


# -- maps ---------------------------------------------------------------------------------
def test_the_maps_walls_are_where_the_docs_put_them():
    cfg = CrowdNavConfig(area_size=10.0)
    # Corridor: two walls 3 m apart, area_size + 4 = 14 m long, centred.
    assert maps.scenario_map("corridor", cfg) == (
        ((-7.0, -1.5), (7.0, -1.5)),
        ((7.0, 1.5), (-7.0, 1.5)),
    )
    # The hall: walls 1 m beyond the 10 m area, at +-6 m.
    hall = (
        ((-6.0, -6.0), (6.0, -6.0)),
        ((6.0, -6.0), (6.0, 6.0)),
        ((6.0, 6.0), (-6.0, 6.0)),
        ((-6.0, 6.0), (-6.0, -6.0)),
    )
    # Doorway: the hall split at x = 0, with a 1.2 m door at y = 0.
    assert maps.scenario_map("doorway", cfg) == hall + (
        ((0.0, -6.0), (0.0, -0.6)),
        ((0.0, 0.6), (0.0, 6.0)),
    )
    # Pillars: 3 x 3 squares of 0.6 m at -2.5, 0, 2.5 (a quarter of the area), CCW.
    pillars = maps.scenario_map("pillars", cfg)
    assert pillars[:4] == hall and len(pillars) == 13
    centres = [(x, y) for x in (-2.5, 0.0, 2.5) for y in (-2.5, 0.0, 2.5)]
    for (x, y), poly in zip(centres, pillars[4:], strict=True):
        assert poly == (
            (x - 0.3, y - 0.3),
            (x + 0.3, y - 0.3),
            (x + 0.3, y + 0.3),
            (x - 0.3, y + 0.3),
        )


@pytest.mark.parametrize("scenario", ["doorway", "pillars"])
def test_map_cases_keep_the_wall_clearance_and_the_least_travel(scenario):
    """Every start and goal disc keeps WALL_CLEARANCE (0.3 m) from every wall (the
    doorway's dividing wall and the pillars stand in the area the draws cover), and every
    agent travels at least min(min_travel, area_size / 2) = 4 m."""
    cfg = CrowdNavConfig(scenario=scenario, num_agents=4)
    rng = np.random.default_rng(0)
    for _ in range(40):
        case = case_from_config(rng, cfg)
        walls = case.obstacles
        for points in (case.start, case.goal):
            gap = maps.clearance(points, walls) - case.radius
            assert (gap >= maps.WALL_CLEARANCE - 1e-12).all(), gap
        travel = np.hypot(*(case.goal - case.start).T)
        assert (travel >= 4.0).all(), travel


# -- subgoals -----------------------------------------------------------------------------
def test_the_subgoal_round_a_wall_tip_is_the_top_node_for_the_radius_rounded_up():
    """Radius 0.32 m plans as 0.35 m (rounded up to 5 cm: a larger disc, never a smaller
    one): the top node is at (0, off), off = 0.5 / cos(22.5 deg) = 0.5412 m. From (-2, -1)
    its chord passes the tip 2 off / hypot(2, 1 + off) = 0.429 m away, above the 0.395 m
    it needs (radius + NODE_MARGIN / 2), and so does the chord on to the goal (2, -1),
    by symmetry: the path is the two chords, 2 hypot(2, 1 + off) = 5.0499 m. (On the
    nodes of 0.30 m, off = 0.4871 m, that chord would pass the tip at only 0.391 m.)"""
    off = _node_offset(0.35)
    navigator = Navigator(TIP, np.array([0.32]), np.array([[2.0, -1.0]]), horizon=5.0)
    sub, length = navigator.subgoals(np.array([[-2.0, -1.0]]), np.arange(1))
    assert sub[0] == pytest.approx([0.0, off], abs=1e-9)
    assert length[0] == pytest.approx(2.0 * math.hypot(2.0, 1.0 + off), abs=1e-9)


def test_the_nodes_see_the_goal_only_with_the_full_clearance():
    """Radius 0.30 m, goal (2, -1.564): the chord from the top node (0, off) to the goal
    passes the tip 2 off / hypot(2, 1.564 + off) = 0.340 m away, enough for the bare
    radius but not the 0.375 m the graph asks (radius + NODE_MARGIN / 2). So the path goes
    on over the 45 deg node (off / sqrt 2, off / sqrt 2), which sees the goal 0.486 m clear
    of the tip: hypot(2, 1 + off) + 2 off sin(22.5 deg) + |goal - node| = 5.3915 m, not
    the 5.357 m of the straight chord from the top node."""
    off = _node_offset(0.30)
    goal = np.array([2.0, -1.564])
    navigator = Navigator(TIP, np.array([0.3]), goal[None], horizon=5.0)
    sub, length = navigator.subgoals(np.array([[-2.0, -1.0]]), np.arange(1))
    n45 = np.array([off, off]) / math.sqrt(2.0)
    want = (
        math.hypot(2.0, 1.0 + off) + 2.0 * off * math.sin(math.pi / 8) + math.hypot(*(goal - n45))
    )
    assert sub[0] == pytest.approx([0.0, off], abs=1e-9)
    assert length[0] == pytest.approx(want, abs=1e-9)
    assert length[0] > math.hypot(2.0, 1.0 + off) + math.hypot(*(goal - [0.0, off])) + 0.03


def test_an_agent_squeezed_against_the_wall_still_plans_round_it():
    """Radius 0.30 m at (-0.34, -1), 0.34 m from the wall: closer than the 0.375 m the
    graph's chords keep, so from here the agent asks only 0.999 of its own clearance.
    Straight up past the tip (0.342 m from it) it sees the 135 deg node (-off / sqrt 2,
    off / sqrt 2) and goes on over the top node to the goal (2, -1):
    1.3444 + 2 off sin(22.5 deg) + hypot(2, 1 + off) = 4.2095 m. Asking the full 0.375 m
    it would see nothing and head straight for the goal, through the wall."""
    off = _node_offset(0.30)
    start = np.array([-0.34, -1.0])
    navigator = Navigator(TIP, np.array([0.3]), np.array([[2.0, -1.0]]), horizon=5.0)
    sub, length = navigator.subgoals(start[None], np.arange(1))
    n135 = np.array([-off, off]) / math.sqrt(2.0)
    want = (
        math.hypot(*(n135 - start)) + 2.0 * off * math.sin(math.pi / 8) + math.hypot(2.0, 1.0 + off)
    )
    assert sub[0] == pytest.approx(n135, abs=1e-9)
    assert length[0] == pytest.approx(want, abs=1e-9)


def test_thinning_keeps_the_first_and_last_node_of_a_fine_run_and_every_corners_own():
    """Spacing 0.25 m. A fine run of 11 nodes 0.1 m apart on a line keeps its first, each
    node at least 0.25 m from the last one kept (at 0.3, 0.6, 0.9 m) and its last (1.0 m,
    only 0.1 m on); a corner of its own after it, 3 nodes 0.4 m apart (an arc's nodes are
    farther apart than the spacing), keeps all three."""
    xs = np.concatenate([np.arange(11) * 0.1, 5.0 + np.arange(3) * 0.4])
    nodes = np.stack([xs, np.zeros_like(xs)], axis=1)
    runs = np.array([1] * 11 + [2] * 3)
    keep = nav._thinned(nodes, runs, 0.25)
    assert np.flatnonzero(keep).tolist() == [0, 3, 6, 9, 10, 11, 12, 13]


def test_a_goal_nearer_a_wall_than_the_paths_clearance_is_still_reached_round_it():
    """Radius 0.30 m, goal (0.34, -1), 0.34 m from the wall: nearer than the 0.375 m the
    graph's ways keep (radius + NODE_MARGIN / 2), but a goal the world takes (down to
    radius - goal_tolerance from a wall). The way into it asks only 0.999 of the goal's
    own clearance, as the way out of a squeezed start does: the path goes over the top
    node, and an agent heading for its subgoals reaches the goal. Asking the full 0.375 m
    no node would see the goal; the subgoal would be the goal, straight through the wall,
    and the agent would stand against it until its time limit."""
    goal = np.array([0.34, -1.0])
    navigator = Navigator(TIP, np.array([0.3]), goal[None], horizon=5.0)
    sub, length = navigator.subgoals(np.array([[-2.0, -1.0]]), np.arange(1))
    off = _node_offset(0.30)
    assert sub[0] == pytest.approx([0.0, off], abs=1e-9)
    # At least the way up to the top node and down the far face to the goal.
    assert length[0] > math.hypot(2.0, 1.0 + off) + (1.0 + off) - 1e-9
    env = CrowdNavEnv(num_agents=1, case=Case([[-2.0, -1.0]], [goal], [0.3], [1.0], obstacles=TIP))
    _, info = env.reset(seed=0)
    full = int(
        np.flatnonzero(np.isclose(env._action_offsets, 0.0) & np.isclose(env._action_speeds, 1))[0]
    )
    for _ in range(100):  # 6.5 m of path at 1 m/s in steps of 0.1 s
        step = full if info["action_mask"][full] else int(np.flatnonzero(info["action_mask"])[0])
        _, _, terminated, truncated, info = env.step(step)
        if terminated or truncated:
            break
    assert info["event"] == "goal"


# -- the env ------------------------------------------------------------------------------
def test_the_env_reports_the_subgoal_and_observes_the_path_length():
    """Agent 0 of the wall-tip scene: info's subgoal is the top node, and the observed
    distance to goal is the remaining path length (the virtual goal straight through the
    subgoal at that length), not the distance to the subgoal or the goal."""
    case = Case([[-2.0, -1.0]], [[2.0, -1.0]], [0.32], [1.0], obstacles=TIP)
    env = CrowdNavEnv(num_agents=1, case=case)
    obs, info = env.reset(seed=0)
    off = _node_offset(0.35)
    assert info["subgoal"] == pytest.approx([0.0, off], abs=1e-9)
    assert obs[DG] == pytest.approx(2.0 * math.hypot(2.0, 1.0 + off), abs=1e-5)
    # The straight full-speed action heads for the subgoal.
    full = int(
        np.flatnonzero(np.isclose(env._action_offsets, 0.0) & np.isclose(env._action_speeds, 1))[0]
    )
    heading = np.array([2.0, 1.0 + off]) / math.hypot(2.0, 1.0 + off)
    assert env.action_velocity(full) == pytest.approx(heading, abs=1e-9)


def _mask_by_heading(env, info):
    """The mask as (speeds, headings): rows 0.2 ... 1.0 of v_pref, columns -60 ... +60 deg
    from the goal direction (counter-clockwise positive); the stop action apart."""
    mask = info["action_mask"]
    assert mask[-1]
    return mask[:-1].reshape(len(env.config.action_speeds), env.config.action_headings)


def test_the_mask_blocks_the_side_the_wall_is_on():
    """Agent (r 0.3 m, 1 m/s) at the origin, goal (6, 0) along +x, a short wall from
    (0.65, 0.4) to (0.65, 3) ahead on its left. Held for 1 s, action (s, h) needs s m:
    - h <= 0 turns away: the disc never comes within 0.3 m of the wall (its lowest point
      is 0.4 m above the x-axis), free range 5 m, every speed feasible;
    - h = 15, 30, 45 deg meet the rounded end (0.65, 0.4) after 0.525, 0.464, 0.500 m:
      0.2 and 0.4 only;
    - h = 60 deg meets the wall's face x = 0.35 after 0.35 / cos 60 = 0.7 m at
      y = 0.606: 0.2, 0.4 and 0.6."""
    wall = (maps.segment((0.65, 0.4), (0.65, 3.0)),)
    case = Case([[0.0, 0.0]], [[6.0, 0.0]], [0.3], [1.0], obstacles=wall)
    env = CrowdNavEnv(num_agents=1, case=case, use_subgoals=False)
    _, info = env.reset(seed=0)
    grid = _mask_by_heading(env, info)
    assert grid[:, :5].all()
    speed_ok = np.array([True, True, False, False, False])
    for h in (5, 6, 7):
        assert grid[:, h].tolist() == speed_ok.tolist(), h
    assert grid[:, 8].tolist() == [True, True, True, False, False]
    # The free range along 15 deg (ray 3 of 72) is the hand-computed rounded-end contact:
    # the first root of |t d - (0.65, 0.4)| = 0.3.
    d = np.array([math.cos(math.pi / 12), math.sin(math.pi / 12)])
    b = -(d @ [0.65, 0.4])
    t = -b - math.sqrt(b * b - (0.65**2 + 0.4**2 - 0.09))
    assert info["free_range"][3] == pytest.approx(t, abs=1e-9)


def test_the_mask_judges_a_long_hold_only_up_to_the_planning_horizon():
    """obstacle_time_horizon 10 s: a hold of s * 10 m is judged up to the 5 m planning
    horizon. With a wall 6.7 m ahead of the disc (and farther along every other heading),
    every ray's free range is the 5 m cap and every action is feasible."""
    wall = (maps.segment((7.0, -3.0), (7.0, 3.0)),)
    case = Case([[0.0, 0.0]], [[6.0, 0.0]], [0.3], [1.0], obstacles=wall)
    env = CrowdNavEnv(num_agents=1, case=case, use_subgoals=False, obstacle_time_horizon=10.0)
    _, info = env.reset(seed=0)
    assert info["free_range"][0] == pytest.approx(5.0)
    assert info["action_mask"].all()
