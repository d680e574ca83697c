"""Known answers for ORCA (:mod:`crowdnav_gym.orca`, its programs and obstacle lines), the
env's simple crowds and the ORCA baseline policy: small scenes whose half-planes and
velocities are worked out by hand from ORCA's geometry (van den Berg et al., 2011), and
a few edge cases where RVO2 (the binding pyrvo) is the natural oracle.

Conventions of the hand derivations: a half-plane is a point P and a direction D with
the allowed side on the left of D; two agents at rest, centres d apart along their
line p^, combined radius r, time horizon tau, each take half of the way out of the
truncated cone: v . p^ <= (d - r) / (2 tau)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import agents
from agents.orca import ORCAPolicy
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.crowd import Static, crowd_velocities
from crowdnav_gym.joint_state import BON, DA, DG, EGO_DIM, OR, OTHER_DIM, PX, VPREF, VX, VY, R
from crowdnav_gym.orca import (
    ORCACrowd,
    ORCAParams,
    ORCASimulator,
    _rvo2_simulator,
    deadlocked_agents,
    orca_velocities,
    process_obstacles,
    rvo2_velocities,
)
from crowdnav_gym.orca_lp import solve, solve_reference
from crowdnav_gym.orca_obstacles import obstacle_neighbors
from crowdnav_gym.scenarios import Case
from crowdnav_gym.world import World
from tests.crowdnav_gym.test_orca import DT  # the ORCA tests' time step, 0.1 s

STILL = np.zeros((2, 2))


def _rvo2_after_step(pos, vel, radius, pref, max_speed, params=None, obstacles=None):
    """pyrvo's simulator after one step of the same scene (the test skips without it)."""
    pytest.importorskip("pyrvo")
    sim = _rvo2_simulator(pos, vel, radius, pref, max_speed, DT, params, obstacles)
    sim.do_step()
    return sim


def _valid_neighbours(info) -> list[set[int]]:
    return [{int(j) for j in row if j >= 0} for row in info.neighbors]


def _c(z: np.ndarray) -> np.ndarray:
    """(n, 2) -> (n,) complex."""
    return z[:, 0] + 1j * z[:, 1]


# --- agent half-planes ------------------------------------------------------------------


def test_agents_exactly_neighbor_dist_apart_ignore_each_other() -> None:
    """RVO2 keeps a neighbour when its squared distance is below neighbor_dist^2: 4 m
    apart with neighbor_dist = 4 m they ignore each other, 3.5 m apart they do not."""
    params = ORCAParams(neighbor_dist=4.0)
    pref = np.array([[1.0, 0.0], [-1.0, 0.0]])
    for gap, seen in ((4.0, False), (3.5, True)):
        pos = np.array([[0.0, 0.0], [gap, 0.0]])
        new, info = orca_velocities(pos, STILL, 0.3, pref, 1.0, DT, params)
        assert _valid_neighbours(info) == ([{1}, {0}] if seen else [set(), set()])
        if not seen:
            np.testing.assert_array_equal(new, pref)


def test_rvo2_also_ignores_an_agent_exactly_neighbor_dist_away() -> None:
    pos = np.array([[0.0, 0.0], [4.0, 0.0]])
    sim = _rvo2_after_step(pos, STILL, 0.3, STILL, 1.0, ORCAParams(neighbor_dist=4.0))
    assert [sim.get_agent_num_agent_neighbors(i) for i in range(2)] == [0, 0]


def test_an_unobservable_agent_is_hidden_when_neighbours_are_selected() -> None:
    """With max_neighbors below n - 1 (the nearest-k selection), an unobservable agent
    is nobody's neighbour but still has its own nearest neighbours. Agents on the x-axis
    at 0, 1, 2.5, 4.5 m, two neighbours each, agent 0 unseen."""
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [2.5, 0.0], [4.5, 0.0]])
    _, info = orca_velocities(
        pos,
        np.zeros((4, 2)),
        0.2,
        np.zeros((4, 2)),
        1.0,
        DT,
        ORCAParams(max_neighbors=2),
        observable=np.array([False, True, True, True]),
    )
    assert _valid_neighbours(info) == [{1, 2}, {2, 3}, {1, 3}, {1, 2}]


