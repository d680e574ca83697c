"""examples/retrain_shipped.py: the shipped records' phases replay with today's training
script, a replay resumes where it stopped, and bad records are usage errors."""

import json
import runpy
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
def test_a_replay_stopped_after_a_phase_resumes_and_ends_as_one_never_stopped(tmp_path):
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
    # Stopped after the first phase, then run whole: the first is skipped.
    out = tmp_path / "stopped" / "net.pt"
    retrain({**TINY_RECORD, "phases": TINY_RECORD["phases"][:1]}, out)
    resumed = retrain(TINY_RECORD, out)
    assert [p["episodes"] for p in resumed["phases"]] == [[0, 2], [2, 3]]
    a, b = (load_network(p)[0].state_dict() for p in (tmp_path / "whole" / "net.pt", out))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    policy = agents.load_policy("sa-cadrl-right", CrowdNavConfig(num_slots=1), weights=out)
    assert policy.lookahead.norm_window == 0.5  # acts as the record says


def test_a_replay_run_again_when_done_trains_nothing(tmp_path, monkeypatch):
    out = tmp_path / "net.pt"
    done = {**TINY_RECORD, "command": "train_sa_cadrl.py --episodes 3", "commit": "x"}
    out.with_suffix(".json").write_text(json.dumps(done))

    def refuse(*args, **kwargs):
        raise AssertionError(f"a phase ran: {args}")

    monkeypatch.setattr(subprocess, "run", refuse)
    assert retrain_shipped["retrain"](TINY_RECORD, out)["episodes"] == 3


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
    code, err = run_script(SCRIPT, *argv, "--out", str(tmp_path / "out"))
    assert code == 2 and expected in err
    assert not (tmp_path / "out").exists()  # refused before anything is written
