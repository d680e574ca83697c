"""Known answers for the compiled kernels at the edges of their tests, worked out by hand
(kernel mutation audit): the closed and strict bounds of arrival, the comfort distance,
contact, the free runs' clearance and the penalty sets of eq. 6-8, which slots a crowd
query keeps, a norm window of one interval, and the differential drive's stop threshold.
Each answer is checked on the compiled kernels (agents/_step_kernel.c,
agents/_norm_kernel.c, crowdnav_gym/_vehicle_kernel.c) and on the numpy path they
replace, which is their specification; a test is skipped where its kernel is not
built."""

import math

import numpy as np
import pytest

from agents import lookahead
from agents.lookahead import Lookahead
from crowdnav_gym import vehicle as vehicle_module
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.joint_state import BON, DA, EGO_DIM, OR, OTHER_DIM, OVX, OVY, PHI, PX, PY
from crowdnav_gym.rewards import norm_charge
from crowdnav_gym.vehicle import DiffDriveLimits, DiffDriveVehicle
from tests.agents.test_known_answers_choice import STAND
from tests.agents.test_lookahead import STRAIGHT
from tests.agents.test_step_kernel import numpy_only
from tests.crowdnav_gym.test_vehicle import both_paths, same

needs_step = pytest.mark.skipif(
    lookahead._step_kernel is None, reason="agents._step_kernel is not built"
)
needs_norm = pytest.mark.skipif(
    lookahead._norm_kernel is None, reason="agents._norm_kernel is not built"
)
needs_vehicle = pytest.mark.skipif(
    vehicle_module._vehicle_kernel is None, reason="crowdnav_gym._vehicle_kernel is not built"
)

#: A virtual slot far behind the agent: nobody.
NOBODY = (-10.0, 0.0, 0.0, 0.0, 0.3, 0.0)


def joint_state(dg, v_pref, radius, *neighbours):
    """A joint state (D,) of an agent at rest heading for its goal ``dg`` m ahead, with
    neighbours ``(px, py, vx, vy, radius, b_on[, phi])`` in the goal frame (phi 0 by
    default; d~a their distance)."""
    js = np.zeros(EGO_DIM + OTHER_DIM * len(neighbours))
    js[:EGO_DIM] = [dg, v_pref, 0.0, 0.0, 0.0, radius]
    for k, (px, py, vx, vy, r, bon, *phi) in enumerate(neighbours):
        block = js[EGO_DIM + OTHER_DIM * k : EGO_DIM + OTHER_DIM * (k + 1)]
        block[[PX, PY, OVX, OVY, OR, DA, BON]] = [px, py, vx, vy, r, math.hypot(px, py), bon]
        block[PHI] = phi[0] if phi else 0.0
    return js


def _rewards(monkeypatch, la, js):
    """Lookahead.step's rewards and terminal flags of ``js``, compiled and by numpy."""
    return numpy_only(monkeypatch, lambda: la.step(js)[1::2])


# -- R_col: arrival, the comfort distance and contact (agents/_step_kernel.c) -------------


@needs_step
def test_a_step_ending_exactly_on_the_goal_tolerance_arrives(monkeypatch):
    """0.2 m from the goal at 1 m/s, straight on at full speed covers 0.1 m in the 0.1 s
    step and ends 0.1 m from the goal: exactly on the tolerance, which arrival includes
    (as the world judges it): terminal, with R_col's +1."""
    la = Lookahead(CrowdNavConfig(num_agents=2, num_slots=1))
    js = joint_state(0.2, 1.0, 0.3, NOBODY)[None]
    for reward, terminal in _rewards(monkeypatch, la, js):
        assert terminal[0, STRAIGHT] and reward[0, STRAIGHT] == 1.0
        assert not terminal[0, STAND] and reward[0, STAND] == 0.0


