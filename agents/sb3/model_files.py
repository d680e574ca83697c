"""Checks on what :meth:`agents.sb3.VLearning.load` is given, made before SB3 reads it:
the file (a model zip of ``VLearning.save``, not a weight file, another algorithm's model
or a corrupt zip) and the env (a CrowdNav env with the model's slot count and action
set). SB3's own errors for these come from deep inside it and say little of the file."""

from __future__ import annotations

import io
import os
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from gymnasium import spaces
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.vec_env import (
    DummyVecEnv,
    VecEnv,
    VecEnvWrapper,
    VecExtractDictObs,
    VecFrameStack,
    VecNormalize,
    VecTransposeImage,
)

from agents.sb3.policies import ValueNetPolicy
from agents.weights_io import FORMAT as WEIGHTS_FORMAT
from crowdnav_gym import ENV_IDS
from crowdnav_gym.config import CrowdNavConfig


def env_name(env: Any) -> str:
    """The env's registered id where it has one (through wrappers and VecEnvs), else its
    class name: for messages."""
    try:
        spec = env.get_attr("spec", [0])[0] if isinstance(env, VecEnv) else env.spec
    except Exception:  # a VecEnv of foreign envs may fail in its own way
        spec = None
    return getattr(spec, "id", None) or type(env).__name__


def crowdnav_config(env: Any) -> CrowdNavConfig:
    """The CrowdNav config of ``env`` (a gym env, wrapped or not, or a VecEnv of them);
    ``ValueError`` naming the env for any other env, whose missing ``config`` SB3 would
    report as a bare ``AttributeError`` of its Monitor wrapper."""
    try:
        if isinstance(env, VecEnv):
            configs = list(env.get_attr("config"))
        else:
            configs = [getattr(getattr(env, "unwrapped", env), "config", None)]
    except AttributeError:
        configs = [None]
    if not configs or not all(isinstance(c, CrowdNavConfig) for c in configs):
        raise ValueError(
            f"VLearning needs a CrowdNav env ({' | '.join(ENV_IDS)}, e.g. "
            f"gym.make('CrowdNav-v0', ...)); got {env_name(env)}"
        )
    config = configs[0]
    _check_one_config(configs)
    _check_raw_observations(env)
    return config


def config_differences(ours: CrowdNavConfig, theirs: CrowdNavConfig, label: str) -> str:
    """The fields in which ``theirs`` differs from ``ours``, for a message: "field
    their-value (label: our-value), ..."; empty where they agree."""
    a, b = ours.to_dict(), theirs.to_dict()
    return ", ".join(f"{k} {b.get(k)!r} ({label}: {a[k]!r})" for k in a if a[k] != b.get(k))


def _check_one_config(configs: list[CrowdNavConfig]) -> None:
    """``ValueError`` for a VecEnv whose envs differ in config: the model trains and
    scores its lookahead in one world (env 0's would be taken without a word)."""
    for k, other in enumerate(configs[1:], start=1):
        shown = config_differences(configs[0], other, "env 0")
        if shown:
            raise ValueError(
                f"VLearning: the VecEnv's env {k} has another config than env 0: {shown}; "
                "allowed: envs of one config (the model trains and scores in one world)"
            )