def test_two_agents_at_rest_take_half_the_way_out_each_over_the_time_horizon() -> None:
    """3 m apart, radii 0.3 m, tau = 2 s: each may close in at (3 - 0.6) / 4 = 0.6 m/s.
    The agent time horizon, not the obstacle one (5 s here, which would give 0.24)."""
    pos = np.array([[0.0, 0.0], [3.0, 0.0]])
    pref = np.array([[1.0, 0.0], [-1.0, 0.0]])
    params = ORCAParams(time_horizon=2.0, time_horizon_obst=5.0)
    new, _ = orca_velocities(pos, STILL, 0.3, pref, 1.0, DT, params)
    np.testing.assert_allclose(new, [[0.6, 0.0], [-0.6, 0.0]], atol=1e-12)


#: Two agents exactly in contact, sliding past each other, each heading for the other.
CONTACT = dict(
    pos=np.array([[0.0, 0.0], [0.5, 0.0]]),
    vel=np.array([[0.0, 0.5], [0.0, -0.5]]),
    radius=0.25,
    pref_vel=np.array([[0.5, 0.0], [-0.5, 0.0]]),
    max_speed=1.0,
    dt=DT,
)


def test_agents_exactly_in_contact_use_the_time_step_branch() -> None:
    """Centres 0.5 m apart, radii 0.25 m: in contact, which RVO2 counts as a collision
    (distSq <= combinedRadiusSq), so the cut-off circle is the time step's. Sliding
    past each other (relative velocity (0, 1) m/s), agent 0 wants (0.5, 0) m/s toward
    agent 1. Worked out: w = v_rel - p / dt = (-5, 1), u = (r / dt - |w|) w^, the line
    through v0 + u / 2 along (w^_y, -w^_x); the answer is pref projected on it."""
    new, info = orca_velocities(**CONTACT)
    vel, pref = CONTACT["vel"], CONTACT["pref_vel"]
    w = np.array([0.0, 1.0]) - np.array([0.5, 0.0]) / DT
    w_hat = w / np.hypot(*w)
    point = vel[0] + 0.5 * (0.5 / DT - np.hypot(*w)) * w_hat
    d = np.array([w_hat[1], -w_hat[0]])
    assert d[0] * (point[1] - pref[0, 1]) - d[1] * (point[0] - pref[0, 0]) > 0  # violated
    expected = point + d * np.dot(pref[0] - point, d)
    np.testing.assert_allclose(new[0], expected, atol=1e-12)
    np.testing.assert_allclose(new[1], -expected, atol=1e-12)  # the mirror image
    assert not info.fallback.any()


def test_coincident_agents_split_in_opposite_directions() -> None:
    """Same place, same velocity: no direction to separate along, so the pair picks
    opposite ones; each leaves at its max speed (0.6 m / dt is out of reach)."""
    new, info = orca_velocities(np.zeros((2, 2)), STILL, 0.3, STILL, 1.0, DT)
    np.testing.assert_allclose(new[0], -new[1], atol=1e-12)
    np.testing.assert_allclose(np.hypot(*new.T), [1.0, 1.0], atol=1e-12)
    assert info.fallback.all()


@pytest.mark.parametrize(("radius", "dt"), [(0.05, 0.1), (0.3, 0.5)])
def test_coincident_agents_are_pushed_apart_as_hard_as_agents_a_hair_apart(radius, dt) -> None:
    """Within reach of their max speed, two agents overlapping at rest each take half the
    way out within one step, r / dt of the pair's 2 r: 0.05 / 0.1 = 0.5 m/s and
    0.3 / 0.5 = 0.6 m/s each, the same whether they stand 1e-9 m apart or on the same
    spot (where only the direction is chosen), and after that step they touch."""
    at_once, _ = orca_velocities(np.zeros((2, 2)), STILL, radius, STILL, 2.0, dt)
    near, _ = orca_velocities(np.array([[0.0, 0.0], [1e-9, 0.0]]), STILL, radius, STILL, 2.0, dt)
    for new in (at_once, near):
        np.testing.assert_allclose(np.hypot(*new.T), [radius / dt] * 2, rtol=1e-7)
        np.testing.assert_allclose(new[0], -new[1], atol=1e-12)
        assert np.hypot(*(new[0] - new[1])) * dt == pytest.approx(2 * radius, rel=1e-7)


