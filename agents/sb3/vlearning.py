"""Deep V-learning for SA-CADRL (paper, Algorithm 1) as a Stable-Baselines3 algorithm.

One ``learn`` step is one episode of Algorithm 1: ``cases_per_episode`` random test
cases with p ~ U(2, n) agents, every agent driven by the current value network with
epsilon-greedy exploration; each trajectory mirrored in the x-axis with probability
``mirror_prob``; state-value pairs found with the target network V' and assimilated
into the experience set E (or the bad experience set E_b for trajectories that ended in
a collision); then RMSprop on random subsets of E and E_b. Every ``eval_interval``
episodes the policy is evaluated on a fixed validation set and V' <- V. Before the first
episode, V is initialised by regression on n-agent ORCA trajectories (line 1).

``total_timesteps`` of ``learn`` counts Algorithm 1's episodes, the unit the paper
reports (and the progress bar shows).

A saved model (``save``) holds all the state its training goes on from: the networks V
and V', the optimizer, the counters and schedules, and (the zip's ``training_state``
member, :data:`TRAINING_STATE_VERSION`) Algorithm 1's own generator, the experience sets
E and E_b and the held-out ORCA pairs. A run stopped after an episode, saved, loaded and
continued to the same ``total_timesteps`` (``reset_num_timesteps=False``) therefore ends
bit for bit as the run that was never stopped. A zip saved before the member existed
loads with an :class:`IncompleteCheckpointWarning` naming what it lacks.
"""

from __future__ import annotations

import copy
import inspect
import io
import math
import os
import sys
import time
import warnings
import zipfile
from contextvars import ContextVar
from typing import TYPE_CHECKING, Any, NamedTuple, NoReturn

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import HumanOutputFormat, KVWriter, Logger
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.type_aliases import MaybeCallback, Schedule

from agents.json_records import json_ready
from agents.lookahead import GAMMA_PER_METRE
from agents.rollout import Rollout, simulate, simulate_many
from agents.sb3.experience import ExperienceSet, find_values
from agents.sb3.model_files import (
    _first_line,
    check_load_env,
    config_differences,
    crowdnav_config,
    model_source,
    read_model,
    rewind,
)
from agents.sb3.policies import (
    LEGACY_LOOKAHEAD,
    LOOKAHEAD_DEFAULTS,
    ValueNetPolicy,
    schedule_rate,
)
from crowdnav_gym import metrics, scenarios
from crowdnav_gym.config import MAP_SCENARIOS, SCENARIOS, CrowdNavConfig, is_integer
from crowdnav_gym.crowd import make_crowd
from crowdnav_gym.scenarios import Case

if TYPE_CHECKING:
    from agents.value_policy import ValuePolicy


def _check_seed(seed: Any) -> None:
    if seed is not None and not (
        isinstance(seed, (int, np.integer)) and 0 <= seed < 2**32 and seed is not True
    ):
        raise ValueError(f"VLearning seed: got {seed!r}; allowed: None or [0, 2**32 - 1]")


#: The version of the training state a model zip holds beside its networks and optimizer
#: (its ``training_state`` member): Algorithm 1's generator, the experience sets E and
#: E_b and the held-out ORCA pairs. Zips saved before the member existed count as
#: version 1 and load with an :class:`IncompleteCheckpointWarning`; a later version than
#: this is refused.
TRAINING_STATE_VERSION = 2

#: The name SB3 saves the training state under (``training_state.pth`` in the zip).
TRAINING_STATE = "training_state"

# The file VLearning.load is reading, for the warning on a zip without training state.
_loading: ContextVar[str | None] = ContextVar("vlearning_loading", default=None)
#: Where the fits now running belong, for a divergence's message: line 1, or (empty) the
#: current episode.
_fitting_in: ContextVar[str] = ContextVar("vlearning_fitting_in", default="")


class IncompleteCheckpointWarning(UserWarning):
    """A model zip saved without Algorithm 1's training state (before
    :data:`TRAINING_STATE_VERSION` 2): its networks, optimizer, counters and schedules
    load as saved, but the generator restarts from the seed and E, E_b and the ORCA
    hold-out start empty, so training on from it does not go as the saved run would have
    gone on."""


class _TrainingState:
    """The training state of ``model`` that SB3's ``data`` and the policy's and
    optimizer's state dicts leave out, as an object with ``state_dict`` and
    ``load_state_dict``: SB3 then saves it as one more member of the zip (plain tensors
    and numbers, read back with ``weights_only``) and loads it after the model is set
    up, as it does the optimizer."""

    def __init__(self, model: VLearning) -> None:
        self.model = model

    def state_dict(self) -> dict[str, Any]:
        m = self.model
        return {
            "version": TRAINING_STATE_VERSION,
            "rng": m.rng.bit_generator.state,
            "experience": _experience_state(m.experience),
            "bad_experience": _experience_state(m.bad_experience),
            "holdout": None
            if m._holdout is None
            else [torch.from_numpy(np.array(a, copy=True)) for a in m._holdout],
        }

    def load_state_dict(self, state: dict[str, Any] | None, strict: bool = True) -> None:
        m = self.model
        name = _loading.get()
        if state is None:
            if name is None:  # VLearning.load warns itself, at its caller's line
                subject = "VLearning.set_parameters: the parameters were"
                warnings.warn(_incomplete(subject, m.seed), stacklevel=4)
            return
        rng, experience, bad_experience, holdout = _parse_training_state(m, state, name)
        m.rng = rng
        _restore_experience(m.experience, *experience)
        _restore_experience(m.bad_experience, *bad_experience)
        m._holdout = holdout


def _check_policy(policy: Any, aliases: dict[str, Any]) -> None:
    """``ValueError`` naming ``policy`` unless it is VLearning's (one of the names
    ``aliases``, or the class): SB3's own refusal ("Policy MlpPolicy unknown") says
    neither what is allowed nor why SB3's policies do not fit."""
    if isinstance(policy, str) and policy in aliases:
        return
    if isinstance(policy, type) and issubclass(policy, ValueNetPolicy):
        return
    raise ValueError(
        f"VLearning policy {policy!r}; allowed: 'ValueNetPolicy' (or the class "
        "agents.sb3.ValueNetPolicy or a subclass of it): VLearning trains a state-value "
        "network that acts by its lookahead, not SB3's MlpPolicy or the like"
    )


