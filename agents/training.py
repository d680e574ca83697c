"""Training runs of V-learning with checkpoints, resume and a record of how they went."""

from __future__ import annotations

import math
import os
import shlex
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NoReturn

import gymnasium as gym
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.save_util import load_from_zip_file

from agents.json_records import dumps, json_ready, read_json
from agents.lookahead import check_norm_window
from agents.paths import file_in_the_way
from agents.sb3.policies import LEGACY_LOOKAHEAD, NETWORKS
from agents.sb3.vlearning import (
    SETTING_RANGES,
    TrainingDivergedError,
    VLearning,
    check_learning_rate,
)
from agents.value_policy import LOOKAHEAD_COMFORT_DISTANCE
from agents.weights_io import save_network
from crowdnav_gym.config import CrowdNavConfig, is_integer, is_number


class _Checkpoint(BaseCallback):
    """Saves the whole model every ``every`` episodes so a killed run can resume.

    ``VLearning.learn`` calls it once an episode is complete (its validation and V' <- V
    included), and the model zip holds all of the training state: a run killed after a
    checkpoint and run again with the same command ends as the run never killed, bit for
    bit."""

    def __init__(self, path: Path, every: int, phase: _Phase | None = None) -> None:
        super().__init__()
        self.path, self.every, self.phase = path, every, phase

    def _on_step(self) -> bool:
        if self.every and self.model.num_timesteps % self.every == 0:
            if self.phase is not None:
                self.phase.clock()  # the open phase's time so far goes into the zip
            # Written beside it and moved over it: a run killed while saving (the zip now
            # holds E and E_b, tens of MB when full) keeps its last checkpoint whole.
            part = partial_checkpoint(self.path)
            self.model.save(part)
            os.replace(part, self.path)
        return True


def partial_checkpoint(checkpoint: Path) -> Path:
    """Where the checkpoint ``<out>.zip`` is written before it is moved over the last
    one: ``<out>.zip.part``, a name no run's checkpoint, record or weight file has (a
    ``<out>.part.zip`` would be the checkpoint of a run with weights ``<out>.part.pt``)."""
    return checkpoint.with_name(f"{checkpoint.name}.part")


class SettingsError(ValueError):
    """A training run refused before it starts: a setting out of range, or a checkpoint
    that cannot be resumed with the settings asked for. The message names what was wrong
    and what is allowed."""


#: Beside the reward it learnt (compared on its own, field by field), what a resumed run
#: must share with its checkpoint's config: the norm, agent and slot counts (the rest of
#: the config is the env's geometry and timing, which shape the joint states as well).
_CHECKPOINT_FIXED = ("norm", "num_agents", "num_slots")

#: Record entries that are facts of one invocation (the machine's speed, where it took
#: over), not of the weights: kept in the ``.json`` record, left out of the weight file's
#: metadata, so that the same run, interrupted or not, on any machine, writes the same
#: weight file byte for byte.
_RUN_FACTS = ("seconds_this_run", "resumed_at_episode", "episodes_per_minute", "software")


class _Phase:
    """One phase of a model's training: the episodes one command trained, with its
    commit, time and software (an entry of the record's ``phases``).

    The model carries its phases (``VLearning.training_phases``, saved in its zip), the
    running one open (``episodes`` [first, None]) with its time up to the last
    checkpoint, so that a run killed and run again with the same command and code
    carries on the same phase, and a resumed run's record lists every phase that made its
    weights, not only the last invocation."""

    def __init__(self, entry: dict[str, Any]) -> None:
        self.entry = entry
        self._carried = float(entry.get("seconds") or 0.0)
        self._since = time.perf_counter()

    @classmethod
    def start(cls, first: int, command: str, commit: str) -> _Phase:
        return cls(
            {
                "episodes": [first, None],
                "command": command,
                "commit": commit,
                "seconds": 0.0,
                "episodes_per_minute": None,
                "software": software(),
            }
        )

    def clock(self) -> None:
        self.entry["seconds"] = round(self._carried + time.perf_counter() - self._since, 1)

    def close(self, last: int) -> None:
        self.clock()
        first, seconds = self.entry["episodes"][0], self.entry["seconds"]
        self.entry["episodes"] = [first, last]
        self.entry["episodes_per_minute"] = (
            round(60 * (last - first) / seconds, 2) if seconds > 0 else None
        )


