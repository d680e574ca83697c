"""The differential-drive vehicle: limits, walls, controller, env integration."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crowdnav_gym import CrowdNavConfig, CrowdNavEnv, maps
from crowdnav_gym.scenarios import Case
from crowdnav_gym.vehicle import (
    DiffDriveLimits,
    DiffDriveVehicle,
    HolonomicVehicle,
    accelerate,
    accelerate_all,
    make_vehicle,
    track_velocities,
    track_velocity,
)

LIM = DiffDriveLimits()  # the config defaults: 1.2 m/s, 2 rad/s, 1 m/s^2, 4 rad/s^2
DT = 0.1
TOL = 1e-9


def vehicle(polygons=(), pos=(0.0, 0.0), heading=0.0, radius=0.3, substeps=4):
    args = (polygons, np.array(pos), heading, radius, LIM.max_speed, DT, substeps)
    return DiffDriveVehicle(*args, limits=LIM)


def check_limits(states, h):
    v = np.array([s[0] for s in states])
    w = np.array([s[1] for s in states])
    assert np.all(np.abs(v) <= LIM.max_speed + TOL)
    assert np.all(np.abs(w) <= LIM.max_angular_speed + TOL)
    assert np.all(np.abs(v) + np.abs(w) * LIM.wheel_base / 2 <= LIM.max_wheel_speed + TOL)
    assert np.all(np.abs(np.diff(v)) <= LIM.max_accel * h + TOL)
    assert np.all(np.abs(np.diff(w)) <= LIM.max_angular_accel * h + TOL)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-5.0, 5.0), st.floats(-10.0, 10.0)), min_size=1, max_size=60))
def test_raw_commands_never_exceed_the_limits(commands):
    car = vehicle()
    states = [(0.0, 0.0)]
    poses = [(*car.space.position, car.space.angle)]
    for v_cmd, w_cmd in commands:
        car.command(v_cmd, w_cmd)
        states.append((car.v, car.omega))
        poses.append((*car.space.position, car.space.angle))
    check_limits(states, car.h)
    # The body itself moves no faster than the limits allow (positions, not just state).
    p = np.array(poses)
    step = np.hypot(*np.diff(p[:, :2], axis=0).T) / car.h
    assert np.all(step <= LIM.max_speed + 1e-6)
    assert np.all(np.abs(np.diff(p[:, 2])) / car.h <= LIM.max_angular_speed + 1e-6)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)), min_size=2, max_size=40))
def test_velocity_actions_through_the_controller_stay_within_the_limits(targets):
    car = vehicle()
    vel, head = [], []
    for ux, uy in targets:
        car.advance(ux, uy)
        head.append(car.heading)
        vel.append(car.v)
    v = np.array(vel)
    assert np.all(v >= -TOL) and np.all(v <= LIM.max_speed + TOL)
    assert np.all(np.abs(np.diff(v)) <= LIM.max_accel * DT + TOL)  # per step of 0.1 s
    turn = np.abs((np.diff(head) + math.pi) % (2 * math.pi) - math.pi)
    assert np.all(turn <= LIM.max_angular_speed * DT + 1e-9)


def test_controller_turns_toward_the_command_and_slows_with_the_heading_error():
    v, w = track_velocity(1.0, 0.0, 0.0, LIM, DT)
    assert v == pytest.approx(1.0) and w == 0.0
    v, w = track_velocity(0.0, 1.0, 0.0, LIM, DT)  # 90 deg to the left: turn on the spot
    assert v == pytest.approx(0.0, abs=1e-12) and w == pytest.approx(LIM.max_angular_speed)
    v, w = track_velocity(math.cos(-0.5), math.sin(-0.5), 0.0, LIM, DT)
    assert w < 0 and 0 < v < math.cos(0.5) + 1e-12
    assert track_velocity(0.0, 0.0, 1.0, LIM, DT) == (0.0, 0.0)


def test_vehicle_reaches_a_commanded_heading_without_overshoot():
    car = vehicle()
    errors = []
    for _ in range(30):
        car.advance(0.0, 1.0)
        errors.append(math.pi / 2 - car.heading)
    assert abs(errors[-1]) < 1e-3
    assert min(errors) > -0.02  # at most about a degree past the target


@pytest.mark.parametrize("offset", [0.0, 0.05, 0.11, 0.37])
@pytest.mark.parametrize("kind", ["diff_drive", "holonomic"])
def test_cannot_pass_through_a_thin_wall_at_top_speed(kind, offset):
    wall = (maps.segment((1.0 + offset, -5.0), (1.0 + offset, 5.0)),)
    cfg = CrowdNavConfig(vehicle=kind, physics_substeps=1)  # substeps raised automatically
    car = make_vehicle(cfg, wall, np.zeros(2), 0.0, 0.05, 1.8)
    if isinstance(car, DiffDriveVehicle):
        car.v = LIM.max_speed  # already at top speed
    hit = False
    for _ in range(40):
        hit = car.advance(1.8, 0.0)  # the world caps speeds at v_pref (1.8 m/s here)
        assert car.pos[0] < 1.0 + offset  # the centre never gets past the wall
        if hit:
            break
    assert hit


def test_holonomic_vehicle_moves_at_the_command():
    car = HolonomicVehicle((), np.zeros(2), 0.0, 0.3, 1.0, DT, 4)
    assert not car.advance(0.6, -0.8)
    assert np.allclose(car.pos, [0.06, -0.08]) and car.heading == pytest.approx(-0.9273, 1e-3)


def test_env_reports_a_wall_collision():
    case = Case([[0.0, 0.0]], [[5.0, 0.0]], [0.3], [1.2], obstacles=(maps.box(2.0, 0, 0.4, 4),))
    for vehicle_kind in ("diff_drive", "holonomic"):
        env = CrowdNavEnv(num_agents=1, vehicle=vehicle_kind, use_subgoals=False, case=case)
        env.reset(seed=0)
        for _ in range(100):
            _, r, term, trunc, info = env.step(40)  # full speed at the goal, ignoring the mask
            if term or trunc:
                break
        assert term and info["event"] == "collision" and r == pytest.approx(-0.25)
        assert env.unwrapped.world.collided[0]
        assert env.unwrapped.world.pos[0, 0] < 1.8  # stopped at the wall's face - radius


def test_diff_drive_env_caps_v_pref_and_reaches_the_goal():
    case = Case([[0.0, 0.0]], [[0.0, 6.0]], [0.3], [1.8])
    env = CrowdNavEnv(num_agents=1, vehicle="diff_drive", case=case)
    obs, info = env.reset(seed=0)
    assert env.unwrapped.world.v_pref[0] == pytest.approx(1.2)
    assert obs[1] == pytest.approx(1.2)
    speeds = []
    for _ in range(200):
        obs, _, term, trunc, info = env.step(40)
        speeds.append(np.hypot(*info["velocities"][0]))
        if term or trunc:
            break
    assert info["event"] == "goal"
    assert max(speeds) <= 1.2 + 1e-9
    assert np.all(np.diff(speeds[:-1]) <= 1.0 * 0.1 + 1e-9)  # accelerates at most 1 m/s^2
    traj = env.unwrapped.trajectory()
    assert traj.case.v_pref[0] == pytest.approx(1.2)


def test_diff_drive_config_is_validated():
    with pytest.raises(ValueError, match="max_wheel_speed"):
        CrowdNavConfig(vehicle="diff_drive", max_wheel_speed=1.0)  # below max_linear_speed
    with pytest.raises(ValueError, match="max_angular_speed"):
        CrowdNavConfig(max_angular_speed=0.0)
    with pytest.raises(ValueError, match="physics_substeps"):
        CrowdNavConfig(physics_substeps=0)
    with pytest.raises(ValueError, match="obstacles"):
        CrowdNavConfig(obstacles=[[(0.0, 0.0)]])
    with pytest.raises(ValueError, match="obstacles"):
        CrowdNavConfig(obstacles=[[(0.0, 0.0), (float("nan"), 1.0)]])
    cfg = CrowdNavConfig(obstacles=[[[0, 0], [1, 0]]])
    assert cfg.obstacles == (((0.0, 0.0), (1.0, 0.0)),)
    assert CrowdNavConfig.from_kwargs(**cfg.to_dict()) == cfg


# -- the action mask's rollouts ---------------------------------------------------------
def test_the_array_controller_is_the_scalar_one_element_by_element():
    rng = np.random.default_rng(0)
    n = 400
    ux, uy = rng.normal(size=(2, n)) * rng.choice([0.0, 0.3, 2.0], size=(2, n))
    theta = rng.uniform(-7.0, 7.0, n)
    v_cmd, w_cmd = track_velocities(ux, uy, theta, LIM, DT, 0.025)
    for i in range(n):
        assert (v_cmd[i], w_cmd[i]) == pytest.approx(
            track_velocity(ux[i], uy[i], theta[i], LIM, DT, 0.025), abs=1e-12
        )
    # States across the wheel diamond's edge, so both of accelerate's cut-backs are used.
    half_b = LIM.wheel_base / 2
    w = rng.uniform(-2.0, 2.0, n)
    v = rng.choice([-1.0, 1.0], n) * (LIM.max_wheel_speed - np.abs(w) * half_b) * 0.98
    vc, wc = rng.uniform(-1.3, 1.3, n), rng.uniform(-2.5, 2.5, n)
    outward = slice(0, n // 2)  # commands that push across the diamond's edge
    vc[outward] = np.sign(v[outward]) * rng.uniform(1.0, 1.3, n // 2)
    wc[outward] = np.sign(w[outward]) * rng.uniform(1.5, 2.5, n // 2)
    v_new, w_new = accelerate_all(v, w, vc, wc, 0.05, LIM)
    cut = 0
    for i in range(n):
        want = accelerate(v[i], w[i], vc[i], wc[i], 0.05, LIM)
        assert (v_new[i], w_new[i]) == pytest.approx(want, abs=1e-12)
        free_v = v[i] + min(max(vc[i] - v[i], -0.05), 0.05)
        free_w = w[i] + min(max(wc[i] - w[i], -0.2), 0.2)
        cut += abs(free_v) + abs(free_w) * half_b > LIM.max_wheel_speed
    assert cut > 20


def drive_and_record(car, ux, uy, hold_steps):
    """The vehicle's own substeps: steering toward (ux, uy) for hold_steps, then braking."""
    out = [car.space.position]
    for _ in range(hold_steps):
        car.command(*track_velocity(ux, uy, car.space.angle, LIM, DT, car.h))
        out.append(car.space.position)
    while car.v != 0.0:
        car.command(0.0, 0.0)
        out.append(car.space.position)
    return np.array(out)


