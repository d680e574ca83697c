import contextlib
import json

import gymnasium as gym
import numpy as np
import pytest
import torch

import agents
from agents.sb3 import VLearning
from agents.training import SettingsError, train
from agents.value_policy import LOOKAHEAD_COMFORT_DISTANCE
from crowdnav_gym.config import CrowdNavConfig

TRAIN_SCRIPT = "examples/train_sa_cadrl.py"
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
    text = out.with_suffix(".json").read_text()
    record = json.loads(text, parse_constant=lambda token: pytest.fail(f"{token} in JSON"))
    assert record["episodes"] == 3 and "final_validation_metrics" in record
    # The record and the weight file carry the reward the network learnt, and the loaded
    # policy's lookahead scores with it.
    assert record["reward"] == CrowdNavConfig(**SMALL_ENV).reward()
    assert record["lookahead_reward"] == {"comfort_distance": LOOKAHEAD_COMFORT_DISTANCE}
    assert "lookahead" not in record  # no R_norm window asked for
    policy = agents.load_policy("sa-cadrl-right", CrowdNavConfig(num_slots=1), weights=out)
    lookahead = {**record["reward"], "comfort_distance": LOOKAHEAD_COMFORT_DISTANCE}
    assert policy.config.reward() == lookahead
    assert policy.lookahead.norm_window is None  # R_norm over the whole horizon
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
    flag, value, allowed, run_script, tmp_path
):
    code, err = run_script(TRAIN_SCRIPT, "--out", str(tmp_path / "w.pt"), flag, value)
    assert code == 2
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


@pytest.mark.parametrize(
    "flag, value, named",
    [
        ("--episodes", "-1", "train episodes: got -1; allowed: an integer in [0, "),
        ("--agents", "1", "train agents: got 1; allowed: an integer in [2, 200]"),
        ("--seed", "-3", "train seed: got -3"),
        ("--threads", "0", "train threads: got 0"),
        ("--checkpoint-every", "-1", "train checkpoint_every: got -1"),
        (
            "--norm-penalty",
            "1",
            "'norm_penalty': got 1.0; allowed: a finite number in [-100.0, 0.0]",
        ),
        ("--penalty-interval", "0", "'penalty_interval': got 0.0"),
        ("--learning-rate", "0", "learning_rate: got 0.0; allowed: (0, 1]"),
        ("--batch-size", "0", "batch_size: got 0; allowed: an integer in [1, "),
        ("--bad-fraction", "1.5", "bad_fraction: got 1.5; allowed: [0.0, 1.0]"),
        ("--eps-start", "2", "exploration_initial_eps: got 2.0"),
        ("--n-step", "0", "n_step: got 0"),
        ("--interacting-fraction", "-0.1", "interacting_fraction: got -0.1"),
        ("--lookahead-norm-penalty", "0.1", "lookahead_norm_penalty: config field"),
        ("--lookahead-norm-window", "0", "lookahead_norm_window: norm_window 0.0; allowed"),
        ("--lookahead-norm-window", "11", "lookahead_norm_window: norm_window 11.0; allowed"),
    ],
)
def test_the_training_script_refuses_bad_settings_before_training(
    flag, value, named, run_script, tmp_path
):
    out = tmp_path / "sub" / "w.pt"
    code, err = run_script(TRAIN_SCRIPT, "--out", str(out), flag, value)
    assert code == 2 and "error: " in err and named in err
    assert "Traceback" not in err
    assert not (tmp_path / "sub").exists()  # nothing written


def test_train_takes_numpy_counts_and_records_them_as_numbers(tmp_path):
    # Counts often come out of numpy (np.arange); the record must still be plain JSON.
    out = tmp_path / "n.pt"
    train(
        out,
        norm="right",
        agents=np.int64(2),
        episodes=np.int64(1),
        seed=np.int64(3),
        algo_kwargs=TINY,
        env_kwargs=SMALL_ENV,
    )
    record = json.loads(out.with_suffix(".json").read_text())
    assert (record["agents"], record["seed"], record["episodes"]) == (2, 3, 1)


@pytest.mark.parametrize(
    "flag, value", [("--lookahead-norm-penalty", "-0.1"), ("--lookahead-norm-window", "0.5")]
)
def test_a_lookahead_norm_setting_needs_a_norm(flag, value, run_script, tmp_path):
    out = tmp_path / "w.pt"
    code, err = run_script(TRAIN_SCRIPT, "--out", str(out), "--norm", "none", flag, value)
    assert code == 2 and "charges no R_norm" in err and "'left' or 'right'" in err
    assert flag[2:].replace("-", "_") in err
    assert not out.exists()


