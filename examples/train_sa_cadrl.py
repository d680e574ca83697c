"""Train SA-CADRL (or CADRL) with deep V-learning, the paper's Algorithm 1.

    python examples/train_sa_cadrl.py --norm right --agents 4 --episodes 1000 \
        --seed 0 --out runs/sa-cadrl-right.pt

Writes the weights (``--out``), a JSON record beside them (command, seed, commit,
``+dirty`` when tracked files differed from it, the software and processor it ran on,
training curve, final validation metrics) and a resumable checkpoint (``.zip``): run the
same command again after a kill and it carries on from the last checkpoint. Settings out
of range, an output path that cannot be written (or whose checkpoint would overwrite
its weights), and a checkpoint trained otherwise than asked, are usage errors before
any training.
"""

from __future__ import annotations

import argparse
import json
import sys

from agents.cli import HelpFormatter, description, number
from agents.sb3 import TrainingDivergedError
from agents.training import SettingsError, train


def parser() -> argparse.ArgumentParser:
    """The command line; ``examples/retrain_shipped.py``'s tests check that every shipped
    record's commands still parse."""
    ap = argparse.ArgumentParser(description=description(__doc__), formatter_class=HelpFormatter)
    ap.add_argument(
        "--norm",
        choices=["none", "left", "right"],
        default=None,
        help="the norm R_norm induces (default: right; none for --network cadrl, which "
        "takes no other)",
    )
    ap.add_argument(
        "--agents",
        type=int,
        default=4,
        help="most agents per training case, n (each case has p ~ U(2, n)); the symmetric "
        "network gets n - 1 neighbour slots",
    )
    ap.add_argument(
        "--episodes",
        type=int,
        default=1000,
        help="Algorithm 1 episodes in all; a resumed run trains the rest",
    )
    ap.add_argument("--seed", type=int, default=0, help="random seed of the run")
    ap.add_argument(
        "--network",
        choices=["symmetric", "cadrl"],
        default="symmetric",
        help="symmetric: SA-CADRL's multiagent network; cadrl: the two-agent CADRL network "
        "(minimax over neighbours, no norm)",
    )
    ap.add_argument(
        "--out",
        required=True,
        help="weight file to write, e.g. runs/m.pt; its record and checkpoint go beside "
        "it as runs/m.json and runs/m.zip, so not a .json or .zip",
    )
    ap.add_argument(
        "--checkpoint-every",
        type=int,
        default=25,
        help="episodes between checkpoints; 0: only at the end",
    )
    ap.add_argument(
        "--tensorboard",
        default=None,
        help="TensorBoard log folder (made if missing); default: no logs",
    )
    ap.add_argument("--progress-bar", action="store_true", help="show a progress bar of episodes")
    ap.add_argument("--threads", type=int, default=1, help="torch threads")
    ap.add_argument(
        "--eval-interval",
        type=int,
        default=25,
        help="episodes between validations, each also syncing the target network",
    )
    ap.add_argument(
        "--cases-per-episode", type=int, default=5, help="random cases rolled out per episode"
    )
    ap.add_argument(
        "--init-cases",
        type=int,
        default=200,
        help="ORCA cases for the initial regression; 0 skips it",
    )
    ap.add_argument("--learning-rate", type=float, default=1e-3, help="RMSprop learning rate")
    ap.add_argument(
        "--eps-start",
        type=float,
        default=0.5,
        help="exploration epsilon at the start, falling linearly to --eps-end at half the run",
    )
    ap.add_argument(
        "--eps-end", type=float, default=0.05, help="exploration epsilon from half the run on"
    )
    ap.add_argument(
        "--horizon",
        type=number(0.0, 10.0, lo_open=True, unit="s"),
        default=None,
        help="longest lookahead (s); default: 4",
    )
    ap.add_argument(
        "--horizon-distance",
        type=number(0.0, 100.0, unit="m"),
        default=None,
        help="lookahead distance at v_pref (m); default: 2; 0 for a fixed --horizon",
    )
    ap.add_argument(
        "--penalty-interval",
        type=float,
        default=None,
        help="the env's penalty_interval (s): proximity and norm penalties are paid per "
        "this; default: 0.5",
    )
    ap.add_argument(
        "--norm-penalty",
        type=float,
        default=None,
        help="the env's q_n (<= 0), the norm penalty the network learns; default: -0.25",
    )
    ap.add_argument(
        "--lookahead-norm-penalty",
        type=float,
        default=None,
        help="q_n the written policy's lookahead charges (recorded; the run itself acts "
        "with --norm-penalty); the shipped lh/rh: -0.25, trained at -0.05",
    )
    ap.add_argument(
        "--lookahead-norm-window",
        type=float,
        default=None,
        help="seconds at the start of the lookahead horizon over which the written "
        "policy charges R_norm (recorded; default the whole horizon); the shipped lh/rh: 0.5",
    )
    ap.add_argument(
        "--n-step",
        type=int,
        default=None,
        help="value targets from n-step returns; default: whole returns",
    )
    ap.add_argument("--gradient-steps", type=int, default=10, help="RMSprop updates per episode")
    ap.add_argument(
        "--batch-size", type=int, default=256, help="state-value pairs per RMSprop update"
    )
    ap.add_argument(
        "--bad-fraction",
        type=float,
        default=0.2,
        help="share of each batch drawn from E_b, the experience of collisions",
    )
    ap.add_argument(
        "--mirror-both",
        action="store_true",
        help="assimilate every trajectory and its mirror image (else mirror with p 0.5)",
    )
    ap.add_argument(
        "--interacting-fraction",
        type=float,
        default=0.0,
        help="share of training cases drawn as interacting ones (every agent must avoid someone)",
    )
    ap.add_argument(
        "--symmetric-fraction",
        type=float,
        default=0.0,
        help="share of random symmetric training cases (head-on swaps, circles); "
        "the lab's generator: 0.3",
    )
    return ap


