"""Static obstacles: geometry, feasible directions, subgoals, ORCA among walls, env."""

import math

import gymnasium as gym
import numpy as np
import pytest

from crowdnav_gym import CrowdNavConfig, CrowdNavEnv, maps
from crowdnav_gym.navigation import NODE_MARGIN, Navigator
from crowdnav_gym.raycast import (
    disc_free_range,
    paths_clear,
    point_edge_distance,
    segment_edge_distance,
)
from crowdnav_gym.render import plot_trajectory
from crowdnav_gym.scenarios import Case, case_from_config

WALL = maps.edges((maps.segment((2.0, -1.0), (2.0, 1.0)),))


@pytest.mark.parametrize(
    ("origin", "angle", "expected"),
    [
        ((0.0, 0.0), 0.0, 1.7),  # straight at the wall's face: 2 - r
        ((0.0, 0.0), math.pi, 5.0),  # away from it: the horizon
        ((0.0, 0.0), math.pi / 8, 1.7 / math.cos(math.pi / 8)),  # face, at an angle
        ((0.0, 1.2), 0.0, 2.0 - math.sqrt(0.3**2 - 0.2**2)),  # grazes the rounded end
        ((0.0, 1.4), 0.0, 5.0),  # passes the end 0.4 m away: free
        ((4.0, 0.0), math.pi, 1.7),  # the other face
        ((1.8, 0.0), 0.0, 0.0),  # already touching
    ],
)
def test_free_range_on_a_hand_built_wall(origin, angle, expected):
    got = disc_free_range(np.array([origin]), 0.3, np.array([angle]), WALL, 5.0)[0, 0]
    assert got == pytest.approx(expected, abs=1e-9)


def test_free_range_matches_a_brute_force_march():
    rng = np.random.default_rng(3)
    polys = (maps.box(1.0, 2.0, 1.0, 0.5), maps.segment((-3, -1), (-1, -3)), maps.box(3, -2, 1, 2))
    e = maps.edges(polys)
    angles = np.linspace(0, 2 * np.pi, 36, endpoint=False)
    for _ in range(5):
        p = rng.uniform(-0.5, 0.5, size=2)
        free = disc_free_range(p[None], 0.25, angles, e, 5.0)[0]
        t = np.linspace(0.0, 5.0, 2001)
        for a, f in zip(angles, free, strict=True):
            pts = p + t[:, None] * np.array([np.cos(a), np.sin(a)])
            gap = point_edge_distance(pts, e).min(axis=1) - 0.25
            first = t[np.argmax(gap <= 0)] if (gap <= 0).any() else 5.0
            assert abs(first - f) <= 5.0 / 2000 + 1e-9


def test_segment_distance_and_crossing():
    a, b = np.array([[0.0, 0.0], [0.0, 3.0]]), np.array([[4.0, 0.0], [4.0, 3.0]])
    d = segment_edge_distance(a, b, WALL)
    assert d[0, 0] == 0.0  # crosses the wall
    assert d[1, 0] == pytest.approx(2.0)  # passes 2 m above its end


def test_inside_solid_and_clearance():
    polys = (maps.box(0, 0, 2, 2), maps.segment((5, -1), (5, 1)))
    inside = maps.inside_solid(np.array([[0.0, 0.0], [1.5, 0.0], [5.0, 0.0]]), polys)
    assert inside.tolist() == [True, False, False]
    c = maps.clearance(np.array([[0.0, 0.0], [3.0, 0.0]]), polys)
    assert c[0] == pytest.approx(-1.0) and c[1] == pytest.approx(2.0)


def test_reflection_keeps_solid_polygons_counter_clockwise():
    case = Case([[0, 1]], [[0, 5]], [0.3], [1.0], obstacles=(maps.box(0, 3, 2, 1),))
    mirrored = case.reflected()
    v = np.array(mirrored.obstacles[0])
    area = 0.5 * np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1])
    assert area > 0 and maps.inside_solid(np.array([[0.0, -3.0]]), mirrored.obstacles)[0]


# -- subgoals ---------------------------------------------------------------------------
DOOR = maps.doorway_map(10.0)


