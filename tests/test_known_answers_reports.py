"""Known answers for what a user reads: the paper's Table 1 figures as the benchmark
quotes them, and the rows, files and JSON keys the reporting scripts write for small
hand-made results (benchmarks/table1.py, benchmarks/norm_tradeoff.py,
examples/compare_policies.py), checked cell by cell against figures worked out by hand.
The scripts' evaluations and test sets are replaced by fakes, so no episode runs."""

from __future__ import annotations

import json
import math
import runpy
import shutil
from dataclasses import asdict
from pathlib import Path
from types import ModuleType, SimpleNamespace
from typing import Any

import numpy as np
import pytest
import torch

import agents
from agents import evaluation
from agents.json_records import dumps
from agents.networks import CADRLValueNet
from agents.weights_io import load_network, save_network
from crowdnav_gym import metrics, scenarios
from tests.script_modules import load_script

ROOT = Path(__file__).resolve().parents[1]
NAN = float("nan")


def _module(script: str) -> ModuleType:
    return load_script(script, "reports_")


def _run(script: str, *args: str, monkeypatch: pytest.MonkeyPatch, capsys) -> str:
    """``python SCRIPT ARGS`` in-process; its stdout."""
    monkeypatch.setattr("sys.argv", [script, *args])
    runpy.run_path(str(ROOT / script), run_name="__main__")
    return capsys.readouterr().out


# --- the paper's Table 1 -------------------------------------------------------------

#: Chen et al., IROS 2017, Table 1: (agents, policy, extra time avg / 75th / 90th (s),
#: min separation 10th / avg (m), passing, crossing, overtaking [left, right] (%)).
PAPER_TABLE_1 = [
    (2, "orca", (0.46, 0.49, 0.82), (0.108, 0.131), (45, 55), (51, 49), (50, 50)),
    (2, "cadrl", (0.25, 0.30, 0.47), (0.153, 0.189), (37, 63), (38, 62), (43, 57)),
    (2, "sa-cadrl-none", (0.27, 0.28, 0.54), (0.169, 0.189), (10, 90), (32, 68), (63, 37)),
    (2, "sa-cadrl-left", (0.30, 0.36, 0.67), (0.163, 0.192), (98, 2), (85, 15), (86, 14)),
    (2, "sa-cadrl-right", (0.31, 0.38, 0.69), (0.168, 0.199), (2, 98), (15, 85), (17, 83)),
    (4, "orca", (0.86, 1.14, 1.80), (0.106, 0.125), (46, 54), (50, 50), (48, 52)),
    (4, "cadrl", (0.41, 0.54, 0.76), (0.096, 0.173), (31, 69), (41, 59), (46, 54)),
    (4, "sa-cadrl-none", (0.44, 0.63, 0.85), (0.162, 0.183), (33, 67), (33, 67), (62, 38)),
    (4, "sa-cadrl-left", (0.49, 0.69, 1.00), (0.155, 0.178), (83, 17), (67, 33), (73, 27)),
    (4, "sa-cadrl-right", (0.46, 1.63, 1.02), (0.155, 0.180), (12, 88), (29, 71), (30, 70)),
]


def _paper_cells(times, seps, passing, crossing, overtaking) -> str:
    return " | ".join(
        [
            " / ".join(f"{t:.2f}" for t in times),
            " / ".join(f"{s:.3f}" for s in seps),
            *(f"{left} / {right}" for left, right in (passing, crossing, overtaking)),
        ]
    )


PAPER_CELLS = {(n, name): _paper_cells(*cells) for n, name, *cells in PAPER_TABLE_1}


def test_table1_quotes_the_papers_figures_cell_by_cell_under_each_agent_count():
    table1 = _module("benchmarks/table1.py")
    assert table1.PAPER == PAPER_CELLS
    assert table1.PAPER[(2, "sa-cadrl-right")].split(" | ")[2] == "2 / 98"  # passing L / R
    assert list(table1.PAPER_NOTES) == [(4, "sa-cadrl-right")]
    assert table1.LABELS == {
        "orca": "ORCA",
        "cadrl": "CADRL",
        "sa-cadrl-none": "SA-CADRL(none)",
        "sa-cadrl-left": "SA-CADRL(lh)",
        "sa-cadrl-right": "SA-CADRL(rh)",
    }


def test_the_table_headers_name_the_columns_in_the_rows_order():
    assert evaluation.TABLE_HEADER == (
        "| agents | method | extra time avg / 75th / 90th (s) | min sep 10th / avg (m) | "
        "passing L / R (%) | crossing L / R (%) | overtaking L / R (%) | "
        "success / collision / timeout (%) |\n|---|---|---|---|---|---|---|---|"
    )
    table1 = _module("benchmarks/table1.py")
    assert table1.SPLIT_HEADER == (
        "| agents | method | symmetric: passing L / R | crossing | overtaking | "
        "random: passing L / R | crossing | overtaking |\n|---|---|---|---|---|---|---|---|"
    )


