import math

import pytest

from crowdnav_gym.config import CrowdNavConfig

BAD = [
    ("num_agents", 0),
    ("num_agents", 2.5),
    ("num_agents", True),
    ("min_agents", 9),
    ("scenario", "maze"),
    ("area_size", -1.0),
    ("min_travel", -0.1),
    ("circle_radius", 0.0),
    ("scenario_noise", -1.0),
    ("radius_range", (0.5, 0.2)),
    ("radius_range", (0.2,)),
    ("v_pref_range", (0.0, 1.0)),
    ("dt", 0.0),
    ("dt", float("nan")),
    ("dt", 2.0),
    ("time_limit", -5.0),
    ("num_slots", 0),
    ("virtual_distance", 0.0),
    ("goal_tolerance", 0.0),
    ("comfort_distance", -0.2),
    ("reward_goal", float("inf")),
    ("reward_collision", "a lot"),
    ("norm", "up"),
    ("norm_penalty", 0.5),
    ("action_type", "joystick"),
    ("action_speeds", ()),
    ("action_speeds", (0.5, 1.5)),
    ("action_headings", 0),
    ("action_heading_span", 4.0),
    ("crowd", "zombies"),
    ("crowd", 42),
    ("robot_visible", "yes"),
    ("vehicle", "hovercraft"),
]


@pytest.mark.parametrize(("name", "value"), BAD)
def test_bad_field_names_field_value_and_allowed(name, value):
    with pytest.raises(ValueError) as err:
        CrowdNavConfig(**{name: value})
    msg = str(err.value)
    assert repr(name) in msg and "allowed" in msg


def test_canonical_two_agent_scenarios_need_two_agents():
    with pytest.raises(ValueError, match="num_agents"):
        CrowdNavConfig(scenario="passing", num_agents=4)
    assert CrowdNavConfig(scenario="passing", num_agents=2).num_agents == 2


def test_unknown_keyword_lists_allowed_fields():
    with pytest.raises(ValueError, match="unknown config field.*num_agnets.*allowed"):
        CrowdNavConfig.from_kwargs(num_agnets=3)


def test_defaults_follow_the_paper():
    c = CrowdNavConfig()
    assert c.radius_range == (0.2, 0.5) and c.v_pref_range == (0.3, 1.8)
    assert c.dt == pytest.approx(0.1) and c.num_slots == 3 and c.comfort_distance == 0.2
    assert c.obs_dim == 6 + 8 * 3
    assert c.action_heading_span == pytest.approx(math.pi / 3)


def test_config_is_frozen():
    c = CrowdNavConfig()
    with pytest.raises(AttributeError):
        c.dt = 0.2  # type: ignore[misc]
    assert c.replace(dt=0.2).dt == 0.2


def test_areas_and_circles_beyond_the_case_coordinates_are_refused_by_field():
    """They used to be taken and then fail at every reset, naming the case's starts."""
    import gymnasium as gym

    import crowdnav_gym  # noqa: F401

    for field, ok, bad in (("area_size", 2000.0, 2500.0), ("circle_radius", 500.0, 5000.0)):
        with pytest.raises(ValueError, match=rf"config field '{field}': got {bad}; allowed"):
            CrowdNavConfig(**{field: bad})
        scenario = "random" if field == "area_size" else "circle"
        gym.make("CrowdNav-v0", scenario=scenario, **{field: ok}).reset(seed=0)
