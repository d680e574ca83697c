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


@pytest.mark.parametrize(
    "name",
    [
        "dt",
        "goal_tolerance",
        "penalty_interval",
        "max_linear_speed",
        "max_angular_speed",
        "max_linear_accel",
        "max_angular_accel",
        "wheel_base",
        "planning_horizon",
        "obstacle_time_horizon",
    ],
)
def test_vanishing_physical_quantities_are_refused_by_field(name):
    # 5e-324 had given NaN rewards (penalty_interval), a ZeroDivisionError in the
    # braking distance (max_linear_accel), and an observed v_pref of 0 that the
    # shipped policies refuse (max_linear_speed 1e-46).
    for tiny in (5e-324, 1e-46, 1e-9):
        with pytest.raises(ValueError, match=rf"config field '{name}': got {tiny}; allowed: .*\["):
            CrowdNavConfig(**{name: tiny})
    least = 0.01 if name == "max_linear_speed" else 1e-3
    fields = {name: least}
    if name == "max_linear_speed":
        fields["max_wheel_speed"] = 1.6
    assert getattr(CrowdNavConfig(**fields), name) == least


def test_map_scenes_bound_their_area_and_the_radii_that_fit():
    import gymnasium as gym

    import crowdnav_gym  # noqa: F401

    for scenario, largest in (("corridor", 1996.0), ("doorway", 1998.0), ("pillars", 1998.0)):
        with pytest.raises(ValueError, match=rf"'area_size'.*\[1.0, {largest:g}\].*{scenario}"):
            CrowdNavConfig(scenario=scenario, area_size=largest + 1.0)
        # The largest area resets: its walls are within the case coordinates' bound.
        gym.make("CrowdNav-v0", scenario=scenario, area_size=largest, num_agents=2).reset(seed=0)
    # Corridor lanes: 1.5 m half-width less 0.3 m clearance; the doorway's 1.2 m door.
    with pytest.raises(ValueError, match=r"'radius_range'.*up to 1.2 m for scenario 'corridor'"):
        CrowdNavConfig(scenario="corridor", radius_range=(0.2, 1.25))
    with pytest.raises(ValueError, match=r"'radius_range'.*below 0.6 m for scenario 'doorway'"):
        CrowdNavConfig(scenario="doorway", radius_range=(0.2, 0.6))
    env = gym.make("CrowdNav-v0", scenario="corridor", radius_range=(1.2, 1.2), num_agents=2)
    env.reset(seed=0)
    env = gym.make("CrowdNav-v0", scenario="doorway", radius_range=(0.5, 0.59), num_agents=2)
    env.reset(seed=0)
    # Other scenarios keep the general bounds.
    assert CrowdNavConfig(radius_range=(0.2, 1.25), area_size=2000.0).area_size == 2000.0


@pytest.mark.parametrize("scenario", ["circle", "swap"])
def test_min_agents_draws_the_count_of_circles_and_swaps(scenario):
    import gymnasium as gym

    import crowdnav_gym  # noqa: F401

    env = gym.make("CrowdNav-v0", scenario=scenario, num_agents=6, min_agents=2)
    counts = {len(env.reset(seed=s)[1]["positions"]) for s in range(40)}
    assert counts == {2, 3, 4, 5, 6}


def test_a_time_limit_shorter_than_a_step_is_refused():
    # An episode would end before its first step did; gymnasium's checker failed on it.
    with pytest.raises(ValueError, match=r"'time_limit': got 0.05; allowed: at least dt \(0.1 s\)"):
        CrowdNavConfig(time_limit=0.05)
    assert CrowdNavConfig(time_limit=0.05, dt=0.05).time_limit == 0.05


def test_min_agents_of_a_two_agent_case_is_none_or_two():
    with pytest.raises(ValueError, match=r"'min_agents': got 1; allowed: None or 2 .*'passing'"):
        CrowdNavConfig(scenario="passing", num_agents=2, min_agents=1)
    assert CrowdNavConfig(scenario="crossing", num_agents=2, min_agents=2).min_agents == 2
