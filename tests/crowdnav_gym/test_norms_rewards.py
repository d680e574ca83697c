import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.norms import (
    GOAL_MARGIN,
    SIDES,
    in_norm_set,
    mirror,
    straight_run_meets_sets,
    violations,
    violations_of,
)
from crowdnav_gym.rewards import collision_reward, norm_reward


def ego(d_g=6.0, vx=1.0, vy=0.0, psi=0.0):
    return np.array([d_g, 1.0, vx, vy, psi, 0.3])


def other(px, py, vx=-1.0, vy=0.0, phi=math.pi, d_a=None, bon=1.0):
    d_a = math.hypot(px, py) if d_a is None else d_a
    return np.array([px, py, vx, vy, 0.3, d_a, phi, bon])


# One configuration inside each right-handed set, and one just outside on each bound.
PASSING_IN = other(2.5, -1.0)
OVERTAKE_IN = other(1.5, 0.5, vx=0.5, phi=0.0)
CROSS_IN = other(1.0, 1.0, vx=0.0, vy=-1.0, phi=-math.pi / 2)


def hits(e, o, norm="right"):
    return {k: bool(v) for k, v in violations(e, o, norm).items()}


def test_each_region_fires_inside():
    assert hits(ego(), PASSING_IN) == {"passing": True, "overtaking": False, "crossing": False}
    assert hits(ego(), OVERTAKE_IN)["overtaking"]
    assert hits(ego(), CROSS_IN)["crossing"]


@pytest.mark.parametrize(
    ("e", "o", "kind"),
    [
        (ego(d_g=2.99), PASSING_IN, "passing"),
        (ego(), other(0.99, -1.0), "passing"),
        (ego(), other(4.01, -1.0), "passing"),
        (ego(), other(2.5, 0.01), "passing"),
        (ego(), other(2.5, -2.01), "passing"),
        (ego(), other(2.5, -1.0, phi=3 * math.pi / 4 - 0.01), "passing"),
        (ego(), other(2.5, -1.0, bon=0.0), "passing"),
        (ego(), other(-0.01, 0.5, vx=0.5, phi=0.0), "overtaking"),
        (ego(), other(3.01, 0.5, vx=0.5, phi=0.0), "overtaking"),
        (ego(), other(1.5, -0.01, vx=0.5, phi=0.0), "overtaking"),
        (ego(), other(1.5, 1.01, vx=0.5, phi=0.0), "overtaking"),
        (ego(), other(1.5, 0.5, vx=1.01, phi=0.0), "overtaking"),  # not faster
        (ego(), other(1.5, 0.5, vx=0.5, phi=math.pi / 4 + 0.01), "overtaking"),
        (ego(), other(1.0, 1.0, vx=0.0, vy=-1.0, phi=-math.pi / 2, d_a=2.01), "crossing"),
        (ego(), other(1.0, 1.0, vx=0.0, vy=-1.0, phi=-math.pi / 4 + 0.01), "crossing"),
        (ego(), other(1.0, 1.0, vx=0.0, vy=-1.0, phi=-3 * math.pi / 4 - 0.01), "crossing"),
        (ego(vx=-1.0), other(1.0, 1.0, vx=0.0, vy=-1.0, phi=-math.pi / 2), "crossing"),
    ],
)
def test_region_does_not_fire_just_outside(e, o, kind):
    assert not hits(e, o)[kind]


def test_agent_crossing_from_the_right_is_penalised_by_the_left_norm_only():
    from_right = other(1.0, -1.0, vx=0.0, vy=1.0, phi=math.pi / 2)
    assert hits(ego(), from_right, "left")["crossing"]
    assert not hits(ego(), from_right, "right")["crossing"]


finite = st.floats(-5, 5, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.lists(finite, min_size=14, max_size=14), st.booleans())
def test_left_is_the_mirror_image_of_right(vals, bon):
    e = np.array([abs(vals[0]) + 3.0, 1.0, vals[2], vals[3], vals[4] / 2, 0.3])
    o = np.array([*vals[6:12], vals[12] / 2, float(bon)])
    left = violations(e, o, "left")
    right_of_mirror = violations(*mirror(e, o), "right")
    assert {k: bool(v) for k, v in left.items()} == {k: bool(v) for k, v in right_of_mirror.items()}
    # and the mirror of the mirror is the identity
    e2, o2 = mirror(*mirror(e, o))
    assert np.allclose(e2, e) and np.allclose(o2, o)


