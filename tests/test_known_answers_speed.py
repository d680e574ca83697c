"""Known answers for the speed benchmarks and the diff-drive evaluation
(benchmarks/env_speed.py, vehicle_speed.py, orca_speed.py, policy_speed.py,
training_speed.py, diff_drive_eval.py): the figures, ratios, labels and units they
print, which work each side of a comparison runs (counts, sizes, seeds, inputs), and
their defaults. Timing is never measured: each script's clock is a fake that the
stand-in workloads advance by known amounts, so every printed figure has a value
worked out by hand."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from types import ModuleType, SimpleNamespace
from typing import Any

import numpy as np
import pytest
import torch

import agents
import agents.lookahead
from crowdnav_gym import CrowdNavEnv
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.joint_state import world_joint_states
from crowdnav_gym.norms import NORM_KINDS
from crowdnav_gym.orca import ORCAParams
from crowdnav_gym.scenarios import case_from_config
from tests.script_modules import load_script

ROOT = Path(__file__).resolve().parents[1]


def _module(name: str) -> ModuleType:
    """benchmarks/NAME.py loaded as a module (not run), a fresh copy each time."""
    return load_script(f"benchmarks/{name}.py", "speed_")


class Clock:
    """A fake ``time.perf_counter``: it moves only when a stand-in says so (s)."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t

    def advance(self, seconds: float) -> None:
        self.t += seconds


def _main(module: ModuleType, monkeypatch, capsys, *args: str) -> tuple[Any, list[str]]:
    """``module.main()`` as ``python SCRIPT ARGS``: exit code (0 if it returns), stdout lines."""
    monkeypatch.setattr(sys, "argv", [module.__file__, *args])
    threads: list[int] = []
    monkeypatch.setattr(torch, "set_num_threads", threads.append)
    try:
        module.main()
        code: Any = 0
    except SystemExit as exit_info:
        code = exit_info.code
    module.threads = threads  # type: ignore[attr-defined]
    return code, capsys.readouterr().out.splitlines()


# --- env_speed.py ----------------------------------------------------------------------

#: Seconds per fake env step: by crowd, times 1 / 2 / 4 for 2 / 4 / 10 agents, and
#: twice as long in every repeat but the one seeded 2 (so the best is that one).
ENV_COST = {"noncooperative": 2.0**-13, "static": 2.0**-14, "orca": 2.0**-11}
ENV_SCALE = {2: 1, 4: 2, 10: 4}


def _fake_env_speed(clock: Clock, made: list) -> type:
    class FakeEnv:
        def __init__(self, num_agents: int, crowd: str) -> None:
            self.n, self.crowd = num_agents, crowd
            self.seeds: list[Any] = []
            self.actions: set[int] = set()
            self.steps = self.unseeded_resets = self.since = self.episodes = 0
            made.append(self)

        def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict]:
            self.seeds.append(seed)
            self.unseeded_resets += seed is None
            self.since = 0
            return np.zeros(3), {}

        def step(self, action: int) -> tuple:
            slow = 1 if self.seeds[0] == 2 else 2
            clock.advance(ENV_COST[self.crowd] * ENV_SCALE[self.n] * slow)
            self.actions.add(action)
            self.steps += 1
            self.since += 1
            # Every episode ends at its third step, in turn terminated and truncated.
            end = self.since == 3
            term, trunc = end and self.episodes % 2 == 0, end and self.episodes % 2 == 1
            self.episodes += end
            return np.zeros(3), 0.0, term, trunc, {}

    return FakeEnv


def test_env_speed_rates_ratios_and_the_work_of_each_row(monkeypatch, capsys) -> None:
    mod, clock, made = _module("env_speed"), Clock(), []
    monkeypatch.setattr(mod, "time", SimpleNamespace(perf_counter=clock))
    monkeypatch.setattr(mod, "CrowdNavEnv", _fake_env_speed(clock, made))
    code, out = _main(mod, monkeypatch, capsys, "--steps", "8")
    assert code == 0
    assert out[0].split() == ["agents", "crowd", "steps/s", "us/step", "vs", "noncoop"]
    # steps/s = 1 / cost of the fastest repeat; us/step = 1e6 * cost; ratio to noncoop.
    assert [line.split() for line in out[1:-1]] == [
        ["2", "noncooperative", "8192", "122.1", "1.00"],
        ["2", "static", "16384", "61.0", "2.00"],
        ["2", "orca", "2048", "488.3", "0.25"],
        ["4", "noncooperative", "4096", "244.1", "1.00"],
        ["4", "static", "8192", "122.1", "2.00"],
        ["4", "orca", "1024", "976.6", "0.25"],
        ["10", "noncooperative", "2048", "488.3", "1.00"],
        ["10", "static", "4096", "244.1", "2.00"],
        ["10", "orca", "512", "1953.1", "0.25"],
    ]
    assert out[-1] == f"numpy {np.__version__}" and mod.threads == [1]
    # Three repeats per row, a new env each, seeded 0, 1, 2, with that row's agents and
    # crowd; ORCA a quarter of the steps; a reset after a termination or truncation.
    rows = [(n, c) for n in (2, 4, 10) for c in ("noncooperative", "static", "orca")]
    assert [(e.n, e.crowd) for e in made] == [row for row in rows for _ in range(3)]
    assert [e.seeds[0] for e in made] == [0, 1, 2] * 9
    assert [e.steps for e in made] == [8, 8, 8, 8, 8, 8, 2, 2, 2] * 3
    assert [e.unseeded_resets for e in made] == [2, 2, 2, 2, 2, 2, 0, 0, 0] * 3
    assert all(e.actions == {40} for e in made)  # full speed, straight at the goal


def test_env_speed_orca_runs_at_least_one_step_and_the_default_is_20000(
    monkeypatch, capsys
) -> None:
    mod, clock, made = _module("env_speed"), Clock(), []
    monkeypatch.setattr(mod, "time", SimpleNamespace(perf_counter=clock))
    monkeypatch.setattr(mod, "CrowdNavEnv", _fake_env_speed(clock, made))
    assert _main(mod, monkeypatch, capsys, "--steps", "3")[0] == 0
    assert [e.steps for e in made] == [3, 3, 3, 3, 3, 3, 1, 1, 1] * 3
    made.clear()
    assert _main(mod, monkeypatch, capsys)[0] == 0
    assert [e.steps for e in made] == ([20000] * 6 + [5000] * 3) * 3


