"""examples/retrain_shipped.py: the shipped records' phases replay with today's training
script, a replay resumes where it stopped, and bad records are usage errors."""

import json
import re
import runpy
import shlex
import subprocess
from pathlib import Path

import pytest
import torch

import agents
from agents.weights_io import load_network
from crowdnav_gym.config import CrowdNavConfig

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = "examples/retrain_shipped.py"
retrain_shipped = runpy.run_path(str(ROOT / SCRIPT))
train_parser = runpy.run_path(str(ROOT / "examples/train_sa_cadrl.py"))["parser"]

#: A record of two phases, each a few seconds of training, in the shipped records' form.
TINY = (
    "train_sa_cadrl.py --norm right --agents 2 --seed 3 --init-cases 3 --cases-per-episode 1"
    " --gradient-steps 2 --eval-interval 100 --out /elsewhere/net.pt --episodes {n}"
)
TINY_RECORD = {
    "command": TINY.format(n=3),
    "episodes": 3,
    "lookahead_reward": {"comfort_distance": 0.3, "norm_penalty": -0.2},
    "lookahead": {"norm_window": 0.5},
    "phases": [
        {"episodes": [0, 2], "command": TINY.format(n=2)},
        {"episodes": [2, 3], "command": TINY.format(n=3) + " --learning-rate 5e-4"},
    ],
}


@pytest.mark.parametrize("name", retrain_shipped["TRAINED"])
def test_every_shipped_record_replays_with_todays_training_script(name, tmp_path):
    record = json.loads(agents.weights_path(name).with_suffix(".json").read_text())
    out = tmp_path / f"{name}.pt"
    steps = retrain_shipped["plan"](record, out)
    assert len(steps) == len(record["phases"]) >= 2
    first = 0
    for (start, end, argv), phase in zip(steps, record["phases"], strict=True):
        assert [start, end] == phase["episodes"] and start == first
        a = train_parser().parse_args(argv)  # a renamed or dropped flag fails here
        assert a.out == str(out) and a.episodes == end and a.seed == record["seed"]
        assert a.norm == record["norm"] and a.agents == record["agents"]
        # Every phase writes the record's acting lookahead, the last one into the file.
        assert a.lookahead_norm_penalty == record["lookahead_reward"].get("norm_penalty")
        assert a.lookahead_norm_window == (record.get("lookahead") or {}).get("norm_window")
        first = end
    assert first == record["episodes"]


def test_a_record_without_phases_is_its_one_command():
    record = {"command": TINY.format(n=3), "episodes": 3, "resumed_at_episode": 2}
    [(start, end, argv)] = retrain_shipped["plan"](record, Path("/tmp/x.pt"))
    assert (start, end) == (0, 3)
    assert argv[-2:] == ["--out", "/tmp/x.pt"] and "/elsewhere/net.pt" not in argv


@pytest.mark.slow
def test_a_replay_stopped_after_a_phase_resumes_and_ends_as_one_never_stopped(
    tmp_path, monkeypatch
):
    retrain = retrain_shipped["retrain"]
    whole = retrain(TINY_RECORD, tmp_path / "whole" / "net.pt")
    assert [p["episodes"] for p in whole["phases"]] == [[0, 2], [2, 3]]
    assert all(str(tmp_path / "whole" / "net.pt") in p["command"] for p in whole["phases"])
    assert whole["episodes"] == 3 and whole["lookahead"] == {"norm_window": 0.5}
    assert whole["lookahead_reward"]["norm_penalty"] == -0.2
    # The record names the stack it ran on; the weight file leaves it out, so that the
    # same run on another machine writes the same metadata.
    assert whole["software"]["torch"] == torch.__version__ and whole["software"]["cpu"]
    assert "software" not in load_network(tmp_path / "whole" / "net.pt")[1]
    # Stopped as the second phase starts, then run again: the first is skipped.
    out = tmp_path / "stopped" / "net.pt"
    real_run, calls = subprocess.run, []

    def stop_at_the_second(argv, **kwargs):
        calls.append(argv)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real_run(argv, **kwargs)

    monkeypatch.setattr(subprocess, "run", stop_at_the_second)
    with pytest.raises(KeyboardInterrupt):
        retrain(TINY_RECORD, out)
    monkeypatch.setattr(subprocess, "run", real_run)
    resumed = retrain(TINY_RECORD, out)
    assert [p["episodes"] for p in resumed["phases"]] == [[0, 2], [2, 3]]
    a, b = (load_network(p)[0].state_dict() for p in (tmp_path / "whole" / "net.pt", out))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    policy = agents.load_policy("sa-cadrl-right", CrowdNavConfig(num_slots=1), weights=out)
    assert policy.lookahead.norm_window == 0.5  # acts as the record says


