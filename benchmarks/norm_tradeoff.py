"""The trade-off between time and the norm: SA-CADRL(lh) or (rh) with its lookahead's
q_n swept, beside ORCA and SA-CADRL(none), on one test set.

The paper: the left / right split "is not 1 because there is a tradeoff between
time-optimality and social compliance ... This tradeoff can be controlled by tuning
q_n" (Sec. IV-B). The shipped norm policies act with the q_n and R_norm window their
weight files record; ``agents.load_policy(name, lookahead_reward={"norm_penalty": q},
norm_window=w)`` acts with others. This benchmark prints, for each q_n (and window)
asked, the extra time and the share of trajectories on the norm's side, whether those
shares reach the Table 1 targets (85 % passing, 75 % crossing and overtaking), and
whether the extra time is below ORCA's on the same cases.

    python benchmarks/norm_tradeoff.py [--policy sa-cadrl-right] [--agents 2]
        [--norm-penalties 0 -0.05 -0.1 -0.25] [--windows 0.5] [--cases 200]
        [--seed S] [--processes 2] [--action-headings K] [--out outputs/norm_tradeoff]

A q_n of 0 leaves R_norm out of the lookahead: what the network alone has learnt. The
default set is the gate set of the shipped weights' records (400 cases plus
reflections there; 200 here by default, 30 % symmetric, the rest interacting random).
Writes ``norm_tradeoff.json`` and ``norm_tradeoff.md`` to ``--out``.
"""

from __future__ import annotations

import argparse
import time
from functools import partial
from pathlib import Path

import agents
from agents.cli import HelpFormatter, description, integer, number
from agents.evaluation import (
    TABLE_HEADER,
    action_set_description,
    add_action_headings_argument,
    benchmark_config,
    cases_or_usage_error,
    evaluate,
    format_cell,
    load_policy_or_usage_error,
    markdown_row,
    out_dir_or_usage_error,
    write_json,
)
from crowdnav_gym import scenarios
from crowdnav_gym.norms import NORM_KINDS

#: The norm targets set from the paper's Table 1 (rh at 2 agents: 98 / 85 / 83 %): the
#: share (%) of trajectories on the norm's side per kind.
TARGETS = {"passing": 85.0, "crossing": 75.0, "overtaking": 75.0}
NORM_POLICIES = ("sa-cadrl-left", "sa-cadrl-right")
SWEEP_HEADER = (
    "| q_n | window (s) | extra time (s) | vs ORCA (s) | passing / crossing / overtaking "
    "on the norm's side (%) | norm targets | collisions (%) |\n|---|---|---|---|---|---|---|"
)


def norm_side_shares(summary: dict, policy: str) -> dict[str, float]:
    """Per kind, the norm preference's share (%) on ``policy``'s side: of [left, right],
    the right for rh and the left for lh."""
    keep = 0 if policy == "sa-cadrl-left" else 1
    return {kind: summary["norm_preference"][kind][keep] for kind in NORM_KINDS}


def meets_targets(shares: dict[str, float]) -> bool:
    """Whether every kind reaches :data:`TARGETS` (a kind no trajectory met fails)."""
    return all(shares[kind] >= TARGETS[kind] for kind in TARGETS)