# --- active and observable masks --------------------------------------------------------


def test_inactive_agents_stop_and_neighbours_keep_the_callers_indices() -> None:
    """Agent 0 is inactive: velocity 0 whatever its current one, and the others list
    each other by their own indices (1 and 2), not by their rank among the active."""
    pos = np.array([[0.5, 0.0], [0.0, 0.0], [1.0, 0.0]])
    vel = np.array([[1.0, 0.5], [0.2, 0.0], [-0.2, 0.0]])
    pref = np.array([[1.0, 0.0], [1.0, 0.0], [-1.0, 0.0]])
    new, info = orca_velocities(pos, vel, 0.3, pref, 1.0, DT, active=np.array([False, True, True]))
    np.testing.assert_array_equal(new[0], [0.0, 0.0])
    assert _valid_neighbours(info) == [set(), {2}, {1}]


def test_observable_mask_applies_to_the_active_agents() -> None:
    """Agents 0 and 1 head for each other, agent 2 is inactive; agent 0 is unobservable:
    agent 1 walks straight on, agent 0 alone gives way."""
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [20.0, 0.0]])
    pref = np.array([[1.0, 0.0], [-1.0, 0.0], [1.0, 0.0]])
    new, info = orca_velocities(
        pos,
        np.zeros((3, 2)),
        0.3,
        pref,
        1.0,
        DT,
        active=np.array([True, True, False]),
        observable=np.array([False, True, True]),
    )
    np.testing.assert_array_equal(new[1], [-1.0, 0.0])
    assert new[0, 0] < 0.9
    np.testing.assert_array_equal(new[2], [0.0, 0.0])
    assert _valid_neighbours(info) == [{1}, set(), set()]


# --- obstacles --------------------------------------------------------------------------

#: The box [2, 3] x [-1, 1], counter-clockwise; its face x = 2 faces an agent at the
#: origin.
FACE = [np.array([[2.0, -1.0], [3.0, -1.0], [3.0, 1.0], [2.0, 1.0]])]


@pytest.mark.parametrize("tau_obst", [2.0, 5.0])
def test_agent_at_rest_facing_a_wall_closes_in_at_clearance_over_the_obstacle_horizon(
    tau_obst: float,
) -> None:
    """Radius 0.5 m, face 2 m away: the cut-off line of the face, moved in by r / tau,
    allows v_x <= (2 - 0.5) / tau_obst (0.75 m/s at 2 s, 0.3 at 5 s), whatever the agent
    time horizon (here the other value)."""
    params = ORCAParams(time_horizon=7.0 - tau_obst, time_horizon_obst=tau_obst)
    pos, pref = np.zeros((1, 2)), np.array([[1.0, 0.0]])
    new, info = orca_velocities(pos, np.zeros((1, 2)), 0.5, pref, 1.0, DT, params, FACE)
    np.testing.assert_allclose(new, [[1.5 / tau_obst, 0.0]], atol=1e-12)
    assert info.num_obstacle_lines.tolist() == [1]


def test_rvo2_backend_passes_both_time_horizons() -> None:
    pytest.importorskip("pyrvo")
    params = ORCAParams(time_horizon=5.0, time_horizon_obst=2.0)
    pos, pref = np.zeros((1, 2)), np.array([[1.0, 0.0]])
    new = rvo2_velocities(pos, np.zeros((1, 2)), 0.5, pref, 1.0, DT, params, FACE)
    np.testing.assert_allclose(new, [[0.75, 0.0]], atol=1e-6)