@pytest.mark.slow
def test_the_lookahead_norm_penalty_is_recorded_and_acted_with(tmp_path):
    out = tmp_path / "net.pt"
    env = {**SMALL_ENV, "norm_penalty": -0.05}
    record = train(
        out,
        norm="left",
        agents=2,
        episodes=1,
        algo_kwargs=TINY,
        env_kwargs=env,
        lookahead_norm_penalty=-0.1,
        lookahead_norm_window=0.5,
    )
    assert record["reward"]["norm_penalty"] == -0.05
    assert record["lookahead_reward"] == {
        "comfort_distance": LOOKAHEAD_COMFORT_DISTANCE,
        "norm_penalty": -0.1,
    }
    assert record["lookahead"] == {"norm_window": 0.5}
    policy = agents.load_policy("sa-cadrl-left", CrowdNavConfig(num_slots=1), weights=out)
    # Without the options a policy acts with the q_n its network learnt over the whole
    # horizon: asserted by test_a_run_resumes_from_its_checkpoint_with_the_commands_settings.
    assert policy.lookahead.config.norm_penalty == -0.1
    assert policy.lookahead.norm_window == 0.5


def test_a_corrupt_checkpoint_is_a_usage_error_naming_the_file(run_script, tmp_path):
    (tmp_path / "w.zip").write_bytes(b"not a zip")
    code, err = run_script(TRAIN_SCRIPT, "--out", str(tmp_path / "w.pt"))
    assert code == 2
    assert f"checkpoint {tmp_path / 'w.zip'} cannot be resumed" in err and "delete" in err
    assert not (tmp_path / "w.pt").exists()


def test_a_run_asked_for_max_agents_none_resumes_with_it(tmp_path):
    # None (follow the env's agent count) is compared as asked, not as resolved (2).
    out = tmp_path / "net.pt"
    settings = {**TINY, "max_agents": None}
    train(out, norm="right", agents=2, episodes=1, algo_kwargs=settings, env_kwargs=SMALL_ENV)
    more = train(
        out, norm="right", agents=2, episodes=2, algo_kwargs=settings, env_kwargs=SMALL_ENV
    )
    assert more["episodes"] == 2 and more["resumed_at_episode"] == 1
    # A count asked for where None was is still a change.
    with pytest.raises(SettingsError, match="max_agents cannot change on resume"):
        train(
            out,
            norm="right",
            agents=2,
            episodes=3,
            algo_kwargs={**TINY, "max_agents": 2},
            env_kwargs=SMALL_ENV,
        )


@pytest.mark.slow
def test_a_checkpoint_resumes_only_as_it_was_trained(tmp_path):
    from agents.training import SettingsError

    out = tmp_path / "net.pt"
    base = {"agents": 2, "episodes": 1, "algo_kwargs": TINY, "env_kwargs": SMALL_ENV}
    train(out, norm="right", **base)
    weights = out.read_bytes()
    refused = [
        ({"norm": "left"}, "norm 'right' (asked: 'left')"),
        ({"horizon": 3.0}, "horizon 4.0 (asked: 3.0)"),
        ({"horizon_distance": 0.0}, "horizon_distance 2.0 (asked: None)"),
        ({"env_kwargs": {**SMALL_ENV, "norm_penalty": -0.1}}, "norm_penalty -0.25 (asked: -0.1)"),
        ({"algo_kwargs": {**TINY, "init_cases": 5}}, "init_cases cannot change on resume"),
        ({"algo_kwargs": {**TINY, "bad_fraction": 2.0}}, "bad_fraction: got 2.0"),
        ({"algo_kwargs": {**TINY, "learning_rate": -1.0}}, "learning_rate: got -1.0"),
    ]
    for change, message in refused:
        kwargs = {"norm": "right", **base, "episodes": 2, **change}
        with pytest.raises(SettingsError) as info:
            train(out, **kwargs)
        assert message in str(info.value)
        assert out.read_bytes() == weights  # refused before any training
    # Its own settings, and a fine-tuning change, resume it.
    again = train(out, norm="right", **{**base, "episodes": 2})
    assert again["resumed_at_episode"] == 1 and again["episodes"] == 2


