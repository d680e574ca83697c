"""Time to choose an action: one agent with three neighbours, and a whole 10-agent scene.

    python benchmarks/policy_speed.py [--repeats 2000] [--clock wall|thread]

Single thread, median over many calls, after warm-up. For each value policy it prints
one query (one agent, 3 neighbours, all candidate actions), the mean single query over
the states agent 0 meets in a few 4-agent rollouts (where the cost varies: the norm
policies compute R_norm only for the candidates that can still win), one batched call
for all agents of a 10-agent scene, and the same 10 agents one call each, with the
ratio of the two (the gain of batching), and as the same-run baseline the one query
through the generic torch path (geometry and network in torch, as in training), with
its ratio to the numpy path. Where the compiled R_norm (agents/_norm_kernel.c) is built,
the norm policies are timed again with R_norm by numpy (the "numpy" rows), and their
rollout means are printed as ratios to SA-CADRL(none)'s of the same run. Targets: one
query <= 0.25 ms, 10-agent scene <= 1 ms; the paper reports 8.7 ms per query (Python,
i7-5820K).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

import agents
import agents.lookahead
from agents.cli import integer
from agents.rollout import simulate
from crowdnav_gym import CrowdNavEnv, scenarios
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.joint_state import world_joint_states

#: ``--clock thread`` counts only this thread's CPU time: on a machine shared with other
#: jobs, wall-clock medians move by up to 2x from run to run, thread time far less.
CLOCKS = {"wall": time.perf_counter, "thread": time.thread_time}
#: Timed again with R_norm by numpy ("NAME numpy" rows), where the compiled kernel is built.
NORM_POLICIES = ("sa-cadrl-left", "sa-cadrl-right")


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
    30 % symmetric) run by SA-CADRL(none)."""
    runner = agents.load_policy(
        "sa-cadrl-none", config, untrained=not agents.weights_path("sa-cadrl-none").exists()
    )
    states = []
    for i, case in enumerate(scenarios.test_set(cases, 4, 11, config, True, 0.3)):
        ro = simulate(case, runner, config, np.random.default_rng(i), record_states=True)
        states.append(ro.states[:, 0][ro.trajectory.active[:, 0]][::3])
    return np.concatenate(states)


def mean_ms(policy, states: np.ndarray, clock) -> float:
    """Mean time of one query over ``states``, one call each (best of three passes)."""
    for s in states[:50]:
        policy.act(s)
    best = float("inf")
    for _ in range(3):
        t0 = clock()
        for s in states:
            policy.act(s)
        best = min(best, (clock() - t0) / len(states))
    return 1e3 * best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=integer(10, 10**7), default=2000)
    ap.add_argument("--clock", choices=sorted(CLOCKS), default="wall")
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
    compiled = agents.lookahead._norm_kernel
    means = {}
    for name in [*agents.POLICY_NAMES, *(f"{n} numpy" for n in NORM_POLICIES if compiled)]:
        base_name, _, numpy_norm = name.partition(" ")
        shipped = base_name == "orca" or agents.weights_path(base_name).exists()
        policy = agents.load_policy(base_name, cfg4, untrained=not shipped)
        # The same-run baseline of the compiled R_norm: the numpy path it replaces.
        agents.lookahead._norm_kernel = None if numpy_norm else compiled
        reps = args.repeats if name != "orca" else args.repeats // 10
        one = median_ms(lambda p=policy: p.act(obs), reps, clock=clock)
        means[name] = mean = mean_ms(policy, visited, clock)
        many = median_ms(lambda p=policy: p.act(scene), reps // 2, clock=clock)
        loop = median_ms(
            lambda p=policy: [p.act(s) for s in scene], max(reps // 10, 20), clock=clock
        )
        label = "shipped" if shipped and name != "orca" else "-" if name == "orca" else "fresh"
        row = (
            f"{name:>20} {label:>8} {one:>11.3f} {mean:>8.3f} {many:>13.3f} {loop:>10.3f} "
            f"{loop / many:>10.1f}"
        )
        if hasattr(policy, "action_values") and not numpy_norm:
            x = torch.as_tensor(obs[None], dtype=torch.float32)

            def torch_query(p=policy, x=x):
                with torch.inference_mode():
                    return int(p.action_values(x).argmax())

            base = median_ms(torch_query, reps // 4, clock=clock)
            row += f" {base:>10.3f} {base / one:>7.1f}x"
        print(row)
    agents.lookahead._norm_kernel = compiled
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, clock {args.clock}")
    if not compiled:
        print("R_norm by numpy: agents._norm_kernel is not built (no C compiler at install)")
        return
    # Ratios within this run, where the machine's speed cancels out.
    none = means["sa-cadrl-none"]
    for n in NORM_POLICIES:
        print(
            f"{n}, rollout mean: compiled R_norm {means[n] / none:.2f}x SA-CADRL(none), "
            f"numpy R_norm {means[n + ' numpy'] / none:.2f}x; "
            f"compiled / numpy {means[n] / means[n + ' numpy']:.2f}"
        )


if __name__ == "__main__":
    main()
