import numpy as np
import pytest

from crowdnav_gym import scenarios as sc
from crowdnav_gym.config import CrowdNavConfig


def _gaps(points, radius):
    n = len(points)
    d = np.hypot(*(points[:, None] - points[None]).transpose(2, 0, 1))
    g = d - radius[:, None] - radius[None]
    return g[~np.eye(n, dtype=bool)]


@pytest.mark.parametrize("n", [2, 4, 10])
def test_random_cases_are_spaced_and_in_range(n):
    cfg = CrowdNavConfig(num_agents=n)
    rng = np.random.default_rng(3)
    for _ in range(20):
        c = sc.random_case(rng, n, cfg)
        assert c.num_agents == n
        assert np.all((c.radius >= 0.2) & (c.radius <= 0.5))
        assert np.all((c.v_pref >= 0.3) & (c.v_pref <= 1.8))
        assert np.all(np.abs(c.start) <= 5.0) and np.all(np.abs(c.goal) <= 5.0)
        assert np.all(np.hypot(*(c.goal - c.start).T) >= cfg.min_travel)
        assert np.all(_gaps(c.start, c.radius) >= sc.MIN_SPACING - 1e-12)
        assert np.all(_gaps(c.goal, c.radius) >= sc.MIN_SPACING - 1e-12)


def test_random_cases_are_seeded():
    cfg = CrowdNavConfig()
    a = sc.random_case(np.random.default_rng(7), 4, cfg)
    b = sc.random_case(np.random.default_rng(7), 4, cfg)
    c = sc.random_case(np.random.default_rng(8), 4, cfg)
    assert np.array_equal(a.start, b.start) and np.array_equal(a.goal, b.goal)
    assert not np.array_equal(a.start, c.start)


def test_impossible_packing_raises_clearly():
    cfg = CrowdNavConfig(num_agents=200, area_size=2.0, min_travel=0.5)
    with pytest.raises(ValueError, match="cannot place"):
        sc.random_case(np.random.default_rng(0), 200, cfg)


def test_reflection_mirrors_y_only_and_is_an_involution():
    c = sc.random_case(np.random.default_rng(1), 3, CrowdNavConfig(num_agents=3))
    r = c.reflected()
    assert np.array_equal(r.start[:, 0], c.start[:, 0])
    assert np.array_equal(r.start[:, 1], -c.start[:, 1])
    assert np.array_equal(r.goal[:, 1], -c.goal[:, 1])
    assert np.array_equal(r.reflected().start, c.start)


def test_test_set_is_cases_plus_reflections():
    cases = sc.test_set(5, 2, seed=0)
    assert len(cases) == 10
    for a, b in zip(cases[:5], cases[5:], strict=True):
        assert np.array_equal(b.start, a.reflected().start)


def test_canonical_cases_geometry():
    p = sc.passing(distance=8.0, offset=0.2)
    assert np.allclose(p.start, [[-4, 0], [4, 0.2]]) and np.allclose(p.goal, [[4, 0], [-4, 0.2]])
    c = sc.crossing(from_right=True)
    assert c.start[1, 1] < 0 < c.goal[1, 1]
    o = sc.overtaking()
    assert o.v_pref[0] > o.v_pref[1] and o.start[1, 0] > o.start[0, 0]
    with pytest.raises(ValueError, match="faster"):
        sc.overtaking(v_pref=(0.5, 1.0))
    ci = sc.circle(6, radius_m=3.0)
    assert np.allclose(np.hypot(*ci.start.T), 3.0) and np.allclose(ci.goal, -ci.start)
    sw = sc.swap(4)
    assert np.allclose(sw.goal[:, 0], -sw.start[:, 0])
    assert np.allclose(sw.goal[:, 1], sw.start[:, 1])


def test_noise_needs_rng_and_changes_starts():
    with pytest.raises(ValueError, match="rng"):
        sc.circle(4, noise=0.1)
    a = sc.circle(4, noise=0.1, rng=np.random.default_rng(0))
    assert not np.allclose(a.start, sc.circle(4).start)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"start": [[0, 0]], "goal": [[1, 1], [2, 2]], "radius": [0.3], "v_pref": [1]}, "agents"),
        ({"start": [[0, 0, 0]], "goal": [[1, 1]], "radius": [0.3], "v_pref": [1]}, "shape"),
        ({"start": [[np.nan, 0]], "goal": [[1, 1]], "radius": [0.3], "v_pref": [1]}, "NaN"),
        ({"start": [[0, 0]], "goal": [[1, 1]], "radius": [-0.3], "v_pref": [1]}, "radius"),
        ({"start": [[0, 0]], "goal": [[1, 1]], "radius": [0.3], "v_pref": [0]}, "v_pref"),
        ({"start": [[0, 0]], "goal": [[1e6, 1]], "radius": [0.3], "v_pref": [1]}, "goal"),
        ({"start": "abc", "goal": [[1, 1]], "radius": [0.3], "v_pref": [1]}, "start"),
    ],
)
def test_bad_explicit_case_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        sc.Case(**kwargs)


