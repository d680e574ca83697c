"""Mistakes a user audit made with the public API: each is refused where it is made, with
a message naming what was given and what is allowed, instead of a silent wrong result
or an error from deep inside numpy, torch or Stable-Baselines3."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

# The brisk env and smallest model of the V-learning tests, shared rather than copied.
from test_vlearning import brisk_env, tiny_model

import agents
import crowdnav_gym  # noqa: F401  (registers CrowdNav-v0)
from agents.networks import CADRLValueNet, fresh_network
from agents.sb3 import ValueNetPolicy, VLearning
from agents.value_policy import CADRLPolicy, SACADRLPolicy
from agents.weights_io import load_network

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def obs() -> np.ndarray:
    return gym.make("CrowdNav-v0").reset(seed=0)[0]


@pytest.fixture(scope="module")
def saved_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A VLearning zip of one neighbour slot (joint states of 14, not the default 30)."""
    path = tmp_path_factory.mktemp("model") / "model.zip"
    tiny_model(brisk_env(), init_cases=0).save(path)
    return path


# -- 1. the smoothness costs, set after construction -----------------------------------
@pytest.mark.parametrize("field", ["turn_cost", "speed_cost"])
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -5.0, "x", 1e3, True])
def test_a_bad_smoothness_cost_set_is_refused_by_name(field, bad, obs):
    policy = agents.load_policy("sa-cadrl-right")
    with pytest.raises(ValueError) as err:
        setattr(policy, field, bad)
    message = str(err.value)
    assert message.startswith(f"sa-cadrl-right: {field} {bad!r}; allowed: a number in [0, 100]")
    # Refused, not half set: the policy acts with the cost it had.
    assert getattr(policy, field) == 1.0 and policy.act(obs) == agents.load_policy(
        "sa-cadrl-right"
    ).act(obs)


def test_costs_set_act_as_the_same_costs_given_to_the_constructor(obs):
    cfg = agents.load_policy("sa-cadrl-right").config
    net = agents.load_policy("sa-cadrl-right").net
    given = SACADRLPolicy(net, cfg, turn_cost=0.5, speed_cost=0.0)
    set_later = SACADRLPolicy(net, cfg)
    set_later.turn_cost, set_later.speed_cost = np.float64(0.5), 0
    assert (type(set_later.turn_cost), type(set_later.speed_cost)) == (float, float)
    # Joint states of an agent under way, where both costs apply.
    env = gym.make("CrowdNav-v0")
    moving = [env.reset(seed=1)[0]]
    for _ in range(4):
        moving.append(env.step(given.act(moving[-1]))[0])
    js = np.stack([obs, *moving])
    q = set_later.action_values(js)
    assert np.array_equal(given.action_values(js), q)
    assert np.array_equal(given.act(js), set_later.act(js))
    # The costs set are the ones scored with, not the defaults.
    assert not np.array_equal(q, SACADRLPolicy(net, cfg).action_values(js))


# -- 2. a value policy given something that is not its network -------------------------
@pytest.mark.parametrize("cls", [SACADRLPolicy, CADRLPolicy])
def test_a_value_policy_given_a_non_network_names_it(cls):
    with pytest.raises(TypeError) as err:
        cls("net")
    message = str(err.value)
    assert "net: got str 'net'; allowed: None (a fresh network) or a value network" in message
    assert "torch.nn.Module" in message and "load_network(path)" in message


def test_sa_cadrl_given_the_cadrl_network_says_where_it_acts():
    with pytest.raises(ValueError) as err:
        SACADRLPolicy(CADRLValueNet())
    message = str(err.value)
    assert "got CADRLValueNet with num_slots None; allowed: a multiagent value network" in message
    assert "CADRLPolicy" in message and "num_slots=None" not in message
    with pytest.raises(ValueError, match=r"got Linear with no num_slots; allowed"):
        SACADRLPolicy(torch.nn.Linear(30, 1))


