"""benchmarks/orca_sensitivity.py on hand-made results: the ORCA settings it runs, the
cases it runs them on, its rows and JSON, the learned policies it finds below each
setting from a table1.json, and its refusals before any episode. Its test sets and
evaluations are replaced by fakes, so no episode runs."""

from __future__ import annotations

import json
import runpy
from pathlib import Path
from types import SimpleNamespace

import pytest

from agents import evaluation
from crowdnav_gym import metrics, scenarios
from crowdnav_gym.orca import ORCAParams

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = "benchmarks/orca_sensitivity.py"
NAN = float("nan")


def _case(extra_time: float, separation: float) -> metrics.CaseMetrics:
    none = {"passing": 0, "crossing": 0, "overtaking": 0}
    return metrics.CaseMetrics(True, False, False, extra_time, separation, none, none)


@pytest.fixture
def fake_runs(monkeypatch: pytest.MonkeyPatch) -> dict[str, list]:
    """Test sets of two cases; ORCA's two cases take extra times a = h / 10 + 0.001 and
    a + 2 x margin (h the time horizon) at 2 agents, scaled by agents / 2 for others,
    with separations 2 x margin and 0.5 m. Records the calls."""
    calls: dict[str, list] = {"test_set": [], "evaluate": []}

    def test_set(num_cases, num_agents, seed, config=None, interacting=False, **kw):
        calls["test_set"].append((num_cases, num_agents, seed, interacting, kw))
        return [SimpleNamespace(name="random"), SimpleNamespace(name="random-reflected")]

    def evaluate(policy, cases, config, processes=1, seed=0, weights=None, policy_options=None):
        params = policy_options["orca_params"]
        calls["evaluate"].append((policy, config.num_agents, processes, seed, params))
        scale = config.num_agents / 2
        h, m = params.time_horizon, params.safety_margin
        a = h / 10 + 0.001
        per_case = [_case(scale * a, 2 * m), _case(scale * (a + 2 * m), 0.5)]
        return {"policy": policy, "summary": metrics.summarize(per_case), "cases": []}

    monkeypatch.setattr(scenarios, "test_set", test_set)
    monkeypatch.setattr(evaluation, "evaluate", evaluate)
    return calls


def _run(*args: str, monkeypatch: pytest.MonkeyPatch, capsys) -> str:
    monkeypatch.setattr("sys.argv", [SCRIPT, *args])
    runpy.run_path(str(ROOT / SCRIPT), run_name="__main__")
    return capsys.readouterr().out


def _table1_json(path: Path, rows: dict | None = None, **args) -> Path:
    """A table1.json as benchmarks/table1.py writes it, with hand-set extra times; its
    ``rows`` replace those of the same key, and ``args`` the arguments it records."""
    ran = {"cases": 200, "seed": 2017, "plain": False, "symmetric_fraction": 0.3, **args}
    times = {
        "2-agents/orca": 0.30,
        "2-agents/cadrl": 0.26,
        "2-agents/sa-cadrl-none": 0.27,
        "2-agents/sa-cadrl-right": 0.48,
        "4-agents/cadrl": 0.41,
        "4-agents/sa-cadrl-right": 0.68,
    }
    results = {k: {"summary": {"extra_time_avg": t}} for k, t in times.items()}
    results.update(rows or {})
    path.write_text(json.dumps({"args": ran, "seconds": 1.0, "results": results}))
    return path


def _against(table1: Path, *args: str, out: Path, monkeypatch, capsys) -> tuple[dict, str]:
    """The script run with ``args`` and ``--table1 table1``, writing to ``out``: the JSON
    and markdown it wrote."""
    _run(*args, "--table1", str(table1), "--out", str(out), monkeypatch=monkeypatch, capsys=capsys)
    found = json.loads((out / "orca_sensitivity.json").read_text())
    return found, (out / "orca_sensitivity.md").read_text()


