"""Retrain a shipped policy from its record, phase by phase, with this checkout's code.

    python examples/retrain_shipped.py sa-cadrl-right --out runs/retrained
    python benchmarks/table1.py --weights sa-cadrl-right=runs/retrained/sa-cadrl-right.pt

Each shipped weight file's record (``agents/weights/NAME.json``) lists the training
phases that made it (``phases``: episodes, command, commit, time). This runs those
commands of ``examples/train_sa_cadrl.py`` in turn on one output file, each phase
resuming the checkpoint of the one before, with the record's acting lookahead
(``--lookahead-norm-penalty``, ``--lookahead-norm-window``) on every phase, so that the
retrained file acts as the shipped one does. It writes ``OUT/NAME.pt`` with its record
and checkpoint, the record's ``phases`` listing this run's. Run the same command again
after a kill and it carries on: phases the record shows done are skipped and the
checkpoint resumes the one that was running.

The weights match the shipped ones bit for bit only at the commit the record names;
with later code the rollouts differ and so do the weights. ``--record`` replays any
record, a run of one command (no ``phases``) included.
"""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from agents import POLICY_NAMES, weights_path
from agents.cli import HelpFormatter, description
from agents.json_records import dumps, read_json

TRAIN_SCRIPT = Path(__file__).resolve().with_name("train_sa_cadrl.py")
#: The shipped policies that were trained (ORCA has no weights).
TRAINED = tuple(n for n in POLICY_NAMES if n != "orca")
#: Flags of the record's commands that name where the run wrote; replaced by ``--out``'s.
_PLACE_FLAGS = ("--out", "--tensorboard")


def read_record(path: Path) -> dict[str, Any]:
    """The training record at ``path``; ``ValueError`` naming the file when it cannot be
    read as one (:func:`agents.json_records.read_json`, or without a command)."""
    record = read_json(path)
    if not isinstance(record, dict) or not isinstance(record.get("command"), str):
        raise ValueError(f"record {path} is not a training record (no 'command')")
    return record


def phases_of(record: dict[str, Any]) -> list[tuple[int, int, list[str]]]:
    """The record's phases as (first episode, last episode, arguments of
    ``train_sa_cadrl.py``); a record without ``phases`` is one phase, its command."""
    # One command trains from episode 0 when no checkpoint is there, resumed or not.
    listed = record.get("phases") or [
        {"episodes": [0, record.get("episodes")], "command": record["command"]}
    ]
    out = []
    for i, phase in enumerate(listed):
        try:
            argv = shlex.split(phase["command"])
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"phase {i} of the record has no readable command: {phase!r}") from e
        if not argv or Path(argv[0]).name != TRAIN_SCRIPT.name:
            raise ValueError(
                f"phase {i} of the record runs {argv[:1]}; allowed: {TRAIN_SCRIPT.name}"
            )
        try:
            first, last = (int(e) for e in phase["episodes"])
        except (KeyError, TypeError, ValueError):
            raise ValueError(
                f"phase {i} of the record: episodes {phase.get('episodes')!r}; allowed: "
                "[first, last], two whole numbers"
            ) from None
        out.append((first, last, argv[1:]))
    return out


def _without(argv: list[str], flags: tuple[str, ...]) -> list[str]:
    """``argv`` without each of ``flags`` and its value (``--flag v`` or ``--flag=v``)."""
    out, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg in flags:
            skip = True
        elif not arg.startswith(tuple(f + "=" for f in flags)):
            out.append(arg)
    return out


def acting_flags(record: dict[str, Any]) -> list[str]:
    """The flags that give the retrained file the record's acting lookahead."""
    flags = []
    q = (record.get("lookahead_reward") or {}).get("norm_penalty")
    if q is not None:
        flags += ["--lookahead-norm-penalty", repr(float(q))]
    window = (record.get("lookahead") or {}).get("norm_window")
    if window is not None:
        flags += ["--lookahead-norm-window", repr(float(window))]
    return flags


def plan(record: dict[str, Any], out: Path) -> list[tuple[int, int, list[str]]]:
    """Each phase's episodes and its ``train_sa_cadrl.py`` arguments, writing to ``out``."""
    acting = acting_flags(record)
    own = ("--lookahead-norm-penalty", "--lookahead-norm-window")
    return [
        (first, last, [*_without(argv, _PLACE_FLAGS + own), "--out", str(out), *acting])
        for first, last, argv in phases_of(record)
    ]


def retrain(record: dict[str, Any], out: Path, dry_run: bool = False) -> dict[str, Any] | None:
    """Run the record's phases on ``out`` (see the module's docstring); the new record, or
    None for ``dry_run``, which only prints the commands."""
    steps = plan(record, out)
    written = out.with_suffix(".json")
    for first, last, argv in steps:
        done = read_record(written) if written.exists() else None
        if done is not None and int(done.get("episodes") or 0) >= last:
            print(f"phase {first}-{last}: done ({written} at episode {done['episodes']})")
            continue
        command = [sys.executable, str(TRAIN_SCRIPT), *argv]
        print(f"phase {first}-{last}: {shlex.join(command[1:])}", flush=True)
        if dry_run:
            continue
        start = time.perf_counter()
        subprocess.run(command, check=True)
        new = read_record(written)
        new["phases"] = [
            *((done or {}).get("phases") or []),
            {
                "episodes": [first, last],
                "command": new["command"],
                "commit": new["commit"],
                "seconds": round(time.perf_counter() - start, 1),
                "episodes_per_minute": new.get("episodes_per_minute"),
            },
        ]
        written.write_text(dumps(new, default=str))
    return None if dry_run else read_record(written)


def main() -> None:
    ap = argparse.ArgumentParser(description=description(__doc__), formatter_class=HelpFormatter)
    ap.add_argument(
        "names",
        nargs="*",
        metavar="NAME",
        help=f"shipped policies to retrain, of {', '.join(TRAINED)}",
    )
    ap.add_argument("--record", type=Path, help="replay this training record instead")
    ap.add_argument("--out", type=Path, required=True, help="folder for the retrained files")
    ap.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    a = ap.parse_args()
    if bool(a.names) == (a.record is not None):
        ap.error("give shipped policy names or --record, one of the two")
    unknown = [n for n in a.names if n not in TRAINED]
    if unknown:
        ap.error(f"unknown policy {', '.join(unknown)}; allowed: {', '.join(TRAINED)}")
    if a.out.exists() and not a.out.is_dir():
        ap.error(f"--out {a.out}: not a folder")
    jobs = (
        [(a.record.stem, a.record)]
        if a.record is not None
        else [(n, weights_path(n).with_suffix(".json")) for n in dict.fromkeys(a.names)]
    )
    try:
        # Every record is read and planned before the first phase runs.
        records = [(name, read_record(path)) for name, path in jobs]
        for _, record in records:
            plan(record, a.out / "x.pt")
    except ValueError as e:
        ap.error(str(e))
    if not a.dry_run:
        a.out.mkdir(parents=True, exist_ok=True)
    for name, record in records:
        try:
            retrain(record, a.out / f"{name}.pt", dry_run=a.dry_run)
        except subprocess.CalledProcessError as e:
            sys.exit(f"{name}: a training phase failed (exit status {e.returncode})")


if __name__ == "__main__":
    main()
