"""The differential-drive vehicle: limits, walls, controller, env integration."""

import math
import shutil
import sysconfig
from functools import partial

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crowdnav_gym import CrowdNavConfig, CrowdNavEnv, maps
from crowdnav_gym import vehicle as vehicle_module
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


# -- the compiled stopping paths (crowdnav_gym/_vehicle_kernel.c) ------------------------
needs_kernel = pytest.mark.skipif(
    vehicle_module._vehicle_kernel is None,
    reason="crowdnav_gym._vehicle_kernel is not built (no C compiler at install)",
)


def numpy_rounds_as_libm() -> bool:
    """Whether numpy's float64 cos, sin and arctan2 return libm's results here, as the
    kernel (which calls libm) needs to match the numpy path bit for bit. With AVX-512,
    numpy may take its own SIMD versions, which can differ in the last bit."""
    x = np.random.default_rng(0).uniform(-10.0, 10.0, 4096)
    y = np.roll(x, 1)
    return (
        np.array_equal(np.cos(x), [math.cos(v) for v in x])
        and np.array_equal(np.sin(x), [math.sin(v) for v in x])
        and np.array_equal(np.arctan2(y, x), [math.atan2(b, a) for a, b in zip(x, y, strict=True)])
    )


#: Where numpy's transcendental functions are not libm's, the paths agree to rounding.
EXACT = numpy_rounds_as_libm()


def same(a, b):
    if EXACT:
        return np.array_equal(a, b)
    return a.shape == b.shape and np.allclose(a, b, rtol=0.0, atol=1e-12)


def both_paths(monkeypatch, fn):
    """``fn()`` with the compiled kernel, then with the numpy path (as without it): the
    stopping paths' and paths_clear's both."""
    from crowdnav_gym import raycast

    compiled = fn()
    with monkeypatch.context() as m:
        m.setattr(vehicle_module, "_vehicle_kernel", None)
        m.setattr(raycast, "_vehicle_kernel", None)
        numpy = fn()
    return compiled, numpy


def test_the_install_builds_the_vehicle_kernel_where_a_c_compiler_is_found():
    compiler = (sysconfig.get_config_var("CC") or "cc").split()[0]
    if shutil.which(compiler) is None:
        pytest.skip(f"no C compiler ({compiler}); the numpy path runs instead")
    assert vehicle_module._vehicle_kernel is not None, (
        "pip install -e . should have built crowdnav_gym._vehicle_kernel"
    )


def vehicle_in_state(kind, rng):
    """A vehicle of a random substep count and heading, every other one with limits and
    an env step other than the defaults (not powers of two), brought into state
    ``kind``."""
    lim, dt = LIM, DT
    if rng.random() < 0.5:
        top = rng.uniform(0.5, 1.5)
        lim = DiffDriveLimits(
            top,
            rng.uniform(0.7, 3.0),
            rng.uniform(0.3, 2.5),
            rng.uniform(1.0, 6.0),
            rng.uniform(0.3, 0.7),
            top * rng.uniform(1.0, 1.6),
        )
        dt = float(rng.choice([0.07, 0.25, 0.3]))
    pos, heading = rng.normal(size=2) * 3.0, rng.uniform(-9.0, 9.0)
    car = DiffDriveVehicle(
        (), pos, heading, 0.3, lim.max_speed, dt, int(rng.integers(1, 9)), limits=lim
    )
    half_b = lim.wheel_base / 2
    if kind == "at speed":
        for _ in range(int(rng.integers(8, 20))):
            theta = car.space.angle
            car.advance(1.2 * math.cos(theta), 1.2 * math.sin(theta))
    elif kind == "mid-turn":
        for _ in range(int(rng.integers(1, 6))):
            car.advance(*rng.normal(size=2))
    elif kind == "reversing":  # raw commands drive backward, which the controller never does
        turn = lim.max_wheel_speed / lim.wheel_base  # leaves half the diamond for speed
        for _ in range(int(rng.integers(3, 25))):
            car.command(rng.uniform(-5.0, -0.2), rng.uniform(-1.5, 1.5) * turn)
        assert car.v < 0.0
    elif kind == "diamond edge":  # |v| + |omega| b / 2 = max_wheel_speed exactly
        car.omega = float(rng.uniform(-lim.max_angular_speed, lim.max_angular_speed))
        car.v = float(rng.choice([-1.0, 1.0]) * (lim.max_wheel_speed - abs(car.omega) * half_b))
    return car