def _check_raw_observations(env: Any) -> None:
    """``ValueError`` for a wrapper that transforms the observations (VecNormalize,
    NormalizeObservation, any ObservationWrapper): the value network and its lookahead
    read the joint state in metres, seconds and radians, and ``predict`` on transformed
    ones would choose wrong actions without a sign. Algorithm 1's own episodes do not go
    through the env, so training would not show it either. Every env of a VecEnv is
    asked, those of a SubprocVecEnv in their own processes."""
    found = None
    inner = env
    while isinstance(inner, VecEnvWrapper):
        if isinstance(inner, VecNormalize) and inner.norm_obs:
            found = "VecNormalize (norm_obs=True)"
            break
        if isinstance(inner, (VecFrameStack, VecTransposeImage, VecExtractDictObs)) or (
            inner.observation_space != inner.venv.observation_space
        ):
            # Stacked or reshaped, the joint state would reach the network only to fail
            # its shape check ("observation space (60,) does not match ... (30,)").
            found = type(inner).__name__
            break
        inner = inner.venv
    if found is None and isinstance(inner, DummyVecEnv):
        found = next(filter(None, map(_observation_wrapper, inner.envs)), None)
    elif found is None and isinstance(inner, VecEnv):
        wrapped = inner.env_is_wrapped(gym.ObservationWrapper)
        if any(wrapped):
            found = f"an ObservationWrapper (in env {list(wrapped).index(True)} of the VecEnv)"
    elif found is None:
        found = _observation_wrapper(inner)
    if found is not None:
        raise ValueError(
            f"VLearning: the env's observations pass through {found}; allowed: the joint "
            "state as CrowdNav makes it (the value network and its lookahead read it in "
            "metres and seconds), so no observation wrapper or VecNormalize(norm_obs=True); "
            "reward-only wrappers such as VecNormalize(norm_obs=False) are fine"
        )


def _observation_wrapper(env: Any) -> str | None:
    """The name of the first observation wrapper around ``env``, or None."""
    while isinstance(env, gym.Wrapper):
        if isinstance(env, gym.ObservationWrapper):
            return type(env).__name__
        env = env.env
    return None


def _first_line(error: BaseException, limit: int = 120) -> str:
    """``error``'s type, with its message's first line where that is short: some (torch's
    unpickling errors) run to many lines."""
    lines = str(error).strip().splitlines()
    text = lines[0] if lines else ""
    # A long first line is torch's advice on weights_only, not news of the file.
    return f"{type(error).__name__}: {text}" if 0 < len(text) <= limit else type(error).__name__


#: What ``VLearning.load`` reads: a model zip of ``VLearning.save``.
_ALLOWED_FILE = "allowed: a .zip written by VLearning.save"


def model_source(path: Any) -> tuple[Path | io.BytesIO, str]:
    """Where SB3 should read the model from, and the file's name for messages. A path is
    resolved as SB3 resolves it (``path``, else ``path`` + ``.zip``) so that a missing
    file is named as given, not as ``x.zip.zip``; a file object is read into memory once,
    so that it can be checked and then loaded."""
    if not isinstance(path, (str, os.PathLike)):
        name = str(getattr(path, "name", "the file object"))
        try:
            return io.BytesIO(path.read()), name
        except Exception as e:
            raise ValueError(
                f"VLearning.load: cannot read {name} ({_first_line(e)}); allowed: a path or "
                "a binary file object of a .zip written by VLearning.save"
            ) from e
    given = Path(path)
    for candidate in (given, Path(f"{given}.zip")):
        if candidate.is_file():
            return candidate, str(candidate)
    if given.is_dir():
        raise ValueError(f"VLearning.load: {given} is a folder; {_ALLOWED_FILE}")
    also = "" if given.suffix == ".zip" else f" (nor {given}.zip)"
    raise FileNotFoundError(f"VLearning.load: no such file: {given}{also}")


def rewind(source: Path | io.BytesIO) -> Path | io.BytesIO:
    if isinstance(source, io.BytesIO):
        source.seek(0)
    return source


def _refuse_torch_file(source: Path | io.BytesIO, name: str) -> None:
    """``ValueError`` for a ``torch.save`` file (a zip too, but without SB3's ``data``):
    the training script's weight file, or a policy saved with ``model.policy.save``. Only
    ``weights_only`` loading is tried, so no pickled code runs."""
    try:
        saved = torch.load(rewind(source), map_location="cpu", weights_only=True)
    except Exception:  # a policy file pickles its classes; weights_only refuses them
        saved = None
    if isinstance(saved, dict) and saved.get("format") == WEIGHTS_FORMAT:
        raise ValueError(
            f"VLearning.load: {name} is a weight file, not a model; load it with "
            "agents.load_policy(name, weights=...) (name: sa-cadrl-{none,left,right} or "
            f"cadrl); {_ALLOWED_FILE}"
        )
    raise ValueError(
        f"VLearning.load: {name} is a PyTorch file, not a model; a policy saved with "
        f"model.policy.save loads with ValueNetPolicy.load(path); {_ALLOWED_FILE}"
    )


