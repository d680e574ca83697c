"""What users build on: pickling (SubprocVecEnv with spawn), Case equality, solid
polygons only, reset(options={"case": None}), gym.make's precedence, distinct discrete
actions and the public API's type hints."""

import inspect
import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

import crowdnav_gym
from crowdnav_gym import Case, CrowdNavConfig, maps
from crowdnav_gym.actions import unit_actions
from crowdnav_gym.env import CrowdNavEnv
from crowdnav_gym.orca import ORCACrowd
from crowdnav_gym.render import FrameRenderer
from crowdnav_gym.scenarios import passing, test_set
from crowdnav_gym.world import World

CCW = ((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5))
CW = tuple(reversed(CCW))


# -- 1. pickling --------------------------------------------------------------------------
def test_orca_crowd_pickles_with_its_settings():
    crowd = pickle.loads(pickle.dumps(ORCACrowd(perturb=0.1, obstacles=[CCW])))
    assert crowd.perturb == 0.1 and crowd.obstacles.num_edges == 4
    assert len(crowd._rngs) == 0  # nothing was reset: no world to carry


def _episode(env, actions):
    out = []
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        out.append((obs, reward, terminated, truncated, info["positions"], info["velocities"]))
        if terminated or truncated:
            obs, info = env.reset()
            out.append((obs, info["positions"]))
    obs, info = env.reset()  # the next episode, from the generator's state
    out.append((obs, info["positions"]))
    return out


@pytest.mark.parametrize(
    "kwargs",
    [
        # The perturbed crowd draws its noise from the env's generator, which the
        # unpickled crowd must keep using.
        {"crowd": "perturbed", "num_agents": 5},
        {"scenario": "pillars", "num_agents": 4, "vehicle": "diff_drive"},
        {"render_mode": "rgb_array", "min_agents": 2, "num_agents": 6},
    ],
)
def test_env_unpickled_mid_episode_continues_bit_for_bit(kwargs):
    if kwargs.get("crowd") == "perturbed":
        kwargs = {**kwargs, "crowd": ORCACrowd(perturb=0.2)}
    env = gym.make("CrowdNav-v0", **kwargs)
    env.reset(seed=5)
    rng = np.random.default_rng(1)
    actions = [int(a) for a in rng.integers(0, env.action_space.n, size=160)]
    for a in actions[:6]:
        env.step(a)
    if env.unwrapped.render_mode:
        before = env.render()
    copy = pickle.loads(pickle.dumps(env))
    if env.unwrapped.render_mode:
        # A new renderer draws the frame the old one drew.
        assert copy.unwrapped._renderer is None
        assert np.array_equal(copy.render(), before)
    original, restored = _episode(env, actions[6:]), _episode(copy, actions[6:])
    assert len(original) == len(restored)
    for a, b in zip(original, restored, strict=True):
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(x, y)
    if env.unwrapped.render_mode:
        assert np.array_equal(env.render(), copy.render())


def test_a_crowd_shared_by_envs_keeps_each_envs_generator_when_pickled():
    crowd = ORCACrowd(perturb=0.2)
    a, b = CrowdNavEnv(crowd=crowd), CrowdNavEnv(crowd=crowd)
    a.reset(seed=1)
    b.reset(seed=2)
    pair = pickle.loads(pickle.dumps((a, b)))
    assert pair[0].crowd is pair[1].crowd  # still one crowd
    for env, other in ((a, pair[0]), (b, pair[1])):
        for _ in range(5):
            assert np.array_equal(env.step(0)[0], other.step(0)[0])


def test_human_mode_env_pickles_without_its_window():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # no window on the suite's Agg
        env = gym.make("CrowdNav-v0", render_mode="human")
        env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # warned once, when it was made
        copy = pickle.loads(pickle.dumps(env))
    assert copy.unwrapped._window is None and copy.render() is None


# -- 2. Case equality -----------------------------------------------------------------------
def test_cases_compare_and_hash_by_value():
    a, b = passing(), passing()
    assert a == b and not a != b and hash(a) == hash(b)
    assert a != passing(offset=0.1) and a != Case(a.start, a.goal, a.radius, a.v_pref, "x")
    assert (a == "x") is False and a != "x"
    cases = test_set(2, 2, 0)
    assert cases.index(cases[1]) == 1 and cases[3] in cases and a not in cases
    assert len({*cases, *test_set(2, 2, 0)}) == 4
    assert {a: 1}[b] == 1


