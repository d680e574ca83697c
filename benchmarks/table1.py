"""Reproduce the paper's Table 1: ORCA, CADRL and SA-CADRL (none / lh / rh) on random
test cases of 2 and 4 agents, each case plus its reflection in the x-axis.

The paper does not publish its test cases. By default they are drawn as the lab's
public generator draws them (gym-collision-avoidance, ``gen_rand_testcases.py``): 30 %
random symmetric cases (head-on swaps and circles, see
:func:`crowdnav_gym.scenarios.symmetric_case`) and 70 % interacting random cases (every
agent's straight run would come within 0.2 m of contact with another's; the paper's ORCA
row, average minimum separation 0.13 m, shows its set is of that kind).
``--symmetric-fraction 0`` gives interacting random cases only; ``--plain`` plain ones.

    python benchmarks/table1.py [--cases 200] [--processes 2] [--out outputs/table1]
        [--policies NAME ...] [--weights NAME=PATH ...] [--action-headings K]

Every agent of a case runs the same policy (as in the paper). Prints our table beside
the paper's figures and writes ``table1.json`` and ``table1.md`` to ``--out``. Any
``--agents`` count runs; the paper has figures for 2 and 4 only, and shows ``-`` for
others. A policy or agent count named twice runs once, in the order first named.
``--weights sa-cadrl-right=runs/mine.pt`` puts your own trained weights in a policy's
row. Each value policy scores its lookahead with the reward its weight file records
(the one it was trained with; see :func:`agents.load_policy`), so weights trained with
another reward than the defaults are scored with theirs; the JSON records each row's,
and the R_norm window its lookahead charges (``norm_window``, from the weight file).
"""

from __future__ import annotations

import argparse
import time
from functools import partial
from pathlib import Path

import agents
from agents.cli import HelpFormatter, description
from agents.evaluation import (
    PAPER,
    TABLE_HEADER,
    action_set_description,
    add_action_headings_argument,
    add_table1_set_arguments,
    benchmark_config,
    cases_or_usage_error,
    evaluate,
    load_policy_or_usage_error,
    markdown_row,
    out_dir_or_usage_error,
    table1_cases,
    table1_set_description,
    write_json,
)
from crowdnav_gym import metrics

LABELS = {
    "orca": "ORCA",
    "cadrl": "CADRL",
    "sa-cadrl-none": "SA-CADRL(none)",
    "sa-cadrl-left": "SA-CADRL(lh)",
    "sa-cadrl-right": "SA-CADRL(rh)",
}

#: Cells of the paper's table that cannot be as printed, with why: quoted as printed all
#: the same, and the note printed under the paper's table where the row is shown.
PAPER_NOTES = {
    (4, "sa-cadrl-right"): "the paper prints SA-CADRL(rh)'s 4-agent 75th percentile as "
    "1.63 s, above its 90th (1.02 s); most likely 0.63 s",
}
#: The paper's cells for an agent count it has no figures for (it has 2 and 4): one "-"
#: per column, so that the markdown row has as many cells as its header.
NO_PAPER = " | ".join(["-"] * 5)


def _norm_split_row(label: str, n: int, res: dict, cases: list) -> str:
    """Norm preference on the symmetric cases and on the random ones, apart: where only
    the convention decides the side, and where geometry and time weigh in too."""
    cells = []
    for symmetric in (True, False):
        picked = [
            metrics.CaseMetrics(**m)
            for m, c in zip(res["cases"], cases, strict=True)
            if c.name.startswith(("random-swap", "random-circle")) == symmetric
        ]
        pref = metrics.summarize(picked)["norm_preference"] if picked else {}
        for kind in ("passing", "crossing", "overtaking"):
            left, right = pref.get(kind, [float("nan")] * 2)
            cells.append("-" if left != left else f"{left:.0f} / {right:.0f}")
    return f"| {n} | {label} | " + " | ".join(cells) + " |"


SPLIT_HEADER = (
    "| agents | method | symmetric: passing L / R | crossing | overtaking | "
    "random: passing L / R | crossing | overtaking |\n|---|---|---|---|---|---|---|---|"
)