# --- vehicle_speed.py ------------------------------------------------------------------

#: Seconds per fake env step by (vehicle, scenario, crowd); twice as long with seed 0.
VEHICLE_COST = {
    ("holonomic", "random", "orca"): 2.0**-12,
    ("diff_drive", "random", "orca"): 2.0**-11,
    ("holonomic", "random", "noncooperative"): 2.0**-13,
    ("diff_drive", "random", "noncooperative"): 2.0**-14,
    ("holonomic", "corridor", "orca"): 2.0**-10,
    ("diff_drive", "corridor", "orca"): 2.0**-9,
    ("holonomic", "pillars", "orca"): 2.0**-9,
    ("diff_drive", "pillars", "orca"): 3 * 2.0**-10,
}
#: Among walls: the reset's mask rules out full speed at 0 to +60 degrees (40-44); the
#: feasible action nearest 40 is then 31, straight at 0.8 v_pref (0.2 away; 39, full
#: speed at -15 degrees, is 0.26 away). Every step's mask allows all.
BLOCKED = np.ones(46, dtype=bool)
BLOCKED[40:45] = False


def _fake_vehicle_env(clock: Clock, made: list) -> type:
    class FakeEnv:
        def __init__(self, **kwargs: Any) -> None:
            self.kwargs = kwargs
            self.key = (kwargs["vehicle"], kwargs["scenario"], kwargs["crowd"])
            self.config = CrowdNavConfig()  # the action set the script reads
            self.walls = kwargs["scenario"] != "random"
            self.seeds: list[Any] = []
            self.actions: list[int] = []
            self.since = 0
            made.append(self)

        def _info(self, mask: np.ndarray) -> dict:
            return {"action_mask": mask.copy()} if self.walls else {}

        def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict]:
            self.seeds.append(seed)
            self.since = 0
            return np.zeros(3), self._info(BLOCKED)

        def step(self, action: int) -> tuple:
            clock.advance(VEHICLE_COST[self.key] * (2 if self.seeds[0] == 0 else 1))
            self.actions.append(action)
            self.since += 1
            return np.zeros(3), 0.0, self.since == 3, False, self._info(np.ones(46, bool))

    return FakeEnv


def test_vehicle_speed_rates_ratio_to_the_holonomic_row_and_the_work(monkeypatch, capsys) -> None:
    mod, clock, made = _module("vehicle_speed"), Clock(), []
    monkeypatch.setattr(mod, "time", SimpleNamespace(perf_counter=clock))
    monkeypatch.setattr(mod, "CrowdNavEnv", _fake_vehicle_env(clock, made))
    code, out = _main(mod, monkeypatch, capsys, "--steps", "5", "--agents", "3")
    assert code == 0
    assert out[0] == "3 agents, 5 steps per run, best of 2"
    assert out[1].split() == ["vehicle", "scenario", "crowd", "steps/s", "us/step", "vs", "holo"]
    # The diff drive's ratio is to the holonomic row of its own scenario and crowd.
    assert [line.split() for line in out[2:]] == [
        ["holonomic", "random", "orca", "4096", "244.1", "1.00"],
        ["diff_drive", "random", "orca", "2048", "488.3", "0.50"],
        ["holonomic", "random", "noncooperative", "8192", "122.1", "1.00"],
        ["diff_drive", "random", "noncooperative", "16384", "61.0", "2.00"],
        ["holonomic", "corridor", "orca", "1024", "976.6", "1.00"],
        ["diff_drive", "corridor", "orca", "512", "1953.1", "0.50"],
        ["holonomic", "pillars", "orca", "512", "1953.1", "1.00"],
        ["diff_drive", "pillars", "orca", "341", "2929.7", "0.67"],
    ]
    keys = list(VEHICLE_COST)
    assert [e.key for e in made] == [k for k in keys for _ in range(2)]
    assert all(e.kwargs["num_agents"] == 3 for e in made)
    assert [e.seeds[0] for e in made] == [0, 1] * 8
    for e in made:
        # Straight at full speed; among walls, after each reset (whose mask rules it
        # out), the feasible action nearest it.
        assert e.actions == ([31, 40, 40, 31, 40] if e.walls else [40] * 5), e.key
        assert e.seeds == [e.seeds[0], None]  # one reset after the third step


def test_vehicle_speeds_fallback_is_the_feasible_action_nearest_full_speed_straight() -> None:
    """Action 40 is (1, 0) v_pref; 39 and 41 are full speed at -15 and +15 degrees, 44 at
    +60, 31 is (0.8, 0), 45 stopping. With 39 and 44 feasible: 39 (0.26 v_pref away, 44
    1.0). With stopping alone (the mask always allows it): 45. With 31 and 41: 31 (0.2
    away, 41 0.26)."""
    mod = _module("vehicle_speed")
    units = mod.unit_actions(CrowdNavConfig())
    assert units[31].tolist() == pytest.approx([0.8, 0.0])
    for feasible, nearest in (([39, 44, 45], 39), ([45], 45), ([31, 41, 45], 31)):
        mask = np.zeros(46, dtype=bool)
        mask[feasible] = True
        assert mod.nearest_feasible(mask, units) == nearest


def test_vehicle_speed_defaults(monkeypatch, capsys) -> None:
    mod, clock, made = _module("vehicle_speed"), Clock(), []
    monkeypatch.setattr(mod, "time", SimpleNamespace(perf_counter=clock))
    monkeypatch.setattr(mod, "CrowdNavEnv", _fake_vehicle_env(clock, made))
    code, out = _main(mod, monkeypatch, capsys)
    assert code == 0 and out[0] == "4 agents, 2000 steps per run, best of 2"
    assert len(made) == 16 and all(e.kwargs["num_agents"] == 4 for e in made)
    assert all(len(e.actions) == 2000 for e in made)


