"""Known answers for the policy-loading layer and the action set, worked out by hand
(loading mutation audit): the candidate velocities of a small hand-set config, the
world-frame velocities of known goal directions, the continuous clip, which weight file
each name loads and what it takes from the file's record, and the exact refusals of bad
names, weights, options, actions, observations and model files."""

from __future__ import annotations

import io
import math
import re
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3.common.save_util import save_to_zip_file
from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack, VecMonitor, VecNormalize

import agents
from agents import load_policy, weights_path
from agents.base import Policy
from agents.networks import fresh_network
from agents.paths import file_in_the_way
from agents.sb3.model_files import (
    _first_line,
    check_load_env,
    config_differences,
    crowdnav_config,
    model_source,
    read_model,
    rewind,
)
from agents.weights_io import load_network, save_network
from crowdnav_gym import CrowdNavEnv
from crowdnav_gym.actions import (
    clip_continuous,
    heading_offsets,
    num_actions,
    to_world,
    unit_actions,
)
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.joint_state import BON, DG, EGO_DIM, OR, VPREF, R
from crowdnav_gym.scenarios import Case
from crowdnav_gym.world import World

#: Two speeds (half and full v_pref) at three headings (right, straight, left of the
#: goal direction), plus stop: seven actions.
SMALL = CrowdNavConfig(
    num_slots=1, action_speeds=(0.5, 1.0), action_headings=3, action_heading_span=math.pi / 2
)
#: SMALL's candidate set in units of v_pref, speed-major, stop last.
SMALL_ACTIONS = [
    [0.0, -0.5],
    [0.5, 0.0],
    [0.0, 0.5],
    [0.0, -1.0],
    [1.0, 0.0],
    [0.0, 1.0],
    [0.0, 0.0],
]


def _params(net: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in net.state_dict().values()]