def _unrecorded(first: int, last: int) -> dict[str, Any]:
    """A phase no record describes (trained by code that kept no phases)."""
    return {
        "episodes": [first, last],
        "command": None,
        "commit": None,
        "seconds": None,
        "episodes_per_minute": None,
        "software": None,
    }


def _checked_phases(phases: Any, done: int, source: str, remedy: str) -> list[dict[str, Any]]:
    """``phases`` (a checkpoint's ``training_phases`` or a record's ``phases``) copied,
    or :class:`SettingsError` naming ``source`` where they are not the phases of a model
    of ``done`` episodes: objects whose ``episodes`` are [first, last] whole numbers,
    from 0 on without a gap, the last one ending at ``done`` (or still running,
    [first, null], from no later than ``done``), with a text or null ``command`` and
    ``commit`` and a number or null ``seconds``. A phase of another shape would fail deep
    in the resume, or go into the new record as a history that never was."""
    allowed = (
        "allowed: a list of phases, each an object whose 'episodes' is [first, last] (whole "
        f"numbers, from 0 on, each phase from where the one before ended, the last ending at "
        f"the checkpoint's {done} episodes or [first, null] while it runs), 'command' and "
        "'commit' text or null, 'seconds' a number >= 0 or null"
    )

    def refuse(what: str) -> NoReturn:
        raise SettingsError(f"{source}: {what}; {allowed}; {remedy}")

    if not isinstance(phases, list):
        refuse(f"{_short(phases)}, not a list")
    if not phases and done:
        refuse(f"no phase for its {done} episodes")
    previous = 0
    for i, phase in enumerate(phases):
        if not isinstance(phase, dict):
            refuse(f"phase {i} is {_short(phase)}, not an object")
        episodes = phase.get("episodes")
        open_ok = i == len(phases) - 1
        if not (
            isinstance(episodes, list)
            and len(episodes) == 2
            and is_integer(episodes[0])
            and (is_integer(episodes[1]) or (episodes[1] is None and open_ok))
        ):
            refuse(f"phase {i} has episodes {_short(episodes)}")
        first, last = episodes
        if first != previous or (last is not None and last < first):
            refuse(f"phase {i} has episodes {episodes!r} after episode {previous}")
        previous = first if last is None else last
        for key in ("command", "commit"):
            if not isinstance(phase.get(key), (str, type(None))):
                refuse(f"phase {i} has {key} {_short(phase.get(key))}")
        seconds = phase.get("seconds")
        if seconds is not None and not (is_number(seconds) and 0 <= seconds < math.inf):
            refuse(f"phase {i} has seconds {_short(seconds)}")
    if phases and (previous > done if phases[-1]["episodes"][1] is None else previous != done):
        refuse(f"the phases end at episode {previous}, the checkpoint at {done}")
    return [dict(p) for p in phases]


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _earlier_phases(model: VLearning, out: Path) -> list[dict[str, Any]]:
    """The phases that trained ``model`` so far: the ones its checkpoint carries or, for
    a checkpoint saved before models kept them, those of the record beside ``out`` when
    it is the checkpoint's (the same episode count). :class:`SettingsError` where the
    checkpoint's or that record's phases are not a model's phases (:func:`_checked_phases`)."""
    done = model.num_timesteps
    ckpt, path = out.with_suffix(".zip"), out.with_suffix(".json")
    kept = getattr(model, "training_phases", None)
    if kept is not None and not (isinstance(kept, list) and not kept and done):
        restart = f"delete {ckpt} to start afresh, or write to another output path"
        return _checked_phases(kept, done, f"checkpoint {ckpt}: training_phases", restart)
    if not done:
        return []
    try:
        record = read_json(path)
    except ValueError:  # missing, unreadable or not JSON: no history to take
        record = None
    if not isinstance(record, dict) or record.get("episodes") != done:
        return [_unrecorded(0, done)]
    fix = (
        f"correct or delete {path} (its checkpoint's {done} episodes are then recorded as "
        "one phase of unknown command)"
    )
    if "phases" in record:
        return _checked_phases(record["phases"], done, f"record {path}: phases", fix)
    first = record.get("resumed_at_episode", 0)
    if not (is_integer(first) and 0 <= first <= done):
        raise SettingsError(
            f"record {path}: resumed_at_episode {_short(first)}; allowed: a whole number "
            f"in [0, {done}], the checkpoint's episodes; {fix}"
        )
    entry = {
        **_unrecorded(first, done),
        "command": record.get("command"),
        "commit": record.get("commit"),
        "seconds": record.get("seconds_this_run"),
        "episodes_per_minute": record.get("episodes_per_minute"),
        "software": record.get("software"),
    }
    phases = [*([_unrecorded(0, first)] if first else []), entry]
    return _checked_phases(phases, done, f"record {path} (of one command, no phases)", fix)