# --- hand-made results ---------------------------------------------------------------

#: Names of a hand-made test set: two symmetric cases (a swap and its reflection) and two
#: random ones.
CASE_NAMES = ["random-swap", "random", "random-swap-reflected", "random-reflected"]


def _counts(passing: int = 0, crossing: int = 0, overtaking: int = 0) -> dict[str, int]:
    return {"passing": passing, "crossing": crossing, "overtaking": overtaking}


def _hand_metrics(scale: float = 1.0) -> list[metrics.CaseMetrics]:
    """Four cases: extra times 0.1, 0.2, 0.5 s (times ``scale``) and a time-out;
    separations 0.30, 0.20, 0.10, 0.06 m. Left-handed (right-set) trajectories: passing
    1 + 2 on the symmetric cases, overtaking 1 on a random one; right-handed: passing
    1 + 1, crossing 1, on the random ones."""
    m = metrics.CaseMetrics
    return [
        m(True, False, False, 0.1 * scale, 0.30, _counts(), _counts(passing=1)),
        m(True, False, False, 0.2 * scale, 0.20, _counts(1, 1), _counts(overtaking=1)),
        m(True, False, False, 0.5 * scale, 0.10, _counts(), _counts(passing=2)),
        m(False, False, True, NAN, 0.06, _counts(passing=1), _counts()),
    ]


def test_a_summary_of_hand_made_cases_by_hand():
    """Extra times 0.1, 0.2, 0.5: mean 0.8 / 3, 75th 0.35, 90th 0.44 (linear
    interpolation); separations 0.06, 0.1, 0.2, 0.3: mean 0.165, 10th 0.072; passing
    3 left-handed of 5, crossing 1 right-handed, overtaking 1 left-handed."""
    s = metrics.summarize(_hand_metrics())
    pref = s.pop("norm_preference")
    assert s == pytest.approx(
        {
            "cases": 4,
            "success_rate": 75.0,
            "collision_rate": 0.0,
            "timeout_rate": 25.0,
            "extra_time_avg": 0.8 / 3,
            "extra_time_p75": 0.35,
            "extra_time_p90": 0.44,
            "min_sep_p10": 0.072,
            "min_sep_avg": 0.165,
            "passing_trajectories": 5,
            "crossing_trajectories": 1,
            "overtaking_trajectories": 1,
        }
    )
    assert pref == {"passing": [60.0, 40.0], "crossing": [0.0, 100.0], "overtaking": [100.0, 0.0]}
    # One case is the whole set: its rates are 0 or 100 %.
    one = metrics.summarize(_hand_metrics()[:1])
    assert (one["cases"], one["success_rate"], one["timeout_rate"]) == (1, 100.0, 0.0)
    assert one["passing_trajectories"] == 1


def test_a_row_from_a_summary_read_back_from_its_json_is_the_summarys_row():
    """A kind no trajectory met has an undefined share: NaN in the summary, null in its
    JSON. Both print "-" (here crossing and overtaking, which no case of one passing
    trajectory meets), so a table can be rebuilt from the JSON a run wrote."""
    s = metrics.summarize(_hand_metrics()[:1])
    assert math.isnan(s["norm_preference"]["crossing"][0])
    back = json.loads(dumps(s))
    assert back["norm_preference"]["crossing"] == [None, None]
    row = evaluation.markdown_row("ORCA", 2, s)
    assert evaluation.markdown_row("ORCA", 2, back) == row
    assert row.split(" | ")[4:7] == ["100 / 0", "-", "-"]  # passing, crossing, overtaking


#: The Table 1 row of :func:`_hand_metrics` (2 agents) and of it with doubled extra
#: times (4 agents: 0.2, 0.4, 1.0 s; mean 0.533, 75th 0.70, 90th 0.88).
ROW_CELLS_2 = "0.27 / 0.35 / 0.44 | 0.072 / 0.165 | 60 / 40 | 0 / 100 | 100 / 0 | 75.0 / 0.0 / 25.0"
ROW_CELLS_4 = "0.53 / 0.70 / 0.88 | 0.072 / 0.165 | 60 / 40 | 0 / 100 | 100 / 0 | 75.0 / 0.0 / 25.0"
#: Its norm split: the symmetric cases pass left-handed only, the random ones pass and
#: cross right-handed and overtake left-handed.
SPLIT_CELLS = "100 / 0 | - | - | 0 / 100 | 0 / 100 | 100 / 0"