def test_subgoal_is_the_goal_in_sight_and_a_door_corner_otherwise():
    goal = np.array([[3.0, -2.0], [3.0, 3.0]])
    nav = Navigator(DOOR, np.array([0.3, 0.3]), goal, horizon=5.0)
    pos = np.array([[-3.0, -1.0], [1.0, 1.0]])
    sub, length = nav.subgoals(pos, np.arange(2))
    # Agent 1 sees its goal: the subgoal is the goal, the path straight.
    assert np.allclose(sub[1], goal[1]) and length[1] == pytest.approx(np.hypot(2, 2))
    # Agent 0 must go through the door (|y| < 0.6 at x = 0): the subgoal is near it.
    assert abs(sub[0, 0]) <= 0.3 + NODE_MARGIN + 0.1 and abs(sub[0, 1]) < 0.6
    # Around the jamb at (0, -0.6) with r + NODE_MARGIN = 0.45 m: about via (0, -0.15).
    via = np.hypot(3, 0.85) + np.hypot(3, 1.85)
    assert via - 1e-6 < length[0] < via + 0.1
    # The path to the subgoal is clear of the walls by the agent's radius.
    seg = segment_edge_distance(pos[:1], sub[:1], maps.edges(DOOR))
    assert seg.min() >= 0.3


def test_subgoal_within_the_horizon():
    nav = Navigator(DOOR, np.array([0.3]), np.array([[4.0, 0.0]]), horizon=2.0)
    sub, length = nav.subgoals(np.array([[-4.0, 0.0]]), np.arange(1))
    assert np.hypot(*(sub[0] - [-4.0, 0.0])) == pytest.approx(2.0)
    assert length[0] == pytest.approx(8.0)


# -- ORCA among walls -------------------------------------------------------------------
def run_crowd_to_the_end(env, seed, check=None):
    """Agent 0 drives straight on (the best feasible straight-most action) until its
    episode ends; the crowd then walks on until every agent is done."""
    _, info = env.reset(seed=seed)
    w = env.unwrapped.world
    steps = 0
    while w.active[0] and not w.timed_out:
        mask = info["action_mask"]
        _, _, _, _, info = env.step(40 if mask[40] else int(np.flatnonzero(mask)[0]))
        steps += 1
        if check:
            check(w)
    while w.active[1:].any() and not w.timed_out:
        vel = np.zeros((w.n, 2))
        vel[1:] = env.unwrapped.crowd.velocities(w, np.arange(1, w.n))
        w.step(vel)
        steps += 1
        if check:
            check(w)
    return w, steps


@pytest.mark.parametrize("scenario", ["corridor", "doorway"])
def test_orca_agents_never_enter_walls(scenario):
    env = CrowdNavEnv(num_agents=5, scenario=scenario, crowd="orca")

    def check(w):
        gap = point_edge_distance(w.pos, maps.edges(w.polygons)).min(axis=1) - w.radius
        assert np.all(gap[1:] > -1e-6), gap

    for seed in range(2):
        w, steps = run_crowd_to_the_end(env, seed, check)
        assert steps > 40


def test_orca_crowd_gets_through_the_doorway():
    env = CrowdNavEnv(num_agents=4, scenario="doorway", crowd="orca")
    crossings = []

    def record(w):
        crossings.extend(w.pos[np.sign(w.pos[:, 0]) != np.sign(record.last[:, 0]), 1])
        record.last = w.pos.copy()

    reached = []
    for seed in range(3):
        env.reset(seed=seed)
        record.last = env.world.pos.copy()
        reached.append(run_crowd_to_the_end(env, seed, record)[0].reached[1:].mean())
    assert np.mean(reached) >= 0.8
    # Every agent crosses x = 0 in the door: the hall's walls close the ways round.
    assert len(crossings) >= 8 and np.all(np.abs(crossings) < maps.DOOR_WIDTH / 2)


def test_the_doorway_is_the_only_way_across():
    """Beside the wall's end the way round was 6.3 m; through the door it is 10.6 m."""
    goal = np.array([[3.0, 4.5]])
    nav = Navigator(DOOR, np.array([0.3]), goal, horizon=50.0)
    _, length = nav.subgoals(np.array([[-3.0, 4.5]]), np.arange(1))
    via = 2 * np.hypot(3.0, 4.5 - (0.6 - 0.45))
    assert via - 0.05 < length[0] < via + 0.2


