"""Training throughput and time to the norm: a fresh four-agent SA-CADRL run of Algorithm 1.

    python benchmarks/training_speed.py [--episodes 300] [--eval-interval 25]
        [--norm right] [--agents 4] [--seed 0]

Trains from scratch with the training script's defaults (ORCA-regression initialisation,
then V-learning episodes of 5 cases with p ~ U(2, n) agents), one thread, and prints:

- episodes per minute, and where the time goes (initialisation, rollouts, RMSprop
  fitting, validation), as shares of the run;
- after every validation, the wall time so far, the passing and overtaking sides on the
  symmetric canonical cases, the validation set's norm preference for passing and its
  collision rate;
- the first validation at which the policy passes on the norm's side and overtakes on
  the other (right-handed: passes right, overtakes left), and in how many of the later
  validations that still holds.

The issue's target: a four-agent SA-CADRL run passes right-handed on the symmetric
validation cases within 30 minutes on a 2-core machine (the paper: about 9 h for 3,000
episodes of its four-agent network).
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import gymnasium as gym
import numpy as np
import torch

import crowdnav_gym  # noqa: F401  (registers CrowdNav-v0)
from agents.cli import HelpFormatter, description, integer
from agents.sb3 import VLearning

#: The most agents the run can train with: its network has a neighbour slot for each
#: other agent (num_slots = agents - 1), and CrowdNavConfig allows at most 64 slots.
MAX_AGENTS = 65
#: The side each norm passes on in the canonical passing case, and overtakes on.
SIDES = {"right": ("right", "left"), "left": ("left", "right")}


class _Timed:
    """Wall time spent in each of a model's phases, by wrapping its methods."""

    def __init__(self, model: VLearning) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.marks: list[tuple[int, float]] = []
        self.start = time.perf_counter()
        self._wrap(model, "initialise", "initialisation")
        self._wrap(model, "_train_step", "fitting")
        self._wrap(model, "evaluate", "validation")
        rollouts = model._rollouts

        def timed_rollouts(*args, **kwargs):
            t0 = time.perf_counter()
            out = rollouts(*args, **kwargs)
            # Validation rollouts are counted under validation (its wrapper's total).
            if not self._in_validation:
                self.seconds["rollouts"] += time.perf_counter() - t0
            return out

        model._rollouts = timed_rollouts
        self._in_validation = False

    def _wrap(self, model: VLearning, method: str, label: str) -> None:
        fn = getattr(model, method)

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            self._in_validation = label == "validation"
            try:
                return fn(*args, **kwargs)
            finally:
                self._in_validation = False
                self.seconds[label] += time.perf_counter() - t0
                if label == "validation":
                    self.marks.append((model.num_timesteps, time.perf_counter() - self.start))

        setattr(model, method, timed)


def main() -> None:
    ap = argparse.ArgumentParser(description=description(__doc__), formatter_class=HelpFormatter)
    ap.add_argument(
        "--episodes", type=integer(1, 10**7), default=300, help="Algorithm 1 episodes to train"
    )
    ap.add_argument(
        "--eval-interval",
        type=integer(1, 10**7),
        default=25,
        help="episodes between validations; at most --episodes",
    )
    ap.add_argument("--norm", choices=sorted(SIDES), default="right", help="the norm to learn")
    ap.add_argument(
        "--agents",
        type=integer(2, MAX_AGENTS),
        default=4,
        help=f"agents per scene, 2 to {MAX_AGENTS} (the network has one neighbour slot "
        f"per other agent, and a config allows at most {MAX_AGENTS - 1})",
    )
    ap.add_argument("--seed", type=integer(0, 2**31), default=0, help="seed of the run")
    args = ap.parse_args()
    if args.episodes < args.eval_interval or args.eval_interval < 1:
        ap.error("--episodes must be at least --eval-interval, which must be >= 1")
    torch.set_num_threads(1)
    env = gym.make("CrowdNav-v0", num_agents=args.agents, num_slots=args.agents - 1, norm=args.norm)
    model = VLearning("ValueNetPolicy", env, seed=args.seed, eval_interval=args.eval_interval)
    timer = _Timed(model)
    model.learn(args.episodes)
    total = time.perf_counter() - timer.start
    learning = total - timer.seconds["initialisation"]

    print(
        f"{args.agents}-agent SA-CADRL({args.norm}), seed {args.seed}: {args.episodes} episodes "
        f"in {total:.0f} s, {60 * args.episodes / learning:.1f} episodes/min after the "
        f"initialisation"
    )
    shares = ", ".join(
        f"{k} {timer.seconds[k]:.0f} s ({100 * timer.seconds[k] / total:.0f} %)"
        for k in ("initialisation", "rollouts", "fitting", "validation")
    )
    print(f"time: {shares}, other {100 * (1 - sum(timer.seconds.values()) / total):.0f} %")
    passing, overtaking = SIDES[args.norm]
    side = 0 if args.norm == "left" else 1
    print(f"{'episode':>8} {'s':>6} {'passing':>8} {'overtaking':>10} {'norm %':>7} {'coll %':>7}")
    sides, both = [], []
    for (episode, seconds), ev in zip(timer.marks, model.eval_history, strict=True):
        share = ev["norm_preference"]["passing"][side]
        sides.append(ev["passing_side"] == passing)
        both.append(sides[-1] and ev["overtaking_side"] == overtaking)
        print(
            f"{episode:>8} {seconds:>6.0f} {ev['passing_side']:>8} {ev['overtaking_side']:>10} "
            f"{share:>7.0f} {ev['collision_rate']:>7.1f}{'  both sides right' if both[-1] else ''}"
        )
    labels = (f"passing {passing}", f"passing {passing} and overtaking {overtaking}")
    for label, hits in zip(labels, (sides, both), strict=True):
        if not any(hits):
            print(f"no validation {label}")
            continue
        first = int(np.argmax(hits))
        episode, seconds = timer.marks[first]
        later = hits[first + 1 :]
        print(
            f"first validation {label}: episode {episode}, {seconds / 60:.1f} min into the "
            f"run; held at {sum(later)} of the {len(later)} later validations"
        )
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}")


if __name__ == "__main__":
    main()
