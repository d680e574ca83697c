import numpy as np
import pytest
import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from crowdnav_gym.geometry import (
    disc_entry_fraction,
    min_distance_over_step,
    point_segment_distance,
    segment_meets_box,
    time_to_contact,
    time_within,
    wrap_angle,
)

coord = st.floats(-5, 5, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(coord, coord, coord, coord, st.floats(0.05, 2.0))
def test_min_distance_over_step_matches_dense_sampling(px, py, vx, vy, dt):
    t = np.linspace(0.0, dt, 20001)
    dense = np.hypot(px + vx * t, py + vy * t).min()
    got = min_distance_over_step(np.array(px), np.array(py), np.array(vx), np.array(vy), dt)
    assert got <= dense + 1e-9 and got >= dense - 1e-3 * (abs(vx) + abs(vy)) * dt - 1e-9


@settings(max_examples=200, deadline=None)
@given(coord, coord, coord, coord, st.floats(0.1, 1.0), st.floats(0.1, 3.0))
def test_time_to_contact_matches_dense_sampling(px, py, vx, vy, reach, horizon):
    t = np.linspace(0.0, horizon, 30001)
    dist = np.hypot(px + vx * t, py + vy * t)
    assume(abs(dist.min() - reach) > 1e-6 and abs(dist[0] - reach) > 1e-6)  # not tangent
    got = float(
        time_to_contact(
            np.array(px), np.array(py), np.array(vx), np.array(vy), np.array(reach), horizon
        )
    )
    inside = dist <= reach
    if inside.any():
        assert abs(got - t[inside.argmax()]) <= horizon / 30000 + 1e-6
    else:
        assert got > horizon


def test_point_segment_distance_and_wrap():
    assert point_segment_distance(0.0, 0.0, np.array(2.0), np.array(0.0), 1.0, 1.0) == 1.0
    assert point_segment_distance(0.0, 0.0, np.array(2.0), np.array(0.0), 3.0, 0.0) == 1.0
    a = wrap_angle(np.array([np.pi, -np.pi, 3 * np.pi, 0.5]))
    assert np.all(a >= -np.pi) and np.all(a < np.pi) and np.isclose(a[3], 0.5)


@settings(max_examples=200, deadline=None)
@given(coord, coord, coord, coord, st.floats(0.1, 1.0), st.floats(0.1, 3.0))
def test_time_within_matches_dense_sampling(px, py, vx, vy, reach, horizon):
    t = np.linspace(0.0, horizon, 30001)
    dist = np.hypot(px + vx * t, py + vy * t)
    # Starting on the edge of the reach or grazing it, float64 sampling cannot tell
    # inside from outside (1 - 1e-38 == 1): test_slow_relative_motion covers slow motion.
    assume(abs(dist.min() - reach) > 1e-9 and abs(dist[0] - reach) > 1e-9)
    inside = dist < reach
    got = float(
        time_within(
            np.array(px), np.array(py), np.array(vx), np.array(vy), np.array(reach), horizon
        )
    )
    assert abs(got - inside.mean() * horizon) <= 2 * horizon / 30000 + 1e-6
    assert 0.0 <= got <= horizon


@pytest.mark.parametrize("speed", [1e-3, 1e-7, 1e-9])
def test_slow_relative_motion_keeps_its_times(speed):
    """Closing at ``speed`` m/s from 0.1 s of travel outside the reach: contact at 0.1 s
    and within for the 0.9 s left of a 1 s horizon, however slow (a threshold on the
    relative speed once took anything below 1e-6 m/s for rest: never within)."""
    px = np.array([1.0 + 0.1 * speed, -(1.0 + 0.1 * speed)])
    vx = np.array([-speed, speed])
    zero, reach = np.zeros(2), np.ones(2)
    within = time_within(px, zero, vx, zero, reach, 1.0)
    contact = time_to_contact(px, zero, vx, zero, reach, 1.0)
    np.testing.assert_allclose(within, 0.9, rtol=1e-5)
    np.testing.assert_allclose(contact, 0.1, rtol=1e-5)
    # Moving away from inside: within until it leaves, 0.1 s; no contact to come.
    out = time_within(1.0 - 0.1 * speed, 0.0, np.array(speed), 0.0, 1.0, 1.0)
    np.testing.assert_allclose(out, 0.1, rtol=1e-5)
    # At rest: inside for the whole horizon, or never.
    assert time_within(np.array([0.5, 1.5]), zero, zero, zero, reach, 1.0).tolist() == [1.0, 0.0]


@settings(max_examples=200, deadline=None)
@given(coord, coord, coord, coord, st.floats(0.05, 1.0))
def test_disc_entry_fraction_matches_dense_sampling(dx, dy, gx, gy, radius):
    f = np.linspace(0.0, 1.0, 20001)
    dist = np.hypot(f * dx - gx, f * dy - gy)
    assume(abs(dist.min() - radius) > 1e-4 and abs(dist[0] - radius) > 1e-6)  # not tangent
    got = float(disc_entry_fraction(0.0, 0.0, np.array(dx), np.array(dy), np.array(gx), gy, radius))
    inside = dist <= radius
    if inside.any():
        assert abs(got - f[inside.argmax()]) <= 1e-4
    else:  # never within: the nearest point, as segment_fraction gives it
        assert abs(got - f[dist.argmin()]) <= 1e-4 + 1e-3 / max(np.hypot(dx, dy), 1e-3)


def test_clip_takes_an_upper_bound_per_element_for_numpy_and_torch():
    import torch

    from crowdnav_gym.geometry import clip

    x = np.array([[-1.0, 0.5, 3.0], [2.0, -0.2, 0.9]])
    hi = np.array([[1.0], [0.5]])  # one bound per row, broadcast
    want = np.array([[0.0, 0.5, 1.0], [0.5, 0.0, 0.5]])
    assert np.array_equal(clip(x, 0.0, hi), want)
    assert np.array_equal(clip(torch.as_tensor(x), 0.0, torch.as_tensor(hi)).numpy(), want)
    assert np.array_equal(
        clip(torch.as_tensor(x), None, torch.as_tensor(hi)).numpy(), np.minimum(x, hi)
    )
    assert np.array_equal(clip(torch.as_tensor(x), 0.0, 1.0).numpy(), np.clip(x, 0.0, 1.0))


@settings(max_examples=300, deadline=None)
@given(coord, coord, coord, coord, st.floats(0.0, 4.0))
def test_segment_meets_box_matches_dense_sampling(px, py, vx, vy, duration):
    box = ((1.0, 4.0), (-2.0, 0.0))
    t = np.linspace(0.0, duration, 20001)
    x, y = px + vx * t, py + vy * t
    inside = (x >= 1.0) & (x <= 4.0) & (y >= -2.0) & (y <= 0.0)
    # Deep inside somewhere, or everywhere at least 1e-3 m outside: not a graze.
    depth = np.minimum.reduce([x - 1.0, 4.0 - x, y + 2.0, -y])
    assume(depth.max() > 1e-3 or depth.max() < -1e-3)
    got = segment_meets_box(*map(np.array, (px, py, vx, vy)), duration, *box)
    assert bool(got) == bool(inside.any())
    got_t = segment_meets_box(*map(torch.tensor, (px, py, vx, vy, duration)), *box)
    assert bool(got_t) == bool(inside.any())


def test_segment_meets_box_at_rest_along_an_axis():
    box = ((1.0, 4.0), (-2.0, 0.0))
    args = np.array([0.0, -1.0, 1.0, 0.0])  # moving along x at y = -1, inside the y-band
    assert segment_meets_box(*args, 2.0, *box)
    assert not segment_meets_box(*args, 0.5, *box)  # stops short of x = 1
    assert not segment_meets_box(*np.array([0.0, 0.5, 1.0, 0.0]), 10.0, *box)  # y beside
    assert segment_meets_box(*np.array([2.0, -1.0, 0.0, 0.0]), 0.0, *box)  # at rest inside
    assert not segment_meets_box(*np.array([5.0, -1.0, 0.0, 0.0]), 9.0, *box)  # at rest out