@needs_step
def test_a_gap_of_exactly_the_comfort_distance_pays_no_proximity_penalty(monkeypatch):
    """Radii 0.25 m, a neighbour standing 0.75 m ahead: a 0.25 m gap, exactly the
    comfort distance, which R_col's near miss excludes: standing pays nothing. Straight
    on at 1 m/s closes to 0.15 m (monotone penalty -0.1 - 0.1 / 2 for the 0.1 s step of
    a 0.5 s interval: -0.03), so near misses are in question for the batch."""
    cfg = CrowdNavConfig(num_agents=2, num_slots=1, comfort_distance=0.25)
    la = Lookahead(cfg)
    js = joint_state(6.0, 1.0, 0.25, (0.75, 0.0, 0.0, 0.0, 0.25, 1.0))[None]
    for reward, _ in _rewards(monkeypatch, la, js):
        assert reward[0, STAND] == 0.0
        assert reward[0, STRAIGHT] == pytest.approx(-0.03, rel=1e-12)


@needs_step
def test_a_resting_neighbour_at_the_comfort_distance_is_never_within_it(monkeypatch):
    """Over a 2 s horizon, standing, with a neighbour at rest exactly at the reach plus
    the comfort distance, 0.6 + 0.3 m (0.8999999999999999), centre to centre: its gap
    comes out a rounding below the comfort distance, but the time spent within it
    (|p| < reach, strict) is none, so standing pays no proximity penalty; straight on
    at 1 m/s runs into it."""
    cfg = CrowdNavConfig(num_agents=2, num_slots=1, comfort_distance=0.3)
    la = Lookahead(cfg, horizon=2.0)
    edge = (0.3 + 0.3) + 0.3
    js = joint_state(6.0, 1.0, 0.3, (edge, 0.0, 0.0, 0.0, 0.3, 1.0))[None]
    for reward, terminal in _rewards(monkeypatch, la, js):
        assert reward[0, STAND] == 0.0 and not terminal[0, STAND]
        assert terminal[0, STRAIGHT] and reward[0, STRAIGHT] < 0.0


@needs_step
def test_a_neighbour_touching_at_the_start_is_contact_at_time_zero(monkeypatch):
    """Standing over a 2 s horizon, one neighbour exactly touching (0.6 m centre to
    centre, at rest) and one running in from 2 m behind at 2 m/s, hit after 0.7 s. The
    contact time is the earliest within reach, and the touching one is within reach
    at once: the collision is paid undiscounted, R_col = -0.25 (timed at the runner,
    -0.25 gamma^0.7)."""
    cfg = CrowdNavConfig(num_agents=3, num_slots=2)
    la = Lookahead(cfg, horizon=2.0)
    touching = (0.6, 0.0, 0.0, 0.0, 0.3, 1.0)
    runner = (-2.0, 0.0, 2.0, 0.0, 0.3, 1.0)
    js = joint_state(6.0, 1.0, 0.3, touching, runner)[None]
    for reward, terminal in _rewards(monkeypatch, la, js):
        assert terminal[0, STAND] and reward[0, STAND] == cfg.reward_collision


# -- the free runs (agents/_step_kernel.c, and _norm_kernel.c under a norm) --------------


def _free(monkeypatch, la, nxt):
    """Lookahead.free_run_values' mask of next states ``nxt``, compiled and by numpy."""
    return [free for free, _ in numpy_only(monkeypatch, lambda: la.free_run_values(nxt))]


@needs_step
def test_a_virtual_neighbour_on_top_of_the_agent_leaves_its_run_free(monkeypatch):
    """Every state of the batch has its virtual slot on top of the agent (d~a = 0,
    b~on = 0): nobody, so each straight run is free and worth gamma^(d_g - 0.1)."""
    la = Lookahead(CrowdNavConfig(num_agents=2, num_slots=1), horizon=2.0)
    nxt = np.stack([joint_state(dg, 1.0, 0.3, (0.0, 0.0, 0.0, 0.0, 0.3, 0.0)) for dg in (6, 2)])
    for free, values in numpy_only(monkeypatch, lambda: la.free_run_values(nxt)):
        assert free.all()
        assert np.allclose(values, la.gamma ** np.array([5.9, 1.9]), rtol=1e-12, atol=0.0)


