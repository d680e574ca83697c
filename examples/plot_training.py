"""Plot the training curves kept in weight records (``agents/weights/*.json``).

    python examples/plot_training.py [records ...] [--out outputs/training.png]

One panel per record: validation success and collision rates, and the right-handed
share of passing, crossing and overtaking, against Algorithm 1 episodes.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from agents.cli import HelpFormatter, description
from agents.json_records import read_json

WEIGHTS = Path(__file__).resolve().parents[1] / "agents" / "weights"
#: The picture written unless ``--out`` names another: not the shipped figure in
#: agents/weights, which git tracks. Its folder is made if missing.
OUT = "outputs/training.png"


KINDS = ("passing", "crossing", "overtaking")
#: Curves of at most this many validations are drawn with a marker at each: a line
#: through one point draws nothing, and a few are easier read as points. Longer curves
#: stay plain lines, which markers would clutter.
MARKED_UP_TO = 12


def main() -> None:
    ap = argparse.ArgumentParser(description=description(__doc__), formatter_class=HelpFormatter)
    ap.add_argument(
        "records",
        nargs="*",
        type=Path,
        help="the .json records of training runs; default: the shipped agents/weights/*.json",
    )
    # A string, not a Path: Path("") is the current folder, and the message should
    # name what was typed.
    ap.add_argument(
        "--out",
        default=OUT,
        help="picture to write, in an existing folder (the default's is made if missing); "
        "--out agents/weights/training.png (from the repo root) regenerates the shipped figure",
    )
    args = ap.parse_args()
    records = args.records or sorted(WEIGHTS.glob("*.json"))
    if not records:
        raise SystemExit("no training records found")
    # Everything is read and checked before anything is drawn or written.
    curves = [read_curve(path, ap) for path in records]
    if args.out == OUT:
        try:
            Path(OUT).parent.mkdir(parents=True, exist_ok=True)
        except OSError:
            pass  # check_out names what is in the way
    out = check_out(args.out, ap)
    fig = build_figure(records, curves)
    fig.savefig(out)
    print(f"wrote {out}")


def build_figure(records: list[Path], curves: list[list[dict[str, Any]]]) -> Figure:
    """One panel per record, titled with its file's name, of the curves read from it."""
    if len(records) != len(curves) or not records:
        raise ValueError(
            f"build_figure: {len(records)} records and {len(curves)} curves; allowed: one "
            "curve per record, at least one"
        )
    fig = Figure(figsize=(4.2 * len(records), 3.4), dpi=90)
    FigureCanvasAgg(fig)
    for i, (path, curve) in enumerate(zip(records, curves, strict=True)):
        ax = fig.add_subplot(1, len(records), i + 1)
        draw_curve(ax, curve)
        ax.set_title(path.stem)
        if i == 0:
            ax.legend(fontsize=6)
    fig.tight_layout()
    return fig


def draw_curve(ax: Axes, curve: list[dict[str, Any]]) -> None:
    """The rates of the validations in ``curve`` (percent) against their episode."""
    ep = [c["episode"] for c in curve]
    style = {"marker": "o", "markersize": 4} if len(curve) <= MARKED_UP_TO else {}
    ax.plot(ep, [c["success_rate"] for c in curve], label="success %", **style)
    ax.plot(ep, [c["collision_rate"] for c in curve], label="collision %", **style)
    for kind in KINDS:
        ax.plot(
            ep,
            [c["norm_preference"][kind][1] for c in curve],
            ls="--",
            label=f"{kind} right-handed %",
            **style,
        )
    ax.set_xlabel("episode")
    ax.set_ylim(-2, 102)
    # Episodes are whole: no tick at 24.5.
    ax.xaxis.set_major_locator(MaxNLocator(nbins="auto", steps=[1, 2, 2.5, 5, 10], integer=True))
    if not ep:
        # Trained for less than one validation period: say so, with no made-up episodes.
        ax.text(0.5, 0.5, "no validation yet", ha="center", va="center", transform=ax.transAxes)
        ax.set_xticks([])
    elif min(ep) == max(ep):
        # matplotlib's own limits for one episode are a sliver around it (24 to 26):
        # from the start of training instead, with the point in the middle.
        half = max(abs(ep[0]), 1)
        ax.set_xlim(ep[0] - half, ep[0] + half)


def read_curve(path: Path, ap: argparse.ArgumentParser) -> list[dict[str, Any]]:
    """The training curve of the record at ``path``, or a usage error naming why it has
    none (each of these was once a traceback)."""
    allowed = "the .json record written beside a weight file (e.g. agents/weights/cadrl.json)"
    try:
        rec = read_json(path)
    except ValueError as e:
        ap.error(f"{e}; allowed: {allowed}")
    curve = rec.get("training_curve") if isinstance(rec, dict) else None
    if not isinstance(curve, list):
        ap.error(f"record {path} has no training_curve list; allowed: {allowed}")
    for i, c in enumerate(curve):
        if not _is_validation(c):
            ap.error(
                f"record {path}: training_curve[{i}] is not a validation (episode, "
                "success_rate, collision_rate and norm_preference of passing, crossing and "
                f"overtaking); allowed: {allowed}"
            )
    return curve


def _is_validation(c: Any) -> bool:
    if not isinstance(c, dict) or not {"episode", "success_rate", "collision_rate"} <= set(c):
        return False
    pref = c.get("norm_preference")
    return isinstance(pref, dict) and all(
        isinstance(pref.get(kind), list) and len(pref[kind]) == 2 for kind in KINDS
    )


def check_out(out: str, ap: argparse.ArgumentParser) -> Path:
    """``--out`` as a path, or a usage error: matplotlib would fail on a missing folder
    or an unknown format only after drawing, and given a folder or no extension it
    writes <out>.png instead."""
    formats = FigureCanvasAgg.get_supported_filetypes()
    exts = ", ".join(f".{f}" for f in sorted(formats))
    path = Path(out)
    if not out:
        ap.error(f"--out is empty; allowed: a picture path ending in one of {exts}")
    if out.endswith(("/", os.sep)) or path.is_dir():
        ap.error(
            f"--out {out} is a folder; allowed: a picture path, e.g. {path / 'training.png'}, "
            f"ending in one of {exts}"
        )
    if path.suffix[1:].lower() not in formats:
        what = f"format {path.suffix!r} cannot be written" if path.suffix else "no extension"
        ap.error(f"--out {out}: {what}; allowed: a picture path ending in one of {exts}")
    if not path.parent.is_dir():
        why = "is a file, not a folder" if path.parent.exists() else "does not exist"
        ap.error(f"--out {out}: {path.parent} {why}; allowed: a picture path in an existing folder")
    return path


if __name__ == "__main__":
    main()