def _replayed(out: Path, done: int) -> None:
    """``out``'s files as a replay of TINY_RECORD leaves them after ``done`` phases."""
    steps = retrain_shipped["plan"](TINY_RECORD, out)
    entries = [{"episodes": [a, b], "command": "x"} for a, b, _ in steps[:done]]
    log = {"plan": [[a, b, c] for a, b, c in steps], "phases": entries}
    out.with_suffix(".replay.json").write_text(json.dumps(log))
    last = steps[done - 1]
    command = shlex.join(["train_sa_cadrl.py", *last[2]])
    record = {"command": command, "episodes": last[1], "phases": entries}
    out.with_suffix(".json").write_text(json.dumps(record))
    out.with_suffix(".zip").write_bytes(b"checkpoint")


def _refuse(*args, **kwargs):
    raise AssertionError(f"a phase ran: {args}")


def test_a_replay_run_again_when_done_trains_nothing(tmp_path, monkeypatch):
    out = tmp_path / "net.pt"
    _replayed(out, 2)
    monkeypatch.setattr(subprocess, "run", _refuse)
    assert retrain_shipped["retrain"](TINY_RECORD, out)["episodes"] == 3


def test_a_phase_trained_but_not_yet_logged_counts_as_done(tmp_path, monkeypatch):
    out = tmp_path / "net.pt"
    _replayed(out, 1)
    steps = retrain_shipped["plan"](TINY_RECORD, out)
    # Stopped between the training script's record and the replay's log: phase 2's
    # record is there, the log lists phase 1 only.
    command = shlex.join(["train_sa_cadrl.py", *steps[1][2]])
    second = {"episodes": [2, 3], "command": command, "commit": "c1", "seconds": 1.5}
    phases = [{"episodes": [0, 2], "command": "x"}, second]
    record = {"command": command, "episodes": 3, "phases": phases}
    out.with_suffix(".json").write_text(json.dumps(record))
    entries = retrain_shipped["progress"](out, steps)
    assert entries == phases
    # Run again, nothing trains, and the log lists both phases as the record does.
    monkeypatch.setattr(subprocess, "run", _refuse)
    record = retrain_shipped["retrain"](TINY_RECORD, out)
    assert record["phases"] == phases
    log = json.loads(out.with_suffix(".replay.json").read_text())
    assert log["phases"] == phases


@pytest.mark.parametrize(
    "leave, expected",
    [
        ("record", "already holds net's files from another run"),
        ("checkpoint", "already holds net's files from another run"),
        ("other plan", "is of another plan"),
        ("no checkpoint", "net.zip is missing: phase 2-3 resumes it"),
    ],
)
def test_a_folder_a_replay_cannot_carry_on_is_refused_before_anything_runs(
    leave, expected, tmp_path, monkeypatch
):
    out = tmp_path / "net.pt"
    if leave == "record":  # e.g. the README's training run, written to the same folder
        out.with_suffix(".json").write_text(json.dumps({"command": "x", "episodes": 1000}))
    elif leave == "checkpoint":
        out.with_suffix(".zip").write_bytes(b"checkpoint")
    else:
        _replayed(out, 1)
    record = TINY_RECORD
    if leave == "other plan":
        record = {**TINY_RECORD, "phases": TINY_RECORD["phases"][:1], "episodes": 2}
    if leave == "no checkpoint":
        out.with_suffix(".zip").unlink()
    monkeypatch.setattr(subprocess, "run", _refuse)
    with pytest.raises(ValueError, match=expected):
        retrain_shipped["retrain"](record, out)


def _phase(first: int, last: int, extra: str = "") -> dict:
    return {"episodes": [first, last], "command": TINY.format(n=last) + extra}