def test_the_defaults_run_ten_settings_on_table1s_cases_and_seeds(
    fake_runs, tmp_path, monkeypatch, capsys
):
    out = _run("--out", str(tmp_path), monkeypatch=monkeypatch, capsys=capsys)
    # Table 1's sets: 200 cases drawn with seed 2017 + agents, interacting, 30 % symmetric.
    assert fake_runs["test_set"] == [
        (200, n, 2017 + n, True, {"symmetric_fraction": 0.3}) for n in (2, 4)
    ]
    settings = [(h, m) for h in (0.5, 1.0, 2.0, 5.0, 10.0) for m in (0.05, 0.1)]
    assert fake_runs["evaluate"] == [
        ("orca", n, 2, 2017, ORCAParams(time_horizon=h, safety_margin=m))
        for n in (2, 4)
        for h, m in settings
    ]
    found = json.loads((tmp_path / "orca_sensitivity.json").read_text())
    assert list(found["results"]) == [
        f"{n}-agents/time_horizon={h:g}/margin={m:g}" for n in (2, 4) for h, m in settings
    ]
    assert found["learned_extra_time"] == {}
    # 5 s, 0.1 m at 4 agents: extra times 1.002 and 1.402 s; separations 0.2 and 0.5 m.
    ours = found["results"]["4-agents/time_horizon=5/margin=0.1"]
    assert ours["extra_time_avg"] == pytest.approx(1.202)
    assert ours["min_sep_p10"] == pytest.approx(0.23)
    md = (tmp_path / "orca_sensitivity.md").read_text()
    rows = [
        line for line in md.splitlines() if line.startswith("| 2 | ORCA") or "| 4 | ORCA" in line
    ]
    assert len(rows) == 20
    assert rows[0] == (
        "| 2 | ORCA, 0.5 s, 0.05 m | 0.10 / 0.13 / 0.14 | 0.140 / 0.300 | - | - | - "
        "| 100.0 / 0.0 / 0.0 |"
    )
    assert rows[17] == (
        "| 4 | ORCA, 5 s, 0.1 m (ours) | 1.20 / 1.30 / 1.36 | 0.230 / 0.350 | - | - | - "
        "| 100.0 / 0.0 / 0.0 |"
    )
    assert [row for row in rows if "(ours)" in row] == [rows[7], rows[17]]
    assert md.splitlines()[-4:] == [
        "| agents | extra time avg / 75th / 90th (s) | min sep 10th / avg (m) |",
        "|---|---|---|",
        "| 2 | 0.46 / 0.49 / 0.82 | 0.108 / 0.131 |",
        "| 4 | 0.86 / 1.14 / 1.80 | 0.106 / 0.125 |",
    ]
    assert "learned policies below it" not in md
    assert out.rstrip().endswith(
        f"wrote {tmp_path / 'orca_sensitivity.md'} and {tmp_path / 'orca_sensitivity.json'}"
    )


def test_with_a_table1_json_it_names_the_learned_policies_below_each_setting(
    fake_runs, tmp_path, monkeypatch, capsys
):
    """Averages a + margin (times agents / 2). 2 agents: 1 s at 0.1 m gives 0.201 s,
    above none of 0.26-0.48 s; 2 s at 0.1 m 0.301 s, above cadrl's 0.26 and none's
    0.27 s; 10 s 1.0x s, above all. 4 agents (doubled): 2 s gives 0.502-0.602 s, above
    cadrl's 0.41 s and below rh's 0.68 s. No 4-agent none row: it is not listed."""
    table1 = _table1_json(tmp_path / "table1.json")
    args = ["--time-horizons", "1", "10", "2", "--margins", "0.1", "0.05", "--processes", "1"]
    found, md = _against(table1, *args, out=tmp_path, monkeypatch=monkeypatch, capsys=capsys)
    assert found["learned_extra_time"] == {
        "2-agents/cadrl": 0.26,
        "2-agents/sa-cadrl-none": 0.27,
        "2-agents/sa-cadrl-right": 0.48,
        "4-agents/cadrl": 0.41,
        "4-agents/sa-cadrl-right": 0.68,
    }
    block = md.split(f"Against {table1}:\n\n")[1].splitlines()
    assert block == [
        "| agents | ORCA time horizon (s) | margin (m) | ORCA extra time (s) | "
        "learned policies below it |",
        "|---|---|---|---|---|",
        "| 2 | 1 | 0.1 | 0.20 | none |",
        "| 2 | 1 | 0.05 | 0.15 | none |",
        "| 2 | 10 | 0.1 | 1.10 | cadrl, sa-cadrl-none, sa-cadrl-right |",
        "| 2 | 10 | 0.05 | 1.05 | cadrl, sa-cadrl-none, sa-cadrl-right |",
        "| 2 | 2 | 0.1 | 0.30 | cadrl, sa-cadrl-none |",
        "| 2 | 2 | 0.05 | 0.25 | none |",
        "| 4 | 1 | 0.1 | 0.40 | none |",
        "| 4 | 1 | 0.05 | 0.30 | none |",
        "| 4 | 10 | 0.1 | 2.20 | cadrl, sa-cadrl-right |",
        "| 4 | 10 | 0.05 | 2.10 | cadrl, sa-cadrl-right |",
        "| 4 | 2 | 0.1 | 0.60 | cadrl |",
        "| 4 | 2 | 0.05 | 0.50 | cadrl |",
    ]


@pytest.mark.parametrize(
    ("recorded", "headings", "said"),
    [
        ({}, 9, ""),  # written before table1.py took --action-headings: the default ran
        ({"action_headings": 9}, 9, ""),
        ({"action_headings": 17}, 17, " Value policies' actions: 17 headings (default 9)."),
    ],
)
def test_the_comparison_says_which_action_set_the_learned_figures_were_run_with(
    recorded, headings, said, fake_runs, tmp_path, monkeypatch, capsys
):
    table1 = _table1_json(tmp_path / "table1.json", **recorded)
    args = ["--time-horizons", "5", "--margins", "0.1", "--agents", "2", "--processes", "1"]
    found, md = _against(table1, *args, out=tmp_path, monkeypatch=monkeypatch, capsys=capsys)
    assert found["learned_action_headings"] == headings
    assert f"\n\nAgainst {table1}:{said}\n\n| agents | ORCA time horizon" in md


