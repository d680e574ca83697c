"""Known answers for the pictures of the examples: the layout, size and titles of the
demo's and compare_policies' figures, their printed tables, the policies they run, and
the frames, timing and last picture of compare_policies' GIF. Episodes are replaced by
fakes or a hand-made trajectory, so no policy runs (except where the shipped ones are
only loaded)."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType, SimpleNamespace

import numpy as np
import pytest
from PIL import Image

import agents
from crowdnav_gym import scenarios
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.render import COLORS
from crowdnav_gym.scenarios import Case
from tests.crowdnav_gym.test_known_answers_render import hand_trajectory
from tests.script_modules import load_script

ROOT = Path(__file__).resolve().parents[1]


def _module(script: str) -> ModuleType:
    return load_script(script, "pictures_")


def _record_figures(module: ModuleType, monkeypatch: pytest.MonkeyPatch) -> list:
    """Every Figure the script makes, in order."""
    made = []

    class Recorded(module.Figure):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    monkeypatch.setattr(module, "Figure", Recorded)
    return made


def _outcome(success: bool, extra: float, gap: float, collision: bool = False):
    return SimpleNamespace(
        success=success,
        collision=collision,
        timeout=not success and not collision,
        extra_time=extra,
        min_separation=gap,
    )


def _fake_episodes(module: ModuleType, monkeypatch, outcomes: dict) -> dict:
    """The script's policies, episodes and metrics replaced: each episode's trajectory is
    (case name, policy name), its metrics ``outcomes`` of that pair; plot_trajectory
    records its axes and title."""
    asked: dict[str, list] = {"cases": [], "plots": []}

    def simulate(case, policy, config, rng):
        asked["cases"].append(case)
        return SimpleNamespace(trajectory=(case.name, policy.name))

    def plot(tr, ax, title):
        asked["plots"].append((tr, ax, title))
        ax.set_title(title)

    monkeypatch.setattr(module, "simulate", simulate)
    monkeypatch.setattr(module, "plot_trajectory", plot)
    monkeypatch.setattr(
        module,
        "metrics",
        SimpleNamespace(case_metrics=outcomes.__getitem__, passing_side=lambda tr: "right"),
    )
    return asked


def _grid(ax) -> tuple[int, int, int]:
    """(rows, columns, index from 0) of a subplot."""
    rows, cols, start, stop = ax.get_subplotspec().get_geometry()
    assert start == stop
    return rows, cols, start


# --- demo.py ---------------------------------------------------------------------------


def test_demo_runs_the_passing_case_and_the_random_case_of_seed_2017(tmp_path, monkeypatch, capsys):
    """Three policies x two cases: one column per policy, the passing case above the
    random one, each titled "policy: case"; the figure 4 in per policy x 8 in at 90 dpi
    (1080 x 720 px); a row per episode under the header, right-aligned to it."""
    demo = _module("examples/demo.py")
    names = ["orca", "cadrl", "sa-cadrl-right"]
    monkeypatch.setattr(
        demo, "available_policies", lambda config: [SimpleNamespace(name=n) for n in names]
    )
    outcomes = {
        ("orca", "passing"): _outcome(True, 0.126, 0.4567),
        ("orca", "random"): _outcome(True, 1.004, 0.0305),
        ("cadrl", "passing"): _outcome(False, float("nan"), 0.25),
        ("cadrl", "random"): _outcome(True, 0.5, 0.1),
        ("sa-cadrl-right", "passing"): _outcome(True, 0.25, 0.3333),
        ("sa-cadrl-right", "random"): _outcome(False, float("nan"), float("nan"), True),
    }
    asked = _fake_episodes(demo, monkeypatch, {k[::-1]: v for k, v in outcomes.items()})
    figures = _record_figures(demo, monkeypatch)
    monkeypatch.setattr("sys.argv", ["demo.py", "--out", str(tmp_path)])
    demo.main()
    lines = capsys.readouterr().out.splitlines()
    # The cases: the canonical passing one, then the random 4-agent one of seed 2017.
    config = CrowdNavConfig(num_agents=4, num_slots=3)
    want = [scenarios.passing(), scenarios.random_case(np.random.default_rng(2017), 4, config)]
    assert asked["cases"] == want * 3
    assert lines[0].split() == [
        "policy",
        "case",
        "success",
        "extra",
        "time",
        "(s)",
        "min",
        "gap",
        "(m)",
    ]
    assert [line.split() for line in lines[1:7]] == [
        ["orca", "passing", "True", "0.13", "0.457"],
        ["orca", "random", "True", "1.00", "0.030"],
        ["cadrl", "passing", "False", "nan", "0.250"],
        ["cadrl", "random", "True", "0.50", "0.100"],
        ["sa-cadrl-right", "passing", "True", "0.25", "0.333"],
        ["sa-cadrl-right", "random", "False", "nan", "nan"],
    ]
    assert {len(line) for line in lines[:7]} == {len(lines[0])}
    assert lines[7] == f"wrote {tmp_path / 'demo.png'}"
    # The layout: 2 rows (cases) x 3 columns (policies).
    [fig] = figures
    got = [(_grid(ax), title) for _, ax, title in asked["plots"]]
    assert got == [
        ((2, 3, 0), "orca: passing"),
        ((2, 3, 3), "orca: random"),
        ((2, 3, 1), "cadrl: passing"),
        ((2, 3, 4), "cadrl: random"),
        ((2, 3, 2), "sa-cadrl-right: passing"),
        ((2, 3, 5), "sa-cadrl-right: random"),
    ]
    assert len(fig.axes) == 6
    with Image.open(tmp_path / "demo.png") as png:
        assert png.size == (1080, 720)


def test_demo_runs_orca_perturbed_and_every_policy_with_shipped_weights(monkeypatch, capsys):
    """ORCA with 0.05 m/s of noise (exact symmetry deadlocks it), then each SA-CADRL
    policy in POLICY_NAMES order; one without weights is skipped with a note."""
    demo = _module("examples/demo.py")
    config = CrowdNavConfig(num_agents=4, num_slots=3)
    pols = demo.available_policies(config)
    assert [p.name for p in pols] == list(agents.POLICY_NAMES)
    assert pols[0].crowd.perturb == 0.05
    real = agents.load_policy

    def load(name, config):
        if name == "cadrl":
            raise FileNotFoundError(name)
        return real(name, config)

    monkeypatch.setattr(demo.agents, "load_policy", load)
    names = [p.name for p in demo.available_policies(config)]
    assert names == ["orca", "sa-cadrl-none", "sa-cadrl-left", "sa-cadrl-right"]
    assert "(skipping cadrl: no shipped weights)" in capsys.readouterr().out


# --- compare_policies.py ----------------------------------------------------------------


def test_compare_policies_runs_orca_perturbed_and_every_shipped_policy():
    compare = _module("examples/compare_policies.py")
    pols = compare.policies(CrowdNavConfig(num_agents=4, num_slots=3))
    assert [p.name for p in pols] == list(agents.POLICY_NAMES)
    assert pols[0].crowd.perturb == 0.05


def test_compare_policies_draws_a_row_of_policies_per_case(tmp_path, monkeypatch, capsys):
    """Two policies and three cases: a figure per case, titled with the case, 3.6 in per
    policy x 3.8 in at 90 dpi (648 x 342 px), the policies side by side in order; the GIF
    only of the passing case itself under SA-CADRL(rh), not of its variants."""
    compare = _module("examples/compare_policies.py")
    two = scenarios.passing()
    named = [
        Case(two.start, two.goal, two.radius, two.v_pref, n)
        for n in ("passing", "passing-offset-0.2")
    ]
    four = Case(
        [[0.0, 0.0], [4.0, 0.0], [0.0, 4.0], [4.0, 4.0]],
        [[4.0, 4.0], [0.0, 4.0], [4.0, 0.0], [0.0, 0.0]],
        [0.3] * 4,
        [1.0] * 4,
        "random-0",
    )
    cases = [*named, four]
    names = ["orca", "sa-cadrl-right"]
    monkeypatch.setattr(
        compare, "policies", lambda config: [SimpleNamespace(name=n) for n in names]
    )
    monkeypatch.setattr(compare, "cases", lambda num_random, config: cases)
    outcomes = {(c.name, n): _outcome(True, 0.1, 0.2) for c in cases for n in names}
    asked = _fake_episodes(compare, monkeypatch, outcomes)
    gifs = []
    monkeypatch.setattr(compare, "animate", lambda tr, path: gifs.append((tr, path)))
    figures = _record_figures(compare, monkeypatch)
    monkeypatch.setattr("sys.argv", ["compare_policies.py", "--out", str(tmp_path)])
    compare.main()
    capsys.readouterr()
    assert [f.get_suptitle() for f in figures] == [c.name for c in cases]
    assert [(_grid(ax), title) for _, ax, title in asked["plots"]] == [
        ((1, 2, 0), "orca"),
        ((1, 2, 1), "sa-cadrl-right"),
    ] * 3
    assert [tr for tr, _, _ in asked["plots"]] == [(c.name, n) for c in cases for n in names]
    assert gifs == [(("passing", "sa-cadrl-right"), tmp_path / "passing-sa-cadrl-right.gif")]
    for case in cases:
        with Image.open(tmp_path / f"{case.name}.png") as png:
            assert png.size == (648, 342)


def test_the_gif_shows_every_other_step_at_half_the_frame_rate(tmp_path, monkeypatch):
    """9 steps: frames of steps 0, 2, 4, 6, 8 (5 frames), at fps 10 / 2 = 5: 200 ms each,
    4.5 in at 80 dpi (360 px). Its last picture is step 8 (t = 4.0 s): the agents' discs
    where they are then, their paths so far, stars at the goals; limits 1 m beyond the
    positions and goals (x -1..6, y -1..3). The trajectory is the render tests' hand-made
    one, without its obstacles and agent 0's turning."""
    compare = _module("examples/compare_policies.py")
    figures = _record_figures(compare, monkeypatch)
    path = tmp_path / "a.gif"
    compare.animate(hand_trajectory(obstacles=False, turn=0.0), path)
    with Image.open(path) as gif:
        assert gif.size == (360, 360)
        assert gif.n_frames == 5
        durations = []
        for k in range(gif.n_frames):
            gif.seek(k)
            durations.append(gif.info["duration"])
    assert durations == [200] * 5
    [fig] = figures
    ax = fig.axes[0]
    assert ax.get_title() == "t = 4.0 s"
    assert ax.get_xlim() == pytest.approx((-1.0, 6.0))
    assert ax.get_ylim() == pytest.approx((-1.0, 3.0))
    discs = [(tuple(p.center), p.radius, tuple(p.get_facecolor()[:3])) for p in ax.patches]
    assert discs == [((4.0, 0.0), 0.3, COLORS[0]), ((1.5, 2.0), 0.5, COLORS[1])]
    paths = [line for line in ax.lines if line.get_marker() != "*"]
    assert [len(p.get_xydata()) for p in paths] == [9, 9]
    assert [p.get_color() for p in paths] == [COLORS[0], COLORS[1]]
    assert paths[0].get_xydata()[-1].tolist() == [4.0, 0.0]
    stars = [
        (line.get_xydata().tolist(), line.get_color())
        for line in ax.lines
        if line.get_marker() == "*"
    ]
    assert stars == [([[5.0, 0.0]], COLORS[0]), ([[0.0, 2.0]], COLORS[1])]