# --- orca_speed.py ---------------------------------------------------------------------


class _ZeroNoise:
    def normal(self, loc: float, scale: float, size: tuple) -> np.ndarray:
        self.args = (loc, scale, size)
        return np.zeros(size)


def test_orca_speed_circle_scene_has_1_6_m_of_circumference_per_agent() -> None:
    mod = _module("orca_speed")
    for n, radius in ((20, 32.0 / (2.0 * math.pi)), (4, 2.0)):
        rng = _ZeroNoise()
        start, goal = mod.circle_scene(n, rng)
        assert rng.args == (0.0, 0.1, (n, 2))
        np.testing.assert_allclose(np.hypot(start[:, 0], start[:, 1]), radius)
        np.testing.assert_allclose(
            np.arctan2(start[:, 1], start[:, 0]) % (2 * math.pi),
            2 * math.pi * np.arange(n) / n,
            atol=1e-12,
        )
        np.testing.assert_array_equal(goal, -start)


class _Scripted:
    """An rng whose uniform draws are given in turn (and whose bounds are recorded)."""

    def __init__(self, points: list) -> None:
        self.points, self.bounds = list(points), []

    def uniform(self, low: float, high: float, size: int) -> np.ndarray:
        self.bounds.append((low, high, size))
        return np.array(self.points.pop(0), dtype=float)


def test_orca_speed_square_scene_bounds_and_spacing() -> None:
    mod = _module("orca_speed")
    # 4 agents: a 4 m side; a candidate 0.6 m from a placed agent is refused (< 0.8 m).
    starts = [(0, 0), (0.6, 0), (1.5, 0), (0, 1.5), (1.5, 1.5)]
    rng = _Scripted([*starts, (-1, -1), (1, -1), (-1, 1), (1, 1)])
    start, goal = mod.square_scene(4, rng)
    np.testing.assert_array_equal(start, [(0, 0), (1.5, 0), (0, 1.5), (1.5, 1.5)])
    np.testing.assert_array_equal(goal, [(-1, -1), (1, -1), (-1, 1), (1, 1)])
    assert set(rng.bounds) == {(-2.0, 2.0, 2)}


def test_orca_speed_both_runners_slow_to_stop_on_the_goal_with_the_same_parameters() -> None:
    mod = _module("orca_speed")
    start = np.array([[0.0, 0.0], [30.0, 0.0]])
    goal = np.array([[0.05, -0.02], [33.0, 4.0]])
    # Within a step of its goal, agent 0 stops on it; agent 1 goes at 1 m/s toward its.
    want = np.array([[0.05, -0.02], [30.06, 0.08]])
    ours, theirs = mod.Ours(start, goal), mod.PyRVO(start, goal)
    ours.step()
    theirs.step()
    np.testing.assert_allclose(ours.sim.pos, want, atol=1e-9)
    np.testing.assert_allclose([pos for pos, _ in theirs.state], want, atol=1e-5)
    np.testing.assert_allclose([vel for _, vel in theirs.state], (want - start) / 0.1, atol=1e-5)
    p, sim = ORCAParams(), theirs.sim
    assert sim.get_time_step() == pytest.approx(mod.DT)
    for i in range(2):
        assert sim.get_agent_neighbor_dist(i) == pytest.approx(p.neighbor_dist)
        assert sim.get_agent_max_neighbors(i) == p.max_neighbors
        assert sim.get_agent_time_horizon(i) == pytest.approx(p.time_horizon)
        assert sim.get_agent_time_horizon_obst(i) == pytest.approx(p.time_horizon_obst)
        assert sim.get_agent_radius(i) == pytest.approx(mod.RADIUS)
        assert sim.get_agent_max_speed(i) == pytest.approx(mod.SPEED)


def test_orca_speed_counts_every_fallback_agent_step() -> None:
    mod = _module("orca_speed")
    ours = mod.Ours(np.zeros((2, 2)) + [[0, 0], [1, 0]], np.array([[1.0, 0], [0, 0]]))
    steps = iter([[True, False], [True, True], [False, False]])

    class FakeSim:
        pos = np.zeros((2, 2))

        def set_pref_velocities(self, v: np.ndarray) -> None:
            pass

        def step(self) -> SimpleNamespace:
            return SimpleNamespace(fallback=np.array(next(steps)))

    ours.sim = FakeSim()
    for _ in range(3):
        ours.step()
    assert ours.fallback == 3


#: Step times (us) of the stand-ins by (agents, repeat): ours and pyrvo's.
OURS_US = {
    (4, 0): [100, 300, 200],
    (4, 1): [400, 100, 500],
    (10, 0): [50] * 3,
    (10, 1): [50, 60, 70],
}
THEIRS_US = {
    (4, 0): [1000, 800, 900],
    (4, 1): [700, 1200, 3000],
    (10, 0): [500] * 3,
    (10, 1): [500] * 3,
}
#: Agents of ours that went through the fallback, per step.
FALLBACK = {(4, 0): 1, (4, 1): 2, (10, 0): 0, (10, 1): 3}


def _orca_stubs(mod: ModuleType, clock: Clock, made: list) -> tuple[type, type]:
    class Runner:
        table: dict

        def __init__(self, start: np.ndarray, goal: np.ndarray) -> None:
            n = len(start)
            rep = sum(type(r) is type(self) and len(r.start) == n for r in made)
            self.start, self.goal, self.key, self.k, self.fallback = start, goal, (n, rep), 0, 0
            made.append(self)

        def step(self) -> None:
            table = self.table.get(self.key, [1])
            clock.advance(1e-6 * table[self.k % len(table)])
            self.k += 1
            self.fallback += FALLBACK.get(self.key, 0)

    class OursStub(Runner):
        table = OURS_US

    class TheirsStub(Runner):
        table = THEIRS_US

    return OursStub, TheirsStub