def test_without_a_table1_json_no_action_set_is_recorded(fake_runs, tmp_path, monkeypatch, capsys):
    args = ["--time-horizons", "5", "--margins", "0.1", "--agents", "2", "--processes", "1"]
    _run(*args, "--out", str(tmp_path), monkeypatch=monkeypatch, capsys=capsys)
    found = json.loads((tmp_path / "orca_sensitivity.json").read_text())
    assert found["learned_action_headings"] is None and found["learned_extra_time"] == {}


def test_an_agent_count_the_table1_json_has_no_learned_row_for_shows_a_dash(
    fake_runs, tmp_path, monkeypatch, capsys
):
    table1 = _table1_json(tmp_path / "table1.json")
    args = ["--agents", "2", "3", "--time-horizons", "5", "--margins", "0.1"]
    _, md = _against(table1, *args, out=tmp_path, monkeypatch=monkeypatch, capsys=capsys)
    assert md.splitlines()[-1] == "| 3 | 5 | 0.1 | 0.90 | - |"
    assert "| 3 | - | - |" in md  # the paper has no 3-agent ORCA row


@pytest.mark.parametrize(
    ("setup", "args", "message"),
    [
        (None, ["--table1", "missing.json"], "missing.json: no such file; write it with"),
        ("corrupt", [], "not a table1.json written by benchmarks/table1.py"),
        ("other-seed", [], "run with seed 3000, this run with 2017; allowed: a table1.json"),
        ("other-set", ["--plain"], "run with plain False, this run with True"),
        ("no-rows", ["--agents", "3"], "holds no learned policy's row for agents [3]"),
        ("no-summary", [], "a row without an average extra time (KeyError('summary'))"),
        (None, ["--time-horizons", "0"], "argument --time-horizons: '0'; allowed: (0, 100] s"),
        (None, ["--margins", "-0.1"], "argument --margins: '-0.1'; allowed: [0, 1] m"),
    ],
)
def test_bad_arguments_are_refused_before_any_episode(
    setup, args, message, fake_runs, tmp_path, monkeypatch, capsys
):
    table1 = tmp_path / "table1.json"
    if setup == "corrupt":
        table1.write_text("{not json")
    elif setup == "other-seed":
        _table1_json(table1, seed=3000)
    elif setup in ("other-set", "no-rows"):
        _table1_json(table1)
    elif setup == "no-summary":
        _table1_json(table1, rows={"2-agents/cadrl": {"seconds": 1.0}})
    if setup is not None:
        args = [*args, "--table1", str(table1)]
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as stop:
        _run(*args, "--out", str(tmp_path / "out"), monkeypatch=monkeypatch, capsys=capsys)
    assert stop.value.code == 2
    assert message in capsys.readouterr().err
    assert fake_runs["evaluate"] == [] and not (tmp_path / "out").exists()


def test_a_learned_row_with_no_average_is_left_out(fake_runs, tmp_path, monkeypatch, capsys):
    """A row none of whose cases succeeded has a null average in its JSON: it is below no
    ORCA setting, and not listed."""
    failed = {"2-agents/sa-cadrl-left": {"summary": {"extra_time_avg": None}}}
    table1 = _table1_json(tmp_path / "table1.json", rows=failed)
    args = ["--agents", "2", "--time-horizons", "10", "--margins", "0.1"]
    found, md = _against(table1, *args, out=tmp_path, monkeypatch=monkeypatch, capsys=capsys)
    assert "2-agents/sa-cadrl-left" not in found["learned_extra_time"]
    assert md.splitlines()[-1] == "| 2 | 10 | 0.1 | 1.10 | cadrl, sa-cadrl-none, sa-cadrl-right |"


def test_plain_cases_a_value_named_twice_and_a_tie_with_orca(
    fake_runs, tmp_path, monkeypatch, capsys
):
    """--plain draws plain random cases, as table1.py's --plain; a margin named twice runs
    once; a learned policy exactly as quick as ORCA is not below it. 2 s at 0.1 m gives
    0.201 + 0.1 = 0.301 s: the table1 row set to that is left out."""
    level = {"2-agents/cadrl": {"summary": {"extra_time_avg": 0.201 + 0.1}}}
    table1 = _table1_json(tmp_path / "table1.json", rows=level, plain=True)
    args = ["--plain", "--agents", "2", "--time-horizons", "2", "--margins", "0.1", "0.1"]
    _, md = _against(table1, *args, out=tmp_path, monkeypatch=monkeypatch, capsys=capsys)
    assert fake_runs["test_set"] == [(200, 2, 2019, False, {"symmetric_fraction": 0.3})]
    assert len(fake_runs["evaluate"]) == 1
    assert md.startswith(
        "ORCA on 200 cases + reflections per agent count (30 % symmetric, the rest plain random)"
    )
    assert md.splitlines()[-1] == "| 2 | 2 | 0.1 | 0.30 | sa-cadrl-none |"
