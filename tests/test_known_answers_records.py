"""Known answers for what the record scripts do with hand-made records:
``examples/retrain_shipped.py`` (the exact commands a dry run prints, where a replay
carries on, what it refuses) and ``examples/plot_training.py`` (the data each panel
draws). Nothing trains: the training script's run is replaced where a phase would run."""

from __future__ import annotations

import json
import runpy
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
RETRAIN = "examples/retrain_shipped.py"
PLOT = "examples/plot_training.py"
retrain_shipped = runpy.run_path(str(ROOT / RETRAIN))
plot_training = runpy.run_path(str(ROOT / PLOT))

#: The training script's flags of every phase, as a record's command has them.
BASE = (
    "--norm right --agents 2 --seed 3 --init-cases 3 --cases-per-episode 1"
    " --gradient-steps 2 --eval-interval 100"
)
#: Each phase's command names places (``--out=``, ``--tensorboard``) and a lookahead of
#: its own, all replaced by the replay's.
COMMAND = (
    "examples/train_sa_cadrl.py " + BASE + " --out=/old/net.pt --tensorboard /old/tb"
    " --lookahead-norm-penalty -0.5 --episodes {n}"
)
RECORD = {
    "command": COMMAND.format(n=5),
    "episodes": 5,
    "lookahead_reward": {"norm_penalty": -0.2},
    "lookahead": {"norm_window": 0.5},
    "phases": [
        {"episodes": [0, 2], "command": COMMAND.format(n=2)},
        {"episodes": [2, 5], "command": COMMAND.format(n=5) + " --learning-rate 5e-4"},
    ],
}
ACTING = ["--lookahead-norm-penalty", "-0.2", "--lookahead-norm-window", "0.5"]


def _args(out: Path, n: int, extra: tuple[str, ...] = ()) -> list[str]:
    """The arguments the replay gives the training script for the phase ending at ``n``."""
    return [*BASE.split(), "--episodes", str(n), *extra, "--out", str(out), *ACTING]


def _expected_steps(out: Path) -> list[tuple[int, int, list[str]]]:
    return [(0, 2, _args(out, 2)), (2, 5, _args(out, 5, ("--learning-rate", "5e-4")))]


def _line(first: int, last: int, argv: list[str]) -> str:
    return f"phase {first}-{last}: " + shlex.join(["train_sa_cadrl.py", *argv])


def _log(out: Path, done: int, plan: list | None = None) -> list[dict[str, Any]]:
    """A replay log of RECORD on ``out`` with ``done`` phases done, and a checkpoint."""
    steps = _expected_steps(out)
    entries = [{"episodes": [a, b], "command": f"done {a}"} for a, b, _ in steps[:done]]
    plan = [list(s) for s in steps] if plan is None else plan
    out.with_suffix(".replay.json").write_text(json.dumps({"plan": plan, "phases": entries}))
    out.with_suffix(".zip").write_bytes(b"checkpoint")
    return entries


def _main(argv: list[str], monkeypatch, capsys) -> str:
    monkeypatch.setattr(sys, "argv", [RETRAIN, *argv])
    runpy.run_path(str(ROOT / RETRAIN), run_name="__main__")
    return capsys.readouterr().out


def _no_training(*args, **kwargs):
    raise AssertionError(f"a phase ran: {args}")


# -- retrain_shipped: the plan -----------------------------------------------------------


def test_the_plan_replaces_places_and_lookahead_keeping_phase_order(tmp_path) -> None:
    out = tmp_path / "net.pt"
    assert retrain_shipped["plan"](RECORD, out) == _expected_steps(out)


def test_a_record_without_acting_lookahead_adds_no_flags(tmp_path) -> None:
    record = {"command": "train_sa_cadrl.py " + BASE + " --episodes 3", "episodes": 3}
    [step] = retrain_shipped["plan"](record, tmp_path / "n.pt")
    assert step == (0, 3, [*BASE.split(), "--episodes", "3", "--out", str(tmp_path / "n.pt")])


