"""Known answers for the training driver's bookkeeping (``agents.training``): the exact
record, phases and checkpoints a run writes, where a killed or resumed run carries on,
what the phase and path checks take and refuse at their edges; and for the command-line
helpers (``agents.cli``) and the training script's parser and call of ``train``.

Nothing trains: ``VLearning`` is replaced by a model that counts episodes, saves its
state as JSON and takes ten seconds of a fake clock per episode, so that every timing
and rate in the record has one answer worked out by hand."""

from __future__ import annotations

import argparse
import copy
import io
import json
import runpy
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from agents import training
from agents.base import Policy
from agents.cli import HelpFormatter, description, integer, number
from agents.rollout import simulate, simulate_many
from agents.training import SettingsError, train
from agents.value_policy import LOOKAHEAD_COMFORT_DISTANCE
from crowdnav_gym import scenarios
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.joint_state import EGO_DIM, PX

ROOT = Path(__file__).resolve().parents[2]
TRAIN_SCRIPT = ROOT / "examples" / "train_sa_cadrl.py"
SOFTWARE = {"python": "3.x", "cpu": "test cpu"}
SECONDS_PER_EPISODE = 10.0


class Killed(BaseException):
    """A run stopped as kill -9 would stop it, right after a checkpoint."""


class Clock:
    """perf_counter of a machine on which each episode takes SECONDS_PER_EPISODE."""

    def __init__(self) -> None:
        self.now = 1000.0

    def perf_counter(self) -> float:
        return self.now


class FakeModel:
    """What ``train`` reads and calls of a VLearning model, without any learning."""

    saves: list[tuple[int, list[dict[str, Any]]]] = []
    kill_at: int | None = None
    clock = Clock()

    def __init__(self, policy: str, env: Any, seed: int = 0, **kwargs: Any) -> None:
        self.config = env.unwrapped.config
        self.seed = seed
        self.eval_interval = kwargs.get("eval_interval", 1)
        self.num_timesteps = 0
        self.training_phases: list[dict[str, Any]] = []
        self.eval_history: list[dict[str, Any]] = []
        self.init_validation_loss = [0.25]
        self.policy = SimpleNamespace(value_net=None)

    def learn(self, total: int, callback: Any, **kwargs: Any) -> FakeModel:
        assert total >= 1  # as VLearning.learn refuses 0
        callback.model = self
        for _ in range(total):
            self.clock.now += SECONDS_PER_EPISODE
            self.num_timesteps += 1
            if self.num_timesteps % self.eval_interval == 0:
                self.eval_history.append({"episode": self.num_timesteps})
            callback._on_step()
            if self.num_timesteps == FakeModel.kill_at:
                FakeModel.kill_at = None
                raise Killed
        return self

    def evaluate(self) -> dict[str, Any]:
        return {"episode": self.num_timesteps, "success_rate": 1.0}

    def save(self, path: Path) -> None:
        state = {
            "num_timesteps": self.num_timesteps,
            "seed": self.seed,
            "eval_interval": self.eval_interval,
            "training_phases": self.training_phases,
            "eval_history": self.eval_history,
        }
        FakeModel.saves.append((self.num_timesteps, copy.deepcopy(self.training_phases)))
        Path(path).write_text(json.dumps(state))


def _fake_resume(ckpt: Path, env: Any, policy_kwargs: Any, algo_kwargs: Any, seed: int):
    state = json.loads(ckpt.read_text())
    model = FakeModel("ValueNetPolicy", env, seed=state["seed"])
    model.num_timesteps = state["num_timesteps"]
    model.eval_interval = state["eval_interval"]
    model.training_phases = state["training_phases"]
    model.eval_history = state["eval_history"]
    return model


@pytest.fixture
def fake(monkeypatch: pytest.MonkeyPatch) -> SimpleNamespace:
    """train() with the fake model, clock, commit and software; returns what it saved."""
    FakeModel.saves = []
    FakeModel.kill_at = None
    FakeModel.clock = Clock()
    written: dict[str, Any] = {}

    def save_network(net: Any, path: Path, metadata: dict[str, Any]) -> Path:
        written["metadata"] = metadata
        Path(path).write_bytes(b"weights")
        return Path(path)

    state = SimpleNamespace(commit="c0ffee", written=written, saves=FakeModel.saves)
    monkeypatch.setattr(training, "VLearning", FakeModel)
    monkeypatch.setattr(training, "_resume", _fake_resume)
    monkeypatch.setattr(training, "time", FakeModel.clock)
    monkeypatch.setattr(training, "git_commit", lambda: state.commit)
    monkeypatch.setattr(training, "software", lambda: dict(SOFTWARE))
    monkeypatch.setattr(training, "save_network", save_network)
    return state