@pytest.mark.parametrize(
    "change, expected",
    [
        ({"phases": [_phase(0, 2), _phase(3, 4)]}, "starts at episode 3, where the one before"),
        ({"phases": [_phase(1, 2)]}, "starts at episode 1, where the one before ended at 0"),
        (
            {"phases": [{"episodes": [0, 2], "command": TINY.format(n=5)}]},
            "trains to --episodes 5 but lists episodes [0, 2]",
        ),
        ({"phases": [_phase(0, 2, " --no-such-flag")]}, "unrecognized arguments: --no-such"),
        # Shortened, --out would escape the replacement and write to the old place.
        ({"phases": [_phase(0, 2, " --tensorb /old/tb")]}, "unrecognized arguments: --tensorb"),
        ({"phases": 3}, "the record's phases: 3; allowed: a list of phases"),
        ({"phases": [{"episodes": [0, 2], "command": None}]}, "phase 0 of the record has no"),
        ({"phases": [{"episodes": [0, 2], "command": 3}]}, "phase 0 of the record has no"),
        ({"lookahead_reward": ["x"]}, "the record's lookahead_reward: ['x']; allowed: an"),
        ({"lookahead": {"norm_window": "abc"}}, "lookahead.norm_window: 'abc'; allowed: a"),
        # Numbers the training script refuses, only once its first phase has started.
        (
            {"lookahead_reward": {"norm_penalty": float("nan")}},
            "lookahead_reward.norm_penalty: config field 'norm_penalty': got nan; allowed",
        ),
        (
            {"lookahead_reward": {"norm_penalty": 5}},
            "'norm_penalty': got 5; allowed: a finite number in [-100.0, 0.0]",
        ),
        ({"lookahead": {"norm_window": -1}}, "lookahead.norm_window: norm_window -1; allowed"),
    ],
)
def test_a_record_that_cannot_be_replayed_is_refused_naming_why(change, expected):
    with pytest.raises(ValueError, match=re.escape(expected)):
        retrain_shipped["plan"]({**TINY_RECORD, **change}, Path("/tmp/x.pt"))


def test_a_record_whose_paths_hold_spaces_replays_them_whole():
    command = shlex.join(["train_sa_cadrl.py", *TINY.format(n=3).split()[1:], "--out", "/a b/c.pt"])
    [(_, _, argv)] = retrain_shipped["plan"]({"command": command, "episodes": 3}, Path("/x/y.pt"))
    assert "b/c.pt" not in " ".join(argv) and argv[-2:] == ["--out", "/x/y.pt"]


@pytest.mark.parametrize(
    "args, text, expected",
    [
        (["cadrl", "orca"], None, "unknown policy orca; allowed: cadrl, sa-cadrl-none"),
        ([], None, "give shipped policy names or --record"),
        (["--record", "{rec}"], "not json", "rec.json is not valid JSON"),
        (["--record", "{rec}"], '{"episodes": 3}', "not a training record (no 'command')"),
        (
            ["--record", "{rec}"],
            json.dumps({"command": "table1.py --cases 2"}),
            "runs ['table1.py']; allowed: train_sa_cadrl.py",
        ),
        (
            ["--record", "{rec}"],
            json.dumps({"command": "train_sa_cadrl.py --episodes 2"}),
            "phase 0 of the record: episodes [0, None]; allowed: [first, last]",
        ),
        (["--record", "{tmp}/missing.json"], None, "missing.json: no such file"),
        (["cadrl", "--out", "{rec}/sub"], "a file", "rec.json is a file; allowed: a folder"),
        (["--record", "{tmp}"], None, "is a folder"),
    ],
)
def test_bad_requests_are_usage_errors_naming_what_is_wrong(
    args, text, expected, run_script, tmp_path
):
    rec = tmp_path / "rec.json"
    if text is not None:
        rec.write_text(text)
    argv = [a.format(rec=rec, tmp=tmp_path) for a in args]
    out = [] if "--out" in argv else ["--out", str(tmp_path / "out")]
    code, err = run_script(SCRIPT, *argv, *out)
    assert code == 2 and expected in err
    assert not (tmp_path / "out").exists()  # refused before anything is written