def _same_weights(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    pa, pb = _params(a), _params(b)
    return len(pa) == len(pb) and all(torch.equal(x, y) for x, y in zip(pa, pb, strict=True))


# -- the action set -------------------------------------------------------------------
def test_small_config_has_seven_actions_speed_major_with_stop_last():
    assert np.allclose(heading_offsets(SMALL), [-math.pi / 2, 0.0, math.pi / 2])
    assert np.allclose(unit_actions(SMALL), SMALL_ACTIONS, atol=1e-12)
    assert num_actions(SMALL) == 7
    assert CrowdNavEnv(SMALL).action_space.n == 7


def test_unsorted_speeds_keep_their_order():
    cfg = SMALL.replace(action_speeds=(1.0, 0.5))
    assert np.allclose(unit_actions(cfg)[1], [1.0, 0.0]) and np.allclose(
        unit_actions(cfg)[4], [0.5, 0.0]
    )


def test_one_heading_is_the_goal_direction():
    cfg = SMALL.replace(action_headings=1)
    assert heading_offsets(cfg).tolist() == [0.0]
    assert unit_actions(cfg).tolist() == [[0.5, 0.0], [1.0, 0.0], [0.0, 0.0]]
    assert num_actions(cfg) == 3


def test_default_set_has_46_actions():
    cfg = CrowdNavConfig()
    assert num_actions(cfg) == 46 == len(unit_actions(cfg))
    offs = heading_offsets(cfg)
    assert np.allclose(offs[[0, 4, 8]], [-math.pi / 3, 0.0, math.pi / 3])
    # action 44: full speed, leftmost heading
    assert np.allclose(unit_actions(cfg)[44], [0.5, math.sqrt(3) / 2])


@pytest.mark.parametrize(
    ("unit", "theta", "v_pref", "world"),
    [
        ([1.0, 0.0], math.pi / 2, 2.0, [0.0, 2.0]),  # straight on, goal to the north
        ([0.0, 1.0], math.pi / 2, 2.0, [-2.0, 0.0]),  # to the left of north is west
        ([1.0, 0.5], math.pi, 1.0, [-1.0, -0.5]),
        ([0.5, -0.5], 0.0, 3.0, [1.5, -1.5]),  # goal to the east: unrotated
        ([0.0, 1.0], -math.pi / 2, 0.5, [0.5, 0.0]),  # left of south is east
    ],
)
def test_to_world_rotates_by_the_goal_direction_and_scales_by_v_pref(unit, theta, v_pref, world):
    got = to_world(np.array([unit]), np.array([theta]), np.array([v_pref]))
    assert got.shape == (1, 2)
    assert np.allclose(got[0], world, atol=1e-12)


def test_clip_continuous_clips_the_norm_only():
    got = clip_continuous(np.array([[3.0, 4.0], [0.3, 0.4], [1.0, 1.0], [0.0, 0.0], [0.8, 0.0]]))
    h = 1 / math.sqrt(2)
    assert np.allclose(got, [[0.6, 0.8], [0.3, 0.4], [h, h], [0.0, 0.0], [0.8, 0.0]])


# -- which weight file each name loads, and what it takes from the record -------------
@pytest.mark.parametrize("name", ["cadrl", "sa-cadrl-none", "sa-cadrl-left", "sa-cadrl-right"])
def test_each_name_loads_its_own_weight_file(name):
    assert weights_path(name) == Path(agents.__file__).parent / "weights" / f"{name}.pt"
    policy = load_policy(name)
    shipped, _ = load_network(weights_path(name))
    assert _same_weights(policy.net, shipped)
    assert policy.name == name
    assert policy.config.norm == ("none" if name == "cadrl" else name.rsplit("-", 1)[1])


def test_shipped_weights_resolve_from_the_package_not_the_working_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert load_policy("sa-cadrl-none").name == "sa-cadrl-none"


def test_sa_cadrl_left_takes_its_files_lookahead_reward_and_window():
    # reward: norm_penalty -0.05 learnt; lookahead_reward: comfort 0.3, norm_penalty -0.25
    policy = load_policy("sa-cadrl-left")
    cfg = policy.config
    assert (cfg.comfort_distance, cfg.norm_penalty, cfg.penalty_interval) == (0.3, -0.25, 0.5)
    assert policy.norm_window == 0.5 and policy.lookahead.norm_window == 0.5


def test_cadrl_takes_its_files_reward_and_has_no_window():
    policy = load_policy("cadrl")
    assert (policy.config.comfort_distance, policy.config.norm_penalty) == (0.3, -0.25)
    assert policy.norm_window is None and policy.pair_lookahead.norm_window is None


def test_options_reach_the_policy_last():
    policy = load_policy(
        "sa-cadrl-right", lookahead_reward={"norm_penalty": -0.1}, norm_window=np.float64(2.0)
    )
    assert policy.config.norm_penalty == -0.1 and policy.config.comfort_distance == 0.3
    assert policy.norm_window == 2.0 and type(policy.norm_window) is float
    # CADRL has no norm: a norm_window would be ignored, and is refused
    # (test_user_mistakes.py); its other reward fields reach it.
    cadrl = load_policy("cadrl", lookahead_reward={"comfort_distance": 0.25})
    assert cadrl.norm_window is None and cadrl.pair_lookahead.norm_window is None
    assert cadrl.config.comfort_distance == 0.25


def test_the_config_given_is_the_one_used():
    cfg = SMALL.replace(num_slots=3)
    for name in ("orca", "sa-cadrl-none", "cadrl"):
        policy = load_policy(name, cfg)
        assert policy.config.action_headings == 3 and len(policy.unit_actions) == 7
    assert load_policy("orca", cfg).config == cfg


@pytest.mark.parametrize(("name", "cadrl"), [("sa-cadrl-left", False), ("cadrl", True)])
def test_untrained_networks_come_from_the_seed_and_the_configs_slots(name, cadrl):
    cfg = CrowdNavConfig(num_slots=2)
    policy = load_policy(name, cfg, untrained=True)
    assert _same_weights(policy.net, fresh_network(cadrl, 2, 0))
    seeded = load_policy(name, cfg, untrained=True, seed=7)
    assert _same_weights(seeded.net, fresh_network(cadrl, 2, 7))
    assert not _same_weights(seeded.net, policy.net)
    if not cadrl:
        assert policy.net.num_slots == 2
    # A fresh network takes config's reward: the default comfort distance 0.2 m.
    assert policy.config.comfort_distance == 0.2
    assert policy.config.norm == ("none" if cadrl else "left")


def test_seed_bounds():
    load_policy("cadrl", untrained=True, seed=2**63 - 1)
    load_policy("cadrl", untrained=True, seed=0)
    for bad in (-1, 2**63, 1.0):
        with pytest.raises(ValueError) as err:
            load_policy("cadrl", untrained=True, seed=bad)
        assert str(err.value) == (
            f"load_policy('cadrl'): seed {bad!r}; allowed: an integer in [0, 2**63)"
        )


# -- refusals, by their exact words ----------------------------------------------------
def test_an_unknown_name_lists_every_name():
    with pytest.raises(ValueError) as err:
        load_policy("sa-cadrl")
    assert str(err.value) == (
        "unknown policy 'sa-cadrl'; allowed: orca, cadrl, sa-cadrl-none, sa-cadrl-left, "
        "sa-cadrl-right"
    )


@pytest.mark.parametrize(
    ("option", "value", "what"),
    [
        ("weights", "w.pt", "network"),
        ("untrained", True, "network"),
        ("lookahead_reward", {"norm_penalty": -0.1}, "lookahead"),
        ("norm_window", 1.0, "lookahead"),
        ("seed", 3, "network"),
    ],
)
def test_orca_refuses_each_network_and_lookahead_option(option, value, what):
    with pytest.raises(ValueError) as err:
        load_policy("orca", **{option: value})
    assert str(err.value) == (
        f"load_policy('orca'): ORCA has no {what} to take {option} (got {option}={value!r}); "
        f"allowed: {option} left at its default for 'orca'"
    )


def test_a_seed_without_untrained_is_refused():
    for untrained in (False, np.False_):
        with pytest.raises(ValueError, match=r"seed=3 without untrained=True"):
            load_policy("sa-cadrl-none", seed=3, untrained=untrained)


def test_untrained_must_be_a_bool_not_an_int():
    with pytest.raises(TypeError) as err:
        load_policy("cadrl", untrained=1)
    assert str(err.value) == "load_policy('cadrl'): untrained 1; allowed: True or False"
    assert load_policy("cadrl", untrained=np.True_).net is not None


def test_weights_of_another_type_are_refused_by_type():
    with pytest.raises(TypeError, match=r"^load_policy\('cadrl'\): weights: got int 5; "):
        load_policy("cadrl", weights=5)


def test_a_config_that_is_not_one_is_refused_by_type():
    with pytest.raises(TypeError, match=r"^load_policy\('orca'\): config: got dict "):
        load_policy("orca", {"num_agents": 2})


def test_weights_and_untrained_together():
    with pytest.raises(ValueError, match=r"weights='w.pt' and untrained=True; allowed: one"):
        load_policy("cadrl", weights="w.pt", untrained=True)


def test_a_bad_norm_window_is_refused_before_loading(tmp_path):
    with pytest.raises(ValueError, match=r"^norm_window 0; allowed: None or a number"):
        load_policy("sa-cadrl-none", weights=tmp_path / "missing.pt", norm_window=0)


def test_a_missing_weight_file_given_is_named_as_given(tmp_path):
    missing = tmp_path / "missing.pt"
    with pytest.raises(FileNotFoundError) as err:
        load_policy("sa-cadrl-none", weights=missing)
    assert str(err.value) == f"weight file not found: {missing}"


def _save(tmp_path: Path, net: torch.nn.Module, name: str = "w.pt", **meta: Any) -> Path:
    return save_network(net, tmp_path / name, meta)


@pytest.mark.parametrize(
    ("net", "trained", "asked", "advice"),
    [
        ("sym", "left", "sa-cadrl-right", "load it as sa-cadrl-left"),
        ("sym", "none", "sa-cadrl-left", "load it as sa-cadrl-none"),
        ("cadrl", "none", "sa-cadrl-left", "load it as cadrl"),
        ("cadrl", "left", "cadrl", "no policy loads a CADRL network trained with a norm"),
    ],
)
def test_a_file_trained_with_another_norm_is_refused_with_advice(
    tmp_path, net, trained, asked, advice
):
    network = fresh_network(net == "cadrl", 3, 0)
    path = _save(tmp_path, network, norm=trained)
    norm = "none" if asked == "cadrl" else asked.rsplit("-", 1)[1]
    with pytest.raises(ValueError) as err:
        load_policy(asked, weights=path)
    assert str(err.value).startswith(
        f"{path}: trained with norm {trained!r}; policy {asked!r} acts with norm {norm!r}; {advice}"
    )


def test_a_file_with_its_norm_loads_with_its_weights(tmp_path):
    net = fresh_network(False, 3, 4)
    path = _save(tmp_path, net, norm="right", lookahead={"norm_window": 0.25})
    policy = load_policy("sa-cadrl-right", weights=str(path))
    assert _same_weights(policy.net, net) and policy.norm_window == 0.25
    # A file that records no reward takes config's.
    assert policy.config.comfort_distance == 0.2 and policy.config.norm_penalty == -0.25


def test_a_network_of_the_wrong_kind_is_refused(tmp_path):
    path = _save(tmp_path, fresh_network(True, 1, 0))
    with pytest.raises(ValueError) as err:
        load_policy("sa-cadrl-none", weights=path)
    assert str(err.value) == (
        f"{path}: holds a CADRLValueNet; policy 'sa-cadrl-none' needs a SymmetricValueNet"
    )
    path = _save(tmp_path, fresh_network(False, 3, 0), "s.pt")
    with pytest.raises(ValueError, match=r"holds a SymmetricValueNet; policy 'cadrl' needs a "):
        load_policy("cadrl", weights=path)


def test_the_kind_is_judged_before_the_slots_with_advice_from_the_recorded_norm(tmp_path):
    """A 2-slot symmetric network (norm none) asked for as cadrl, whose config has 3
    slots: the refusal names the kind and the policy that loads it, not the slot count
    (advice that would only lead to this refusal); a 2-slot CADRL network's own refusal
    is its kind too."""
    path = _save(tmp_path, fresh_network(False, 2, 0), norm="none")
    with pytest.raises(ValueError) as err:
        load_policy("cadrl", weights=path)
    assert str(err.value) == (
        f"{path}: holds a SymmetricValueNet; policy 'cadrl' needs a CADRLValueNet; "
        "load it as sa-cadrl-none"
    )


def test_a_file_recording_a_norm_no_policy_has_is_refused_naming_the_norms(tmp_path):
    path = _save(tmp_path, fresh_network(False, 3, 0), norm="up")
    with pytest.raises(ValueError) as err:
        load_policy("sa-cadrl-left", weights=path)
    assert str(err.value) == (
        f"{path}: trained with norm 'up'; policy 'sa-cadrl-left' acts with norm 'left'; "
        "no policy acts with that norm; allowed norms: 'none', 'left', 'right'"
    )


@pytest.mark.parametrize("name", [np.array(["cadrl"]), np.array(["cadrl", "orca"]), 5, None])
def test_a_name_that_is_not_a_string_is_an_unknown_policy(name):
    """A one-element array would pass the membership test elementwise, a longer one
    fail in it with numpy's ambiguous truth value."""
    with pytest.raises(ValueError, match=r"^unknown policy .*; allowed: orca, cadrl, "):
        load_policy(name)


def test_a_network_with_other_slots_is_refused(tmp_path):
    path = _save(tmp_path, fresh_network(False, 2, 0))
    with pytest.raises(ValueError, match=r"has 2 neighbour slots but the env has num_slots=3"):
        load_policy("sa-cadrl-none", weights=path)
    assert load_policy("sa-cadrl-none", CrowdNavConfig(num_slots=2), weights=path).net


def test_bad_records_are_refused_naming_the_file(tmp_path):
    net = fresh_network(False, 3, 0)
    path = _save(tmp_path, net, reward={"speed": 1.0})
    with pytest.raises(ValueError) as err:
        load_policy("sa-cadrl-none", weights=path)
    assert str(err.value) == (
        f"{path}: metadata 'reward' must map reward fields to values; allowed fields: "
        "goal_tolerance, comfort_distance, reward_goal, reward_collision, proximity_penalty, "
        "norm_penalty, penalty_interval; got {'speed': 1.0}"
    )
    path = _save(tmp_path, net, lookahead_reward={"norm_penalty": "x"})
    with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}: recorded training reward "):
        load_policy("sa-cadrl-none", weights=path)
    path = _save(tmp_path, net, lookahead={"norm_window": 0.5, "horizon": 2.0})
    with pytest.raises(ValueError, match=r"metadata 'lookahead' must map 'norm_window' to sec"):
        load_policy("sa-cadrl-none", weights=path)
    path = _save(tmp_path, net, lookahead={"norm_window": 20})
    with pytest.raises(ValueError) as err:
        load_policy("sa-cadrl-none", weights=path)
    assert str(err.value).startswith(f"{path}: metadata 'lookahead': norm_window 20; allowed")