def test_phases_that_overlap_are_refused() -> None:
    phases = [
        {"episodes": [0, 2], "command": COMMAND.format(n=2)},
        {"episodes": [1, 5], "command": COMMAND.format(n=5)},
    ]
    with pytest.raises(
        ValueError,
        match=r"phase 1 of the record starts at episode 1, where the one before ended at 2",
    ):
        retrain_shipped["plan"]({**RECORD, "phases": phases}, Path("/tmp/x.pt"))


# -- retrain_shipped: the dry run --------------------------------------------------------


def _dry_run(rec: Path, folder: Path, monkeypatch, capsys) -> str:
    """What ``--record rec --out folder --dry-run`` prints, :data:`RECORD` written to
    ``rec`` and any training run refused."""
    rec.write_text(json.dumps(RECORD))
    monkeypatch.setattr(subprocess, "run", _no_training)
    return _main(["--record", str(rec), "--out", str(folder), "--dry-run"], monkeypatch, capsys)


def test_a_dry_run_prints_each_phase_command_and_writes_nothing(
    tmp_path, monkeypatch, capsys
) -> None:
    folder = tmp_path / "out dir"
    printed = _dry_run(tmp_path / "my run.json", folder, monkeypatch, capsys)
    out = folder / "my run.pt"  # named after the record's file, not "my run.json.pt"
    assert printed.splitlines() == [_line(*step) for step in _expected_steps(out)]
    assert not folder.exists()


def test_a_dry_run_of_a_stopped_replay_shows_where_it_carries_on_and_changes_nothing(
    tmp_path, monkeypatch, capsys
) -> None:
    folder = tmp_path / "o"
    folder.mkdir()
    out = folder / "rec.pt"
    _log(out, 1)
    before = {p: p.read_bytes() for p in folder.iterdir()}
    printed = _dry_run(tmp_path / "rec.json", folder, monkeypatch, capsys)
    steps = _expected_steps(out)
    assert printed.splitlines() == ["phase 0-2: done", _line(*steps[1])]
    assert {p: p.read_bytes() for p in folder.iterdir()} == before


@pytest.mark.parametrize("phases, noted", [(False, True), (True, False)])
def test_only_a_resumed_record_without_phases_says_it_replays_from_episode_0(
    phases, noted, tmp_path, monkeypatch, capsys
) -> None:
    record = {"command": "train_sa_cadrl.py " + BASE + " --episodes 3", "episodes": 3}
    record["resumed_at_episode"] = 2
    if phases:
        record["phases"] = [{"episodes": [0, 3], "command": record["command"]}]
    rec = tmp_path / "r.json"
    rec.write_text(json.dumps(record))
    folder = tmp_path / "o"
    printed = _main(["--record", str(rec), "--out", str(folder), "--dry-run"], monkeypatch, capsys)
    note = "r: the record is of a resumed run and lists no phases; its last command is replayed"
    assert (note in printed) == noted
    assert printed.splitlines()[-1] == _line(
        0, 3, [*BASE.split(), "--episodes", "3", "--out", str(folder / "r.pt")]
    )


