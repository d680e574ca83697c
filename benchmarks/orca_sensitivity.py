"""ORCA's Table 1 row across its parameters, on Table 1's cases.

The paper gives ORCA's figures (its Table 1's first rows) but not its parameters. The
baseline here runs RVO2's (10 m neighbour distance, 10 neighbours, 5 s time horizon)
with a 0.1 m safety margin added to each radius (:data:`agents.orca.BASELINE_MARGIN`),
so that ORCA keeps the 0.2 m separation the learned policies are rewarded for. How much
"below ORCA" means depends on that choice: this benchmark runs ORCA with each time
horizon and margin asked, on the test sets and seeds of ``benchmarks/table1.py``, and
prints each row beside the paper's ORCA row.

    python benchmarks/orca_sensitivity.py [--time-horizons 0.5 1 2 5 10]
        [--margins 0.05 0.1] [--agents 2 4] [--cases 200] [--seed 2017]
        [--processes 2] [--table1 outputs/table1/table1.json]
        [--out outputs/orca_sensitivity]

``--table1`` reads the JSON that ``benchmarks/table1.py`` wrote for the same cases and
seed, and names, for each setting, the learned policies whose average extra time is
below that ORCA's. The obstacle time horizon stays RVO2's 5 s (Table 1 has no walls).
Writes ``orca_sensitivity.json`` and ``orca_sensitivity.md`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from functools import partial
from pathlib import Path
from typing import Any

from agents import TRAINED_POLICY_NAMES
from agents.cli import HelpFormatter, description, number
from agents.evaluation import (
    DEFAULT_ACTION_HEADINGS,
    PAPER,
    TABLE_HEADER,
    action_set_description,
    add_table1_set_arguments,
    cases_or_usage_error,
    evaluate,
    markdown_row,
    out_dir_or_usage_error,
    table1_cases,
    table1_set_description,
    write_json,
)
from agents.orca import BASELINE_MARGIN
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.orca import ORCAParams

#: The baseline's own setting (time horizon s, margin m), marked in the table.
OURS = (ORCAParams().time_horizon, BASELINE_MARGIN)
#: The paper's ORCA rows: extra time avg/75th/90th (s), min separation 10th/avg (m), per
#: agent count (its Table 1 has 2 and 4).
PAPER_ORCA = {
    n: " | ".join(cells.split(" | ")[:2]) for (n, name), cells in PAPER.items() if name == "orca"
}
#: The arguments of table1.py that decide its test sets and seeds: a --table1 file run
#: with others scored other cases.
SAME_CASES = ("cases", "seed", "plain", "symmetric_fraction")
BELOW_HEADER = (
    "| agents | ORCA time horizon (s) | margin (m) | ORCA extra time (s) | "
    "learned policies below it |\n|---|---|---|---|---|"
)


def label(horizon: float, margin: float) -> str:
    ours = " (ours)" if (horizon, margin) == OURS else ""
    return f"ORCA, {horizon:g} s, {margin:g} m{ours}"


def learned_times(
    ap: argparse.ArgumentParser, path: str, args: argparse.Namespace
) -> tuple[dict, Any]:
    """``{(agents, policy): average extra time}`` from table1.py's JSON at ``path``, and
    the value policies' action headings it records (a file from before
    ``--action-headings`` ran the default); a usage error if it cannot be read, or was
    run on other cases than this run's."""
    what = f"--table1 {path}"
    try:
        record = json.loads(Path(path).read_text())
        ran, results = record["args"], record["results"]
    except FileNotFoundError:
        ap.error(f"{what}: no such file; write it with benchmarks/table1.py --out DIR")
    except (OSError, ValueError, KeyError, TypeError) as err:
        ap.error(f"{what}: not a table1.json written by benchmarks/table1.py ({err})")
    for key in SAME_CASES:
        if ran.get(key) != getattr(args, key):
            ap.error(
                f"{what}: run with {key} {ran.get(key)!r}, this run with {getattr(args, key)!r}; "
                f"allowed: a table1.json of the same cases ({', '.join(SAME_CASES)} equal)"
            )
    times = {}
    try:
        for n in args.agents:
            for name in TRAINED_POLICY_NAMES:
                entry = results.get(f"{n}-agents/{name}")
                # null where no case of the row succeeded: no average to compare.
                if entry is not None and entry["summary"]["extra_time_avg"] is not None:
                    times[n, name] = float(entry["summary"]["extra_time_avg"])
    except (AttributeError, KeyError, TypeError, ValueError) as err:
        ap.error(f"{what}: a row without an average extra time ({err!r})")
    if not times:
        ap.error(f"{what}: holds no learned policy's row for agents {args.agents}")
    return times, ran.get("action_headings", DEFAULT_ACTION_HEADINGS)