def test_cadrl_trains_without_a_norm_by_default_and_loads_as_cadrl(tmp_path):
    """`--network cadrl --agents 2`, as the README writes it, must give weights that
    load_policy("cadrl") takes; a norm, which no policy could load CADRL with, is refused."""
    from agents.training import SettingsError

    out = tmp_path / "cadrl.pt"
    rec = train(out, network="cadrl", agents=2, episodes=1, algo_kwargs=TINY, env_kwargs=SMALL_ENV)
    assert rec["norm"] == "none" and rec["network"] == "cadrl"
    policy = agents.load_policy("cadrl", weights=out)
    obs = gym.make("CrowdNav-v0", num_agents=2).reset(seed=0)[0]
    assert 0 <= policy.act(obs) < policy.unit_actions.shape[0]
    with pytest.raises(SettingsError, match="norm 'right' with network 'cadrl': CADRL has no n"):
        train(tmp_path / "other.pt", network="cadrl", norm="right", agents=2, episodes=1)
    assert not (tmp_path / "other.pt").exists()
    # The symmetric network keeps its default, the right-handed norm.
    sym = train(tmp_path / "sym.pt", agents=2, episodes=1, algo_kwargs=TINY, env_kwargs=SMALL_ENV)
    assert sym["norm"] == "right"


def test_a_cadrl_file_trained_with_a_norm_is_not_pointed_at_a_policy_that_cannot_load_it(
    tmp_path,
):
    from agents.networks import CADRLValueNet
    from agents.weights_io import save_network

    path = tmp_path / "cadrl-right.pt"
    save_network(CADRLValueNet(), path, {"norm": "right"})
    with pytest.raises(ValueError, match="no policy loads a CADRL network trained with a norm"):
        agents.load_policy("cadrl", weights=path)


def test_resuming_with_another_network_or_agent_count_names_them_not_the_slots(tmp_path):
    from agents.training import SettingsError

    out = tmp_path / "net.pt"
    base = {"episodes": 1, "algo_kwargs": TINY, "env_kwargs": SMALL_ENV}
    train(out, agents=3, **base)
    with pytest.raises(SettingsError, match=r"with network 'symmetric' \(asked: 'cadrl'\), "):
        train(out, network="cadrl", agents=3, **{**base, "episodes": 2})
    with pytest.raises(SettingsError, match=r"num_agents 3 \(asked: 4\), num_slots 2 \(asked: 3\)"):
        train(out, agents=4, **{**base, "episodes": 2})


# -- same seed, same result: resumed, repeated and reseeded runs ----------------------
RUN_FACTS = ("seconds_this_run", "resumed_at_episode", "episodes_per_minute")
PHASE_TIMINGS = ("seconds", "episodes_per_minute", "software")


def _phases_without_timings(record):
    return [{k: v for k, v in p.items() if k not in PHASE_TIMINGS} for p in record["phases"]]


class Killed(BaseException):
    """A run stopped as kill -9 would stop it: nothing after the raise runs."""


@contextlib.contextmanager
def killed_after_the_checkpoint_of(episode, monkeypatch):
    """Within it, a training run is killed right after writing its checkpoint of
    ``episode`` (the block must end so); the checkpoints go on as before after it."""
    from agents import training

    save = training._Checkpoint._on_step

    def killed(self):
        go_on = save(self)
        if self.model.num_timesteps == episode:
            raise Killed
        return go_on

    monkeypatch.setattr(training._Checkpoint, "_on_step", killed)
    with pytest.raises(Killed):
        yield
    monkeypatch.setattr(training._Checkpoint, "_on_step", save)


def _record_without_run_facts(out):
    record = json.loads(out.with_suffix(".json").read_text())
    kept = {k: v for k, v in record.items() if k not in RUN_FACTS}
    return {**kept, "phases": _phases_without_timings(record)}


def test_a_killed_run_run_again_with_the_same_call_ends_as_the_run_never_killed(
    tmp_path, monkeypatch
):
    """Killed right after its episode-2 checkpoint (with the defaults' checkpoint and
    validation on the same episode) and run again as it was, a run writes the weight file
    of the run never killed byte for byte, the same record but for the timings, and a
    checkpoint with the same networks, optimizer and training state."""
    import zipfile

    kwargs = {
        "norm": "right",
        "agents": 2,
        "episodes": 4,
        "checkpoint_every": 2,
        "algo_kwargs": {**TINY, "eval_interval": 2},
        "env_kwargs": SMALL_ENV,
    }
    whole = tmp_path / "whole" / "net.pt"
    train(whole, **kwargs)

    out = tmp_path / "killed" / "net.pt"
    with killed_after_the_checkpoint_of(2, monkeypatch):
        train(out, **kwargs)
    assert out.with_suffix(".zip").exists() and not out.exists()
    resumed = train(out, **kwargs)

    assert resumed["resumed_at_episode"] == 2
    assert [c["episode"] for c in resumed["training_curve"]] == [2, 4]
    # One phase, carried on: not a second one from episode 2.
    assert [p["episodes"] for p in resumed["phases"]] == [[0, 4]]
    assert "interrupted" not in resumed["phases"][0]
    assert out.read_bytes() == whole.read_bytes()
    assert _record_without_run_facts(out) == _record_without_run_facts(whole)
    with (
        zipfile.ZipFile(whole.with_suffix(".zip")) as a,
        zipfile.ZipFile(out.with_suffix(".zip")) as b,
    ):
        for member in ("policy.pth", "policy.optimizer.pth", "training_state.pth"):
            assert a.read(member) == b.read(member), member