def test_an_edge_exactly_at_reach_is_not_an_obstacle_neighbour() -> None:
    """Reach = time_horizon_obst * max_speed + radius = 5 * 1 + 0.5 = 5.5 m; RVO2 keeps
    an edge whose squared distance is below reach^2. The wall y = 0 (x in [-1, 1]),
    seen from below: at 5.5 m it is not a neighbour, at 5.49 m it is."""
    wall = [np.array([[-1.0, 0.0], [1.0, 0.0]])]
    pos = np.array([[0.0, -5.5], [0.0, -5.49]])
    got = obstacle_neighbors(process_obstacles(wall), _c(pos), np.full(2, 0.5), np.ones(2), 5.0)
    assert got == [[], [0]]


def test_an_agent_on_an_edges_line_does_not_see_that_edge() -> None:
    """RVO2 sees an edge from its outside only (leftOf < 0): from (3, 1), on the line of
    the top edge of the box [-1, 1]^2, only the right edge (vertex 1 to 2) counts."""
    box = [np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])]
    pos = np.array([[3.0, 1.0]])
    got = obstacle_neighbors(process_obstacles(box), _c(pos), np.full(1, 0.3), np.ones(1), 5.0)
    assert got == [[1]]


def test_an_agent_on_a_walls_line_beyond_its_end_sees_the_wall() -> None:
    """A two-vertex wall has both its edges on one line, so from that line no edge is
    seen from outside; RVO2 then gives the agent no obstacle and it walks into the wall
    end-on. Beyond the wall's ends (s < 0 or s > 1) both edges count: from (-5, 0),
    the wall (-3, 0)-(3, 0) is 2 m away (squared 4, within reach 5.3^2). On the
    wall's line between its ends, or off its line, nothing changes."""
    walls = process_obstacles([np.array([[-3.0, 0.0], [3.0, 0.0]])])
    pos = np.array([[-5.0, 0.0], [5.0, 0.0], [-5.0, 1e-9], [-5.0, -1e-9], [0.0, 1.0]])
    got = obstacle_neighbors(walls, _c(pos), np.full(5, 0.3), np.ones(5), 5.0)
    assert [sorted(row) for row in got] == [[0, 1], [0, 1], [1], [0], [1]]


@pytest.mark.parametrize("start", [(-5.0, 0.0), (5.0, 0.0), (0.0, -5.0), (0.0, 5.0)])
def test_an_agent_heading_along_a_walls_line_stops_short_of_it(start) -> None:
    """Two crossing walls (the partition splits one of them in two); an agent of radius
    0.3 m starting on either wall's line, 2 m beyond its end, its goal straight through
    it 10 m away. It must never come within its radius of a wall: it stops in front
    of the wall's end, as ORCA stops for a vertex dead ahead."""
    walls = [np.array([[-3.0, 0.0], [3.0, 0.0]]), np.array([[0.0, -3.0], [0.0, 3.0]])]
    goal = -np.array(start)
    sim = ORCASimulator(np.array([start]), 0.3, 1.0, DT, obstacles=walls)
    gap = np.inf
    for _ in range(150):
        to_goal = goal - sim.pos[0]
        sim.set_pref_velocities(to_goal[None] / max(1.0, float(np.hypot(*to_goal))))
        sim.step()
        p = sim.pos[0]
        gap = min(gap, np.hypot(p[0], p[1] - np.clip(p[1], -3, 3)))  # the y-axis wall
        gap = min(gap, np.hypot(p[0] - np.clip(p[0], -3, 3), p[1]))  # the x-axis wall
    assert gap >= 0.3 - 1e-9
    assert np.hypot(*(sim.pos[0] - start)) > 1.0  # it did set off towards the goal


def test_agent_overlapping_a_corner_gets_one_half_plane_for_it() -> None:
    """The box [-4, 0]^2; an agent of radius 5.5 m at (3, 4) overlaps its corner (0, 0),
    5 m away. Both edges there are in reach, but RVO2 adds the corner's line once (the
    edge ending there leaves it to the edge starting there): through 0, the agent must
    not move toward the corner, v . (0.6, 0.8) >= 0. Preferred (-1, -1) projects to
    (-1, -1) + 1.4 (0.6, 0.8) = (-0.16, 0.12)."""
    box = [np.array([[-4.0, -4.0], [0.0, -4.0], [0.0, 0.0], [-4.0, 0.0]])]
    pos, pref = np.array([[3.0, 4.0]]), np.array([[-1.0, -1.0]])
    new, info = orca_velocities(pos, np.zeros((1, 2)), 5.5, pref, 1.0, DT, obstacles=box)
    np.testing.assert_allclose(new, [[-0.16, 0.12]], atol=1e-12)
    assert info.num_obstacle_lines.tolist() == [1]