def _weights(ap: argparse.ArgumentParser, pairs: list[str]) -> dict[str, str]:
    """``--weights NAME=PATH`` pairs as a dict; argparse errors for a bad name or path."""
    out = {}
    for pair in pairs:
        name, sep, path = pair.partition("=")
        if not sep or not path:
            ap.error(f"--weights {pair!r}: expected NAME=PATH")
        if name not in agents.TRAINED_POLICY_NAMES:
            allowed = ", ".join(agents.TRAINED_POLICY_NAMES)
            ap.error(f"--weights {pair!r}: unknown value policy {name!r}; allowed: {allowed}")
        if not Path(path).is_file():
            ap.error(f"--weights {pair!r}: no such file {path!r}")
        if out.get(name, path) != path:  # which one the row would run is unclear
            ap.error(f"--weights {name}: given twice, {out[name]!r} and {path!r}; allowed: one")
        out[name] = path
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=description(__doc__), formatter_class=HelpFormatter)
    add_table1_set_arguments(ap)
    add_action_headings_argument(ap)
    ap.add_argument(
        "--out", default="outputs/table1", help="folder for table1.json and .md, made if missing"
    )
    ap.add_argument(
        "--policies",
        nargs="+",
        choices=agents.POLICY_NAMES,
        default=list(agents.POLICY_NAMES),
        metavar="NAME",
        help="rows to run, by policy name",
    )
    ap.add_argument(
        "--weights",
        action="append",
        default=[],
        metavar="NAME=PATH",
        help="weight file for a value policy instead of the shipped one (repeatable)",
    )
    args = ap.parse_args()
    # A repeated name would run (and print) the same row twice and keep only one in the
    # JSON; run each once, in the order given, and record the lists as run.
    args.policies = list(dict.fromkeys(args.policies))
    args.agents = list(dict.fromkeys(args.agents))
    weights = _weights(ap, args.weights)
    unused = sorted(set(weights) - set(args.policies))
    if unused:
        ap.error(f"--weights for {', '.join(unused)}, which --policies leaves out")
    configs = {n: benchmark_config(args, n) for n in args.agents}
    # Every weight file is loaded for every agent count before the first row runs, so
    # that one it cannot use (corrupt, or for another norm or network) stops the run now
    # rather than as a traceback after the rows before it.
    for name, path in weights.items():
        for config in configs.values():
            load_policy_or_usage_error(ap, f"--weights {name}", name, config, path)
    out = out_dir_or_usage_error(ap, f"--out {args.out}", args.out)
    # Every set is drawn before the first row, so that an agent count the area cannot
    # place is a usage error now, not a traceback after the rows before it.
    test_sets = {
        n: cases_or_usage_error(ap, f"--agents {n}", partial(table1_cases, args, n, config))
        for n, config in configs.items()
    }
    results, rows, paper_rows, split_rows, paper_notes = {}, [], [], [], []
    start = time.perf_counter()
    print(TABLE_HEADER, flush=True)  # the rows follow as they are measured
    for n, config in configs.items():
        cases = test_sets[n]
        for name in args.policies:
            path = weights.get(name)
            if name != "orca" and path is None and not agents.weights_path(name).exists():
                print(f"skipping {name}: no shipped weights")
                continue
            t0 = time.perf_counter()
            res = evaluate(
                name, cases, config, processes=args.processes, seed=args.seed, weights=path
            )
            res["seconds"] = round(time.perf_counter() - t0, 1)
            res["weights"] = path
            if name != "orca":
                policy = agents.load_policy(name, config, path)
                res["lookahead_reward"] = policy.config.reward()
                res["norm_window"] = policy.lookahead.norm_window
            results[f"{n}-agents/{name}"] = res
            method = LABELS[name] + (" minimax" if name == "cadrl" and n > 2 else "")
            label = method + (f" ({path})" if path else "")
            rows.append(markdown_row(label, n, res["summary"]))
            split_rows.append(_norm_split_row(label, n, res, cases))
            paper_rows.append(f"| {n} | {method} | {PAPER.get((n, name), NO_PAPER)} |")
            if (n, name) in PAPER_NOTES:
                paper_notes.append(f"- {n} agents, {LABELS[name]}: {PAPER_NOTES[(n, name)]}.")
            print(rows[-1], flush=True)
    seconds = time.perf_counter() - start
    md = "\n".join(
        [
            f"Ours: {table1_set_description(args, seconds)}"
            + action_set_description(args.action_headings),
            "",
            TABLE_HEADER,
            *rows,
            "",
            "Norm preference (%) on the symmetric cases and on the random cases apart:",
            "",
            SPLIT_HEADER,
            *split_rows,
            "",
            "Paper (Chen et al., IROS 2017, Table 1):",
            "",
            "| agents | method | extra time (s) | min sep (m) | passing | crossing | overtaking |",
            "|---|---|---|---|---|---|---|",
            *paper_rows,
            *([""] + paper_notes if paper_notes else []),
        ]
    )
    (out / "table1.md").write_text(md + "\n")
    write_json(
        {
            "args": vars(args),
            "seconds": seconds,
            "results": {
                k: {
                    "summary": v["summary"],
                    "seconds": v["seconds"],
                    "weights": v["weights"],
                    "lookahead_reward": v.get("lookahead_reward"),
                    "norm_window": v.get("norm_window"),
                }
                for k, v in results.items()
            },
        },
        out / "table1.json",
    )
    print("\n" + md)


if __name__ == "__main__":
    main()