@pytest.fixture
def fake_table1_runs(monkeypatch: pytest.MonkeyPatch) -> dict[str, list]:
    """table1.py's test sets and evaluations replaced: each agent count's set is the
    four :data:`CASE_NAMES` cases, and every policy's result on it :func:`_hand_metrics`
    (extra times doubled at 4 agents). Records the calls."""
    calls: dict[str, list] = {"test_set": [], "evaluate": []}

    def test_set(num_cases, num_agents, seed, config=None, interacting=False, **kw):
        calls["test_set"].append((num_cases, num_agents, seed, interacting, kw))
        return [SimpleNamespace(name=name, num_agents=num_agents) for name in CASE_NAMES]

    def evaluate(policy, cases, config, processes=1, seed=0, weights=None, **kw):
        calls["evaluate"].append((policy, config.num_agents, processes, seed, weights))
        per_case = _hand_metrics(config.num_agents / 2)
        assert len(per_case) == len(cases)
        return {
            "policy": policy,
            "summary": metrics.summarize(per_case),
            "cases": [asdict(m) for m in per_case],
        }

    monkeypatch.setattr(scenarios, "test_set", test_set)
    monkeypatch.setattr(evaluation, "evaluate", evaluate)
    return calls


def test_table1_prints_hand_made_results_row_by_row_beside_the_papers(
    fake_table1_runs, tmp_path, monkeypatch, capsys
):
    weights = tmp_path / "mine.pt"
    shutil.copy(agents.weights_path("sa-cadrl-right"), weights)
    args = ["--cases", "2", "--agents", "2", "4", "--seed", "7", "--processes", "1"]
    args += ["--policies", "orca", "cadrl", "sa-cadrl-right"]
    args += ["--weights", f"sa-cadrl-right={weights}", "--out", str(tmp_path)]
    out = _run("benchmarks/table1.py", *args, monkeypatch=monkeypatch, capsys=capsys)
    # Each agent count's set is drawn with seed + agents, interacting, 30 % symmetric.
    assert fake_table1_runs["test_set"] == [
        (2, n, 7 + n, True, {"symmetric_fraction": 0.3}) for n in (2, 4)
    ]
    assert fake_table1_runs["evaluate"] == [
        (name, n, 1, 7, str(weights) if name == "sa-cadrl-right" else None)
        for n in (2, 4)
        for name in ("orca", "cadrl", "sa-cadrl-right")
    ]
    md = (tmp_path / "table1.md").read_text()
    assert md.startswith(
        "Ours: 2 cases + reflections per agent count (30 % symmetric, the rest interacting "
        "random), seed 7, "
    )
    blocks = md.strip().split("\n\n")
    ours, split, paper = (blocks[i].splitlines() for i in (1, 3, 5))
    rh = f"SA-CADRL(rh) ({weights})"
    assert ours == evaluation.TABLE_HEADER.splitlines() + [
        f"| 2 | ORCA | {ROW_CELLS_2} |",
        f"| 2 | CADRL | {ROW_CELLS_2} |",
        f"| 2 | {rh} | {ROW_CELLS_2} |",
        f"| 4 | ORCA | {ROW_CELLS_4} |",
        f"| 4 | CADRL minimax | {ROW_CELLS_4} |",
        f"| 4 | {rh} | {ROW_CELLS_4} |",
    ]
    labels = ["ORCA", "CADRL", rh, "ORCA", "CADRL minimax", rh]
    assert split[2:] == [
        f"| {n} | {label} | {SPLIT_CELLS} |"
        for n, label in zip([2] * 3 + [4] * 3, labels, strict=True)
    ]
    # The paper's rows, each under its agent count (its own label, without our weight
    # file), and its note on the impossible cell under them.
    expected = [(n, name) for n in (2, 4) for name in ("orca", "cadrl", "sa-cadrl-right")]
    assert len(paper) == 2 + len(expected)
    for row, (n, name) in zip(paper[2:], expected, strict=True):
        label = {"orca": "ORCA", "cadrl": "CADRL", "sa-cadrl-right": "SA-CADRL(rh)"}[name]
        label += " minimax" if (n, name) == (4, "cadrl") else ""  # as the paper labels it
        assert row.startswith(f"| {n} | {label} | ")
        assert row.endswith(f" | {PAPER_CELLS[n, name]} |")
        assert str(weights) not in row
    assert blocks[6:] == [
        "- 4 agents, SA-CADRL(rh): the paper prints SA-CADRL(rh)'s 4-agent 75th percentile "
        "as 1.63 s, above its 90th (1.02 s); most likely 0.63 s."
    ]
    # The rows as measured come first, under their header; the whole table after.
    assert out.index(f"| 2 | ORCA | {ROW_CELLS_2} |") < out.index("Ours: ")

    found = json.loads((tmp_path / "table1.json").read_text())
    assert set(found) == {"args", "seconds", "results"}
    assert (found["args"]["cases"], found["args"]["agents"], found["args"]["seed"]) == (
        2,
        [2, 4],
        7,
    )
    results = found["results"]
    assert list(results) == [
        f"{n}-agents/{p}" for n in (2, 4) for p in ("orca", "cadrl", "sa-cadrl-right")
    ]
    for key, res in results.items():
        assert set(res) == {"summary", "seconds", "weights", "lookahead_reward", "norm_window"}
        # Each row's own time, to the tenth of a second; the run's, in full, at the top.
        assert res["seconds"] == round(res["seconds"], 1) <= found["seconds"] + 0.05
        scale = 2.0 if key.startswith("4-") else 1.0
        summary = res["summary"]
        assert summary["extra_time_p75"] == pytest.approx(0.35 * scale)
        assert summary["extra_time_p90"] == pytest.approx(0.44 * scale)
        assert summary["min_sep_p10"] == pytest.approx(0.072)
        assert summary["norm_preference"] == {
            "passing": [60.0, 40.0],
            "crossing": [0.0, 100.0],
            "overtaking": [100.0, 0.0],
        }
        assert summary["timeout_rate"] == 25.0 and summary["cases"] == 4
    policy = agents.load_policy("sa-cadrl-right", weights=str(weights))
    for n in (2, 4):
        assert results[f"{n}-agents/orca"]["weights"] is None
        assert results[f"{n}-agents/orca"]["lookahead_reward"] is None
        rh_res = results[f"{n}-agents/sa-cadrl-right"]
        assert rh_res["weights"] == str(weights)
        assert rh_res["norm_window"] == policy.lookahead.norm_window == 0.5
        assert rh_res["lookahead_reward"] == json.loads(dumps(policy.config.reward()))