def test_identical_runs_write_identical_weight_files(tmp_path, monkeypatch):
    """The same run twice into the same output writes the same weight file byte for
    byte, however long each took: timings are facts of the machine, kept in the record
    (the .json) only."""
    import itertools
    import types

    from agents import training

    out = tmp_path / "net.pt"
    kwargs = {"norm": "right", "agents": 2, "episodes": 1, "algo_kwargs": TINY}
    written = []
    for tick in (1.0, 7.0):  # one machine, then one seven times slower
        clock = types.SimpleNamespace(perf_counter=itertools.count(0.0, tick).__next__)
        monkeypatch.setattr(training, "time", clock)
        train(out, env_kwargs=SMALL_ENV, **kwargs)
        written.append((out.read_bytes(), json.loads(out.with_suffix(".json").read_text())))
        for path in (out, out.with_suffix(".json"), out.with_suffix(".zip")):
            path.unlink()
    (first, first_record), (again, again_record) = written
    assert first == again
    assert first_record["seconds_this_run"] != again_record["seconds_this_run"]
    differ = {k for k in first_record if first_record[k] != again_record[k]}
    assert differ <= {*RUN_FACTS, "phases"}
    assert _phases_without_timings(first_record) == _phases_without_timings(again_record)
    assert first_record["phases"][0]["seconds"] != again_record["phases"][0]["seconds"]
    out.write_bytes(first)
    metadata = torch.load(out, weights_only=True)["metadata"]
    assert not set(RUN_FACTS) & set(metadata) and metadata["seed"] == 0


def test_resuming_with_another_seed_is_refused_naming_both(tmp_path, run_script):
    """A checkpoint carries on its own seed's run: another --seed would resume it and
    record the other seed. It is refused as another norm or agent count is, before any
    training, and the checkpoint's own seed resumes it."""
    from agents.training import SettingsError

    out = tmp_path / "net.pt"
    base = {"norm": "right", "agents": 2, "algo_kwargs": TINY, "env_kwargs": SMALL_ENV}
    train(out, episodes=1, seed=0, **base)
    weights, checkpoint = out.read_bytes(), out.with_suffix(".zip").read_bytes()
    with pytest.raises(SettingsError) as info:
        train(out, episodes=2, seed=5, **base)
    message = str(info.value)
    assert "was trained with seed 0 (asked: 5); resume it with its own settings" in message
    assert "write to another output path" in message
    code, err = run_script(TRAIN_SCRIPT, "--out", str(out), "--agents", "2", "--seed", "5")
    assert code == 2 and "error: " in err and "seed 0 (asked: 5)" in err
    assert out.read_bytes() == weights and out.with_suffix(".zip").read_bytes() == checkpoint
    again = train(out, episodes=2, seed=0, **base)
    assert again["seed"] == 0 and again["resumed_at_episode"] == 1


def test_a_checkpoint_killed_while_saving_leaves_the_last_one_whole(tmp_path):
    """The checkpoint is written beside the old one and moved over it."""
    from types import SimpleNamespace

    from agents.training import _Checkpoint

    ckpt = tmp_path / "m.zip"
    ckpt.write_bytes(b"the last whole checkpoint")

    def save(path):
        path.write_bytes(b"half a zi")
        raise KeyboardInterrupt  # killed mid-write

    cb = _Checkpoint(ckpt, every=1)
    cb.model = SimpleNamespace(num_timesteps=3, save=save)
    with pytest.raises(KeyboardInterrupt):
        cb._on_step()
    assert ckpt.read_bytes() == b"the last whole checkpoint"
    cb.model = SimpleNamespace(num_timesteps=4, save=lambda path: path.write_bytes(b"new"))
    cb._on_step()
    assert ckpt.read_bytes() == b"new" and sorted(p.name for p in tmp_path.iterdir()) == ["m.zip"]


