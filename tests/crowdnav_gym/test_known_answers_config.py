"""Known answers of the configuration, the Gymnasium registration and the pymunk layer.

Every default is the value the CrowdNavConfig docstring and the README give; every
bound is accepted at its edge and refused one float past it, with the message naming
the field, the value and the allowed range; every registered id makes the config its
docstring names; and a disc driven at a wall in a hand-set pymunk scene touches it
exactly when its edge reaches the wall.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers import PassiveEnvChecker, TimeLimit

import crowdnav_gym
from crowdnav_gym.config import REWARD_FIELDS, CrowdNavConfig, plain_value
from crowdnav_gym.env import CrowdNavDiffDriveEnv, CrowdNavEnv, CrowdNavObstaclesEnv
from crowdnav_gym.physics import ObstacleSpace, substeps_for

# --- defaults ---------------------------------------------------------------------

DEFAULTS = {
    "num_agents": 4,
    "min_agents": None,
    "scenario": "random",
    "area_size": 10.0,
    "min_travel": 4.0,
    "circle_radius": 4.0,
    "scenario_noise": 0.0,
    "radius_range": (0.2, 0.5),
    "v_pref_range": (0.3, 1.8),
    "dt": 0.1,
    "time_limit": None,
    "num_slots": 3,
    "virtual_distance": 10.0,
    "velocity_window": 2,
    "goal_tolerance": 0.1,
    "comfort_distance": 0.2,
    "reward_goal": 1.0,
    "reward_collision": -0.25,
    "proximity_penalty": "monotone",
    "norm": "none",
    "norm_penalty": -0.25,
    "penalty_interval": 0.5,
    "action_type": "discrete",
    "action_speeds": (0.2, 0.4, 0.6, 0.8, 1.0),
    "action_headings": 9,
    "action_heading_span": math.pi / 3,
    "crowd": "orca",
    "robot_visible": True,
    "vehicle": "holonomic",
    "max_linear_speed": 1.2,
    "max_angular_speed": 2.0,
    "max_linear_accel": 1.0,
    "max_angular_accel": 4.0,
    "wheel_base": 0.5,
    "max_wheel_speed": 1.6,
    "physics_substeps": 4,
    "obstacles": (),
    "planning_horizon": 5.0,
    "num_rays": 72,
    "obstacle_time_horizon": 1.0,
    "use_subgoals": True,
}


def test_every_default_is_the_documented_value():
    c = CrowdNavConfig()
    assert set(c.to_dict()) == set(DEFAULTS)
    for name, value in DEFAULTS.items():
        got = getattr(c, name)
        assert got == value and type(got) is type(value), (name, got)


def test_derived_values_of_the_defaults():
    c = CrowdNavConfig()
    # 6 ego entries + 8 per neighbour slot.
    assert c.obs_dim == 30
    assert CrowdNavConfig(num_slots=1).obs_dim == 14
    assert CrowdNavConfig(num_slots=64).obs_dim == 518
    assert REWARD_FIELDS == (
        "goal_tolerance",
        "comfort_distance",
        "reward_goal",
        "reward_collision",
        "proximity_penalty",
        "norm_penalty",
        "penalty_interval",
    )
    assert c.reward() == {
        "goal_tolerance": 0.1,
        "comfort_distance": 0.2,
        "reward_goal": 1.0,
        "reward_collision": -0.25,
        "proximity_penalty": "monotone",
        "norm_penalty": -0.25,
        "penalty_interval": 0.5,
    }


# --- bounds -----------------------------------------------------------------------


def _message(name, value, allowed):
    return f"config field {name!r}: got {value!r}; allowed: {allowed}"


def _refused(fields, name, value, allowed):
    with pytest.raises(ValueError) as err:
        CrowdNavConfig(**{**fields, name: value})
    assert str(err.value) == _message(name, value, allowed)


def _below(x):
    return math.nextafter(x, -math.inf)


def _above(x):
    return math.nextafter(x, math.inf)


# (field, low, high, other fields that the edges need)
CLOSED_NUMBERS = [
    ("area_size", 1.0, 2000.0, {"min_travel": 0.0}),
    ("circle_radius", 0.5, 500.0, {}),
    ("scenario_noise", 0.0, 10.0, {}),
    ("dt", 0.001, 1.0, {}),
    ("virtual_distance", 1.0, 10000.0, {}),
    ("goal_tolerance", 0.001, 10.0, {}),
    ("comfort_distance", 0.0, 10.0, {}),
    ("reward_goal", -100.0, 100.0, {}),
    ("reward_collision", -100.0, 100.0, {}),
    ("norm_penalty", -100.0, 0.0, {}),
    ("penalty_interval", 0.001, 100.0, {}),
    ("action_heading_span", 0.0, math.pi, {"action_headings": 1}),
    ("max_linear_speed", 0.01, 20.0, {"max_wheel_speed": 20.0}),
    ("max_angular_speed", 0.001, 20.0, {}),
    ("max_linear_accel", 0.001, 100.0, {}),
    ("max_angular_accel", 0.001, 1000.0, {}),
    ("wheel_base", 0.001, 5.0, {}),
    ("max_wheel_speed", 1.2, 40.0, {}),
    ("planning_horizon", 0.001, 100.0, {}),
    ("obstacle_time_horizon", 0.001, 60.0, {}),
]


@pytest.mark.parametrize(("name", "lo", "hi", "fields"), CLOSED_NUMBERS)
def test_a_number_is_taken_at_its_edges_and_refused_past_them(name, lo, hi, fields):
    for edge in (lo, hi):
        assert getattr(CrowdNavConfig(**{**fields, name: edge}), name) == edge
    allowed = f"a finite number in [{lo!r}, {hi!r}]"
    for past in (_below(lo), _above(hi)):
        _refused(fields, name, past, allowed)


def test_min_travel_is_bounded_by_the_areas_diagonal():
    # Area 10 m: the diagonal is 14.142135623730951 m.
    assert CrowdNavConfig(min_travel=0.0).min_travel == 0.0
    assert CrowdNavConfig(min_travel=14.142135623730951).min_travel == 14.142135623730951
    assert CrowdNavConfig(min_travel=14.1).min_travel == 14.1
    _refused({}, "min_travel", 14.2, "a finite number in [0.0, 14.142135623730951]")
    _refused({}, "min_travel", -5e-324, "a finite number in [0.0, 14.142135623730951]")


def test_time_limit_is_open_at_zero_at_least_dt_and_at_most_1e5():
    assert CrowdNavConfig(time_limit=1e5).time_limit == 1e5
    _refused({}, "time_limit", _above(1e5), "a finite number in (0.0, 100000.0]")
    _refused({}, "time_limit", 0.0, "a finite number in (0.0, 100000.0]")
    # Exactly one step is the shortest episode.
    assert CrowdNavConfig(time_limit=0.1).time_limit == 0.1
    _refused({}, "time_limit", _below(0.1), "at least dt (0.1 s), up to 1e5 s")


# (field, low, high, other fields that the edges need)
INTEGERS = [
    ("num_agents", 1, 200, {}),
    ("num_slots", 1, 64, {}),
    ("velocity_window", 1, 100, {}),
    ("action_headings", 1, 360, {}),
    ("physics_substeps", 1, 1000, {}),
    ("num_rays", 4, 3600, {}),
    ("min_agents", 1, 4, {}),
]


@pytest.mark.parametrize(("name", "lo", "hi", "fields"), INTEGERS)
def test_an_integer_is_taken_at_its_edges_and_refused_past_them(name, lo, hi, fields):
    for edge in (lo, hi):
        assert getattr(CrowdNavConfig(**{**fields, name: edge}), name) == edge
    for past in (lo - 1, hi + 1):
        _refused(fields, name, past, f"an integer in [{lo}, {hi}]")


def test_min_agents_of_a_two_agent_case_may_be_two_only():
    two = {"scenario": "overtaking", "num_agents": 2}
    assert CrowdNavConfig(**two, min_agents=2).min_agents == 2
    _refused(two, "min_agents", 1, "None or 2 for scenario 'overtaking'")
    _refused({"scenario": "crossing"}, "num_agents", 3, "2 for scenario 'crossing'")


@pytest.mark.parametrize(
    ("name", "lo", "hi"), [("radius_range", 0.01, 5.0), ("v_pref_range", 0.01, 20.0)]
)
def test_a_range_is_taken_at_its_edges_and_refused_past_them(name, lo, hi):
    assert getattr(CrowdNavConfig(**{name: (lo, hi)}), name) == (lo, hi)
    assert getattr(CrowdNavConfig(**{name: (hi, hi)}), name) == (hi, hi)
    allowed = f"a pair (low, high) with {lo} <= low <= high <= {hi}"
    for pair in ((_below(lo), hi), (lo, _above(hi)), (hi, lo)):
        _refused({}, name, pair, allowed)


def test_action_speeds_are_fractions_in_the_half_open_unit_interval():
    assert CrowdNavConfig(action_speeds=(1e-9, 1.0)).action_speeds == (1e-9, 1.0)
    allowed = "a non-empty tuple of speed fractions in (0, 1]"
    for speeds in ((0.0, 0.5), (0.5, _above(1.0)), ()):
        _refused({}, "action_speeds", speeds, allowed)


def test_flags_must_be_bools():
    for name in ("robot_visible", "use_subgoals"):
        assert getattr(CrowdNavConfig(**{name: False}), name) is False
        _refused({}, name, 1, "True or False")


def test_map_scenes_bound_area_and_radius_at_their_exact_edges():
    corridor = {"scenario": "corridor"}
    assert CrowdNavConfig(**corridor, area_size=1996.0).area_size == 1996.0
    _refused(
        corridor,
        "area_size",
        _above(1996.0),
        "a finite number in [1.0, 1996] for scenario 'corridor', whose walls lie 2 m "
        "beyond the area and within +-1000 m",
    )
    for scenario in ("doorway", "pillars"):
        assert CrowdNavConfig(scenario=scenario, area_size=1998.0).area_size == 1998.0
        with pytest.raises(ValueError, match=rf"\[1.0, 1998\] for scenario '{scenario}'"):
            CrowdNavConfig(scenario=scenario, area_size=_above(1998.0))
    # Corridor lanes take radii up to 1.2 m, the doorway radii below 0.6 m.
    assert CrowdNavConfig(**corridor, radius_range=(0.2, 1.2)).radius_range == (0.2, 1.2)
    with pytest.raises(ValueError, match="'radius_range'.*up to 1.2 m"):
        CrowdNavConfig(**corridor, radius_range=(0.2, _above(1.2)))
    below = _below(0.6)
    assert CrowdNavConfig(scenario="doorway", radius_range=(0.2, below)).radius_range[1] == below
    with pytest.raises(ValueError, match="'radius_range'.*below 0.6 m"):
        CrowdNavConfig(scenario="doorway", radius_range=(0.2, 0.6))


# --- conversions, replace, to_dict -------------------------------------------------


def test_numpy_floats_are_stored_as_the_decimal_they_were_written_as():
    assert plain_value(np.float32(0.1)) == 0.1
    c = CrowdNavConfig(dt=np.float32(0.1), num_agents=np.int64(3))
    assert c == CrowdNavConfig(dt=0.1, num_agents=3)
    assert type(c.dt) is float and type(c.num_agents) is int


def test_replace_refuses_unknown_fields_with_the_allowed_list():
    with pytest.raises(ValueError, match=r"unknown config field\(s\) \['dtt'\]; allowed: .*dt"):
        CrowdNavConfig().replace(dtt=0.2)
    assert CrowdNavConfig().replace(num_agents=2).num_agents == 2


def test_to_dict_records_a_crowd_object_as_orca():
    class Still:
        def velocities(self, world, agents):
            return np.zeros((len(agents), 2))

    assert CrowdNavConfig(crowd=Still()).to_dict()["crowd"] == "orca"
    assert CrowdNavConfig(crowd="static").to_dict()["crowd"] == "static"


# --- registration -----------------------------------------------------------------


def test_the_package_exports_and_registers_its_three_ids():
    assert crowdnav_gym.ENV_IDS == ("CrowdNav-v0", "CrowdNavDiffDrive-v0", "CrowdNavObstacles-v0")
    assert set(crowdnav_gym.__all__) == {
        "Case",
        "CrowdNavConfig",
        "CrowdNavEnv",
        "Trajectory",
        "World",
        "ENV_IDS",
    }
    entry = {
        "CrowdNav-v0": "crowdnav_gym.env:CrowdNavEnv",
        "CrowdNavDiffDrive-v0": "crowdnav_gym.env:CrowdNavDiffDriveEnv",
        "CrowdNavObstacles-v0": "crowdnav_gym.env:CrowdNavObstaclesEnv",
    }
    for env_id, point in entry.items():
        spec = gym.spec(env_id)
        assert spec.entry_point == point
        # The ids' defaults live on their classes; the env ends episodes itself.
        assert spec.kwargs == {}
        assert spec.max_episode_steps is None
        assert spec.disable_env_checker is False


@pytest.mark.parametrize(
    ("env_id", "cls", "fields"),
    [
        ("CrowdNav-v0", CrowdNavEnv, {}),
        ("CrowdNavDiffDrive-v0", CrowdNavDiffDriveEnv, {"vehicle": "diff_drive"}),
        ("CrowdNavObstacles-v0", CrowdNavObstaclesEnv, {"scenario": "pillars"}),
    ],
)
def test_each_id_makes_its_documented_config(env_id, cls, fields):
    env = gym.make(env_id)
    assert type(env.unwrapped) is cls
    assert env.unwrapped.config == CrowdNavConfig(**fields)
    # The env checker is on, no step limit is added.
    wrappers = []
    inner = env
    while inner is not env.unwrapped:
        wrappers.append(type(inner))
        inner = inner.env
    assert PassiveEnvChecker in wrappers
    assert TimeLimit not in wrappers
    # A keyword wins over the id's default, an explicit config is whole.
    assert gym.make(env_id, vehicle="holonomic").unwrapped.config.vehicle == "holonomic"
    made = gym.make(env_id, scenario="doorway", num_agents=2).unwrapped.config
    assert made.scenario == "doorway" and made.num_agents == 2
    assert gym.make(env_id, config=CrowdNavConfig()).unwrapped.config == CrowdNavConfig()


# --- pymunk physics ---------------------------------------------------------------


def test_substeps_keep_a_substep_within_half_the_radius():
    # 1 m/s over 0.5 s with radius 0.25: 0.5 m / 0.125 m = exactly 4 substeps.
    assert substeps_for(1.0, 0.25, 0.5, 1) == 4
    assert substeps_for(1.0, 0.25, 0.5, 6) == 6
    # 0.41 m / 0.125 m = 3.28: rounded up.
    assert substeps_for(0.82, 0.25, 0.5, 1) == 4
    assert substeps_for(0.1, 0.5, 0.1, 4) == 4


def _wall_scene(heading=0.0):
    # A wall segment along x = 1, a disc of radius 0.5 at the origin.
    return ObstacleSpace((((1.0, -1.0), (1.0, 1.0)),), np.array([0.0, 0.0]), heading, 0.5)


def test_a_disc_touches_a_wall_exactly_when_its_edge_reaches_it():
    s = _wall_scene()
    assert s.position == (0.0, 0.0)
    # Centre at x = 0.47: a gap of 0.03 m between the disc and the zero-width wall.
    assert s.step(1.0, 0.0, 0.0, 0.47) is False
    assert s.position == pytest.approx((0.47, 0.0), abs=1e-12)
    # Centre at x = 0.53: the disc overlaps the wall by 0.03 m.
    assert s.step(1.0, 0.0, 0.0, 0.06) is True
    assert s.position == pytest.approx((0.53, 0.0), abs=1e-12)
    # The contact is recorded, not resolved: the body keeps its commanded motion.
    assert s.step(1.0, 0.0, 0.0, 0.2) is True
    assert s.position == pytest.approx((0.73, 0.0), abs=1e-12)


def test_a_disc_moving_along_a_wall_never_touches_it():
    s = _wall_scene()
    for _ in range(10):
        assert s.step(0.0, 1.0, 0.0, 0.1) is False
    assert s.position == pytest.approx((0.0, 1.0), abs=1e-12)


def test_a_disc_inside_a_box_touches_its_far_edge_from_inside():
    box = (((-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)),)
    s = ObstacleSpace(box, np.array([0.0, 0.0]), 0.0, 0.25)
    assert s.step(0.0, -0.7, 0.0, 1.0) is False  # centre 0.3 m above the bottom edge
    assert s.step(0.0, -0.1, 0.0, 1.0) is True  # 0.2 m: the disc overlaps it


def test_the_body_turns_at_the_commanded_rate_from_its_heading():
    s = _wall_scene(heading=0.7)
    assert s.angle == 0.7
    s.step(0.0, 0.0, 1.0, 0.5)
    assert s.angle == pytest.approx(1.2, abs=1e-12)
    s.step(0.0, 0.0, -2.0, 0.5)
    assert s.angle == pytest.approx(0.2, abs=1e-12)
    assert s.position == (0.0, 0.0)


def test_a_deep_contact_neither_stops_nor_pushes_the_disc_back():
    s = _wall_scene()
    # Centre at x = 0.8: the disc overlaps the wall by 0.3 m, beyond pymunk's slop.
    assert s.step(1.0, 0.0, 0.0, 0.8) is True
    assert tuple(s.body.velocity) == (1.0, 0.0)
    assert s.step(1.0, 0.0, 0.0, 0.1) is True
    assert s.position == pytest.approx((0.9, 0.0), abs=1e-12)
    assert s.step(0.0, 0.0, 0.0, 0.1) is True
    assert s.position == pytest.approx((0.9, 0.0), abs=1e-12)


# -- values that numpy or math cannot take as they are ----------------------------------
@pytest.mark.parametrize(
    "field, value",
    [
        ("dt", 10**400),
        ("time_limit", 10**400),
        ("radius_range", (0.2, 10**400)),
        ("obstacles", [[(0, 0), (10**400, 0)]]),
    ],
    ids=["dt", "time_limit", "radius_range", "obstacles"],
)
def test_an_int_beyond_a_floats_range_is_refused_naming_the_field(field, value):
    """math.isfinite and float() raise OverflowError on such an int."""
    with pytest.raises(ValueError, match=rf"^config field '{field}': got "):
        CrowdNavConfig(**{field: value})


@pytest.mark.parametrize("field", ["scenario", "norm", "vehicle", "action_type"])
def test_an_array_for_a_choice_is_refused_naming_the_field(field):
    """``array in choices`` compares elementwise: numpy's ambiguous truth value."""
    with pytest.raises(ValueError, match=rf"^config field '{field}': got array\("):
        CrowdNavConfig(**{field: np.array(["a", "b"])})


def test_other_settings_refuse_an_int_beyond_a_floats_range_by_name():
    from crowdnav_gym.orca import ORCACrowd, ORCAParams
    from crowdnav_gym.render import FrameRenderer

    with pytest.raises(ValueError, match=r"^ORCAParams.time_horizon: got "):
        ORCAParams(time_horizon=10**400)
    with pytest.raises(ValueError, match=r"^ORCACrowd perturb: got "):
        ORCACrowd(perturb=10**400)
    with pytest.raises(ValueError, match=r"^FrameRenderer: size_px "):
        FrameRenderer(10**400)