# -- the env ----------------------------------------------------------------------------
def test_env_exposes_feasible_directions_and_masks_blocked_actions():
    case = Case(
        [[0.0, 0.0]], [[6.0, 0.0]], [0.3], [1.0], obstacles=(maps.segment((0.8, -3), (0.8, 3)),)
    )
    env = CrowdNavEnv(num_agents=1, case=case, use_subgoals=False)
    _, info = env.reset(seed=0)
    ang, free = info["ray_angles"], info["free_range"]
    assert ang.shape == free.shape == (72,)
    assert free[0] == pytest.approx(0.5) and free[36] == pytest.approx(5.0)
    mask = info["action_mask"]
    # Straight ahead at any speed s needs s * 1.0 m/s * 1 s <= 0.5 m: only the slow ones.
    speeds = np.hypot(*env.unwrapped._unit_actions.T)
    straight = np.isclose(env.unwrapped._action_offsets, 0.0) & (speeds > 0)
    assert mask[straight].tolist() == [True, True, False, False, False]
    assert mask[-1]  # stopping is always feasible


def test_obstacle_env_is_registered_and_renders():
    env = gym.make("CrowdNavObstacles-v0", render_mode="rgb_array", num_agents=3)
    env.reset(seed=0)
    frame = env.render()
    grey = (np.abs(frame.astype(int) - 89).max(axis=2) < 8).sum()  # OBSTACLE_COLOR 0.35
    assert frame.ndim == 3 and grey > 100
    for _ in range(20):
        env.step(env.action_space.sample())
    fig = plot_trajectory(env.unwrapped.trajectory())
    assert len(fig.axes[0].patches) > 9  # the pillars and the agents' circles
    diff = gym.make("CrowdNavDiffDrive-v0")
    assert diff.unwrapped.config.vehicle == "diff_drive"


def test_config_obstacles_join_every_scene():
    cfg = CrowdNavConfig(num_agents=1, obstacles=(maps.box(50.0, 50.0, 1.0, 1.0),))
    env = CrowdNavEnv(config=cfg)
    env.reset(seed=0)
    assert env.unwrapped.world.case.obstacles == cfg.obstacles
    scene = CrowdNavEnv(num_agents=2, scenario="corridor", obstacles=cfg.obstacles)
    scene.reset(seed=0)
    assert len(scene.unwrapped.world.polygons) == 3


def test_holonomic_open_world_keeps_its_plain_path():
    env = CrowdNavEnv()
    _, info = env.reset(seed=0)
    w = env.unwrapped.world
    assert w.vehicle is None and w.navigator is None and w.polygons == ()
    assert "action_mask" not in info and "free_range" not in info


def test_a_continuous_env_among_obstacles_gives_the_action_mask_too():
    env = gym.make("CrowdNav-v0", scenario="doorway", action_type="continuous")
    _, info = env.reset(seed=1)
    mask = info["action_mask"]
    assert mask.dtype == bool and mask.shape == (len(env.unwrapped._unit_actions),)
    assert np.array_equal(mask, env.unwrapped.action_mask())
    *_, info = env.step(np.zeros(2, dtype=np.float32))
    assert "action_mask" in info


def test_a_goal_the_disc_cannot_reach_beside_a_wall_is_refused_by_name():
    """Its episode could only time out, or end against the wall."""
    from crowdnav_gym import Case

    wall = maps.segment((6.1, -2.0), (6.1, 2.0))
    near = Case([[0.0, 0.0]], [[6.0, 0.0]], [0.3], [1.0], obstacles=(wall,))
    env = gym.make("CrowdNav-v0", num_agents=1)
    with pytest.raises(ValueError, match=r"agent 0's goal \[6.0, 0.0\] is 0.1 m from an obst"):
        env.reset(options={"case": near})
    # Within the tolerance of the radius it is reachable: the disc touches the goal's
    # tolerance circle before the wall.
    ok = Case([[0.0, 0.0]], [[5.9, 0.0]], [0.3], [1.0], obstacles=(wall,))
    env.reset(options={"case": ok})


def test_random_cases_are_drawn_with_goals_the_world_takes_beside_config_obstacles():
    """The draw redraws a goal too near config.obstacles for the disc to reach, as the
    world refuses it: every reset runs (before the draw knew, 33 of 300 failed)."""
    env = gym.make("CrowdNav-v0", num_agents=4, obstacles=(maps.segment((-3, 0), (3, 0)),))
    for seed in range(60):
        env.reset(seed=seed)


