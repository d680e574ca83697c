"""Evaluation harness: every agent of a case driven by the same policy, as in the paper.

``evaluate("sa-cadrl-right", cases)`` runs each case to its end, computes the Table 1
metrics (:mod:`crowdnav_gym.metrics`) and returns them with per-case records; with
``processes > 1`` the cases are shared among worker processes, with the same result
bit for bit (each case has its own seeded generator). The workers start from a
forkserver (spawn where there is none), so, as with any such pool, a script that calls
it with ``processes > 1`` does so under ``if __name__ == "__main__":``.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import multiprocessing
import os
import sys
from collections.abc import Callable, Iterable, Iterator, Mapping
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict
from multiprocessing.context import BaseContext
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from agents import POLICY_NAMES, load_policy
from agents.base import Policy
from agents.cli import integer, number
from agents.json_records import write_json  # noqa: F401  (the scripts' JSON writer)
from agents.paths import file_in_the_way
from agents.rollout import simulate
from crowdnav_gym import metrics, scenarios
from crowdnav_gym.config import CrowdNavConfig, is_integer
from crowdnav_gym.crowd import SupportsVelocities
from crowdnav_gym.scenarios import Case

T = TypeVar("T")

_WORKER: dict[str, Any] = {}
#: The options of :func:`agents.load_policy` that :func:`evaluate` passes on
#: (``policy_options``); load_policy refuses those that do not apply to the policy.
POLICY_OPTIONS = ("lookahead_reward", "norm_window", "orca_params")

# What a worker imports to load and run a policy. The forkserver imports them once, so
# that each pool's workers start in a fraction of a second, not after torch's ~2 s import.
_WORKER_MODULES = [
    "__main__",
    "agents.evaluation",
    "agents.networks",
    "agents.value_policy",
    "agents.weights_io",
    "agents.orca",
]

_MAIN_GUARD = (
    "worker processes import the script that starts them, so a script must call "
    'evaluate with processes > 1 under `if __name__ == "__main__":` (or use processes=1)'
)


def _pool_context() -> BaseContext:
    """The start method for the worker processes: forkserver where the platform has it
    (Linux, macOS), spawn elsewhere. Not fork: by the time a pool starts, torch and BLAS
    may have started threads in this process, and a forked child can deadlock on a lock
    one of them held (Python 3.12+ warns of it; 3.14 makes forkserver Linux's default).
    The forkserver is a fresh, single-threaded process that imports the policy modules
    once (:data:`_WORKER_MODULES`) and forks each worker from itself. There is one per
    process: one started before for other pools (SB3's ``SubprocVecEnv`` starts one) is
    used as it is, which gives the same figures, with slower and wider workers."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        # Takes effect when the server starts, i.e. at this process's first pool.
        ctx.set_forkserver_preload(_WORKER_MODULES)
        return ctx
    return multiprocessing.get_context("spawn")


# One thread each for the BLAS and OpenMP pools of the processes a pool starts, so that N
# workers share the cores rather than each running pools as wide as the machine: on 2
# cores, benchmarks/table1.py took 10.3 min with two-thread workers and 3.2 min with these.
_ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@contextlib.contextmanager
def _one_thread_per_worker(ctx: BaseContext) -> Iterator[None]:
    """Within this, processes that ``ctx`` starts see :data:`_ONE_THREAD` in their
    environment, which numpy and torch read when a worker (or the forkserver) first
    imports them; this process's own environment is restored after. The forkserver is
    started here, so that it, and every worker it forks, has them."""
    saved = {k: os.environ.get(k) for k in _ONE_THREAD}
    os.environ.update(_ONE_THREAD)
    try:
        if ctx.get_start_method() == "forkserver":
            from multiprocessing import forkserver

            forkserver.ensure_running()
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _unreadable_main() -> str | None:
    """The main script's path where the workers could not import it from there (a
    script read from standard input, ``"<stdin>"``), else None. A module run with ``-m``
    is imported by name, and a session without a file (``-c``, a notebook) not at all."""
    main = sys.modules.get("__main__")
    if main is None or getattr(main, "__spec__", None) is not None:
        return None
    path = getattr(main, "__file__", None)
    return None if path is None or os.path.isfile(path) else str(path)


def _starting_a_worker() -> bool:
    """Whether this process is a worker (or the forkserver) still importing the main
    module, where starting another pool would recurse."""
    return bool(getattr(multiprocessing.current_process(), "_inheriting", False))


def _init_worker(
    name: str, config: CrowdNavConfig, weights: str | None, options: dict[str, Any]
) -> None:
    import torch

    torch.set_num_threads(1)
    _WORKER["policy"] = load_policy(name, config, weights=weights, **options)
    _WORKER["config"] = config


def _run(args: tuple[int, Case, int]) -> tuple[int, metrics.CaseMetrics]:
    i, case, seed = args
    policy, config = _WORKER["policy"], _WORKER["config"]
    ro = simulate(case, policy, config, np.random.default_rng(seed))
    return i, metrics.case_metrics(ro.trajectory)


def _check_policy(policy: Any) -> None:
    """``TypeError`` for a ``policy`` that :func:`evaluate` cannot run: the rollouts call
    its ``velocities(world, agents)`` (and ``reset(world, rng)`` where it has one) at
    every step of every case, so a class, a function or an object without them would
    fail only there, deep in the first rollout."""
    if isinstance(policy, str):
        return  # load_policy names an unknown one before any case runs
    allowed = (
        f"a policy name for agents.load_policy ({', '.join(map(repr, POLICY_NAMES))}), an "
        "agents.Policy (e.g. agents.load_policy('orca')) or a crowd object with "
        "velocities(world, agents) (crowdnav_gym.crowd.Crowd; reset(world, rng) optional)"
    )
    if isinstance(policy, type):
        got = f"the class {policy.__name__}, not an instance (pass {policy.__name__}())"
    elif not callable(getattr(policy, "velocities", None)):
        got = type(policy).__name__
        if callable(policy):
            # A function of observations is the likeliest mistake: say what wraps one.
            allowed += "; to evaluate a function of observations, subclass agents.Policy"
            allowed += " with it as act_batch"
    elif getattr(policy, "reset", None) is not None and not callable(policy.reset):
        got = f"{type(policy).__name__} whose reset is not callable"
    else:
        return
    raise TypeError(f"evaluate: policy is {got}; allowed: {allowed}")


def _name(policy: Any) -> str:
    """``policy``'s name for the results: its ``name``, else its class's (the Crowd
    protocol asks for no name)."""
    if isinstance(policy, str):
        return policy
    return getattr(policy, "name", None) or type(policy).__name__


def evaluate(
    policy: str | Policy | SupportsVelocities,
    cases: Iterable[Case],
    config: CrowdNavConfig | None = None,
    processes: int = 1,
    seed: int = 0,
    weights: str | None = None,
    policy_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Table 1 metrics of ``policy`` (a name of :data:`agents.POLICY_NAMES`, a
    :class:`Policy` or any :class:`crowdnav_gym.crowd.Crowd`) over ``cases``; worker
    processes need a policy name. ``TypeError`` for anything else, before any case runs.
    ``policy_options`` are :func:`agents.load_policy`'s ``lookahead_reward``,
    ``norm_window`` and ``orca_params`` for a policy given by name, e.g.
    ``{"lookahead_reward": {"norm_penalty": -0.1}}`` or ``{"orca_params":
    ORCAParams(time_horizon=2.0, safety_margin=0.1)}``, and ``weights`` its weight file.
    ``config`` defaults to the default config with the most agents of any case; case i
    runs with generator seed ``seed + i``, so ``processes`` (worker processes) changes no
    figure; with ``processes > 1`` a script calls this under ``if __name__ ==
    "__main__":``, since the workers import it (``RuntimeError`` saying so otherwise;
    :func:`_pool_context`). Returns
    ``{"policy": name, "summary": metrics.summarize(...), "cases": [per-case dicts]}``."""
    _check_policy(policy)
    options = dict(policy_options or {})
    unknown = sorted(set(options) - set(POLICY_OPTIONS))
    if unknown:
        raise ValueError(
            f"evaluate: policy_options {', '.join(unknown)}; allowed: {', '.join(POLICY_OPTIONS)}"
        )
    if options and not isinstance(policy, str):
        raise ValueError("evaluate: policy_options apply to a policy given by name")
    if weights is not None and not isinstance(policy, str):
        # A policy object has its network already: the file would go unread.
        raise ValueError(
            f"evaluate: weights={weights!r} with a policy object; allowed: weights with a "
            "policy name, or agents.load_policy(name, weights=...) passed as the policy"
        )
    if isinstance(cases, (str, bytes)) or not isinstance(cases, Iterable):
        raise TypeError(
            f"evaluate: cases is {type(cases).__name__}; allowed: test cases "
            "(crowdnav_gym.Case), e.g. scenarios.test_set(n, agents, seed)"
        )
    cases = list(cases)  # a generator is taken too, and read once
    if len(cases) == 0:
        raise ValueError("evaluate: no cases; allowed: one or more test cases")
    if not is_integer(processes) or processes < 1:
        raise ValueError(f"evaluate: processes {processes!r}; allowed: an integer >= 1")
    if not is_integer(seed) or seed < 0:
        # Case i runs with seed + i: a seed is what makes the figures repeat.
        raise ValueError(f"evaluate: seed {seed!r}; allowed: an integer >= 0")
    config = config or CrowdNavConfig(num_agents=max(c.num_agents for c in cases))
    jobs = [(i, c, seed + i) for i, c in enumerate(cases)]
    if processes > 1:
        if not isinstance(policy, str):
            raise ValueError("evaluate with processes > 1 takes a policy name, not an object")
        if _starting_a_worker():
            raise RuntimeError(
                f"evaluate: processes > 1 while a worker process imports the main module; "
                f"{_MAIN_GUARD}"
            )
        unreadable = _unreadable_main()
        if unreadable is not None:
            raise RuntimeError(
                f"evaluate: processes > 1 from a main script read from {unreadable!r}, not "
                "a file: worker processes import the main script from its file; allowed: "
                "a script saved to a file, python -c, a notebook, or processes=1"
            )
        # Loaded here first so that a bad name, weight file or option is refused by
        # name, not as a broken worker pool.
        load_policy(policy, config, weights=weights, **options)
        # No more workers than cases: the rest would only load the policy and sit idle
        # (64 for 2 cases took 86 s). Each case has its own seeded generator, so how the
        # cases are shared out does not change a figure.
        workers = min(int(processes), len(jobs))
        ctx = _pool_context()
        try:
            with (
                _one_thread_per_worker(ctx),
                ProcessPoolExecutor(
                    workers,
                    mp_context=ctx,
                    initializer=_init_worker,
                    initargs=(policy, config, weights, options),
                ) as pool,
            ):
                chunk = max(1, len(jobs) // (8 * workers))
                results = dict(pool.map(_run, jobs, chunksize=chunk))
        except BrokenProcessPool as err:
            # The likeliest cause by far is a script without the main guard, whose
            # workers stop at their first import of it; the workers' own tracebacks are
            # on stderr above this one.
            raise RuntimeError(
                "evaluate: a worker process ended abruptly. If the script calls evaluate "
                f"at its top level: {_MAIN_GUARD}. Otherwise the worker's own error is "
                "printed above."
            ) from err
    else:
        _WORKER["policy"] = (
            load_policy(policy, config, weights=weights, **options)
            if isinstance(policy, str)
            else policy
        )
        _WORKER["config"] = config
        results = dict(map(_run, jobs))
    per_case = [results[i] for i in range(len(cases))]
    return {
        "policy": _name(policy),
        "summary": metrics.summarize(per_case),
        "cases": [asdict(m) for m in per_case],
    }


#: Chen et al., IROS 2017, Table 1, as printed, per (agents, policy): extra time
#: avg/75th/90th, min sep 10th/avg, passing, crossing, overtaking [left / right] %. The
#: benchmarks print it beside their own figures (table1.py, orca_sensitivity.py).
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


def add_table1_set_arguments(ap: argparse.ArgumentParser) -> None:
    """The arguments that choose Table 1's test sets and run their episodes, shared by the
    scripts that score on them (``benchmarks/table1.py``, ``orca_sensitivity.py``):
    ``--cases``, ``--agents``, ``--processes``, ``--seed``, ``--plain`` and
    ``--symmetric-fraction``; :func:`table1_cases` draws a set from them."""
    ap.add_argument(
        "--cases",
        type=integer(1, 100_000),
        default=200,
        help="random test cases per agent count, each also run reflected in the x-axis",
    )
    ap.add_argument(
        "--agents", type=integer(2, 200), nargs="+", default=[2, 4], help="agent counts to run"
    )
    ap.add_argument(
        "--processes", type=integer(1, 256), default=2, help="worker processes for the episodes"
    )
    ap.add_argument(
        "--seed",
        type=integer(0, 2**31),
        default=2017,
        help="seed of the episodes; each agent count's test set is drawn with seed + agents",
    )
    ap.add_argument(
        "--plain",
        action="store_true",
        help="plain random cases instead of interacting ones (see "
        "crowdnav_gym.scenarios.random_case)",
    )
    ap.add_argument(
        "--symmetric-fraction",
        type=number(0.0, 1.0),
        default=scenarios.LAB_SYMMETRIC_FRACTION,
        help="share of random symmetric cases; the default is the lab's generator's",
    )


#: The discrete action set's headings by default (:class:`CrowdNavConfig`'s).
DEFAULT_ACTION_HEADINGS: int = CrowdNavConfig.action_headings


def add_action_headings_argument(ap: argparse.ArgumentParser) -> None:
    """``--action-headings``: the value policies' candidate headings, for the scripts that
    score them on test sets (``benchmarks/table1.py``, ``norm_tradeoff.py``);
    :func:`benchmark_config` builds the config that carries it."""
    ap.add_argument(
        "--action-headings",
        type=integer(1, 360),
        default=DEFAULT_ACTION_HEADINGS,
        metavar="K",
        help="headings of the value policies' discrete actions, evenly spread within 60 "
        "degrees of the goal direction (the config's action_headings; ORCA has none)",
    )


def benchmark_config(args: argparse.Namespace, num_agents: int) -> CrowdNavConfig:
    """The config of a benchmark's runs of ``num_agents`` agents: the shipped networks'
    3 neighbour slots and ``args.action_headings`` (which argparse has held to the
    config's own bounds)."""
    return CrowdNavConfig(num_agents=num_agents, num_slots=3, action_headings=args.action_headings)


def action_set_description(headings: int) -> str:
    """What a results file says of the value policies' ``headings``: nothing for the
    default set, since then every figure is the README's kind."""
    if headings == DEFAULT_ACTION_HEADINGS:
        return ""
    return f" Value policies' actions: {headings} headings (default {DEFAULT_ACTION_HEADINGS})."


def table1_cases(args: argparse.Namespace, num_agents: int, config: CrowdNavConfig) -> list[Case]:
    """The test set of ``num_agents`` agents that :func:`add_table1_set_arguments`'
    ``args`` choose: ``--cases`` cases drawn with seed ``--seed`` + ``num_agents``,
    interacting unless ``--plain``, with ``--symmetric-fraction`` symmetric ones."""
    return scenarios.test_set(
        args.cases,
        num_agents,
        seed=args.seed + num_agents,
        config=config,
        interacting=not args.plain,
        symmetric_fraction=args.symmetric_fraction,
    )


def table1_set_description(args: argparse.Namespace, seconds: float) -> str:
    """How the sets of :func:`table1_cases` were drawn and how long the run took, the
    tail of a results file's first line."""
    kind = "plain" if args.plain else "interacting"
    return (
        f"{args.cases} cases + reflections per agent count ({100 * args.symmetric_fraction:.0f} "
        f"% symmetric, the rest {kind} random), seed {args.seed}, {seconds / 60:.1f} min."
    )


# The benchmark scripts' checks of their input, shared here rather than copied into each
# script: each turns input that would fail only after minutes of work into an argparse
# usage error (exit code 2) that names the argument, before that work starts.


def load_policy_or_usage_error(
    ap: argparse.ArgumentParser,
    what: str,
    name: str,
    config: CrowdNavConfig,
    weights: str | Path | None = None,
    **options: Any,
) -> Policy:
    """:func:`agents.load_policy` ``(name, config, weights, **options)``, or a usage error
    of ``ap`` that starts with ``what`` (e.g. ``"--weights"``) and says why the weights
    cannot be used, naming the file: a missing, corrupt or truncated one, or one trained
    for another norm, network or slot count."""
    from agents.weights_io import SlotCountError  # here: torch only where a policy loads

    try:
        return load_policy(name, config, weights=weights, **options)
    except SlotCountError as err:
        # The env's advice ("set the env's num_slots") is not the script's to take: its
        # config's slots are the shipped networks'.
        ap.error(
            f"{what}: {weights or name} holds a network of {err.have} neighbour slots; "
            f"{ap.prog} runs {name} with {err.wanted}, the shipped networks'; allowed: a "
            f"file trained with {err.wanted} slots (examples/train_sa_cadrl.py --agents "
            f"{err.wanted + 1})"
        )
    except (ValueError, OSError) as err:  # load_policy's refusals; an OSError: unreadable
        ap.error(f"{what}: {err}")


def cases_or_usage_error(ap: argparse.ArgumentParser, what: str, draw: Callable[[], T]) -> T:
    """``draw()`` (the cases or a probe case of a script's config), or a usage error of
    ``ap`` that starts with ``what`` (e.g. ``"--agents 100"``) where the config cannot
    place its agents (:class:`crowdnav_gym.scenarios.PlacementError`: too many for the
    area)."""
    try:
        return draw()
    except scenarios.PlacementError as err:
        ap.error(f"{what}: {err}")


def out_dir_or_usage_error(ap: argparse.ArgumentParser, what: str, path: str | Path) -> Path:
    """The folder ``path`` for a script's results, made now; a usage error of ``ap``
    starting with ``what`` (e.g. ``"--out DIR"``) if it, or a folder above it, is an
    existing file, or if it cannot be made or written to."""
    out = Path(path)
    blocker = file_in_the_way(out)
    if blocker is not None:
        ap.error(f"{what}: {blocker} is a file; allowed: an existing or new folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        ap.error(f"{what}: cannot make the folder: {err}")
    if not os.access(out, os.W_OK | os.X_OK):
        ap.error(f"{what}: the folder is not writable")
    return out


def format_cell(x: float | None, digits: int = 2) -> str:
    """A table cell: ``x`` to ``digits`` decimals, "-" where there is no figure (None or
    NaN, e.g. a norm share of a kind no trajectory met)."""
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def markdown_row(label: str, agents: int, s: Mapping[str, Any]) -> str:
    """One Table 1 row: extra time avg/75th/90th, min separation 10th/avg, norm
    preference left/right per kind, and success / collision / time-out rates."""
    pref = s["norm_preference"]

    def lr(kind: str) -> str:
        # NaN in a summary, null (None) in one read back from its JSON: no trajectory
        # met the kind.
        left, right = (format_cell(x, 0) for x in pref[kind])
        return "-" if left == "-" else f"{left} / {right}"

    times = " / ".join(
        format_cell(s[k]) for k in ("extra_time_avg", "extra_time_p75", "extra_time_p90")
    )
    sep = " / ".join(format_cell(s[k], 3) for k in ("min_sep_p10", "min_sep_avg"))
    return (
        f"| {agents} | {label} | {times} | {sep}"
        f" | {lr('passing')} | {lr('crossing')} | {lr('overtaking')} | "
        f"{s['success_rate']:.1f} / {s['collision_rate']:.1f} / {s['timeout_rate']:.1f} |"
    )


TABLE_HEADER = (
    "| agents | method | extra time avg / 75th / 90th (s) | min sep 10th / avg (m) | "
    "passing L / R (%) | crossing L / R (%) | overtaking L / R (%) | "
    "success / collision / timeout (%) |\n|---|---|---|---|---|---|---|---|"
)
