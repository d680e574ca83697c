"""Reproduce the paper's Table 1: ORCA, CADRL and SA-CADRL (none / lh / rh) on random
test cases of 2 and 4 agents, each case plus its reflection in the x-axis.

The cases are interacting random cases by default (every agent's straight run would
come within 0.2 m of contact with another's): the paper's ORCA row (average minimum
separation 0.13 m) shows its test set is of that kind. ``--plain`` uses plain ones.

    python benchmarks/table1.py [--cases 200] [--processes 2] [--out outputs/table1]

Every agent of a case runs the same policy (as in the paper). Prints our table beside
the paper's figures and writes ``table1.json`` and ``table1.md`` to ``--out``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import agents
from agents.evaluation import TABLE_HEADER, evaluate, markdown_row, write_json
from crowdnav_gym import scenarios
from crowdnav_gym.config import CrowdNavConfig

LABELS = {
    "orca": "ORCA",
    "cadrl": "CADRL",
    "sa-cadrl-none": "SA-CADRL(none)",
    "sa-cadrl-left": "SA-CADRL(lh)",
    "sa-cadrl-right": "SA-CADRL(rh)",
}

# Chen et al., IROS 2017, Table 1: extra time avg/75th/90th, min sep 10th/avg,
# passing, crossing, overtaking [left / right] %.
PAPER = {
    (2, "orca"): "0.46 / 0.49 / 0.82 | 0.108 / 0.131 | 45 / 55 | 51 / 49 | 50 / 50",
    (2, "cadrl"): "0.25 / 0.30 / 0.47 | 0.153 / 0.189 | 37 / 63 | 38 / 62 | 43 / 57",
    (2, "sa-cadrl-none"): "0.27 / 0.28 / 0.54 | 0.169 / 0.189 | 10 / 90 | 32 / 68 | 63 / 37",
    (2, "sa-cadrl-left"): "0.30 / 0.36 / 0.67 | 0.163 / 0.192 | 98 / 2 | 85 / 15 | 86 / 14",
    (2, "sa-cadrl-right"): "0.31 / 0.38 / 0.69 | 0.168 / 0.199 | 2 / 98 | 15 / 85 | 17 / 83",
    (4, "orca"): "0.86 / 1.14 / 1.80 | 0.106 / 0.125 | 46 / 54 | 50 / 50 | 48 / 52",
    (4, "cadrl"): "0.41 / 0.54 / 0.76 | 0.096 / 0.173 | 31 / 69 | 41 / 59 | 46 / 54",
    (4, "sa-cadrl-none"): "0.44 / 0.63 / 0.85 | 0.162 / 0.183 | 33 / 67 | 33 / 67 | 62 / 38",
    (4, "sa-cadrl-left"): "0.49 / 0.69 / 1.00 | 0.155 / 0.178 | 83 / 17 | 67 / 33 | 73 / 27",
    (4, "sa-cadrl-right"): "0.46 / 1.63 / 1.02 | 0.155 / 0.180 | 12 / 88 | 29 / 71 | 30 / 70",
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=200, help="random cases (plus reflections)")
    ap.add_argument("--agents", type=int, nargs="+", default=[2, 4])
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--seed", type=int, default=2017)
    ap.add_argument("--out", default="outputs/table1")
    ap.add_argument(
        "--plain",
        action="store_true",
        help="plain random cases instead of interacting ones (see "
        "crowdnav_gym.scenarios.random_case)",
    )
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results, rows, paper_rows = {}, [], []
    start = time.perf_counter()
    for n in args.agents:
        config = CrowdNavConfig(num_agents=n, num_slots=3)
        cases = scenarios.test_set(
            args.cases, n, seed=args.seed + n, config=config, interacting=not args.plain
        )
        for name in agents.POLICY_NAMES:
            if name != "orca" and not agents.weights_path(name).exists():
                print(f"skipping {name}: no shipped weights")
                continue
            t0 = time.perf_counter()
            res = evaluate(name, cases, config, processes=args.processes, seed=args.seed)
            res["seconds"] = round(time.perf_counter() - t0, 1)
            results[f"{n}-agents/{name}"] = res
            label = LABELS[name] + (" minimax" if name == "cadrl" and n > 2 else "")
            rows.append(markdown_row(label, n, res["summary"]))
            paper_rows.append(f"| {n} | {LABELS[name]} | {PAPER[(n, name)]} |")
            print(rows[-1], flush=True)
    seconds = time.perf_counter() - start
    md = "\n".join(
        [
            f"Ours: {args.cases} {'plain' if args.plain else 'interacting'} random cases + "
            f"reflections per agent count, seed {args.seed}, {seconds / 60:.1f} min.",
            "",
            TABLE_HEADER,
            *rows,
            "",
            "Paper (Chen et al., IROS 2017, Table 1):",
            "",
            "| agents | method | extra time (s) | min sep (m) | passing | crossing | overtaking |",
            "|---|---|---|---|---|---|---|",
            *paper_rows,
        ]
    )
    (out / "table1.md").write_text(md + "\n")
    write_json(
        {
            "args": vars(args),
            "seconds": seconds,
            "results": {
                k: {"summary": v["summary"], "seconds": v["seconds"]} for k, v in results.items()
            },
        },
        out / "table1.json",
    )
    print("\n" + md)


if __name__ == "__main__":
    main()