def _orca_speed_on_stubs(monkeypatch) -> tuple[ModuleType, list, type, type]:
    """orca_speed with both simulators replaced by stubs on a fake clock: the module,
    the runners it made (in order) and the two stub classes."""
    mod, clock, made = _module("orca_speed"), Clock(), []
    ours_cls, theirs_cls = _orca_stubs(mod, clock, made)
    monkeypatch.setattr(mod, "time", SimpleNamespace(perf_counter=clock))
    monkeypatch.setattr(mod, "Ours", ours_cls)
    monkeypatch.setattr(mod, "PyRVO", theirs_cls)
    return mod, made, ours_cls, theirs_cls


def test_orca_speed_medians_ratio_and_fallback_share(monkeypatch, capsys) -> None:
    mod, made, ours_cls, theirs_cls = _orca_speed_on_stubs(monkeypatch)
    args = ("--steps", "3", "--reps", "2", "--sizes", "4", "10", "--seed", "7")
    code, out = _main(mod, monkeypatch, capsys, *args)
    assert code == 0
    assert out[0].split() == ["agents", "ours", "us", "pyrvo", "us", "ours/pyrvo", "fallback"]
    # Medians over all steps of both repeats (us); ours / pyrvo; fallback agent-steps
    # over steps * agents, averaged over the repeats: (3/12 + 6/12) / 2, (0 + 9/30) / 2.
    assert [line.split() for line in out[1:]] == [
        ["4", "250.0", "950.0", "0.26", "37.5%"],
        ["10", "50.0", "500.0", "0.10", "15.0%"],
    ]
    # Both simulators get the same scene, a new one per repeat, drawn from --seed in turn.
    rng = np.random.default_rng(7)
    scenes = [mod.circle_scene(n, rng) for n in (4, 4, 10, 10)]
    assert [type(r) for r in made] == [ours_cls, theirs_cls] * 4
    for (start, goal), ours, theirs in zip(scenes, made[::2], made[1::2], strict=True):
        for runner in (ours, theirs):
            np.testing.assert_array_equal(runner.start, start)
            np.testing.assert_array_equal(runner.goal, goal)
            assert runner.k == 3


def test_orca_speed_defaults(monkeypatch, capsys) -> None:
    mod, made, ours_cls, theirs_cls = _orca_speed_on_stubs(monkeypatch)
    monkeypatch.setattr(mod.gc, "collect", lambda: 0)
    code, out = _main(mod, monkeypatch, capsys)
    assert code == 0 and [line.split()[0] for line in out[1:]] == ["4", "10", "50", "200"]
    assert [len(r.start) for r in made[::2]] == [4] * 3 + [10] * 3 + [50] * 3 + [200] * 3
    assert {r.k for r in made} == {200}
    rng = np.random.default_rng(0)
    np.testing.assert_array_equal(made[0].start, mod.circle_scene(4, rng)[0])


# --- policy_speed.py -------------------------------------------------------------------


def test_policy_speed_median_ms_warms_up_then_times_each_call_on_its_clock() -> None:
    mod = _module("policy_speed")
    clock, calls = Clock(), []
    timed = [1e-3, 5e-3, 2e-3, 4e-3, 3e-3]

    def fn() -> None:
        # The warm-up calls take 1 s each; the timed ones 1, 5, 2, 4, 3 ms.
        clock.advance(1.0 if len(calls) < 5 else timed[len(calls) - 5])
        calls.append(clock())

    assert mod.median_ms(fn, 5, clock=clock) == pytest.approx(3.0)
    assert len(calls) == 10
    calls.clear()
    fast = Clock()
    assert mod.median_ms(lambda: (fast.advance(2e-3), calls.append(0)), 60, clock=fast) == (
        pytest.approx(2.0)
    )
    assert len(calls) == 50 + 60


def test_policy_speed_mean_ms_is_the_mean_over_all_states_after_warm_up() -> None:
    mod = _module("policy_speed")
    clock, seen = Clock(), []
    states = np.arange(60.0)[:, None]

    class Policy:
        def act(self, s: np.ndarray) -> int:
            # Warm-up calls take 1 s; then state i takes (i + 1) * 0.1 ms.
            seen.append(float(s[0]))
            clock.advance(1.0 if len(seen) <= 50 else 1e-4 * (len(seen) - 50))
            return 0

    # 0.1 ms * (1 + ... + 60) / 60 = 3.05 ms
    assert mod.mean_ms(Policy(), states, clock) == pytest.approx(3.05)
    assert seen == list(range(50)) + list(range(60))


#: Best (ms) of each cell by row and key; the other round gives twice as much.
POLICY_MS = {
    "orca": {"one": 0.2, "mean": 0.25, "many": 1.6, "loop": 2.4},
    "cadrl": {"one": 0.1, "mean": 0.125, "many": 0.5, "loop": 1.5, "torch": 1.4},
    "sa-cadrl-none": {"one": 0.125, "mean": 0.1, "many": 0.5, "loop": 2.0, "torch": 1.75},
    "sa-cadrl-left": {"one": 0.25, "mean": 0.15, "many": 1.25, "loop": 2.5, "torch": 5.0},
    "sa-cadrl-right": {"one": 0.2, "mean": 0.125, "many": 0.75, "loop": 3.0, "torch": 6.0},
    "cadrl numpy": {"one": 0.4, "mean": 0.625, "many": 1.0, "loop": 4.5},
    "sa-cadrl-none numpy": {"one": 0.5, "mean": 0.5, "many": 1.0, "loop": 6.0},
    "sa-cadrl-left numpy": {"one": 1.0, "mean": 0.75, "many": 2.5, "loop": 7.5},
    "sa-cadrl-right numpy": {"one": 0.8, "mean": 0.625, "many": 1.5, "loop": 9.0},
}


