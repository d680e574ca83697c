import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from crowdnav_gym.joint_state import (
    BON,
    DA,
    DG,
    EGO_DIM,
    OR,
    OTHER_DIM,
    PHI,
    PSI,
    PX,
    PY,
    VX,
    VY,
    joint_states,
    split,
)


def scene(rng, n):
    pos = rng.uniform(-5, 5, (n, 2))
    vel = rng.uniform(-1, 1, (n, 2))
    goal = rng.uniform(-5, 5, (n, 2))
    radius = rng.uniform(0.2, 0.5, n)
    v_pref = rng.uniform(0.3, 1.8, n)
    heading = rng.uniform(-math.pi, math.pi, n)
    return pos, vel, radius, goal, v_pref, heading


def js(pos, vel, radius, goal, v_pref, heading, visible=None, agents=None, k=3):
    n = len(pos)
    visible = np.ones(n, bool) if visible is None else visible
    agents = np.arange(n) if agents is None else agents
    return joint_states(pos, vel, radius, goal, v_pref, heading, visible, agents, k)


def angle_close(a, b):
    return np.allclose(np.angle(np.exp(1j * (a - b))), 0.0, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    n=st.integers(1, 7),
    angle=st.floats(-math.pi, math.pi),
    tx=st.floats(-20, 20),
    ty=st.floats(-20, 20),
)
def test_invariant_to_rotating_and_translating_the_scene(seed, n, angle, tx, ty):
    pos, vel, radius, goal, v_pref, heading = scene(np.random.default_rng(seed), n)
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    t = np.array([tx, ty])
    a = js(pos, vel, radius, goal, v_pref, heading)
    b = js(pos @ rot.T + t, vel @ rot.T, radius, goal @ rot.T + t, v_pref, heading + angle)
    ea, na = split(a)
    eb, nb = split(b)
    for i in (DG, 1, VX, VY, 5):
        assert np.allclose(ea[:, i], eb[:, i], atol=1e-9)
    assert angle_close(ea[:, PSI], eb[:, PSI])
    for i in (PX, PY, 2, 3, OR, DA, BON):
        assert np.allclose(na[..., i], nb[..., i], atol=1e-9)
    assert angle_close(na[..., PHI], nb[..., PHI])


def test_goal_frame_ego_block():
    pos = np.array([[1.0, 1.0], [10.0, 10.0]])
    goal = np.array([[1.0, 4.0], [0.0, 0.0]])  # agent 0's goal straight up (+y)
    vel = np.array([[0.0, 0.5], [0.0, 0.0]])
    out = js(
        pos,
        vel,
        np.array([0.3, 0.4]),
        goal,
        np.array([1.2, 1.0]),
        np.array([math.pi / 2, 0.0]),
        agents=np.array([0]),
        k=1,
    )[0]
    assert np.allclose(out[:EGO_DIM], [3.0, 1.2, 0.5, 0.0, 0.0, 0.3])
    # The neighbour at (+9, +9) world lies at (9, -9) in a frame whose x points up.
    assert np.allclose(out[EGO_DIM + PX], 9.0) and np.allclose(out[EGO_DIM + PY], -9.0)
    assert np.isclose(out[EGO_DIM + DA], math.hypot(9, 9)) and out[EGO_DIM + BON] == 1


def test_neighbours_sorted_nearest_first_and_capped_to_slots():
    pos = np.array([[0.0, 0], [5, 0], [1, 0], [3, 0], [2, 0]])
    n = len(pos)
    out = js(
        pos,
        np.zeros((n, 2)),
        np.full(n, 0.3),
        pos + [[10, 0]],
        np.ones(n),
        np.zeros(n),
        agents=np.array([0]),
        k=3,
    )
    _, nb = split(out)
    assert np.allclose(nb[0, :, PX], [1, 2, 3]) and np.all(nb[0, :, BON] == 1)


def test_virtual_agents_replicate_the_closest_neighbour_with_bon_zero():
    pos = np.array([[0.0, 0], [4, 1], [1, -1]])
    vel = np.array([[0.0, 0], [0.3, 0], [0, 0.7]])
    radius = np.array([0.3, 0.45, 0.25])
    out = js(
        pos,
        vel,
        radius,
        np.array([[5.0, 0], [0, 0], [0, 5]]),
        np.ones(3),
        np.zeros(3),
        agents=np.array([0]),
        k=4,
    )
    _, nb = split(out)
    nb = nb[0]
    assert list(nb[:, BON]) == [1, 1, 0, 0]
    assert np.allclose(nb[0, PX:BON], [1, -1, 0, 0.7, 0.25, math.sqrt(2), math.pi / 2])
    for k in (2, 3):  # virtual slots copy slot 0 except for b_on
        assert np.array_equal(nb[k, :BON], nb[0, :BON])


def test_no_neighbour_at_all_sees_far_virtual_agents():
    pos = np.array([[0.0, 0], [1, 0]])
    visible = np.array([True, False])  # agent 1 has left the scene
    out = js(
        pos,
        np.zeros((2, 2)),
        np.array([0.3, 0.4]),
        np.array([[5.0, 0], [0, 0]]),
        np.ones(2),
        np.zeros(2),
        visible=visible,
        agents=np.array([0]),
        k=3,
    )
    _, nb = split(out)
    assert np.all(nb[0, :, BON] == 0)
    assert np.allclose(nb[0, :, PX], -10.0) and np.allclose(nb[0, :, DA], 10.0)
    assert np.allclose(nb[0, :, OR], 0.3) and np.allclose(nb[0, :, PY], 0.0)


def test_standing_neighbour_heading_stands_in_for_motion_direction():
    pos = np.array([[0.0, 0], [2, 0]])
    out = js(
        pos,
        np.zeros((2, 2)),
        np.full(2, 0.3),
        np.array([[5.0, 0], [-5, 0]]),
        np.ones(2),
        np.array([0.0, math.pi]),
        agents=np.array([0]),
        k=1,
    )
    assert np.isclose(abs(out[0, EGO_DIM + PHI]), math.pi)


def test_all_agents_at_once_matches_one_by_one():
    pos, vel, radius, goal, v_pref, heading = scene(np.random.default_rng(5), 6)
    allq = js(pos, vel, radius, goal, v_pref, heading)
    for i in range(6):
        one = js(pos, vel, radius, goal, v_pref, heading, agents=np.array([i]))
        # a single agent takes the scalar path: the same values up to float rounding
        assert np.allclose(one[0], allq[i], rtol=0, atol=1e-12)
    assert allq.shape == (6, EGO_DIM + 3 * OTHER_DIM)
