"""ORCA (numpy port of RVO2): solver, inputs, obstacles, classic outcomes, the crowd."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from crowdnav_gym import scenarios
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.crowd import Crowd, make_crowd
from crowdnav_gym.geometry import min_distance_over_step
from crowdnav_gym.orca import (
    ORCACrowd,
    ORCAParams,
    ORCASimulator,
    deadlocked_agents,
    is_deadlocked,
    orca_velocities,
    process_obstacles,
)
from crowdnav_gym.orca_lp import pad_lines, solve, solve_reference
from crowdnav_gym.world import World

DT = 0.1


def toward(pos: np.ndarray, goal: np.ndarray, speed: float = 1.0) -> np.ndarray:
    """Preferred velocities (m/s): straight to the goal, stopping on it."""
    d = goal - pos
    dist = np.hypot(d[:, 0], d[:, 1])
    return d * (np.minimum(speed, dist / DT) / np.maximum(dist, 1e-12))[:, None]


def run(sim: ORCASimulator, goal: np.ndarray, steps: int) -> tuple[np.ndarray, float]:
    """Trajectory (steps+1, n, 2) and the least surface gap over all steps (m), judged
    along each step, not only at the sampled positions."""
    traj = [sim.pos.copy()]
    n = len(goal)
    gap = math.inf
    r = sim.radius[:, None] + sim.radius[None, :]
    for _ in range(steps):
        p0 = sim.pos.copy()
        sim.set_pref_velocities(toward(p0, goal))
        sim.step()
        dp = p0[None] - p0[:, None]
        dv = sim.vel[None] - sim.vel[:, None]
        d = min_distance_over_step(dp[..., 0], dp[..., 1], dv[..., 0], dv[..., 1], DT) - r
        d[np.diag_indices(n)] = np.inf
        gap = min(gap, float(d.min()))
        traj.append(sim.pos.copy())
    return np.array(traj), gap


# --- the 2-D programs --------------------------------------------------------------


@pytest.mark.parametrize("m, n_obst", [(1, 0), (3, 0), (6, 0), (10, 0), (8, 2), (6, 3)])
def test_vectorised_programs_match_the_line_by_line_port(m: int, n_obst: int) -> None:
    """Random line sets (most of them infeasible): the all-agents-at-once solver gives
    the incremental algorithm's answer, fallback included, and flags the same agents."""
    rng = np.random.default_rng(m * 10 + n_obst)
    n = 1500
    P = (rng.normal(size=(n, m)) + 1j * rng.normal(size=(n, m))) * 0.8
    D = np.exp(1j * rng.uniform(0, 2 * np.pi, (n, m)))
    pad = rng.random((n, m)) < 0.2
    pad_p, pad_d = pad_lines(m)
    P = np.where(pad, pad_p, P)
    D = np.where(pad, pad_d, D)
    opt = rng.normal(size=n) + 1j * rng.normal(size=n)
    R = rng.uniform(0.5, 1.5, n)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        got, fallback, exact = solve(P, D, n_obst, opt, R)
    assert exact is None
    assert 0.05 < fallback.mean() < 0.99  # both paths exercised
    for a in range(n):
        keep = ~pad[a]
        lines = [
            (z.real, z.imag, d.real, d.imag) for z, d in zip(P[a, keep], D[a, keep], strict=True)
        ]
        (x, y), fb = solve_reference(
            lines, int(keep[:n_obst].sum()), (opt[a].real, opt[a].imag), R[a]
        )
        assert fb == fallback[a]
        assert abs(got[a] - complex(x, y)) < 1e-6, a


def test_lone_agent_takes_its_preferred_velocity_capped_at_max_speed() -> None:
    pref = np.array([[3.0, 4.0], [0.3, -0.1]])
    pos = np.array([[0.0, 0.0], [100.0, 0.0]])  # beyond neighbor_dist of each other
    new, info = orca_velocities(pos, np.zeros((2, 2)), 0.3, pref, [1.0, 2.0], DT)
    np.testing.assert_allclose(new, [[0.6, 0.8], [0.3, -0.1]], atol=1e-12)
    assert not info.fallback.any()
    assert (info.neighbors == -1).all()


