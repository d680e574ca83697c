"""Retrain a shipped policy from its record, phase by phase, with this checkout's code.

    python examples/retrain_shipped.py sa-cadrl-right --out runs/retrained
    python benchmarks/table1.py --weights sa-cadrl-right=runs/retrained/sa-cadrl-right.pt

Each shipped weight file's record (``agents/weights/NAME.json``) lists the training
phases that made it (``phases``: episodes, command, commit, time). This runs those
commands of ``examples/train_sa_cadrl.py`` in turn on one output file, each phase
resuming the checkpoint of the one before, with the record's acting lookahead
(``--lookahead-norm-penalty``, ``--lookahead-norm-window``) on every phase, so that the
retrained file acts as the shipped one does. It writes ``OUT/NAME.pt`` with its record
and checkpoint (the record's ``phases``, as the training script keeps them, listing this
run's), and ``OUT/NAME.replay.json``, the replay's log. Run the same command again
after a kill and it carries on: phases the log shows done are skipped and the checkpoint
resumes the one that was running. A folder holding NAME's files from another run, or a
log of another plan, is refused before anything runs, as is a record whose phases do not
follow on from episode 0 or whose commands do not parse.

A replay repeats the shipped run bit for bit only with the commit the record names and
the same software and processor; with later code the rollouts differ and so do the
weights. ``--record`` replays any record, a run of one command (no ``phases``)
included.
"""

from __future__ import annotations

import argparse
import functools
import runpy
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any, NoReturn

from agents import TRAINED_POLICY_NAMES, weights_path
from agents.cli import HelpFormatter, description
from agents.json_records import read_json, write_json
from agents.lookahead import check_norm_window
from agents.paths import file_in_the_way
from crowdnav_gym.config import CrowdNavConfig, is_integer, is_number

TRAIN_SCRIPT = Path(__file__).resolve().with_name("train_sa_cadrl.py")
TRAINED = TRAINED_POLICY_NAMES
#: Flags of the record's commands that name where the run wrote; replaced by ``--out``'s.
_PLACE_FLAGS = ("--out", "--tensorboard")


def read_record(path: Path) -> dict[str, Any]:
    """The training record at ``path``; ``ValueError`` naming the file when it cannot be
    read as one (:func:`agents.json_records.read_json`, or without a command)."""
    record = read_json(path)
    if not isinstance(record, dict) or not isinstance(record.get("command"), str):
        raise ValueError(f"record {path} is not a training record (no 'command')")
    return record


def _raise(message: str) -> NoReturn:
    raise ValueError(message)


@functools.cache
def _train_parser() -> Any:
    return runpy.run_path(str(TRAIN_SCRIPT))["parser"]


def _train_args(argv: list[str], where: str) -> argparse.Namespace:
    """``argv`` parsed as ``train_sa_cadrl.py`` parses it, abbreviations refused (a
    shortened ``--out`` would escape the replacement); ``ValueError`` naming ``where``."""
    ap = _train_parser()()
    ap.allow_abbrev = False
    ap.error = lambda message: _raise(f"{where}: {message}")  # type: ignore[method-assign]
    return ap.parse_args(argv)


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
    """The flags that give the retrained file the record's acting lookahead; ``ValueError``
    naming the record's field where it is not a value the training script takes (checked
    here, so that a dry run refuses it and a real one fails before its first phase)."""
    flags = []
    for key, field, flag, check in (
        ("lookahead_reward", "norm_penalty", "--lookahead-norm-penalty", _check_norm_penalty),
        ("lookahead", "norm_window", "--lookahead-norm-window", check_norm_window),
    ):
        part = record.get(key) or {}
        if not isinstance(part, dict):
            raise ValueError(f"the record's {key}: {part!r}; allowed: an object")
        value = part.get(field)
        if value is not None and not is_number(value):
            raise ValueError(f"the record's {key}.{field}: {value!r}; allowed: a number")
        if value is not None:
            try:
                check(value)
            except ValueError as e:
                raise ValueError(f"the record's {key}.{field}: {e}") from None
            flags += [flag, repr(float(value))]
    return flags