def below(orca_time: float, n: int, times: dict) -> str:
    """The learned policies of ``times`` at ``n`` agents whose average extra time is
    below ``orca_time``: "none", or "-" where ``times`` holds no row for ``n`` agents."""
    ran = {name: t for (m, name), t in times.items() if m == n}
    names = [name for name, t in ran.items() if t < orca_time]
    return ", ".join(names) if names else ("none" if ran else "-")


def main() -> None:
    ap = argparse.ArgumentParser(description=description(__doc__), formatter_class=HelpFormatter)
    ap.add_argument(
        "--time-horizons",
        type=number(0.0, 100.0, lo_open=True, unit="s"),
        nargs="+",
        default=[0.5, 1.0, 2.0, 5.0, 10.0],
        metavar="S",
        help="ORCA's time horizons to run (s)",
    )
    ap.add_argument(
        "--margins",
        type=number(0.0, 1.0, unit="m"),
        nargs="+",
        default=[0.05, BASELINE_MARGIN],
        metavar="M",
        help="safety margins added to each radius (m); 0 lets ORCA drive agents into contact",
    )
    # Table 1's own test sets and seeds, so that a table1.json can be set beside them.
    add_table1_set_arguments(ap)
    ap.add_argument(
        "--table1",
        default=None,
        metavar="JSON",
        help="table1.json of benchmarks/table1.py on the same cases, to compare against",
    )
    ap.add_argument(
        "--out",
        default="outputs/orca_sensitivity",
        help="folder for orca_sensitivity.json and .md, made if missing",
    )
    args = ap.parse_args()
    # A value named twice would run the same row twice under one JSON key; once each.
    args.time_horizons = list(dict.fromkeys(args.time_horizons))
    args.margins = list(dict.fromkeys(args.margins))
    args.agents = list(dict.fromkeys(args.agents))
    times, headings = learned_times(ap, args.table1, args) if args.table1 else ({}, None)
    out = out_dir_or_usage_error(ap, f"--out {args.out}", args.out)
    # Drawn before the first row, as in table1.py: an agent count the area cannot place
    # is a usage error before any episode.
    test_sets = {}
    for n in args.agents:
        config = CrowdNavConfig(num_agents=n, num_slots=3)
        draw = partial(table1_cases, args, n, config)
        test_sets[n] = config, cases_or_usage_error(ap, f"--agents {n}", draw)

    start = time.perf_counter()
    results: dict[str, Any] = {}
    rows, below_rows = [], []
    print(TABLE_HEADER, flush=True)
    for n, (config, cases) in test_sets.items():
        for horizon in args.time_horizons:
            for margin in args.margins:
                params = ORCAParams(time_horizon=horizon, safety_margin=margin)
                res = evaluate(
                    "orca",
                    cases,
                    config,
                    processes=args.processes,
                    seed=args.seed,
                    policy_options={"orca_params": params},
                )
                summary = res["summary"]
                results[f"{n}-agents/time_horizon={horizon:g}/margin={margin:g}"] = summary
                rows.append(markdown_row(label(horizon, margin), n, summary))
                print(rows[-1], flush=True)
                if times:
                    te = summary["extra_time_avg"]
                    below_rows.append(
                        f"| {n} | {horizon:g} | {margin:g} | {te:.2f} | {below(te, n, times)} |"
                    )
    seconds = time.perf_counter() - start
    paper = [f"| {n} | {PAPER_ORCA.get(n, '- | -')} |" for n in args.agents]
    md = [
        f"ORCA on {table1_set_description(args, seconds)}",
        "",
        TABLE_HEADER,
        *rows,
        "",
        "Paper (Chen et al., IROS 2017, Table 1), ORCA:",
        "",
        "| agents | extra time avg / 75th / 90th (s) | min sep 10th / avg (m) |",
        "|---|---|---|",
        *paper,
    ]
    if times:
        against = f"Against {args.table1}:{action_set_description(headings)}"
        md += ["", against, "", BELOW_HEADER, *below_rows]
    text = "\n".join(md)
    (out / "orca_sensitivity.md").write_text(text + "\n")
    write_json(
        {
            "args": vars(args),
            "seconds": seconds,
            "results": results,
            "learned_extra_time": {f"{n}-agents/{name}": t for (n, name), t in times.items()},
            "learned_action_headings": headings,
        },
        out / "orca_sensitivity.json",
    )
    print()
    print(text)
    print(f"\nwrote {out / 'orca_sensitivity.md'} and {out / 'orca_sensitivity.json'}")


if __name__ == "__main__":
    main()