@needs_step
def test_a_run_keeping_exactly_the_clearance_is_free(monkeypatch):
    """A neighbour standing straight behind the agent, its centre exactly the clearance
    plus both radii away (0.5 + 0.3 + 0.3 m): the run leaves it behind, its gap never
    below the clearance, so the run (the batch's only one) is free; a hair nearer it
    starts too close."""
    la = Lookahead(CrowdNavConfig(num_agents=2, num_slots=1), horizon=2.0)
    reach = (la.free_run_clearance + 0.3) + 0.3
    for behind, expected in ((reach, True), (np.nextafter(reach, 0.0), False)):
        nxt = joint_state(6.0, 1.0, 0.3, (-behind, 0.0, 0.0, 0.0, 0.3, 1.0))[None]
        for free in _free(monkeypatch, la, nxt):
            assert free.tolist() == [expected]


@needs_step
def test_a_neighbour_drifting_alongside_is_judged_at_its_closest_approach(monkeypatch):
    """A neighbour 2 m ahead and 0.1 mm to the right keeps pace with the agent (1 m/s)
    while drifting left at 3e-5 m/s: it comes closest, 2 m exactly, after 3.3 s, within
    the 5.9 s run (taken at 3 s instead, it would be 0.01 mm off: 2.000000000025 m).
    With radii 0.75 m and the neighbour's grown by j picometres, the run keeps the
    0.5 m clearance exactly for j <= 0."""
    la = Lookahead(CrowdNavConfig(num_agents=2, num_slots=1), horizon=2.0)
    steps = np.arange(-3, 4)
    nxt = np.stack(
        [joint_state(6.0, 1.0, 0.75, (2.0, -1e-4, 1.0, 3e-5, 0.75 + j * 1e-12, 1.0)) for j in steps]
    )
    for free in _free(monkeypatch, la, nxt):
        assert free.tolist() == (steps <= 0).tolist()


#: Free runs under the right-handed norm (the agent at 1 m/s) that meet a neighbour's
#: penalty set only on the closed bounds the test takes (it may err only towards
#: meeting), and their neighbours one step off: (d_g, radii, neighbour, free).
RUNS_AND_SETS = {
    # Standing, facing the agent 6 m ahead, 1.5 m to the right: the passing box's far
    # edge x < 4 is reached after 2 s, when the 2 m of the run beyond the 3 m goal
    # margin end: met on its closed bound.
    "passing box met as the run ends": (5.0, 0.3, (6.0, -1.5, 0.0, 0.0, 0.3, 1.0, math.pi), False),
    "passing box after the run": (5.0, 0.3, (6.5, -1.5, 0.0, 0.0, 0.3, 1.0, math.pi), True),
    # |phi~| = 3 pi / 4 exactly: the passing heading's closed bound.
    "facing at 3 pi / 4": (6.0, 0.3, (3.0, -1.5, 0.0, 0.0, 0.3, 1.0, 3 * math.pi / 4), False),
    # In the overtaking box (0.9 m to the left, radii 0.1 m: clear by contact), walking
    # ahead at the agent's own speed: |v| >= |v~| holds on its closed bound.
    "overtaking at equal speed": (6.0, 0.1, (2.0, 0.9, 1.0, 0.0, 0.1, 1.0, 0.0), False),
    "overtaking a faster one": (6.0, 0.1, (2.0, 0.9, 1.01, 0.0, 0.1, 1.0, 0.0), True),
    # Standing across the run, facing right, 2 m from it: the run passes exactly 2 m
    # off, the crossing disc's closed bound (the product (v~x - v) v~y is 0, closed too).
    "crossing at 2 m": (6.0, 0.1, (2.0, -2.0, 0.0, 0.0, 0.1, 1.0, -math.pi / 2), False),
    "crossing beyond 2 m": (6.0, 0.1, (2.0, -2.001, 0.0, 0.0, 0.1, 1.0, -math.pi / 2), True),
    # ... within 2 m of where the run would go on, after it ends 2 m before the margin.
    "crossing after the run": (5.0, 0.1, (6.0, -1.5, 0.0, 0.0, 0.1, 1.0, -math.pi / 2), True),
}


