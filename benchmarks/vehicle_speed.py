"""Env steps per second of the pymunk vehicles beside the holonomic env, one thread.

    python benchmarks/vehicle_speed.py [--steps 2000] [--agents 4]

Rows, all in the same run, ORCA crowd: holonomic in open space (the plain numpy path),
diff-drive in open space (pymunk vehicle), holonomic and diff-drive in the ``corridor``
and ``pillars`` scenarios (pymunk walls, ORCA obstacle lines, subgoals, feasible
directions and action mask every step). Agent 0 takes the full-speed straight action,
or the feasible action nearest it under the mask.
"""

from __future__ import annotations

import argparse
import time
from functools import partial

import numpy as np

from agents.cli import HelpFormatter, description, integer
from agents.evaluation import cases_or_usage_error
from crowdnav_gym import CrowdNavConfig, CrowdNavEnv
from crowdnav_gym.actions import unit_actions
from crowdnav_gym.scenarios import case_from_config

STRAIGHT = 40


def nearest_feasible(mask: np.ndarray, units: np.ndarray) -> int:
    """The feasible action (``mask``) whose goal-frame velocity (``units``, (A, 2) in
    v_pref) is nearest the full-speed straight one's; stopping is always feasible."""
    gap = np.hypot(*(units - units[STRAIGHT]).T)
    return int(np.flatnonzero(mask)[np.argmin(gap[mask])])


def steps_per_second(steps: int, repeats: int = 2, **kwargs) -> float:
    """Best of ``repeats`` runs of ``steps`` env steps (resets included)."""
    best = 0.0
    for r in range(repeats):
        env = CrowdNavEnv(**kwargs)
        units = unit_actions(env.config)
        _, info = env.reset(seed=r)
        t0 = time.perf_counter()
        for _ in range(steps):
            mask = info.get("action_mask")
            a = STRAIGHT if mask is None or mask[STRAIGHT] else nearest_feasible(mask, units)
            _, _, term, trunc, info = env.step(a)
            if term or trunc:
                _, info = env.reset()
        best = max(best, steps / (time.perf_counter() - t0))
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=description(__doc__), formatter_class=HelpFormatter)
    ap.add_argument("--steps", type=integer(1, 10**9), default=2000, help="env steps per timed run")
    ap.add_argument("--agents", type=integer(1, 200), default=4, help="agents per scene")
    args = ap.parse_args()
    rows = [
        ("holonomic", "random", "orca"),
        ("diff_drive", "random", "orca"),
        ("holonomic", "random", "noncooperative"),
        ("diff_drive", "random", "noncooperative"),
        ("holonomic", "corridor", "orca"),
        ("diff_drive", "corridor", "orca"),
        ("holonomic", "pillars", "orca"),
        ("diff_drive", "pillars", "orca"),
    ]
    # A scene of each row is drawn first, by its own generator (the timed runs' draws are
    # unchanged): a crowd the area cannot place is a usage error before any timing.
    for vehicle, scenario, crowd in rows:
        config = CrowdNavConfig(
            num_agents=args.agents, vehicle=vehicle, scenario=scenario, crowd=crowd
        )
        what = f"--agents {args.agents} (scenario {scenario!r})"
        cases_or_usage_error(ap, what, partial(case_from_config, np.random.default_rng(0), config))
    print(f"{args.agents} agents, {args.steps} steps per run, best of 2")
    print(
        f"{'vehicle':>11} {'scenario':>9} {'crowd':>15} {'steps/s':>9} {'us/step':>8} "
        f"{'vs holo':>8}"
    )
    base: dict[tuple[str, str], float] = {}
    for vehicle, scenario, crowd in rows:
        sps = steps_per_second(
            args.steps, vehicle=vehicle, scenario=scenario, crowd=crowd, num_agents=args.agents
        )
        ref = base.setdefault((scenario, crowd), sps)
        print(
            f"{vehicle:>11} {scenario:>9} {crowd:>15} {sps:>9.0f} {1e6 / sps:>8.1f} "
            f"{sps / ref:>8.2f}"
        )


if __name__ == "__main__":
    main()
