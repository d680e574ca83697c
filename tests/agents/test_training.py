import json

import gymnasium as gym
import pytest
import torch

import agents
from agents.sb3 import VLearning
from agents.training import train
from agents.value_policy import LOOKAHEAD_COMFORT_DISTANCE
from crowdnav_gym.config import CrowdNavConfig

SMALL_ENV = {"area_size": 6.0, "min_travel": 3.0, "v_pref_range": (0.8, 1.2), "time_limit": 12.0}
TINY = {
    "init_cases": 3,
    "init_epochs": 1,
    "cases_per_episode": 1,
    "gradient_steps": 2,
    "eval_interval": 100,
    "num_validation_cases": 1,
}


@pytest.mark.slow
def test_a_run_resumes_from_its_checkpoint_with_the_commands_settings(tmp_path):
    out = tmp_path / "net.pt"
    first = train(out, norm="right", agents=2, episodes=2, algo_kwargs=TINY, env_kwargs=SMALL_ENV)
    assert first["episodes"] == 2 and first["resumed_at_episode"] == 0
    assert out.exists() and out.with_suffix(".zip").exists()
    # The same call with more episodes continues the checkpoint with the new settings.
    more = {**TINY, "learning_rate": 5e-5, "gradient_steps": 3, "mirror_both": True}
    second = train(out, norm="right", agents=2, episodes=3, algo_kwargs=more, env_kwargs=SMALL_ENV)
    assert second["episodes"] == 3 and second["resumed_at_episode"] == 2
    env = gym.make("CrowdNav-v0", num_agents=2, num_slots=1, norm="right", **SMALL_ENV)
    model = VLearning.load(out.with_suffix(".zip"), env=env)
    assert model.num_timesteps == 3 and model.gradient_steps == 3 and model.mirror_both
    lrs = {g["lr"] for g in model.policy.optimizer.param_groups}
    assert lrs == {5e-5}
    record = json.loads(out.with_suffix(".json").read_text())
    assert record["episodes"] == 3 and "final_validation_metrics" in record
    # The record and the weight file carry the reward the network learnt, and the loaded
    # policy's lookahead scores with it.
    assert record["reward"] == CrowdNavConfig(**SMALL_ENV).reward()
    assert record["lookahead_reward"] == {"comfort_distance": LOOKAHEAD_COMFORT_DISTANCE}
    policy = agents.load_policy("sa-cadrl-right", CrowdNavConfig(num_slots=1), weights=out)
    lookahead = {**record["reward"], "comfort_distance": LOOKAHEAD_COMFORT_DISTANCE}
    assert policy.config.reward() == lookahead
    # A third call asks for no more episodes: nothing trains, the weights stay.
    before = {k: v.clone() for k, v in model.policy.value_net.state_dict().items()}
    train(out, norm="right", agents=2, episodes=3, algo_kwargs=more, env_kwargs=SMALL_ENV)
    after = VLearning.load(out.with_suffix(".zip"), env=env).policy.value_net.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)


@pytest.mark.parametrize(
    "flag, value, allowed",
    [
        ("--horizon", "0", "(0, 10] s"),
        ("--horizon", "x", "(0, 10] s"),
        ("--horizon-distance", "-1", "[0, 100] m"),
    ],
)
def test_the_training_script_refuses_bad_horizons_by_name(
    flag, value, allowed, capsys, monkeypatch, tmp_path
):
    import runpy
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "examples" / "train_sa_cadrl.py"
    monkeypatch.setattr("sys.argv", [script.name, "--out", str(tmp_path / "w.pt"), flag, value])
    with pytest.raises(SystemExit) as exit_info:
        runpy.run_path(str(script), run_name="__main__")
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert flag in err and allowed in err
    assert not (tmp_path / "w.pt").exists()


def test_train_refuses_a_zero_horizon_and_takes_a_fixed_one(tmp_path):
    # 0 s is no horizon (it once fell back to the default); horizon_distance=0 asks for
    # one fixed horizon for every agent.
    with pytest.raises(ValueError, match="lookahead horizon 0.0"):
        train(tmp_path / "a.pt", norm="right", agents=2, episodes=1, horizon=0.0)
    out = tmp_path / "b.pt"
    train(
        out,
        norm="right",
        agents=2,
        episodes=1,
        horizon=1.0,
        horizon_distance=0.0,
        algo_kwargs=TINY,
        env_kwargs=SMALL_ENV,
    )
    env = gym.make("CrowdNav-v0", num_agents=2, num_slots=1, norm="right", **SMALL_ENV)
    la = VLearning.load(out.with_suffix(".zip"), env=env).policy.agent_policy.lookahead
    assert la.horizon_distance is None and la.horizon == 1.0