def test_the_files_lookahead_reward_overrides_its_reward(tmp_path):
    path = _save(
        tmp_path,
        fresh_network(False, 3, 0),
        reward={"norm_penalty": -0.05, "comfort_distance": 0.25},
        lookahead_reward={"norm_penalty": -0.2},
    )
    cfg = load_policy("sa-cadrl-none", weights=path).config
    assert (cfg.norm_penalty, cfg.comfort_distance) == (-0.2, 0.25)


def test_a_bad_lookahead_reward_option_is_refused():
    with pytest.raises(ValueError, match=r"^lookahead_reward must map reward fields.*got \['x'\]"):
        load_policy("cadrl", lookahead_reward=["x"])
    with pytest.raises(ValueError, match=r"^load_policy\('cadrl'\): lookahead_reward is invalid"):
        load_policy("cadrl", lookahead_reward={"comfort_distance": "far"})


# -- the Policy base: actions and observations -----------------------------------------
class _Fixed(Policy):
    """Returns ``out`` from act_batch whatever it is asked."""

    def __init__(self, out: Any, config: CrowdNavConfig = SMALL) -> None:
        super().__init__(config)
        self.out = out

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return self.out


def _obs(batch: int = 1) -> np.ndarray:
    """Valid joint states of SMALL (one virtual neighbour)."""
    obs = np.zeros((batch, EGO_DIM + 8))
    obs[:, DG], obs[:, VPREF], obs[:, R] = 2.0, 1.0, 0.3
    return obs