def _run(out: Path, episodes: int, monkeypatch, argv: list[str] | None = None, **kw: Any):
    argv = ["--episodes", str(episodes)] if argv is None else argv
    monkeypatch.setattr(sys, "argv", ["examples/train_sa_cadrl.py", *argv])
    kwargs = {"agents": 2, "seed": 7, "checkpoint_every": 2, "algo_kwargs": {"eval_interval": 1}}
    return train(out, episodes=episodes, **{**kwargs, **kw})


def _phase(first, last, command, seconds, rate, **extra):
    return {
        "episodes": [first, last],
        "command": command,
        "commit": "c0ffee",
        "seconds": seconds,
        "episodes_per_minute": rate,
        "software": SOFTWARE,
        **extra,
    }


# -- the record of a run ----------------------------------------------------------------
def test_a_fresh_run_writes_this_record_and_these_checkpoints(fake, tmp_path, monkeypatch):
    out = tmp_path / "my runs" / "w.pt"
    argv = ["--episodes", "3", "--out", str(out)]
    record = _run(out, 3, monkeypatch, argv)
    command = f"train_sa_cadrl.py --episodes 3 --out '{out}'"  # quoted as a shell needs
    expected = {
        "command": command,
        "network": "symmetric",
        "norm": "right",
        "agents": 2,
        "episodes": 3,
        "seed": 7,
        "commit": "c0ffee",
        "software": SOFTWARE,
        "seconds_this_run": 30.0,
        "resumed_at_episode": 0,
        "episodes_per_minute": 6.0,  # 3 episodes in 30 s
        "reward": CrowdNavConfig(num_agents=2, num_slots=1).reward(),
        "lookahead_reward": {"comfort_distance": LOOKAHEAD_COMFORT_DISTANCE},
        "init_validation_loss": [0.25],
        "training_curve": [{"episode": 1}, {"episode": 2}, {"episode": 3}],
        "final_validation_metrics": {"episode": 3, "success_rate": 1.0},
        "phases": [_phase(0, 3, command, 30.0, 6.0)],
    }
    assert record == expected
    assert json.loads(out.with_suffix(".json").read_text()) == expected
    # The weight file's metadata: the record without its history and the run's facts.
    left_out = {"training_curve", "phases", "seconds_this_run", "resumed_at_episode"}
    left_out |= {"episodes_per_minute", "software"}
    assert fake.written["metadata"] == {k: v for k, v in expected.items() if k not in left_out}
    # A checkpoint every 2 episodes, its phase open with its time so far, and the last.
    assert fake.saves == [
        (2, [_phase(0, None, command, 20.0, None)]),
        (3, [_phase(0, 3, command, 30.0, 6.0)]),
    ]


def test_checkpoint_every_0_saves_only_at_the_end_and_1_after_each_episode(
    fake, tmp_path, monkeypatch
):
    _run(tmp_path / "a.pt", 3, monkeypatch, checkpoint_every=0)
    assert [n for n, _ in fake.saves] == [3]
    fake.saves.clear()
    _run(tmp_path / "b.pt", 3, monkeypatch, checkpoint_every=1)
    assert [n for n, _ in fake.saves] == [1, 2, 3, 3]


def test_a_run_of_0_episodes_writes_a_record_of_no_phases(fake, tmp_path, monkeypatch):
    record = _run(tmp_path / "w.pt", 0, monkeypatch)
    assert (record["episodes"], record["phases"], record["training_curve"]) == (0, [], [])
    assert record["seconds_this_run"] == 0.0 and record["episodes_per_minute"] is None
    assert fake.saves == []  # nothing trained, nothing to resume


def test_a_killed_run_run_again_carries_on_its_phase_and_its_time(fake, tmp_path, monkeypatch):
    out = tmp_path / "w.pt"
    FakeModel.kill_at = 2
    with pytest.raises(Killed):
        _run(out, 3, monkeypatch)
    FakeModel.clock.now = 5000.0  # another day
    record = _run(out, 3, monkeypatch)
    command = "train_sa_cadrl.py --episodes 3"
    # 20 s before the kill, 10 s after it: one phase of 30 s.
    assert record["phases"] == [_phase(0, 3, command, 30.0, 6.0)]
    assert record["resumed_at_episode"] == 2
    assert record["seconds_this_run"] == 10.0
    assert record["episodes_per_minute"] == 6.0  # 1 episode in this run's 10 s
    assert [c["episode"] for c in record["training_curve"]] == [1, 2, 3]