def _missing_and_unknown(missing: set[str], unknown: set[str], shown: int | None = None) -> str:
    """``"missing a, b; unknown c"`` of the names given (each sorted, at most ``shown``)."""

    def names(group: set[str]) -> str:
        listed = sorted(group)
        more = shown is not None and len(listed) > shown
        return ", ".join(listed[:shown]) + (" ..." if more else "")

    return "; ".join(
        f"{what} {names(group)}"
        for what, group in (("missing", missing), ("unknown", unknown))
        if group
    )


def _incomplete(subject: str, seed: Any) -> IncompleteCheckpointWarning:
    """The warning for a zip without training state; ``subject`` names it ("VLearning.load:
    m.zip was")."""
    return IncompleteCheckpointWarning(
        f"{subject} saved without Algorithm 1's training state "
        f"(training state version 1; this code writes {TRAINING_STATE_VERSION}): it lacks "
        "the generator of the training cases, exploration and batches, the experience sets "
        "E and E_b and the held-out ORCA pairs. Its networks, optimizer, counters and "
        f"schedules load as saved, but the generator restarts from seed {seed} and E, E_b "
        "and the hold-out start empty, so training on from it will not go as the saved run "
        "would have gone on (save it again to write the current format from here on)"
    )


def _experience_state(e: ExperienceSet) -> dict[str, Any]:
    """An experience set's pairs as saved: only the filled part (copied, so that torch
    saves it alone, not the whole preallocated array), in the order they lie in, and
    where the next pair goes."""
    return {
        "capacity": e.capacity,
        "next": e._next,
        "states": torch.from_numpy(e.states[: e.size].copy()),
        "values": torch.from_numpy(e.values[: e.size].copy()),
    }


def _parse_training_state(
    m: VLearning, state: Any, name: str | None
) -> tuple[np.random.Generator, tuple[Any, ...], tuple[Any, ...], Any]:
    """The generator, the two experience sets' parts and the hold-out of a saved training
    state, checked before any goes into the model; ``ValueError`` naming ``name`` (the
    file) for a state of another version or shape, rather than numpy's or torch's
    errors of a half-restored model."""
    name = name or "the parameters"
    version: Any = state.get("version") if isinstance(state, dict) else None  # unchecked
    if not is_integer(version) or not 2 <= version <= TRAINING_STATE_VERSION:
        raise ValueError(
            f"VLearning.load: {name} holds training state version {version!r}; this "
            f"code reads versions 2 to {TRAINING_STATE_VERSION} (a later version was "
            "saved by newer code: load it with that code)"
        )
    allowed = "allowed: the training_state of model.get_parameters() (or a saved zip's)"
    try:
        rng = np.random.default_rng()
        rng.bit_generator.state = state["rng"]
    except Exception as e:
        raise ValueError(
            f"VLearning.load: {name} holds a training state whose generator ('rng') cannot "
            f"be restored ({_first_line(e)}); {allowed}"
        ) from e
    parts = []
    for key, what, e_set in (
        ("experience", "E", m.experience),
        ("bad_experience", "E_b", m.bad_experience),
    ):
        part = state.get(key)
        try:
            states, values = part["states"].cpu().numpy(), part["values"].cpu().numpy()
            nxt, capacity = int(part["next"]), int(part["capacity"])
        except Exception as e:
            raise ValueError(
                f"VLearning.load: {name} holds experience {what} ('{key}') that is not "
                f"capacity, next, states and values tensors ({_first_line(e)}); {allowed}"
            ) from e
        n = len(states)
        if states.ndim != 2 or states.shape[1] != e_set.states.shape[1] or len(values) != n:
            raise ValueError(
                f"VLearning.load: {name} holds experience {what} of shape "
                f"{tuple(states.shape)} with {len(values)} values; the model's joint states "
                f"have {e_set.states.shape[1]} values"
            )
        if not (n <= capacity and 0 <= nxt < capacity and (n == capacity or nxt == n)):
            # Restoring it would fail in numpy's broadcasting, or add pairs over others.
            raise ValueError(
                f"VLearning.load: {name} holds experience {what} ('{key}') of {n} pairs "
                f"with capacity {capacity} and next slot {nxt}; allowed: at most capacity "
                "pairs, the next slot in [0, capacity), and equal to the pairs held "
                "unless full"
            )
        parts.append((states, values, nxt, capacity))
    hold = state.get("holdout")
    try:
        holdout = None if hold is None else (hold[0].cpu().numpy(), hold[1].cpu().numpy())
    except Exception as e:
        raise ValueError(
            f"VLearning.load: {name} holds a hold-out ('holdout') that is not two tensors "
            f"({_first_line(e)}); {allowed}"
        ) from e
    dim = m.experience.states.shape[1]
    if holdout is not None and not (
        holdout[0].ndim == 2
        and holdout[0].shape[1] == dim
        and holdout[1].shape == holdout[0].shape[:1]
    ):
        # validation_loss would fail in torch's matmul at the next episode.
        raise ValueError(
            f"VLearning.load: {name} holds a hold-out ('holdout') of shape "
            f"{tuple(holdout[0].shape)} with values {tuple(holdout[1].shape)}; the model's "
            f"joint states have {dim} values"
        )
    return rng, parts[0], parts[1], holdout


def _restore_experience(
    e: ExperienceSet, states: np.ndarray, values: np.ndarray, nxt: int, capacity: int
) -> None:
    """Put saved pairs back in ``e`` (just made, empty). With the capacity they were
    saved with they go back where they lay, so that batches draw as they would have;
    into another capacity (``experience_size`` changed at load) they are added oldest
    first, and the newest that fit stay."""
    n = len(states)
    if capacity == e.capacity:
        e.states[:n], e.values[:n] = states, values
        e.size, e._next = n, nxt
        return
    if n == capacity:  # full: the oldest pair is the next to be replaced
        order = np.roll(np.arange(n), -nxt)
        states, values = states[order], values[order]
    e.add(states, values)


def check_open_space(config: CrowdNavConfig, where: str) -> None:
    """``ValueError``, starting with ``where``, for a config whose scenes have static
    obstacles (a map scenario or ``obstacles``). Algorithm 1's training and validation
    cases (:func:`crowdnav_gym.scenarios.mixed_case`, :func:`validation_cases`) are open
    space whatever the config, since the value network sees no static obstacles (nor may
    a value-policy crowd walk among them, :func:`crowdnav_gym.crowd.reset_crowd`); a
    model would train without a wall in sight while its config said otherwise."""
    found = []
    if config.scenario in MAP_SCENARIOS:
        found.append(f"scenario {config.scenario!r}")
    if config.obstacles:
        k = len(config.obstacles)
        found.append(f"obstacles ({k} polygon{'' if k == 1 else 's'})")
    if found:
        open_space = " | ".join(repr(s) for s in SCENARIOS if s not in MAP_SCENARIOS)
        raise ValueError(
            f"{where}: the env's config has {' and '.join(found)}; V-learning trains in "
            "open space, because the value network sees no static obstacles; allowed: "
            f"scenario {open_space} with obstacles=() (the trained policy then drives "
            "agent 0 among walls with info['action_mask'])"
        )