def test_table1_defaults_are_200_cases_seed_2017_and_2_and_4_agents(
    fake_table1_runs, tmp_path, monkeypatch, capsys
):
    args = ["--policies", "orca", "--out", str(tmp_path)]
    _run("benchmarks/table1.py", *args, monkeypatch=monkeypatch, capsys=capsys)
    assert [call[:4] for call in fake_table1_runs["test_set"]] == [
        (200, 2, 2019, True),
        (200, 4, 2021, True),
    ]
    assert fake_table1_runs["evaluate"] == [("orca", 2, 2, 2017, None), ("orca", 4, 2, 2017, None)]
    found = json.loads((tmp_path / "table1.json").read_text())["args"]
    assert (found["cases"], found["seed"], found["agents"], found["processes"]) == (
        200,
        2017,
        [2, 4],
        2,
    )
    assert (tmp_path / "table1.md").read_text().startswith("Ours: 200 cases + reflections")


def test_table1_says_plain_for_plain_random_cases(fake_table1_runs, tmp_path, monkeypatch, capsys):
    args = ["--cases", "3", "--agents", "2", "--plain", "--symmetric-fraction", "0.25"]
    args += ["--policies", "orca", "--processes", "1", "--out", str(tmp_path)]
    _run("benchmarks/table1.py", *args, monkeypatch=monkeypatch, capsys=capsys)
    assert fake_table1_runs["test_set"] == [(3, 2, 2019, False, {"symmetric_fraction": 0.25})]
    assert (
        (tmp_path / "table1.md")
        .read_text()
        .startswith(
            "Ours: 3 cases + reflections per agent count (25 % symmetric, the rest plain random), "
            "seed 2017, "
        )
    )


def test_table1_runs_the_value_policies_with_the_headings_asked_and_says_so(
    fake_table1_runs, tmp_path, monkeypatch, capsys
):
    """--action-headings reaches every row's config and the weight files' checks; the
    test sets are drawn as without it, and the results file names the action set."""
    faked, seen = evaluation.evaluate, []

    def evaluate(policy, cases, config, **kw):
        seen.append((policy, config.num_agents, config.action_headings, len(config.action_speeds)))
        return faked(policy, cases, config, **kw)

    monkeypatch.setattr(evaluation, "evaluate", evaluate)
    loaded = []
    real_load = agents.load_policy

    def load_policy(name, config=None, weights=None, **kw):
        loaded.append((name, config.action_headings))
        return real_load(name, config, weights, **kw)

    monkeypatch.setattr(agents, "load_policy", load_policy)  # the rows' reward record
    monkeypatch.setattr(evaluation, "load_policy", load_policy)  # the weight files' check
    weights = tmp_path / "mine.pt"
    shutil.copy(agents.weights_path("sa-cadrl-right"), weights)
    args = ["--cases", "2", "--agents", "2", "4", "--processes", "1", "--action-headings", "17"]
    args += ["--policies", "orca", "sa-cadrl-right", "--weights", f"sa-cadrl-right={weights}"]
    args += ["--out", str(tmp_path)]
    _run("benchmarks/table1.py", *args, monkeypatch=monkeypatch, capsys=capsys)
    assert seen == [(name, n, 17, 5) for n in (2, 4) for name in ("orca", "sa-cadrl-right")]
    # The weight file is checked for both agent counts before any row, then read per row.
    assert set(loaded) == {("sa-cadrl-right", 17)} and len(loaded) == 4
    assert [call[:4] for call in fake_table1_runs["test_set"]] == [
        (2, 2, 2019, True),
        (2, 4, 2021, True),
    ]
    first = (tmp_path / "table1.md").read_text().splitlines()[0]
    assert first.endswith(" min. Value policies' actions: 17 headings (default 9).")
    assert json.loads((tmp_path / "table1.json").read_text())["args"]["action_headings"] == 17


