"""Experience sets of Algorithm 1: (joint state, value) pairs, and how they are found."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from agents.rollout import Rollout
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.joint_state import EGO_DIM, OTHER_DIM, mirror_joint_states
from crowdnav_gym.rewards import collision_reward, norm_reward


class ExperienceSet:
    """A bounded set of state-value pairs; the oldest pairs make way for new ones."""

    def __init__(self, capacity: int, dim: int) -> None:
        if capacity < 1:
            raise ValueError(f"experience set capacity {capacity}; allowed: >= 1")
        self.states = np.zeros((capacity, dim), dtype=np.float32)
        self.values = np.zeros(capacity, dtype=np.float32)
        self.capacity, self.size, self._next = capacity, 0, 0

    def __len__(self) -> int:
        return self.size

    def add(self, states: np.ndarray, values: np.ndarray) -> None:
        """Store pairs (``states`` (m, D), ``values`` (m,)); ``ValueError`` naming the
        shapes for any other (numpy would broadcast one value over many states, or fail
        deep in its indexing)."""
        dim = self.states.shape[1]
        if np.ndim(states) != 2 or np.shape(states)[1] != dim or np.shape(values) != (len(states),):
            raise ValueError(
                f"experience set add: states {np.shape(states)} and values "
                f"{np.shape(values)}; allowed: (m, {dim}) and (m,), one value per state"
            )
        for start in range(0, len(states), self.capacity):
            s, v = states[start : start + self.capacity], values[start : start + self.capacity]
            idx = (self._next + np.arange(len(s))) % self.capacity
            self.states[idx], self.values[idx] = s, v
            self._next = int((self._next + len(s)) % self.capacity)
            self.size = min(self.capacity, self.size + len(s))

    def sample(self, k: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        idx = rng.integers(0, self.size, size=k)
        return self.states[idx], self.values[idx]


def find_values(
    rollout: Rollout,
    config: CrowdNavConfig,
    gamma: float,
    bootstrap: Callable[[np.ndarray], np.ndarray],
    mirror: bool = False,
    n_step: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """findValues of Algorithm 1 for every agent of a rollout.

    Each agent's value of its joint state at step t is its discounted return
    y_t = r_t + gamma^(dt v_pref) y_{t+1}, with r_t = R_col + R_norm of that step (R_norm
    on the joint state reached, against its closest neighbour, as the env scores it).
    A trajectory that arrived or collided ends with y = 0 after its last step; one cut by
    the time limit ends with V'(s_T), the target network's value, from ``bootstrap``
    (a function of joint states (m, D) -> values (m,)). With ``mirror`` every trajectory
    is reflected in the x-axis first, so R_norm is judged on the mirrored paths.

    With ``n_step`` = n the value is the n-step return instead,
    y_t = r_t + ... + gamma^((n-1) dt v_pref) r_{t+n-1} + gamma^(n dt v_pref) V'(s_{t+n}),
    where the trajectory lasts that long: less variance than the whole return, which
    under epsilon-greedy crowds is noisy, and faster propagation than one-step targets.

    Returns states (m, D) float32, values (m,) float32 and, per pair, whether its agent's
    trajectory ended in a collision. ``ValueError`` for an ``n_step`` that is not an
    integer >= 1 (or None).
    """
    if n_step is not None and (
        isinstance(n_step, bool) or not isinstance(n_step, (int, np.integer)) or n_step < 1
    ):
        # 0 or less would bootstrap every label from the state itself, not n steps on.
        raise ValueError(f"find_values n_step {n_step!r}; allowed: None or an integer >= 1")
    states = rollout.states
    if mirror:
        states = mirror_joint_states(states)
    steps, n = rollout.min_gap.shape
    active = rollout.trajectory.active  # (T+1, n)
    nxt = states[1:]
    r = collision_reward(rollout.min_gap, rollout.reached, config, config.dt)
    if config.norm != "none":
        closest = nxt[..., EGO_DIM : EGO_DIM + OTHER_DIM]
        r = r + norm_reward(nxt[..., :EGO_DIM], closest, config, config.dt)
    v_pref = rollout.trajectory.case.v_pref
    disc = gamma ** (config.dt * v_pref)
    lengths = active[:steps].sum(axis=0)  # steps each agent took
    ended = rollout.trajectory.reached | rollout.trajectory.collided
    y = np.zeros(n)
    open_ = np.flatnonzero(~ended)
    if len(open_):
        y[open_] = bootstrap(states[lengths[open_], open_])
    values = np.zeros((steps, n))
    for t in range(steps - 1, -1, -1):
        live = t < lengths
        y = np.where(live, r[t] + disc * y, y)
        values[t] = y
    if n_step is not None and n_step < steps:
        # G_t = (first n rewards) + disc^n G_{t+n}: swap the tail for V'(s_{t+n}).
        t_idx, a_idx = np.nonzero(np.arange(steps)[:, None] + n_step < lengths[None, :])
        if len(t_idx):
            tail = bootstrap(states[t_idx + n_step, a_idx])
            dn = disc[a_idx] ** n_step
            values[t_idx, a_idx] += dn * (tail - values[t_idx + n_step, a_idx])
    mask = active[:steps]
    bad = np.broadcast_to(rollout.trajectory.collided, (steps, n))[mask]
    return states[:steps][mask].astype(np.float32), values[mask].astype(np.float32), bad
