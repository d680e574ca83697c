"""A Stable-Baselines3 policy wrapping the value network and its one-step lookahead."""

from __future__ import annotations

import copy
import inspect
from typing import Any, NoReturn, TypeVar

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.utils import get_device

from agents.networks import CADRLValueNet, SymmetricValueNet
from agents.value_policy import (
    DEFAULT_HORIZON,
    DEFAULT_HORIZON_DISTANCE,
    DEFAULT_SHORTEST_HORIZON,
    DEFAULT_SPEED_COST,
    DEFAULT_TURN_COST,
    CADRLPolicy,
    SACADRLPolicy,
    ValuePolicy,
)
from crowdnav_gym.actions import num_actions
from crowdnav_gym.config import CrowdNavConfig

NETWORKS = ("symmetric", "cadrl")
#: The lookahead's horizons a new policy gets unless told otherwise.
LOOKAHEAD_DEFAULTS: dict[str, Any] = {
    "horizon": DEFAULT_HORIZON,
    "horizon_distance": DEFAULT_HORIZON_DISTANCE,
    "shortest_horizon": DEFAULT_SHORTEST_HORIZON,
}
#: The horizons of policies and models saved before the per-agent horizons existed:
#: one fixed horizon for every agent, 2 s unless they recorded their own.
LEGACY_LOOKAHEAD: dict[str, Any] = {
    "horizon": 2.0,
    "horizon_distance": None,
    "shortest_horizon": None,
}