def test_a_resumed_run_adds_a_phase_with_its_own_rate(fake, tmp_path, monkeypatch):
    out = tmp_path / "w.pt"
    first = _run(out, 3, monkeypatch)
    record = _run(out, 5, monkeypatch, ["--episodes", "5", "--learning-rate", "1e-4"])
    assert record["phases"] == [
        first["phases"][0],
        _phase(3, 5, "train_sa_cadrl.py --episodes 5 --learning-rate 1e-4", 20.0, 6.0),
    ]
    assert (record["resumed_at_episode"], record["episodes_per_minute"]) == (3, 6.0)
    # Asked for what it has: nothing trains, no phase is added, nothing is checkpointed.
    saved = len(fake.saves)
    again = _run(out, 5, monkeypatch, ["--episodes", "5"])
    assert again["phases"] == record["phases"] and len(fake.saves) == saved
    assert again["resumed_at_episode"] == 5 and again["episodes_per_minute"] is None


def _killed_after_2_of_4(tmp_path: Path, monkeypatch) -> Path:
    """A run of 4 episodes killed right after its checkpoint at episode 2; its out."""
    out = tmp_path / "w.pt"
    FakeModel.kill_at = 2
    with pytest.raises(Killed):
        _run(out, 4, monkeypatch)
    return out


def test_a_killed_phase_run_again_at_another_commit_is_closed_where_it_stopped(
    fake, tmp_path, monkeypatch
):
    out = _killed_after_2_of_4(tmp_path, monkeypatch)
    fake.commit = "beef"  # the same command, other code
    record = _run(out, 4, monkeypatch)
    command = "train_sa_cadrl.py --episodes 4"
    assert record["phases"] == [
        _phase(0, 2, command, 20.0, None, interrupted=True),
        {**_phase(2, 4, command, 20.0, 6.0), "commit": "beef"},
    ]


def test_a_killed_run_asked_for_no_more_closes_its_phase_where_it_stopped(
    fake, tmp_path, monkeypatch
):
    out = _killed_after_2_of_4(tmp_path, monkeypatch)
    record = _run(out, 2, monkeypatch, ["--episodes", "4"])
    command = "train_sa_cadrl.py --episodes 4"
    assert record["phases"] == [_phase(0, 2, command, 20.0, None, interrupted=True)]
    assert record["episodes"] == 2 and record["resumed_at_episode"] == 2


def test_fewer_episodes_than_the_checkpoint_is_refused_naming_the_count_it_takes(
    fake, tmp_path, monkeypatch
):
    out = tmp_path / "w.pt"
    _run(out, 3, monkeypatch)
    with pytest.raises(SettingsError) as info:
        _run(out, 2, monkeypatch)
    ckpt = out.with_suffix(".zip")
    assert str(info.value) == (
        f"train episodes: got 2, but checkpoint {ckpt} has trained 3; allowed: an integer "
        f">= 3 to resume it (3 writes its weights as they are), or delete {ckpt} or write "
        "to another output path to train afresh"
    )


# -- the counts' bounds -----------------------------------------------------------------
class _Made(Exception):
    """Raised where a run would make its model: the settings were let through."""


@pytest.fixture
def no_model(monkeypatch: pytest.MonkeyPatch) -> None:
    def made(*args: Any, **kwargs: Any) -> None:
        raise _Made

    monkeypatch.setattr(training, "VLearning", made)
    monkeypatch.setattr(training, "_resume", made)
    monkeypatch.setattr(training.gym, "make", lambda *a, **k: None)


@pytest.mark.parametrize(
    "name, ok, bad, allowed",
    [
        ("episodes", 10**9, 10**9 + 1, "[0, 1000000000]"),
        ("episodes", 0, -1, "[0, 1000000000]"),
        ("agents", 200, 201, "[2, 200]"),
        ("agents", 2, 1, "[2, 200]"),
        ("seed", 2**32 - 1, 2**32, "[0, 4294967295]"),
        ("threads", 1, 0, "[1, 1024]"),
        ("checkpoint_every", 10**9, 10**9 + 1, "[0, 1000000000] (0 saves only at the end)"),
    ],
)
def test_each_count_is_taken_at_its_bounds_and_refused_past_them(
    name, ok, bad, allowed, no_model, tmp_path
):
    kwargs = {"agents": 2, "episodes": 1, "threads": 1}
    with pytest.raises(_Made):
        train(tmp_path / "w.pt", **{**kwargs, name: ok})
    with pytest.raises(SettingsError) as info:
        train(tmp_path / "w.pt", **{**kwargs, name: bad})
    assert str(info.value) == f"train {name}: got {bad!r}; allowed: an integer in {allowed}"