def test_cadrl_given_a_multiagent_network_says_where_it_acts():
    with pytest.raises(ValueError) as err:
        CADRLPolicy(fresh_network(False, 3))
    message = str(err.value)
    assert "got SymmetricValueNet with num_slots 3; allowed: a two-agent network" in message
    assert "SACADRLPolicy" in message
    # A network of one slot takes the pairs CADRL scores.
    CADRLPolicy(fresh_network(False, 1))


# -- 3. norm options for a policy without a norm ---------------------------------------
@pytest.mark.parametrize("name", ["cadrl", "sa-cadrl-none"])
def test_norm_options_a_policy_without_a_norm_would_ignore_are_refused(name):
    with pytest.raises(ValueError) as err:
        agents.load_policy(name, lookahead_reward={"norm_penalty": -0.25}, norm_window=1)
    message = str(err.value)
    assert message.startswith(
        f"load_policy({name!r}): lookahead_reward 'norm_penalty' (got -0.25) and "
        "norm_window (got 1) would be ignored"
    )
    assert "charges no R_norm; allowed: norm_window None" in message
    assert "comfort_distance" in message and "penalty_interval" in message
    with pytest.raises(ValueError, match=r"norm_window \(got 0\.5\) would be ignored"):
        agents.load_policy(name, norm_window=0.5)
    with pytest.raises(ValueError, match=r"^load_policy\(.*\): lookahead_reward 'norm_penalty'"):
        agents.load_policy(name, lookahead_reward={"norm_penalty": -0.1, "comfort_distance": 0.2})


def test_reward_fields_that_score_cadrl_are_still_taken():
    fields = {"comfort_distance": 0.25, "reward_collision": -0.3, "penalty_interval": 0.4}
    cadrl = agents.load_policy("cadrl", lookahead_reward=fields)
    assert {k: getattr(cadrl.config, k) for k in fields} == fields
    assert cadrl.norm_window is None
    # A norm policy takes the norm options as before.
    right = agents.load_policy("sa-cadrl-right", lookahead_reward={"norm_penalty": -0.1})
    assert right.config.norm_penalty == -0.1


# -- 4. a weight file that is not one --------------------------------------------------
def test_a_folder_given_as_weights_is_called_a_folder(tmp_path):
    with pytest.raises(ValueError) as err:
        agents.load_policy("sa-cadrl-right", weights=tmp_path)
    assert str(err.value) == (
        f"{tmp_path} is a folder (directory), not a weight file; allowed: a .pt weight file "
        "written by agents.weights_io.save_network"
    )


def test_the_training_record_given_as_weights_points_to_the_weight_file_beside_it():
    record = agents.weights_path("sa-cadrl-right").with_suffix(".json")
    with pytest.raises(ValueError) as err:
        agents.load_policy("sa-cadrl-right", weights=record)
    message = str(err.value)
    assert message.startswith(f"{record} is not a readable weight file: it is JSON text")
    assert "training record" in message
    assert message.endswith(f"pass the .pt beside it: {agents.weights_path('sa-cadrl-right')}")
    assert "weights_only" not in message


def test_text_and_records_without_a_weight_file_are_named_as_what_they_are(tmp_path):
    record = tmp_path / "run.json"
    record.write_text('{"episodes": 3}')
    with pytest.raises(ValueError, match=r"run\.json .*training record.*; allowed: a \.pt"):
        load_network(record)
    notes = tmp_path / "notes.pt"
    notes.write_text("weights go here\n")
    with pytest.raises(ValueError, match=r"notes\.pt .*: it is a text file.*allowed: a \.pt"):
        load_network(notes)
    empty = tmp_path / "empty.pt"
    empty.write_bytes(b"")
    with pytest.raises(ValueError, match=r"empty\.pt .*: it is empty \(0 bytes\)"):
        load_network(empty)