def test_case_equality_takes_obstacles_and_signed_zeros_by_value():
    kw = {"radius": [0.3], "v_pref": [1.0]}
    one = Case([[0.0, -2.0]], [[0.0, 2.0]], obstacles=[[[2, 0], [3, 0], [3, 1]]], **kw)
    two = Case(
        [[-0.0, -2.0]], [[0.0, 2.0]], obstacles=(((2.0, 0.0), (3.0, 0.0), (3.0, 1.0)),), **kw
    )
    assert one == two and hash(one) == hash(two)
    other = Case([[0.0, -2.0]], [[0.0, 2.0]], obstacles=(maps.box(4, 0, 1, 1),), **kw)
    assert one != other
    # Every way of saying "no obstacles" is the default ().
    none = [Case([[0.0, -2.0]], [[0.0, 2.0]], obstacles=o, **kw) for o in ((), [], None)]
    assert all(c.obstacles == () for c in none) and none[0] == none[1] == none[2]
    assert len(set(none)) == 1


def test_frames_of_equal_cases_are_equal_whichever_the_renderer_saw_first():
    # The renderer keeps its limits for the case object it last drew: an equal case
    # (another object) must give the frame a fresh renderer draws.
    cfg = CrowdNavConfig(num_agents=2)
    shared = FrameRenderer()
    first = shared.draw(World(cfg, passing()))
    again = shared.draw(World(cfg, passing()))
    assert np.array_equal(first, again)
    assert np.array_equal(
        shared.draw(World(cfg, passing(12.0))), FrameRenderer().draw(World(cfg, passing(12.0)))
    )


# -- 3. clockwise polygons ------------------------------------------------------------------
def test_config_refuses_clockwise_and_flat_polygons_by_index():
    with pytest.raises(
        ValueError, match=r"config field 'obstacles': obstacle 1 .*clockwise.*counter-clockwise"
    ):
        CrowdNavConfig(obstacles=(CCW, CW))
    with pytest.raises(ValueError, match=r"obstacle 0 .*zero area.*counter-clockwise"):
        CrowdNavConfig(obstacles=(((0, 0), (1, 1), (2, 2)),))
    # More than three vertices on one line: still of zero area, not self-intersecting.
    with pytest.raises(ValueError, match=r"obstacle 0 .*of zero area \(its vertices lie on one"):
        CrowdNavConfig(obstacles=(((0, 0), (1, 1), (2, 2), (3, 3)),))
    # A wall segment runs either way; a counter-clockwise polygon is solid.
    cfg = CrowdNavConfig(obstacles=(((1, 0), (0, 0)), ((0, 0), (1, 0)), CCW))
    assert len(cfg.obstacles) == 3


@pytest.mark.parametrize(
    ("polygon", "problem"),
    [
        # A bow-tie of positive area (2 m^2): its orientation alone passes.
        (((0, 0), (3, 0), (0, 2), (1, 2)), r"self-intersecting \(edges 1 and 3 meet\)"),
        # Two edges crossing in a polygon of eight vertices.
        (
            ((0, 0), (4, 0), (4, 3), (1, 3), (1, 1), (3, 1), (3, 4), (0, 4)),
            r"self-intersecting \(edges 2 and 5 meet\)",
        ),
        # A vertex touching an edge that is not its own.
        (((0, 0), (4, 0), (4, 4), (2, 0), (0, 4)), r"self-intersecting \(edges 0 and 2 meet\)"),
        # A spike: the boundary runs out along a line and back.
        (((0, 0), (3, 0), (1, 0), (1, 2)), r"self-overlapping \(edges 0 and 1 fold back"),
        # A symmetric bow-tie: its two lobes' areas cancel, but its vertices are not on
        # one line (it was called "of zero area (its vertices lie on one line)").
        (((0, 0), (1, 1), (1, 0), (0, 1)), r"self-intersecting \(edges 0 and 2 meet\)"),
    ],
)
def test_config_refuses_self_intersecting_polygons_by_index(polygon, problem):
    with pytest.raises(ValueError, match=r"config field 'obstacles': obstacle 1 .*" + problem):
        CrowdNavConfig(obstacles=(CCW, polygon))
    with pytest.raises(ValueError, match=r"case field 'obstacles': obstacle 0 .*" + problem):
        Case([[-8, 6]], [[-8, 8]], [0.3], [0.3], obstacles=(polygon,))


def test_concave_and_offset_simple_polygons_are_accepted():
    # A concave pentagon, an L, and a square far from the origin: simple, so solid.
    pentagon = ((0, 0), (4, 0), (4, 4), (0, 4), (3, 2))
    ell = ((3, 0), (5, 0), (5, 1), (4, 1), (4, 2), (3, 2))
    far = ((900, 900), (900.001, 900), (900.001, 900.001), (900, 900.001))
    assert len(CrowdNavConfig(obstacles=(pentagon, ell, far)).obstacles) == 3


def test_case_refuses_clockwise_polygons_by_index():
    with pytest.raises(
        ValueError, match=r"case field 'obstacles': obstacle 2 .*clockwise.*counter-clockwise"
    ):
        Case([[-8, 6]], [[-8, 8]], [0.3], [0.3], obstacles=(CCW, maps.segment((5, 5), (6, 5)), CW))
    # The mirror image of a solid polygon is built as a Case too, so it must stay solid.
    triangle = ((1.0, 2.0), (3.0, 2.5), (1.5, 4.0))
    case = Case([[-8, 6]], [[-8, 8]], [0.3], [0.3], obstacles=(triangle,))
    assert case.reflected().reflected().obstacles == case.obstacles


