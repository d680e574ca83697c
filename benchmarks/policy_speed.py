"""Time to choose an action: one agent with three neighbours, and a whole 10-agent scene.

    python benchmarks/policy_speed.py [--repeats 2000] [--clock wall|thread] [--rounds 5]

Single thread, median over many calls, after warm-up; every cell is timed in
``--rounds`` rounds that visit all rows in turn, and keeps its best round, so that the
rows of a run meet the same drift of the machine's speed. For each value policy it prints
one query (one agent, 3 neighbours, all candidate actions), the mean single query over
the states agent 0 meets in a few 4-agent rollouts (where the cost varies with the
scene), one batched call
for all agents of a 10-agent scene, and the same 10 agents one call each, with the
ratio of the two (the gain of batching), and as the same-run baseline the one query
through the generic torch path (geometry and network in torch, as in training), with
its ratio to the numpy path. Where the compiled kernels (agents/_step_kernel.c and
agents/_norm_kernel.c) are built, the value policies are timed again without them, all
numpy as after an install without a C compiler (the "numpy" rows); their one query,
rollout mean and scene are printed as ratios compiled / numpy, and the norm policies'
as ratios to SA-CADRL(none)'s of the same run. Targets: one query <= 0.25 ms, 10-agent
scene <= 1 ms, checked per policy in the last lines; the paper reports 8.7 ms per query
(Python, i7-5820K).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

import agents
import agents.lookahead
from agents.cli import HelpFormatter, description, integer
from agents.rollout import simulate
from crowdnav_gym import CrowdNavEnv, scenarios
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.joint_state import world_joint_states

#: ``--clock thread`` counts only this thread's CPU time: on a machine shared with other
#: jobs, wall-clock medians move by up to 2x from run to run, thread time far less.
CLOCKS = {"wall": time.perf_counter, "thread": time.thread_time}
#: Timed again with R_norm by numpy ("NAME numpy" rows), where the compiled kernel is built.
NORM_POLICIES = ("sa-cadrl-left", "sa-cadrl-right")
#: The learning issue's targets (ms): one query, and all agents of a 10-agent scene.
TARGET_ONE_MS, TARGET_SCENE_MS = 0.25, 1.0
KEYS = (("one", "1 query"), ("mean", "rollout mean"), ("many", "10 agents"))


def median_ms(fn, repeats: int, clock=time.perf_counter) -> float:
    for _ in range(min(50, repeats)):
        fn()
    times = []
    for _ in range(repeats):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return 1e3 * float(np.median(times))


def rollout_states(config: CrowdNavConfig, cases: int = 10) -> np.ndarray:
    """Every third joint state agent 0 meets in ``cases`` 4-agent test cases (interacting,
    30 % symmetric) and their reflections, run by SA-CADRL(none)."""
    runner = agents.load_policy(
        "sa-cadrl-none", config, untrained=not agents.weights_path("sa-cadrl-none").exists()
    )
    states = []
    for i, case in enumerate(scenarios.test_set(cases, 4, 11, config, True, 0.3)):
        ro = simulate(case, runner, config, np.random.default_rng(i), record_states=True)
        states.append(ro.states[:, 0][ro.trajectory.active[:, 0]][::3])
    return np.concatenate(states)


def mean_ms(policy, states: np.ndarray, clock) -> float:
    """Mean time of one query over ``states``, one call each, after warm-up."""
    for s in states[:50]:
        policy.act(s)
    t0 = clock()
    for s in states:
        policy.act(s)
    return 1e3 * (clock() - t0) / len(states)


def main() -> None:
    ap = argparse.ArgumentParser(description=description(__doc__), formatter_class=HelpFormatter)
    ap.add_argument(
        "--repeats",
        type=integer(10, 10**7),
        default=2000,
        help="timed calls of one query per policy, shared among the rounds (ORCA: a tenth)",
    )
    ap.add_argument(
        "--clock",
        choices=sorted(CLOCKS),
        default="wall",
        help="wall: wall-clock time; thread: this thread's CPU time (steadier on a shared machine)",
    )
    ap.add_argument(
        "--rounds",
        type=integer(1, 1000),
        default=5,
        help="rounds that visit every row in turn; each cell keeps its best",
    )
    args = ap.parse_args()
    clock = CLOCKS[args.clock]
    torch.set_num_threads(1)
    cfg4 = CrowdNavConfig(num_agents=4, crowd="noncooperative")
    env = CrowdNavEnv(config=cfg4)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(40)
    cfg10 = CrowdNavConfig(num_agents=10, crowd="noncooperative")
    env10 = CrowdNavEnv(config=cfg10)
    env10.reset(seed=0)
    for _ in range(5):
        env10.step(40)
    scene = world_joint_states(env10.unwrapped.world, np.arange(10))
    visited = rollout_states(cfg4)
    print(
        f"{'policy':>20} {'weights':>8} {'1 query ms':>11} {'mean ms':>8} {'10 agents ms':>13} "
        f"{'10 x 1 ms':>10} {'batch gain':>10} {'torch 1 ms':>10} {'speed-up':>8}"
    )
    kernels = (agents.lookahead._norm_kernel, agents.lookahead._step_kernel)
    compiled = all(k is not None for k in kernels)
    value_policies = agents.TRAINED_POLICY_NAMES
    rows = [*agents.POLICY_NAMES, *(f"{n} numpy" for n in value_policies if compiled)]
    policies, labels = {}, {}
    for name in rows:
        base_name = name.partition(" ")[0]
        shipped = base_name == "orca" or agents.weights_path(base_name).exists()
        policies[name] = agents.load_policy(base_name, cfg4, untrained=not shipped)
        labels[name] = "-" if base_name == "orca" else "shipped" if shipped else "fresh"
    # Every cell is timed in each of ``rounds`` rounds that visit every row in turn, and
    # keeps its best round: the machine's speed drifts over a run, and so each row meets
    # the same drift.
    cells: dict[str, dict[str, float]] = {name: {} for name in rows}
    for _ in range(args.rounds):
        for name in rows:
            policy, cell = policies[name], cells[name]
            # The same-run baseline of the compiled kernels: the numpy path they replace.
            set_kernels(None if name.endswith(" numpy") else kernels)
            reps = max((args.repeats if name != "orca" else args.repeats // 10) // args.rounds, 5)
            times = {
                "one": median_ms(lambda p=policy: p.act(obs), reps, clock=clock),
                "mean": mean_ms(policy, visited, clock),
                "many": median_ms(lambda p=policy: p.act(scene), max(reps // 2, 5), clock=clock),
                "loop": median_ms(
                    lambda p=policy: [p.act(s) for s in scene], max(reps // 10, 5), clock=clock
                ),
            }
            if hasattr(policy, "action_values") and not name.endswith(" numpy"):
                x = torch.as_tensor(obs[None], dtype=torch.float32)

                def torch_query(p=policy, x=x):
                    with torch.inference_mode():
                        return int(p.action_values(x).argmax())

                times["torch"] = median_ms(torch_query, max(reps // 4, 5), clock=clock)
            for key, value in times.items():
                cell[key] = min(cell.get(key, float("inf")), value)
    for name in rows:
        c = cells[name]
        row = (
            f"{name:>20} {labels[name]:>8} {c['one']:>11.3f} {c['mean']:>8.3f} "
            f"{c['many']:>13.3f} {c['loop']:>10.3f} {c['loop'] / c['many']:>10.1f}"
        )
        if "torch" in c:
            row += f" {c['torch']:>10.3f} {c['torch'] / c['one']:>7.1f}x"
        print(row)
    set_kernels(kernels)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, clock {args.clock}")
    for name in value_policies:
        c = cells[name]
        met = c["one"] <= TARGET_ONE_MS and c["many"] <= TARGET_SCENE_MS
        print(
            f"{name}: 1 query {c['one']:.3f} ms (target {TARGET_ONE_MS}), 10 agents "
            f"{c['many']:.3f} ms (target {TARGET_SCENE_MS}): {'met' if met else 'missed'}"
        )
    if not compiled:
        print("all numpy: agents._step_kernel or _norm_kernel is not built (no C compiler)")
        return
    # Ratios within this run, where the machine's speed cancels out.
    none = cells["sa-cadrl-none"]
    for n in value_policies:
        fast, slow = cells[n], cells[f"{n} numpy"]
        ratios = ", ".join(f"{what} {fast[key] / slow[key]:.2f}" for key, what in KEYS)
        print(f"{n}, compiled / numpy: {ratios}")
    for n in NORM_POLICIES:
        ratios = ", ".join(f"{what} {cells[n][key] / none[key]:.2f}x" for key, what in KEYS)
        print(f"{n} / SA-CADRL(none), compiled: {ratios}")


def set_kernels(kernels: tuple | None) -> None:
    """Use the compiled kernels ``(norm, step)``, or neither (None): the numpy path."""
    agents.lookahead._norm_kernel, agents.lookahead._step_kernel = kernels or (None, None)


if __name__ == "__main__":
    main()
