"""Bad inputs an audit found giving bare tracebacks or silently wrong results, and the
numpy scalars that were refused though they stand for valid values.

Each bad input must raise a ValueError or TypeError that names the argument or field,
the value and what is allowed; each numpy scalar must give exactly what its Python twin
gives (equal configs, the same repr and JSON), since settings often come out of numpy
(``for n in np.arange(2, 6)``).
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import agents
import crowdnav_gym  # noqa: F401  (registers CrowdNav-v0)
from agents.lookahead import check_norm_window
from crowdnav_gym import scenarios
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.crowd import Static, make_crowd

# -- 1. numpy scalars count as the numbers they stand for --------------------------

NUMPY_FIELDS = [
    ({"num_agents": np.int64(4)}, {"num_agents": 4}),
    ({"num_slots": np.int32(2)}, {"num_slots": 2}),
    ({"dt": np.float32(0.1)}, {"dt": 0.1}),
    ({"dt": np.float64(0.1)}, {"dt": 0.1}),
    ({"area_size": np.int64(12)}, {"area_size": 12}),
    ({"norm_penalty": np.float32(-0.1)}, {"norm_penalty": -0.1}),
    ({"action_speeds": (np.float32(0.5),)}, {"action_speeds": (0.5,)}),
    ({"action_speeds": np.array([0.5, 1.0])}, {"action_speeds": (0.5, 1.0)}),
    ({"radius_range": (np.float32(0.2), np.float32(0.4))}, {"radius_range": (0.2, 0.4)}),
    ({"time_limit": np.float32(30.0)}, {"time_limit": 30.0}),
    ({"robot_visible": np.False_}, {"robot_visible": False}),
]


@pytest.mark.parametrize(("numpy_kwargs", "python_kwargs"), NUMPY_FIELDS)
def test_a_numpy_scalar_config_equals_its_python_twin(
    numpy_kwargs: dict[str, Any], python_kwargs: dict[str, Any]
) -> None:
    cfg = CrowdNavConfig(**numpy_kwargs)
    twin = CrowdNavConfig(**python_kwargs)
    assert cfg == twin and hash(cfg) == hash(twin)
    # Stored as Python values: the repr and the JSON records are those of the twin.
    assert repr(cfg) == repr(twin)
    assert json.dumps(cfg.to_dict()) == json.dumps(twin.to_dict())
    assert json.dumps(cfg.reward()) == json.dumps(twin.reward())


def test_gym_make_takes_numpy_scalars() -> None:
    for n in np.arange(2, 4):  # the typical trigger
        env = gym.make("CrowdNav-v0", num_agents=n, dt=np.float32(0.1))
        assert env.unwrapped.config == CrowdNavConfig(num_agents=int(n), dt=0.1)
        assert type(env.unwrapped.config.num_agents) is int
        env.reset(seed=0)
        env.close()


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("num_agents", np.True_),
        ("num_agents", np.float64(4.0)),
        ("dt", True),
        ("dt", np.float32("nan")),
        ("action_speeds", (True,)),
        ("radius_range", (True, 1)),
    ],
)
def test_bools_and_non_integers_are_still_refused(name: str, value: Any) -> None:
    with pytest.raises(ValueError, match=f"config field '{name}'.*allowed"):
        CrowdNavConfig(**{name: value})


def test_test_set_takes_numpy_counts_seed_and_fraction() -> None:
    plain = scenarios.test_set(2, 2, 0, symmetric_fraction=0.5)
    mixed = scenarios.test_set(
        np.int64(2), np.int64(2), np.uint32(0), symmetric_fraction=np.float32(0.5)
    )
    assert len(mixed) == len(plain) == 4
    for a, b in zip(plain, mixed, strict=True):
        assert np.array_equal(a.start, b.start) and np.array_equal(a.goal, b.goal)


def test_load_policy_takes_numpy_options_and_records_them_as_json(tmp_path: Path) -> None:
    from agents.networks import SymmetricValueNet
    from agents.weights_io import save_network

    policy = agents.load_policy(
        "sa-cadrl-right",
        norm_window=np.float32(0.5),
        lookahead_reward={"norm_penalty": np.float32(-0.1)},
    )
    window = policy.lookahead.norm_window
    assert window == 0.5 and type(window) is float
    assert policy.config.norm_penalty == -0.1 and type(policy.config.norm_penalty) is float
    # A weight file records both; numpy scalars would not be JSON-able.
    meta = {"norm": "right", "reward": policy.config.reward(), "lookahead": {"norm_window": window}}
    path = save_network(SymmetricValueNet(3), tmp_path / "w.pt", meta)
    again = agents.load_policy("sa-cadrl-right", weights=path)
    assert again.lookahead.norm_window == 0.5 and again.config.norm_penalty == -0.1


@pytest.mark.parametrize("bad", [True, np.True_, "0.5", 0.0, 11.0, np.float32("nan")])
def test_check_norm_window_refuses_by_name(bad: Any) -> None:
    with pytest.raises(ValueError, match="norm_window.*allowed"):
        check_norm_window(bad)
    assert check_norm_window(None) is None


# -- 2. test_set's own arguments ----------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"num_agents": -1}, "num_agents"),
        ({"num_agents": 0}, "num_agents"),
        ({"num_agents": "2"}, "num_agents"),
        ({"num_agents": True}, "num_agents"),
        ({"symmetric_fraction": None}, "symmetric_fraction"),
        ({"symmetric_fraction": "0.5"}, "symmetric_fraction"),
        ({"symmetric_fraction": float("nan")}, "symmetric_fraction"),
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
        ({"seed": "0"}, "seed"),
    ],
)
def test_test_set_refuses_bad_arguments_by_name(kwargs: dict[str, Any], name: str) -> None:
    args = {"num_cases": 2, "num_agents": 2, "seed": 0, **kwargs}
    with pytest.raises(ValueError, match=f"test_set {name} .*allowed"):
        scenarios.test_set(**args)


def test_test_set_refuses_a_config_that_is_not_one() -> None:
    with pytest.raises(TypeError, match="config: got dict.*CrowdNavConfig"):
        scenarios.test_set(2, 2, 0, config={"num_agents": 2})


# -- 3. configs and reset options of the wrong type ---------------------------------


def test_gym_make_refuses_a_dict_config() -> None:
    with pytest.raises(TypeError, match="config: got dict.*allowed.*CrowdNavConfig"):
        gym.make("CrowdNav-v0", config={"num_agents": 2})


@pytest.mark.parametrize("name", ["orca", "cadrl", "sa-cadrl-right"])
def test_load_policy_refuses_a_dict_config(name: str) -> None:
    with pytest.raises(TypeError, match="config: got dict.*allowed.*CrowdNavConfig"):
        agents.load_policy(name, config={"num_agents": 2})


@pytest.mark.parametrize("options", [[1], "case", ("case",)])
def test_reset_refuses_options_that_are_not_a_dict(options: Any) -> None:
    env = gym.make("CrowdNav-v0", num_agents=2)
    with pytest.raises(TypeError, match="reset options: got.*allowed: None or a dict.*'case'"):
        env.reset(options=options)


def test_reset_refuses_an_unknown_option_rather_than_ignoring_it() -> None:
    env = gym.make("CrowdNav-v0", num_agents=2)
    with pytest.raises(ValueError, match="unknown key.*'cse'.*allowed: 'case'"):
        env.reset(options={"cse": scenarios.passing()})
    obs, _ = env.reset(options={"case": scenarios.passing()})  # the known key still works
    assert obs.shape == env.observation_space.shape


# -- 4. load_policy arguments that cannot apply -------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "option"),
    [({"weights": "/nope.pt"}, "weights"), ({"untrained": True}, "untrained")],
)
def test_orca_refuses_network_arguments_by_name(kwargs: dict[str, Any], option: str) -> None:
    with pytest.raises(ValueError, match=f"ORCA has no network to take {option}"):
        agents.load_policy("orca", **kwargs)


def test_weights_and_untrained_together_are_refused() -> None:
    path = agents.weights_path("sa-cadrl-right")  # a real file: only the clash is wrong
    with pytest.raises(ValueError, match="weights=.*and untrained=True.*allowed: one of them"):
        agents.load_policy("sa-cadrl-right", weights=path, untrained=True)


def test_untrained_must_be_a_bool() -> None:
    with pytest.raises(TypeError, match="untrained 'yes'; allowed: True or False"):
        agents.load_policy("cadrl", untrained="yes")


# -- 5. crowd objects: reset is optional, a class is not an instance ----------------


class VelocitiesOnly:
    """A crowd as the protocol allows it: velocities() and no reset()."""

    def velocities(self, world: Any, agents: np.ndarray) -> np.ndarray:
        return np.zeros((len(agents), 2))


def test_a_crowd_without_reset_runs() -> None:
    env = gym.make("CrowdNav-v0", num_agents=3, crowd=VelocitiesOnly())
    env.reset(seed=0)
    _, _, _, _, info = env.step(0)
    assert np.all(info["velocities"][1:] == 0.0)


def test_a_crowd_without_reset_drives_a_rollout() -> None:
    """The rollouts of training and evaluation reset the crowd the env's way too."""
    from agents.rollout import simulate
    from crowdnav_gym import CrowdNavConfig, scenarios

    case = scenarios.crossing()
    run = simulate(case, VelocitiesOnly(), CrowdNavConfig(num_agents=2), np.random.default_rng(0))
    assert np.all(run.trajectory.position[-1] == case.start)  # nobody moves, and nothing failed