@needs_step
@needs_norm
@pytest.mark.parametrize("name", sorted(RUNS_AND_SETS))
def test_a_free_run_under_a_norm_meets_the_sets_on_their_closed_bounds(name, monkeypatch):
    dg, radius, neighbour, expected = RUNS_AND_SETS[name]
    cfg = CrowdNavConfig(num_agents=2, num_slots=1, norm="right")
    nxt = joint_state(dg, 1.0, radius, neighbour)[None]
    # Clear of contact in every case: only the norm's test can strike the run off.
    plain = Lookahead(cfg.replace(norm="none"), horizon=2.0)
    assert all(free.tolist() == [True] for free in _free(monkeypatch, plain, nxt))
    for free in _free(monkeypatch, Lookahead(cfg, horizon=2.0), nxt):
        assert free.tolist() == [expected]


# -- R_norm over the horizon (agents/_norm_kernel.c) --------------------------------------


def _penalty(monkeypatch, la, js):
    """Lookahead.norm_penalty of ``js`` (B, A), compiled and by numpy."""
    return numpy_only(monkeypatch, lambda: la.norm_penalty(js))


#: Right-handed R_norm of one 0.1 s step (or a 2 s horizon) on the strict bounds of
#: eq. 6-8, and one step inside them: (d_g, neighbour, horizon, action, samples in a set).
STRICT_SETS = {
    # Standing, facing the agent 1 m to its right: the passing set is 1 < p~x < 4 ...
    "passing at p~x = 4": (10.0, (4.0, -1.0, 0.0, 0.0, 0.3, 1.0, math.pi), None, STAND, 0),
    "passing at p~x = 3.99": (10.0, (3.99, -1.0, 0.0, 0.0, 0.3, 1.0, math.pi), None, STAND, 1),
    "passing at p~x = 1": (10.0, (1.0, -1.0, 0.0, 0.0, 0.3, 1.0, math.pi), None, STAND, 0),
    "passing at p~x = 1.01": (10.0, (1.01, -1.0, 0.0, 0.0, 0.3, 1.0, math.pi), None, STAND, 1),
    # ... while the agent is farther than 3 m from its goal.
    "passing at d_g = 3": (3.0, (2.0, -1.0, 0.0, 0.0, 0.3, 1.0, math.pi), None, STAND, 0),
    "passing at d_g = 3.01": (3.01, (2.0, -1.0, 0.0, 0.0, 0.3, 1.0, math.pi), None, STAND, 1),
    # Walking ahead at 0.5 m/s, 0.5 m to the left, the agent straight on at 1 m/s: p~x
    # is 3.5 - 0.5 t, in the overtaking set's p~x < 3 after t = 1 s exactly: the samples
    # 1.1 ... 2.0 s of the twenty.
    "overtaking from p~x = 3": (10.0, (3.5, 0.5, 0.5, 0.0, 0.3, 1.0, 0.0), 2.0, STRAIGHT, 10),
    # Crossing straight across the agent's way 1 m ahead, heading right (phi~ - psi =
    # -pi / 2), standing agent: no relative rotation (v~x - v_x = 0), no crossing; with
    # a rotation's sign (v~x = -0.3 m/s), one.
    "crossing without rotation": (
        10.0, (1.0, 0.5, 0.0, -1.0, 0.3, 1.0, -math.pi / 2), None, STAND, 0,
    ),
    "crossing with rotation": (
        10.0, (1.0, 0.5, -0.3, -1.0, 0.3, 1.0, -math.pi / 2), None, STAND, 1,
    ),
}  # fmt: skip


@needs_norm
@pytest.mark.parametrize("name", sorted(STRICT_SETS))
def test_r_norm_keeps_the_strict_bounds_of_the_penalty_sets(name, monkeypatch):
    dg, neighbour, horizon, action, samples = STRICT_SETS[name]
    cfg = CrowdNavConfig(num_agents=2, num_slots=1, norm="right")
    la = Lookahead(cfg) if horizon is None else Lookahead(cfg, horizon=horizon)
    js = joint_state(dg, 1.0, 0.3, neighbour)[None]
    expected = samples * norm_charge(cfg, cfg.dt)
    for penalty in _penalty(monkeypatch, la, js):
        assert penalty[0, action] == pytest.approx(expected, rel=1e-12, abs=0.0)