def straight_at_the_wall_env():
    case = Case(
        [[0.0, 0.0]], [[8.0, 0.0]], [0.3], [1.2], obstacles=(maps.segment((3.0, -3), (3.0, 3)),)
    )
    return CrowdNavEnv(num_agents=1, case=case, use_subgoals=False, vehicle="diff_drive")


def test_the_diff_drive_mask_counts_the_braking_distance():
    """Full speed at a wall: the vehicle's mask forbids it while the straight-run test still
    allows it (1.2 m in 1 s, then 0.72 m to brake), and that action, held for its second
    and then braked, does hit the wall; keeping to the mask, the vehicle stops short."""
    env = straight_at_the_wall_env()
    offsets, speeds = env._action_offsets, env._action_speeds
    full = int(np.flatnonzero(np.isclose(offsets, 0.0) & np.isclose(speeds, 1.0))[0])
    stop = len(speeds) - 1
    _, info = env.reset(seed=0)
    taken, forbidden_at, straight_run_allows = [], None, False
    for _ in range(80):
        action = full if info["action_mask"][full] else stop
        if action == stop and forbidden_at is None:
            forbidden_at = len(taken)
            # The straight-run test: 1.2 m of free range ahead (the ray at heading 0).
            straight_run_allows = info["free_range"][0] >= 1.2
        taken.append(action)
        _, _, term, trunc, info = env.step(action)
        assert not term, "keeping to the mask, the vehicle touched the wall"
    assert forbidden_at is not None and straight_run_allows
    w = env.world
    assert w.vehicle.v == 0.0 and 3.0 - w.pos[0, 0] - 0.3 > 0.0  # halted short of it
    # The forbidden action, held for a second and then braked, runs into the wall.
    twin = straight_at_the_wall_env()
    twin.reset(seed=0)
    for action in taken[:forbidden_at]:
        twin.step(action)
    events = [twin.step(full)[4]["event"] for _ in range(10)]
    while events[-1] is None and twin.world.vehicle.v != 0.0:
        events.append(twin.step(stop)[4]["event"])
    assert "collision" in events and twin.world.vehicle.space.hit


@pytest.mark.parametrize("scenario", ["pillars", "corridor"])
def test_a_diff_drive_keeping_to_the_mask_never_touches_a_wall(scenario):
    """A driver that seeks the walls, at speed, among the feasible actions: stopping stays
    safe (the mask checks each action's halt after one step, and then its full hold), so
    no wall is ever touched."""
    env = CrowdNavEnv(num_agents=3, scenario=scenario, vehicle="diff_drive")
    rng = np.random.default_rng(1)
    closest, fastest = np.inf, 0.0
    for step in range(300):
        if step % 100 == 0:  # three cases, agent 0 at the vehicle's top speed
            c = case_from_config(rng, env.config)
            v_pref = np.concatenate([[1.2], c.v_pref[1:]])
            case = Case(c.start, c.goal, c.radius, v_pref, obstacles=c.obstacles)
            _, info = env.reset(seed=step, options={"case": case})
        w = env.world
        mask = info["action_mask"]
        assert mask[-1]
        # The feasible action whose step ends nearest a wall, fast ones first.
        fast = np.flatnonzero(mask & (env._action_speeds >= 0.75))
        rows = fast if len(fast) else np.flatnonzero(mask)
        ends = np.array([w.pos[0] + env.action_velocity(int(a)) * w.dt for a in rows])
        action = int(rows[np.argmin(point_edge_distance(ends, env._edges()).min(axis=1))])
        _, _, term, trunc, info = env.step(action)
        assert not w.vehicle.space.hit
        gap = point_edge_distance(w.pos[:1], env._edges()).min() - w.radius[0]
        closest, fastest = min(closest, gap), max(fastest, w.vehicle.v)
        if term or trunc:
            _, info = env.reset(seed=step, options={"case": case})
    # It did drive fast, and near the walls.
    assert fastest > 1.0 and closest < 0.2


def driven_off_the_mask_at_a_wall(wall_x, goal_y, steps):
    """A continuous diff-drive env whose vehicle was driven away from its goal at top
    speed, straight at a wall, for ``steps`` steps (ignoring the mask)."""
    case = Case(
        [[0.0, 0.0]],
        [[-6.0, goal_y]],
        [0.3],
        [1.2],
        obstacles=(maps.segment((wall_x, -3), (wall_x, 3)),),
    )
    env = CrowdNavEnv(
        num_agents=1, case=case, use_subgoals=False, vehicle="diff_drive", action_type="continuous"
    )
    _, info = env.reset(seed=0)
    for _ in range(steps):
        _, _, term, _, info = env.step(np.array([-1.0, 0.0], dtype=np.float32))
        assert not term
    return env, info