def test_straight_line_conflicts_and_interacting_cases():
    head_on = sc.passing()
    assert sc.straight_line_conflicts(head_on).tolist() == [[False, True], [True, False]]
    apart = sc.passing(offset=3.0)
    assert not sc.straight_line_conflicts(apart).any()
    cfg = CrowdNavConfig(num_agents=4)
    for c in sc.test_set(10, 4, seed=3, config=cfg, interacting=True):
        assert sc.straight_line_conflicts(c).any(axis=1).all()


def _symmetric_cases(n, count, seed=5):
    rng = np.random.default_rng(seed)
    return [sc.symmetric_case(rng, n, CrowdNavConfig(num_agents=n)) for _ in range(count)]


@pytest.mark.parametrize("n", [2, 4, 6])
def test_symmetric_cases_are_antipodal_spaced_and_in_range(n):
    cases = _symmetric_cases(n, 40)
    assert {c.name for c in cases} == {"random-swap", "random-circle"}
    for c in cases:
        assert np.all((c.radius >= 0.2) & (c.radius <= 0.5))
        assert np.all((c.v_pref >= 0.3) & (c.v_pref <= 1.8))
        assert np.all(_gaps(c.start, c.radius) >= sc.MIN_SPACING - 1e-12)
        assert np.all(_gaps(c.goal, c.radius) >= sc.MIN_SPACING - 1e-12)
        # Every run goes through the case's centre, up to the jitter of its two ends
        # (at most sqrt(2) * jitter from the exact midpoint, in any turned frame).
        centre = (c.start + c.goal) / 2.0
        tol = 2**0.5 * sc.SYMMETRIC_JITTER + 1e-9
        if c.name == "random-circle":
            assert np.hypot(*(centre - centre.mean(0)).T).max() <= 2 * tol
        else:
            # The swapping pair: head-on along one line, 3-7 m apart.
            assert np.hypot(*centre[:2].T).max() <= tol
            assert np.hypot(*(c.start[0] - c.goal[1])) <= 2 * tol
            assert 3.0 - 0.2 <= np.hypot(*(c.start[1] - c.start[0])) <= 7.0 + 0.2
            if n > 2:
                assert np.hypot(*(centre[2:] - centre[2:].mean(0)).T).max() <= 2 * tol


def test_symmetric_two_agent_swaps_conflict_head_on():
    for c in _symmetric_cases(2, 30):
        if c.name == "random-swap":
            assert sc.straight_line_conflicts(c).any(axis=1).all()
            d0, d1 = c.goal[0] - c.start[0], c.goal[1] - c.start[1]
            cos = d0 @ d1 / np.hypot(*d0) / np.hypot(*d1)
            assert cos < -0.999


def test_symmetric_cases_are_seeded_and_turned():
    a, b = _symmetric_cases(4, 5, seed=9), _symmetric_cases(4, 5, seed=9)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.start, y.start) and np.array_equal(x.goal, y.goal)
    # Pair lines point every way, not only along x.
    dirs = [np.arctan2(*(c.goal[0] - c.start[0])[::-1]) for c in _symmetric_cases(2, 40)]
    assert np.ptp(np.mod(dirs, np.pi)) > 2.0


def test_test_set_mixes_symmetric_cases_in_the_share_asked():
    cfg = CrowdNavConfig(num_agents=2)
    cases = sc.test_set(200, 2, seed=1, config=cfg, interacting=True, symmetric_fraction=0.3)
    share = np.mean([c.name.startswith(("random-swap", "random-circle")) for c in cases[:200]])
    assert 0.22 < share < 0.38
    # Without symmetric cases the seed's random cases are exactly those of before.
    plain = sc.test_set(20, 2, seed=1, config=cfg, interacting=True)
    again = sc.test_set(20, 2, seed=1, config=cfg, interacting=True, symmetric_fraction=0.0)
    assert all(np.array_equal(x.start, y.start) for x, y in zip(plain, again, strict=True))
    with pytest.raises(ValueError, match="symmetric_fraction"):
        sc.test_set(2, 2, seed=0, symmetric_fraction=1.5)


@pytest.mark.parametrize("num_cases", [-1, 2.5, True, "3"])
def test_test_set_refuses_a_bad_case_count(num_cases):
    with pytest.raises(ValueError, match="num_cases"):
        sc.test_set(num_cases, 2, seed=0)
    assert sc.test_set(0, 2, seed=0) == []