def test_a_crowd_class_is_refused_with_a_clear_message() -> None:
    with pytest.raises(ValueError, match="config field 'crowd'.*instance.*Static\\(\\)"):
        gym.make("CrowdNav-v0", crowd=Static)
    with pytest.raises(ValueError, match="crowd'.*allowed: an instance, not the class itself"):
        make_crowd(Static)


def test_a_crowd_with_an_uncallable_reset_is_refused() -> None:
    crowd = VelocitiesOnly()
    crowd.reset = 1  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match="config field 'crowd'.*reset is not callable"):
        CrowdNavConfig(crowd=crowd)


# -- 6. ORCA from an observation that no live agent has -----------------------------


def test_orca_names_the_observation_field_at_fault() -> None:
    policy = agents.load_policy("orca")
    with pytest.raises(ValueError, match="observation 0's ego block has radius r.*allowed: > 0"):
        policy.act(np.zeros(30))
    obs = np.zeros(30)
    obs[5] = 0.3  # radius set, v_pref still 0
    with pytest.raises(ValueError, match="ego block has v_pref.*allowed: > 0"):
        policy.act(obs)
    env = gym.make("CrowdNav-v0", num_agents=2)
    good, _ = env.reset(seed=0)
    bad = good.copy()
    bad[6 + 4] = 0.0  # the real neighbour's radius
    with pytest.raises(ValueError, match="neighbour block 0 .*radius.*allowed: > 0"):
        policy.act(np.stack([good, bad]))
    assert isinstance(policy.act(good), int)