def read_model(
    source: Path | io.BytesIO, name: str, custom_objects: dict[str, Any] | None
) -> dict[str, Any]:
    """The saved data of a VLearning model zip; ``ValueError`` naming the file for
    anything else: not a zip, a PyTorch file, a corrupt zip, another algorithm's model."""
    if not zipfile.is_zipfile(rewind(source)):
        raise ValueError(f"VLearning.load: {name} is not a zip archive; {_ALLOWED_FILE}")
    try:
        with zipfile.ZipFile(rewind(source)) as archive:
            names = archive.namelist()
    except zipfile.BadZipFile as e:
        raise ValueError(
            f"VLearning.load: {name} is corrupt ({_first_line(e)}); {_ALLOWED_FILE}"
        ) from e
    if "data" not in names and any(n.endswith("data.pkl") for n in names):
        _refuse_torch_file(source, name)
    try:
        data, params, _ = load_from_zip_file(
            rewind(source), device="cpu", custom_objects=custom_objects
        )
    except Exception as e:  # bad JSON, a bad .pth, a bad CRC: each fails its own way
        raise ValueError(
            f"VLearning.load: {name} is corrupt ({_first_line(e)}); {_ALLOWED_FILE}"
        ) from e
    if data is None or "policy" not in params:
        raise ValueError(
            f"VLearning.load: {name} is a zip without a saved model's data and policy; "
            f"{_ALLOWED_FILE}"
        )
    policy = data.get("policy_class")
    if not (isinstance(policy, type) and issubclass(policy, ValueNetPolicy)):
        # PPO's and DQN's zips read as SB3 models, and only fail later with SB3's
        # patches for old models, which say nothing of the real mismatch.
        what = getattr(policy, "__name__", "unreadable")
        raise ValueError(
            f"VLearning.load: {name} is another algorithm's model (policy {what}), not "
            "VLearning's (policy ValueNetPolicy); load it with the algorithm that saved it "
            f"(e.g. PPO.load, DQN.load); {_ALLOWED_FILE}"
        )
    return data


def check_load_env(name: str, data: dict[str, Any], env: Any) -> None:
    """``ValueError`` for an env the saved model cannot run in, in the model's terms
    (SB3's own check prints both spaces' bounds in full)."""
    config = crowdnav_config(env)
    space = env.action_space
    if not isinstance(space, spaces.Discrete):
        raise ValueError(
            f"VLearning.load: {name} needs the env's Discrete candidate set "
            f"(action_type='discrete'); got action space {space}"
        )
    saved_cfg = data.get("env_config")
    saved_slots = saved_cfg.get("num_slots") if isinstance(saved_cfg, dict) else None
    saved_dim = getattr(data.get("observation_space"), "shape", (None,))[0]
    dim = env.observation_space.shape[0]
    if saved_dim != dim:
        slots = "" if saved_slots is None else f"num_slots {saved_slots}, "
        raise ValueError(
            f"VLearning.load: {name} was trained with {slots}joint states of {saved_dim} "
            f"values; the env has num_slots {config.num_slots}, {dim} values; allowed: an "
            "env with the model's slot count"
            + ("" if saved_slots is None else f" (num_slots={saved_slots})")
        )
    saved_n = getattr(data.get("action_space"), "n", None)
    if saved_n != space.n:
        raise ValueError(
            f"VLearning.load: {name} chooses among {saved_n} candidate actions; the env "
            f"has {space.n}; allowed: an env with the model's action set (action_speeds, "
            "action_headings)"
        )
