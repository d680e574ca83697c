"""Decision makers for crowdnav-gym: ORCA, CADRL and SA-CADRL, behind one interface.

``load_policy(name)`` returns a :class:`agents.base.Policy`: ``act(observations)`` maps
env observations to env actions, and the object can drive the env's crowd
(``gymnasium.make("CrowdNav-v0", crowd=policy)``).
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from agents.base import Policy
from crowdnav_gym.config import NORMS, CrowdNavConfig, is_integer
from crowdnav_gym.orca import ORCAParams

if TYPE_CHECKING:
    # For type checkers only: at run time they are imported on first use (__getattr__).
    from agents import evaluation as evaluation
    from agents import fast_inference as fast_inference
    from agents import lookahead as lookahead
    from agents import networks as networks
    from agents import orca as orca
    from agents import rollout as rollout
    from agents import sb3 as sb3
    from agents import training as training
    from agents import value_policy as value_policy
    from agents import weights_io as weights_io

__all__ = ["POLICY_NAMES", "TRAINED_POLICY_NAMES", "Policy", "load_policy", "weights_path"]

#: The public submodules that ``agents.NAME`` imports on first use, so that the dotted
#: names the README gives work after a bare ``import agents`` (importing them all up
#: front would load torch and Stable-Baselines3 for ORCA alone).
_SUBMODULES = (
    "base",
    "evaluation",
    "fast_inference",
    "lookahead",
    "networks",
    "orca",
    "rollout",
    "sb3",
    "training",
    "value_policy",
    "weights_io",
)

#: Every name ``load_policy`` accepts.
POLICY_NAMES = ("orca", "cadrl", "sa-cadrl-none", "sa-cadrl-left", "sa-cadrl-right")
#: The value policies, whose shipped weights were trained (ORCA has none).
TRAINED_POLICY_NAMES = tuple(n for n in POLICY_NAMES if n != "orca")
WEIGHTS_DIR = Path(__file__).parent / "weights"


def weights_path(name: str) -> Path:
    """Where the shipped weights of policy ``name`` live."""
    return WEIGHTS_DIR / f"{name}.pt"


def load_policy(
    name: str,
    config: CrowdNavConfig | None = None,
    weights: str | Path | None = None,
    untrained: bool = False,
    lookahead_reward: dict[str, Any] | None = None,
    norm_window: float | None = None,
    seed: int | None = None,
    orca_params: ORCAParams | None = None,
) -> Policy:
    """The policy called ``name`` (one of :data:`POLICY_NAMES`).

    ``config`` describes the env the policy acts in (action set, time step, slots). A
    policy scores its lookahead with the reward its network learnt: the norm of its name
    and the reward magnitudes (:data:`crowdnav_gym.config.REWARD_FIELDS`) that its weight
    file records; for a file that records none, and for an untrained network, those of
    ``config``. ``weights`` overrides the shipped weight file; ``untrained=True`` builds
    a fresh network instead (for training or tests), whose initial weights come from
    ``seed`` (default 0) alone. ``lookahead_reward`` overrides
    reward fields of the lookahead last, e.g. ``{"norm_penalty": -0.1}`` to trade norm
    compliance for time (the paper: the trade-off "can be controlled by tuning q_n").
    ``norm_window`` (s) charges R_norm only over the first seconds of the lookahead
    horizon (:attr:`agents.lookahead.Lookahead.norm_window`); None, the default, takes
    the window the weight file records (its ``"lookahead"`` metadata, see
    :func:`agents.training.train`), or the whole horizon where it records none. A window
    of 10 s (the longest allowed, no shorter than any horizon) charges the whole horizon
    whatever the file records. ``orca_params`` (:class:`crowdnav_gym.orca.ORCAParams`,
    for ``"orca"`` only) replaces the baseline's parameters, RVO2's with a 0.1 m safety
    margin (:data:`agents.orca.BASELINE_MARGIN`); all of them, so give the margin too,
    e.g. ``ORCAParams(time_horizon=2.0, safety_margin=0.1)`` (ORCAParams' own margin is
    RVO2's 0, with which ORCA drives agents into contact). ``"cadrl"`` and
    ``"sa-cadrl-none"`` act with no norm and charge no R_norm: they refuse
    ``norm_window`` and a ``lookahead_reward`` of ``norm_penalty``, which would be
    ignored, and take its other fields.
    """
    # Not a str: a one-element numpy array would pass the membership test elementwise.
    if not isinstance(name, str) or name not in POLICY_NAMES:
        raise ValueError(f"unknown policy {name!r}; allowed: {', '.join(POLICY_NAMES)}")
    if config is not None and not isinstance(config, CrowdNavConfig):
        # A dict here would fail later as "'dict' object has no attribute 'replace'".
        raise TypeError(
            f"load_policy({name!r}): config: got {type(config).__name__} {config!r}; "
            "allowed: None or a crowdnav_gym.CrowdNavConfig, e.g. CrowdNavConfig(num_agents=2)"
        )
    if not isinstance(untrained, (bool, np.bool_)):
        raise TypeError(f"load_policy({name!r}): untrained {untrained!r}; allowed: True or False")
    if orca_params is not None and not isinstance(orca_params, ORCAParams):
        raise TypeError(
            f"load_policy({name!r}): orca_params: got {type(orca_params).__name__} "
            f"{orca_params!r}; allowed: None or a crowdnav_gym.orca.ORCAParams, e.g. "
            "ORCAParams(time_horizon=2.0, safety_margin=0.1)"
        )
    if orca_params is not None and name != "orca":
        # A value policy runs no ORCA: the parameters would be ignored silently.
        raise ValueError(
            f"load_policy({name!r}): orca_params are ORCA's parameters; allowed: "
            "orca_params only for 'orca'"
        )
    config = config or CrowdNavConfig()
    if name == "orca":
        # ORCA has neither a network nor a lookahead: these would be ignored silently.
        for option, value, what in (
            ("weights", weights, "network"),
            ("untrained", untrained or None, "network"),
            ("lookahead_reward", lookahead_reward, "lookahead"),
            ("norm_window", norm_window, "lookahead"),
            ("seed", seed, "network"),
        ):
            if value is not None:
                raise ValueError(
                    f"load_policy('orca'): ORCA has no {what} to take {option} (got "
                    f"{option}={value!r}); allowed: {option} left at its default for 'orca'"
                )
        from agents.orca import ORCAPolicy

        return ORCAPolicy(config, params=orca_params)
    from agents.networks import CADRLValueNet, SymmetricValueNet, fresh_network
    from agents.value_policy import CADRLPolicy, SACADRLPolicy
    from agents.weights_io import check_slots, load_network

    if seed is not None and not untrained:
        # A trained network's weights are read, not drawn: the seed would be ignored.
        raise ValueError(
            f"load_policy({name!r}): seed={seed!r} without untrained=True; allowed: a seed "
            "only for a fresh network (untrained=True)"
        )
    if seed is not None and (not is_integer(seed) or not 0 <= seed < 2**63):
        raise ValueError(f"load_policy({name!r}): seed {seed!r}; allowed: an integer in [0, 2**63)")
    if weights is not None and not isinstance(weights, (str, os.PathLike)):
        # Path(5) would fail deep inside pathlib with a bare TypeError.
        raise TypeError(
            f"load_policy({name!r}): weights: got {type(weights).__name__} {weights!r}; "
            "allowed: None (the shipped weights) or the path of a weight file (str or os.PathLike)"
        )
    if untrained and weights is not None:
        # A fresh network would be built and the file never read.
        raise ValueError(
            f"load_policy({name!r}): weights={str(weights)!r} and untrained=True; allowed: "
            "one of them (weights loads a trained network, untrained builds a fresh one)"
        )
    from agents.lookahead import check_norm_window

    # Checked now and kept as a Python float (a numpy scalar would reach the lookahead
    # and any record written from it).
    norm_window = check_norm_window(norm_window)
    norm = "none" if name == "cadrl" else name.rsplit("-", 1)[1]
    config = config.replace(norm=norm)
    overrides = _reward_fields(
        {} if lookahead_reward is None else lookahead_reward, "lookahead_reward"
    )
    if norm == "none":
        _refuse_norm_options(name, overrides, norm_window)
    if untrained:
        net = fresh_network(name == "cadrl", config.num_slots, int(seed or 0))
    else:
        path = Path(weights) if weights is not None else weights_path(name)
        if weights is None and not path.exists():
            raise FileNotFoundError(
                f"policy {name!r}: no shipped weights at {path}; train them "
                f"(examples/train_sa_cadrl.py), pass weights=PATH, or untrained=True"
            )
        net, meta = load_network(path)
        trained = meta.get("norm")
        if trained is not None and trained != norm:
            # Its values price the other norm's penalties: scored with this one, its
            # lookahead would mix two conventions.
            raise ValueError(
                f"{path}: trained with norm {trained!r}; policy {name!r} acts with norm "
                f"{norm!r}; {_policy_for(net, trained)}"
            )
        # The kind first: a file of the wrong kind would otherwise get slot advice that
        # leads only to this refusal.
        want = CADRLValueNet if name == "cadrl" else SymmetricValueNet
        if not isinstance(net, want):
            advice = "" if trained is None else f"; {_policy_for(net, trained)}"
            raise ValueError(
                f"{path}: holds a {type(net).__name__}; policy {name!r} needs a "
                f"{want.__name__}{advice}"
            )
        check_slots(net, config.num_slots, path)
        config = _with_trained_reward(config, meta, path)
        if norm_window is None:
            norm_window = _recorded_norm_window(meta, path)
    if overrides:
        try:
            config = config.replace(**overrides)
        except (TypeError, ValueError) as err:
            raise ValueError(f"load_policy({name!r}): lookahead_reward is invalid: {err}") from err
    # The network is of the policy's kind: built so, or checked above when loaded.
    if name == "cadrl":
        return CADRLPolicy(cast(CADRLValueNet, net), config, name=name, norm_window=norm_window)
    return SACADRLPolicy(cast(SymmetricValueNet, net), config, name=name, norm_window=norm_window)


#: The reward fields that only R_norm reads: a policy without a norm never uses them.
_NORM_ONLY_FIELDS = ("norm_penalty",)


def _refuse_norm_options(name: str, overrides: dict[str, Any], norm_window: float | None) -> None:
    """``ValueError`` naming the options of ``load_policy`` that only R_norm reads
    (``overrides``: its ``lookahead_reward``), given for policy ``name``, which acts with
    norm 'none' and charges no R_norm: they would be ignored without a word. Its other
    reward fields do score its lookahead (R_col, the proximity penalty, the goal), so
    they stay allowed."""
    ignored = [
        f"lookahead_reward {k!r} (got {overrides[k]!r})"
        for k in _NORM_ONLY_FIELDS
        if k in overrides
    ]
    if norm_window is not None:
        ignored.append(f"norm_window (got {norm_window!r})")
    if not ignored:
        return
    from crowdnav_gym.config import REWARD_FIELDS

    others = ", ".join(f for f in REWARD_FIELDS if f not in _NORM_ONLY_FIELDS)
    raise ValueError(
        f"load_policy({name!r}): {' and '.join(ignored)} would be ignored: {name} acts with "
        "norm 'none' and charges no R_norm; allowed: norm_window None and lookahead_reward "
        f"fields that score its lookahead without a norm ({others}); for a norm, load "
        "sa-cadrl-left or sa-cadrl-right"
    )


def _policy_for(net: object, trained: str) -> str:
    """Which policy name loads a network of ``net``'s kind trained with norm ``trained``."""
    from agents.networks import CADRLValueNet

    if trained not in NORMS:
        return f"no policy acts with that norm; allowed norms: {', '.join(map(repr, NORMS))}"
    if not isinstance(net, CADRLValueNet):
        return f"load it as sa-cadrl-{trained}"
    if trained == "none":
        return "load it as cadrl"
    return (
        "no policy loads a CADRL network trained with a norm (cadrl acts with norm 'none'; "
        "the norm policies need the symmetric network): train it with --norm none"
    )


def _reward_fields(part: object, what: str) -> dict[str, Any]:
    """``part`` as a dict of reward fields; a ``ValueError`` naming the allowed fields
    otherwise."""
    from crowdnav_gym.config import REWARD_FIELDS

    if not isinstance(part, dict) or not set(part) <= set(REWARD_FIELDS):
        raise ValueError(
            f"{what} must map reward fields to values; allowed fields: "
            f"{', '.join(REWARD_FIELDS)}; got {part!r}"
        )
    return dict(part)


def _recorded_norm_window(meta: dict[str, Any], path: Path) -> float | None:
    """The R_norm window (s) a weight file's ``"lookahead"`` metadata records, or None;
    a ``ValueError`` naming the file for a record that is not one."""
    options = meta.get("lookahead", {})
    if not isinstance(options, dict) or not set(options) <= {"norm_window"}:
        raise ValueError(
            f"{path}: metadata 'lookahead' must map 'norm_window' to seconds; got {options!r}"
        )
    window = options.get("norm_window")
    from agents.lookahead import check_norm_window

    try:  # the lookahead's own check, named after the file
        check_norm_window(window)
    except ValueError as err:
        raise ValueError(f"{path}: metadata 'lookahead': {err}") from err
    return window


def _with_trained_reward(
    config: CrowdNavConfig, meta: dict[str, Any], path: Path
) -> CrowdNavConfig:
    """``config`` with the reward a weight file's metadata records: ``"reward"``, the
    reward the network learnt, then ``"lookahead_reward"``, fields its lookahead
    deliberately scores otherwise (the shipped weights' lookahead charges the proximity
    penalty within 0.3 m rather than the 0.2 m they learnt, which keeps wider gaps, and
    SA-CADRL(lh) and (rh) charge R_norm at q_n -0.25 rather than the -0.05 they learnt)."""
    merged: dict[str, Any] = {}
    for key in ("reward", "lookahead_reward"):
        merged.update(_reward_fields(meta.get(key, {}), f"{path}: metadata {key!r}"))
    try:
        return config.replace(**merged)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: recorded training reward is invalid: {err}") from err


# Hidden from type checkers, which read the submodules from the imports above: seen, it
# would type every misspelt ``agents.NAME`` as a module instead of reporting it.
if not TYPE_CHECKING:

    def __getattr__(name: str) -> ModuleType:
        """``agents.NAME`` for a submodule of ``_SUBMODULES`` not yet imported (PEP 562):
        imported now, after which it is a plain attribute of the package."""
        if name in _SUBMODULES:
            return importlib.import_module(f"{__name__}.{name}")
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_SUBMODULES})