def _this_phase(
    earlier: list[dict[str, Any]], first: int, command: str, commit: str
) -> tuple[list[dict[str, Any]], _Phase]:
    """The phases closed before this invocation, and the one it trains: the open phase
    of a killed run where this is its command at its commit, else a new one (the open
    phase then closed where its checkpoint stopped, ``interrupted``)."""
    closed = list(earlier)
    if closed and closed[-1]["episodes"][1] is None:
        running = closed.pop()
        if running.get("command") == command and running.get("commit") == commit:
            return closed, _Phase(running)
        closed.append(_interrupted(running, first))
    return closed, _Phase.start(first, command, commit)


def _interrupted(running: dict[str, Any], last: int) -> dict[str, Any]:
    """An open phase closed at ``last``, the episode its last checkpoint saved."""
    return {**running, "episodes": [running["episodes"][0], last], "interrupted": True}


def software() -> dict[str, str]:
    """The software and processor a run computed on. Same seed and command give the same
    run bit for bit on one of these; another torch build or processor rounds float32
    sums otherwise (the first fit of line 1 already differs by about 3e-7) and the run
    drifts from there, so a record names what its figures came from."""
    import platform

    import numpy
    import stable_baselines3

    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(
                (ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), cpu
            )
    except OSError:
        pass
    return {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "numpy": numpy.__version__,
        "gymnasium": gym.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "platform": platform.platform(),
        "cpu": cpu or "unknown",
    }