#: A wall straight ahead of an agent heading for its middle.
LEGS = dict(
    pos=np.zeros((1, 2)),
    vel=np.array([[1.0, 0.0]]),
    radius=0.5,
    pref_vel=np.array([[1.0, 0.0]]),
    max_speed=1.0,
    dt=DT,
    obstacles=[np.array([[2.0, 1.0], [2.0, -1.0]])],
)


def test_equally_near_legs_project_on_the_left_one() -> None:
    """The wall x = 2 (y in [-1, 1]) straight ahead of an agent at the origin moving at
    (1, 0) m/s, radius 0.5 m: the velocity is inside the cone and, by symmetry, as near
    its left leg as its right one. RVO2 then takes the left leg (distSqLeft <=
    distSqRight), tangent to the circle round (2, 1): preferred (1, 0) projected on that
    leg's line, moved out by r / tau, turns the agent to the left (v_y > 0)."""
    new, info = orca_velocities(**LEGS)
    r, tau, rel = 0.5, 5.0, 2.0 + 1.0j
    leg = rel * (math.sqrt(abs(rel) ** 2 - r * r) + 1j * r) / abs(rel) ** 2
    point = rel / tau + (r / tau) * 1j * leg
    along = ((1.0 - point).conjugate() * leg).real
    expected = point + along * leg
    np.testing.assert_allclose(new[0], [expected.real, expected.imag], atol=1e-12)
    assert new[0, 1] > 0.4 and info.num_obstacle_lines.tolist() == [1]


#: The box [-1, 1]^2 with an extra vertex (1, 0) in the middle of its right side.
COLLINEAR_BOX = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 0.0], [1.0, 1.0], [-1.0, 1.0]])


def test_a_collinear_vertex_is_convex() -> None:
    """RVO2 marks a vertex convex when leftOf(prev, vertex, next) >= 0: a vertex in the
    middle of a straight side is convex."""
    obs = process_obstacles([COLLINEAR_BOX])
    assert obs.convex[:5].tolist() == [True] * 5


#: An agent beside that box's collinear vertex, heading down and toward the box.
COLLINEAR = dict(
    pos=np.array([[2.5, -0.25]]),
    vel=np.array([[-0.5, 0.5]]),
    radius=0.4,
    pref_vel=np.array([[-1.0, -1.0]]),
    max_speed=1.0,
    dt=DT,
    obstacles=[COLLINEAR_BOX],
)


@pytest.mark.parametrize("scene", [CONTACT, LEGS, COLLINEAR], ids=["contact", "legs", "collinear"])
def test_rvo2_takes_the_same_velocities_in_these_edge_cases(scene: dict) -> None:
    """The scenes above (float32-exact), one step by RVO2: the same velocities."""
    pytest.importorskip("pyrvo")
    ours, _ = orca_velocities(**scene)
    np.testing.assert_allclose(ours, rvo2_velocities(**scene), atol=1e-5)


def test_equally_near_edges_of_two_boxes_are_ordered_as_rvo2_orders_them() -> None:
    """From (-3, -2), on the line of box A's top edge, A's left edge and B's bottom
    edge are both 4 m away: the tie is broken by the partition's visiting order, where
    the agent counts as on the left of A's top edge (leftOf >= 0)."""
    a = np.array([[1.0, -6.0], [5.0, -6.0], [5.0, -2.0], [1.0, -2.0]])
    b = np.array([[-4.0, 2.0], [0.0, 2.0], [0.0, 4.0], [-4.0, 4.0]])
    obs = process_obstacles([a, b])
    pos = np.array([[-3.0, -2.0]])
    ours = obstacle_neighbors(obs, _c(pos), np.full(1, 0.3), np.ones(1), 5.0)[0]
    assert len(ours) == 2
    sim = _rvo2_after_step(pos, np.zeros((1, 2)), 0.3, np.zeros((1, 2)), 1.0, obstacles=[a, b])
    n = sim.get_agent_num_obstacle_neighbors(0)
    assert ours == [sim.get_agent_obstacle_neighbor(0, k) for k in range(n)]


