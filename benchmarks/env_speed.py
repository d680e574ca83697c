"""Env steps per second of CrowdNav-v0, one process, one thread.

    python benchmarks/env_speed.py [--steps 20000]

Prints steps/s for 2, 4 and 10 agents with the non-cooperative crowd (the issue's
target: >= 10,000 steps/s with 4 agents) and, beside them in the same run, with the
ORCA crowd and the static crowd, plus the ratio to the non-cooperative figure.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from agents.cli import HelpFormatter, description, integer
from crowdnav_gym import CrowdNavEnv

STRAIGHT_FULL_SPEED = 40


def steps_per_second(num_agents: int, crowd: str, steps: int, repeats: int = 3) -> float:
    """Best of ``repeats`` runs of ``steps`` env steps (resets included)."""
    best = 0.0
    for r in range(repeats):
        env = CrowdNavEnv(num_agents=num_agents, crowd=crowd)
        env.reset(seed=r)
        t0 = time.perf_counter()
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(STRAIGHT_FULL_SPEED)
            if term or trunc:
                env.reset()
        best = max(best, steps / (time.perf_counter() - t0))
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=description(__doc__), formatter_class=HelpFormatter)
    ap.add_argument(
        "--steps",
        type=integer(1, 10**9),
        default=20000,
        help="env steps per timed run; the ORCA crowd runs a quarter of them",
    )
    args = ap.parse_args()
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    print(f"{'agents':>6} {'crowd':>15} {'steps/s':>10} {'us/step':>9} {'vs noncoop':>10}")
    for n in (2, 4, 10):
        base = None
        for crowd in ("noncooperative", "static", "orca"):
            # The ORCA crowd is slower, so it runs a quarter of the steps, but at least
            # one: --steps below 4 would time no step and divide by zero.
            steps = args.steps if crowd != "orca" else max(1, args.steps // 4)
            sps = steps_per_second(n, crowd, steps)
            base = base or sps
            print(f"{n:>6} {crowd:>15} {sps:>10.0f} {1e6 / sps:>9.1f} {sps / base:>10.2f}")
    print(f"numpy {np.__version__}")


if __name__ == "__main__":
    main()