def test_norm_none_never_penalises():
    assert not in_norm_set(ego(), PASSING_IN, "none")
    assert norm_reward(ego(), PASSING_IN, CrowdNavConfig(norm="none")) == 0.0
    assert norm_reward(ego(), PASSING_IN, CrowdNavConfig(norm="right", norm_penalty=-0.3)) == -0.3


def test_norms_work_batched_in_torch_too():
    torch = pytest.importorskip("torch")
    e = torch.tensor(np.stack([ego(), ego()]))
    o = torch.tensor(np.stack([PASSING_IN, other(2.5, 1.0)]))
    assert in_norm_set(e, o, "right").tolist() == [True, False]
    assert in_norm_set(e, o, "left").tolist() == [False, True]


@pytest.mark.parametrize(
    ("gap", "reached", "expected"),
    [
        (-0.001, False, -0.25),
        (-0.5, True, -0.25),  # a collision outweighs arrival
        (0.0, False, -0.1),
        (0.1, False, -0.15),
        (0.1999, False, -0.1 - 0.1999 / 2),
        (0.2, False, 0.0),
        (5.0, False, 0.0),
        (np.inf, False, 0.0),
        (np.inf, True, 1.0),
        (0.1, True, 1.0),
    ],
)
def test_literal_collision_reward_at_the_boundaries(gap, reached, expected):
    cfg = CrowdNavConfig(proximity_penalty="literal")
    r = collision_reward(np.array([gap]), np.array([reached]), cfg)
    assert r[0] == pytest.approx(expected)


@pytest.mark.parametrize(
    ("gap", "reached", "expected"),
    [
        (-0.001, False, -0.25),
        (0.0, False, -0.2),
        (0.1, False, -0.15),
        (0.1999, False, -0.1 - 0.0001 / 2),
        (0.2, False, 0.0),
        (np.inf, True, 1.0),
    ],
)
def test_monotone_collision_reward_at_the_boundaries(gap, reached, expected):
    r = collision_reward(np.array([gap]), np.array([reached]), CrowdNavConfig())
    assert r[0] == pytest.approx(expected)


def test_monotone_proximity_penalty_grows_as_the_gap_shrinks():
    gaps = np.linspace(0.0, 0.1999, 200)
    for mode, sign in (("monotone", 1.0), ("literal", -1.0)):
        cfg = CrowdNavConfig(proximity_penalty=mode)
        r = collision_reward(gaps, np.zeros(200, dtype=bool), cfg)
        # monotone: wider gaps pay less; literal (as printed): wider gaps pay more
        assert np.all(sign * np.diff(r) > 0)
        assert np.all(r > cfg.reward_collision)
    with pytest.raises(ValueError, match="proximity_penalty"):
        CrowdNavConfig(proximity_penalty="linear")


def _run_violations(dg, vp, nb, side, dt=0.005):
    """Whether sampling the straight run every ``dt`` finds the neighbour ``nb`` =
    (px, py, vx, vy, phi) in a penalty set while farther than 3 m from the goal."""
    px, py, vx, vy, phi = nb
    t = np.arange(0.0, max(dg - GOAL_MARGIN, 0.0) / vp, dt)
    rx, ry = px + (vx - vp) * t, py + vy * t
    sets = violations_of(
        dg - vp * t, vp, 0.0, rx, ry, vx, vy, np.hypot(rx, ry), phi + 0 * t, 1.0 + 0 * t, side
    )
    return bool((sets["passing"] | sets["overtaking"] | sets["crossing"]).any())


def test_a_straight_run_said_to_miss_every_set_misses_them_along_the_way():
    # The free-run test of the lookahead: it may err only towards meeting a set. On
    # random neighbours within reach, each run it clears is sampled every 5 ms and
    # found in no set; and of the runs it does not clear, nearly all do meet one.
    rng = np.random.default_rng(7)
    n = 3000
    dg, vp = rng.uniform(2.0, 10.0, n), rng.uniform(0.3, 1.8, n)
    nbs = np.stack(
        [
            rng.uniform(-3.0, 8.0, n),
            rng.uniform(-4.0, 4.0, n),
            rng.uniform(-1.8, 1.8, n),
            rng.uniform(-1.8, 1.8, n),
            rng.uniform(-math.pi, math.pi, n),
        ],
        axis=1,
    )
    for side in SIDES.values():
        meets = straight_run_meets_sets(dg, vp, *nbs[:, :4].T, nbs[:, 4], np.ones(n), side)
        found = np.array([_run_violations(dg[i], vp[i], nbs[i], side) for i in range(n)])
        assert not (found & ~meets).any()
        assert meets.sum() > 150 and (~meets).sum() > 150
        assert found[meets].mean() > 0.97