def candidates(rng, n):
    """Velocities (m/s) in every direction: zero, below and just above the stop
    threshold, slow, at and beyond top speed; and holds (s) of 0, less than a substep,
    exactly one, one env step, and random ones, different per row."""
    heads = rng.uniform(-math.pi, math.pi, n)
    speed = rng.choice([0.0, 5e-10, 2e-9, 0.05, 0.3, 0.7, 1.2, 1.8], n) * rng.uniform(0.8, 1.0, n)
    speed[:3] = 0.0
    vel = np.stack([np.cos(heads), np.sin(heads)], axis=1) * speed[:, None]
    hold = rng.choice([0.0, 0.004, 0.0125, 0.025, 0.1, 0.35, 1.0, 1.5], n)
    hold = np.where(rng.random(n) < 0.3, rng.uniform(0.0, 1.6, n), hold)
    return vel, hold


STATES = ["rest", "at speed", "mid-turn", "reversing", "diamond edge"]


@needs_kernel
@pytest.mark.parametrize("kind", STATES)
def test_the_kernel_computes_stopping_paths_bit_for_bit_as_numpy(kind, monkeypatch):
    rng = np.random.default_rng(STATES.index(kind))
    for trial in range(40):
        car = vehicle_in_state(kind, rng)
        n = int(rng.choice([1, 2, 7, 46, 60]))
        vel, hold = candidates(rng, n)
        if trial % 10 == 0:
            hold[:] = 0.0  # straight to braking
        elif trial % 10 == 1:
            hold[:] = rng.uniform(0.0, car.h)  # less than one substep for every row
        compiled, numpy = both_paths(monkeypatch, partial(car.stopping_paths, vel, hold))
        assert compiled.shape == numpy.shape
        assert same(compiled, numpy), (kind, trial, np.abs(compiled - numpy).max())


@needs_kernel
def test_the_action_mask_is_the_same_with_the_kernel_over_a_pillars_episode(monkeypatch):
    env = CrowdNavEnv(num_agents=4, scenario="pillars", vehicle="diff_drive")
    env.reset(seed=3)
    base = env.unwrapped
    calls = []
    compiled_paths = DiffDriveVehicle._stopping_paths_compiled
    monkeypatch.setattr(
        DiffDriveVehicle,
        "_stopping_paths_compiled",
        lambda self, *args: calls.append(1) or compiled_paths(self, *args),
    )
    rng = np.random.default_rng(0)
    masked = 0
    for step in range(120):
        compiled, numpy = both_paths(monkeypatch, base.action_mask)
        # Where numpy's trig is not libm's (AVX-512), a row on the very edge could flip.
        assert np.array_equal(compiled, numpy) or (not EXACT and (compiled != numpy).sum() <= 1)
        masked += not compiled.all()
        # Mostly the fastest allowed action toward the goal, sometimes another allowed one.
        allowed = np.flatnonzero(compiled)
        action = 40 if compiled[40] else int(allowed[-2])
        if rng.random() < 0.3:
            action = int(rng.choice(allowed))
        _, _, term, trunc, _ = env.step(action)
        if term or trunc:
            env.reset(seed=100 + step)
    assert calls and masked > 10  # the kernel ran, and the walls ruled actions out


@pytest.mark.parametrize(
    ("vel", "hold", "match"),
    [
        (np.ones((2, 3)), np.ones(2), r"velocities of shape \(2, 3\)"),
        (np.ones(4), np.ones(2), r"velocities of shape \(4,\)"),
        (np.full((2, 2), np.nan), np.ones(2), "with NaN or inf"),
        (np.ones((3, 2)), np.ones(2), r"hold of shape \(2,\) .* for 3 velocities"),
        (np.ones((2, 2)), np.array([1.0, -1.0]), r"hold .*allowed: \(2,\) finite times >= 0"),
        (np.ones((2, 2)), np.array([np.inf, 1.0]), "finite times"),
    ],
)
def test_stopping_paths_refuse_bad_input_by_name(vel, hold, match):
    with pytest.raises(ValueError, match=match):
        vehicle().stopping_paths(vel, hold)


def test_stopping_paths_start_where_the_body_is_after_bare_commands():
    car = vehicle()
    for _ in range(40):
        car.command(1.0, 0.3)  # pos is synced by advance() only
    paths = car.stopping_paths(np.zeros((1, 2)), np.zeros(1))
    assert np.array_equal(paths[0, 0], car.space.position)
    wall = maps.edges(
        (maps.segment((car.space.position[0] + 0.5, -9), (car.space.position[0] + 0.5, 9)),)
    )
    assert not car.surely_clear(np.array([1.0]), np.array([1.0]), wall)[0]


def test_the_kernel_refuses_dimensions_whose_buffers_would_overflow():
    if vehicle_module._vehicle_kernel is None:
        pytest.skip("crowdnav_gym._vehicle_kernel is not built (no C compiler at install)")
    k, four = vehicle_module._vehicle_kernel, np.zeros(4)
    with pytest.raises(ValueError, match="inconsistent shape"):
        k.clear(four, four, bytearray(2), (2, 2**62, 1), 0.3)
    with pytest.raises(ValueError, match="inconsistent shape"):
        k.brake(np.zeros(10), four, (2, 2**62, 0, 1), (0.025, 0.025, 0.1))