# --- the 2-D programs -------------------------------------------------------------------


def test_a_preferred_velocity_a_hair_over_a_line_is_projected_onto_it() -> None:
    """One half-plane x <= 0 (through 0, along +y); preferred (1e-7, 0) breaks it by
    1e-7 m/s, far above rounding: the answer is the projection, the origin."""
    P, D = np.array([[0j]]), np.array([[1j]])
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        got, fallback, _ = solve(P, D, 0, np.array([1e-7 + 0j]), np.array([1.0]))
    assert abs(got[0]) < 1e-15 and not fallback[0]
    (x, y), fb = solve_reference([(0.0, 0.0, 0.0, 1.0)], 0, (1e-7, 0.0), 1.0)
    assert abs(x) < 1e-15 and abs(y) < 1e-15 and not fb


def _worst(lines: list[tuple[float, float, float, float]], v: tuple[float, float]) -> float:
    """The largest violation det(d, p - v) of lines (px, py, dx, dy) by v."""
    return max(dx * (py - v[1]) - dy * (px - v[0]) for px, py, dx, dy in lines)


def test_fallback_between_two_opposite_parallel_half_planes() -> None:
    """y >= 2 and y <= -2 within the unit disc: nothing is feasible; the least largest
    violation, 2, is on the midline y = 0 (RVO2 builds the line halfway between them)."""
    lines = [(0.0, 2.0, 1.0, 0.0), (0.0, -2.0, -1.0, 0.0)]
    (x, y), fb = solve_reference(lines, 0, (0.0, 0.0), 1.0)
    assert fb and abs(y) < 1e-12 and math.hypot(x, y) <= 1.0 + 1e-12
    assert _worst(lines, (x, y)) == pytest.approx(2.0, abs=1e-12)
    P = np.array([[2j, -2j]])
    D = np.array([[1.0 + 0j, -1.0 + 0j]])
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        got, fallback, exact = solve(P, D, 0, np.array([0j]), np.array([1.0]))
    assert fallback[0] and exact is None
    assert _worst(lines, (got[0].real, got[0].imag)) == pytest.approx(2.0, abs=1e-12)


def test_fallback_with_two_parallel_half_planes_in_the_same_direction() -> None:
    """y >= 2 and y >= 3 within the unit disc: the stricter one decides, at (0, 1)."""
    lines = [(0.0, 2.0, 1.0, 0.0), (0.0, 3.0, 1.0, 0.0)]
    (x, y), fb = solve_reference(lines, 0, (0.0, 0.0), 1.0)
    assert fb
    np.testing.assert_allclose([x, y], [0.0, 1.0], atol=1e-12)


# --- deadlock detection -----------------------------------------------------------------


def test_a_trajectory_of_exactly_one_window_is_too_short_to_judge() -> None:
    """window 5 s at dt 0.1 s is 50 steps: 50 positions do not span it, 51 do."""
    goals = np.array([[10.0, 0.0]])
    assert deadlocked_agents(np.zeros((50, 1, 2)), goals, DT).tolist() == [False]
    assert deadlocked_agents(np.zeros((51, 1, 2)), goals, DT).tolist() == [True]


# --- the crowds -------------------------------------------------------------------------


def _world(start, goal, radius=0.3, **config) -> World:
    start = np.asarray(start, float)
    case = Case(start, np.asarray(goal, float), np.full(len(start), radius), np.ones(len(start)))
    return World(CrowdNavConfig(num_agents=len(start), **config), case)