@pytest.mark.parametrize(
    ("py", "right", "left"),
    [(-1.5, True, False), (1.5, False, True), (3.0, False, False)],
)
def test_a_straight_run_meets_a_head_on_walker_only_on_the_wrong_side(py, right, left):
    # Walking head-on 1.5 m to the agent's right is the right-handed passing set on the
    # way (1 < p~x < 4, -2 < p~y < 0); on its left the left-handed one; 3 m beside, none.
    args = (np.array([6.0]), np.array([1.0]), np.array([5.0]), np.array([py]))
    walker = (np.array([-1.0]), np.array([0.0]), np.array([math.pi]), np.array([1.0]))
    assert bool(straight_run_meets_sets(*args, *walker, SIDES["right"])[0]) == right
    assert bool(straight_run_meets_sets(*args, *walker, SIDES["left"])[0]) == left
    near_goal = (np.array([2.9]), *args[1:])
    assert not straight_run_meets_sets(*near_goal, *walker, SIDES["right"])[0]
    virtual = (*walker[:3], np.array([0.0]))
    assert not straight_run_meets_sets(*args, *virtual, SIDES["right"])[0]


def test_straight_run_meets_sets_in_torch_as_in_numpy():
    import torch

    rng = np.random.default_rng(3)
    cols = [rng.uniform(3.5, 9.0, 500), rng.uniform(0.3, 1.8, 500)]
    cols += [rng.uniform(-3, 6, 500), rng.uniform(-3, 3, 500)]
    cols += [rng.uniform(-1.5, 1.5, 500), rng.uniform(-1.5, 1.5, 500)]
    cols += [rng.uniform(-3.1, 3.1, 500), np.ones(500)]
    for side in SIDES.values():
        want = straight_run_meets_sets(*cols, side)
        got = straight_run_meets_sets(*map(torch.as_tensor, cols), side)
        assert np.array_equal(want, got.numpy())


def _crossing_pair(speed_a, angle, speed_b=1.0):
    """A at the origin heading along +x (its goal ahead); B 1 m ahead and 1 m to A's
    left, heading at ``angle`` (rad, negative: across A's way from left to right), its
    goal ahead of it. Each agent's block of the other, each in its own goal frame."""
    c, s = math.cos(angle), math.sin(angle)
    vb = (speed_b * c, speed_b * s)
    a_sees = other(1.0, 1.0, vx=vb[0], vy=vb[1], phi=angle)
    # B's frame: x along its heading; A relative to B, and A's velocity, rotated.
    rx, ry = -1.0, -1.0
    px, py = c * rx + s * ry, -s * rx + c * ry
    vx, vy = c * speed_a, -s * speed_a
    b_sees = other(px, py, vx=vx, vy=vy, phi=-angle)
    return (ego(vx=speed_a), a_sees), (ego(vx=speed_b), b_sees)


def test_a_close_right_angle_crossing_is_in_a_set_of_each_side_at_once():
    # Whoever goes first: the agent the other comes at from its left is in the
    # right-handed crossing set, the other in the left-handed one, so the norm
    # preference of such a crossing is one trajectory each way.
    for speed_a in (0.2, 1.0, 1.5):
        (ea, oa), (eb, ob) = _crossing_pair(speed_a, -math.pi / 2)
        assert hits(ea, oa, "right")["crossing"] and not hits(ea, oa, "left")["crossing"]
        assert hits(eb, ob, "left")["crossing"] and not hits(eb, ob, "right")["crossing"]


def test_at_an_acute_crossing_the_slower_agent_from_the_right_is_in_no_set():
    # Crossing at 60 degrees, A is in the right-handed set only while faster than B's
    # speed along A's way (1 m/s x cos 60 = 0.5 m/s); B stays in the left-handed one.
    for speed_a, a_in in ((0.3, False), (0.45, False), (0.7, True), (1.0, True)):
        (ea, oa), (eb, ob) = _crossing_pair(speed_a, -math.pi / 3)
        assert hits(ea, oa, "right")["crossing"] == a_in
        assert hits(eb, ob, "left")["crossing"]