@pytest.mark.parametrize(
    "status, expected",
    [(" M agents/lookahead.py\n", "ab12+dirty"), ("", "ab12"), (None, "unknown")],
)
def test_the_recorded_commit_says_when_tracked_files_differ_from_it(status, expected, monkeypatch):
    import subprocess

    from agents import training

    def fake_git(argv, **kwargs):
        if status is None:  # not a git checkout
            return subprocess.CompletedProcess(argv, 128, "", "fatal: not a git repository")
        answers = {
            ("git", "rev-parse", "HEAD"): "ab12\n",
            ("git", "--no-optional-locks", "status", "--porcelain", "--untracked-files=no"): status,
        }
        return subprocess.CompletedProcess(argv, 0, answers[tuple(argv)], "")

    monkeypatch.setattr(training.subprocess, "run", fake_git)
    assert training.git_commit() == expected


# -- the record's phases: every invocation that trained the weights --------------------
def _phase_run(out, episodes, argv, monkeypatch, **extra):
    monkeypatch.setattr("sys.argv", ["train_sa_cadrl.py", *argv])
    kwargs = {"norm": "right", "agents": 2, "algo_kwargs": TINY, "env_kwargs": SMALL_ENV}
    return train(out, episodes=episodes, **{**kwargs, **extra})


def test_a_resumed_run_records_every_phase_with_its_own_command(tmp_path, monkeypatch):
    """Resumed by hand, a run's record lists each invocation's episodes, command and
    commit, as the checkpoint carries them; a call with nothing left to train adds none."""
    out = tmp_path / "net.pt"
    first = _phase_run(out, 2, ["--episodes", "2"], monkeypatch)
    assert [p["episodes"] for p in first["phases"]] == [[0, 2]]
    more = {**TINY, "learning_rate": 5e-5}
    second = _phase_run(out, 3, ["--episodes", "3", "--lr", "5e-5"], monkeypatch, algo_kwargs=more)
    phases = second["phases"]
    assert [p["episodes"] for p in phases] == [[0, 2], [2, 3]]
    assert [p["command"] for p in phases] == [
        "train_sa_cadrl.py --episodes 2",
        "train_sa_cadrl.py --episodes 3 --lr 5e-5",
    ]
    assert phases[0] == first["phases"][0]  # the earlier phase as its own run wrote it
    assert all(p["commit"] == second["commit"] and p["seconds"] >= 0 for p in phases)
    assert set(phases[1]["software"]) >= {"python", "torch", "numpy"}
    again = _phase_run(out, 3, ["--episodes", "3"], monkeypatch)
    assert again["phases"] == phases
    # The weight file leaves the history to the record.
    assert "phases" not in torch.load(out, weights_only=True)["metadata"]


def test_a_killed_phase_run_again_with_another_command_is_closed_where_it_stopped(
    tmp_path, monkeypatch
):
    out = tmp_path / "net.pt"
    with killed_after_the_checkpoint_of(2, monkeypatch):
        _phase_run(out, 4, ["--episodes", "4"], monkeypatch, checkpoint_every=1)
    done = _phase_run(out, 3, ["--episodes", "3"], monkeypatch)
    phases = done["phases"]
    assert [p["episodes"] for p in phases] == [[0, 2], [2, 3]]
    assert phases[0]["interrupted"] is True and phases[0]["command"].endswith("--episodes 4")
    assert "interrupted" not in phases[1]


def test_a_checkpoint_without_phases_takes_them_from_its_record(tmp_path, monkeypatch):
    """A checkpoint saved before models kept their phases resumes with the phases of the
    record beside it, or one unrecorded phase when no record matches it."""
    out = tmp_path / "net.pt"
    _phase_run(out, 1, ["--episodes", "1"], monkeypatch)
    env = gym.make("CrowdNav-v0", num_agents=2, num_slots=1, norm="right", **SMALL_ENV)
    model = VLearning.load(out.with_suffix(".zip"), env=env)
    model.training_phases = []  # as older code saved it
    model.save(out.with_suffix(".zip"))
    record = json.loads(out.with_suffix(".json").read_text())
    record["phases"] = [{"episodes": [0, 1], "command": "earlier --episodes 1", "commit": "c0"}]
    out.with_suffix(".json").write_text(json.dumps(record))
    resumed = _phase_run(out, 2, ["--episodes", "2"], monkeypatch)
    assert [p["episodes"] for p in resumed["phases"]] == [[0, 1], [1, 2]]
    assert resumed["phases"][0]["command"] == "earlier --episodes 1"

    model = VLearning.load(out.with_suffix(".zip"), env=env)
    model.training_phases = []
    model.save(out.with_suffix(".zip"))
    out.with_suffix(".json").unlink()
    resumed = _phase_run(out, 3, ["--episodes", "3"], monkeypatch)
    assert [p["episodes"] for p in resumed["phases"]] == [[0, 2], [2, 3]]
    assert resumed["phases"][0]["command"] is None  # unrecorded