def test_act_passes_valid_indices_and_refuses_one_past_the_end():
    assert _Fixed(np.array([6])).act(_obs()[0]) == 6
    with pytest.raises(ValueError) as err:
        _Fixed(np.array([7])).act(_obs()[0])
    assert str(err.value) == (
        "_Fixed: act_batch returned action 7 for joint state 0; allowed: integer action "
        "indices of shape (1,) in [0, 7)"
    )
    out = np.zeros(17, dtype=np.int64)
    out[16] = 7
    with pytest.raises(ValueError, match=r"returned action 7 for joint state 16; allowed"):
        _Fixed(out).act(_obs(17))


def test_a_named_policy_is_named():
    policy = _Fixed(np.array([-1]))
    policy.name = "mine"
    with pytest.raises(ValueError, match=r"^mine: act_batch returned action -1 for joint st"):
        policy.act(_obs())


def test_continuous_outputs_are_checked_to_one_v_pref():
    cfg = SMALL.replace(action_type="continuous")
    got = _Fixed(np.array([[1.0, -1.0]]), cfg).act(_obs()[0])
    assert got.tolist() == [1.0, -1.0] and got.dtype == np.float32
    with pytest.raises(ValueError) as err:
        _Fixed(np.array([[1.5, 0.0]]), cfg).act(_obs()[0])
    assert "returned velocity [1.5, 0.0] for joint state 0; allowed:" in str(err.value)
    # indices in a continuous config are their candidates' velocities
    got = _Fixed(np.array([2, 3]), cfg).act(_obs(2))
    assert np.allclose(got, [[0.0, 0.5], [0.0, -1.0]]) and got.dtype == np.float32