def test_overlapping_agents_separate_within_one_step() -> None:
    # Already overlapping (0.5 m apart, radii 0.3): RVO2 uses the time step, not the
    # horizon, so each takes half of the push that separates them within dt.
    pos = np.array([[0.0, 0.0], [0.5, 0.0]])
    new, info = orca_velocities(pos, np.zeros((2, 2)), 0.3, np.zeros((2, 2)), 1.0, DT)
    np.testing.assert_allclose(new, [[-0.5, 0.0], [0.5, 0.0]], atol=1e-12)
    gap = np.hypot(*(pos[1] + new[1] * DT - pos[0] - new[0] * DT)) - 0.6
    assert abs(gap) < 1e-12


def test_neighbour_selection_is_the_nearest_within_range() -> None:
    rng = np.random.default_rng(3)
    pos = rng.uniform(-8, 8, (40, 2))
    params = ORCAParams(neighbor_dist=4.0, max_neighbors=5)
    _, info = orca_velocities(pos, np.zeros((40, 2)), 0.2, np.zeros((40, 2)), 1.0, DT, params)
    d = np.hypot(*(pos[:, None] - pos[None]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    for i in range(40):
        want = set(np.argsort(d[i])[:5]) & set(np.flatnonzero(d[i] < 4.0))
        assert set(info.neighbors[i][info.neighbors[i] >= 0]) == want


def test_new_velocities_respect_every_half_plane_and_the_max_speed() -> None:
    rng = np.random.default_rng(4)
    pos = rng.uniform(-3, 3, (30, 2))
    vel = rng.normal(0, 0.5, (30, 2))
    pref = rng.normal(0, 1.0, (30, 2))
    new, info = orca_velocities(pos, vel, 0.2, pref, 1.2, DT)
    speed = np.hypot(new[:, 0], new[:, 1])
    assert (speed <= 1.2 + 1e-9).all()
    # Reciprocity: when two agents avoid each other and both found a velocity within
    # their half-planes, their relative velocity leaves the truncated cone, so they do
    # not collide within the time horizon at constant velocities.
    nb = [set(row[row >= 0]) for row in info.neighbors]
    checked = 0
    t = np.linspace(0.0, 5.0, 501)
    for i in np.flatnonzero(~info.fallback):
        for j in np.flatnonzero(~info.fallback):
            if i < j and j in nb[i] and i in nb[j] and np.hypot(*(pos[j] - pos[i])) > 0.4:
                dp, dv = pos[j] - pos[i], new[j] - new[i]
                dist = np.hypot(dp[0] + dv[0] * t, dp[1] + dv[1] * t)
                assert dist.min() >= 0.4 - 1e-6, (i, j)
                checked += 1
    assert checked > 20


# --- input validation -----------------------------------------------------------------


GOOD = dict(
    pos=np.zeros((2, 2)) + [[0, 0], [1, 0]],
    vel=np.zeros((2, 2)),
    radius=0.3,
    pref_vel=np.ones((2, 2)),
    max_speed=1.0,
    dt=0.1,
)


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("pos", np.zeros((2, 3)), "pos: shape"),
        ("pos", [[0.0, np.nan], [1.0, 0.0]], "pos: contains NaN"),
        ("vel", np.zeros((3, 2)), r"vel: shape \(3, 2\); allowed: \(2, 2\)"),
        ("vel", [[np.inf, 0.0], [0.0, 0.0]], "vel: contains NaN or inf"),
        ("pref_vel", "fast", "pref_vel: not numeric"),
        ("radius", -0.3, "radius: got"),
        ("radius", [0.3, 0.0], "allowed: finite values > 0 m"),
        ("radius", [0.3, 0.3, 0.3], "radius: shape"),
        ("max_speed", 0.0, "max_speed: got"),
        ("max_speed", np.nan, "max_speed"),
        ("dt", 0.0, "dt: got 0.0"),
        ("dt", float("nan"), "dt: got nan"),
    ],
)
def test_bad_inputs_raise_clear_errors(field: str, value: object, match: str) -> None:
    kwargs = dict(GOOD, **{field: value})
    with pytest.raises(ValueError, match=match):
        orca_velocities(**kwargs)


def test_bad_masks_raise() -> None:
    with pytest.raises(ValueError, match="active"):
        orca_velocities(**GOOD, active=[1, 0])
    with pytest.raises(ValueError, match="observable"):
        orca_velocities(**GOOD, observable=np.ones(3, bool))