class _MakesAFolder:
    """Unpickled, it would make a folder: a stand-in for code a file runs on loading."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        return (os.mkdir, (self.path,))


def test_a_file_torch_cannot_unpickle_safely_is_refused_without_unsafe_advice(tmp_path):
    module = tmp_path / "module.pt"
    torch.save(CADRLValueNet(), module)  # the whole module, not save_network's dict
    marker = tmp_path / "ran"
    code = tmp_path / "code.pt"
    torch.save({"state_dict": _MakesAFolder(str(marker))}, code)
    binary = tmp_path / "binary.pt"
    binary.write_bytes(bytes(range(256)) * 4)
    for path, part in (
        (module, "pickles Python objects (agents.networks.CADRLValueNet)"),
        (code, "pickles Python objects (posix.mkdir)" if os.name == "posix" else "pickles"),
        (binary, "corrupt, truncated or not written by save_network (UnpicklingError)"),
    ):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # torch's note on the pickle protocol
            with pytest.raises(ValueError) as err:
                load_network(path)
        message = str(err.value)
        assert message.startswith(f"{path} is not a readable weight file: ") and part in message
        assert "weights_only" not in message and "\n" not in message and len(message) < 400
        assert message.endswith(
            "allowed: a .pt weight file written by agents.weights_io.save_network"
        )
    assert not marker.exists()  # still loaded weights-only: nothing in the file ran


# -- 5. VLearning given another policy -------------------------------------------------
@pytest.mark.parametrize("policy", ["MlpPolicy", "ValueNetPolicyy", "CnnPolicy", None])
def test_vlearning_given_another_policy_names_the_one_it_takes(policy):
    with pytest.raises(ValueError) as err:
        VLearning(policy, gym.make("CrowdNav-v0"))
    assert str(err.value).startswith(
        f"VLearning policy {policy!r}; allowed: 'ValueNetPolicy' (or the class "
        "agents.sb3.ValueNetPolicy or a subclass of it)"
    )


def test_vlearning_given_sb3s_policy_class_names_it():
    from stable_baselines3.common.policies import ActorCriticPolicy

    with pytest.raises(
        ValueError, match=r"^VLearning policy <class .*ActorCriticPolicy'>; allowed"
    ):
        VLearning(ActorCriticPolicy, gym.make("CrowdNav-v0"))


def test_vlearning_takes_its_policy_by_name_class_and_subclass():
    class Mine(ValueNetPolicy):
        pass

    for policy in ("ValueNetPolicy", ValueNetPolicy, Mine):
        model = VLearning(policy, brisk_env(), init_cases=0)
        assert type(model.policy) is (Mine if policy is Mine else ValueNetPolicy)


# -- 6. another algorithm's load of a VLearning model ----------------------------------
@pytest.mark.parametrize("algo", ["PPO", "A2C"])
def test_another_algorithms_load_of_a_vlearning_model_points_to_vlearning_load(algo, saved_model):
    import stable_baselines3

    with pytest.raises(TypeError) as err:
        getattr(stable_baselines3, algo).load(saved_model)
    message = str(err.value)
    assert message.startswith("ValueNetPolicy: unexpected argument(s) use_sde, another SB3")
    assert "A model saved by VLearning loads with agents.sb3.VLearning.load(path)" in message
    assert "SymmetricFeaturesExtractor" in message
    # The zip loads as it should.
    assert isinstance(VLearning.load(saved_model), VLearning)


def test_dqn_load_of_a_vlearning_model_points_to_vlearning_load(saved_model):
    from stable_baselines3 import DQN

    with pytest.raises(ValueError) as err:
        DQN.load(saved_model)
    message = str(err.value)
    assert message.startswith("observation space (14,) does not match the config's joint")
    assert "agents.sb3.VLearning.load(path)" in message


def test_a_misspelt_policy_argument_is_listed_with_the_allowed_ones():
    with pytest.raises(TypeError) as err:
        VLearning("ValueNetPolicy", brisk_env(), init_cases=0, policy_kwargs={"horizn": 2.0})
    message = str(err.value)
    assert message.startswith("ValueNetPolicy: unexpected argument(s) horizn; allowed: network, ")
    assert "horizon, turn_cost, speed_cost" in message
    # Not the advice for another algorithm's settings: a typo has nothing to do with PPO.
    assert "PPO" not in message and "action distribution" not in message


# -- 7. submodules as dotted names after a bare `import agents` ------------------------
def _fresh_python(code: str) -> subprocess.CompletedProcess[str]:
    """``code`` run by a new interpreter with this checkout first on its path, which it
    gets as ``sys.argv[1]``."""
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)
    return subprocess.run(
        [sys.executable, "-c", code, str(ROOT)],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": path},
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_the_documented_submodules_are_reachable_after_a_bare_import():
    code = """