@pytest.mark.parametrize("history", [[], [(1.0, 0.0)] * 12, [(0.0, 1.0), (-1.0, 0.2)] * 4])
def test_stopping_paths_are_the_vehicles_own_substeps(history):
    """From rest, at speed and mid-turn: each row steers for its own hold (including less
    than a step and none), then brakes to a halt, exactly as the vehicle does."""
    rng = np.random.default_rng(len(history))
    vel = np.vstack([rng.normal(size=(6, 2)), [[0.0, 0.0]]])
    hold = np.array([1.0, 0.1, 0.35, 0.0, 1.0, 0.5, 1.0])
    car = vehicle()
    for u in history:
        car.advance(*u)
    paths = car.stopping_paths(vel, hold)
    assert paths.shape[0] == len(vel)
    for i in range(len(vel)):
        twin = vehicle()
        for u in history:
            twin.advance(*u)
        want = drive_and_record(twin, *vel[i], round(hold[i] / twin.h))
        got = paths[i]
        assert np.abs(got[: len(want)] - want).max() < 1e-12
        # Rows that halted sooner stay where they halted.
        assert np.abs(got[len(want) :] - want[-1]).max(initial=0.0) < 1e-12


def test_surely_clear_rows_are_clear():
    wall = maps.edges((maps.segment((1.8, -3.0), (1.8, 3.0)),))
    car = vehicle()  # at rest, 1.5 m from the wall
    speed = np.linspace(0.0, 1.2, 25)
    hold = np.full(25, 1.0)
    vel = np.stack([speed, np.zeros(25)], axis=1)
    sure = car.surely_clear(speed, hold, wall)
    reach = car.stopping_paths(vel, hold)[:, :, 0].max(axis=1) + 0.3
    assert np.all(reach[sure] < 1.8) and sure.any() and not sure.all()