# -- the output paths -------------------------------------------------------------------
def test_an_output_whose_record_path_is_a_folder_is_refused(no_model, tmp_path):
    (tmp_path / "w.json").mkdir()
    with pytest.raises(SettingsError) as info:
        train(tmp_path / "w.pt", agents=2, episodes=1)
    assert str(info.value) == (
        f"train out: got {str(tmp_path / 'w.pt')!r}, but {tmp_path / 'w.json'} (where its "
        "record goes) is a folder; allowed: a weight file path whose .json, .zip and "
        ".zip.part are not folders"
    )


def test_an_output_whose_partial_checkpoint_path_is_a_folder_is_refused(no_model, tmp_path):
    """Each checkpoint is first written to <out>.zip.part and then moved over <out>.zip:
    a folder there would fail the run at its first checkpoint, after training."""
    (tmp_path / "w.zip.part").mkdir()
    with pytest.raises(SettingsError) as info:
        train(tmp_path / "w.pt", agents=2, episodes=1)
    assert str(info.value) == (
        f"train out: got {str(tmp_path / 'w.pt')!r}, but {tmp_path / 'w.zip.part'} (where "
        "its checkpoint is first written) is a folder; allowed: a weight file path whose "
        ".json, .zip and .zip.part are not folders"
    )


def test_checkpoints_leave_the_files_of_a_run_named_like_their_partial_file(
    fake, tmp_path, monkeypatch
):
    """A run with weights w.part.pt keeps its checkpoint in w.part.zip; the checkpoints of
    the run w.pt beside it are written through w.zip.part and leave that file alone."""
    other = tmp_path / "w.part.zip"
    other.write_text("the other run's checkpoint")
    _run(tmp_path / "w.pt", 2, monkeypatch, checkpoint_every=1)
    assert other.read_text() == "the other run's checkpoint"
    assert json.loads((tmp_path / "w.zip").read_text())["num_timesteps"] == 2
    assert not (tmp_path / "w.zip.part").exists()


@pytest.mark.parametrize(
    "name, bad, what",
    [
        ("algo_kwargs", 5, "VLearning's settings"),
        ("algo_kwargs", [1], "VLearning's settings"),
        ("env_kwargs", 3, "env config fields"),
    ],
)
def test_settings_that_are_not_a_mapping_are_refused_naming_them(
    no_model, tmp_path, name, bad, what
):
    with pytest.raises(SettingsError) as info:
        train(tmp_path / "w.pt", agents=2, episodes=1, **{name: bad})
    assert str(info.value) == (
        f"train {name}: got {bad!r}; allowed: a dict of {what} by name, or None"
    )


@pytest.fixture
def read_only(monkeypatch: pytest.MonkeyPatch) -> SimpleNamespace:
    """Files cannot be made in the folders of ``blocked`` (as root, chmod would not stop
    it); ``tried`` lists the folders a file was tried in."""
    state = SimpleNamespace(blocked=[], tried=[])
    real = training.tempfile.TemporaryFile

    def temporary_file(*args: Any, dir: Any = None, **kwargs: Any) -> Any:
        state.tried.append(Path(dir))
        if Path(dir) in state.blocked:
            raise PermissionError(13, "Permission denied")
        return real(*args, dir=dir, **kwargs)

    monkeypatch.setattr(training.tempfile, "TemporaryFile", temporary_file)
    return state