@pytest.mark.parametrize(
    "field, value",
    [
        ("neighbor_dist", 0.0),
        ("neighbor_dist", float("inf")),
        ("max_neighbors", -1),
        ("max_neighbors", 2.5),
        ("max_neighbors", True),
        ("time_horizon", 0.0),
        ("time_horizon_obst", -5.0),
        ("safety_margin", -0.1),
        ("safety_margin", "0.1"),
    ],
)
def test_params_are_validated(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=rf"ORCAParams\.{field}: got .*allowed"):
        ORCAParams(**{field: value})


@pytest.mark.parametrize(
    "polygon, match",
    [
        ([[0.0, 0.0]], "1 vertex; allowed: at least 2"),
        ([], "shape"),
        ([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]], "zero length"),
        ([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]], "zero length"),
        ([[0.0, 0.0], [0.0, 0.0]], "zero length"),
        ([[0.0, 0.0], [np.nan, 1.0], [1.0, 1.0]], "NaN"),
        ([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], "shape"),
        ([["a", "b"], ["c", "d"]], "not numeric"),
    ],
)
def test_degenerate_polygons_are_rejected(polygon: list, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        process_obstacles([[[5.0, 5.0], [6.0, 5.0], [6.0, 6.0]], polygon])
    with pytest.raises(ValueError, match="obstacle 1"):
        process_obstacles([[[5.0, 5.0], [6.0, 5.0], [6.0, 6.0]], polygon])


def test_obstacle_processing_marks_convexity_and_links_edges() -> None:
    square = [[0, 0], [1, 0], [1, 1], [0, 1]]
    ell = [[3, 0], [5, 0], [5, 1], [4, 1], [4, 2], [3, 2]]  # counter-clockwise L
    obs = process_obstacles([square, ell])
    n_in = 10
    assert obs.num_edges >= n_in
    np.testing.assert_array_equal(obs.convex[:4], True)
    np.testing.assert_array_equal(obs.convex[4:10], [True, True, True, False, True, True])
    for v in range(obs.num_edges):
        assert obs.prev[obs.next[v]] == v
        d = obs.point[obs.next[v]] - obs.point[v]
        np.testing.assert_allclose(obs.unit_dir[v], d / np.hypot(*d))


# --- outcomes ---------------------------------------------------------------------------


def test_head_on_swap_resolves_without_collision() -> None:
    case = scenarios.passing(offset=0.05)
    sim = ORCASimulator(case.start, case.radius, case.v_pref, DT)
    traj, gap = run(sim, case.goal, 150)
    np.testing.assert_allclose(traj[-1], case.goal, atol=1e-6)
    assert gap >= -1e-9


def test_exact_head_on_swap_deadlocks() -> None:
    # Perfectly symmetric: both agents stop facing each other (RVO2 does the same).
    case = scenarios.passing()
    sim = ORCASimulator(case.start, case.radius, case.v_pref, DT)
    traj, gap = run(sim, case.goal, 400)
    assert is_deadlocked(traj, case.goal, DT)
    assert gap >= -1e-9


def test_noisy_circle_of_ten_reaches_goals_keeping_apart() -> None:
    rng = np.random.default_rng(0)
    case = scenarios.circle(10, radius_m=4.0, noise=0.1, rng=rng)
    # With a 1 cm margin no pair ever gets closer than the sum of the radii.
    sim = ORCASimulator(case.start, case.radius, case.v_pref, DT, ORCAParams(safety_margin=0.01))
    traj, gap = run(sim, case.goal, 300)
    assert np.hypot(*(traj[-1] - case.goal).T).max() < 1e-6
    assert gap >= 0.0
    assert not is_deadlocked(traj, case.goal, DT)
    # Without it, ORCA (as RVO2) lets agents touch; the fallback may overlap them a hair.
    sim = ORCASimulator(case.start, case.radius, case.v_pref, DT)
    traj, gap = run(sim, case.goal, 300)
    assert np.hypot(*(traj[-1] - case.goal).T).max() < 1e-6
    assert gap >= -1e-3


def test_exactly_symmetric_circle_deadlocks_unless_perturbed() -> None:
    case = scenarios.circle(10, radius_m=4.0)
    sim = ORCASimulator(case.start, case.radius, case.v_pref, DT)
    traj, _ = run(sim, case.goal, 300)
    stuck = deadlocked_agents(traj, case.goal, DT)
    assert stuck.all()
    # Perturbed starts break the symmetry before the jam forms.
    rng = np.random.default_rng(1)
    start = case.start + rng.normal(0.0, 0.05, case.start.shape)
    sim = ORCASimulator(start, case.radius, case.v_pref, DT)
    traj, _ = run(sim, case.goal, 300)
    assert not is_deadlocked(traj, case.goal, DT)
    assert np.hypot(*(traj[-1] - case.goal).T).max() < 1e-6


def test_deadlock_detector() -> None:
    goals = np.array([[10.0, 0.0], [0.0, 0.0]])
    still = np.zeros((80, 2, 2))
    still[:, 0] = [1.0, 0.0]
    assert deadlocked_agents(still, goals, DT).tolist() == [True, False]
    moving = still.copy()
    moving[:, 0, 0] = np.linspace(1.0, 9.0, 80)
    assert not is_deadlocked(moving, goals, DT)
    assert not is_deadlocked(still[:30], goals, DT)  # too short to judge
    with pytest.raises(ValueError, match="positions"):
        deadlocked_agents(np.zeros((5, 2)), goals, DT)


def box_clearance(p: np.ndarray, half: float = 0.5) -> np.ndarray:
    """Distance (m) of points (..., 2) from the square [-half, half]^2."""
    outside = np.maximum(np.abs(p) - half, 0.0)
    return np.hypot(outside[..., 0], outside[..., 1])


BOX = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])


