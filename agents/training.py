"""Training runs of V-learning with checkpoints, resume and a record of how they went."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from stable_baselines3.common.callbacks import BaseCallback

from agents.sb3.vlearning import VLearning
from agents.value_policy import LOOKAHEAD_COMFORT_DISTANCE
from agents.weights_io import save_network


class _Checkpoint(BaseCallback):
    """Saves the whole model every ``every`` episodes so a killed run can resume."""

    def __init__(self, path: Path, every: int) -> None:
        super().__init__()
        self.path, self.every = path, every

    def _on_step(self) -> bool:
        if self.every and self.model.num_timesteps % self.every == 0:
            self.model.save(self.path)
        return True


#: VLearning settings that a resumed run takes from the command line.
RESUME_OVERRIDES = (
    "interacting_fraction",
    "symmetric_fraction",
    "n_step",
    "gradient_steps",
    "batch_size",
    "bad_fraction",
    "mirror_both",
    "cases_per_episode",
    "exploration_initial_eps",
    "exploration_final_eps",
    "eval_interval",
)


def git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).parent,
            timeout=5,
        )
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def train(
    out: str | Path,
    norm: str = "right",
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
) -> dict[str, Any]:
    """Train (or resume) a value network and write ``out`` (weights), ``out`` with
    ``.json`` (the record) and ``out`` with ``.zip`` (the resumable checkpoint)."""
    torch.set_num_threads(threads)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    ckpt = out.with_suffix(".zip")
    slots = 1 if network == "cadrl" else agents - 1
    env = gym.make(
        "CrowdNav-v0", num_agents=agents, num_slots=max(slots, 1), norm=norm, **(env_kwargs or {})
    )
    start = time.perf_counter()
    commit = git_commit()  # the code the run starts with
    if ckpt.exists():
        model = VLearning.load(ckpt, env=env)
        resumed_at = model.num_timesteps
        # What a resumed run may change (fine-tuning): case sampling, exploration,
        # value targets and the fitting schedule.
        for key in RESUME_OVERRIDES:
            if key in (algo_kwargs or {}):
                setattr(model, key, algo_kwargs[key])
        if "learning_rate" in (algo_kwargs or {}):
            lr = algo_kwargs["learning_rate"]
            model.learning_rate = lr
            model._setup_lr_schedule()
            for group in model.policy.optimizer.param_groups:
                group["lr"] = lr
    else:
        model = VLearning(
            "ValueNetPolicy",
            env,
            seed=seed,
            tensorboard_log=tensorboard_log,
            policy_kwargs={
                "network": network,
                **({"horizon": horizon} if horizon is not None else {}),
                # 0 asks for the fixed horizon (no lookahead distance).
                **(
                    {"horizon_distance": horizon_distance or None}
                    if horizon_distance is not None
                    else {}
                ),
            },
            **(algo_kwargs or {}),
        )
        resumed_at = 0
    remaining = episodes - model.num_timesteps
    if remaining > 0:
        model.learn(
            remaining,
            callback=_Checkpoint(ckpt, checkpoint_every),
            reset_num_timesteps=False,
            progress_bar=progress_bar,
            tb_log_name=out.stem,
        )
        model.save(ckpt)
    seconds = time.perf_counter() - start
    final = model.evaluate()
    record = {
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "network": network,
        "norm": norm,
        "agents": agents,
        "episodes": model.num_timesteps,
        "seed": seed,
        "commit": commit,
        "seconds_this_run": round(seconds, 1),
        "resumed_at_episode": resumed_at,
        "episodes_per_minute": round(60 * (model.num_timesteps - resumed_at) / seconds, 2)
        if seconds > 0
        else None,
        # The reward the network learnt, which its policy's lookahead then scores with,
        # but for the deliberate lookahead margin (see LOOKAHEAD_COMFORT_DISTANCE).
        "reward": model.config.reward(),
        "lookahead_reward": {"comfort_distance": LOOKAHEAD_COMFORT_DISTANCE},
        "init_validation_loss": model.init_validation_loss,
        "training_curve": model.eval_history,
        "final_validation_metrics": final,
    }
    summary = {k: v for k, v in record.items() if k != "training_curve"}
    save_network(model.policy.value_net, out, metadata=_without_nan(summary))
    out.with_suffix(".json").write_text(json.dumps(record, indent=1, default=str))
    return record


def _without_nan(value: Any) -> Any:
    """``value`` with NaN floats (undefined shares, e.g. no overtaking seen) as None,
    so that it stays strict JSON."""
    if isinstance(value, dict):
        return {k: _without_nan(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_without_nan(v) for v in value]
    if isinstance(value, float) and value != value:
        return None
    return value