def test_an_output_in_a_folder_that_cannot_be_written_is_refused(no_model, read_only, tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    read_only.blocked.append(folder)
    out = folder / "w.pt"
    with pytest.raises(SettingsError) as info:
        train(out, agents=2, episodes=1)
    assert str(info.value) == (
        f"train out: got {str(out)!r}, but {folder} cannot be written (Permission denied); "
        "allowed: a weight file path in a folder that can be written or made, e.g. "
        "runs/sa-cadrl-right.pt"
    )
    # A folder yet to be made is tried in the nearest one there is.
    assert training._cannot_write_in(folder / "new" / "deeper") is not None
    assert read_only.tried[-1] == folder
    assert training._cannot_write_in(tmp_path) is None
    assert read_only.tried[-1] == tmp_path


def test_a_tensorboard_folder_that_cannot_be_written_is_refused(no_model, read_only, tmp_path):
    tb = tmp_path / "tb"
    tb.mkdir()
    read_only.blocked.append(tb)
    with pytest.raises(SettingsError) as info:
        train(tmp_path / "w.pt", agents=2, episodes=1, tensorboard_log=tb)
    assert str(info.value) == (
        f"train tensorboard_log: got {str(tb)!r}, but {tb} cannot be written (Permission "
        "denied); allowed: a folder path (made if missing), or None for no TensorBoard log"
    )


# -- the phases a checkpoint or record may carry ---------------------------------------
def _p(first, last, **extra):
    return {"episodes": [first, last], "command": "c", "commit": "k", "seconds": 1.0, **extra}


def _check(phases, done):
    return training._checked_phases(phases, done, "SRC", "REMEDY")


@pytest.mark.parametrize(
    "phases, done",
    [
        ([], 0),
        ([_p(0, 2)], 2),
        ([_p(0, 2), _p(2, 2)], 2),  # a call that trained nothing
        ([_p(0, 2), _p(2, None)], 2),  # running, from the checkpoint's episode
        ([_p(0, 2), _p(2, None)], 5),
        ([_p(0, 2, seconds=0.0)], 2),
        ([_p(0, 2, seconds=None, command=None, commit=None)], 2),
    ],
)
def test_these_phases_are_a_models_phases(phases, done):
    assert _check(phases, done) == phases


@pytest.mark.parametrize(
    "phases, done, what",
    [
        ([], 3, "no phase for its 3 episodes"),
        ([_p(0, 2), _p(3, 5)], 5, "phase 1 has episodes [3, 5] after episode 2"),
        ([_p(0, 2), _p(1, 5)], 5, "phase 1 has episodes [1, 5] after episode 2"),
        ([_p(0, 2), _p(2, 1)], 2, "phase 1 has episodes [2, 1] after episode 2"),
        ([_p(0, None), _p(0, 2)], 2, "phase 0 has episodes [0, None]"),
        ([_p(0, 3)], 2, "the phases end at episode 3, the checkpoint at 2"),
        ([_p(0, 1)], 2, "the phases end at episode 1, the checkpoint at 2"),
        ([_p(0, 2), _p(3, None)], 2, "phase 1 has episodes [3, None] after episode 2"),
        ([_p(0, 3, seconds=float("inf"))], 3, "phase 0 has seconds inf"),
        ([_p(0, 3, seconds=-1.0)], 3, "phase 0 has seconds -1.0"),
    ],
)
def test_these_phases_are_refused_naming_the_phase(phases, done, what):
    with pytest.raises(SettingsError) as info:
        _check(phases, done)
    message = str(info.value)
    assert message.startswith(f"SRC: {what}; allowed: a list of phases")
    assert message.endswith("; REMEDY")


def test_the_open_phase_must_start_no_later_than_the_checkpoint():
    with pytest.raises(SettingsError, match="the phases end at episode 3, the checkpoint at 2"):
        _check([_p(0, 3), _p(3, None)], 2)


def _earlier(tmp_path: Path, record: dict[str, Any] | None, done: int = 5):
    out = tmp_path / "w.pt"
    if record is not None:
        out.with_suffix(".json").write_text(json.dumps(record))
    model = SimpleNamespace(num_timesteps=done, training_phases=None)
    return training._earlier_phases(model, out)


def _unrecorded(first, last):
    return {
        "episodes": [first, last],
        "command": None,
        "commit": None,
        "seconds": None,
        "episodes_per_minute": None,
        "software": None,
    }


ONE_COMMAND = {
    "episodes": 5,
    "command": "train_sa_cadrl.py --episodes 5",
    "commit": "k",
    "seconds_this_run": 12.5,
    "episodes_per_minute": 24.0,
    "software": {"cpu": "old"},
}


def _entry(first):
    return {
        "episodes": [first, 5],
        "command": "train_sa_cadrl.py --episodes 5",
        "commit": "k",
        "seconds": 12.5,
        "episodes_per_minute": 24.0,
        "software": {"cpu": "old"},
    }


def test_an_old_checkpoint_takes_the_phases_of_the_record_of_its_one_command(tmp_path):
    assert _earlier(tmp_path, ONE_COMMAND) == [_entry(0)]
    resumed = {**ONE_COMMAND, "resumed_at_episode": 2}
    assert _earlier(tmp_path, resumed) == [_unrecorded(0, 2), _entry(2)]
    # A record of a call that trained nothing more.
    nothing = {**ONE_COMMAND, "resumed_at_episode": 5}
    assert _earlier(tmp_path, nothing) == [_unrecorded(0, 5), _entry(5)]


def test_a_record_of_another_episode_count_or_none_is_one_unrecorded_phase(tmp_path):
    assert _earlier(tmp_path, {**ONE_COMMAND, "episodes": 4}) == [_unrecorded(0, 5)]
    assert _earlier(tmp_path, None) == [_unrecorded(0, 5)]
    assert _earlier(tmp_path, None, done=0) == []


def test_a_record_resumed_past_its_checkpoint_is_refused(tmp_path):
    with pytest.raises(SettingsError) as info:
        _earlier(tmp_path, {**ONE_COMMAND, "resumed_at_episode": 6})
    assert str(info.value).startswith(
        f"record {tmp_path / 'w.json'}: resumed_at_episode 6; allowed: a whole number in "
        "[0, 5], the checkpoint's episodes; correct or delete"
    )


# -- what a resumed run must share with its checkpoint --------------------------------
def test_every_other_setting_is_named_the_network_first():
    with pytest.raises(SettingsError) as info:
        training._refuse_other_settings(
            Path("c.zip"),
            CrowdNavConfig(num_agents=3, num_slots=2),
            {"horizon": 4.0, "horizon_distance": 2.0, "network": "symmetric"},
            CrowdNavConfig(num_agents=4, num_slots=3, norm_penalty=-0.1),
            {"horizon": 3.0, "horizon_distance": None, "network": "cadrl"},
            "RESTART",
            1,
            2,
        )
    assert str(info.value) == (
        "checkpoint c.zip was trained with network 'symmetric' (asked: 'cadrl'), horizon "
        "4.0 (asked: 3.0), horizon_distance 2.0 (asked: None), num_agents 3 (asked: 4), "
        "num_slots 2 (asked: 3), norm_penalty -0.25 (asked: -0.1), seed 1 (asked: 2); "
        "resume it with its own settings, or RESTART"
    )


# -- commit and software ----------------------------------------------------------------
def test_a_commit_whose_status_cannot_be_read_is_recorded_without_dirty(monkeypatch):
    def fake_git(argv, **kwargs):
        if "status" in argv:
            raise subprocess.TimeoutExpired(argv, 5)
        return subprocess.CompletedProcess(argv, 0, "ab12\n", "")

    monkeypatch.setattr(training.subprocess, "run", fake_git)
    assert training.git_commit() == "ab12"


def test_the_recorded_cpu_is_the_model_name_line(monkeypatch):
    cpuinfo = "processor\t: 0\nmodel\t\t: 85\nmodel name\t: Fancy CPU 9000\nflags\t: fpu\n"
    monkeypatch.setattr(training, "open", lambda path: io.StringIO(cpuinfo), raising=False)
    soft = training.software()
    assert soft["cpu"] == "Fancy CPU 9000"
    assert set(soft) == {
        "python",
        "torch",
        "numpy",
        "gymnasium",
        "stable_baselines3",
        "platform",
        "cpu",
    }


@pytest.mark.parametrize("processor, cpu", [("", "unknown"), ("x86_64", "x86_64")])
def test_without_cpuinfo_the_cpu_is_the_processor_or_unknown(processor, cpu, monkeypatch):
    import platform

    def no_cpuinfo(path):
        raise FileNotFoundError(path)

    monkeypatch.setattr(training, "open", no_cpuinfo, raising=False)
    monkeypatch.setattr(platform, "processor", lambda: processor)
    assert training.software()["cpu"] == cpu


# -- agents.cli -------------------------------------------------------------------------
def test_the_description_is_the_whole_first_paragraph_on_one_line():
    doc = "Train it on\n    two lines.\n\n    python x.py --go\n"
    assert description(doc) == "Train it on two lines."
    assert description("  One.  \n \nTwo.") == "One."
    assert description(None) == ""


def test_the_help_shows_defaults_but_for_none_false_and_empty(monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    ap = argparse.ArgumentParser(formatter_class=HelpFormatter)
    ap.add_argument("--count", type=int, default=3, help="how many")
    ap.add_argument("--zero", type=int, default=0, help="nought")
    ap.add_argument("--flag", action="store_true", help="a switch")
    ap.add_argument("--names", nargs="*", default=[], help="some names")
    ap.add_argument("--place", default=None, help="where")
    lines = {
        line.split()[0]: line.strip() for line in ap.format_help().splitlines() if "  --" in line
    }
    assert lines["--count"].endswith("how many (default: 3)")
    assert lines["--zero"].endswith("nought (default: 0)")
    assert lines["--flag"].endswith("a switch")
    assert lines["--names"].endswith("some names")
    assert lines["--place"].endswith("where")


@pytest.mark.parametrize(
    "parse, text, message",
    [
        (integer(1, 5), "0", "'0'; allowed: an integer in [1, 5]"),
        (integer(1, 5), "6", "'6'; allowed: an integer in [1, 5]"),
        (number(0.0, 100.0, unit="m"), "-1", "'-1'; allowed: [0, 100] m"),
        (number(0.0, 100.0, unit="m"), "100.5", "'100.5'; allowed: [0, 100] m"),
        (number(0.0, 10.0, lo_open=True, unit="s"), "0", "'0'; allowed: (0, 10] s"),
        (number(0.5, 1.0), "nan", "'nan'; allowed: [0.5, 1]"),
        (number(0.5, 1.0), "x", "'x'; allowed: [0.5, 1]"),
    ],
)
def test_the_parsers_refuse_with_exactly_this_text(parse, text, message):
    with pytest.raises(argparse.ArgumentTypeError) as info:
        parse(text)
    assert str(info.value) == message


# -- the training script -------------------------------------------------------------
SCRIPT_DEFAULTS = {
    "norm": None,
    "agents": 4,
    "episodes": 1000,
    "seed": 0,
    "network": "symmetric",
    "out": "w.pt",
    "checkpoint_every": 25,
    "tensorboard": None,
    "progress_bar": False,
    "threads": 1,
    "eval_interval": 25,
    "cases_per_episode": 5,
    "init_cases": 200,
    "learning_rate": 1e-3,
    "eps_start": 0.5,
    "eps_end": 0.05,
    "horizon": None,
    "horizon_distance": None,
    "penalty_interval": None,
    "norm_penalty": None,
    "lookahead_norm_penalty": None,
    "lookahead_norm_window": None,
    "n_step": None,
    "gradient_steps": 10,
    "batch_size": 256,
    "bad_fraction": 0.2,
    "mirror_both": False,
    "interacting_fraction": 0.0,
    "symmetric_fraction": 0.0,
}


@pytest.fixture(scope="module")
def script() -> dict[str, Any]:
    return runpy.run_path(str(TRAIN_SCRIPT))


def test_the_script_defaults_are_these(script):
    assert vars(script["parser"]().parse_args(["--out", "w.pt"])) == SCRIPT_DEFAULTS


def test_the_lookahead_distance_is_taken_up_to_100_m(script, capsys):
    ap = script["parser"]()
    assert ap.parse_args(["--out", "w", "--horizon-distance", "100"]).horizon_distance == 100.0
    assert ap.parse_args(["--out", "w", "--horizon-distance", "0"]).horizon_distance == 0.0
    with pytest.raises(SystemExit):
        ap.parse_args(["--out", "w", "--horizon-distance", "100.5"])
    assert "argument --horizon-distance: '100.5'; allowed: [0, 100] m" in capsys.readouterr().err


def test_the_script_passes_each_flag_to_train_as_it_was_given(monkeypatch, capsys):
    calls = []

    def fake_train(out, **kwargs):
        calls.append((out, kwargs))
        return {"final_validation_metrics": {"episode": 9}, "episodes_per_minute": 1.5}

    monkeypatch.setattr(training, "train", fake_train)
    argv = "--out o.pt --norm left --agents 3 --episodes 9 --seed 4 --network symmetric"
    argv += " --checkpoint-every 2 --tensorboard tb --progress-bar --threads 2"
    argv += " --eval-interval 3 --cases-per-episode 6 --init-cases 7 --learning-rate 0.002"
    argv += " --eps-start 0.4 --eps-end 0.03 --horizon 3 --horizon-distance 1.5"
    argv += " --penalty-interval 0.25 --norm-penalty 0 --lookahead-norm-penalty -0.3"
    argv += " --lookahead-norm-window 0.75 --n-step 8 --gradient-steps 11 --batch-size 12"
    argv += " --bad-fraction 0.1 --mirror-both --interacting-fraction 0.6"
    argv += " --symmetric-fraction 0.7"
    monkeypatch.setattr(sys, "argv", [str(TRAIN_SCRIPT), *argv.split()])
    runpy.run_path(str(TRAIN_SCRIPT), run_name="__main__")
    assert calls == [
        (
            "o.pt",
            {
                "norm": "left",
                "agents": 3,
                "episodes": 9,
                "seed": 4,
                "network": "symmetric",
                "checkpoint_every": 2,
                "tensorboard_log": "tb",
                "progress_bar": True,
                "threads": 2,
                "horizon": 3.0,
                "horizon_distance": 1.5,
                # q_n = 0 is a q_n, not "not given".
                "env_kwargs": {"penalty_interval": 0.25, "norm_penalty": 0.0},
                "lookahead_norm_penalty": -0.3,
                "lookahead_norm_window": 0.75,
                "algo_kwargs": {
                    "eval_interval": 3,
                    "cases_per_episode": 6,
                    "init_cases": 7,
                    "learning_rate": 0.002,
                    "exploration_initial_eps": 0.4,
                    "exploration_final_eps": 0.03,
                    "n_step": 8,
                    "gradient_steps": 11,
                    "batch_size": 12,
                    "bad_fraction": 0.1,
                    "mirror_both": True,
                    "interacting_fraction": 0.6,
                    "symmetric_fraction": 0.7,
                },
            },
        )
    ]
    assert capsys.readouterr().out == '{\n "episode": 9\n}\nepisodes per minute: 1.5\n'


# -- agents.rollout -------------------------------------------------------------------
class SlowsWhenAloneFarBehind(Policy):
    """Toward its goal at full speed, at the slowest moving speed once its closest
    neighbour is more than 5 m behind: so what it does alone shows the virtual distance
    of the joint states it was given."""

    name = "slows-when-alone"

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        ua = self.unit_actions
        heading = np.abs(np.arctan2(ua[:, 1], ua[:, 0]))
        speed = np.hypot(ua[:, 0], ua[:, 1])
        want = np.where(obs[:, EGO_DIM + PX] < -5.0, speed[speed > 0].min(), speed.max())
        return (-heading[None] - np.abs(speed[None] - want[:, None])).argmax(axis=1)


def _two_agents() -> scenarios.Case:
    # Agent 1 arrives at once; agent 0 then goes on alone.
    return scenarios.Case(
        start=[[0.0, 0.0], [0.0, 3.0]],
        goal=[[6.0, 0.0], [0.5, 3.0]],
        radius=[0.3, 0.3],
        v_pref=[1.0, 1.0],
    )


def test_lockstep_builds_the_policys_own_joint_states_where_its_virtual_distance_differs():
    world = CrowdNavConfig(num_agents=2, num_slots=1)
    policy = SlowsWhenAloneFarBehind(world.replace(virtual_distance=3.0))
    [many] = simulate_many([_two_agents()], policy, world)
    one = simulate(_two_agents(), policy, world)
    np.testing.assert_array_equal(many.trajectory.position, one.trajectory.position)
    # Alone at 3 m from its virtual neighbours, agent 0 went on at full speed (10 m
    # behind, it would have crawled): about 6 m in about 6 s.
    assert one.trajectory.time_to_goal[0] < 8.0


class OneActionTooMany(Policy):
    name = "one-too-many"

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return np.zeros(len(obs) + 1, dtype=np.int64)


def test_lockstep_refuses_a_batch_of_actions_of_the_wrong_length_naming_the_policy():
    cfg = CrowdNavConfig(num_agents=2, num_slots=1)
    with pytest.raises(ValueError, match="one-too-many"):
        simulate_many([_two_agents(), _two_agents()], OneActionTooMany(cfg), cfg)


class FullSpeedAtMostSteps(Policy):
    """Toward its goal at full speed; fails once asked for more steps than ``limit``
    (a rollout that ran past its time limit would otherwise never end)."""

    name = "full-speed"

    def __init__(self, config: CrowdNavConfig, limit: int) -> None:
        super().__init__(config)
        self.calls, self.limit = 0, limit

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        self.calls += 1
        assert self.calls <= self.limit, "the rollout ran past its time limit"
        ua = self.unit_actions
        score = -np.abs(np.arctan2(ua[:, 1], ua[:, 0])) + np.hypot(ua[:, 0], ua[:, 1])
        return np.full(len(obs), score.argmax())


@pytest.mark.parametrize("lockstep", [False, True])
def test_a_rollout_ends_at_its_time_limit_with_agents_still_on_their_way(lockstep):
    cfg = CrowdNavConfig(num_agents=2, num_slots=1, time_limit=2.0)
    case = scenarios.Case(
        start=[[0.0, 0.0], [0.0, 3.0]],
        goal=[[6.0, 0.0], [6.0, 3.0]],
        radius=[0.3, 0.3],
        v_pref=[1.0, 1.0],
    )
    steps = round(2.0 / cfg.dt)
    policy = FullSpeedAtMostSteps(cfg, limit=steps + 5)
    if lockstep:
        [rollout] = simulate_many([case], policy, cfg)
    else:
        rollout = simulate(case, policy, cfg)
    assert policy.calls == steps  # one query of both agents a step
    assert rollout.reached.shape == (steps, 2) and not rollout.reached.any()
    assert rollout.trajectory.time[-1] == pytest.approx(2.0)