def sweep_row(q: float, window: float | None, summary: dict, orca_time: float, policy: str):
    shares = norm_side_shares(summary, policy)
    te = summary["extra_time_avg"]
    # "-" where no trajectory of a kind met either side (a NaN share), as in Table 1 rows.
    kinds = " / ".join(format_cell(shares[k], 0) for k in ("passing", "crossing", "overtaking"))
    return (
        f"| {q:g} | {'whole horizon' if window is None else f'{window:g}'} | {te:.3f} | "
        f"{te - orca_time:+.3f} | {kinds} | {'met' if meets_targets(shares) else 'missed'} | "
        f"{summary['collision_rate']:.2f} |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=description(__doc__), formatter_class=HelpFormatter)
    ap.add_argument(
        "--policy", choices=NORM_POLICIES, default="sa-cadrl-right", help="norm policy to sweep"
    )
    ap.add_argument("--agents", type=integer(2, 200), default=2, help="agents per case")
    ap.add_argument(
        "--norm-penalties",
        type=number(-100.0, 0.0),
        nargs="+",
        default=[0.0, -0.05, -0.1, -0.25],
        metavar="Q",
        help="the lookahead's q_n values to sweep; 0: no R_norm in the lookahead",
    )
    ap.add_argument(
        "--windows",
        type=number(0.0, 10.0, lo_open=True, unit="s"),
        nargs="+",
        default=None,
        metavar="S",
        help="R_norm windows (s) to sweep; default: the one the weight file records",
    )
    ap.add_argument(
        "--cases",
        type=integer(1, 100_000),
        default=200,
        help="random test cases, each also run reflected in the x-axis",
    )
    ap.add_argument(
        "--seed",
        type=integer(0, 2**31),
        default=None,
        help="seed of the test set and the episodes; default: 4037 + --agents (the gate set)",
    )
    ap.add_argument(
        "--processes", type=integer(1, 256), default=2, help="worker processes for the episodes"
    )
    ap.add_argument(
        "--weights", default=None, help="weight file for --policy; default: the shipped one"
    )
    add_action_headings_argument(ap)
    ap.add_argument(
        "--out",
        default="outputs/norm_tradeoff",
        help="folder for norm_tradeoff.json and .md, made if missing",
    )
    args = ap.parse_args()
    if args.weights is None and not agents.weights_path(args.policy).exists():
        ap.error(f"{args.policy}: no shipped weights; pass --weights PATH")
    if args.weights is not None and not Path(args.weights).is_file():
        ap.error(f"--weights {args.weights}: no such file")
    # A repeated value would sweep the same setting twice under one JSON key; once each.
    args.norm_penalties = list(dict.fromkeys(args.norm_penalties))
    if args.windows is not None:
        args.windows = list(dict.fromkeys(args.windows))

    n = args.agents
    seed = 4037 + n if args.seed is None else args.seed
    config = benchmark_config(args, n)
    what = "--weights" if args.weights else f"{args.policy}'s shipped weights"
    policy = load_policy_or_usage_error(ap, what, args.policy, config, args.weights)
    recorded = policy.lookahead.norm_window
    windows = args.windows or [recorded]
    # Made now, not after the sweep: an --out that is a file fails before minutes of work.
    out = out_dir_or_usage_error(ap, f"--out {args.out}", args.out)
    draw = partial(
        scenarios.test_set,
        args.cases,
        n,
        seed=seed,
        config=config,
        interacting=True,
        symmetric_fraction=scenarios.LAB_SYMMETRIC_FRACTION,
    )
    cases = cases_or_usage_error(ap, f"--agents {n}", draw)
    start = time.perf_counter()
    results: dict[str, dict] = {}
    reference_rows = []
    print(TABLE_HEADER)
    for name, label in (("orca", "ORCA"), ("sa-cadrl-none", "SA-CADRL(none)")):
        res = evaluate(name, cases, config, processes=args.processes, seed=seed)
        results[name] = res
        reference_rows.append(markdown_row(label, n, res["summary"]))
        print(reference_rows[-1], flush=True)
    orca_time = results["orca"]["summary"]["extra_time_avg"]
    sweep_rows = []
    print(SWEEP_HEADER)
    for window in windows:
        for q in args.norm_penalties:
            options = {"lookahead_reward": {"norm_penalty": q}, "norm_window": window}
            res = evaluate(
                args.policy,
                cases,
                config,
                processes=args.processes,
                seed=seed,
                weights=args.weights,
                policy_options=options,
            )
            res["norm_penalty"], res["norm_window"] = q, window
            res["norm_side"] = norm_side_shares(res["summary"], args.policy)
            res["meets_norm_targets"] = meets_targets(res["norm_side"])
            res["extra_time_minus_orca"] = res["summary"]["extra_time_avg"] - orca_time
            results[f"{args.policy}/q_n={q:g}/window={window}"] = res
            sweep_rows.append(sweep_row(q, window, res["summary"], orca_time, args.policy))
            print(sweep_rows[-1], flush=True)
    seconds = time.perf_counter() - start
    both = [
        key
        for key, res in results.items()
        if res.get("meets_norm_targets") and res["extra_time_minus_orca"] < 0
    ]
    verdict = (
        f"Settings that meet the norm targets with less extra time than ORCA: {', '.join(both)}"
        if both
        else "No setting asked meets the norm targets with less extra time than ORCA."
    )
    md = "\n".join(
        [
            f"{args.policy}, {n} agents, {args.cases} cases + reflections (30 % symmetric, "
            f"the rest interacting random), seed {seed}, weights "
            f"{args.weights or 'shipped'}, {seconds / 60:.1f} min."
            + action_set_description(args.action_headings),
            "",
            TABLE_HEADER,
            *reference_rows,
            "",
            f"{args.policy} with its lookahead's q_n and R_norm window (recorded window: "
            f"{recorded if recorded is not None else 'whole horizon'}):",
            "",
            SWEEP_HEADER,
            *sweep_rows,
            "",
            verdict,
        ]
    )
    (out / "norm_tradeoff.md").write_text(md + "\n")
    write_json(
        {"seconds": seconds, "targets": TARGETS, "settings_meeting_both": both, **results},
        out / "norm_tradeoff.json",
    )
    print()
    print(md)
    print(f"\nwrote {out / 'norm_tradeoff.md'} and {out / 'norm_tradeoff.json'}")


if __name__ == "__main__":
    main()