def validation_cases(config: CrowdNavConfig, num_random: int = 10, seed: int = 12345) -> list[Case]:
    """The fixed validation set: the symmetric canonical cases (passing, crossing,
    overtaking and, for a config of 4 or more agents, a 4-agent swap) and ``num_random``
    random cases of up to 4 agents with their reflections."""
    cases = [scenarios.passing(), scenarios.crossing(), scenarios.overtaking()]
    if config.num_agents >= 4:
        cases.append(scenarios.swap(4))
    cfg = config.replace(min_agents=None)
    cases += scenarios.test_set(num_random, min(config.num_agents, 4), seed, cfg)
    return cases


class VLearning(BaseAlgorithm):
    """Algorithm 1 of Chen et al. (IROS 2017); trains SA-CADRL and CADRL alike.

    Args (beyond SB3's):
        cases_per_episode: m, rollouts per episode.
        max_agents: n of p ~ U(2, n); default: the env's ``num_agents``.
        exploration_initial_eps / exploration_final_eps / exploration_fraction:
            epsilon-greedy schedule over the share of ``total_timesteps``.
        mirror_prob: epsilon_f, probability of mirroring a trajectory.
        mirror_both: assimilate every trajectory and its mirror image instead: line 8's
            reflection taken in full rather than sampled, so E holds each topology and
            its reflection equally and no sampling imbalance reaches the value network.
        batch_size, gradient_steps: RMSprop updates per episode on random subsets.
        bad_fraction: share of each batch drawn from E_b (when it holds pairs).
        experience_size, bad_experience_size: capacities of E and E_b.
        eval_interval: C, episodes between evaluation and V' <- V.
        init_cases, init_epochs: ORCA trajectories and regression epochs of line 1.
        num_validation_cases: random cases of the validation set, each also reflected
            (:func:`validation_cases`).
        gamma: discount per metre travelled at preferred speed.
        n_step: value targets from n-step returns bootstrapped with V' (default: whole
            returns, bootstrapped only at a time-out).
        interacting_fraction: share of training cases drawn as interacting cases
            (every agent must avoid someone), the rest plain random cases.
        symmetric_fraction: share of training cases drawn as random symmetric cases
            (:func:`crowdnav_gym.scenarios.symmetric_case`: head-on swaps and circles,
            where only the convention decides the side); the lab's own generator draws
            30 % (``scenarios.LAB_SYMMETRIC_FRACTION``).
    """

    policy_aliases = {"ValueNetPolicy": ValueNetPolicy}
    policy_class: type[ValueNetPolicy]
    policy: ValueNetPolicy
    # The settings, set from their checked values by name (update_settings and the
    # constructor), which a type checker would not see otherwise.
    cases_per_episode: int
    exploration_initial_eps: float
    exploration_final_eps: float
    batch_size: int
    gradient_steps: int
    bad_fraction: float
    eval_interval: int
    n_step: int | None
    interacting_fraction: float
    symmetric_fraction: float
    mirror_prob: float
    mirror_both: bool
    exploration_fraction: float
    experience_size: int
    bad_experience_size: int
    init_cases: int
    init_epochs: int
    num_validation_cases: int
    # None (the env's num_agents) is resolved to a count when the model is set up.
    max_agents: int
    gamma: float

    def __init__(
        self,
        policy: str | type[ValueNetPolicy],
        env: Any,
        learning_rate: float | Schedule = 1e-3,
        cases_per_episode: int = 5,
        max_agents: int | None = None,
        exploration_initial_eps: float = 0.5,
        exploration_final_eps: float = 0.05,
        exploration_fraction: float = 0.5,
        mirror_prob: float = 0.5,
        mirror_both: bool = False,
        batch_size: int = 256,
        gradient_steps: int = 10,
        bad_fraction: float = 0.2,
        experience_size: int = 200_000,
        bad_experience_size: int = 50_000,
        eval_interval: int = 25,
        init_cases: int = 200,
        init_epochs: int = 10,
        num_validation_cases: int = 10,
        gamma: float = GAMMA_PER_METRE,
        n_step: int | None = None,
        interacting_fraction: float = 0.0,
        symmetric_fraction: float = 0.0,
        policy_kwargs: dict[str, Any] | None = None,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: torch.device | str = "cpu",
        _init_setup_model: bool = True,
    ) -> None:
        # Every setting is checked before SB3 wraps the env or anything is built, so a bad
        # one costs nothing and is named, not found later as NaN values or a bare
        # TypeError deep in the buffers.
        _check_policy(policy, self.policy_aliases)
        if not callable(learning_rate):
            # SB3's schedule takes Python numbers only (np.float32 fails its assert).
            learning_rate = check_learning_rate(learning_rate)
        else:  # read at the start, as SB3 does when it builds the optimizer
            schedule_rate(learning_rate, 1.0, "VLearning learning_rate")
        _check_seed(seed)
        fixed = {
            "mirror_prob": mirror_prob,
            "mirror_both": mirror_both,
            "exploration_fraction": exploration_fraction,
            "experience_size": experience_size,
            "bad_experience_size": bad_experience_size,
            "init_cases": init_cases,
            "init_epochs": init_epochs,
            "num_validation_cases": num_validation_cases,
            "max_agents": max_agents,
            "gamma": gamma,
        }
        for name, value in fixed.items():
            _check(name, value, FIXED_RANGES[name])
        settings = {
            "cases_per_episode": cases_per_episode,
            "exploration_initial_eps": exploration_initial_eps,
            "exploration_final_eps": exploration_final_eps,
            "batch_size": batch_size,
            "gradient_steps": gradient_steps,
            "bad_fraction": bad_fraction,
            "eval_interval": eval_interval,
            "n_step": n_step,
            "interacting_fraction": interacting_fraction,
            "symmetric_fraction": symmetric_fraction,
        }
        _check_settings(settings)
        # The lookahead's horizons are saved with the model, so that a checkpoint resumes
        # with the horizons it was trained with, whatever the defaults later become.
        if policy_kwargs is not None and not isinstance(policy_kwargs, dict):
            raise ValueError(
                f"VLearning policy_kwargs: got {type(policy_kwargs).__name__} "
                f"{policy_kwargs!r}; allowed: None or a dict of ValueNetPolicy's arguments "
                "(network, net_kwargs, horizon, horizon_distance, shortest_horizon, "
                "turn_cost, speed_cost, optimizer_class, optimizer_kwargs)"
            )
        policy_kwargs = {**LOOKAHEAD_DEFAULTS, **(policy_kwargs or {})}
        if "config" in policy_kwargs:
            # It would have replaced the env's config as the world the model trains and
            # scores in, and stayed with the model through every load.
            raise ValueError(
                "VLearning policy_kwargs 'config': the model takes its config from the env; "
                "allowed: gym.make('CrowdNav-v0', config=..., ...) for another config"
            )
        space = getattr(env, "action_space", None)
        if space is not None and not isinstance(space, spaces.Discrete):
            raise ValueError(
                f"VLearning needs the env's Discrete candidate set (action_type='discrete'); "
                f"got action space {space}"
            )
        super().__init__(
            policy,
            env,
            learning_rate,
            policy_kwargs=policy_kwargs,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            supported_action_spaces=(spaces.Discrete,),
            support_multi_env=True,
        )
        self.update_settings(**settings)
        for name, value in fixed.items():
            setattr(self, name, _plain(value))
        #: ``max_agents`` as asked: None follows the env's agent count, in every env the
        #: model is loaded into (``max_agents`` itself is the count resolved).
        self.max_agents_setting: int | None = self.max_agents
        self.initialised = False
        self.exploration_rate = exploration_initial_eps
        self.eval_history: list[dict[str, Any]] = []
        self.init_validation_loss: list[float] = []
        #: The phases of :func:`agents.training.train` that trained the model (the
        #: record's ``phases``), saved with it; empty for a model trained otherwise.
        self.training_phases: list[dict[str, Any]] = []
        if _init_setup_model:
            self._setup_model()

    def update_settings(self, **settings: Any) -> None:
        """Set any of ``SETTING_RANGES``' settings (``n_step`` may also be None: whole
        returns, bootstrapped only at a time-out); a resumed run changes them this way.
        Raises ``ValueError`` naming the setting and its range, before changing any."""
        _check_settings(settings)
        for name, value in settings.items():
            setattr(self, name, _plain(value))

    # -- set-up ---------------------------------------------------------------------
    def _setup_model(self) -> None:
        if "horizon_distance" not in self.policy_kwargs:
            # Saved before the per-agent horizons: one fixed horizon for every agent,
            # 2 s unless it chose its own.
            self.policy_kwargs = {**LEGACY_LOOKAHEAD, **self.policy_kwargs}
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        config = self._env_config()
        # Saved with the model, so that a saved model loads without an env.
        self.env_config = config.to_dict()
        # The env's config wins over any in the saved policy_kwargs (older code took one).
        kwargs = {**self.policy_kwargs, "config": self.env_config}
        self.policy = self.policy_class(
            self.observation_space, self.action_space, self.lr_schedule, **kwargs
        )
        self.policy = self.policy.to(self.device)
        self.config = self.policy.config
        if self.policy.network == "cadrl" and self.config.num_slots != 1:
            # Its experience would be joint states with every slot, which the two-agent
            # network cannot take: the first fit would fail deep inside torch.
            raise ValueError(
                f"VLearning with network 'cadrl': CADRL learns from two-agent joint states; "
                f"the env has num_slots {self.config.num_slots}; allowed: num_slots=1 "
                "(the trained policy acts among more neighbours by minimax, "
                "agents.load_policy('cadrl', weights=...))"
            )
        n = getattr(self, "max_agents_setting", self.max_agents) or self.config.num_agents
        if n < 2:
            raise ValueError(f"max_agents {n}; allowed: >= 2 (Algorithm 1 draws p ~ U(2, n))")
        self.max_agents = n
        self._make_buffers()

    def set_random_seed(self, seed: int | None = None) -> None:
        """SB3's seeding (python, numpy, torch, the action space and the env), and the
        generator that draws Algorithm 1's training cases, exploration and batches, so
        that a seed set after construction governs the training that follows as one
        given to the constructor does (the initial weights, made at construction,
        stay). The model records it as its ``seed``."""
        _check_seed(seed)
        super().set_random_seed(seed)
        if seed is not None:
            self.seed = seed
            if hasattr(self, "rng"):  # not yet during _setup_model, which makes it next
                self.rng = np.random.default_rng(seed)

    def _make_buffers(self) -> None:
        dim = self.config.obs_dim
        self.experience = ExperienceSet(self.experience_size, dim)
        self.bad_experience = ExperienceSet(self.bad_experience_size, dim)
        self.rng = np.random.default_rng(self.seed)
        self.validation = validation_cases(self.config, self.num_validation_cases)
        self._holdout: tuple[np.ndarray, np.ndarray] | None = None

    def _env_config(self) -> CrowdNavConfig:
        """The env's config; for a model loaded without an env, the config it was saved
        with."""
        if self.env is not None:
            config = crowdnav_config(self.env)
        else:
            saved = getattr(self, "env_config", None)
            if saved is None:
                raise ValueError(
                    "VLearning needs an env (CrowdNav-v0) to read its config from (models "
                    "saved before the config was stored with them load only with env=...)"
                )
            config = CrowdNavConfig.from_kwargs(**saved)
        check_open_space(config, "VLearning")
        return config

    @classmethod
    def load(  # type: ignore[override]
        cls,
        path: str | os.PathLike[str] | io.BufferedIOBase,
        env: Any = None,
        device: torch.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> VLearning:
        """SB3's ``load``, with the file and the env checked first. Raises
        ``FileNotFoundError`` for a missing file and ``ValueError`` naming the file for
        anything but a model zip of :meth:`save` (a weight file, a corrupt zip, another
        algorithm's model), for an env that is not CrowdNav, has another slot count or
        action set than the model or static obstacles (:func:`check_open_space`), and for
        a setting in ``kwargs`` out of its range, or a training state of a later version
        than this code's. A zip saved before the training state was kept loads with an
        :class:`IncompleteCheckpointWarning`."""
        source, name = model_source(path)
        data = read_model(source, name, custom_objects)
        if env is not None:
            check_load_env(name, data, env)
            check_open_space(crowdnav_config(env), "VLearning.load")
            # Checked above in the model's terms (shape, slots, actions). The space's
            # bounds are the env's: a model saved when they were narrower (distances
            # within 1e4 m, as before) must not fail SB3's equality check.
            custom_objects = {"observation_space": env.observation_space, **(custom_objects or {})}
        # SB3 sets ``kwargs`` on the loaded model as they are, whatever their names: a
        # misspelt setting would be kept as an attribute nothing reads.
        known = {*data, *inspect.signature(cls.__init__).parameters} - {
            "self",
            "policy",
            "env",
            "_init_setup_model",
        }
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise ValueError(
                f"VLearning.load: unknown setting(s) {', '.join(map(repr, unknown))}; "
                f"allowed: {', '.join((*SETTING_RANGES, *FIXED_RANGES, 'learning_rate'))}"
                " (or another of the model's saved attributes)"
            )
        # Check those with ranges.
        for key, value in kwargs.items():
            if key in SETTING_RANGES:
                _check(key, value, SETTING_RANGES[key])
            elif key in FIXED_RANGES:
                _check(key, value, FIXED_RANGES[key])
            elif key == "learning_rate" and not callable(value):
                check_learning_rate(value)
            kwargs[key] = _plain(value)
        if "max_agents" in kwargs:
            kwargs["max_agents_setting"] = kwargs["max_agents"]
        elif "max_agents_setting" not in data:
            # Saved before the setting was kept apart from its resolved count: the count.
            kwargs["max_agents_setting"] = data.get("max_agents")
        with zipfile.ZipFile(rewind(source)) as archive:
            if f"{TRAINING_STATE}.pth" not in archive.namelist():
                subject = f"VLearning.load: {name} was"
                warnings.warn(_incomplete(subject, data.get("seed")), stacklevel=2)
        token = _loading.set(name)
        try:
            return super().load(
                rewind(source),
                env=env,
                device=device,
                custom_objects=custom_objects,
                print_system_info=print_system_info,
                force_reset=force_reset,
                **kwargs,
            )
        finally:
            _loading.reset(token)

    def _setup_lr_schedule(self) -> None:
        # SB3 takes a constant rate only as a Python number (np.float32 fails its assert);
        # agents.training sets learning_rate directly on a resumed model.
        self.learning_rate = _plain(self.learning_rate)
        super()._setup_lr_schedule()

    def _excluded_save_params(self) -> list[str]:
        # The generator, E, E_b and the hold-out are saved, but as the training_state
        # member (tensors, not pickles in the JSON data); the validation set and the
        # config are made again from the saved env_config.
        return [
            *super()._excluded_save_params(),
            "experience",
            "bad_experience",
            "rng",
            "validation",
            "_holdout",
            "config",
        ]

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        if self._custom_logger or self.tensorboard_log is not None:
            return super()._setup_learn(
                total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
            )
        # SB3's default logger makes a folder in the temp dir (SB3-<date>) on every
        # learn, even when it writes no file; the same outputs need none.
        outputs: list[KVWriter] = [HumanOutputFormat(sys.stdout)] if self.verbose >= 1 else []
        self._logger, self._custom_logger = Logger(None, outputs), True
        try:
            return super()._setup_learn(
                total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
            )
        finally:
            self._custom_logger = False

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.optimizer", TRAINING_STATE], []

    @property
    def training_state(self) -> _TrainingState:
        """Algorithm 1's generator, E, E_b and the ORCA hold-out, as SB3 saves and
        loads state dicts (``state_dict`` / ``load_state_dict``)."""
        return _TrainingState(self)

    def set_parameters(
        self,
        load_path_or_dict: str | dict[str, Any],
        exact_match: bool = True,
        device: torch.device | str = "auto",
    ) -> None:
        """SB3's ``set_parameters``; parameters saved without the training state (a zip
        saved before it was kept) load with an :class:`IncompleteCheckpointWarning`
        where ``exact_match`` asks for every part, instead of SB3's bare error of
        mismatched names."""
        params = load_path_or_dict
        if not isinstance(params, dict):
            try:
                source, name = model_source(params)
            except (ValueError, FileNotFoundError) as e:  # model_source speaks for load
                raise type(e)(
                    str(e).replace("VLearning.load", "VLearning.set_parameters", 1)
                ) from e
            try:
                _, params, _ = load_from_zip_file(rewind(source), device=device, load_data=False)
            except Exception as e:  # not a zip, a bad .pth: each fails its own way
                raise ValueError(
                    f"VLearning.set_parameters: {name} is not a model zip ({_first_line(e)}); "
                    "allowed: a .zip written by VLearning.save, or model.get_parameters()"
                ) from e
        if exact_match:
            # Checked before the training state's warning, which says the rest loads.
            expected = set(self._get_torch_save_params()[0]) - {TRAINING_STATE}
            missing, unknown = expected - set(params), set(params) - {*expected, TRAINING_STATE}
            if missing or unknown:
                raise ValueError(
                    f"VLearning.set_parameters: {_missing_and_unknown(missing, unknown)}"
                    f"; allowed: {', '.join(sorted(expected))} and {TRAINING_STATE} "
                    "(model.get_parameters() gives them), or exact_match=False for a part"
                )
        if exact_match and TRAINING_STATE not in params:
            params = {**params, TRAINING_STATE: None}
        # Every part checked before any is set: SB3 sets them one by one, so that a bad
        # optimizer state would leave the new weights under the old optimizer.
        self._check_parameters(params, exact_match)
        super().set_parameters(params, exact_match=exact_match, device=device)

    def _check_parameters(self, params: dict[str, Any], exact_match: bool) -> None:
        """``ValueError`` naming the part of ``params`` that this model cannot take: a
        policy state dict with other names, shapes or non-finite values than its own, an
        optimizer state of another network, a training state of another shape."""
        where = "VLearning.set_parameters"
        allowed = "allowed: model.get_parameters() of a model with this one's network and slots"
        policy = params.get("policy")
        if policy is not None:
            if not isinstance(policy, dict):
                raise ValueError(
                    f"{where}: policy is {type(policy).__name__}, not a state dict; {allowed}"
                )
            own = self.policy.state_dict()
            missing = set(own) - set(policy) if exact_match else set()
            unknown = set(policy) - set(own)
            if missing or unknown:
                shown = _missing_and_unknown(missing, unknown, shown=4)
                raise ValueError(f"{where}: policy state dict: {shown}; {allowed}")
            for key, value in policy.items():
                if not isinstance(value, torch.Tensor) or value.shape != own[key].shape:
                    got = (
                        tuple(value.shape)
                        if isinstance(value, torch.Tensor)
                        else type(value).__name__
                    )
                    raise ValueError(
                        f"{where}: policy {key} is {got}; the model's is a tensor of shape "
                        f"{tuple(own[key].shape)}; {allowed}"
                    )
                if value.is_floating_point() and not bool(torch.isfinite(value).all()):
                    raise ValueError(
                        f"{where}: policy {key} holds NaN or inf; allowed: finite weights "
                        "(a run whose training diverged?)"
                    )
        optimizer = params.get("policy.optimizer")
        if optimizer is not None:
            try:
                copy.deepcopy(self.policy.optimizer).load_state_dict(optimizer)
            except Exception as e:
                raise ValueError(
                    f"{where}: policy.optimizer is not this model's optimizer state "
                    f"({_first_line(e)}); {allowed}"
                ) from e
        if params.get(TRAINING_STATE) is not None:
            _parse_training_state(self, params[TRAINING_STATE], _loading.get())

    def set_env(self, env: Any, force_reset: bool = True) -> None:
        """SB3's ``set_env``, for an env with the model's config only: Algorithm 1 runs its
        episodes in the world of the config the model was built or loaded with, so another
        env's (more agents, another norm) would not be what it trains on. ``ValueError``
        naming the settings that differ, or the static obstacles of a config with them
        (:func:`check_open_space`); ``VLearning.load(path, env=env)`` takes the env's
        config for a saved model."""
        env_config = crowdnav_config(env)
        # Before the comparison: a model saved under such a config (before this check)
        # would otherwise be given its env back.
        check_open_space(env_config, "VLearning.set_env")
        if hasattr(self, "config"):
            shown = config_differences(self.config, env_config, "model")
            if shown:
                raise ValueError(
                    f"VLearning.set_env: the env's config differs from the model's in {shown}; "
                    "allowed: an env with the model's config. To go on under another config, "
                    "save the model and VLearning.load(path, env=env)"
                )
        space = env.observation_space
        if getattr(space, "shape", None) == self.observation_space.shape and space != (
            self.observation_space
        ):
            # The same joint state (the config is the model's) under other bounds: a model
            # saved while distances were bounded by 1e4 m takes the env's, as in load.
            self.observation_space = self.policy.observation_space = space
        super().set_env(env, force_reset)
        if not hasattr(self, "experience"):
            self.config = self.policy.config
            self._make_buffers()

    # -- Algorithm 1 ----------------------------------------------------------------
    @property
    def value_policy(self) -> ValuePolicy:
        """The agents-level policy (SA-CADRL or CADRL) sharing the trained network."""
        return self.policy.agent_policy

    def _rollouts(self, cases: list[Case], epsilon: float) -> list[Rollout]:
        pol = self.value_policy
        pol.epsilon, pol.rng = epsilon, self.rng
        try:
            return simulate_many(cases, pol, self.config, self.rng, record_states=True)
        finally:
            pol.epsilon = 0.0

    def _bootstrap(self, states: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            x = torch.as_tensor(states, dtype=torch.float32)
            return self.policy.value_net_target(x).cpu().numpy().astype(np.float64)

    def _assimilate(self, rollouts: list[Rollout]) -> None:
        for ro in rollouts:
            sides: tuple[bool, ...]
            if getattr(self, "mirror_both", False):
                sides = (False, True)
            else:
                sides = (bool(self.rng.random() < self.mirror_prob),)
            for mirror in sides:
                s, v, bad = find_values(
                    ro, self.config, self.gamma, self._bootstrap, mirror, self.n_step
                )
                self.experience.add(s[~bad], v[~bad])
                self.bad_experience.add(s[bad], v[bad])

    def _random_cases(self, k: int) -> list[Case]:
        out = []
        for _ in range(k):
            p = int(self.rng.integers(2, self.max_agents + 1))
            busy = bool(self.rng.random() < getattr(self, "interacting_fraction", 0.0))
            # Models saved before the option existed load without the attribute.
            share = getattr(self, "symmetric_fraction", 0.0)
            out.append(scenarios.mixed_case(self.rng, p, self.config, busy, share))
        return out

    def _update_learning_rate(
        self, optimizers: list[torch.optim.Optimizer] | torch.optim.Optimizer
    ) -> None:
        # SB3's own would hand a schedule's NaN to torch (a bare "Invalid learning rate"
        # from inside the optimizer, or NaN weights from inf), or fail float() on a
        # string; the schedule is read once here and checked first.
        progress = self._current_progress_remaining
        lr = schedule_rate(self.lr_schedule, progress, "VLearning learning_rate")
        self.logger.record("train/learning_rate", lr)
        for optimizer in optimizers if isinstance(optimizers, list) else [optimizers]:
            for group in optimizer.param_groups:
                group["lr"] = lr

    def _fit(self, states: np.ndarray, values: np.ndarray) -> float:
        self.policy.set_training_mode(True)
        pred = self.policy.value_net(torch.as_tensor(states))
        loss = torch.nn.functional.mse_loss(pred, torch.as_tensor(values))
        self.policy.optimizer.zero_grad()
        loss.backward()
        self.policy.optimizer.step()
        value = float(loss.item())
        if not math.isfinite(value):
            self._diverged(f"the loss was {value:g}")
        return value

    def _check_weights(self) -> None:
        # Once per episode and per epoch of line 1, not per step: the test costs a tenth
        # of a fit, and weights turned NaN by a step make the next step's loss NaN.
        if not all(bool(torch.isfinite(w).all()) for w in self.policy.value_net.parameters()):
            self._diverged("the value network's weights are no longer all finite")

    def _diverged(self, found: str) -> NoReturn:
        # Left to run on, every later episode would act on NaN scores (argmax picks
        # action 0) and the weights would be saved into a file load refuses.
        lr = self.policy.optimizer.param_groups[0]["lr"]
        where = _fitting_in.get() or f"episode {self._episode_num + 1}"
        raise TrainingDivergedError(
            f"VLearning: training diverged in {where} "
            f"at learning rate {lr:g}: {found}; allowed: a finite loss and weights, e.g. "
            "with a smaller learning_rate (the last checkpoint, if any, holds the weights "
            "before)"
        )

    def _train_step(self) -> float:
        # The optimizer follows the schedule, as in SB3's algorithms: a callable
        # learning_rate, or a rate set on a loaded model, takes effect here.
        self._update_learning_rate(self.policy.optimizer)
        losses: list[float] = []
        if len(self.experience) == 0 and len(self.bad_experience) == 0:
            return float("nan")  # nothing to fit yet (init_cases=0, no episode yet)
        if len(self.experience) == 0:
            # Only E_b has pairs (init_cases=0, or a checkpoint without E, and an episode
            # whose every trajectory collided): the batch is all E_b until E has some.
            n_bad = self.batch_size
        elif len(self.bad_experience):
            n_bad = int(round(self.batch_size * self.bad_fraction))
        else:
            n_bad = 0
        for _ in range(self.gradient_steps):
            parts = []
            if n_bad < self.batch_size:
                parts.append(self.experience.sample(self.batch_size - n_bad, self.rng))
            if n_bad:
                parts.append(self.bad_experience.sample(n_bad, self.rng))
            s = np.concatenate([p[0] for p in parts])
            v = np.concatenate([p[1] for p in parts])
            losses.append(self._fit(s, v))
        self._check_weights()
        return float(np.mean(losses)) if losses else float("nan")

    def initialise(self) -> None:
        """Line 1: regression of V on n-agent ORCA trajectories (10 % held out)."""
        self.initialised = True
        self._update_learning_rate(self.policy.optimizer)
        if self.init_cases == 0:
            self.policy.sync_target()
            return
        orca = make_crowd("orca")
        pairs = []
        for case in self._random_cases(self.init_cases):
            ro = simulate(case, orca, self.config, self.rng, record_states=True)
            s, v, _ = find_values(ro, self.config, self.gamma, lambda x: np.zeros(len(x)))
            pairs.append((s, v))
        s = np.concatenate([p[0] for p in pairs])
        v = np.concatenate([p[1] for p in pairs])
        order = self.rng.permutation(len(s))
        cut = max(1, len(s) // 10)
        hold, train = order[:cut], order[cut:]
        self._holdout = (s[hold], v[hold])
        self.experience.add(s[train], v[train])
        token = _fitting_in.set(LINE_1)
        try:
            for _ in range(self.init_epochs):
                perm = self.rng.permutation(train)
                for start in range(0, len(perm), self.batch_size):
                    b = perm[start : start + self.batch_size]
                    self._fit(s[b], v[b])
                self._check_weights()
                self.init_validation_loss.append(self.validation_loss())
        finally:
            _fitting_in.reset(token)
        self.policy.sync_target()

    def validation_loss(self) -> float:
        """MSE of V on the held-out ORCA state-value pairs (NaN before initialisation)."""
        if self._holdout is None:
            return float("nan")
        with torch.no_grad():
            s, v = self._holdout
            pred = self.policy.value_net(torch.as_tensor(s))
            return float(torch.nn.functional.mse_loss(pred, torch.as_tensor(v)))

    def evaluate(self) -> dict[str, Any]:
        """Greedy rollouts on the validation set: Table 1 metrics and canonical sides."""
        rollouts = self._rollouts(self.validation, epsilon=0.0)
        summary = metrics.summarize([metrics.case_metrics(r.trajectory) for r in rollouts])
        canonical = {
            c.name: r
            for c, r in zip(self.validation, rollouts, strict=True)
            if c.name in ("passing", "overtaking")
        }
        summary["passing_side"] = metrics.passing_side(canonical["passing"].trajectory)
        summary["overtaking_side"] = metrics.passing_side(canonical["overtaking"].trajectory)
        summary["episode"] = self.num_timesteps
        return summary

    def _exploration(self) -> float:
        frac = 1.0 - self._current_progress_remaining
        if frac >= self.exploration_fraction or self.exploration_fraction == 0:
            return self.exploration_final_eps
        a = frac / self.exploration_fraction
        return self.exploration_initial_eps + a * (
            self.exploration_final_eps - self.exploration_initial_eps
        )

    def learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "VLearning",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> VLearning:
        """Run ``total_timesteps`` episodes of Algorithm 1 (more, with
        ``reset_num_timesteps=False``). ``callback``'s ``on_step`` comes once per episode,
        after its training and, every ``eval_interval`` episodes, its validation and
        V' <- V. Raises ``ValueError`` before any work for a count that is not an integer
        >= 1 or a model without an env."""
        # SB3 compares the count with num_timesteps: -1 or NaN would run nothing, 1.5 two
        # episodes, and "2" or None fail with a bare TypeError.
        if not is_integer(total_timesteps) or total_timesteps < 1:
            raise ValueError(
                f"VLearning.learn total_timesteps: got {total_timesteps!r}; allowed: an "
                "integer >= 1 (Algorithm 1 episodes)"
            )
        if self.env is None:  # SB3 would fail a bare assert in _setup_learn
            raise ValueError(
                "VLearning.learn needs an env: load the model with VLearning.load(path, "
                "env=env) or call model.set_env(env)"
            )
        total, callback = self._setup_learn(
            int(total_timesteps), callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        callback.on_training_start(locals(), globals())
        if not self.initialised:
            start = time.perf_counter()
            self.initialise()
            self.logger.record("init/validation_loss", self.validation_loss())
            self.logger.record("init/seconds", time.perf_counter() - start)
        while self.num_timesteps < total:
            # The progress of this learn, not the one a previous learn left (a second
            # learn would start its schedule where the first ended), nor of another total.
            self._update_current_progress_remaining(self.num_timesteps, total)
            self.exploration_rate = self._exploration()
            rollouts = self._rollouts(
                self._random_cases(self.cases_per_episode), self.exploration_rate
            )
            self._assimilate(rollouts)
            loss = self._train_step()
            self.num_timesteps += 1
            self._episode_num += 1
            self._update_current_progress_remaining(self.num_timesteps, total)
            self._record_rollouts(rollouts, loss)
            # The episode's validation and V' <- V come before the callback, so that it
            # sees the episode complete: a model it saves (agents.training's checkpoints)
            # resumes as the run goes on, and one it stops has had them.
            if self.num_timesteps % self.eval_interval == 0:
                self._evaluate_and_sync()
            # One Algorithm 1 episode ends per env, as SB3's episode-counting callbacks
            # (StopTrainingOnMaxEpisodes) read it.
            dones = np.ones(self.n_envs, dtype=bool)
            infos: list[dict[str, Any]] = [{} for _ in dones]
            callback.update_locals(locals())
            stop = not callback.on_step()
            # Dumped before a stop too: the episode's records (its validation's among them)
            # would be lost otherwise.
            if log_interval and (stop or self.num_timesteps % log_interval == 0):
                self.logger.dump(step=self.num_timesteps)
            if stop:
                break
        callback.on_training_end()
        return self

    def _record_rollouts(self, rollouts: list[Rollout], loss: float) -> None:
        traj = [r.trajectory for r in rollouts]
        self.logger.record("train/loss", loss)
        self.logger.record("train/exploration_rate", self.exploration_rate)
        self.logger.record("train/experience", len(self.experience))
        self.logger.record("train/bad_experience", len(self.bad_experience))
        self.logger.record("rollout/success_rate", np.mean([t.reached.all() for t in traj]))
        self.logger.record("rollout/collision_rate", np.mean([t.collided.any() for t in traj]))
        self.logger.record("time/episodes", self.num_timesteps)
        if self._holdout is not None:
            self.logger.record("train/orca_validation_loss", self.validation_loss())

    def _evaluate_and_sync(self) -> None:
        ev = self.evaluate()
        # As a loaded model holds it (SB3 keeps it as JSON), so a resumed run's matches.
        self.eval_history.append(json_ready(ev))
        for key in (
            "success_rate",
            "collision_rate",
            "timeout_rate",
            "extra_time_avg",
            "min_sep_p10",
        ):
            self.logger.record(f"eval/{key}", ev[key])
        for kind, (left, right) in ev["norm_preference"].items():
            self.logger.record(f"eval/{kind}_right_pct", right)
            self.logger.record(f"eval/{kind}_left_pct", left)
        self.logger.record("eval/passing_right", float(ev["passing_side"] == "right"))
        self.logger.record("eval/overtaking_left", float(ev["overtaking_side"] == "left"))
        self.policy.sync_target()


class Range(NamedTuple):
    """The values a setting allows: an integer in [lo, hi] where both bounds are ints (a
    count), True or False where both are bools (a flag), else any number in [lo, hi]
    ((lo, hi] with ``lo_open``). Numpy numbers count as numbers. ``none``, where given,
    says what None means, and allows it; ``note`` says what the setting is, for the
    message."""

    lo: float
    hi: float
    lo_open: bool = False
    none: str | None = None
    note: str = ""


#: The settings a resumed run may change (:meth:`VLearning.update_settings`): case
#: sampling, exploration, value targets and the fitting schedule, with their ranges.
SETTING_RANGES: dict[str, Range] = {
    "cases_per_episode": Range(1, 10_000),
    "exploration_initial_eps": Range(0.0, 1.0),
    "exploration_final_eps": Range(0.0, 1.0),
    "batch_size": Range(1, 10**7),
    "gradient_steps": Range(0, 10**6),
    "bad_fraction": Range(0.0, 1.0),
    "eval_interval": Range(1, 10**7),
    "n_step": Range(1, 10**6, none="whole returns, bootstrapped only at a time-out"),
    "interacting_fraction": Range(0.0, 1.0),
    "symmetric_fraction": Range(0.0, 1.0),
}

#: The settings fixed when a model is made: used up at the start (line 1's ORCA
#: regression), or shaping the buffers, the case draw and the value targets for the whole
#: run. A resumed run keeps them (``agents.training`` refuses a change), but for
#: ``mirror_both``, which only chooses how each later episode is assimilated.
FIXED_RANGES: dict[str, Range] = {
    "mirror_prob": Range(0.0, 1.0),
    "mirror_both": Range(False, True),
    "exploration_fraction": Range(0.0, 1.0),
    # E and E_b are allocated in full up front (float32 (capacity, obs_dim)).
    "experience_size": Range(1, 10**8),
    "bad_experience_size": Range(1, 10**8),
    "init_cases": Range(0, 10**7),
    "init_epochs": Range(0, 10**6),
    "num_validation_cases": Range(0, 10**5),
    # Algorithm 1 draws p ~ U(2, n) agents per case.
    "max_agents": Range(2, 1000, none="the env's num_agents"),
    # gamma^(d) discounts a reward d metres of travel away: 0 would leave no value but
    # the next step's, above 1 the values grow with the way to go, NaN makes them NaN.
    "gamma": Range(
        0.0,
        1.0,
        lo_open=True,
        note="discount per metre at preferred speed; the paper's 0.97 per 0.5 m is "
        f"{GAMMA_PER_METRE:.4f}",
    ),
}


#: Where a divergence in Algorithm 1's initialisation is said to have happened.
LINE_1 = "line 1 (the regression on ORCA trajectories)"


class TrainingDivergedError(RuntimeError):
    """A gradient step of Algorithm 1 left the value network's loss or weights NaN or
    inf; the message names the episode and the learning rate."""


def check_learning_rate(lr: Any) -> float:
    """``lr`` as a Python float; raises ``ValueError`` unless it is a number (numpy's too)
    in (0, 1]."""
    number = isinstance(lr, (int, float, np.integer, np.floating)) and not isinstance(lr, bool)
    if not (number and 0.0 < lr <= 1.0):  # NaN fails the comparison
        raise ValueError(
            f"VLearning learning_rate: got {lr!r}; allowed: (0, 1] or a schedule (a "
            "callable of the remaining progress)"
        )
    return float(lr)


def _check(name: str, value: Any, allowed: Range) -> None:
    """Raises ``ValueError`` naming ``name``, ``value`` and ``allowed`` unless ``value``
    is one of the values ``allowed`` describes (see :class:`Range`)."""
    lo, hi = allowed.lo, allowed.hi
    if value is None and allowed.none is not None:
        return
    if isinstance(lo, bool) and isinstance(hi, bool):
        # Any truthy value would pass bool(); a string such as "no" is almost surely a
        # mistake, not True.
        ok = isinstance(value, (bool, np.bool_))
        text = "True or False"
    else:
        counts = isinstance(lo, int) and isinstance(hi, int)
        kinds = (int, np.integer) if counts else (int, float, np.integer, np.floating)
        ok = isinstance(value, kinds) and not isinstance(value, bool)
        # NaN fails every comparison, and the bounds are finite, so inf fails too.
        ok = ok and (lo < value if allowed.lo_open else lo <= value) and value <= hi
        bracket = "(" if allowed.lo_open else "["
        text = f"an integer in [{lo}, {hi}]" if counts else f"{bracket}{lo}, {hi}]"
    if allowed.none is not None:
        text = f"None ({allowed.none}) or {text}"
    if allowed.note:
        text = f"{text} ({allowed.note})"
    if not ok:
        raise ValueError(f"VLearning {name}: got {value!r}; allowed: {text}")


def _check_settings(settings: dict[str, Any]) -> None:
    """Raises ``ValueError`` for a name not in ``SETTING_RANGES`` or a value out of its
    range: every one checked before the caller changes any."""
    for name, value in settings.items():
        if name not in SETTING_RANGES:
            raise ValueError(f"VLearning setting {name!r}; allowed: {', '.join(SETTING_RANGES)}")
        _check(name, value, SETTING_RANGES[name])


def _plain(value: Any) -> Any:
    """Numpy scalars as Python numbers: SB3 saves those as JSON, numpy's as pickles."""
    return value.item() if isinstance(value, np.generic) else value