def test_table1_with_the_default_headings_says_nothing_of_them(
    fake_table1_runs, tmp_path, monkeypatch, capsys
):
    faked, seen = evaluation.evaluate, []
    monkeypatch.setattr(
        evaluation,
        "evaluate",
        lambda policy, cases, config, **kw: (
            seen.append(config.action_headings) or faked(policy, cases, config, **kw)
        ),
    )
    args = ["--cases", "2", "--agents", "2", "--processes", "1", "--policies", "orca"]
    args += ["--out", str(tmp_path)]
    _run("benchmarks/table1.py", *args, monkeypatch=monkeypatch, capsys=capsys)
    assert seen == [9] == [evaluation.DEFAULT_ACTION_HEADINGS]
    first = (tmp_path / "table1.md").read_text().splitlines()[0]
    assert first.endswith(" min.") and "headings" not in first


@pytest.mark.parametrize("bad", ["0", "361", "4.5"])
def test_table1_refuses_headings_the_config_cannot_take(bad, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("sys.argv", ["table1.py", "--action-headings", bad, "--out", str(tmp_path)])
    with pytest.raises(SystemExit) as stop:
        _module("benchmarks/table1.py").main()
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert f"argument --action-headings: '{bad}'; allowed: an integer in [1, 360]" in err
    assert not (tmp_path / "table1.json").exists()


# --- norm_tradeoff.py ----------------------------------------------------------------


def _summary(te: float, pref: dict[str, list[float]], collisions: float = 0.0, **more) -> dict:
    s = {
        "extra_time_avg": te,
        "extra_time_p75": te + 0.05,
        "extra_time_p90": te + 0.2,
        "min_sep_p10": 0.1,
        "min_sep_avg": 0.2,
        "norm_preference": pref,
        "success_rate": 100.0 - collisions,
        "collision_rate": collisions,
        "timeout_rate": 0.0,
    }
    s.update(more)
    return s


def test_the_norm_targets_and_which_side_counts_for_each_norm_policy():
    tradeoff = _module("benchmarks/norm_tradeoff.py")
    assert tradeoff.TARGETS == {"passing": 85.0, "crossing": 75.0, "overtaking": 75.0}
    s = _summary(0.3, {"passing": [10.0, 90.0], "crossing": [30.0, 70.0], "overtaking": [NAN, NAN]})
    right = tradeoff.norm_side_shares(s, "sa-cadrl-right")
    left = tradeoff.norm_side_shares(s, "sa-cadrl-left")
    assert right == {
        "passing": 90.0,
        "crossing": 70.0,
        "overtaking": pytest.approx(NAN, nan_ok=True),
    }
    assert left["passing"] == 10.0 and left["crossing"] == 30.0
    # A target reached exactly is met; a kind short of it or never met is missed.
    assert tradeoff.meets_targets({"passing": 85.0, "crossing": 75.0, "overtaking": 75.0})
    assert not tradeoff.meets_targets({"passing": 84.9, "crossing": 75.0, "overtaking": 75.0})
    assert not tradeoff.meets_targets({"passing": 90.0, "crossing": 75.0, "overtaking": NAN})


def test_a_sweep_row_cell_by_cell():
    """Extra time 0.4567 s against ORCA's 0.3: "0.457", "+0.157"; rh's side 90, 79.6
    (to whole percent, 80) and no overtaking ("-"): missed; collisions to 2 decimals."""
    tradeoff = _module("benchmarks/norm_tradeoff.py")
    pref = {"passing": [10.0, 90.0], "crossing": [20.4, 79.6], "overtaking": [NAN, NAN]}
    s = _summary(0.4567, pref, collisions=1.25, timeout_rate=2.5)
    assert tradeoff.sweep_row(-0.1, 0.5, s, 0.3, "sa-cadrl-right") == (
        "| -0.1 | 0.5 | 0.457 | +0.157 | 90 / 80 / - | missed | 1.25 |"
    )
    met = {"passing": [15.0, 85.0], "crossing": [25.0, 75.0], "overtaking": [20.0, 80.0]}
    assert tradeoff.sweep_row(0.0, None, _summary(0.25, met), 0.3, "sa-cadrl-right") == (
        "| 0 | whole horizon | 0.250 | -0.050 | 85 / 75 / 80 | met | 0.00 |"
    )
    # lh's side is the left: the same summary misses there.
    assert tradeoff.sweep_row(-0.25, 2.5, _summary(0.25, met), 0.3, "sa-cadrl-left") == (
        "| -0.25 | 2.5 | 0.250 | -0.050 | 15 / 25 / 20 | missed | 0.00 |"
    )


def test_the_norm_tradeoff_writes_hand_made_results_with_its_defaults(
    tmp_path, monkeypatch, capsys
):
    """Default: SA-CADRL(rh) at 2 agents on 200 cases with seed 4037 + 2, q_n 0, -0.05,
    -0.1, -0.25 at the weight file's window (0.5 s); -0.1 meets the targets faster than
    ORCA, -0.25 meets them slower, 0 and -0.05 miss them."""
    calls: dict[str, list] = {"test_set": [], "evaluate": []}
    orca = {"passing": [50.0, 50.0], "crossing": [50.0, 50.0], "overtaking": [NAN, NAN]}
    none = {"passing": [40.0, 60.0], "crossing": [48.0, 52.0], "overtaking": [50.0, 50.0]}
    met = {"passing": [15.0, 85.0], "crossing": [25.0, 75.0], "overtaking": [25.0, 75.0]}
    summaries = {
        "orca": _summary(0.3, orca),
        "sa-cadrl-none": _summary(0.25, none),
        0.0: _summary(0.25, none),
        -0.05: _summary(0.26, none),
        -0.1: _summary(0.28, met),
        -0.25: _summary(0.45, met, collisions=0.5),
    }

    def test_set(num_cases, num_agents, seed, config=None, interacting=False, **kw):
        calls["test_set"].append((num_cases, num_agents, seed, interacting, kw))
        return [SimpleNamespace(name=name) for name in CASE_NAMES]

    def evaluate(policy, cases, config, processes=1, seed=0, weights=None, policy_options=None):
        calls["evaluate"].append((policy, processes, seed, weights, policy_options))
        key = (
            policy if policy_options is None else policy_options["lookahead_reward"]["norm_penalty"]
        )
        return {"policy": policy, "summary": summaries[key], "cases": []}

    monkeypatch.setattr(scenarios, "test_set", test_set)
    monkeypatch.setattr(evaluation, "evaluate", evaluate)
    out = _run(
        "benchmarks/norm_tradeoff.py",
        "--out",
        str(tmp_path),
        monkeypatch=monkeypatch,
        capsys=capsys,
    )
    assert calls["test_set"] == [(200, 2, 4039, True, {"symmetric_fraction": 0.3})]
    penalties = [0.0, -0.05, -0.1, -0.25]
    assert calls["evaluate"] == [
        ("orca", 2, 4039, None, None),
        ("sa-cadrl-none", 2, 4039, None, None),
    ] + [
        (
            "sa-cadrl-right",
            2,
            4039,
            None,
            {"lookahead_reward": {"norm_penalty": q}, "norm_window": 0.5},
        )
        for q in penalties
    ]
    found = json.loads((tmp_path / "norm_tradeoff.json").read_text())
    keys = [f"sa-cadrl-right/q_n={q:g}/window=0.5" for q in penalties]
    assert list(found) == [
        "seconds",
        "targets",
        "settings_meeting_both",
        "orca",
        "sa-cadrl-none",
        *keys,
    ]
    assert found["targets"] == {"passing": 85.0, "crossing": 75.0, "overtaking": 75.0}
    assert found["settings_meeting_both"] == ["sa-cadrl-right/q_n=-0.1/window=0.5"]
    assert [found[k]["meets_norm_targets"] for k in keys] == [False, False, True, True]
    assert [found[k]["extra_time_minus_orca"] for k in keys] == pytest.approx(
        [-0.05, -0.04, -0.02, 0.15]
    )
    assert found[keys[2]]["norm_side"] == {"passing": 85.0, "crossing": 75.0, "overtaking": 75.0}
    assert (found[keys[3]]["norm_penalty"], found[keys[3]]["norm_window"]) == (-0.25, 0.5)
    md = (tmp_path / "norm_tradeoff.md").read_text()
    assert md.startswith(
        "sa-cadrl-right, 2 agents, 200 cases + reflections (30 % symmetric, the rest "
        "interacting random), seed 4039, weights shipped, "
    )
    blocks = [block.splitlines() for block in md.strip().split("\n\n")]
    assert blocks[1] == evaluation.TABLE_HEADER.splitlines() + [
        "| 2 | ORCA | 0.30 / 0.35 / 0.50 | 0.100 / 0.200 | 50 / 50 | 50 / 50 | - "
        "| 100.0 / 0.0 / 0.0 |",
        "| 2 | SA-CADRL(none) | 0.25 / 0.30 / 0.45 | 0.100 / 0.200 | 40 / 60 | 48 / 52 | 50 / 50 "
        "| 100.0 / 0.0 / 0.0 |",
    ]
    assert blocks[2] == [
        "sa-cadrl-right with its lookahead's q_n and R_norm window (recorded window: 0.5):"
    ]
    assert blocks[3][2:] == [
        "| 0 | 0.5 | 0.250 | -0.050 | 60 / 52 / 50 | missed | 0.00 |",
        "| -0.05 | 0.5 | 0.260 | -0.040 | 60 / 52 / 50 | missed | 0.00 |",
        "| -0.1 | 0.5 | 0.280 | -0.020 | 85 / 75 / 75 | met | 0.00 |",
        "| -0.25 | 0.5 | 0.450 | +0.150 | 85 / 75 / 75 | met | 0.50 |",
    ]
    assert blocks[4] == [
        "Settings that meet the norm targets with less extra time than ORCA: "
        "sa-cadrl-right/q_n=-0.1/window=0.5"
    ]
    assert out.rstrip().endswith(
        f"wrote {tmp_path / 'norm_tradeoff.md'} and {tmp_path / 'norm_tradeoff.json'}"
    )


@pytest.mark.parametrize(
    ("asked", "headings", "said"),
    [
        ([], 9, ""),
        (["--action-headings", "25"], 25, " Value policies' actions: 25 headings (default 9)."),
    ],
)
def test_the_norm_tradeoff_runs_every_row_with_the_headings_asked(
    asked, headings, said, tmp_path, monkeypatch, capsys
):
    seen = []
    summary = _summary(0.3, {kind: [50.0, 50.0] for kind in ("passing", "crossing", "overtaking")})

    def evaluate(policy, cases, config, **kw):
        seen.append((policy, config.action_headings))
        return {"policy": policy, "summary": summary, "cases": []}

    monkeypatch.setattr(scenarios, "test_set", lambda *a, **kw: [SimpleNamespace(name="random")])
    monkeypatch.setattr(evaluation, "evaluate", evaluate)
    args = ["--norm-penalties", "-0.1", "--out", str(tmp_path), *asked]
    _run("benchmarks/norm_tradeoff.py", *args, monkeypatch=monkeypatch, capsys=capsys)
    assert seen == [(p, headings) for p in ("orca", "sa-cadrl-none", "sa-cadrl-right")]
    first = (tmp_path / "norm_tradeoff.md").read_text().splitlines()[0]
    assert first.endswith(" min." + said)


# --- compare_policies.py -------------------------------------------------------------


def test_compare_policies_cases_are_the_papers_canonical_ones_then_random_ones():
    compare = _module("examples/compare_policies.py")
    config = compare.CrowdNavConfig(num_agents=4, num_slots=3)
    got = compare.cases(2, config)
    assert [c.name for c in got] == [
        "passing",
        "passing-offset-0.2",
        "passing-diff-radii-speeds",
        "crossing",
        "overtaking",
        "random-0",
        "random-1",
    ]
    offset = scenarios.passing(offset=0.2)
    np.testing.assert_array_equal(got[1].start, offset.start)
    np.testing.assert_array_equal(got[1].goal, offset.goal)
    odd = scenarios.passing(radius=(0.3, 0.5), v_pref=(1.0, 0.6))
    np.testing.assert_array_equal(got[2].radius, odd.radius)
    np.testing.assert_array_equal(got[2].v_pref, odd.v_pref)
    assert [c.num_agents for c in got[5:]] == [4, 4]


def test_compare_policies_prints_each_outcome_in_its_column(tmp_path, monkeypatch, capsys):
    """Two hand-made cases (2 and 4 agents) under two named policies: a success (extra
    0.126 s, gap 0.4567 m), a collision, a time-out and a success; the side only for the
    2-agent case; the GIF only of the passing case under SA-CADRL(rh)."""
    compare = _module("examples/compare_policies.py")
    two = scenarios.Case(
        *[getattr(scenarios.passing(), k) for k in ("start", "goal", "radius", "v_pref")], "passing"
    )
    four = scenarios.Case(
        [[0.0, 0.0], [4.0, 0.0], [0.0, 4.0], [4.0, 4.0]],
        [[4.0, 4.0], [0.0, 4.0], [4.0, 0.0], [0.0, 0.0]],
        [0.3] * 4,
        [1.0] * 4,
        "random-0",
    )
    m = metrics.CaseMetrics
    outcomes = {
        ("passing", "orca"): m(True, False, False, 0.126, 0.4567, _counts(), _counts()),
        ("passing", "sa-cadrl-right"): m(False, True, False, NAN, NAN, _counts(), _counts()),
        ("random-0", "orca"): m(False, False, True, NAN, 0.25, _counts(), _counts()),
        ("random-0", "sa-cadrl-right"): m(True, False, False, 1.004, 0.0305, _counts(), _counts()),
    }
    asked: dict[str, list] = {"cases": [], "gif": []}

    def cases(num_random: int, config: Any) -> list:
        asked["cases"].append(num_random)
        return [two, four]

    monkeypatch.setattr(
        compare,
        "policies",
        lambda config: [SimpleNamespace(name="orca"), SimpleNamespace(name="sa-cadrl-right")],
    )
    monkeypatch.setattr(compare, "cases", cases)
    monkeypatch.setattr(
        compare,
        "simulate",
        lambda case, policy, config, rng: SimpleNamespace(trajectory=(case.name, policy.name)),
    )
    monkeypatch.setattr(
        compare,
        "metrics",
        SimpleNamespace(case_metrics=outcomes.__getitem__, passing_side=lambda tr: "right"),
    )
    monkeypatch.setattr(compare, "plot_trajectory", lambda tr, ax, title: ax.set_title(title))
    monkeypatch.setattr(compare, "animate", lambda tr, path: asked["gif"].append((tr, path)))
    monkeypatch.setattr("sys.argv", ["compare_policies.py", "--out", str(tmp_path)])
    compare.main()
    lines = capsys.readouterr().out.splitlines()
    assert asked["cases"] == [3]
    assert [line.split() for line in lines[1:5]] == [
        ["passing", "orca", "goal", "0.13", "0.457", "right"],
        ["passing", "sa-cadrl-right", "collision", "nan", "nan", "right"],
        ["random-0", "orca", "timeout", "nan", "0.250", "-"],
        ["random-0", "sa-cadrl-right", "goal", "1.00", "0.030", "-"],
    ]
    assert lines[0].split() == [
        "case",
        "policy",
        "outcome",
        "extra",
        "s",
        "min",
        "gap",
        "m",
        "agent",
        "0",
        "passes",
    ]
    # Right-aligned under the header's columns.
    assert {len(line) for line in lines[:5]} == {len(lines[0])}
    assert lines[5] == f"wrote pictures to {tmp_path}/"
    assert asked["gif"] == [
        (("passing", "sa-cadrl-right"), tmp_path / "passing-sa-cadrl-right.gif")
    ]
    assert sorted(p.name for p in tmp_path.glob("*.png")) == ["passing.png", "random-0.png"]


# --- JSON records and weight-file metadata --------------------------------------------


def test_json_records_turn_numpy_values_and_tuples_into_strict_json():
    value = {
        "met": np.bool_(True),
        "count": np.int64(3),
        "share": np.float32(0.5),
        "pair": (1.0, NAN),
        "nested": [(np.float64(np.inf), 2)],
    }
    text = dumps(value)
    assert json.loads(text) == {
        "met": True,
        "count": 3,
        "share": 0.5,
        "pair": [1.0, None],
        "nested": [[None, 2]],
    }
    assert "NaN" not in text and "Infinity" not in text


def test_weight_file_metadata_round_trips_and_other_versions_are_refused(tmp_path):
    torch.manual_seed(0)
    meta = {"norm": "right", "reward": {"norm_penalty": -0.25}, "sizes": (1, 2), "seed": 0}
    path = save_network(CADRLValueNet(), tmp_path / "w.pt", meta)
    raw = torch.load(path, weights_only=True)
    assert (raw["format"], raw["version"], raw["class"]) == (
        "crowdnav-gym-weights",
        1,
        "CADRLValueNet",
    )
    assert load_network(path)[1] == {**meta, "sizes": [1, 2]}
    for version in (0, 2):
        raw["version"] = version
        torch.save(raw, tmp_path / f"v{version}.pt")
        with pytest.raises(ValueError, match=f"weight-file version {version}; this code reads 1"):
            load_network(tmp_path / f"v{version}.pt")
    for bad in (NAN, math.inf):
        with pytest.raises(ValueError, match=r"metadata must be JSON-serialisable \(no NaN/inf\)"):
            save_network(CADRLValueNet(), tmp_path / "bad.pt", {"gamma": bad})
    assert not (tmp_path / "bad.pt").exists()