def main() -> None:
    ap = parser()
    a = ap.parse_args()
    env_kwargs = {
        k: v
        for k, v in (("penalty_interval", a.penalty_interval), ("norm_penalty", a.norm_penalty))
        if v is not None
    }
    try:
        rec = run(a, env_kwargs)
    except SettingsError as e:
        ap.error(str(e))  # a usage error, before any training
    except TrainingDivergedError as e:
        sys.exit(f"{ap.prog}: error: {e}")
    print(json.dumps(rec["final_validation_metrics"], indent=1, default=str))
    print(f"episodes per minute: {rec['episodes_per_minute']}")


def run(a: argparse.Namespace, env_kwargs: dict) -> dict:
    return train(
        a.out,
        norm=a.norm,
        agents=a.agents,
        episodes=a.episodes,
        seed=a.seed,
        network=a.network,
        checkpoint_every=a.checkpoint_every,
        tensorboard_log=a.tensorboard,
        progress_bar=a.progress_bar,
        threads=a.threads,
        horizon=a.horizon,
        horizon_distance=a.horizon_distance,
        env_kwargs=env_kwargs,
        lookahead_norm_penalty=a.lookahead_norm_penalty,
        lookahead_norm_window=a.lookahead_norm_window,
        algo_kwargs={
            "eval_interval": a.eval_interval,
            "cases_per_episode": a.cases_per_episode,
            "init_cases": a.init_cases,
            "learning_rate": a.learning_rate,
            "exploration_initial_eps": a.eps_start,
            "exploration_final_eps": a.eps_end,
            "n_step": a.n_step,
            "gradient_steps": a.gradient_steps,
            "batch_size": a.batch_size,
            "bad_fraction": a.bad_fraction,
            "mirror_both": a.mirror_both,
            "interacting_fraction": a.interacting_fraction,
            "symmetric_fraction": a.symmetric_fraction,
        },
    )


if __name__ == "__main__":
    main()