def test_agent_passes_a_box_without_entering_it() -> None:
    # The straight path grazes the box: the agent has to swerve round its corner.
    start, goal = np.array([[-4.0, 0.6]]), np.array([[4.0, 0.6]])
    sim = ORCASimulator(start, 0.3, 1.0, DT, obstacles=process_obstacles([BOX]))
    traj, _ = run(sim, goal, 200)
    np.testing.assert_allclose(traj[-1], goal, atol=1e-6)
    assert box_clearance(traj[:, 0]).min() >= 0.3 - 1e-6
    assert traj[:, 0, 1].max() > 0.75  # it did swerve


def test_agent_aimed_at_a_box_stops_in_front_of_it() -> None:
    # ORCA is local: aimed at the middle of a face it slows to a stop (as RVO2 does).
    start, goal = np.array([[-4.0, 0.05]]), np.array([[4.0, 0.05]])
    sim = ORCASimulator(start, 0.3, 1.0, DT, obstacles=[BOX])
    traj, _ = run(sim, goal, 400)
    assert is_deadlocked(traj, goal, DT)
    assert box_clearance(traj[:, 0]).min() >= 0.3 - 1e-6


def test_inactive_agents_are_ignored() -> None:
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [50.0, 0.0]])
    pref = np.array([[1.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    blocked, _ = orca_velocities(pos, np.zeros((3, 2)), 0.3, pref, 1.0, DT)
    free, info = orca_velocities(
        pos, np.zeros((3, 2)), 0.3, pref, 1.0, DT, active=np.array([True, False, True])
    )
    assert blocked[0, 0] < 0.9
    np.testing.assert_allclose(free, [[1.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    assert (info.neighbors[1] == -1).all()


def test_unobservable_agent_is_no_neighbour_but_still_avoids() -> None:
    pos = np.array([[0.0, 0.0], [1.0, 0.0]])
    pref = np.array([[1.0, 0.0], [-1.0, 0.0]])
    new, _ = orca_velocities(
        pos, np.zeros((2, 2)), 0.3, pref, 1.0, DT, observable=np.array([False, True])
    )
    np.testing.assert_allclose(new[1], [-1.0, 0.0])  # agent 1 does not see agent 0
    assert new[0, 0] < 0.9  # agent 0 still avoids agent 1


def test_safety_margin_is_added_to_radii() -> None:
    pos = np.array([[0.0, 0.0], [1.0, 0.0]])
    vel = np.zeros((2, 2))
    pref = np.array([[1.0, 0.0], [-1.0, 0.0]])
    a, _ = orca_velocities(pos, vel, 0.4, pref, 1.0, DT, ORCAParams(safety_margin=0.1))
    b, _ = orca_velocities(pos, vel, 0.5, pref, 1.0, DT)
    np.testing.assert_allclose(a, b, atol=1e-12)


def test_simulator_state_is_read_only() -> None:
    sim = ORCASimulator(np.zeros((1, 2)), 0.3, 1.0, DT)
    with pytest.raises(ValueError):
        sim.pos[0, 0] = 1.0
    with pytest.raises(ValueError, match="pref_vel: shape"):
        sim.set_pref_velocities(np.zeros((2, 2)))


# --- the crowd ------------------------------------------------------------------------


def test_orca_crowd_is_a_crowd_and_the_default() -> None:
    crowd = make_crowd("orca")
    assert isinstance(crowd, ORCACrowd) and isinstance(crowd, Crowd)
    with pytest.raises(ValueError, match="backend"):
        ORCACrowd(backend="cuda")
    with pytest.raises(ValueError, match="perturb"):
        ORCACrowd(perturb=-1.0)


@pytest.mark.parametrize("n", [4, 10])
def test_orca_crowd_in_world_reaches_goals_without_collisions(n: int) -> None:
    for seed in range(3):
        rng = np.random.default_rng(seed)
        config = CrowdNavConfig(num_agents=n, crowd="orca")
        world = World(config, scenarios.circle(n, radius_m=4.0, noise=0.1, rng=rng))
        crowd = make_crowd(config.crowd)
        crowd.reset(world, rng)
        everyone = np.arange(n)
        while world.active.any() and not world.timed_out:
            world.step(crowd.velocities(world, everyone))
        assert world.reached.all() and not world.collided.any(), seed


def test_orca_crowd_hides_the_robot_when_asked() -> None:
    case = scenarios.passing(offset=0.05)
    for visible in (True, False):
        world = World(CrowdNavConfig(num_agents=2, robot_visible=visible), case)
        crowd = ORCACrowd()
        crowd.reset(world, np.random.default_rng(0))
        world.vel[:] = [[1.0, 0.0], [-1.0, 0.0]]
        world.pos[:] = [[-0.6, 0.0], [0.6, 0.05]]
        v = crowd.velocities(world, np.array([1]))
        if visible:
            assert v[0, 0] > -0.9  # avoids the robot
        else:
            np.testing.assert_allclose(v[0], [-1.0, 0.0])  # walks straight through it


def test_orca_crowd_perturbation_is_seeded() -> None:
    # Agents far apart: each takes its (perturbed) preferred velocity.
    case = scenarios.Case(
        np.array([[0.0, 0.0], [40.0, 0.0], [80.0, 0.0]]),
        np.array([[0.0, 20.0], [40.0, 20.0], [80.0, 20.0]]),
        np.full(3, 0.3),
        np.full(3, 1.0),
    )
    outs = []
    for seed in (7, 7, 8):
        world = World(CrowdNavConfig(num_agents=3), case)
        crowd = ORCACrowd(perturb=0.2)
        crowd.reset(world, np.random.default_rng(seed))
        outs.append(crowd.velocities(world, np.arange(1, 3)))
    np.testing.assert_array_equal(outs[0], outs[1])
    assert not np.allclose(outs[0], outs[2])
    still = ORCACrowd()
    still.reset(world, np.random.default_rng(7))
    np.testing.assert_allclose(still.velocities(world, np.arange(1, 3)), [[0, 1], [0, 1]])


def test_orca_crowd_perturbation_breaks_a_symmetric_jam() -> None:
    # The jam of an exactly symmetric circle is robust: small noise on the preferred
    # velocities does not free it, 0.3 m/s does.
    case = scenarios.circle(10, radius_m=4.0)
    for perturb, freed in ((0.0, False), (0.3, True)):
        world = World(CrowdNavConfig(num_agents=10, time_limit=40.0), case)
        crowd = ORCACrowd(perturb=perturb)
        crowd.reset(world, np.random.default_rng(0))
        while world.active.any() and not world.timed_out:
            world.step(crowd.velocities(world, np.arange(10)))
        assert world.reached.all() == freed
        assert not world.collided.any()


def test_rvo2_backend_without_pyrvo_names_the_install_command(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "pyrvo", None)
    with pytest.raises(ImportError, match=r"pip install --no-deps pyrvo==0\.4\.3"):
        ORCACrowd(backend="rvo2")
