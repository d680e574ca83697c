"""Differential tests: our numpy ORCA against the RVO2 reference binding ``pyrvo``.

pyrvo computes in float32, we in float64. Scenes are therefore built from
float32-representable numbers, so both start from exactly the same inputs. Away from
the infeasible fallback, the two agree to rounding (about 1e-6 m/s).

A few feasible programs are ill-conditioned -- a half-plane all but tangent to the
max-speed disc, or two nearly opposite half-planes leaving a sliver -- and there float32
rounding of the half-planes alone moves the answer by more than 1e-5. The test measures
that sensitivity (the spread of our answers over the half-planes jittered by float32
rounding) and accepts those agents within ten times it.

In the fallback (RVO2's linearProgram3) they can disagree by more, for two reasons,
both of pyrvo's float32 arithmetic: (1) when two nearly opposite agent half-planes bind
alone, the best velocity is nearly a whole segment, the fallback's objective (the
largest violation) varies along it by less than float32 rounding of the far-away
points RVO2 builds there, and the two programs may stop at different ends; pyrvo then
sometimes even returns a velocity above the max speed; (2) when the obstacle
half-planes alone meet in a single point (the cone of an obstacle corner has its apex
at velocity 0), float32 may call them infeasible, and RVO2 then returns a velocity that
breaks an obstacle half-plane. So for fallback agents the test checks instead that our
velocity keeps the obstacle half-planes and the max speed, and is at least as good as
pyrvo's by the fallback's own criterion, and that most agree to 1e-5 anyway.
"""

from __future__ import annotations

import numpy as np
import pytest

from crowdnav_gym import scenarios
from crowdnav_gym.orca import (
    ORCAParams,
    ORCASimulator,
    _agent_lines,
    _complex,
    _rvo2_simulator,
    orca_velocities,
    process_obstacles,
    rvo2_velocities,
)
from crowdnav_gym.orca_lp import solve
from crowdnav_gym.orca_obstacles import obstacle_lines, obstacle_neighbors

pyrvo = pytest.importorskip("pyrvo")

DT = 0.1
TOL = 1e-5  # m/s


def f32(a: object) -> np.ndarray:
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def make_scene(rng: np.random.Generator, n: int, with_obstacles: bool) -> dict:
    """Agents (and boxes, a wall, maybe an L-shaped block) in a square sized to the
    crowd. Agents never start inside an obstacle; about 5 % start overlapping another
    agent, to cover RVO2's collision branch."""
    side = float(np.sqrt(n) * rng.uniform(1.2, 2.5) + 2.0)
    polys = []
    if with_obstacles:
        for _ in range(rng.integers(1, 4)):
            c = rng.uniform(-side / 2, side / 2, 2)
            w, h = rng.uniform(0.2, 1.2, 2)
            polys.append(
                f32(
                    [
                        [c[0] - w, c[1] - h],
                        [c[0] + w, c[1] - h],
                        [c[0] + w, c[1] + h],
                        [c[0] - w, c[1] + h],
                    ]
                )
            )
        if rng.random() < 0.5:
            a = rng.uniform(-side / 2, side / 2, 2)
            polys.append(f32([a, a + rng.normal(0.0, 1.5, 2)]))
        if rng.random() < 0.3:
            c = rng.uniform(-side / 2, side / 2, 2)
            ell = [[0, 0], [2, 0], [2, 0.6], [0.6, 0.6], [0.6, 2], [0, 2]]
            polys.append(f32(c + np.array(ell)))
    radius = f32(rng.uniform(0.2, 0.5, n))
    pos = np.zeros((n, 2))
    boxes = [(p.min(0), p.max(0)) for p in polys if len(p) > 2]
    walls = [p for p in polys if len(p) == 2]
    for i in range(n):
        overlap = i > 0 and rng.random() < 0.05
        for _ in range(200):
            if overlap:  # next to an earlier agent, overlapping it by up to 30 %
                j = rng.integers(i)
                ang = rng.uniform(0.0, 2.0 * np.pi)
                d = (radius[i] + radius[j]) * rng.uniform(0.7, 1.0)
                p = pos[j] + d * np.array([np.cos(ang), np.sin(ang)])
                ok = True
            else:
                p = rng.uniform(-side / 2, side / 2, 2)
                ok = np.all(np.hypot(*(pos[:i] - p).T) > radius[:i] + radius[i] + 0.02)
            for lo, hi in boxes:
                ok &= not np.all((p > lo - radius[i]) & (p < hi + radius[i]))
            for a, b in walls:
                t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
                ok &= np.hypot(*(p - a - t * (b - a))) > radius[i] + 0.02
            if ok:
                break
        pos[i] = p
    return dict(
        pos=f32(pos),
        vel=f32(rng.normal(0.0, 0.5, (n, 2))),
        radius=radius,
        pref_vel=f32(rng.normal(0.0, 1.0, (n, 2))),
        max_speed=f32(rng.uniform(0.5, 1.8, n)),
        dt=DT,
        obstacles=polys or None,
    )