def test_names_and_a_record_together_are_a_usage_error(run_script, tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(subprocess, "run", _no_training)
    rec = tmp_path / "r.json"
    rec.write_text(json.dumps(RECORD))
    code, err = run_script(RETRAIN, "cadrl", "--record", str(rec), "--out", str(tmp_path / "o"))
    assert code == 2 and "give shipped policy names or --record, one of the two" in err


# -- retrain_shipped: where a replay carries on ------------------------------------------


def _written(out: Path, command_args: list[str], episodes: int, **more: Any) -> None:
    record = {"command": shlex.join(["train_sa_cadrl.py", *command_args]), "episodes": episodes}
    out.with_suffix(".json").write_text(json.dumps({**record, **more}))


def test_a_record_of_another_command_or_unfinished_phase_is_not_a_phase_done(tmp_path) -> None:
    out = tmp_path / "net.pt"
    steps = _expected_steps(out)
    entries = _log(out, 1)
    # The episodes of phase 2, by another command.
    _written(out, steps[0][2], 5)
    assert retrain_shipped["progress"](out, steps) == entries
    # Phase 2's command, stopped before its last episode.
    _written(out, steps[1][2], 4)
    assert retrain_shipped["progress"](out, steps) == entries


def test_a_phase_trained_but_not_logged_is_taken_from_the_record(tmp_path) -> None:
    out = tmp_path / "net.pt"
    steps = _expected_steps(out)
    entries = _log(out, 1)
    # The record's last phase is not this one (it lists [0, 5]): episodes and command.
    _written(out, steps[1][2], 5, phases=[{"episodes": [0, 5], "command": "other"}])
    command = shlex.join(["train_sa_cadrl.py", *steps[1][2]])
    expected = [*entries, {"episodes": [2, 5], "command": command}]
    assert retrain_shipped["progress"](out, steps) == expected


def test_a_log_of_a_shorter_plan_is_refused(tmp_path) -> None:
    out = tmp_path / "net.pt"
    steps = _expected_steps(out)
    _log(out, 1, plan=[list(steps[0])])
    with pytest.raises(ValueError, match="is of another plan; allowed: the same record"):
        retrain_shipped["progress"](out, steps)


# -- retrain_shipped: running the phases (the training script replaced) ------------------


def _fake_training(out: Path, runs: list, resumed_at=None):
    """A stand-in for the training script's run: writes its record as the script
    would (``resumed_at`` overriding where it took over, ``"end"`` for its last
    episode), after checking the log."""

    def run(argv, **kwargs):
        log = json.loads(out.with_suffix(".replay.json").read_text())
        runs.append((argv, len(log["phases"])))
        args = argv[2:]
        last = int(args[args.index("--episodes") + 1])
        first = 0 if not runs[:-1] else runs[-2][2]
        runs[-1] = (*runs[-1], last)
        phases = [{"episodes": [first, last], "command": "phase", "commit": "c"}]
        _written(
            out,
            args,
            last,
            phases=phases,
            resumed_at_episode={None: first, "end": last}.get(resumed_at, resumed_at),
        )
        return subprocess.CompletedProcess(argv, 0)

    return run


def test_a_replay_runs_each_phase_once_in_order_logging_before_and_after(
    tmp_path, monkeypatch, capsys
) -> None:
    out = tmp_path / "net.pt"
    runs: list = []
    monkeypatch.setattr(subprocess, "run", _fake_training(out, runs))
    record = retrain_shipped["retrain"](RECORD, out)
    script = str(ROOT / "examples" / "train_sa_cadrl.py")
    steps = _expected_steps(out)
    # Each phase's run, with the log listing the phases before it.
    assert runs == [([sys.executable, script, *argv], k, b) for k, (_, b, argv) in enumerate(steps)]
    assert record["episodes"] == 5
    log = json.loads(out.with_suffix(".replay.json").read_text())
    assert log["plan"] == [list(s) for s in steps]
    assert [p["episodes"] for p in log["phases"]] == [[0, 2], [2, 5]]
    assert capsys.readouterr().out.splitlines() == [_line(*s) for s in steps]


def test_a_phase_whose_record_does_not_show_it_trained_is_an_error(tmp_path, monkeypatch) -> None:
    out = tmp_path / "net.pt"
    # The second phase's record says it trained from episode 0, not from 2.
    monkeypatch.setattr(subprocess, "run", _fake_training(out, [], resumed_at=0))
    with pytest.raises(RuntimeError, match=r"phase 2-5 did not train episodes 2-5"):
        retrain_shipped["retrain"](RECORD, out)


def test_a_phase_resumed_from_its_last_episodes_checkpoint_is_a_phase_done(
    tmp_path, monkeypatch
) -> None:
    """Killed after its last episode's checkpoint but before its record (the final
    evaluation), a phase run again resumes at its last episode, trains nothing more and
    writes the record: resumed_at_episode == last is that phase done, not an error."""
    out = tmp_path / "net.pt"
    monkeypatch.setattr(subprocess, "run", _fake_training(out, [], resumed_at="end"))
    record = retrain_shipped["retrain"](RECORD, out)
    assert record["episodes"] == 5
    log = json.loads(out.with_suffix(".replay.json").read_text())
    assert [p["episodes"] for p in log["phases"]] == [[0, 2], [2, 5]]


# -- plot_training: the data drawn -------------------------------------------------------


def _validation(episode: int, k: int) -> dict[str, Any]:
    pref = {kind: [10 + k + j, 50 + k + j] for j, kind in enumerate(plot_training["KINDS"])}
    return {
        "episode": episode,
        "success_rate": 80 + k,
        "collision_rate": 5 + k,
        "norm_preference": pref,
    }


LABELS = [
    "success %",
    "collision %",
    "passing right-handed %",
    "crossing right-handed %",
    "overtaking right-handed %",
]


def test_each_panel_draws_its_records_rates_against_episodes(tmp_path) -> None:
    a = [_validation(25, 0), _validation(50, 1)]
    b = [_validation(100, 2), _validation(200, 3), _validation(300, 4)]
    fig = plot_training["build_figure"]([Path("runs/a.json"), Path("b.json")], [a, b])
    first, second = fig.axes
    assert [ax.get_title() for ax in fig.axes] == ["a", "b"]
    assert first.get_position().x0 < second.get_position().x0  # in the order given
    for ax, curve in ((first, a), (second, b)):
        assert [line.get_label() for line in ax.lines] == LABELS
        assert ax.get_xlabel() == "episode"
        for line in ax.lines:
            assert list(line.get_xdata()) == [c["episode"] for c in curve]
        got = [list(line.get_ydata()) for line in ax.lines]
        assert got == [
            [c["success_rate"] for c in curve],
            [c["collision_rate"] for c in curve],
            *([c["norm_preference"][kind][1] for c in curve] for kind in plot_training["KINDS"]),
        ]
        assert [line.get_linestyle() for line in ax.lines] == ["-", "-", "--", "--", "--"]
    # One legend, on the first panel, naming the five curves.
    assert [t.get_text() for t in first.get_legend().get_texts()] == LABELS
    assert second.get_legend() is None


def test_a_single_validation_is_centred_on_a_span_from_episode_0() -> None:
    fig = plot_training["build_figure"]([Path("a.json")], [[_validation(50, 0)]])
    assert fig.axes[0].get_xlim() == (0, 100)


def test_curves_up_to_the_marked_length_are_marked() -> None:
    n = plot_training["MARKED_UP_TO"]
    for length, marked in ((n, True), (n + 1, False)):
        curve = [_validation(10 * (i + 1), 0) for i in range(length)]
        fig = plot_training["build_figure"]([Path("a.json")], [curve])
        assert all((line.get_marker() == "o") == marked for line in fig.axes[0].lines)


def test_the_plot_writes_where_out_says_and_nowhere_else(tmp_path, monkeypatch, capsys) -> None:
    rec = tmp_path / "r.json"
    rec.write_text(json.dumps({"training_curve": [_validation(5, 0)]}))
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "pics" / "c.png"
    out.parent.mkdir()
    monkeypatch.setattr(sys, "argv", [PLOT, str(rec), "--out", str(out)])
    runpy.run_path(str(ROOT / PLOT), run_name="__main__")
    assert capsys.readouterr().out == f"wrote {out}\n"
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == [
        Path("pics"),
        Path("pics/c.png"),
        Path("r.json"),
    ]