def hold_paths_clear(env, hold):
    w = env.world
    g = w.goal[0] - w.pos[0]
    heads = math.atan2(g[1], g[0]) + env._action_offsets
    speed = env._action_speeds * w.v_pref[0]
    vel = np.stack([np.cos(heads), np.sin(heads)], axis=1) * speed[:, None]
    return paths_clear(w.vehicle.stopping_paths(vel, np.full(len(speed), hold)), 0.3, env._edges())


def brake_hits(env):
    """Stop commanded until the vehicle halts: whether it touches the wall first."""
    while env.world.vehicle.v != 0.0 and not env.world.vehicle.space.hit:
        env.step(np.zeros(2, dtype=np.float32))
    return env.world.vehicle.space.hit


def test_the_diff_drive_mask_keeps_stopping_safe_one_step_ahead():
    """0.64 m from a wall at 1.2 m/s, at an angle: braking now still stops short. An action
    whose one-second hold would turn away in time is forbidden all the same, because after
    its first step even braking would no longer stop short of the wall."""
    env, info = driven_off_the_mask_at_a_wall(3.2, 3.0, 37)
    assert info["action_mask"][-1] and env.world.vehicle.v > 1.19
    held_clear = hold_paths_clear(env, 1.0)
    risky = np.flatnonzero(held_clear & ~info["action_mask"])
    assert 0 in risky
    twin, _ = driven_off_the_mask_at_a_wall(3.2, 3.0, 37)
    assert not brake_hits(twin)  # stopping now is safe
    twin, _ = driven_off_the_mask_at_a_wall(3.2, 3.0, 37)
    twin.step(twin._unit_actions[0].astype(np.float32))  # one step of action 0 ...
    assert brake_hits(twin)  # ... and then it is not


def test_off_the_mask_the_diff_drive_mask_still_offers_the_turns_that_get_away():
    """Too close to brake in time: the step test is dropped rather than ruling out the
    turns whose hold still clears the wall, and one of them, held, does clear it."""
    env, info = driven_off_the_mask_at_a_wall(3.0, 0.5, 34)
    twin, _ = driven_off_the_mask_at_a_wall(3.0, 0.5, 34)
    assert brake_hits(twin)
    mask = info["action_mask"]
    assert np.array_equal(mask[:-1], hold_paths_clear(env, 1.0)[:-1]) and mask[:-1].any()
    a = int(np.flatnonzero(mask[:-1])[0])
    for _ in range(10):
        _, _, term, _, _ = env.step(env._unit_actions[a].astype(np.float32))
        assert not term
    assert not brake_hits(env)


def test_paths_clear_is_the_same_with_the_kernel_and_in_numpy(monkeypatch):
    """Random paths among random edges, and points exactly at the radius from an edge
    (touching, so not clear) and a hair beyond it (clear)."""
    from crowdnav_gym import raycast

    if raycast._vehicle_kernel is None:
        pytest.skip("crowdnav_gym._vehicle_kernel is not built (no C compiler at install)")
    rng = np.random.default_rng(5)
    cases = []
    for _ in range(60):
        paths = rng.uniform(-3, 3, size=(rng.integers(1, 30), rng.integers(1, 50), 2))
        edges = rng.uniform(-3, 3, size=(rng.integers(1, 12), 4))
        cases.append((paths, float(rng.uniform(0.05, 0.6)), edges))
    for _ in range(60):
        # Paths as the mask's are: steps of a few centimetres, passing close to walls.
        steps = rng.normal(0.0, 0.03, size=(rng.integers(1, 30), 90, 2)) + [0.02, 0.0]
        paths = rng.uniform(-1.5, 1.5, size=(len(steps), 1, 2)) + np.cumsum(steps, axis=1)
        edges = np.concatenate(
            [rng.uniform(-3, 3, size=(8, 2)), rng.uniform(-3, 3, size=(8, 2))], 1
        )
        cases.append((paths, 0.3, edges))
    flat = np.array([[-1.0, 0.0, 1.0, 0.0]])
    cases.append((np.array([[[0.0, 0.25]], [[0.0, 0.25 + 1e-12]], [[1.25, 0.0]]]), 0.25, flat))
    compiled = [raycast.paths_clear(*c) for c in cases]
    monkeypatch.setattr(raycast, "_vehicle_kernel", None)
    numpy_path = [raycast.paths_clear(*c) for c in cases]
    for got, want in zip(compiled, numpy_path, strict=True):
        assert np.array_equal(got, want)
    assert compiled[-1].tolist() == [False, True, False]
    assert 0 < sum(c.sum() for c in compiled) < sum(c.size for c in compiled)


