"""Input checks an audit asked for: physically impossible cases, metrics fed the wrong
thing, and drawing to paths that cannot work.

Each bad input must raise a ValueError or TypeError that names the argument, the value
and what is allowed, where the code before these checks ran on silently (a case that
collides at step 1, a hidden ``.png``) or failed with a bare error from deep inside
(``AttributeError: 'dict' object has no attribute 'success'``, PIL's
FileNotFoundError). Valid input must give what it gave before: the random test sets
are pinned to digests taken with the code before the checks.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
from dataclasses import asdict
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from matplotlib.figure import Figure

import crowdnav_gym  # noqa: F401  (registers CrowdNav-v0)
from crowdnav_gym import maps, metrics, scenarios
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.crowd import NonCooperative
from crowdnav_gym.env import CrowdNavEnv
from crowdnav_gym.render import FrameRenderer, draw_obstacles, plot_trajectory
from crowdnav_gym.scenarios import Case
from crowdnav_gym.world import Trajectory, World


def _run(case: Case, config: CrowdNavConfig) -> Trajectory:
    """The case run to its end with every agent straight to its goal."""
    world = World(config, case)
    crowd = NonCooperative()
    while world.active.any() and not world.timed_out:
        world.step(crowd.velocities(world, np.arange(world.n)))
    return world.trajectory()


@pytest.fixture(scope="module")
def two_agent_traj() -> Trajectory:
    # Offset so that the straight runs pass 1.4 m apart: both arrive, no collision.
    return _run(scenarios.passing(distance=4.0, offset=2.0), CrowdNavConfig(num_agents=2))


@pytest.fixture(scope="module")
def one_agent_traj() -> Trajectory:
    return _run(Case([[0.0, 0.0]], [[1.0, 0.0]], [0.3], [1.0]), CrowdNavConfig(num_agents=1))


@pytest.fixture
def env() -> gym.Env:
    e = gym.make("CrowdNav-v0", num_agents=2, crowd="noncooperative")
    e.reset(seed=0)
    e.step(0)
    return e


# -- 1. physically impossible cases ------------------------------------------------


@pytest.mark.parametrize(
    "start",
    [
        [[0.0, 0.0], [0.1, 0.0]],  # overlapping: the audit's case, a collision at step 1
        [[0.0, 0.0], [0.0, 0.0]],  # identical
        [[0.0, 0.0], [5.0, 5.0], [5.0, 5.5]],  # agents 1 and 2, not 0
    ],
)
def test_overlapping_starts_are_refused(start: list[list[float]]) -> None:
    n = len(start)
    goal = [[9.0, float(i)] for i in range(n)]
    with pytest.raises(ValueError, match=r"'start'.*overlapping.*allowed: starts at least"):
        Case(start, goal, [0.3] * n, [1.0] * n)


def test_starts_in_contact_are_not_a_collision_and_stay_allowed() -> None:
    # Gap 0: the world counts a collision only for a negative gap.
    case = Case([[0.0, 0.0], [0.6, 0.0]], [[0.0, 5.0], [0.6, 5.0]], [0.3, 0.3], [1.0, 1.0])
    assert case.num_agents == 2


def test_goal_at_the_start_is_refused() -> None:
    # It would arrive at once with +1 and an extra time of nothing.
    with pytest.raises(ValueError, match=r"'goal'.*agent 1's goal \(2, 3\) is its start"):
        Case([[0.0, 0.0], [2.0, 3.0]], [[5.0, 0.0], [2.0, 3.0]], [0.3, 0.3], [1.0, 1.0])


def test_the_static_crowd_still_runs_with_its_goals_away_from_its_starts() -> None:
    # The one code path with agents that never move keeps their goals: nothing it builds
    # has goal == start, so refusing that case leaves it working.
    env = CrowdNavEnv(num_agents=3, crowd="static")
    env.reset(seed=0)
    case = env.world.case
    assert np.all(np.hypot(*(case.goal - case.start).T) > 0)


@pytest.mark.parametrize(
    ("start", "goal", "obstacle", "match"),
    [
        ([0.0, 0.0], [5.0, 0.0], maps.box(0.0, 0.0, 1.0, 1.0), r"'start'.*agent 0's start"),
        ([0.0, 0.0], [5.0, 0.0], maps.segment((0.2, -1.0), (0.2, 1.0)), r"'start'.*overlaps"),
        ([0.0, 0.0], [5.0, 0.0], maps.box(5.0, 0.0, 1.0, 1.0), r"'goal'.*inside solid"),
    ],
)
def test_agents_on_or_bound_into_an_obstacle_are_refused(start, goal, obstacle, match) -> None:
    with pytest.raises(ValueError, match=match):
        Case([start], [goal], [0.3], [1.0], obstacles=(obstacle,))


def test_config_obstacles_are_checked_against_the_case_when_the_world_is_built() -> None:
    # The world adds config.obstacles to the case's own, as a new Case: checked again.
    case = Case([[0.0, 0.0]], [[5.0, 0.0]], [0.3], [1.0])
    env = CrowdNavEnv(num_agents=1, case=case, obstacles=(maps.box(5.0, 0.0, 1.0, 1.0),))
    with pytest.raises(ValueError, match=r"'goal'.*config.obstacles"):
        env.reset(seed=0)


def test_random_cases_keep_clear_of_config_obstacles() -> None:
    # A 4 m box in the middle of the 10 m area: draws on it are redrawn, not refused.
    box = maps.box(0.0, 0.0, 4.0, 4.0)
    config = CrowdNavConfig(num_agents=3, obstacles=(box,))
    rng = np.random.default_rng(0)
    for _ in range(20):
        case = scenarios.case_from_config(rng, config)
        assert np.all(maps.clearance(case.start, (box,)) >= case.radius)
        assert not maps.inside_solid(case.goal, (box,)).any()


def test_a_circle_too_small_for_its_agents_names_num_agents_and_the_radius() -> None:
    with pytest.raises(ValueError, match=r"num_agents=200.*radius_m=4 m.*num_agents <= 41"):
        scenarios.circle(200)
    env = gym.make("CrowdNav-v0", scenario="circle", num_agents=200)
    with pytest.raises(ValueError, match=r"num_agents=200.*circle_radius"):
        env.reset(seed=0)
    # The bound is exact: 41 agents of 0.3 m fit on 4 m, 42 do not.
    assert scenarios.circle(41).num_agents == 41
    with pytest.raises(ValueError, match="num_agents=42"):
        scenarios.circle(42)
    assert scenarios.circle(200, radius_m=19.2).num_agents == 200


def test_jitter_that_always_puts_circle_starts_in_contact_is_refused() -> None:
    # 41 agents of 0.3 m touch on a 4 m circle: any jitter brings some pair into contact.
    with pytest.raises(
        ValueError,
        match=r"circle: noise=0.01 m .* each of 100 .*allowed: .*\(scenario_noise\), a larger "
        r"radius_m \(circle_radius\)",
    ):
        scenarios.circle(41, noise=0.01, rng=np.random.default_rng(0))


@pytest.mark.parametrize(
    ("scenario", "num_agents", "noise", "radius"),
    [
        ("overtaking", 2, 0.5, 4.0),
        ("passing", 2, 1.0, 1.0),
        ("crossing", 2, 1.0, 1.0),
        ("swap", 6, 0.5, 4.0),
        ("circle", 12, 0.5, 3.0),
    ],
)
def test_jittered_canonical_starts_are_redrawn_not_refused(
    scenario, num_agents, noise, radius
) -> None:
    # Such noise brings two starts into contact on some draws (6 of 200 seeds of
    # "overtaking" at 0.5 m had raised at reset); every seed now resets, and where the
    # first draw is clear, it is taken: those seeds' cases are unchanged.
    cfg = CrowdNavConfig(
        scenario=scenario, num_agents=num_agents, scenario_noise=noise, circle_radius=radius
    )
    env = gym.make("CrowdNav-v0", config=cfg)
    base = scenarios.case_from_config(None, cfg.replace(scenario_noise=0.0))
    kept = redrawn = 0
    for seed in range(200):
        env.reset(seed=seed)  # a Case refuses starts in contact
        case = scenarios.case_from_config(np.random.default_rng(seed), cfg)
        first = base.start + np.random.default_rng(seed).normal(0.0, noise, base.start.shape)
        if scenarios.overlapping_pair(first, base.radius) is None:
            assert np.array_equal(case.start, first)
            kept += 1
        else:
            assert scenarios.overlapping_pair(case.start, base.radius) is None
            redrawn += 1
    assert kept > 0 and redrawn > 0


def test_swap_columns_that_overlap_are_refused() -> None:
    with pytest.raises(ValueError, match=r"swap: distance=8 m and spacing=0.3 m"):
        scenarios.swap(4, spacing=0.3)
    with pytest.raises(ValueError, match=r"swap: distance=0.4 m"):
        scenarios.swap(2, distance=0.4)


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: scenarios.circle(2.5), "num_agents 2.5"),
        (lambda: scenarios.circle(4, radius_m=float("nan")), "radius_m nan"),
        (lambda: scenarios.swap(0), "num_agents 0"),
    ],
)
def test_scenario_builders_check_their_sizes(build, match) -> None:
    with pytest.raises(ValueError, match=match):
        build()


def _digest(cases: list[Case]) -> str:
    h = hashlib.sha256()
    for c in cases:
        for a in (c.start, c.goal, c.radius, c.v_pref):
            h.update(a.tobytes())
        h.update(c.name.encode())
    return h.hexdigest()


@pytest.mark.parametrize(
    ("args", "digest"),
    [
        # Taken with the code before these checks (commit da8e3ca): the checks refuse
        # nothing the generators make, and draw no extra random number.
        ((50, 2, 4039), "9abbed745946a3a5e99e5a162757571e6a3be35602564ac1e044c16104538bac"),
        ((50, 4, 4041), "367136604e02630a2e7080070084ac92c15e2238fed02dca725b654abc0e3ddd"),
    ],
)
def test_random_test_sets_are_unchanged_bit_for_bit(args, digest) -> None:
    assert _digest(scenarios.test_set(*args)) == digest


# -- 2. metrics fed the wrong thing -------------------------------------------------


def _same_summary(a: dict, b: dict) -> bool:
    """Equal, NaN equal to NaN."""
    assert a.keys() == b.keys()
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, dict):
            for kind in x:
                assert np.allclose(x[kind], y[kind], equal_nan=True, rtol=0, atol=0)
        elif isinstance(x, float) and math.isnan(x):
            assert math.isnan(y)
        else:
            assert x == y, k
    return True


def test_summarize_takes_evaluates_own_case_dicts(two_agent_traj: Trajectory) -> None:
    # evaluate() returns its cases as dataclasses.asdict(CaseMetrics); summarising them
    # again (or after a JSON round trip of a saved evaluation) gives the same figures.
    per_case = [metrics.case_metrics(two_agent_traj)] * 3
    direct = metrics.summarize(per_case)
    as_dicts = [asdict(m) for m in per_case]
    assert _same_summary(metrics.summarize(as_dicts), direct)
    assert _same_summary(metrics.summarize(json.loads(json.dumps(as_dicts))), direct)
    assert _same_summary(metrics.summarize(iter(per_case)), direct)  # any iterable


def test_summarize_says_what_it_needs(two_agent_traj: Trajectory) -> None:
    m = metrics.case_metrics(two_agent_traj)
    whole = {"policy": "orca", "summary": {}, "cases": [asdict(m)]}
    with pytest.raises(TypeError, match=r"evaluate\(\)'s whole result: pass its \['cases'\]"):
        metrics.summarize(whole)
    with pytest.raises(TypeError, match=r"cases is CaseMetrics.*allowed: a list"):
        metrics.summarize(m)
    with pytest.raises(TypeError, match=r"cases\[1\]: got int 5; allowed: CaseMetrics"):
        metrics.summarize([m, 5])
    with pytest.raises(ValueError, match=r"cases\[0\]: a dict with missing fields \['collision'"):
        metrics.summarize([{"success": True}])
    bad = {**asdict(m), "left_violations": {}}
    with pytest.raises(ValueError, match=r"left_violations \{\}; allowed: a dict of counts"):
        metrics.summarize([bad])


@pytest.mark.parametrize(
    "fn",
    [
        metrics.case_metrics,
        metrics.extra_time,
        metrics.min_separation,
        metrics.passing_side,
        lambda t: metrics.norm_violation_times(t, "right"),
    ],
)
def test_metrics_refuse_what_is_not_a_trajectory(fn, env: gym.Env) -> None:
    with pytest.raises(TypeError, match=r"traj is NoneType None; allowed: a crowdnav_gym"):
        fn(None)
    with pytest.raises(TypeError, match=r"got an env: .*env\.unwrapped\.trajectory\(\)"):
        fn(env)
    with pytest.raises(TypeError, match=r"call it: env\.unwrapped\.trajectory\(\)"):
        fn(env.unwrapped.trajectory)


def test_metrics_name_the_world_and_rollout_mistakes(env: gym.Env) -> None:
    world = env.unwrapped.world
    with pytest.raises(TypeError, match=r"got the world: pass world\.trajectory\(\)"):
        metrics.case_metrics(world)
    with pytest.raises(TypeError, match=r"call it: world\.trajectory\(\)"):
        metrics.case_metrics(world.trajectory)


def test_passing_side_needs_two_agents(one_agent_traj: Trajectory) -> None:
    with pytest.raises(ValueError, match=r"trajectory of 1 agent; allowed: at least 2 agents"):
        metrics.passing_side(one_agent_traj)


def test_norm_violation_times_checks_the_norm_first(two_agent_traj: Trajectory) -> None:
    # Named by the function, before any step is judged (norms.violations named it too,
    # but only from inside the loop over steps).
    with pytest.raises(ValueError, match=r"norm_violation_times: norm 'none'; allowed: 'left'"):
        metrics.norm_violation_times(two_agent_traj, "none")


# -- 3. drawing ---------------------------------------------------------------------


def test_plot_trajectory_refuses_a_folder_and_writes_nothing_beside_it(
    two_agent_traj: Trajectory, tmp_path: Path
) -> None:
    folder = tmp_path / "out"
    folder.mkdir()
    with pytest.raises(ValueError, match=r"path '.*out' is a folder; allowed: a file path"):
        plot_trajectory(two_agent_traj, folder)
    with pytest.raises(ValueError, match=r"is a folder"):
        plot_trajectory(two_agent_traj, str(folder))
    # savefig would add ".png" to this suffix-less path: that is a folder too.
    (tmp_path / "run.png").mkdir()
    with pytest.raises(ValueError, match=r"would be saved as .*run\.png', a folder"):
        plot_trajectory(two_agent_traj, tmp_path / "run")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "run.png"]


def test_plot_trajectory_refuses_an_empty_path(
    two_agent_traj: Trajectory, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match=r"path ''; allowed: a file path"):
        plot_trajectory(two_agent_traj, "")
    assert not (tmp_path / ".png").exists()


def test_plot_trajectory_names_a_missing_or_non_folder_parent(
    two_agent_traj: Trajectory, tmp_path: Path
) -> None:
    with pytest.raises(ValueError, match=r"its folder '.*nope' does not exist"):
        plot_trajectory(two_agent_traj, tmp_path / "nope" / "x.png")
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match=r"its folder '.*file' is a file, not a folder"):
        plot_trajectory(two_agent_traj, tmp_path / "file" / "x.png")


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"path": 5}, TypeError, r"path is int 5; allowed: None, a file path"),
        ({"label_every": float("nan")}, ValueError, r"label_every nan; allowed: a finite"),
        ({"label_every": float("inf")}, ValueError, r"label_every inf; allowed: a finite"),
        ({"label_every": 0}, ValueError, r"label_every 0; allowed: a finite number > 0"),
        ({"label_every": "2"}, TypeError, r"label_every '2'; allowed: a finite number"),
        ({"ax": 5}, TypeError, r"ax is int 5; allowed: a matplotlib Axes"),
    ],
)
def test_plot_trajectory_names_bad_arguments(
    two_agent_traj: Trajectory, kwargs: dict, error: type, match: str
) -> None:
    with pytest.raises(error, match=match):
        plot_trajectory(two_agent_traj, **kwargs)


def test_plot_trajectory_asks_for_the_call_of_the_method(env: gym.Env) -> None:
    with pytest.raises(TypeError, match=r"call it: env\.unwrapped\.trajectory\(\)"):
        plot_trajectory(env.unwrapped.trajectory)


def test_plot_trajectory_still_saves_where_it_did(
    two_agent_traj: Trajectory, tmp_path: Path
) -> None:
    plot_trajectory(two_agent_traj, tmp_path / "a.png")
    plot_trajectory(two_agent_traj, str(tmp_path / "b"))  # savefig adds ".png", as before
    buf = io.BytesIO()
    plot_trajectory(two_agent_traj, buf)  # a file object is passed on
    assert (tmp_path / "a.png").stat().st_size > 0 and (tmp_path / "b.png").exists()
    assert buf.getvalue()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("size", [0, -5, float("nan"), float("inf"), "480", True])
def test_frame_renderer_checks_its_size(size: object) -> None:
    with pytest.raises(ValueError, match=r"FrameRenderer: size_px .*allowed: a number of pixels"):
        FrameRenderer(size)


def test_frame_renderer_draws_a_world_only(env: gym.Env) -> None:
    with pytest.raises(TypeError, match=r"world is OrderEnforcing.*pass env\.unwrapped\.world"):
        FrameRenderer(32).draw(env)
    assert FrameRenderer(32).draw(env.unwrapped.world).shape == (32, 32, 3)


def test_draw_obstacles_checks_its_arguments() -> None:
    ax = Figure().add_subplot(1, 1, 1)
    with pytest.raises(TypeError, match=r"draw_obstacles: ax is int 5"):
        draw_obstacles(5, ())
    with pytest.raises(TypeError, match=r"polygons is NoneType None; allowed: a sequence"):
        draw_obstacles(ax, None)
    with pytest.raises(ValueError, match=r"polygons\[1\] \[\(0, 0\)\]; allowed: >= 2"):
        draw_obstacles(ax, [maps.box(0, 0, 1, 1), [(0, 0)]])
    with pytest.raises(ValueError, match=r"polygons\[0\] contains NaN"):
        draw_obstacles(ax, [[(0, 0), (float("nan"), 1)]])
    draw_obstacles(ax, [maps.box(0, 0, 1, 1), maps.segment((2, 0), (2, 1))])
    assert len(ax.patches) == 1 and len(ax.lines) == 1


def test_map_scenarios_draw_their_agents_clear_of_config_obstacles() -> None:
    """A map scenario with extra obstacles redraws agents that would start on one or be
    bound into one; before, the case refused them at reset on some seeds."""
    import gymnasium as gym

    from crowdnav_gym.maps import box, clearance, inside_solid

    extra = (box(0.0, 2.0, 3.0, 3.0),)
    env = gym.make("CrowdNav-v0", num_agents=4, scenario="doorway", obstacles=extra)
    for seed in range(40):
        env.reset(seed=seed)
        case = env.unwrapped.world.case
        assert np.all(clearance(case.start, extra) >= case.radius)
        assert not inside_solid(case.goal, extra).any()


def test_a_test_set_names_the_case_that_config_obstacles_would_block() -> None:
    """Refused when the set is drawn, not by the world part way through an evaluation."""
    from crowdnav_gym.maps import box
    from crowdnav_gym.scenarios import test_set

    lopsided = CrowdNavConfig(num_agents=2, obstacles=(box(0.0, 3.0, 4.0, 2.0),))
    with pytest.raises(ValueError, match=r"test_set: .*config\.obstacles\[0\].*not reflected"):
        test_set(40, 2, 4039, lopsided)
    # An obstacle symmetric about the x-axis suits a balanced set.
    level = CrowdNavConfig(num_agents=2, obstacles=(box(0.0, 0.0, 0.6, 0.6),))
    cases = test_set(40, 2, 4039, level)
    assert len(cases) == 80


class _Crowd:
    """A custom crowd returning whatever it is given."""

    name = "mine"

    def __init__(self, out):
        self.out = out

    def velocities(self, world, agents):
        return self.out(len(agents))


@pytest.mark.parametrize(
    "out, got",
    [
        (lambda k: np.array([[0.5, 0.0]]), r"shape \(1, 2\)"),  # was broadcast to everyone
        (lambda k: np.zeros((k, 3)), r"shape \(3, 3\)"),  # was a bare numpy shape mismatch
        (lambda k: None, "NoneType"),  # was "contains NaN or inf"
        (lambda k: np.full((k, 2), np.nan), "non-finite values"),
    ],
)
def test_a_custom_crowds_velocities_are_checked_by_name(out, got):
    env = gym.make("CrowdNav-v0", num_agents=4, crowd=_Crowd(out))
    env.reset(seed=0)
    with pytest.raises(
        ValueError, match=rf"crowd 'mine': velocities\(world, agents\) returned {got}"
    ):
        env.step(0)
    env = gym.make("CrowdNav-v0", num_agents=4, crowd=_Crowd(lambda k: np.zeros((k, 2))))
    env.reset(seed=0)
    env.step(0)  # the right shape drives the crowd


def test_obstacles_given_in_the_name_field_are_refused_with_the_keyword_to_use():
    wall = ((3.0, -0.5), (3.0, 0.5))
    with pytest.raises(TypeError, match=r"field 'name': got tuple.*obstacles=\.\.\."):
        Case([[0.0, 0.0]], [[6.0, 0.0]], [0.3], [1.0], (wall,))
    assert Case([[0.0, 0.0]], [[6.0, 0.0]], [0.3], [1.0], "mine").name == "mine"