def test_observations_of_the_wrong_length_or_not_finite():
    with pytest.raises(ValueError) as err:
        _Fixed(np.array([0])).act(np.zeros(15))
    assert str(err.value) == (
        "policy: observation shape (15,); allowed: (14,) or (batch, 14) (6 + 8 * 1 neighbour slots)"
    )
    obs = _obs()
    obs[0, 2] = np.inf
    with pytest.raises(ValueError, match=r"^policy: observation contains NaN or inf$"):
        _Fixed(np.array([0])).act(obs)


def test_a_real_neighbour_of_radius_0_is_named_even_at_the_goal():
    obs = _obs()
    obs[0, DG] = 0.0  # at its goal: a valid d_g
    obs[0, EGO_DIM + BON] = 1.0  # a real neighbour ...
    obs[0, EGO_DIM + OR] = 0.0  # ... of radius 0
    with pytest.raises(ValueError) as err:
        _Fixed(np.array([0])).act(obs)
    assert str(err.value) == (
        "policy: observation 0's neighbour block 0 (b~on = 1) has radius r~ (entry 10) 0.0; "
        "allowed: > 0 m for a real neighbour"
    )


def test_a_bad_v_pref_in_a_large_batch_is_named():
    obs = _obs(17)
    obs[16, VPREF] = 0.0
    with pytest.raises(ValueError, match=r"observation 16's ego block has v_pref \(entry 1\) 0.0"):
        _Fixed(np.zeros(17, dtype=np.int64)).act(obs)


