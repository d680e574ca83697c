"""Crowds near what their area holds: a case whose first agents were placed unluckily
is drawn afresh rather than refused, and a crowd the area cannot hold is a usage error
of every script that draws scenes, before any row, naming the flag and the area."""

import gymnasium as gym
import numpy as np
import pytest

import crowdnav_gym  # noqa: F401  (registers the envs)
from crowdnav_gym import scenarios
from crowdnav_gym.config import CrowdNavConfig

# At this seed the first attempt at 60 agents in the default 10 m square jams.
JAMMED_SEED = 14


def _surface_gaps(points: np.ndarray, radius: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(points[:, None] - points[None], axis=-1)
    gap = d - radius[:, None] - radius[None]
    return gap[np.triu_indices(len(points), 1)]


def test_a_crowd_whose_first_attempt_jams_is_placed_by_a_fresh_one(monkeypatch):
    env = gym.make("CrowdNav-v0", num_agents=60)
    monkeypatch.setattr(scenarios, "PLACEMENT_RESTARTS", 0)  # the code before restarts
    with pytest.raises(scenarios.PlacementError, match=r"no case in 1 attempt\)"):
        env.reset(seed=JAMMED_SEED)
    monkeypatch.undo()
    env.reset(seed=JAMMED_SEED)
    case = env.unwrapped.trajectory().case
    assert case.num_agents == 60
    assert _surface_gaps(case.start, case.radius).min() >= scenarios.MIN_SPACING
    assert _surface_gaps(case.goal, case.radius).min() >= scenarios.MIN_SPACING
    travel = np.linalg.norm(case.goal - case.start, axis=1)
    assert travel.min() >= env.unwrapped.config.min_travel
    # Same seed, same fresh draw.
    again = gym.make("CrowdNav-v0", num_agents=60)
    again.reset(seed=JAMMED_SEED)
    assert again.unwrapped.trajectory().case == case


def test_a_case_placed_at_its_first_attempt_is_drawn_as_before(monkeypatch):
    config = CrowdNavConfig(num_agents=4)
    drawn = scenarios.test_set(20, 4, seed=7, config=config, interacting=True)
    monkeypatch.setattr(scenarios, "PLACEMENT_RESTARTS", 0)
    assert scenarios.test_set(20, 4, seed=7, config=config, interacting=True) == drawn


def test_a_crowd_the_area_cannot_hold_is_refused_naming_count_and_area(monkeypatch):
    # Fewer proposals per agent: the same refusal, in a fraction of the time.
    monkeypatch.setattr(scenarios, "PLACEMENT_TRIES", 200)
    config = CrowdNavConfig(num_agents=40, area_size=4.0, min_travel=1.0)
    with pytest.raises(scenarios.PlacementError) as err:
        scenarios.random_case(np.random.default_rng(0), 40, config)
    assert str(err.value) == (
        "cannot place 40 agents in area_size=4.0 m with min_travel=1.0 m (no case in "
        f"{scenarios.PLACEMENT_RESTARTS + 1} attempts); enlarge area_size or lower num_agents"
    )
    assert isinstance(err.value, ValueError)  # what callers caught before


# (script, arguments, whether it writes results to --out)
SCRIPTS = [
    ("benchmarks/table1.py", ["--cases", "1", "--agents", "2", "90", "--policies", "orca"], True),
    ("benchmarks/orca_sensitivity.py", ["--cases", "1", "--agents", "2", "90"], True),
    ("benchmarks/norm_tradeoff.py", ["--cases", "4", "--agents", "90"], True),
    ("benchmarks/diff_drive_eval.py", ["--cases", "1", "--agents", "90"], False),
    ("benchmarks/vehicle_speed.py", ["--steps", "1", "--agents", "90"], False),
]


@pytest.mark.parametrize(("script", "args", "writes"), SCRIPTS, ids=[s[0] for s in SCRIPTS])
def test_a_script_asked_for_more_agents_than_the_area_holds_says_so_before_any_row(
    script, args, writes, run_script, capsys, monkeypatch, tmp_path
):
    monkeypatch.setattr(scenarios, "PLACEMENT_TRIES", 200)
    monkeypatch.setattr(scenarios, "PLACEMENT_RESTARTS", 2)
    out = ["--out", str(tmp_path / "out")] if writes else []
    code, err = run_script(script, *args, *out)
    assert code == 2, err
    assert "error: --agents 90" in err
    assert "cannot place 90 agents in area_size=10.0 m" in err
    assert "|" not in capsys.readouterr().out  # no table row, not even the 2-agent ones