def test_orca_crowd_pushes_overlapping_agents_apart_within_the_worlds_time_step() -> None:
    """dt = 0.25 s; agents 1 and 2 (radii 0.3 m + 1 cm margin each) overlap, 0.5 m
    apart, both heading up. Each must leave at (0.62 - 0.5) / (2 dt) = 0.24 m/s along
    the line of centres; at v_pref = 1 m/s: (-+0.24, sqrt(1 - 0.24^2))."""
    world = _world(
        [[-20.0, 0.0], [0.0, 0.0], [3.0, 0.0]], [[-20.0, 10.0], [0, 10], [3, 10]], dt=0.25
    )
    world.pos[1:] = [[0.0, 0.0], [0.5, 0.0]]
    world.goal[1:] = [[0.0, 10.0], [0.5, 10.0]]
    crowd = ORCACrowd()
    crowd.reset(world, np.random.default_rng(0))
    v = crowd.velocities(world, np.array([1, 2]))
    up = math.sqrt(1.0 - 0.24**2)
    np.testing.assert_allclose(v, [[-0.24, up], [0.24, up]], atol=1e-9)


def test_static_crowd_stands_whatever_the_worlds_velocities() -> None:
    world = _world([[0.0, 0.0], [3.0, 0.0]], [[5.0, 0.0], [3.0, 5.0]])
    world.vel[:] = [[1.0, 0.0], [0.0, 1.0]]
    np.testing.assert_array_equal(Static().velocities(world, np.array([1])), [[0.0, 0.0]])


def test_a_crowd_returning_nan_is_refused_by_name() -> None:
    class NaNCrowd:
        def velocities(self, world, agents):
            return np.full((len(agents), 2), np.nan)

    world = _world([[0.0, 0.0], [3.0, 0.0]], [[5.0, 0.0], [3.0, 5.0]])
    with pytest.raises(ValueError, match="crowd 'NaNCrowd'.*non-finite values"):
        crowd_velocities(NaNCrowd(), world, np.array([1]))


def test_orca_policy_crowd_among_walls_keeps_its_noise() -> None:
    """ORCAPolicy(perturb=0.2) drives a crowd in a scene with a wall: the crowd it
    builds for that map perturbs the preferred velocities too (seeded)."""
    wall = ((40.0, 40.0), (41.0, 40.0))
    case = Case(
        [[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]],
        [[0, 5], [10, 5], [20, 5]],
        [0.3] * 3,
        [1.0] * 3,
        obstacles=(wall,),
    )
    world = World(CrowdNavConfig(num_agents=3), case)
    out = []
    for perturb in (0.2, 0.2, 0.0):
        policy = ORCAPolicy(perturb=perturb)
        policy.reset(world, np.random.default_rng(7))
        out.append(policy.velocities(world, np.array([1, 2])))
    np.testing.assert_array_equal(out[0], out[1])
    np.testing.assert_allclose(out[2], [[0.0, 1.0], [0.0, 1.0]], atol=1e-12)
    assert np.abs(out[0] - out[2]).max() > 0.01


# --- the ORCA baseline policy -----------------------------------------------------------


def _joint_state(ego: dict[int, float], others: list[dict[int, float]], k: int) -> np.ndarray:
    js = np.zeros(EGO_DIM + OTHER_DIM * k)
    for i, x in ego.items():
        js[i] = x
    for s, other in enumerate(others):
        for i, x in other.items():
            js[EGO_DIM + s * OTHER_DIM + i] = x
    return js


@pytest.mark.parametrize(
    "vx, vy, d_g, expected",
    [(0.0, 1.0, 5.0, 1.0), (0.0, -1.0, 0.02, 0.2)],
)
def test_orca_policy_alone_heads_for_its_goal_ignoring_virtual_agents(vx, vy, d_g, expected):
    """No real neighbour: the velocity is the preferred one, toward the goal at
    min(v_pref, d_g / dt) whatever the current velocity, even with the virtual agents
    (b_on = 0) only 2 m behind."""
    config = CrowdNavConfig(num_agents=3, num_slots=2, virtual_distance=2.0)
    virtual = {PX: -2.0, OR: 0.25, DA: 2.0, BON: 0.0}
    js = _joint_state({DG: d_g, VPREF: 1.0, VX: vx, VY: vy, R: 0.25}, [virtual] * 2, 2)
    vel = agents.load_policy("orca", config).goal_frame_velocities(js[None])
    np.testing.assert_allclose(vel, [[expected, 0.0]], atol=1e-12)


