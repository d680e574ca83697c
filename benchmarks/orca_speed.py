"""Speed of one full ORCA step: ours (numpy, all agents at once) vs RVO2 (pyrvo).

A step is what a simulation loop does each tick: set every agent's preferred velocity
(toward its goal), compute the new velocities, advance the positions, and have the new
positions and velocities at hand (for pyrvo: read them back through the binding). Both simulators
run the same scene from the same start: by default agents on a noisy circle swapping
to the antipodes, the circle sized so the crowd gets dense in the middle (about 1.6 m
of circumference per agent); ``--scene square``: random starts and goals in a square
of 4 m² per agent. The two are stepped in turn (so both see the same load on a
shared machine) and each step is timed alone; the table shows the median over all
steps of all repetitions, in microseconds, our median divided by pyrvo's, and the share
of agent-steps that went through ORCA's infeasible fallback.

    python benchmarks/orca_speed.py [--steps 200] [--reps 3] [--sizes 4 10 50 200]
                                    [--scene circle|square]
"""

from __future__ import annotations

import argparse
import gc
import math
import time

import numpy as np

from agents.cli import HelpFormatter, description, integer
from crowdnav_gym.orca import ORCAParams, ORCASimulator

RADIUS = 0.3  # m
SPEED = 1.0  # m/s
DT = 0.1  # s


def circle_scene(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Starts and goals (n, 2) in m: a noisy circle, each agent bound for its antipode."""
    radius = max(2.0, n * 1.6 / (2.0 * math.pi))
    angle = 2.0 * math.pi * np.arange(n) / n
    start = radius * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    start += rng.normal(0.0, 0.1, size=start.shape)
    return start, -start


def square_scene(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Starts and goals (n, 2) in m drawn in a square of 4 m² per agent, at least 0.8 m
    apart (two radii plus 0.2 m)."""
    side = 2.0 * math.sqrt(n)

    def spread() -> np.ndarray:
        pts = np.zeros((n, 2))
        for i in range(n):
            for _ in range(1000):
                p = rng.uniform(-side / 2, side / 2, 2)
                if i == 0 or np.hypot(*(pts[:i] - p).T).min() >= 2 * RADIUS + 0.2:
                    break
            pts[i] = p
        return pts

    return spread(), spread()


SCENES = {"circle": circle_scene, "square": square_scene}


def preferred(pos: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Toward the goal at SPEED, slowing so as to stop on it (m/s)."""
    d = goal - pos
    dist = np.hypot(d[:, 0], d[:, 1])
    return d * (np.minimum(SPEED, dist / DT) / np.maximum(dist, 1e-12))[:, None]


class Ours:
    def __init__(self, start: np.ndarray, goal: np.ndarray) -> None:
        self.sim = ORCASimulator(start, RADIUS, SPEED, DT, ORCAParams())
        self.goal = goal
        self.fallback = 0

    def step(self) -> None:
        sim = self.sim
        sim.set_pref_velocities(preferred(sim.pos, self.goal))
        self.fallback += int(sim.step().fallback.sum())


class PyRVO:
    def __init__(self, start: np.ndarray, goal: np.ndarray) -> None:
        import pyrvo

        p = ORCAParams()
        self.sim = pyrvo.RVOSimulator(
            DT,
            p.neighbor_dist,
            p.max_neighbors,
            p.time_horizon,
            p.time_horizon_obst,
            RADIUS,
            SPEED,
        )
        for x, y in start:
            self.sim.add_agent((float(x), float(y)))
        self.n = len(start)
        self.gx, self.gy = goal[:, 0].tolist(), goal[:, 1].tolist()

    def step(self) -> None:
        sim, gx, gy = self.sim, self.gx, self.gy
        for i in range(self.n):
            x, y = sim.get_agent_position(i).to_tuple()
            dx, dy = gx[i] - x, gy[i] - y
            dist = math.hypot(dx, dy)
            s = min(SPEED, dist / DT) / max(dist, 1e-12)
            sim.set_agent_pref_velocity(i, (dx * s, dy * s))
        sim.do_step()
        self.state = [
            (sim.get_agent_position(i).to_tuple(), sim.get_agent_velocity(i).to_tuple())
            for i in range(self.n)
        ]


def timed(runners: list, steps: int) -> list[list[float]]:
    """Step all runners in turn, ``steps`` times: time of each step of each runner (s).
    Interleaving exposes them to the same load on a shared machine."""
    times: list[list[float]] = [[] for _ in runners]
    for _ in range(steps):
        for r, t in zip(runners, times, strict=True):
            t0 = time.perf_counter()
            r.step()
            t.append(time.perf_counter() - t0)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=description(__doc__), formatter_class=HelpFormatter)
    ap.add_argument("--steps", type=integer(1, 10**7), default=200, help="ORCA steps per run")
    ap.add_argument(
        "--reps", type=integer(1, 10**5), default=3, help="runs per size, each a new scene"
    )
    ap.add_argument(
        "--sizes",
        type=integer(1, 10_000),
        nargs="+",
        default=[4, 10, 50, 200],
        help="agent counts to time",
    )
    ap.add_argument("--seed", type=integer(0, 2**31), default=0, help="seed of the scenes")
    ap.add_argument(
        "--scene",
        choices=sorted(SCENES),
        default="circle",
        help="circle: a noisy circle, each agent bound for its antipode; square: random "
        "starts and goals in a square of 4 m^2 per agent",
    )
    args = ap.parse_args()
    try:
        import pyrvo  # noqa: F401

        have_pyrvo = True
    except ImportError:
        have_pyrvo = False
        print("pyrvo not installed (pip install --no-deps pyrvo==0.4.3): ours only\n")

    rng = np.random.default_rng(args.seed)
    print(f"{'agents':>6} {'ours us':>9} {'pyrvo us':>9} {'ours/pyrvo':>10} {'fallback':>9}")
    for n in args.sizes:
        ours, theirs, fb = [], [], []
        for _ in range(args.reps):
            start, goal = SCENES[args.scene](n, rng)
            runners = [Ours(start, goal)] + ([PyRVO(start, goal)] if have_pyrvo else [])
            gc.collect()
            times = timed(runners, args.steps)
            ours += times[0]
            fb.append(runners[0].fallback / (args.steps * n))
            if have_pyrvo:
                theirs += times[1]
        mo = 1e6 * float(np.median(ours))
        if have_pyrvo:
            mt = 1e6 * float(np.median(theirs))
            print(f"{n:>6} {mo:>9.1f} {mt:>9.1f} {mo / mt:>10.2f} {np.mean(fb):>9.1%}")
        else:
            print(f"{n:>6} {mo:>9.1f} {'-':>9} {'-':>10} {np.mean(fb):>9.1%}")


if __name__ == "__main__":
    main()