def _check_norm_penalty(value: float) -> None:
    CrowdNavConfig(norm_penalty=value)  # its ValueError names the range


def plan(record: dict[str, Any], out: Path) -> list[tuple[int, int, list[str]]]:
    """Each phase's first and last episode and its ``train_sa_cadrl.py`` arguments,
    writing to ``out``; a record without ``phases`` is one phase, its command, from
    episode 0. ``ValueError`` naming the phase where the record cannot be replayed: its
    command is not the training script's or does not parse, its ``--episodes`` is not
    its last episode, or it does not start where the phase before it ended."""
    listed = record.get("phases")
    if listed is None:
        listed = [{"episodes": [0, record.get("episodes")], "command": record["command"]}]
    if not isinstance(listed, list) or not listed:
        raise ValueError(f"the record's phases: {listed!r}; allowed: a list of phases")
    acting, own = acting_flags(record), ("--lookahead-norm-penalty", "--lookahead-norm-window")
    steps, previous = [], 0
    for i, phase in enumerate(listed):
        command = phase.get("command") if isinstance(phase, dict) else None
        if not isinstance(command, str):
            raise ValueError(f"phase {i} of the record has no command: {phase!r}")
        try:
            argv = shlex.split(command)
        except ValueError as e:
            raise ValueError(f"phase {i} of the record: command {command!r}: {e}") from None
        if not argv or Path(argv[0]).name != TRAIN_SCRIPT.name:
            raise ValueError(
                f"phase {i} of the record runs {argv[:1]}; allowed: {TRAIN_SCRIPT.name}"
            )
        episodes = phase.get("episodes")
        # Whole numbers as JSON has them: int() would take 2.9 as 2, "2" as 2, true as 1.
        if not (
            isinstance(episodes, list)
            and len(episodes) == 2
            and all(is_integer(e) for e in episodes)
            and episodes[0] < episodes[1]
        ):
            raise ValueError(
                f"phase {i} of the record: episodes {episodes!r}; allowed: [first, last], "
                "two whole numbers with first < last"
            )
        first, last = (int(e) for e in episodes)
        if first != previous:
            raise ValueError(
                f"phase {i} of the record starts at episode {first}, where the one before "
                f"ended at {previous}; allowed: phases that follow on from episode 0"
            )
        args = [*_without(argv[1:], _PLACE_FLAGS + own), "--out", str(out), *acting]
        asked = _train_args(args, f"phase {i} of the record").episodes
        if asked != last:
            raise ValueError(
                f"phase {i} of the record trains to --episodes {asked} but lists episodes "
                f"[{first}, {last}]; allowed: --episodes equal to the phase's last episode"
            )
        steps.append((first, last, args))
        previous = last
    return steps


def _command_args(record: dict[str, Any] | None) -> list[str] | None:
    """The training script's arguments in a record's command (None without one)."""
    command = (record or {}).get("command")
    return shlex.split(command)[1:] if isinstance(command, str) else None


def progress(out: Path, steps: list[tuple[int, int, list[str]]]) -> list[dict[str, Any]]:
    """The entries of the phases already replayed onto ``out`` (a prefix of ``steps``),
    from the replay's own log beside it (``NAME.replay.json``) and, for a phase whose
    training ended just before the replay was stopped, its record. ``ValueError`` where
    ``out``'s files come from another run or another plan, since resuming them would
    make a file that is neither, or where a later phase's checkpoint is missing."""
    log, written, ckpt = (out.with_suffix(s) for s in (".replay.json", ".json", ".zip"))
    if not log.exists():
        if written.exists() or ckpt.exists():
            raise ValueError(
                f"{out.parent} already holds {out.stem}'s files from another run; allowed: "
                "a folder without them, or one this replay wrote"
            )
        return []
    kept = read_json(log, "replay log")
    if (
        not isinstance(kept, dict)
        or kept.get("plan") != _as_json(steps)
        or not isinstance(kept.get("phases"), list)
    ):
        raise ValueError(
            f"replay log {log} is of another plan; allowed: the same record and --out, or "
            "a folder without it"
        )
    entries = list(kept["phases"])
    record = read_record(written) if written.exists() else None
    k = len(entries)
    if k < len(steps) and _command_args(record) == steps[k][2]:
        if (record or {}).get("episodes") == steps[k][1]:
            entries.append(_last_phase(record, steps[k]))  # trained, then stopped before the log
    if len(entries) < len(steps) and steps[len(entries)][0] > 0 and not ckpt.exists():
        raise ValueError(
            f"{ckpt} is missing: phase {steps[len(entries)][0]}-{steps[len(entries)][1]} "
            "resumes it; allowed: delete the folder's files to start afresh"
        )
    return entries


