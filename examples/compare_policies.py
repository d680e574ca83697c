"""ORCA, CADRL and SA-CADRL side by side, as in the paper's trajectory figures.

    python examples/compare_policies.py [--out outputs/compare] [--random 3]

Every agent of a case runs the same policy. Cases: the symmetric canonical passing,
crossing and overtaking cases (paper, Fig. 2 and 6), the passing case with a 0.2 m
offset and with different radii and speeds (Fig. 3), and a few random 4-agent cases.
Writes one PNG per case (a row of policies), an animated GIF of the passing case under
SA-CADRL (right-handed) and prints a table of outcomes.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from matplotlib import animation
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

import agents
from agents.cli import HelpFormatter, description, integer
from agents.evaluation import out_dir_or_usage_error
from agents.orca import ORCAPolicy
from agents.rollout import simulate
from crowdnav_gym import metrics, scenarios
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.render import COLORS, plot_trajectory
from crowdnav_gym.world import Trajectory

# ORCA deadlocks for good on exactly symmetric cases; a little noise on its preferred
# velocities (m/s) lets it resolve them, as a person would.
ORCA_PERTURB = 0.05


def policies(config: CrowdNavConfig) -> list[agents.Policy]:
    out: list[agents.Policy] = [ORCAPolicy(config, perturb=ORCA_PERTURB)]
    for name in agents.POLICY_NAMES[1:]:
        if agents.weights_path(name).exists():
            out.append(agents.load_policy(name, config))
        else:
            print(f"(skipping {name}: no shipped weights)")
    return out


def cases(num_random: int, config: CrowdNavConfig) -> list[scenarios.Case]:
    fixed = [
        scenarios.passing(),
        scenarios.passing(offset=0.2),
        scenarios.passing(radius=(0.3, 0.5), v_pref=(1.0, 0.6)),
        scenarios.crossing(),
        scenarios.overtaking(),
    ]
    names = ["passing", "passing-offset-0.2", "passing-diff-radii-speeds", "crossing", "overtaking"]
    fixed = [
        scenarios.Case(c.start, c.goal, c.radius, c.v_pref, n)
        for c, n in zip(fixed, names, strict=True)
    ]
    rng = np.random.default_rng(7)
    rand = [scenarios.random_case(rng, 4, config) for _ in range(num_random)]
    return fixed + [
        scenarios.Case(c.start, c.goal, c.radius, c.v_pref, f"random-{i}")
        for i, c in enumerate(rand)
    ]


def animate(traj: Trajectory, path: Path, fps: int = 10) -> None:
    """An animated GIF of a trajectory (every other step)."""
    fig = Figure(figsize=(4.5, 4.5), dpi=80)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    pts = np.concatenate([traj.position.reshape(-1, 2), traj.case.goal])
    lo, hi = pts.min(0) - 1, pts.max(0) + 1
    n = traj.position.shape[1]

    def draw(t: int) -> list:
        ax.clear()
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        for i in range(n):
            col = COLORS[i % len(COLORS)]
            ax.plot(*traj.position[: t + 1, i].T, color=col, lw=1)
            ax.add_patch(Circle(traj.position[t, i], traj.case.radius[i], color=col, alpha=0.6))
            ax.plot(*traj.case.goal[i], marker="*", color=col, markersize=12)
        ax.set_title(f"t = {traj.time[t]:.1f} s")
        return []

    frames = range(0, len(traj.time), 2)
    anim = animation.FuncAnimation(fig, draw, frames=frames, blit=False)
    anim.save(path, writer=animation.PillowWriter(fps=fps // 2))


def main() -> None:
    ap = argparse.ArgumentParser(description=description(__doc__), formatter_class=HelpFormatter)
    ap.add_argument(
        "--out", default="outputs/compare", help="folder for the PNGs and the GIF, made if missing"
    )
    ap.add_argument(
        "--random", type=integer(0, 1000), default=3, help="number of random 4-agent cases"
    )
    args = ap.parse_args()
    out = out_dir_or_usage_error(ap, f"--out {args.out}", args.out)
    config = CrowdNavConfig(num_agents=4, num_slots=3)
    pols = policies(config)
    print(
        f"{'case':>26} {'policy':>15} {'outcome':>9} {'extra s':>8} {'min gap m':>9} "
        f"{'agent 0 passes':>14}"
    )
    for case in cases(args.random, config):
        fig = Figure(figsize=(3.6 * len(pols), 3.8), dpi=90)
        FigureCanvasAgg(fig)
        for j, policy in enumerate(pols):
            tr = simulate(case, policy, config, np.random.default_rng(0)).trajectory
            m = metrics.case_metrics(tr)
            outcome = "goal" if m.success else "collision" if m.collision else "timeout"
            side = "-"
            if case.num_agents == 2:
                side = metrics.passing_side(tr)
            print(
                f"{case.name:>26} {policy.name:>15} {outcome:>9} {m.extra_time:>8.2f} "
                f"{m.min_separation:>9.3f} {side:>14}"
            )
            plot_trajectory(tr, ax=fig.add_subplot(1, len(pols), j + 1), title=policy.name)
            if case.name == "passing" and policy.name == "sa-cadrl-right":
                animate(tr, out / "passing-sa-cadrl-right.gif")
        fig.suptitle(case.name)
        fig.tight_layout()
        fig.savefig(out / f"{case.name}.png")
    print(f"wrote pictures to {out}/")


if __name__ == "__main__":
    main()
