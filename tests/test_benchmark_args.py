"""The benchmark scripts' bad input: each is refused with a usage error (exit code 2) that
names the argument, before any evaluation starts, or, where it has a sensible meaning,
runs (an agent count the paper has no figures for, a name given twice)."""

from __future__ import annotations

import json
import runpy
from pathlib import Path
from typing import Any

import pytest

import agents
from agents import evaluation
from crowdnav_gym import scenarios
from crowdnav_gym.config import CrowdNavConfig

ROOT = Path(__file__).resolve().parents[1]


def _run(
    script: str, *args: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> tuple[Any, str, str]:
    """``python SCRIPT ARGS`` in-process: its exit code (0 if it returns), stdout and
    stderr. The fixture in conftest returns stderr only; the refusals here must also
    show that nothing was printed (no row run) before them."""
    monkeypatch.setattr("sys.argv", [script, *args])
    try:
        runpy.run_path(str(ROOT / script), run_name="__main__")
        code: Any = 0
    except SystemExit as exit_info:
        code = exit_info.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture
def no_evaluation(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any evaluation fails the test: the refusal must come first. The scripts import
    ``evaluate`` from :mod:`agents.evaluation` when run, so they get this one."""

    def refuse(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("evaluate ran before the bad input was refused")

    monkeypatch.setattr(evaluation, "evaluate", refuse)


@pytest.fixture
def bad_weights(tmp_path: Path) -> Path:
    path = tmp_path / "corrupt.pt"
    path.write_bytes(b"not a weight file" * 10)
    return path


def _weights(name: str) -> str:
    return str(agents.weights_path(name))


# --- table1.py ---------------------------------------------------------------------


def test_table1_runs_agent_counts_the_paper_lacks_and_each_name_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    calls: list[tuple[str, int]] = []
    real = evaluation.evaluate

    def counted(policy: str, cases: list, config: CrowdNavConfig, **kwargs: Any) -> dict:
        calls.append((policy, config.num_agents))
        return real(policy, cases, config, **kwargs)

    monkeypatch.setattr(evaluation, "evaluate", counted)
    args = ["--cases", "1", "--agents", "2", "3", "2", "--policies", "orca", "orca"]
    args += ["--processes", "1", "--out", str(tmp_path)]
    code, _, err = _run("benchmarks/table1.py", *args, monkeypatch=monkeypatch, capsys=capsys)
    assert code == 0, err
    # Each agent count and policy once, in the order first given.
    assert calls == [("orca", 2), ("orca", 3)]
    found = json.loads((tmp_path / "table1.json").read_text())
    assert list(found["results"]) == ["2-agents/orca", "3-agents/orca"]
    assert found["args"]["agents"] == [2, 3] and found["args"]["policies"] == ["orca"]
    md = (tmp_path / "table1.md").read_text()
    paper = md.split("Paper (Chen et al., IROS 2017, Table 1):")[1].strip().splitlines()
    header, rule, two, three = paper
    assert two.startswith("| 2 | ORCA | 0.46 / 0.49 / 0.82 |")
    assert three == "| 3 | ORCA | - | - | - | - | - |"
    # Well-formed: every row of the paper's table has its header's cells.
    assert {row.count("|") for row in paper} == {header.count("|")}


@pytest.mark.parametrize(
    ("pair", "message"),
    [
        ("sa-cadrl-right={bad}", "is not a readable weight file"),
        (f"sa-cadrl-right={_weights('sa-cadrl-left')}", "trained with norm 'left'"),
        (f"sa-cadrl-none={_weights('cadrl')}", "policy 'sa-cadrl-none' needs a SymmetricValueNet"),
    ],
    ids=["corrupt", "other-norm", "other-network"],
)
def test_table1_refuses_weights_it_cannot_load_before_any_row(
    pair: str,
    message: str,
    bad_weights: Path,
    no_evaluation: None,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture,
) -> None:
    name = pair.split("=")[0]
    out = tmp_path / "out"
    # ORCA first: before the fix its row ran, then the bad file's raised a traceback.
    args = ["--cases", "1", "--agents", "2", "--policies", "orca", name]
    args += ["--weights", pair.format(bad=bad_weights), "--out", str(out)]
    code, printed, err = _run("benchmarks/table1.py", *args, monkeypatch=monkeypatch, capsys=capsys)
    assert code == 2 and f"error: --weights {name}: " in err and message in err
    assert printed == "" and not out.exists()


def test_table1_refuses_two_weight_files_for_one_policy(
    no_evaluation: None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    one, other = tmp_path / "a.pt", tmp_path / "b.pt"
    for path in (one, other):
        path.write_bytes(Path(_weights("sa-cadrl-right")).read_bytes())
    args = ["--weights", f"sa-cadrl-right={one}", "--weights", f"sa-cadrl-right={other}"]
    code, _, err = _run("benchmarks/table1.py", *args, monkeypatch=monkeypatch, capsys=capsys)
    assert code == 2 and "--weights sa-cadrl-right: given twice" in err


@pytest.mark.parametrize(
    "script",
    ["benchmarks/table1.py", "benchmarks/norm_tradeoff.py", "benchmarks/orca_sensitivity.py"],
)
@pytest.mark.parametrize("below", [False, True], ids=["file", "below-a-file"])
def test_an_out_that_is_a_file_is_refused_before_any_evaluation(
    script: str,
    below: bool,
    no_evaluation: None,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture,
) -> None:
    existing = tmp_path / "results.txt"
    existing.write_text("keep me\n")
    out = existing / "sub" if below else existing
    args = ["--cases", "1", "--processes", "1", "--out", str(out)]
    code, printed, err = _run(script, *args, monkeypatch=monkeypatch, capsys=capsys)
    assert code == 2 and f"error: --out {out}: {existing} is a file" in err
    assert "allowed: an existing or new folder" in err
    assert existing.read_text() == "keep me\n" and "|" not in printed


@pytest.mark.parametrize("script", ["examples/demo.py", "examples/compare_policies.py"])
@pytest.mark.parametrize("below", [False, True], ids=["file", "below-a-file"])
def test_an_example_given_a_file_as_out_says_so_before_any_episode(
    script: str, below: bool, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    # demo.py --out outputs/demo.png: the file the README names, given as the folder.
    existing = tmp_path / "demo.png"
    existing.write_bytes(b"a picture")
    out = existing / "sub" if below else existing
    code, printed, err = _run(script, "--out", str(out), monkeypatch=monkeypatch, capsys=capsys)
    assert code == 2 and f"error: --out {out}: {existing} is a file" in err
    assert "allowed: an existing or new folder" in err
    assert existing.read_bytes() == b"a picture" and printed == ""


@pytest.mark.parametrize(
    ("script", "args"),
    [
        ("benchmarks/table1.py", ["--policies", "sa-cadrl-right", "--weights"]),
        ("benchmarks/norm_tradeoff.py", ["--weights"]),
    ],
)
def test_weights_of_another_slot_count_say_which_file_to_train_not_the_envs_advice(
    script: str, args: list, no_evaluation: None, tmp_path: Path, monkeypatch, capsys
) -> None:
    # A network trained with --agents 3 has 2 slots; these scripts run the shipped 3, and
    # have no way to "set the env's num_slots", which the env's own message advises.
    from agents.networks import SymmetricValueNet
    from agents.weights_io import save_network

    two = save_network(SymmetricValueNet(num_slots=2), tmp_path / "two.pt", {"norm": "right"})
    given = f"sa-cadrl-right={two}" if script.endswith("table1.py") else str(two)
    out = ["--out", str(tmp_path / "out")]
    code, printed, err = _run(script, *args, given, *out, monkeypatch=monkeypatch, capsys=capsys)
    assert code == 2 and printed == ""
    assert f"{two} holds a network of 2 neighbour slots; {Path(script).name} runs " in err
    assert "with 3, the shipped networks'; allowed: a file trained with 3 slots" in err
    assert "examples/train_sa_cadrl.py --agents 4" in err and "set the env's" not in err


# --- norm_tradeoff.py, diff_drive_eval.py ---------------------------------------------


def test_the_norm_tradeoff_refuses_a_corrupt_weight_file_before_any_evaluation(
    bad_weights: Path, no_evaluation: None, tmp_path: Path, monkeypatch, capsys
) -> None:
    out = tmp_path / "out"
    args = ["--weights", str(bad_weights), "--out", str(out)]
    code, _, err = _run(
        "benchmarks/norm_tradeoff.py", *args, monkeypatch=monkeypatch, capsys=capsys
    )
    assert code == 2 and "error: --weights: " in err and "not a readable weight file" in err
    assert not out.exists()


@pytest.mark.parametrize("which", ["corrupt", "other-norm"])
def test_diff_drive_refuses_weights_it_cannot_load_before_any_episode(
    which: str, bad_weights: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    path = str(bad_weights) if which == "corrupt" else _weights("sa-cadrl-left")
    message = "not a readable weight file" if which == "corrupt" else "trained with norm 'left'"
    # Small, so that before the fix (a traceback after the first rows) it fails fast.
    args = ["--cases", "1", "--scenarios", "random", "corridor", "--weights", path]
    code, printed, err = _run(
        "benchmarks/diff_drive_eval.py", *args, monkeypatch=monkeypatch, capsys=capsys
    )
    assert code == 2 and "error: --weights: " in err and message in err
    assert printed == ""  # not even the table's header: no episode ran


def test_diff_drive_refuses_weights_with_untrained(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    args = ["--cases", "1", "--scenarios", "random", "--untrained"]
    args += ["--weights", _weights("sa-cadrl-right")]
    code, printed, err = _run(
        "benchmarks/diff_drive_eval.py", *args, monkeypatch=monkeypatch, capsys=capsys
    )
    # argparse names the second of the two given as the one not allowed.
    assert code == 2 and "argument --weights: not allowed with argument --untrained" in err
    assert printed == ""


# --- env_speed.py, training_speed.py --------------------------------------------------


def test_env_speed_runs_with_fewer_than_four_steps(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    # ORCA runs a quarter of --steps; with 1 it ran none and divided by zero.
    code, printed, err = _run(
        "benchmarks/env_speed.py", "--steps", "1", monkeypatch=monkeypatch, capsys=capsys
    )
    assert code == 0, err
    rows = [line.split() for line in printed.splitlines()[1:] if not line.startswith("numpy")]
    assert [(r[0], r[1]) for r in rows] == [
        (n, crowd) for n in ("2", "4", "10") for crowd in ("noncooperative", "static", "orca")
    ]
    assert all(float(r[2]) > 0 for r in rows)


def test_training_speed_bounds_agents_by_the_network_slots(
    monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    # 66 agents need 65 neighbour slots, more than a config allows: refused as --agents,
    # not as a config field the user never passed.
    code, printed, err = _run(
        "benchmarks/training_speed.py", "--agents", "66", monkeypatch=monkeypatch, capsys=capsys
    )
    assert code == 2 and "argument --agents: '66'; allowed: an integer in [2, 65]" in err
    assert "num_slots" not in err and printed == ""


# --- agents.evaluation.evaluate -------------------------------------------------------


class _InlinePool:
    """A stand-in for ProcessPoolExecutor that records its worker count and runs the
    jobs in this process: the cap is checked without starting any process."""

    workers: list[int] = []

    def __init__(
        self, max_workers: int, initializer: Any, initargs: tuple, mp_context: Any = None
    ) -> None:
        type(self).workers.append(max_workers)
        initializer(*initargs)

    def __enter__(self) -> _InlinePool:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def map(self, fn: Any, jobs: list, chunksize: int = 1) -> Any:
        assert chunksize >= 1
        return map(fn, jobs)


def _two_cases() -> tuple[CrowdNavConfig, list[scenarios.Case]]:
    config = CrowdNavConfig(num_agents=2, num_slots=3)
    cases = scenarios.test_set(1, 2, seed=5, config=config, interacting=True)
    assert len(cases) == 2  # the case and its reflection
    return config, cases


def test_evaluate_starts_no_more_workers_than_cases(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(evaluation, "ProcessPoolExecutor", _InlinePool)
    monkeypatch.setattr(_InlinePool, "workers", [])
    config, cases = _two_cases()
    evaluation.evaluate("orca", cases, config, processes=64)
    evaluation.evaluate("orca", cases[:1], config, processes=256)
    evaluation.evaluate("orca", cases, config, processes=2)
    assert _InlinePool.workers == [2, 1, 2]


def test_a_capped_pool_gives_the_serial_figures_bit_for_bit() -> None:
    config, cases = _two_cases()
    alone = evaluation.evaluate("orca", cases, config, processes=1, seed=3)
    shared = evaluation.evaluate("orca", cases, config, processes=16, seed=3)
    # JSON text compares NaN (a kind no trajectory met) with NaN as equal.
    assert json.dumps(alone, sort_keys=True) == json.dumps(shared, sort_keys=True)