class _PolicyRecorder:
    """Stand-ins for the policies, median_ms and mean_ms: which row and cell each timed
    call ran (from the policy, the input and whether the kernels were on), with what
    repeat count and clock; each returns its cell's figure from POLICY_MS."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []  # (row, key, repeats, clock)
        self.acts: list[tuple] = []  # (policy name, kernels on, input)
        self.rounds: dict[tuple, int] = {}
        self.visited = np.zeros((60, 3))

    def load_policy(self, name: str, config: CrowdNavConfig, untrained: bool = False) -> Any:
        rec = self

        class Policy:
            def act(self, x: np.ndarray) -> int:
                rec.acts.append((name, agents.lookahead._step_kernel is not None, x))
                return 0

            if name != "orca":

                def action_values(self, x: torch.Tensor) -> torch.Tensor:
                    rec.acts.append((name, agents.lookahead._norm_kernel is not None, "torch"))
                    return torch.zeros(1, 46)

        assert config.num_agents == 4 and config.crowd == "noncooperative" and not untrained
        return Policy()

    def _figure(self, key: str, repeats: int, clock: Any) -> float:
        name, on, _ = self.acts[-1]
        row = name if on else f"{name} numpy"
        r = self.rounds[row, key] = self.rounds.get((row, key), -1) + 1
        self.calls.append((row, key, repeats, clock))
        best = POLICY_MS[row][key]
        # The best is in round 1 for one, many and torch, in round 0 for mean and loop.
        return best * (2 if (r == 0) == (key in ("one", "many", "torch")) else 1)

    def median_ms(self, fn: Any, repeats: int, clock: Any = None) -> float:
        before = len(self.acts)
        fn()
        new = self.acts[before:]
        if isinstance(new[-1][2], str):
            key = "torch"
        elif len(new) == 10:
            key = "loop"
            assert all(x.ndim == 1 for *_, x in new)
        else:
            assert len(new) == 1
            key = "many" if new[0][2].ndim == 2 else "one"
        self.inputs = getattr(self, "inputs", {})
        self.inputs.setdefault(key, [x for *_, x in new])
        return self._figure(key, repeats, clock)

    def mean_ms(self, policy: Any, states: np.ndarray, clock: Any) -> float:
        assert states is self.visited
        policy.act(states[0])
        return self._figure("mean", len(states), clock)


def _policy_speed(monkeypatch, capsys, *args: str) -> tuple[ModuleType, _PolicyRecorder, list]:
    mod, rec = _module("policy_speed"), _PolicyRecorder()
    for kernel in ("_norm_kernel", "_step_kernel"):
        assert getattr(agents.lookahead, kernel) is not None, "needs the compiled kernels"
        monkeypatch.setattr(agents.lookahead, kernel, getattr(agents.lookahead, kernel))
    monkeypatch.setattr(agents, "load_policy", rec.load_policy)
    monkeypatch.setattr(mod, "median_ms", rec.median_ms)
    monkeypatch.setattr(mod, "mean_ms", rec.mean_ms)
    monkeypatch.setattr(mod, "rollout_states", lambda config: rec.visited)
    kernels = (agents.lookahead._norm_kernel, agents.lookahead._step_kernel)
    code, out = _main(mod, monkeypatch, capsys, *args)
    assert code == 0
    # The kernels are back on when it returns.
    assert (agents.lookahead._norm_kernel, agents.lookahead._step_kernel) == kernels
    return mod, rec, out


def test_policy_speed_cells_ratios_and_targets(monkeypatch, capsys) -> None:
    args = ("--repeats", "400", "--rounds", "2", "--clock", "thread")
    mod, rec, out = _policy_speed(monkeypatch, capsys, *args)
    assert (
        out[0].split()
        == (
            "policy weights 1 query ms mean ms 10 agents ms 10 x 1 ms batch gain torch 1 ms "
            "speed-up"
        ).split()
    )
    # Each cell's best round; batch gain = 10 x 1 / 10 agents; speed-up = torch / 1 query.
    assert [line.split() for line in out[1:10]] == [
        ["orca", "-", "0.200", "0.250", "1.600", "2.400", "1.5"],
        ["cadrl", "shipped", "0.100", "0.125", "0.500", "1.500", "3.0", "1.400", "14.0x"],
        ["sa-cadrl-none", "shipped", "0.125", "0.100", "0.500", "2.000", "4.0", "1.750", "14.0x"],
        ["sa-cadrl-left", "shipped", "0.250", "0.150", "1.250", "2.500", "2.0", "5.000", "20.0x"],
        ["sa-cadrl-right", "shipped", "0.200", "0.125", "0.750", "3.000", "4.0", "6.000", "30.0x"],
        ["cadrl", "numpy", "shipped", "0.400", "0.625", "1.000", "4.500", "4.5"],
        ["sa-cadrl-none", "numpy", "shipped", "0.500", "0.500", "1.000", "6.000", "6.0"],
        ["sa-cadrl-left", "numpy", "shipped", "1.000", "0.750", "2.500", "7.500", "3.0"],
        ["sa-cadrl-right", "numpy", "shipped", "0.800", "0.625", "1.500", "9.000", "6.0"],
    ]
    assert out[10].endswith(", clock thread")
    assert out[11:] == [
        "cadrl: 1 query 0.100 ms (target 0.25), 10 agents 0.500 ms (target 1.0): met",
        "sa-cadrl-none: 1 query 0.125 ms (target 0.25), 10 agents 0.500 ms (target 1.0): met",
        "sa-cadrl-left: 1 query 0.250 ms (target 0.25), 10 agents 1.250 ms (target 1.0): missed",
        "sa-cadrl-right: 1 query 0.200 ms (target 0.25), 10 agents 0.750 ms (target 1.0): met",
        "cadrl, compiled / numpy: 1 query 0.25, rollout mean 0.20, 10 agents 0.50",
        "sa-cadrl-none, compiled / numpy: 1 query 0.25, rollout mean 0.20, 10 agents 0.50",
        "sa-cadrl-left, compiled / numpy: 1 query 0.25, rollout mean 0.20, 10 agents 0.50",
        "sa-cadrl-right, compiled / numpy: 1 query 0.25, rollout mean 0.20, 10 agents 0.50",
        "sa-cadrl-left / SA-CADRL(none), compiled: 1 query 2.00x, rollout mean 1.50x, "
        "10 agents 2.50x",
        "sa-cadrl-right / SA-CADRL(none), compiled: 1 query 1.60x, rollout mean 1.25x, "
        "10 agents 1.50x",
    ]
    # Repeats per cell: --repeats / --rounds (ORCA a tenth of it), at least 5; the scene
    # half of it, the one-by-one loop a tenth, torch a quarter; all on the thread clock.
    want = {"one": 200, "many": 100, "loop": 20, "torch": 50, "mean": 60}
    orca = {"one": 20, "many": 10, "loop": 5, "mean": 60}
    for row, key, repeats, clock in rec.calls:
        assert repeats == (orca if row == "orca" else want)[key], (row, key)
        assert clock is time.thread_time
    # Two rounds of every row in turn, each timing all its cells: numpy rows with the
    # kernels off (and no torch cell), the others with them on.
    rows = list(POLICY_MS)
    order = [(row, key) for row, key, *_ in rec.calls]
    per_row = [[k for r, k in order if r == row] for row in rows]
    assert all(
        len(keys) == 2 * len(POLICY_MS[row]) for row, keys in zip(rows, per_row, strict=True)
    )
    assert [r for r, _ in order][:: len(order) // 2] == ["orca", "orca"]
    assert {(name, on) for name, on, _ in rec.acts} == {(n, True) for n in agents.POLICY_NAMES} | {
        (n, False) for n in agents.TRAINED_POLICY_NAMES
    }
    # One query in the 4-agent env's state after 5 straight steps from seed 0; the scene
    # is all 10 agents of the 10-agent env's after the same, in one call and one by one.
    env = CrowdNavEnv(config=CrowdNavConfig(num_agents=4, crowd="noncooperative"))
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(40)
    env10 = CrowdNavEnv(config=CrowdNavConfig(num_agents=10, crowd="noncooperative"))
    env10.reset(seed=0)
    for _ in range(5):
        env10.step(40)
    scene = world_joint_states(env10.unwrapped.world, np.arange(10))
    np.testing.assert_array_equal(rec.inputs["one"][0], obs)
    np.testing.assert_array_equal(rec.inputs["many"][0], scene)
    np.testing.assert_array_equal(np.stack(rec.inputs["loop"]), scene)


def test_policy_speed_defaults(monkeypatch, capsys) -> None:
    mod, rec, out = _policy_speed(monkeypatch, capsys)
    assert out[10].endswith(", clock wall")
    assert set(rec.rounds.values()) == {4}  # five rounds: 0..4
    for row, key, repeats, clock in rec.calls:
        assert clock is time.perf_counter
        if row == "cadrl" and key == "one":
            assert repeats == 400  # 2000 / 5
        if row == "orca" and key == "one":
            assert repeats == 40


# --- training_speed.py -----------------------------------------------------------------

#: The validations' results at episodes 2, 4 and 6 (right-handed norm: passes right,
#: overtakes left).
VALIDATIONS = [
    {"passing_side": "left", "overtaking_side": "left", "pref": [70.0, 30.0], "coll": 5.0},
    {"passing_side": "right", "overtaking_side": "right", "pref": [40.0, 60.0], "coll": 2.5},
    {"passing_side": "right", "overtaking_side": "left", "pref": [20.0, 80.0], "coll": 0.0},
]


def _fake_vlearning(clock: Clock, made: list) -> type:
    class FakeModel:
        """Algorithm 1 by the clock: initialisation 30 s; per episode rollouts 3 s,
        fitting 1 s and 0.5 s of other work; a validation 1 s plus its rollouts 2 s."""

        def __init__(self, policy: str, env: Any, seed: int, eval_interval: int) -> None:
            self.args = (policy, env, seed, eval_interval)
            self.eval_interval, self.num_timesteps, self.eval_history = eval_interval, 0, []
            self.learned: list[int] = []
            self.validating = False
            made.append(self)

        def initialise(self) -> None:
            clock.advance(30.0)

        def _rollouts(self, cases: Any, epsilon: float) -> list:
            clock.advance(2.0 if self.validating else 3.0)
            return []

        def _train_step(self) -> float:
            clock.advance(1.0)
            return 0.0

        def evaluate(self) -> dict:
            self.validating = True
            clock.advance(1.0)
            self._rollouts(None, 0.0)
            self.validating = False
            v = VALIDATIONS[len(self.eval_history) % len(VALIDATIONS)]
            return {
                "passing_side": v["passing_side"],
                "overtaking_side": v["overtaking_side"],
                "norm_preference": {"passing": v["pref"]},
                "collision_rate": v["coll"],
            }

        def learn(self, total: int) -> None:
            self.learned.append(total)
            self.initialise()
            while self.num_timesteps < total:
                self._rollouts(None, 0.1)
                self._train_step()
                self.num_timesteps += 1
                clock.advance(0.5)
                if self.num_timesteps % self.eval_interval == 0:
                    self.eval_history.append(self.evaluate())

    return FakeModel


def _training_speed(monkeypatch, capsys, *args: str) -> tuple[Any, list, list, list]:
    mod, clock, made, envs = _module("training_speed"), Clock(), [], []
    monkeypatch.setattr(mod, "time", SimpleNamespace(perf_counter=clock))
    monkeypatch.setattr(mod, "VLearning", _fake_vlearning(clock, made))
    monkeypatch.setattr(
        mod, "gym", SimpleNamespace(make=lambda *a, **k: envs.append((a, k)) or "ENV")
    )
    code, out = _main(mod, monkeypatch, capsys, *args)
    return code, out, made, envs


def test_training_speed_rate_shares_and_first_validations(monkeypatch, capsys) -> None:
    args = ("--episodes", "6", "--eval-interval", "2", "--seed", "3")
    code, out, made, envs = _training_speed(monkeypatch, capsys, *args)
    assert code == 0
    # 66 s in all: 30 initialisation, 6 x 3 rollouts, 6 x 1 fitting, 3 x (1 + 2)
    # validation, 6 x 0.5 other; 6 episodes in the 36 s after the initialisation.
    assert out[:3] == [
        "4-agent SA-CADRL(right), seed 3: 6 episodes in 66 s, 10.0 episodes/min after the "
        "initialisation",
        "time: initialisation 30 s (45 %), rollouts 18 s (27 %), fitting 6 s (9 %), "
        "validation 9 s (14 %), other 5 %",
        f"{'episode':>8} {'s':>6} {'passing':>8} {'overtaking':>10} {'norm %':>7} {'coll %':>7}",
    ]
    # Wall time since the start at the end of each validation; the share passing right.
    assert [line.split() for line in out[3:6]] == [
        ["2", "42", "left", "left", "30", "5.0"],
        ["4", "54", "right", "right", "60", "2.5"],
        ["6", "66", "right", "left", "80", "0.0", "both", "sides", "right"],
    ]
    assert out[6:8] == [
        "first validation passing right: episode 4, 0.9 min into the run; held at 1 of the "
        "1 later validations",
        "first validation passing right and overtaking left: episode 6, 1.1 min into the "
        "run; held at 0 of the 0 later validations",
    ]
    assert envs == [(("CrowdNav-v0",), {"num_agents": 4, "num_slots": 3, "norm": "right"})]
    assert made[0].args == ("ValueNetPolicy", "ENV", 3, 2) and made[0].learned == [6]


def test_training_speed_the_left_norm_and_the_interval_bound(monkeypatch, capsys) -> None:
    args = ("--episodes", "2", "--eval-interval", "2", "--norm", "left", "--agents", "3")
    code, out, made, envs = _training_speed(monkeypatch, capsys, *args)
    assert code == 0 and envs[0][1] == {"num_agents": 3, "num_slots": 2, "norm": "left"}
    # Left-handed: the share passing left; it passed left at its one validation.
    assert out[3].split() == ["2", "42", "left", "left", "70", "5.0"]
    assert out[4] == (
        "first validation passing left: episode 2, 0.7 min into the run; held at 0 of the 0 "
        "later validations"
    )
    assert out[5] == "no validation passing left and overtaking right"
    code, out, made, envs = _training_speed(monkeypatch, capsys, "--episodes", "1")
    assert code == 2 and out == [] and made == []


def test_training_speed_defaults(monkeypatch, capsys) -> None:
    code, out, made, envs = _training_speed(monkeypatch, capsys)
    assert code == 0 and made[0].args[2:] == (0, 25) and made[0].learned == [300]
    assert envs[0][1] == {"num_agents": 4, "num_slots": 3, "norm": "right"}


# --- diff_drive_eval.py ----------------------------------------------------------------


def _row(event: str, extra: float, wall: bool, lefty: bool, righty: bool) -> dict:
    return {"event": event, "extra_time": extra, "wall": wall, "lefty": lefty, "righty": righty}


def test_diff_drive_summary_rates_walls_extra_time_and_preference() -> None:
    mod = _module("diff_drive_eval")
    nan = float("nan")
    rows = [
        _row("goal", 1.0, False, True, False),
        _row("goal", 3.0, True, False, True),
        _row("collision", nan, True, True, False),
        _row("timeout", nan, False, False, False),
        _row("goal", 2.0, False, True, False),
    ]
    # 3 / 1 / 1 of 5; 2 walls; extra time over the 3 arrivals: mean 2, 90th percentile
    # 2 + 0.8 * (3 - 2); 3 lefty and 1 righty of the 4 that showed a side.
    assert mod.summary(rows) == " 60.0 /  20.0 /  20.0 |     2 |   2.00 / 2.80 |   75 / 25"
    none = [_row("timeout", nan, False, False, False), _row("collision", nan, True, False, False)]
    assert mod.summary(none) == "  0.0 /  50.0 /  50.0 |     1 |         - / - |         -"


def test_diff_drive_cases_cap_only_agent_0s_preferred_speed() -> None:
    mod = _module("diff_drive_eval")
    config = CrowdNavConfig(num_agents=3, scenario="random", norm="right")
    got = mod.draw_cases(config, 12, 5, 1.2)
    rng = np.random.default_rng(5)
    plain = [case_from_config(rng, config) for _ in range(12)]
    assert {c.v_pref[0] > 1.2 for c in plain} == {True, False}  # both kinds are met
    for g, p in zip(got, plain, strict=True):
        np.testing.assert_array_equal(g.start, p.start)
        np.testing.assert_array_equal(g.goal, p.goal)
        np.testing.assert_array_equal(g.v_pref, [min(p.v_pref[0], 1.2), *p.v_pref[1:]])


class _EpisodeEnv:
    """Three steps to the event; records the reset and the masks it gave."""

    def __init__(self, event: str, vehicle: Any) -> None:
        self.event, self.world = event, SimpleNamespace(vehicle=vehicle)
        self.resets: list = []
        self.masks = [np.arange(46) % k == 0 for k in (2, 3, 5, 7)]
        self.k = 0

    def reset(self, seed: int, options: dict | None = None) -> tuple:
        self.resets.append((seed, options))
        return "obs0", {"action_mask": self.masks[0]}

    def step(self, action: Any) -> tuple:
        self.k += 1
        end = self.k == 3
        info = {"action_mask": self.masks[self.k], **({"event": self.event} if end else {})}
        return f"obs{self.k}", 0.0, end, False, info

    def trajectory(self) -> SimpleNamespace:
        case = SimpleNamespace(
            start=np.array([[0.0, 0.0], [9.0, 9.0]]),
            goal=np.array([[3.0, 4.0], [0.0, 0.0]]),
            v_pref=np.array([0.5, 1.0]),
        )
        return SimpleNamespace(case=case, time_to_goal=np.array([12.5, 1.0]))


def test_diff_drive_episode_row(monkeypatch) -> None:
    mod = _module("diff_drive_eval")
    seen: list = []

    class Policy:
        def act(self, obs: Any, action_mask: Any = None) -> int:
            seen.append((obs, action_mask))
            return 0

    def times(traj: Any, norm: str) -> dict:
        # Agent 0 is 0.6 s in the right-handed passing set (> 0.5 s): left-handed.
        zero = {k: np.array([0.0, 3.0]) for k in NORM_KINDS}
        return {**zero, "passing": np.array([0.6, 0.0])} if norm == "right" else zero

    monkeypatch.setattr(mod, "norm_violation_times", times)
    env = _EpisodeEnv("goal", SimpleNamespace(space=SimpleNamespace(hit=False)))
    case = object()
    row = mod.run_episode(env, Policy(), case, 11)
    # Extra time: 12.5 s - 5 m / 0.5 m/s.
    assert row == {
        "event": "goal",
        "wall": False,
        "extra_time": 2.5,
        "lefty": True,
        "righty": False,
    }
    assert env.resets == [(11, {"case": case})]
    assert [o for o, _ in seen] == ["obs0", "obs1", "obs2"]
    assert all(m is env.masks[i] for i, (_, m) in enumerate(seen))
    env = _EpisodeEnv("collision", SimpleNamespace(space=SimpleNamespace(hit=True)))
    row = mod.run_episode(env, Policy(), case, 0)
    assert row["wall"] is True and math.isnan(row["extra_time"]) and row["event"] == "collision"
    row = mod.run_episode(_EpisodeEnv("timeout", None), Policy(), case, 0)
    assert row["wall"] is False


def _diff_drive(monkeypatch, capsys, *args: str) -> tuple[Any, list, SimpleNamespace]:
    mod, clock = _module("diff_drive_eval"), Clock()
    rec = SimpleNamespace(loads=[], envs=[], episodes=[], draws=[])
    real_draw = mod.draw_cases

    def load(ap: Any, what: str, name: str, config: Any, weights: Any, **kw: Any) -> tuple:
        rec.loads.append((what, name, config.scenario, config.vehicle, weights, kw))
        return ("policy", config.scenario, config.vehicle)

    def draw(config: Any, num: int, seed: int, cap: float) -> list:
        rec.draws.append((config.scenario, config.num_agents, num, seed, cap))
        return real_draw(config, num, seed, cap)

    def env(config: Any) -> SimpleNamespace:
        rec.envs.append(config)
        return SimpleNamespace(config=config)

    def episode(env: Any, policy: Any, case: Any, seed: int) -> dict:
        rec.episodes.append((env.config.scenario, env.config.vehicle, policy, case, seed))
        clock.advance(1.5)
        k = len(rec.episodes)
        return _row("goal" if k % 2 else "timeout", 0.5 * k, k % 4 == 0, k % 3 == 0, False)

    for name, fn in (
        ("load_policy_or_usage_error", load),
        ("draw_cases", draw),
        ("CrowdNavEnv", env),
        ("run_episode", episode),
    ):
        monkeypatch.setattr(mod, name, fn)
    monkeypatch.setattr(mod, "time", SimpleNamespace(perf_counter=clock))
    code, out = _main(mod, monkeypatch, capsys, *args)
    return code, out, rec


def test_diff_drive_main_rows_cases_seeds_and_configs(monkeypatch, capsys) -> None:
    args = ("--cases", "2", "--agents", "3", "--seed", "7", "--untrained")
    args += ("--scenarios", "corridor", "random", "corridor")
    code, out, rec = _diff_drive(monkeypatch, capsys, *args)
    assert code == 0
    assert out == [
        "sa-cadrl-right (untrained), 3 agents, 2 cases per scenario, ORCA crowd",
        "| scenario | vehicle | success / collision / timeout (%) | wall contacts "
        "| extra time avg / 90th (s) | norm L / R (%) | s |",
        "|---|---|---|---|---|---|---|",
        # Episodes 1-2, 3-4, 5-6, 7-8 of the stand-in; each takes 1.5 s.
        "| corridor | holonomic |  50.0 /   0.0 /  50.0 |     0 |   0.50 / 0.50 |         - | 3 |",
        "| corridor | diff_drive |  50.0 /   0.0 /  50.0 |     1 |   1.50 / 1.50 |   100 / 0 | 3 |",
        "| random | holonomic |  50.0 /   0.0 /  50.0 |     0 |   2.50 / 2.50 |   100 / 0 | 3 |",
        "| random | diff_drive |  50.0 /   0.0 /  50.0 |     1 |   3.50 / 3.50 |         - | 3 |",
    ]
    # Each scenario once, in the order given; agent 0's speed capped at the vehicle's
    # top speed; an untrained network seeded by --seed, for every scenario and vehicle.
    assert rec.draws == [("corridor", 3, 2, 7, 1.2), ("random", 3, 2, 7, 1.2)]
    want = [(s, v) for s in ("corridor", "random") for v in ("holonomic", "diff_drive")]
    assert [(w[2], w[3]) for w in rec.loads] == want
    assert all(w[:2] == ("sa-cadrl-right's shipped weights", "sa-cadrl-right") for w in rec.loads)
    assert all(w[4] is None and w[5] == {"untrained": True, "seed": 7} for w in rec.loads)
    assert [(c.scenario, c.vehicle, c.num_agents, c.norm) for c in rec.envs] == [
        (s, v, 3, "right") for s, v in want
    ]
    # Both vehicles run the same cases with the same seeds, each with its own policy.
    eps = rec.episodes
    assert [(e[0], e[1]) for e in eps] == [w for w in want for _ in range(2)]
    assert [e[2] for e in eps] == [("policy", s, v) for s, v in want for _ in range(2)]
    assert [e[4] for e in eps] == [7, 8] * 4
    assert eps[0][3] is eps[2][3] and eps[1][3] is eps[3][3] and eps[4][3] is eps[6][3]


def test_diff_drive_defaults(monkeypatch, capsys) -> None:
    code, out, rec = _diff_drive(monkeypatch, capsys)
    assert code == 0
    assert out[0] == "sa-cadrl-right (shipped weights), 4 agents, 20 cases per scenario, ORCA crowd"
    assert [d[0] for d in rec.draws] == ["random", "corridor", "doorway", "pillars"]
    assert {d[1:] for d in rec.draws} == {(4, 20, 0, 1.2)}
    assert all(w[5] == {"untrained": False, "seed": None} for w in rec.loads)
    assert [e[4] for e in rec.episodes[:20]] == list(range(20))