@pytest.mark.parametrize("scenario", ["corridor", "doorway", "pillars"])
def test_the_built_in_maps_and_their_reflections_are_accepted(scenario):
    env = gym.make("CrowdNav-v0", scenario=scenario, num_agents=3)
    for seed in range(3):
        env.reset(seed=seed)
        case = env.unwrapped.world.case
        assert case.reflected().obstacles


# -- 4. reset(options={"case": None}) ---------------------------------------------------------
def test_reset_with_case_none_is_reset_without_the_option():
    fixed = gym.make("CrowdNav-v0", num_agents=2, case=passing())
    _, info = fixed.reset(seed=0, options={"case": None})
    assert np.array_equal(info["positions"], passing().start)
    drawn = gym.make("CrowdNav-v0", num_agents=2)
    a = drawn.reset(seed=3)[0]
    b = drawn.reset(seed=3, options={"case": None})[0]
    assert np.array_equal(a, b)


# -- 5. gym.make's precedence -------------------------------------------------------------------
def _config(env_id, **kwargs):
    return gym.make(env_id, **kwargs).unwrapped.config


def test_an_explicit_config_wins_over_the_ids_defaults():
    assert _config("CrowdNavObstacles-v0").scenario == "pillars"
    assert _config("CrowdNavDiffDrive-v0").vehicle == "diff_drive"
    doorway = CrowdNavConfig(scenario="doorway", num_agents=3)
    assert _config("CrowdNavObstacles-v0", config=doorway) == doorway
    holonomic = CrowdNavConfig(num_agents=3)
    assert _config("CrowdNavDiffDrive-v0", config=holonomic).vehicle == "holonomic"
    # config=None is no config: the id's defaults.
    assert _config("CrowdNavDiffDrive-v0", config=None).vehicle == "diff_drive"


def test_keywords_win_over_the_config_and_the_ids_defaults():
    assert _config("CrowdNavObstacles-v0", scenario="corridor").scenario == "corridor"
    cfg = _config(
        "CrowdNavObstacles-v0", config=CrowdNavConfig(scenario="doorway"), scenario="corridor"
    )
    assert cfg.scenario == "corridor"
    cfg = _config("CrowdNavDiffDrive-v0", num_agents=2)
    assert (cfg.vehicle, cfg.num_agents) == ("diff_drive", 2)
    with pytest.raises(ValueError, match=r"unknown config field.*'bogus'.*allowed"):
        gym.make("CrowdNavObstacles-v0", config=CrowdNavConfig(), bogus=1)


def test_every_id_makes_a_crowdnav_env():
    for env_id in crowdnav_gym.ENV_IDS:
        env = gym.make(env_id)
        assert isinstance(env.unwrapped, CrowdNavEnv) and env.spec.id == env_id


# -- 7. duplicate discrete actions --------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"action_heading_span": math.pi}, "action_heading_span"),
        ({"action_heading_span": math.pi - 1e-12, "action_headings": 3}, "action_heading_span"),
        ({"action_heading_span": 0.0, "action_headings": 9}, "action_heading_span"),
        ({"action_speeds": (0.5, 1.0, 0.5)}, "action_speeds"),
        ({"action_speeds": (0.3, 0.1 * 3)}, "action_speeds"),
    ],
)
def test_settings_that_repeat_a_discrete_action_are_refused(kwargs, field):
    with pytest.raises(ValueError, match=rf"config field '{field}'.*allowed"):
        CrowdNavConfig(**kwargs)


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"action_heading_span": math.pi, "action_headings": 1},
        {"action_heading_span": 0.0, "action_headings": 1},
        {"action_heading_span": math.pi * (1 - 1 / 9)},
        {"action_speeds": (1.0, 0.5)},
    ],
)
def test_settings_whose_actions_differ_are_accepted(kwargs):
    u = unit_actions(CrowdNavConfig(**kwargs))
    assert len(np.unique(np.round(u, 9), axis=0)) == len(u)


# -- 8. type hints ---------------------------------------------------------------------------------
def test_public_functions_are_annotated():
    from crowdnav_gym.joint_state import split, world_joint_states
    from crowdnav_gym.raycast import disc_free_range, visible
    from crowdnav_gym.render import plot_trajectory

    for f in (world_joint_states, split, plot_trajectory, disc_free_range, visible):
        sig = inspect.signature(f)
        missing = [p for p, v in sig.parameters.items() if v.annotation is inspect.Parameter.empty]
        assert not missing, (f.__name__, missing)
        assert sig.return_annotation is not inspect.Signature.empty, f.__name__
