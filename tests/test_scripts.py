"""The README's commands end to end, sized small: the main demo and the Table 1 benchmark
run as a user runs them and write what they say they write."""

import json
import runpy
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(script: str, *args: str, monkeypatch, capsys) -> str:
    monkeypatch.setattr("sys.argv", [script, *args])
    runpy.run_path(str(ROOT / script), run_name="__main__")
    return capsys.readouterr().out


@pytest.mark.slow
def test_the_demo_runs_every_shipped_policy_and_writes_its_picture(tmp_path, monkeypatch, capsys):
    out = _run("examples/demo.py", "--out", str(tmp_path), monkeypatch=monkeypatch, capsys=capsys)
    rows = [line.split() for line in out.splitlines() if line.split()[:1] != ["policy"]]
    rows = [r for r in rows if len(r) == 5]
    names = {"orca", "cadrl", "sa-cadrl-none", "sa-cadrl-left", "sa-cadrl-right"}
    assert {r[0] for r in rows} == names
    assert all(r[2] == "True" for r in rows)  # every policy reaches both cases' goals
    assert (tmp_path / "demo.png").stat().st_size > 10_000


def _refuse_constant(token: str) -> None:
    raise AssertionError(f"{token} in JSON: strict parsers refuse it")


@pytest.mark.slow
def test_table1_notes_the_papers_impossible_cell_under_its_table(tmp_path, monkeypatch, capsys):
    args = ["--cases", "1", "--agents", "4", "--processes", "1", "--out", str(tmp_path)]
    out = _run(
        "benchmarks/table1.py",
        *args,
        "--policies",
        "sa-cadrl-right",
        monkeypatch=monkeypatch,
        capsys=capsys,
    )
    md = (tmp_path / "table1.md").read_text()
    assert "| 4 | SA-CADRL(rh) | 0.46 / 1.63 / 1.02 |" in md  # quoted as printed
    assert "75th percentile as 1.63 s, above its 90th (1.02 s)" in md.split("Paper (")[1]
    # The live rows come under their header, before the whole table is printed again.
    assert out.index("| agents | method | extra time") < out.index("| 4 | SA-CADRL(rh) |")


@pytest.mark.slow
def test_table1_writes_its_json_and_markdown_beside_the_papers(tmp_path, monkeypatch, capsys):
    args = ["--cases", "2", "--agents", "2", "--processes", "1", "--out", str(tmp_path)]
    args += ["--policies", "orca", "sa-cadrl-right"]
    out = _run("benchmarks/table1.py", *args, monkeypatch=monkeypatch, capsys=capsys)
    assert "Paper (Chen et al., IROS 2017, Table 1)" in out
    text = (tmp_path / "table1.json").read_text()
    # Strict JSON: undefined shares of 2 cases (no overtaking, say) are null, not NaN.
    results = json.loads(text, parse_constant=_refuse_constant)["results"]
    assert "null" in text
    assert set(results) == {"2-agents/orca", "2-agents/sa-cadrl-right"}
    # Each value policy's row records the lookahead it acted with: the weight file's.
    rh = results["2-agents/sa-cadrl-right"]
    assert rh["norm_window"] == 0.5 and rh["lookahead_reward"]["norm_penalty"] == -0.25
    assert results["2-agents/orca"]["norm_window"] is None
    for res in results.values():
        summary = res["summary"]
        assert np.isfinite(summary["extra_time_avg"]) and summary["extra_time_avg"] >= 0.0
        assert summary["success_rate"] + summary["collision_rate"] + summary["timeout_rate"] == (
            pytest.approx(100.0)
        )
    table = (tmp_path / "table1.md").read_text()
    assert "| 2 | ORCA |" in table and "| 2 | SA-CADRL(rh) |" in table


@pytest.mark.slow
def test_the_norm_tradeoff_sweeps_q_n_beside_orca_and_none(tmp_path, monkeypatch, capsys):
    args = ["--cases", "3", "--norm-penalties", "0", "-0.25", "--windows", "0.5", "10"]
    args += ["--processes", "1", "--out", str(tmp_path)]
    out = _run("benchmarks/norm_tradeoff.py", *args, monkeypatch=monkeypatch, capsys=capsys)
    found = json.loads((tmp_path / "norm_tradeoff.json").read_text())
    swept = [k for k in found if k.startswith("sa-cadrl-right/")]
    assert len(swept) == 4 and {"orca", "sa-cadrl-none"} <= set(found)
    orca = found["orca"]["summary"]["extra_time_avg"]
    for key in swept:
        res = found[key]
        assert res["extra_time_minus_orca"] == pytest.approx(
            res["summary"]["extra_time_avg"] - orca
        )
        # The shares on rh's side are the right-hand halves of the norm preference.
        assert res["norm_side"] == {
            kind: pair[1] for kind, pair in res["summary"]["norm_preference"].items()
        }
    # q_n 0 charges nothing whatever the window: the two runs are the same, bit for bit.
    free = [found[k]["cases"] for k in swept if "/q_n=0/" in k]
    assert len(free) == 2 and free[0] == free[1]
    charged = [found[k]["cases"] for k in swept if "/q_n=-0.25/" in k]
    assert charged[0] != free[0]
    table = (tmp_path / "norm_tradeoff.md").read_text()
    assert "| 2 | ORCA |" in table and "| -0.25 | 0.5 |" in table and "| 0 | 10 |" in table
    assert table.strip().splitlines()[-1] in out


def test_the_norm_tradeoff_refuses_weights_of_the_other_norm(run_script, tmp_path):
    import agents

    out = tmp_path / "out"
    code, err = run_script(
        "benchmarks/norm_tradeoff.py",
        "--policy",
        "sa-cadrl-left",
        "--weights",
        str(agents.weights_path("sa-cadrl-right")),
        "--out",
        str(out),
    )
    assert code == 2 and "trained with norm 'right'" in err and not out.exists()


def _readme_python_blocks() -> list[str]:
    import re

    text = (ROOT / "README.md").read_text()
    return re.findall(r"```python\n(.*?)```", text, re.S)


@pytest.mark.slow
def test_the_readmes_python_snippets_run_as_written(tmp_path, monkeypatch):
    """Every Python block of the README, in order and in one namespace, as a user pastes
    them; sized small only where a block trains (Algorithm 1 for 2 episodes, not 100).
    The weight file a block loads is put where it says, a copy of the shipped one."""
    import shutil

    import agents

    blocks = _readme_python_blocks()
    assert len(blocks) >= 4
    monkeypatch.chdir(tmp_path)
    (tmp_path / "runs").mkdir()
    shutil.copy(agents.weights_path("sa-cadrl-right"), tmp_path / "runs" / "sa-cadrl-right.pt")
    ns: dict = {}
    for block in blocks:
        if "batch_of_obs" in block:
            ns["batch_of_obs"] = np.stack([ns["obs"]] * 3)
        sized = block.replace("model.learn(100,", "model.learn(2,")
        exec(compile(sized, "README.md", "exec"), ns)
    # The block that trains was found and sized down.
    assert sum("model.learn(100," in block for block in blocks) == 1
    env = ns["env"]
    assert ns["obs"].shape == env.observation_space.shape
    assert env.action_space.contains(int(ns["action"]))
    assert np.asarray(ns["actions"]).shape == (3,)
    assert (tmp_path / "sa_cadrl.zip").stat().st_size > 1_000
    assert ns["frame"].ndim == 3 and ns["frame"].dtype == np.uint8