def test_world_velocities_follow_each_agents_goal_direction_and_v_pref():
    world = World(
        SMALL.replace(num_agents=2),
        Case(
            start=[[0.0, 0.0], [5.0, 5.0]],
            goal=[[0.0, 4.0], [5.0, -5.0]],
            radius=[0.3, 0.3],
            v_pref=[2.0, 0.5],
        ),
    )
    # agent 0 (goal north, 2 m/s): full speed straight; agent 1 (goal south, 0.5 m/s):
    # full speed to the left, which is east
    vel = _Fixed(np.array([4, 5])).velocities(world, np.array([0, 1]))
    assert np.allclose(vel, [[0.0, 2.0], [0.5, 0.0]], atol=1e-12)


# -- output paths ---------------------------------------------------------------------
def test_file_in_the_way(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("")
    assert file_in_the_way(afile) == afile
    assert file_in_the_way(afile / "sub" / "deeper") == afile
    assert file_in_the_way(tmp_path / "new" / "sub") is None
    assert file_in_the_way(tmp_path) is None


# -- SB3 model files --------------------------------------------------------------------
def test_model_source_resolves_as_sb3_does(tmp_path):
    given = tmp_path / "m"
    with pytest.raises(FileNotFoundError) as err:
        model_source(given)
    assert str(err.value) == f"VLearning.load: no such file: {given} (nor {given}.zip)"
    with pytest.raises(FileNotFoundError) as err:
        model_source(tmp_path / "m.zip")
    assert str(err.value) == f"VLearning.load: no such file: {tmp_path / 'm.zip'}"
    Path(f"{given}.zip").write_bytes(b"zip")
    assert model_source(given) == (Path(f"{given}.zip"), f"{given}.zip")
    given.write_bytes(b"plain")
    assert model_source(str(given)) == (given, str(given))
    folder = tmp_path / "d"
    folder.mkdir()
    with pytest.raises(ValueError) as err:
        model_source(folder)
    assert str(err.value) == (
        f"VLearning.load: {folder} is a folder; allowed: a .zip written by VLearning.save"
    )


def test_a_file_object_is_read_once_and_rewound():
    source, name = model_source(io.BytesIO(b"abc"))
    assert name == "the file object" and source.read() == b"abc"
    assert rewind(source).read() == b"abc"


def test_read_model_names_a_weight_file_and_a_pytorch_file(tmp_path):
    with pytest.raises(ValueError, match=r"is a weight file, not a model; load it with agents"):
        read_model(weights_path("cadrl"), "w.pt", None)
    other = tmp_path / "other.pt"
    torch.save({"format": "mine", "x": torch.zeros(2)}, other)
    with pytest.raises(ValueError, match=r"^VLearning.load: o is a PyTorch file, not a model"):
        read_model(other, "o", None)
    # the same bytes from a file object, read after the checks rewind it
    with pytest.raises(ValueError, match=r"is a weight file, not a model"):
        read_model(io.BytesIO(weights_path("cadrl").read_bytes()), "w", None)


def test_read_model_names_another_algorithms_model_and_a_zip_without_one(tmp_path):
    path = tmp_path / "ppo.zip"
    save_to_zip_file(path, data={"policy_class": torch.nn.Linear}, params={"policy": {}})
    with pytest.raises(ValueError) as err:
        read_model(path, "ppo.zip", None)
    assert str(err.value).startswith(
        "VLearning.load: ppo.zip is another algorithm's model (policy Linear), not VLearning's"
    )
    path = tmp_path / "bare.zip"
    save_to_zip_file(path, data={"policy_class": torch.nn.Linear}, params={"x": {}})
    with pytest.raises(ValueError, match=r"is a zip without a saved model's data and policy"):
        read_model(path, "bare.zip", None)
    path = tmp_path / "plain.zip"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("data", "{not json")
    with pytest.raises(ValueError, match=r"^VLearning.load: plain.zip is corrupt \("):
        read_model(path, "plain.zip", None)


def test_first_line():
    assert _first_line(ValueError("short\nmore")) == "ValueError: short"
    assert _first_line(ValueError("")) == "ValueError"
    assert _first_line(ValueError("x" * 121)) == "ValueError"
    assert _first_line(ValueError("x" * 120)) == "ValueError: " + "x" * 120


def test_config_differences_lists_theirs_then_ours():
    assert config_differences(CrowdNavConfig(), CrowdNavConfig(num_slots=2), "model") == (
        "num_slots 2 (model: 3)"
    )
    assert config_differences(CrowdNavConfig(), CrowdNavConfig(), "model") == ""


def _data(slots: int, n: int) -> dict[str, Any]:
    dim = EGO_DIM + 8 * slots
    return {
        "env_config": {"num_slots": slots},
        "observation_space": spaces.Box(-np.inf, np.inf, (dim,)),
        "action_space": spaces.Discrete(n),
    }


def test_check_load_env_names_slots_and_action_counts():
    env = CrowdNavEnv(CrowdNavConfig())
    check_load_env("m.zip", _data(3, 46), env)
    with pytest.raises(ValueError) as err:
        check_load_env("m.zip", _data(2, 46), env)
    assert str(err.value) == (
        "VLearning.load: m.zip was trained with num_slots 2, joint states of 22 values; the "
        "env has num_slots 3, 30 values; allowed: an env with the model's slot count "
        "(num_slots=2)"
    )
    with pytest.raises(ValueError) as err:
        check_load_env("m.zip", _data(3, 7), env)
    assert str(err.value).startswith(
        "VLearning.load: m.zip chooses among 7 candidate actions; the env has 46; allowed"
    )
    with pytest.raises(ValueError, match=r"needs the env's Discrete candidate set"):
        check_load_env("m.zip", _data(3, 46), CrowdNavEnv(CrowdNavConfig(action_type="continuous")))


class _NotCrowdNav(gym.Env):
    observation_space = spaces.Box(-np.inf, np.inf, (30,))
    action_space = spaces.Discrete(46)
    config = {"num_slots": 3}

    def reset(self, *, seed=None, options=None):
        return np.zeros(30, dtype=np.float32), {}

    def step(self, action):
        return np.zeros(30, dtype=np.float32), 0.0, False, False, {}


def test_crowdnav_config_needs_every_env_of_a_vec_env_to_be_crowdnav():
    venv = DummyVecEnv([lambda: CrowdNavEnv(CrowdNavConfig()), _NotCrowdNav])
    with pytest.raises(ValueError, match=r"^VLearning needs a CrowdNav env"):
        crowdnav_config(venv)


def test_crowdnav_config_names_the_env_whose_config_differs():
    venv = DummyVecEnv(
        [lambda: CrowdNavEnv(CrowdNavConfig()), lambda: CrowdNavEnv(CrowdNavConfig(dt=0.2))]
    )
    with pytest.raises(ValueError) as err:
        crowdnav_config(venv)
    assert str(err.value).startswith(
        "VLearning: the VecEnv's env 1 has another config than env 0: dt 0.2 (env 0: 0.1); "
    )


def test_crowdnav_config_refuses_transformed_observations():
    env = CrowdNavEnv(CrowdNavConfig())
    assert crowdnav_config(env) == CrowdNavConfig()
    assert crowdnav_config(VecNormalize(DummyVecEnv([lambda: env]), norm_obs=False))
    with pytest.raises(ValueError, match=r"pass through VecNormalize \(norm_obs=True\)"):
        crowdnav_config(VecNormalize(DummyVecEnv([lambda: env]), norm_obs=True))
    wrapped = gym.wrappers.TransformObservation(env, lambda o: o, env.observation_space)
    with pytest.raises(ValueError, match=r"pass through TransformObservation; allowed"):
        crowdnav_config(wrapped)
    assert crowdnav_config(gym.wrappers.RecordEpisodeStatistics(env)) == CrowdNavConfig()
    # Stacked frames: named, not left to the network's shape check.
    with pytest.raises(ValueError, match=r"pass through VecFrameStack; allowed"):
        crowdnav_config(VecFrameStack(DummyVecEnv([lambda: env]), 2))
    assert crowdnav_config(VecMonitor(DummyVecEnv([lambda: env]))) == CrowdNavConfig()