class ValueNetPolicy(BasePolicy):
    """SB3 policy whose action is the argmax of R(s, u) + gamma^(horizon v_pref) V(s_next)
    (the lookahead of :class:`agents.value_policy.ValuePolicy`).

    ``network="symmetric"`` is SA-CADRL's multiagent network (Fig. 4); ``"cadrl"`` the
    two-agent CADRL network with minimax over neighbours. ``config`` (a
    :class:`CrowdNavConfig` or its dict) gives the action set, time step and rewards the
    lookahead uses; it must describe the same env the policy acts in. Holds the target
    network V' beside V, as SB3's DQN holds ``q_net_target``.

    ``predict`` scores the lookahead with that config's reward, the one Algorithm 1's
    episodes are driven and trained with. The weight file the training script writes
    records the deliberate settings of the shipped policies' lookahead as well
    (``lookahead_reward``: the proximity penalty within 0.3 m and, where asked, the q_n
    it charges; ``lookahead``: its R_norm window); load it with
    :func:`agents.load_policy` (``weights=PATH``) to act as they do.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Any = None,
        network: str = "symmetric",
        net_kwargs: dict[str, Any] | None = None,
        config: CrowdNavConfig | dict[str, Any] | None = None,
        optimizer_class: type[torch.optim.Optimizer] = torch.optim.RMSprop,
        optimizer_kwargs: dict[str, Any] | None = None,
        horizon: float = DEFAULT_HORIZON,
        turn_cost: float = DEFAULT_TURN_COST,
        speed_cost: float = DEFAULT_SPEED_COST,
        horizon_distance: float | None = DEFAULT_HORIZON_DISTANCE,
        shortest_horizon: float | None = DEFAULT_SHORTEST_HORIZON,
        **unexpected: Any,
    ) -> None:
        if unexpected:
            raise TypeError(_unexpected_arguments(unexpected))
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
        )
        if network not in NETWORKS:
            raise ValueError(f"network {network!r}; allowed: {' | '.join(NETWORKS)}")
        if lr_schedule is not None and not callable(lr_schedule):
            # A number here would be dropped for the 1e-3 default without a word.
            raise ValueError(
                f"ValueNetPolicy: lr_schedule {lr_schedule!r}; allowed: None (rate 1e-3) or "
                "SB3's schedule, a function of the progress remaining (e.g. lambda _: 3e-4); "
                "with VLearning give learning_rate instead"
            )
        if isinstance(config, dict):
            config = CrowdNavConfig.from_kwargs(**config)
        self.config = config or CrowdNavConfig()
        if not isinstance(action_space, spaces.Discrete) or action_space.n != num_actions(
            self.config
        ):
            raise ValueError(
                f"ValueNetPolicy needs the env's Discrete candidate set; got {action_space}"
            )
        if observation_space.shape != (self.config.obs_dim,):
            # Without a config, the default one's: what another algorithm's load of a
            # VLearning zip (DQN.load) gets, as VLearning gives the config itself.
            hint = (
                "; give config=the env's CrowdNavConfig (a model saved by VLearning loads "
                "with agents.sb3.VLearning.load(path))"
                if config is None
                else ""
            )
            raise ValueError(
                f"observation space {observation_space.shape} does not match the config's "
                f"joint state ({self.config.obs_dim},){hint}"
            )
        # Numpy numbers as Python's: SB3 saves these as JSON (numpy's as pickles).
        horizon, turn_cost, speed_cost = _python(horizon), _python(turn_cost), _python(speed_cost)
        horizon_distance, shortest_horizon = _python(horizon_distance), _python(shortest_horizon)
        self.network = network
        self.horizon = horizon
        self.horizon_distance = horizon_distance
        self.shortest_horizon = shortest_horizon
        self.turn_cost = turn_cost
        self.speed_cost = speed_cost
        self.net_kwargs = _checked_net_kwargs(network, net_kwargs)
        if network == "symmetric":
            self.value_net: SymmetricValueNet | CADRLValueNet = SymmetricValueNet(
                num_slots=self.config.num_slots, **self.net_kwargs
            )
            self.agent_policy: ValuePolicy = SACADRLPolicy(
                self.value_net,
                self.config,
                horizon=horizon,
                turn_cost=turn_cost,
                speed_cost=speed_cost,
                horizon_distance=horizon_distance,
                shortest_horizon=shortest_horizon,
            )
        else:
            self.value_net = CADRLValueNet(**self.net_kwargs)
            self.agent_policy = CADRLPolicy(
                self.value_net,
                self.config,
                horizon=horizon,
                turn_cost=turn_cost,
                speed_cost=speed_cost,
                horizon_distance=horizon_distance,
                shortest_horizon=shortest_horizon,
            )
        self.value_net_target = copy.deepcopy(self.value_net)
        self.value_net_target.requires_grad_(False)
        lr = (
            schedule_rate(lr_schedule, 1.0, "ValueNetPolicy lr_schedule")
            if callable(lr_schedule)
            else 1e-3
        )
        # Optimizer's own __init__ takes (params, defaults); the classes passed here
        # (RMSprop by default, as SB3's own policies do) take lr.
        self.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.value_net.parameters(), lr=lr, **self.optimizer_kwargs
        )

    @property
    def q_net(self) -> NoReturn:
        # DQN reaches for its Q-network here (its constructor and load): without this it
        # fails with a bare AttributeError from inside torch's Module.
        raise TypeError(
            "ValueNetPolicy is the state-value network of VLearning (Algorithm 1), not a "
            "Q-network: with DQN use 'MlpPolicy' with policy_kwargs={'features_extractor_"
            "class': SymmetricFeaturesExtractor} (agents.networks), and load a VLearning "
            "zip with VLearning.load"
        )

    def forward(self, obs: torch.Tensor, deterministic: bool = True) -> torch.Tensor:
        return self._predict(obs, deterministic)

    def predict(
        self,
        observation: Any,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """SB3's ``predict``, with the observation checked as :meth:`agents.base.Policy.act`
        checks it: ``ValueError`` naming its shape and the joint state's size, or NaN and
        inf, which the lookahead would score as NaN everywhere, so that argmax would
        silently return action 0.

        The action is the greedy one whatever ``deterministic`` says (DQN would explore
        at its exploration rate when it is False): VLearning explores in Algorithm 1's
        own rollouts, never through ``predict``, and the policy the paper evaluates is
        the greedy one."""
        self.agent_policy.check_observations(observation)
        return super().predict(observation, state, episode_start, deterministic)

    # SB3 declares dict observations too; ValueNetPolicy refuses any space but the Box of
    # joint states at construction, so none reach here.
    def _predict(  # type: ignore[override]
        self, observation: torch.Tensor, deterministic: bool = True
    ) -> torch.Tensor:
        """Greedy actions (B,) of joint states (B, D); exploration is the algorithm's."""
        # ``forward`` reaches here without ``predict``: the same check, as cheap as it is
        # beside the lookahead.
        obs, _ = self.agent_policy.check_observations(observation.detach().cpu().numpy())
        return torch.as_tensor(self.agent_policy.greedy(obs), device=observation.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.pop("normalize_images", None)  # joint states are not images
        data.update(
            network=self.network,
            net_kwargs=self.net_kwargs,
            config=self.config.to_dict(),
            horizon=self.horizon,
            horizon_distance=self.horizon_distance,
            shortest_horizon=self.shortest_horizon,
            turn_cost=self.turn_cost,
            speed_cost=self.speed_cost,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
        )
        return data

    @classmethod
    def load(cls, path: str, device: torch.device | str = "auto") -> ValueNetPolicy:
        """A policy saved with :meth:`save`; one saved before the per-agent horizons
        keeps the fixed horizon it acted with (``LEGACY_LOOKAHEAD``). Raises
        ``ValueError`` naming the file when it holds no saved policy."""
        device = get_device(device)
        try:
            saved = torch.load(path, map_location=device, weights_only=False)
            data, state = saved["data"], saved["state_dict"]
            if "horizon_distance" not in data:
                data = {**LEGACY_LOOKAHEAD, **data}
            model = cls(**data)
            model.load_state_dict(state)
        except FileNotFoundError:
            raise
        except Exception as e:  # truncated, corrupt, broken or another policy's files
            raise ValueError(f"{path}: not a saved ValueNetPolicy ({e})") from e
        return model.to(device)

    def sync_target(self) -> None:
        """V' <- V."""
        self.value_net_target.load_state_dict(self.value_net.state_dict())


_T = TypeVar("_T")


def _unexpected_arguments(unexpected: dict[str, Any]) -> str:
    """The message for arguments ``ValueNetPolicy`` does not take: where some are another
    SB3 policy's (PPO and A2C pass ``use_sde`` to any policy, also when they load a zip),
    how to use the network with those algorithms and how to load a VLearning model; for
    others (a misspelt name in VLearning's ``policy_kwargs``), the arguments it takes."""
    names = ", ".join(sorted(unexpected))
    # The spaces and lr_schedule are the algorithm's to pass, not a user's setting.
    given_by_sb3 = {"self", "observation_space", "action_space", "lr_schedule", "unexpected"}
    own = [
        p for p in inspect.signature(ValueNetPolicy.__init__).parameters if p not in given_by_sb3
    ]
    message = f"ValueNetPolicy: unexpected argument(s) {names}"
    if not set(unexpected) & _other_policies_arguments():
        return f"{message}; allowed: {', '.join(own)}"
    return (
        f"{message}, another SB3 policy's settings. It is the state-value network of "
        "VLearning (Algorithm 1) and has no action distribution; with PPO or A2C use "
        "'MlpPolicy' with policy_kwargs={'features_extractor_class': "
        "SymmetricFeaturesExtractor} (agents.networks). A model saved by VLearning loads "
        "with agents.sb3.VLearning.load(path), not PPO.load or A2C.load"
    )


def _other_policies_arguments() -> set[str]:
    """The arguments SB3's own policies take and ``ValueNetPolicy`` does not: read from
    their signatures, so that a new SB3 argument is recognised too."""
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.dqn.policies import DQNPolicy
    from stable_baselines3.sac.policies import SACPolicy
    from stable_baselines3.td3.policies import TD3Policy

    theirs = {
        name
        for cls in (ActorCriticPolicy, DQNPolicy, SACPolicy, TD3Policy)
        for name in inspect.signature(cls.__init__).parameters
    }
    return theirs - set(inspect.signature(ValueNetPolicy.__init__).parameters)


def _python(value: _T) -> _T:
    """``value`` as a Python number where it is a numpy one (``.item()``), else as it is."""
    return value.item() if isinstance(value, np.generic) else value


def _checked_net_kwargs(network: str, net_kwargs: Any) -> dict[str, Any]:
    """``net_kwargs`` as a dict of the network class's own arguments, or ``ValueError``
    naming what is not: the slot count is the env's (``config.num_slots``), and Python's
    own errors for a non-dict or an unknown name would not say what is allowed."""
    cls = SymmetricValueNet if network == "symmetric" else CADRLValueNet
    own = inspect.signature(cls.__init__).parameters
    allowed = [p for p in own if p not in ("self", "num_slots")]
    if net_kwargs is None:
        return {}
    if not isinstance(net_kwargs, dict):
        raise ValueError(
            f"ValueNetPolicy net_kwargs: got {type(net_kwargs).__name__} {net_kwargs!r}; "
            f"allowed: None or a dict of {cls.__name__}'s arguments ({', '.join(allowed)})"
        )
    unknown = sorted(set(net_kwargs) - set(allowed), key=str)
    if unknown:
        slots = "num_slots" in unknown and network == "symmetric"
        note = " (the slots are the env's: set num_slots in its config)" if slots else ""
        raise ValueError(
            f"ValueNetPolicy net_kwargs: {', '.join(map(repr, unknown))}{note}; allowed: "
            f"{', '.join(allowed)}"
        )
    return dict(net_kwargs)


def schedule_rate(schedule: Any, progress_remaining: float, who: str) -> float:
    """``schedule(progress_remaining)`` as a Python float; raises ``ValueError`` naming
    ``who``, the progress and the value unless it is a finite number in [0, 1] (0 is
    allowed: SB3's linear schedules end there)."""
    try:
        lr = schedule(progress_remaining)
    except Exception as err:  # the user's function: whatever it raises, say whose it is
        raise ValueError(
            f"{who}: the schedule raised {type(err).__name__} ({err}) at progress "
            f"remaining {progress_remaining:g}; allowed: a function of the progress "
            "remaining (1 -> 0) returning a rate in [0, 1]"
        ) from err
    number = isinstance(lr, (int, float, np.integer, np.floating)) and not isinstance(lr, bool)
    if not (number and 0.0 <= lr <= 1.0):  # NaN fails the comparison
        raise ValueError(
            f"{who}: the schedule gives {lr!r} at progress remaining "
            f"{progress_remaining:g}; allowed: a rate in [0, 1]"
        )
    return float(lr)
