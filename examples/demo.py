"""The main demo: one CrowdNav-v0 episode per policy, drawn like the paper's figures.

    python examples/demo.py [--out outputs]

Runs the canonical passing case and a random four-agent case with every agent driven by
ORCA and by each SA-CADRL policy whose weights are shipped, prints a short table and
writes the trajectory pictures (PNG) to ``--out``.
"""

from __future__ import annotations

import argparse

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

import agents
from agents.cli import HelpFormatter, description
from agents.evaluation import out_dir_or_usage_error
from agents.orca import ORCAPolicy
from agents.rollout import simulate
from crowdnav_gym import metrics, scenarios
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.render import plot_trajectory


def available_policies(config: CrowdNavConfig) -> list[agents.Policy]:
    # ORCA deadlocks for good on the exactly symmetric passing case; a little noise on
    # its preferred velocities (m/s) lets it resolve it.
    out: list[agents.Policy] = [ORCAPolicy(config, perturb=0.05)]
    for name in agents.POLICY_NAMES[1:]:
        try:
            out.append(agents.load_policy(name, config))
        except FileNotFoundError:
            print(f"(skipping {name}: no shipped weights)")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=description(__doc__), formatter_class=HelpFormatter)
    ap.add_argument("--out", default="outputs", help="folder for demo.png, made if missing")
    args = ap.parse_args()
    out = out_dir_or_usage_error(ap, f"--out {args.out}", args.out)
    config = CrowdNavConfig(num_agents=4, num_slots=3)
    rng = np.random.default_rng(2017)
    cases = [scenarios.passing(), scenarios.random_case(rng, 4, config)]
    policies = available_policies(config)
    fig = Figure(figsize=(4 * len(policies), 8), dpi=90)
    FigureCanvasAgg(fig)
    print(f"{'policy':>15} {'case':>8} {'success':>8} {'extra time (s)':>15} {'min gap (m)':>12}")
    for col, policy in enumerate(policies):
        for row, case in enumerate(cases):
            ro = simulate(case, policy, config, np.random.default_rng(0))
            m = metrics.case_metrics(ro.trajectory)
            print(
                f"{policy.name:>15} {case.name:>8} {m.success!s:>8} {m.extra_time:>15.2f} "
                f"{m.min_separation:>12.3f}"
            )
            ax = fig.add_subplot(len(cases), len(policies), row * len(policies) + col + 1)
            plot_trajectory(ro.trajectory, ax=ax, title=f"{policy.name}: {case.name}")
    path = out / "demo.png"
    fig.tight_layout()
    fig.savefig(path)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