def git_commit() -> str:
    """The checkout's commit, with ``+dirty`` (as ``git describe --dirty`` marks it) where
    tracked files differ from it, since the record's commit then does not name the code
    that ran; ``"unknown"`` outside a git checkout (an installed wheel)."""
    here = Path(__file__).parent

    def git(*args: str) -> str:
        run = subprocess.run(["git", *args], capture_output=True, text=True, cwd=here, timeout=5)
        return run.stdout.strip() if run.returncode == 0 else ""

    try:
        commit = git("rev-parse", "HEAD")
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if not commit:
        return "unknown"
    try:
        # No optional locks: a status must not rewrite the user's index under them.
        changed = git("--no-optional-locks", "status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return commit  # the commit is known; whether the tree differs is not
    return commit + ("+dirty" if changed else "")


def train(
    out: str | Path,
    norm: str | None = None,
    agents: int = 4,
    episodes: int = 1000,
    seed: int = 0,
    network: str = "symmetric",
    checkpoint_every: int = 25,
    tensorboard_log: str | None = None,
    progress_bar: bool = False,
    threads: int = 1,
    algo_kwargs: dict[str, Any] | None = None,
    horizon: float | None = None,
    horizon_distance: float | None = None,
    env_kwargs: dict[str, Any] | None = None,
    lookahead_norm_penalty: float | None = None,
    lookahead_norm_window: float | None = None,
) -> dict[str, Any]:
    """Train (or resume) a value network and write ``out`` (weights), ``out`` with
    ``.json`` (the record) and ``out`` with ``.zip`` (the resumable checkpoint).
    ``norm`` defaults to ``"right"`` for the symmetric network and ``"none"`` for CADRL,
    which takes no other. ``algo_kwargs`` are :class:`VLearning`'s settings and
    ``env_kwargs`` the env's config fields; ``horizon`` and ``horizon_distance`` set the
    policy's lookahead (``horizon_distance=0``: one fixed horizon for every agent);
    ``checkpoint_every`` episodes between checkpoints (0: only at the end); ``threads``
    torch's threads.

    Raises :class:`SettingsError` before any training for a setting out of range (of
    this function, the env's config or :class:`VLearning`) and for a checkpoint that
    cannot be read or was trained with another norm, agent count, network, reward,
    lookahead or seed than asked for, and :class:`TrainingDivergedError` if a gradient
    step leaves the loss or weights NaN or inf (its message names the checkpoint to
    resume from). A resumed run takes the fine-tuning settings it is
    given (:meth:`VLearning.update_settings`, ``learning_rate``). A run killed after a
    checkpoint and run again with the same arguments ends bit for bit as the run never
    killed: weights, record (but for its timings and ``resumed_at_episode``) and weight
    file. The weight file's metadata is the record without the training curve and those
    facts of the invocation, so identical runs write identical weight files. The record's
    ``phases`` list every invocation that trained the weights (see :class:`_Phase`):
    resumed with another command, a run adds a phase; killed and run again with the same
    command and code, it carries on the one it was in.

    ``lookahead_norm_penalty`` is the q_n with which the written policy's lookahead
    charges R_norm (the record's ``lookahead_reward``; :func:`agents.load_policy` applies
    it), where it should differ from the q_n the network learns (the env's
    ``norm_penalty``). ``lookahead_norm_window`` (s) is the window of the horizon over
    which it charges R_norm (the record's ``lookahead``;
    :attr:`agents.lookahead.Lookahead.norm_window`). The run's own episodes and
    validations act with the env's q_n over the whole horizon.

    ``out`` must name a file other than the record and the checkpoint written beside it
    (so not a ``.json`` or ``.zip``) that can be written, and ``tensorboard_log`` a
    folder that can be made, else :class:`SettingsError`."""
    out = _check_paths(out, tensorboard_log)
    # Plain ints from here on: numpy's would go into the record as strings.
    episodes = _check_int("episodes", episodes, 0, 10**9)
    agents = _check_int("agents", agents, 2, 200)
    seed = _check_int("seed", seed, 0, 2**32 - 1)
    checkpoint_every = _check_int(
        "checkpoint_every", checkpoint_every, 0, 10**9, "0 saves only at the end"
    )
    threads = _check_int("threads", threads, 1, 1024)
    if network not in NETWORKS:
        raise SettingsError(f"train network {network!r}; allowed: {' | '.join(NETWORKS)}")
    if norm is None:
        norm = "none" if network == "cadrl" else "right"
    elif network == "cadrl" and norm != "none":
        # No policy could load it: load_policy("cadrl") acts without a norm, and the
        # norm policies need the symmetric network.
        raise SettingsError(
            f"train norm {norm!r} with network 'cadrl': CADRL has no norm "
            "(load_policy('cadrl') acts with norm 'none'); allowed: norm 'none' with "
            "network 'cadrl', or network 'symmetric' for SA-CADRL with a norm"
        )
    acting = {"comfort_distance": LOOKAHEAD_COMFORT_DISTANCE}
    if lookahead_norm_penalty is not None:
        if norm == "none":
            raise SettingsError(
                "train lookahead_norm_penalty: a policy without a norm charges no R_norm; "
                "allowed only with norm 'left' or 'right'"
            )
        try:
            CrowdNavConfig(norm_penalty=lookahead_norm_penalty)
        except (ValueError, TypeError) as e:
            raise SettingsError(f"train lookahead_norm_penalty: {e}") from e
        acting["norm_penalty"] = float(lookahead_norm_penalty)
    options = {}
    if lookahead_norm_window is not None:
        if norm == "none":
            raise SettingsError(
                "train lookahead_norm_window: a policy without a norm charges no R_norm; "
                "allowed only with norm 'left' or 'right'"
            )
        try:
            check_norm_window(lookahead_norm_window)
        except ValueError as e:
            raise SettingsError(f"train lookahead_norm_window: {e}") from e
        options["norm_window"] = float(lookahead_norm_window)
    for name, given in (("algo_kwargs", algo_kwargs), ("env_kwargs", env_kwargs)):
        if given is not None and not isinstance(given, Mapping):
            what = "VLearning's settings" if name == "algo_kwargs" else "env config fields"
            raise SettingsError(
                f"train {name}: got {given!r}; allowed: a dict of {what} by name, or None"
            )
    algo_kwargs = dict(algo_kwargs or {})
    policy_kwargs = {
        "network": network,
        **({"horizon": horizon} if horizon is not None else {}),
        # 0 asks for the fixed horizon (no lookahead distance).
        **({"horizon_distance": horizon_distance or None} if horizon_distance is not None else {}),
    }
    ckpt = out.with_suffix(".zip")
    slots = 1 if network == "cadrl" else agents - 1
    try:
        env = gym.make(
            "CrowdNav-v0",
            num_agents=agents,
            num_slots=max(slots, 1),
            norm=norm,
            **(env_kwargs or {}),
        )
        if ckpt.exists():
            model = _resume(ckpt, env, policy_kwargs, algo_kwargs, seed)
        else:
            model = VLearning(
                "ValueNetPolicy",
                env,
                seed=seed,
                tensorboard_log=tensorboard_log,
                policy_kwargs=policy_kwargs,
                **algo_kwargs,
            )
    except SettingsError:
        raise
    except (ValueError, TypeError) as e:
        raise SettingsError(str(e)) from e
    resumed_at = model.num_timesteps
    torch.set_num_threads(threads)
    out.parent.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    commit = git_commit()  # the code the run starts with
    # Quoted as a shell would need it, so that a path with a space reads back whole.
    command = shlex.join([Path(sys.argv[0]).name, *sys.argv[1:]])
    if episodes < model.num_timesteps:
        # It would write the checkpoint's weights under a record of more episodes than
        # its command asked for.
        raise SettingsError(
            f"train episodes: got {episodes}, but checkpoint {ckpt} has trained "
            f"{model.num_timesteps}; allowed: an integer >= {model.num_timesteps} to resume "
            f"it ({model.num_timesteps} writes its weights as they are), or delete {ckpt} "
            "or write to another output path to train afresh"
        )
    phases = _earlier_phases(model, out)
    remaining = episodes - model.num_timesteps
    if remaining > 0:
        phases, phase = _this_phase(phases, resumed_at, command, commit)
        model.training_phases = [*phases, phase.entry]  # saved open with each checkpoint
        try:
            model.learn(
                remaining,
                callback=_Checkpoint(ckpt, checkpoint_every, phase),
                reset_num_timesteps=False,
                progress_bar=progress_bar,
                tb_log_name=out.stem,
            )
        except TrainingDivergedError as e:
            # The run's own way back: its checkpoint resumes with another learning rate.
            back = (
                f"{ckpt} holds the last checkpoint: run again with a smaller learning rate "
                "to resume from it"
                if ckpt.exists()
                else "no checkpoint was written before it"
            )
            raise TrainingDivergedError(f"{e}. {back}") from e
        phase.close(model.num_timesteps)
        phases = model.training_phases = [*phases, phase.entry]
        model.save(ckpt)
    elif phases and phases[-1]["episodes"][1] is None:
        # Killed, then asked for no more than it had: the phase ended where it stopped.
        phases = [*phases[:-1], _interrupted(phases[-1], resumed_at)]
    seconds = time.perf_counter() - start
    final = model.evaluate()
    record = {
        "command": command,
        "network": network,
        "norm": norm,
        "agents": agents,
        "episodes": model.num_timesteps,
        # The model's own (a resumed run is refused unless it is the one asked for).
        "seed": model.seed,
        "commit": commit,
        "software": software(),
        "seconds_this_run": round(seconds, 1),
        "resumed_at_episode": resumed_at,
        "episodes_per_minute": round(60 * (model.num_timesteps - resumed_at) / seconds, 2)
        if seconds > 0
        else None,
        # The reward the network learnt, which its policy's lookahead then scores with,
        # but for the deliberate lookahead margin (see LOOKAHEAD_COMFORT_DISTANCE) and
        # the lookahead's q_n where one is asked for.
        "reward": model.config.reward(),
        "lookahead_reward": acting,
        **({"lookahead": options} if options else {}),
        "init_validation_loss": model.init_validation_loss,
        "training_curve": model.eval_history,
        "final_validation_metrics": final,
        # Every phase that made the weights, this invocation's last (none new when it
        # had no episodes left to train).
        "phases": phases,
    }
    # The phases are the record's history of invocations, timings included.
    left_out = ("training_curve", "phases", *_RUN_FACTS)
    summary = {k: v for k, v in record.items() if k not in left_out}
    save_network(model.policy.value_net, out, metadata=json_ready(summary))
    out.with_suffix(".json").write_text(dumps(record, default=str))
    return record


def _check_paths(out: Any, tensorboard_log: Any) -> Path:
    """``out`` as a path, refused unless it names a weight file that can be written and
    that the record and checkpoint beside it do not overwrite, and unless
    ``tensorboard_log`` can be a folder: else a run fails, or loses its weights or its
    checkpoint, only once it has trained."""
    example = "e.g. runs/sa-cadrl-right.pt"
    # Path("") is the current folder, so an empty name is caught before it becomes one.
    if not isinstance(out, (str, Path)) or not str(out):
        raise SettingsError(f"train out: got {out!r}; allowed: a weight file path ({example})")
    text = str(out)
    path = Path(out)
    if text.endswith(("/", os.sep)) or path.is_dir() or path.name in ("", ".", ".."):
        raise SettingsError(
            f"train out: got {text!r}, a folder; allowed: a weight file path, {example}"
        )
    for suffix, what in ((".zip", "checkpoint"), (".json", "record")):
        if path.suffix.lower() == suffix:
            raise SettingsError(
                f"train out: got {text!r}, but the {what} is written beside the weights as "
                f"<out>{suffix}, the same file; allowed: a weight file path with another "
                f"suffix, e.g. {str(path.with_suffix('.pt'))!r}"
            )
    for beside, what in (
        (path.with_suffix(".json"), "its record goes"),
        (path.with_suffix(".zip"), "its checkpoint goes"),
        (partial_checkpoint(path.with_suffix(".zip")), "its checkpoint is first written"),
    ):
        if beside.is_dir():
            raise SettingsError(
                f"train out: got {text!r}, but {beside} (where {what}) is a folder; "
                "allowed: a weight file path whose .json, .zip and .zip.part are not folders"
            )
    blocker = file_in_the_way(path.parent)
    if blocker is not None:
        raise SettingsError(
            f"train out: got {text!r}, but {blocker} is a file, not a folder; allowed: a "
            f"weight file path in a folder, {example}"
        )
    unwritable = _cannot_write_in(path.parent)
    if unwritable is not None:
        raise SettingsError(
            f"train out: got {text!r}, but {unwritable}; allowed: a weight file path in a "
            f"folder that can be written or made, {example}"
        )
    if tensorboard_log is not None:
        allowed = "a folder path (made if missing), or None for no TensorBoard log"
        if not isinstance(tensorboard_log, (str, Path)) or not str(tensorboard_log):
            raise SettingsError(
                f"train tensorboard_log: got {tensorboard_log!r}; allowed: {allowed}"
            )
        blocker = file_in_the_way(Path(tensorboard_log))
        if blocker is not None:
            raise SettingsError(
                f"train tensorboard_log: got {str(tensorboard_log)!r}, but {blocker} is a "
                f"file, not a folder; allowed: {allowed}"
            )
        unwritable = _cannot_write_in(Path(tensorboard_log))
        if unwritable is not None:
            raise SettingsError(
                f"train tensorboard_log: got {str(tensorboard_log)!r}, but {unwritable}; "
                f"allowed: {allowed}"
            )
    return path


def _cannot_write_in(folder: Path) -> str | None:
    """Why files cannot be made in ``folder`` (or in the folders made to reach it), or
    None where they can: a file is made and removed in its nearest existing folder. A
    read-only folder or file system would otherwise fail the run only where it first
    writes, a checkpoint or the weights after its episodes have trained."""
    above = next((f for f in (folder, *folder.parents) if f.exists()), None)
    if above is None or not above.is_dir():
        return None  # nothing to try (file_in_the_way names a file in the way)
    try:
        with tempfile.TemporaryFile(dir=above):
            pass
    except OSError as e:
        return f"{above} cannot be written ({e.strerror or type(e).__name__})"
    return None


def _check_int(name: str, value: Any, lo: int, hi: int, note: str = "") -> int:
    """``value`` as a Python int, numpy's integers included; else ``SettingsError``."""
    if not is_integer(value) or not lo <= value <= hi:
        extra = f" ({note})" if note else ""
        allowed = f"an integer in [{lo}, {hi}]{extra}"
        raise SettingsError(f"train {name}: got {value!r}; allowed: {allowed}")
    return int(value)


def _refuse_other_settings(
    ckpt: Path,
    saved: CrowdNavConfig | None,
    trained_with: dict[str, Any],
    asked: CrowdNavConfig,
    policy_kwargs: dict[str, Any],
    restart: str,
    trained_seed: Any,
    seed: int,
) -> None:
    """``SettingsError`` naming each setting the checkpoint was trained with otherwise
    than asked: the network and the lookahead first, then the norm, agent and slot
    counts, the reward and the seed (a checkpoint carries on its own seed's run; the record would
    name the other)."""
    differ = [
        f"{key} {trained_with.get(key)!r} (asked: {value!r})"
        for key, value in sorted(policy_kwargs.items(), key=lambda kv: kv[0] != "network")
        if trained_with.get(key) != value
    ]
    if saved is not None:
        differ += [
            f"{field} {getattr(saved, field)!r} (asked: {getattr(asked, field)!r})"
            for field in _CHECKPOINT_FIXED
            if getattr(saved, field) != getattr(asked, field)
        ]
        differ += [
            f"{field} {value!r} (asked: {asked.reward()[field]!r})"
            for field, value in saved.reward().items()
            if asked.reward()[field] != value
        ]
    if trained_seed != seed:
        differ.append(f"seed {trained_seed!r} (asked: {seed!r})")
    if differ:
        raise SettingsError(
            f"checkpoint {ckpt} was trained with {', '.join(differ)}; resume it with its own "
            f"settings, or {restart}"
        )


def _resume(
    ckpt: Path,
    env: Any,
    policy_kwargs: dict[str, Any],
    algo_kwargs: dict[str, Any],
    seed: int,
) -> VLearning:
    """The checkpoint's model, refused unless it was trained as asked (``seed`` too);
    then given the fine-tuning settings of ``algo_kwargs``."""
    restart = f"delete {ckpt} to start afresh, or write to another output path"
    try:
        # The config it was trained in, before loading it into the env's (which the
        # model then takes).
        data, _, _ = load_from_zip_file(ckpt, device="cpu")
        if data is None:  # a zip without SB3's data: the error reading it always gave
            raise AttributeError("'NoneType' object has no attribute 'get'")
        saved = data.get("env_config")
        saved = None if saved is None else CrowdNavConfig.from_kwargs(**saved)
        trained_with = dict(data.get("policy_kwargs") or {})
        trained_seed = data.get("seed")
        if "horizon_distance" not in trained_with:
            # Saved before per-agent horizons: it loads with the fixed one it had.
            trained_with = {**LEGACY_LOOKAHEAD, **trained_with}
    except Exception as e:  # a truncated or foreign zip fails in many ways deep inside
        raise SettingsError(f"checkpoint {ckpt} cannot be resumed ({e}); {restart}") from e
    # Compared in the command's terms before loading, whose own refusal of another slot
    # count would name the slots, not the network or agent count behind them.
    _refuse_other_settings(
        ckpt,
        saved,
        trained_with,
        env.unwrapped.config,
        policy_kwargs,
        restart,
        trained_seed,
        seed,
    )
    try:
        model = VLearning.load(ckpt, env=env)
    except Exception as e:
        raise SettingsError(f"checkpoint {ckpt} cannot be resumed ({e}); {restart}") from e
    lr = algo_kwargs.pop("learning_rate", None)
    # The rest were used up at the start (e.g. init_cases) or shape the buffers: a
    # resumed run may repeat them, not change them.
    fixed = {k: v for k, v in algo_kwargs.items() if k not in SETTING_RANGES}
    fixed.pop("mirror_both", None)
    # max_agents as it was asked (None follows the env's agent count), not as resolved.
    asked = {"max_agents": getattr(model, "max_agents_setting", model.max_agents)}
    changed = sorted(k for k, v in fixed.items() if asked.get(k, getattr(model, k, None)) != v)
    if changed:
        raise SettingsError(
            f"checkpoint {ckpt}: {', '.join(changed)} cannot change on resume; allowed: "
            f"{', '.join((*SETTING_RANGES, 'mirror_both', 'learning_rate'))}"
        )
    algo_kwargs = {k: v for k, v in algo_kwargs.items() if k not in fixed}
    if "mirror_both" in algo_kwargs:
        model.mirror_both = bool(algo_kwargs.pop("mirror_both"))
    model.update_settings(**algo_kwargs)
    if lr is not None:
        check_learning_rate(lr)
        model.learning_rate = lr
        model._setup_lr_schedule()
        for group in model.policy.optimizer.param_groups:
            group["lr"] = lr
    return model
