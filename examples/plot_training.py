"""Plot the training curves kept in weight records (``agents/weights/*.json``).

    python examples/plot_training.py [records ...] [--out agents/weights/training.png]

One panel per record: validation success and collision rates, and the right-handed
share of passing, crossing and overtaking, against Algorithm 1 episodes.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

WEIGHTS = Path(__file__).resolve().parents[1] / "agents" / "weights"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("records", nargs="*", type=Path)
    ap.add_argument("--out", type=Path, default=WEIGHTS / "training.png")
    args = ap.parse_args()
    records = args.records or sorted(WEIGHTS.glob("*.json"))
    if not records:
        raise SystemExit("no training records found")
    fig = Figure(figsize=(4.2 * len(records), 3.4), dpi=90)
    FigureCanvasAgg(fig)
    for i, path in enumerate(records):
        rec = json.loads(path.read_text())
        curve = rec["training_curve"]
        ep = [c["episode"] for c in curve]
        ax = fig.add_subplot(1, len(records), i + 1)
        ax.plot(ep, [c["success_rate"] for c in curve], label="success %")
        ax.plot(ep, [c["collision_rate"] for c in curve], label="collision %")
        for kind in ("passing", "crossing", "overtaking"):
            ax.plot(
                ep,
                [c["norm_preference"][kind][1] for c in curve],
                ls="--",
                label=f"{kind} right-handed %",
            )
        ax.set_title(path.stem)
        ax.set_xlabel("episode")
        ax.set_ylim(-2, 102)
        if i == 0:
            ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