#: A crowd query's four slots but for one real neighbour; the others virtual, far off.
VIRTUAL = (0.0, -20.0, 0.0, 0.0, 0.3, 0.0)


@needs_norm
@pytest.mark.parametrize("fast", ["agent", "neighbour"])
def test_r_norm_of_a_crowd_query_does_not_depend_on_its_batch(fast, monkeypatch):
    """Four slots, so that a query drops the slots beyond reach of a set over the 2 s
    horizon: NORM_REACH plus what the batch's fastest agent and fastest neighbour cover.
    The batch's second state has a real neighbour facing its agent 1.5 m to the right:
    standing 6 m ahead while the agent walks straight on at 1.5 m/s (``fast="agent"``),
    or 8 m ahead walking at it at 3 m/s while the agent stands; either way in the passing
    set (1 < p~x < 4) from t = 4/3 s, seven of the twenty samples: -0.35. The batch's
    first state, alone, would have that slot dropped: its agent walks at 0.2 m/s, with
    nobody around."""
    cfg = CrowdNavConfig(num_agents=5, num_slots=4, norm="right")
    la = Lookahead(cfg, horizon=2.0)
    first = joint_state(10.0, 0.2, 0.3, *[VIRTUAL] * 4)
    if fast == "agent":
        neighbour, v_pref, action = (6.0, -1.5, 0.0, 0.0, 0.3, 1.0, math.pi), 1.5, STRAIGHT
    else:
        neighbour, v_pref, action = (8.0, -1.5, -3.0, 0.0, 0.3, 1.0, math.pi), 1.0, STAND
    second = joint_state(10.0, v_pref, 0.3, neighbour, *[VIRTUAL] * 3)
    js = np.stack([first, second])
    expected = 7 * norm_charge(cfg, cfg.dt)
    for penalty in _penalty(monkeypatch, la, js):
        assert penalty[1, action] == pytest.approx(expected, rel=1e-12)
        assert penalty[0, action] == 0.0
    assert la.norm_penalty(js[1:])[0, action] == pytest.approx(expected, rel=1e-12)


@needs_norm
def test_a_norm_window_of_one_interval_charges_its_one_sample(monkeypatch):
    """Standing, a neighbour facing the agent 2 m ahead, 1 m to its right: in the
    passing set at every sample of the 2 s horizon (20 samples, -1.0), of which a
    0.1 s window charges the first alone: -0.05."""
    cfg = CrowdNavConfig(num_agents=2, num_slots=1, norm="right")
    js = joint_state(10.0, 1.0, 0.3, (2.0, -1.0, 0.0, 0.0, 0.3, 1.0, math.pi))[None]
    for window, samples in ((None, 20), (0.1, 1), (0.2, 2)):
        la = Lookahead(cfg, horizon=2.0, norm_window=window)
        expected = samples * norm_charge(cfg, cfg.dt)
        for penalty in _penalty(monkeypatch, la, js):
            assert penalty[0, STAND] == pytest.approx(expected, rel=1e-12)


# -- the differential drive's stopping paths (crowdnav_gym/_vehicle_kernel.c) -------------


@needs_vehicle
def test_a_velocity_of_exactly_the_stop_threshold_is_steered_toward(monkeypatch):
    """At 1 m/s heading 0, held 0.5 s toward a velocity of 1e-9 m/s to the left (the
    least that is not the stop command) the vehicle turns left while it brakes and ends
    to the left of its line; toward 5e-10 m/s, the stop command, it brakes straight
    on, ending on the line 0.4875 m ahead (1 m/s braked at 1 m/s^2 in 0.025 s
    substeps)."""
    lim = DiffDriveLimits()
    car = DiffDriveVehicle((), np.zeros(2), 0.0, 0.3, lim.max_speed, 0.1, 4, limits=lim)
    car.v = 1.0
    vel = np.array([[0.0, 1e-9], [0.0, 5e-10]])
    compiled, numpy = both_paths(monkeypatch, lambda: car.stopping_paths(vel, np.full(2, 0.5)))
    assert same(compiled, numpy)
    assert compiled[0, -1, 1] > 0.1
    assert compiled[1, -1].tolist() == pytest.approx([0.4875, 0.0], abs=1e-12)