def lines_of(scene: dict) -> tuple[np.ndarray, np.ndarray, int]:
    """Our ORCA lines of every agent (obstacle lines first) as P, D (n, m) complex."""
    pc, vc = _complex(scene["pos"]), _complex(scene["vel"])
    P, D, _, _ = _agent_lines(pc, vc, scene["radius"], ORCAParams(), DT, None)
    if scene["obstacles"] is None:
        return P, D, 0
    obs = process_obstacles(scene["obstacles"])
    Po, Do, _ = obstacle_lines(obs, pc, vc, scene["radius"], scene["max_speed"], 5.0)
    return np.concatenate([Po, P], 1), np.concatenate([Do, D], 1), Po.shape[1]


def worst_violation(P: np.ndarray, D: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Largest violation (m/s) of the lines P, D (k, m) by velocities v (k, 2)."""
    if P.shape[1] == 0:
        return np.full(len(v), -np.inf)
    z = v[:, 0] + 1j * v[:, 1]
    return (D.conj() * (P - z[:, None])).imag.max(axis=1)


def float32_sensitivity(
    P: np.ndarray,
    D: np.ndarray,
    n_obst: int,
    pref: np.ndarray,
    vmax: np.ndarray,
    ours: np.ndarray,
) -> np.ndarray:
    """How far (m/s) our answers move when the lines are jittered at float32 rounding
    level (relative 1e-7): the best agreement float32 arithmetic allows."""
    rng = np.random.default_rng(0)
    opt = pref[:, 0] + 1j * pref[:, 1]
    z = ours[:, 0] + 1j * ours[:, 1]
    spread = np.zeros(len(z))
    for _ in range(16):
        scale = 1e-7 * (1.0 + np.abs(P))
        Pj = P + scale * (rng.normal(size=P.shape) + 1j * rng.normal(size=P.shape))
        Dj = D * np.exp(1j * rng.normal(0.0, 1e-7, D.shape))
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            v, _, _ = solve(Pj, Dj, n_obst, opt, vmax)
        spread = np.maximum(spread, np.abs(v - z))
    return spread


def compare_one_step(seed: int, scenes: int, with_obstacles: bool) -> dict:
    rng = np.random.default_rng(seed)
    agents = fallback = agree = ill = 0
    worst_feasible = worst_fallback = 0.0
    for _ in range(scenes):
        scene = make_scene(rng, int(rng.integers(2, 51)), with_obstacles)
        ours, info = orca_velocities(**scene)
        theirs = rvo2_velocities(**scene)
        err = np.hypot(*(ours - theirs).T)
        fb = info.fallback
        agents += len(err)
        off = ~fb & (err > TOL)
        if off.any():
            # Ill-conditioned programs: within ten times what float32 rounding allows.
            P, D, n_obst = lines_of(scene)
            spread = float32_sensitivity(
                P[off], D[off], n_obst, scene["pref_vel"][off], scene["max_speed"][off], ours[off]
            )
            assert (err[off] <= TOL + 10.0 * spread).all(), (err[off], spread)
            ill += int(off.sum())
        well = ~fb & ~off
        if well.any():
            worst_feasible = max(worst_feasible, float(err[well].max()))
        if not fb.any():
            continue
        fallback += int(fb.sum())
        agree += int((err[fb] <= TOL).sum())
        worst_fallback = max(worst_fallback, float(err[fb].max()))
        # The fallback's own criterion on our lines.
        P, D, n_obst = lines_of(scene)
        P, D = P[fb], D[fb]
        vmax = scene["max_speed"][fb]
        ours_o = worst_violation(P[:, :n_obst], D[:, :n_obst], ours[fb])
        assert (ours_o <= 1e-7).all(), "our fallback broke an obstacle half-plane"
        assert (np.hypot(*ours[fb].T) <= vmax + 1e-9).all()
        fair = (np.hypot(*theirs[fb].T) <= vmax + 1e-5) & (
            worst_violation(P[:, :n_obst], D[:, :n_obst], theirs[fb]) <= 1e-5
        )
        ours_a = worst_violation(P[:, n_obst:], D[:, n_obst:], ours[fb])
        theirs_a = worst_violation(P[:, n_obst:], D[:, n_obst:], theirs[fb])
        assert (ours_a[fair] <= theirs_a[fair] + 1e-4).all()
    return dict(
        agents=agents,
        fallback=fallback,
        agree=agree,
        ill=ill,
        worst_feasible=worst_feasible,
        worst_fallback=worst_fallback,
    )


@pytest.mark.parametrize("with_obstacles", [False, True])
def test_one_step_matches_rvo2(with_obstacles: bool) -> None:
    """500 random scenes of 2 to 50 agents each way, 1,000 in all."""
    s = compare_one_step(11 + with_obstacles, 500, with_obstacles)
    print(
        f"\nobstacles={with_obstacles}: {s['agents']} agents, fallback "
        f"{s['fallback'] / s['agents']:.1%}, max error {s['worst_feasible']:.1e} m/s outside "
        f"the fallback, {s['worst_fallback']:.1e} inside ({s['agree'] / s['fallback']:.1%} "
        f"of fallback agents within 1e-5); {s['ill']} ill-conditioned feasible agents"
    )
    assert s["worst_feasible"] <= TOL
    assert s["ill"] <= 1e-3 * s["agents"]
    assert s["fallback"] > 0.05 * s["agents"]  # the fallback is well exercised
    assert s["agree"] >= 0.95 * s["fallback"]


@pytest.mark.slow
@pytest.mark.parametrize("with_obstacles", [False, True])
def test_one_step_matches_rvo2_more_scenes(with_obstacles: bool) -> None:
    s = compare_one_step(1000 + with_obstacles, 1500, with_obstacles)
    assert s["worst_feasible"] <= TOL
    assert s["ill"] <= 1e-3 * s["agents"]
    assert s["agree"] >= 0.95 * s["fallback"]


def test_lines_match_rvo2() -> None:
    """Agent and obstacle half-planes, in RVO2's order for the obstacles and matched by
    neighbour for the agents, are the same lines."""
    rng = np.random.default_rng(5)
    compared = 0
    for _ in range(60):
        scene = make_scene(rng, int(rng.integers(2, 30)), True)
        sim = _rvo2_simulator(
            *(scene[k] for k in ("pos", "vel", "radius", "pref_vel", "max_speed", "dt")),
            None,
            scene["obstacles"],
        )
        sim.do_step()
        pc, vc = _complex(scene["pos"]), _complex(scene["vel"])
        obs = process_obstacles(scene["obstacles"])
        Po, Do, vo = obstacle_lines(obs, pc, vc, scene["radius"], scene["max_speed"], 5.0)
        Pa, Da, va, nbr = _agent_lines(pc, vc, scene["radius"], ORCAParams(), DT, None)
        for i in range(len(pc)):
            ours_o = [
                (d, (d.conjugate() * p).imag)
                for p, d in zip(Po[i][vo[i]], Do[i][vo[i]], strict=True)
            ]
            ours_a = {
                int(j): (d, (d.conjugate() * p).imag)
                for j, p, d, ok in zip(nbr[i], Pa[i], Da[i], va[i], strict=True)
                if ok
            }
            theirs = [sim.get_agent_orca_line(i, k) for k in range(sim.get_agent_num_orca_lines(i))]
            n_o = len(ours_o)
            assert len(theirs) == n_o + len(ours_a)
            order = [sim.get_agent_agent_neighbor(i, k) for k in range(len(ours_a))]
            want = ours_o + [ours_a[j] for j in order]
            for (d, p), (wd, wb) in zip(theirs, want, strict=True):
                d = complex(*d)
                assert abs(d - wd) < 1e-5
                assert abs((d.conjugate() * complex(*p)).imag - wb) < 1e-5
                compared += 1
    assert compared > 1000


def test_obstacle_processing_matches_rvo2() -> None:
    """Split vertices of the partition and the order of each agent's obstacle
    neighbours (ties included) are RVO2's."""
    rng = np.random.default_rng(6)
    splits = 0
    for _ in range(150):
        scene = make_scene(rng, int(rng.integers(2, 30)), True)
        obs = process_obstacles(scene["obstacles"])
        splits += obs.num_edges > sum(len(p) for p in scene["obstacles"])
        sim = _rvo2_simulator(
            *(scene[k] for k in ("pos", "vel", "radius", "pref_vel", "max_speed", "dt")),
            None,
            scene["obstacles"],
        )
        sim.do_step()
        nv = sim.get_num_obstacle_vertices()
        assert nv == obs.num_edges
        pts = np.array([sim.get_obstacle_vertex(v).to_tuple() for v in range(nv)])
        np.testing.assert_allclose(pts, obs.point, atol=1e-5)
        assert [sim.get_next_obstacle_vertex(v) for v in range(nv)] == obs.next.tolist()
        ours = obstacle_neighbors(
            obs, _complex(scene["pos"]), scene["radius"], scene["max_speed"], 5.0
        )
        for i, row in enumerate(ours):
            n = sim.get_agent_num_obstacle_neighbors(i)
            assert [sim.get_agent_obstacle_neighbor(i, k) for k in range(n)] == row
    assert splits > 20  # the partition did cut edges


# --- whole trajectories -------------------------------------------------------------


def toward(pos: np.ndarray, goal: np.ndarray) -> np.ndarray:
    d = goal - pos
    dist = np.hypot(d[:, 0], d[:, 1])
    return d * (np.minimum(1.0, dist / DT) / np.maximum(dist, 1e-12))[:, None]


def trajectories(start, goal, radius, steps, obstacles=None) -> tuple[np.ndarray, np.ndarray]:
    """Positions (steps, n, 2) of our simulator and of pyrvo, each running freely."""
    start = f32(start)
    n = len(start)
    ours = ORCASimulator(start, radius, 1.0, DT, obstacles=obstacles)
    sim = pyrvo.RVOSimulator(DT, 10.0, 10, 5.0, 5.0, float(radius), 1.0)
    for p in start:
        sim.add_agent((float(p[0]), float(p[1])))
    for poly in obstacles or ():
        sim.add_obstacle([(float(x), float(y)) for x, y in poly])
    sim.process_obstacles()
    a, b = [], []
    for _ in range(steps):
        ours.set_pref_velocities(toward(ours.pos, goal))
        ours.step()
        theirs = np.array([sim.get_agent_position(i).to_tuple() for i in range(n)])
        pref = toward(theirs, goal)
        for i in range(n):
            sim.set_agent_pref_velocity(i, (float(pref[i, 0]), float(pref[i, 1])))
        sim.do_step()
        a.append(ours.pos.copy())
        b.append([sim.get_agent_position(i).to_tuple() for i in range(n)])
    return np.array(a), np.array(b)


def test_head_on_swap_trajectory_matches_rvo2() -> None:
    case = scenarios.passing(offset=0.05)
    ours, theirs = trajectories(case.start, case.goal, 0.3, 150)
    assert np.abs(ours - theirs).max() < 1e-5
    np.testing.assert_allclose(ours[-1], case.goal, atol=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noisy_circle_trajectory_matches_rvo2(seed: int) -> None:
    # About 100 fallbacks happen on the way; the paths still stay within 0.1 mm.
    case = scenarios.circle(10, radius_m=4.0, noise=0.1, rng=np.random.default_rng(seed))
    ours, theirs = trajectories(case.start, case.goal, 0.3, 200)
    assert np.abs(ours - theirs).max() < 2e-4
    np.testing.assert_allclose(ours[-1], case.goal, atol=1e-6)


@pytest.mark.parametrize("y", [0.05, 0.6])
def test_box_trajectory_matches_rvo2(y: float) -> None:
    # 0.6 m off the axis the agent swerves round the corner; at 0.05 m it stops.
    box = [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]
    start, goal = np.array([[-4.0, y]]), np.array([[4.0, y]])
    ours, theirs = trajectories(start, goal, 0.3, 200, obstacles=[box])
    assert np.abs(ours - theirs).max() < 1e-5


def test_rvo2_backend_crowd_matches_numpy_backend() -> None:
    from crowdnav_gym.config import CrowdNavConfig
    from crowdnav_gym.orca import ORCACrowd
    from crowdnav_gym.world import World

    case = scenarios.circle(6, radius_m=3.0, noise=0.1, rng=np.random.default_rng(3))
    for visible in (True, False):
        worlds = [
            World(CrowdNavConfig(num_agents=6, robot_visible=visible), case) for _ in range(2)
        ]
        crowds = [ORCACrowd(backend="numpy"), ORCACrowd(backend="rvo2")]
        for w, c in zip(worlds, crowds, strict=True):
            c.reset(w, np.random.default_rng(0))
        for _ in range(40):
            v = [c.velocities(w, np.arange(6)) for w, c in zip(worlds, crowds, strict=True)]
            assert np.abs(v[0] - v[1]).max() < 1e-4
            for w in worlds:
                w.step(v[0])  # keep both worlds on the same path
