"""SA-CADRL driving the differential-drive vehicle among ORCA pedestrians.

    python benchmarks/diff_drive_eval.py [--cases 20] [--agents 4] [--weights PATH | --untrained]

Agent 0 runs ``sa-cadrl-right`` (the shipped weights by default) through the env, with
the env's action mask among static obstacles (the best feasible action); the other
agents are the ORCA crowd, which avoids the walls. The same cases run, in the same
invocation, with the holonomic and the diff-drive vehicle, in open space (``random``)
and in each scenario with walls (``corridor``, ``doorway``, ``pillars``).

Agent 0's preferred speed is capped at the vehicle's top speed (1.2 m/s) for both
vehicles, so that the two see the same cases at the same speeds. Figures per row (agent
0 only): success / collision / timeout rates (%), the episodes in which it touched a
wall (its collisions with agents are not counted there), extra time to goal (s: arrival time
minus straight-line distance / v_pref; among walls this includes the detour) average
and 90th percentile over successful episodes, and the norm preference left / right (%)
over episodes that spend more than 0.5 s in either penalty set of any kind
(:mod:`crowdnav_gym.metrics`).
"""

from __future__ import annotations

import argparse
import time
from functools import partial

import numpy as np

from agents.cli import HelpFormatter, description, integer
from agents.evaluation import cases_or_usage_error, load_policy_or_usage_error
from crowdnav_gym import CrowdNavConfig, CrowdNavEnv
from crowdnav_gym.metrics import norm_violation_times, violates
from crowdnav_gym.norms import NORM_KINDS
from crowdnav_gym.scenarios import Case, case_from_config

SCENARIOS = ("random", "corridor", "doorway", "pillars")
VEHICLES = ("holonomic", "diff_drive")


def draw_cases(config: CrowdNavConfig, num: int, seed: int, cap: float) -> list[Case]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(num):
        c = case_from_config(rng, config)
        v = c.v_pref.copy()
        v[0] = min(v[0], cap)
        out.append(Case(c.start, c.goal, c.radius, v, c.name, c.obstacles))
    return out


def run_episode(env: CrowdNavEnv, policy, case: Case, seed: int) -> dict:
    obs, info = env.reset(seed=seed, options={"case": case})
    while True:
        obs, _, term, trunc, info = env.step(policy.act(obs, action_mask=info.get("action_mask")))
        if term or trunc:
            break
    traj = env.trajectory()
    straight = np.hypot(*(traj.case.goal[0] - traj.case.start[0])) / traj.case.v_pref[0]
    left = {k: v[0] for k, v in norm_violation_times(traj, "left").items()}
    right = {k: v[0] for k, v in norm_violation_times(traj, "right").items()}
    vehicle = env.world.vehicle
    return {
        "event": info["event"],
        # Agent 0's contact with a wall (a collision with an agent is not one).
        "wall": vehicle is not None and vehicle.space.hit,
        "extra_time": traj.time_to_goal[0] - straight if info["event"] == "goal" else np.nan,
        # Violating the right-handed set is left-handed behaviour and vice versa.
        "lefty": any(violates(right[k]) for k in NORM_KINDS),
        "righty": any(violates(left[k]) for k in NORM_KINDS),
    }


def summary(rows: list[dict]) -> str:
    n = len(rows)
    rate = {
        e: 100.0 * sum(r["event"] == e for r in rows) / n for e in ("goal", "collision", "timeout")
    }
    te = np.array([r["extra_time"] for r in rows if r["event"] == "goal"])
    lefty, righty = sum(r["lefty"] for r in rows), sum(r["righty"] for r in rows)
    pref = (
        f"{100 * lefty / (lefty + righty):.0f} / {100 * righty / (lefty + righty):.0f}"
        if lefty + righty
        else "-"
    )
    avg = f"{te.mean():.2f} / {np.percentile(te, 90):.2f}" if te.size else "- / -"
    walls = sum(r["wall"] for r in rows)
    return (
        f"{rate['goal']:5.1f} / {rate['collision']:5.1f} / {rate['timeout']:5.1f} | "
        f"{walls:>5} | {avg:>13} | {pref:>9}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=description(__doc__), formatter_class=HelpFormatter)
    ap.add_argument("--cases", type=integer(1, 100_000), default=20, help="cases per scenario")
    ap.add_argument(
        "--agents", type=integer(1, 200), default=4, help="agents per case: agent 0 and the crowd"
    )
    ap.add_argument(
        "--seed", type=integer(0, 2**31), default=0, help="seed of the cases and the episodes"
    )
    # One network or the other: --untrained would silently ignore --weights.
    net = ap.add_mutually_exclusive_group()
    net.add_argument(
        "--weights", default=None, help="weight file of sa-cadrl-right; default: the shipped one"
    )
    net.add_argument(
        "--untrained",
        action="store_true",
        help="agent 0 runs a fresh, untrained network (initial weights from --seed)",
    )
    ap.add_argument(
        "--scenarios",
        nargs="+",
        default=list(SCENARIOS),
        choices=SCENARIOS,
        metavar="SCENARIO",
        help="scenarios to run, in this order",
    )
    args = ap.parse_args()
    # A scenario named twice would run (and print) twice; once each, in the order given.
    args.scenarios = list(dict.fromkeys(args.scenarios))
    import torch

    torch.set_num_threads(1)
    # Every scenario's and vehicle's policy is loaded, and every scenario's cases drawn,
    # before the first episode, so that a weight file it cannot use (missing, corrupt, or
    # for another norm or network) or a crowd the scenario's area cannot place is a usage
    # error now rather than a traceback after the rows before it.
    what = "--weights" if args.weights else "sa-cadrl-right's shipped weights"
    configs, policies, cases = {}, {}, {}
    for scenario in args.scenarios:
        base = CrowdNavConfig(num_agents=args.agents, scenario=scenario, norm="right")
        draw = partial(draw_cases, base, args.cases, args.seed, base.max_linear_speed)
        cases[scenario] = cases_or_usage_error(
            ap, f"--agents {args.agents} (scenario {scenario!r})", draw
        )
        for vehicle in VEHICLES:
            configs[scenario, vehicle] = config = base.replace(vehicle=vehicle)
            policies[scenario, vehicle] = load_policy_or_usage_error(
                ap,
                what,
                "sa-cadrl-right",
                config,
                args.weights,
                untrained=args.untrained,
                # An untrained network's weights come from --seed too: one table per seed.
                seed=args.seed if args.untrained else None,
            )
    print(
        f"sa-cadrl-right ({'untrained' if args.untrained else args.weights or 'shipped weights'}), "
        f"{args.agents} agents, {args.cases} cases per scenario, ORCA crowd"
    )
    print(
        "| scenario | vehicle | success / collision / timeout (%) | wall contacts "
        "| extra time avg / 90th (s) | norm L / R (%) | s |"
    )
    print("|---|---|---|---|---|---|---|")
    for scenario in args.scenarios:
        for vehicle in VEHICLES:
            env = CrowdNavEnv(config=configs[scenario, vehicle])
            policy = policies[scenario, vehicle]
            t0 = time.perf_counter()
            rows = [
                run_episode(env, policy, c, args.seed + i) for i, c in enumerate(cases[scenario])
            ]
            print(f"| {scenario} | {vehicle} | {summary(rows)} | {time.perf_counter() - t0:.0f} |")


if __name__ == "__main__":
    main()