@pytest.mark.parametrize(
    ("entry", "value", "match"),
    [
        (1, 0.0, "ego block has v_pref"),  # v_pref
        (0, -1.0, "ego block has d_g"),  # d_g
        (6 + 7, 0.5, "neighbour block 0 has b~on .* 0.5; allowed: 1 .* or 0"),
    ],
)
@pytest.mark.parametrize("name", ["cadrl", "sa-cadrl-right"])
def test_value_policies_refuse_joint_states_no_live_agent_has(
    name: str, entry: int, value: float, match: str
) -> None:
    """A value network would score these without complaint, and act on nonsense."""
    env = gym.make("CrowdNav-v0", num_agents=2)
    obs, _ = env.reset(seed=1)
    policy = agents.load_policy(name)
    bad = obs.astype(np.float64)
    bad[entry] = value
    with pytest.raises(ValueError, match=f"{name}: observation 0's {match}"):
        policy.act(bad)
    assert isinstance(policy.act(obs), int)


@pytest.mark.parametrize("batch", [3, 40])  # the small-batch and the vectorised test
def test_a_bad_row_in_a_batch_is_named(batch: int) -> None:
    env = gym.make("CrowdNav-v0", num_agents=2)
    obs, _ = env.reset(seed=2)
    rows = np.repeat(obs[None].astype(np.float64), batch, 0)
    policy = agents.load_policy("sa-cadrl-none")
    assert policy.act(rows).shape == (batch,)
    for entry, value, match in ((1, -0.5, "v_pref"), (6 + 7, 2.0, "b~on"), (6 + 4, 0.0, "r~")):
        bad = rows.copy()
        bad[batch - 2, entry] = value
        with pytest.raises(ValueError, match=f"observation {batch - 2}'s .*{re.escape(match)}"):
            policy.act(bad)