def test_orca_policy_keeps_its_safety_margin() -> None:
    """A still neighbour 1 m ahead, radii 0.3 m plus the baseline's 0.1 m margin each:
    combined 0.8 m, so the agent closes in at (1 - 0.8) / (2 * 5 s) = 0.02 m/s."""
    config = CrowdNavConfig(num_agents=2, num_slots=1)
    ahead = {PX: 1.0, OR: 0.3, DA: 1.0, BON: 1.0}
    js = _joint_state({DG: 5.0, VPREF: 1.0, R: 0.3}, [ahead], 1)
    vel = agents.load_policy("orca", config).goal_frame_velocities(js[None])
    np.testing.assert_allclose(vel, [[0.02, 0.0]], atol=1e-12)


# --- the line-by-line re-solve -------------------------------------------------------

#: Three walls and four agents of different max speeds, obstacles looked at 1 s ahead.
#: Agent 1 heads into the first wall between agents 0 and 2, whose lines with it and the
#: wall's leave it no velocity (fallback); it sees that wall's edge only. Agent 3 stands
#: in a corner, 0.5 m from its wall at y = -4 (its nearest obstacle, listed first) and
#: 0.6 m from the one at x = 3, over 3.5 m from the others (beyond the 2 m neighbour
#: distance, so its agent lines are padding). It heads for the second wall, which
#: allows (0.6 - 0.3) / 1 s = 0.3 m/s towards it, and away from the first: on that line,
#: the point nearest its preferred (-1, 0.6) within its 0.5 m/s is (-0.3, 0.4).
_RESOLVE_SCENE = (
    np.array([[-0.9, 0.0], [0.0, 0.4], [0.9, 0.1], [3.6, -3.5]]),
    np.array([[1.0, 0.0], [0.0, 0.8], [-1.0, 0.0], [0.0, 0.0]]),
    0.3,
    np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [-1.0, 0.6]]),
    np.array([1.0, 0.8, 1.2, 0.5]),
    DT,
    ORCAParams(neighbor_dist=2.0, time_horizon_obst=1.0),
    [
        np.array([[-2.0, 1.0], [2.0, 1.0]]),
        np.array([[3.0, -1.0], [3.0, -4.0]]),
        np.array([[3.0, -4.0], [6.0, -4.0]]),
    ],
)


@pytest.mark.parametrize("unsettled", [1, 3])
def test_an_agent_the_vectorised_solver_leaves_unsettled_gets_the_reference_answer(
    unsettled: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The vectorised solver may leave an agent unsettled (rounding trouble in the
    fallback, too rare to meet in a test scene): that agent is re-solved line by line,
    from its own valid lines, obstacle lines counted, its preferred velocity and max
    speed, and marked in ``info.reference``. Marked here by hand, with a wrong answer
    left in its place, it gets what the vectorised solver gives when it is exact."""
    import crowdnav_gym.orca as orca_module

    want, settled = orca_velocities(*_RESOLVE_SCENE)
    assert settled.fallback.tolist() == [False, True, False, False]
    assert settled.num_obstacle_lines.tolist() == [1, 1, 1, 2]
    np.testing.assert_allclose(want[3], [-0.3, 0.4], rtol=0, atol=1e-12)
    real_solve = orca_module.solve

    def leave_unsettled(P, D, n_obst, opt, R):
        new, fallback, _ = real_solve(P, D, n_obst, opt, R)
        new = new.copy()
        new[unsettled] = 99 + 99j
        exact = np.ones(len(opt), dtype=bool)
        exact[unsettled] = False
        return new, fallback, exact

    monkeypatch.setattr(orca_module, "solve", leave_unsettled)
    got, info = orca_velocities(*_RESOLVE_SCENE)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert np.flatnonzero(info.reference).tolist() == [unsettled]
    assert info.fallback.tolist() == settled.fallback.tolist()