def test_paths_clear_refuses_paths_with_nan_and_takes_no_rows():
    wall = maps.edges((maps.segment((1.0, -1.0), (1.0, 1.0)),))
    touching = np.array([[[0.9, 0.0], [np.nan, 0.0]]])
    with pytest.raises(ValueError, match="with NaN or inf"):
        paths_clear(touching, 0.3, wall)
    assert paths_clear(np.zeros((0, 5, 2)), 0.3, wall).shape == (0,)


def _round_pillar(sides: int, radius: float = 1.0) -> tuple:
    return tuple(
        (radius * math.cos(2 * math.pi * k / sides), radius * math.sin(2 * math.pi * k / sides))
        for k in range(sides)
    )


def test_a_finely_divided_outline_plans_on_thinned_nodes_as_well(monkeypatch):
    # A round pillar of 64 sides: two nodes per corner a few cm apart made the
    # visibility graph quadratic in them (a 256-sided one took 7 s a reset).
    from crowdnav_gym import navigation

    pillar = (_round_pillar(64),)
    starts = np.array([[-4.0, 0.0], [-3.0, -2.5]])
    goals = np.array([[4.0, 0.05], [3.0, 3.0]])

    def plan():
        navigation._graph.cache_clear()
        nav = Navigator(pillar, np.array([0.3, 0.3]), goals, 5.0)
        _, length = nav.subgoals(starts, np.array([0, 1]))
        return len(navigation._graph(pillar, 6)[0]), length

    thinned, length = plan()
    monkeypatch.setattr(navigation, "FINE_TURN", 0.0)  # every corner a corner of its own
    every, exact = plan()
    navigation._graph.cache_clear()
    assert every == 128 and thinned <= 40
    # Paths round the pillar, no shorter than on every node and within 0.2 % of it.
    assert np.isfinite(length).all()
    assert (length >= exact - 1e-9).all() and (length <= exact * 1.002).all()


@pytest.mark.parametrize("scenario", ["corridor", "doorway", "pillars"])
def test_the_built_in_maps_have_no_fine_corners_to_thin(scenario, monkeypatch):
    from crowdnav_gym import navigation

    polys = maps.scenario_map(scenario, CrowdNavConfig(scenario=scenario))
    navigation._graph.cache_clear()
    nodes, dist = navigation._graph(polys, 6)
    monkeypatch.setattr(navigation, "FINE_TURN", 0.0)
    navigation._graph.cache_clear()
    every, every_dist = navigation._graph(polys, 6)
    navigation._graph.cache_clear()
    assert np.array_equal(nodes, every) and np.array_equal(dist, every_dist)


def test_thinning_keeps_the_way_past_a_fine_outline_beside_a_wall(monkeypatch):
    # A 64-sided pillar of 0.5 m in a 2.7 m corridor: a 0.3 m agent fits past either side
    # (0.85 m gaps). Thinned before the nodes too near the walls were dropped, the graph
    # lost the way past and sent the agent round the corridor's ends (19.3 m, not 8.2 m).
    from crowdnav_gym import navigation

    walls = (((-6.0, 1.35), (6.0, 1.35)), ((6.0, -1.35), (-6.0, -1.35)))
    polys = (*walls, _round_pillar(64, 0.5))
    start, goal = np.array([[-3.0, 0.0]]), np.array([[3.0, 0.0]])

    def path():
        navigation._graph.cache_clear()
        nav = Navigator(polys, np.array([0.3]), goal, 5.0)
        sub, length = nav.subgoals(start, np.array([0]))
        return sub[0], float(length[0])

    sub, length = path()
    monkeypatch.setattr(navigation, "FINE_TURN", 0.0)
    every_sub, every_length = path()
    navigation._graph.cache_clear()
    assert length == pytest.approx(every_length, rel=2e-3) and length < 6.5
    assert abs(sub[0]) < 1.0 and abs(sub[1]) < 1.35  # past the pillar, inside the corridor