import sys
from pathlib import Path
import agents

# This checkout's package, not an installed one.
assert Path(agents.__file__).resolve().parent == Path(sys.argv[1]) / "agents", agents.__file__
lazy = ["weights_io", "evaluation", "sb3", "value_policy", "lookahead", "networks",
        "rollout", "training", "orca", "fast_inference"]
# Not imported by `import agents` itself: they load torch and Stable-Baselines3.
assert not [m for m in lazy if "agents." + m in sys.modules], sorted(sys.modules)
print(agents.weights_io.load_network.__name__, agents.evaluation.evaluate.__name__,
      agents.sb3.VLearning.__name__, agents.value_policy.SACADRLPolicy.__name__,
      agents.lookahead.Lookahead.__name__)
assert agents.weights_io is sys.modules["agents.weights_io"]
assert all(m in dir(agents) for m in lazy)
assert not hasattr(agents, "no_such_module")
try:
    agents.lookahead_bse
except AttributeError as err:
    assert str(err) == "module 'agents' has no attribute 'lookahead_bse'", err
else:
    raise AssertionError("agents.lookahead_bse resolved")
"""
    done = _fresh_python(code)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == [
        "load_network",
        "evaluate",
        "VLearning",
        "SACADRLPolicy",
        "Lookahead",
    ]


# -- Algorithm 1's experience sets, given pairs that do not pair up ---------------------
def test_an_experience_set_refuses_states_and_values_that_do_not_pair_up():
    from agents.sb3.experience import ExperienceSet

    e = ExperienceSet(10, 4)
    with pytest.raises(ValueError, match=r"states \(3, 4\) and values \(\); allowed: \(m, 4\)"):
        e.add(np.zeros((3, 4)), np.float32(1.0))  # one value, which numpy would broadcast
    with pytest.raises(ValueError, match=r"states \(3, 5\) and values \(3,\)"):
        e.add(np.zeros((3, 5)), np.zeros(3))
    with pytest.raises(ValueError, match=r"states \(3, 4\) and values \(2,\)"):
        e.add(np.zeros((3, 4)), np.zeros(2))
    assert len(e) == 0  # nothing half-stored
    e.add(np.ones((3, 4)), np.arange(3.0))
    assert len(e) == 3 and list(e.values[:3]) == [0.0, 1.0, 2.0]


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_find_values_refuses_an_n_step_that_is_not_a_count_of_steps(bad):
    from agents.rollout import simulate
    from agents.sb3.experience import find_values
    from crowdnav_gym import scenarios
    from crowdnav_gym.config import CrowdNavConfig

    cfg = CrowdNavConfig(num_agents=2, num_slots=1)
    ro = simulate(scenarios.passing(), agents.load_policy("orca", cfg), cfg, record_states=True)
    with pytest.raises(ValueError, match=rf"find_values n_step {bad!r}; allowed: None or an"):
        find_values(ro, cfg, 0.9, lambda x: np.zeros(len(x)), n_step=bad)
    assert len(find_values(ro, cfg, 0.9, lambda x: np.zeros(len(x)), n_step=1)[0]) > 0