def _as_json(steps: list[tuple[int, int, list[str]]]) -> list[list[Any]]:
    """The plan as the replay log holds it (JSON has lists, not tuples)."""
    return [list(step) for step in steps]


def _last_phase(record: dict[str, Any], step: tuple[int, int, list[str]]) -> dict[str, Any]:
    """The phase ``step`` as the training script's record lists it (its last phase), or,
    in a record without phases, the episodes and the command alone."""
    phases = record.get("phases")
    if isinstance(phases, list) and phases and isinstance(phases[-1], dict):
        if phases[-1].get("episodes") == [step[0], step[1]]:
            return phases[-1]
    return {"episodes": [step[0], step[1]], "command": record.get("command")}


def retrain(record: dict[str, Any], out: Path, dry_run: bool = False) -> dict[str, Any] | None:
    """Run the record's phases on ``out`` (see the module's docstring); the new record, or
    None for ``dry_run``, which only prints the commands."""
    steps = plan(record, out)
    entries = progress(out, steps)
    log, written = out.with_suffix(".replay.json"), out.with_suffix(".json")
    plans = _as_json(steps)
    if entries and not dry_run:
        # Again as it was, or with a phase trained, then stopped before it was logged.
        write_json({"plan": plans, "phases": entries}, log)
    for k, (first, last, argv) in enumerate(steps):
        if k < len(entries):
            print(f"phase {first}-{last}: done")
            continue
        print(f"phase {first}-{last}: {shlex.join([TRAIN_SCRIPT.name, *argv])}", flush=True)
        if dry_run:
            continue
        out.parent.mkdir(parents=True, exist_ok=True)
        write_json({"plan": plans, "phases": entries}, log)  # before anything trains
        done = subprocess.run([sys.executable, str(TRAIN_SCRIPT), *argv], check=False)
        if done.returncode != 0:
            how = (
                f"was killed (signal {-done.returncode})"
                if done.returncode < 0
                else f"failed (exit status {done.returncode})"
            )
            raise RuntimeError(f"phase {first}-{last} {how}; run the same command to carry on")
        new = read_record(written)
        # resumed_at == last: the phase was killed after its last episode's checkpoint,
        # before its record; run again, it only evaluated and wrote the record.
        if new.get("episodes") != last or not first <= new.get("resumed_at_episode", -1) <= last:
            raise RuntimeError(f"phase {first}-{last} did not train episodes {first}-{last}")
        entries.append(_last_phase(new, steps[k]))
        write_json({"plan": plans, "phases": entries}, log)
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
    blocked = file_in_the_way(a.out)
    if blocked is not None:
        ap.error(
            f"--out {a.out}: {blocked} is a file; allowed: a folder that exists or can be made"
        )
    jobs = (
        [(a.record.stem, a.record)]
        if a.record is not None
        else [(n, weights_path(n).with_suffix(".json")) for n in dict.fromkeys(a.names)]
    )
    try:
        # Every record is read and planned, and the folder's state checked, before the
        # first phase runs.
        records = [(name, read_record(path)) for name, path in jobs]
        for name, record in records:
            progress(a.out / f"{name}.pt", plan(record, a.out / f"{name}.pt"))
    except ValueError as e:
        ap.error(str(e))
    for name, record in records:
        if "phases" not in record and record.get("resumed_at_episode"):
            print(
                f"{name}: the record is of a resumed run and lists no phases; its last "
                "command is replayed from episode 0"
            )
        try:
            retrain(record, a.out / f"{name}.pt", dry_run=a.dry_run)
        except RuntimeError as e:
            sys.exit(f"{name}: {e}")


if __name__ == "__main__":
    main()
