"""One-step lookahead of eq. 3, batched over agents and candidate actions.

For a batch of joint states (B, 6 + 8K) and the env's A candidate actions, one call
builds every next joint state (B, A, 6 + 8K), the reward of the step R_col + R_norm
(with the least surface gap over the step, judged as the world judges it) and the
discount gamma^(horizon * v_pref), over each agent's lookahead time
(:meth:`Lookahead.horizons`); the value of an action is then
``reward + discount * V(next state)``, with no future value after arrival or collision.

Neighbours are propagated at their observed velocity (the paper's constant-velocity
model of the others for the lookahead); virtual agents stay virtual.

Where the agent's straight run to its goal meets nobody (under that same model), the next
state's value is that run's, not the network's estimate (:meth:`Lookahead.free_run_values`).

The lookahead horizon may be longer than the env's time step. The lab's public CADRL
looks 1 s ahead; the policies here look ahead for the time each agent takes to travel
2 m at its preferred speed, within [1.5, 4] s (``DEFAULT_HORIZON_DISTANCE`` of
:mod:`agents.value_policy`; about 2 s at the test cases' mean speed): the value
differences between candidate actions are then twenty times those of a 0.1 s step, well
above the value network's approximation error, while the agent still re-plans every
step (measured on 30 random 4-agent cases with the ORCA-initialised network and one
horizon for all: 0.77 s extra time at 2 s against 1.4 s at 1 s, and fewer collisions).
With ``horizon = dt`` the predicted next state is exactly the env's next observation.
Over a longer horizon the proximity penalty is charged for the time actually spent
within the comfort distance (charged for the whole horizon, a near miss would cost more
than a collision), R_norm
for the time spent in a penalty set, sampled every env step (judged at the end of the
horizon only, a pass on the wrong side that is over within 2 s would cost nothing, one
just beginning the whole horizon's penalty), and arrival and collision are worth
gamma^(t v_pref) at the time t they happen. An agent that arrives leaves where it enters
the goal tolerance: the gaps and near misses of its step count until then, and the +1
of arrival comes on top of the proximity penalty of its way in, as the env's steps
before arrival would charge it. Every estimate of the network is capped at the free-run
value, which no state's value exceeds (:meth:`Lookahead.value_bound`).

The lookahead runs on torch tensors (differentiable, any device; the generic path) or
on numpy arrays (the query path of the policies, :meth:`Lookahead._step_numpy`): for the
few hundred elements of a query, numpy's per-operation cost is several times lower than
torch's, and the float64 geometry reproduces the env's next observation exactly. Tests
hold the two paths to the same results. Where the optional C kernels are built
(``agents/_step_kernel.c``, ``agents/_norm_kernel.c``; see ``setup.py``), the numpy
path's step, free runs and R_norm run in them, element by element, with the numpy
path's values (:meth:`Lookahead.compiled_step_for`).

:class:`Lookahead` is put together from its parts: the settings and horizons
(:mod:`agents.lookahead_base`), the numpy and torch steps (:mod:`agents.lookahead_step`,
:mod:`agents.lookahead_torch`), R_norm over the horizon (:mod:`agents.lookahead_norm`)
and the free runs and value bound (:mod:`agents.lookahead_free_runs`). The compiled
kernels are bound and called in this module alone, so that setting
``agents.lookahead._norm_kernel`` or ``_step_kernel`` to None (as the tests and
``benchmarks/policy_speed.py`` do, for the numpy path) reaches every part.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np
import torch

from agents.lookahead_base import FREE_RUN_CLEARANCE as FREE_RUN_CLEARANCE
from agents.lookahead_base import GAMMA_PER_METRE as GAMMA_PER_METRE
from agents.lookahead_base import Array as Array
from agents.lookahead_base import _ActionTerms
from agents.lookahead_base import check_norm_window as check_norm_window
from agents.lookahead_free_runs import FreeRuns
from agents.lookahead_norm import _FEW_SLOTS, NormOverHorizon
from agents.lookahead_norm import NORM_REACH as NORM_REACH
from agents.lookahead_step import NumpyStep
from agents.lookahead_torch import TorchStep
from crowdnav_gym.geometry import REST_SPEED_SQ, TWO_PI
from crowdnav_gym.joint_state import (
    BON,
    DA,
    DG,
    EGO_DIM,
    OR,
    OTHER_DIM,
    OVX,
    OVY,
    PHI,
    PSI,
    PX,
    PY,
    VPREF,
    VX,
    VY,
    R,
)
from crowdnav_gym.norms import CROSSING_DPHI, GOAL_MARGIN, PY_BOUNDS, ROUNDING, SIDES
from crowdnav_gym.rewards import norm_charge

# None where they are not built (or set so by tests)
_norm_kernel: ModuleType | None
_step_kernel: ModuleType | None
try:  # the compiled R_norm (setup.py); without it the numpy path, with the same results
    from agents import _norm_kernel
except ImportError:  # pragma: no cover - depends on the install
    _norm_kernel = None
try:  # the compiled step and free runs (setup.py); likewise optional
    from agents import _step_kernel
except ImportError:  # pragma: no cover - depends on the install
    _step_kernel = None


def built(kernel: ModuleType | None) -> ModuleType:
    """``kernel`` (``_norm_kernel`` or ``_step_kernel``, read at call time so that tests
    may set them to None), which every caller has already found built
    (``_kernel_ready``, ``compiled_step_for``); its type narrowed for the type checker."""
    assert kernel is not None
    return kernel


#: The compiled kernels' arguments that never change: the per-agent horizons where every
#: agent has the same one (``_NO_DT``, unread), no network estimates for
#: ``_step_kernel.scores`` where none are asked for (``_NO_ESTIMATES``), the joint-state
#: fields the R_norm kernel's functions and its free-run test read, and per side the
#: bounds of eq. 6-8 as :func:`crowdnav_gym.norms.violations_of` tests them, with its
#: constants.
_NO_DT = np.empty(0)
_NO_ESTIMATES = np.empty(0)
_KERNEL_FIELDS = (PX, PY, OVX, OVY, DA, PHI, BON, DG)
_FREE_RUN_FIELDS = (PX, PY, OVX, OVY, PHI, BON, DG, VPREF)
#: The fields the compiled step and free runs read and write.
_STEP_EGO_FIELDS = (DG, VPREF, VX, VY, PSI, R)
_STEP_NB_FIELDS = (PX, PY, OVX, OVY, OR, DA, PHI, BON)
_CLEAR_FIELDS = (DG, VPREF, R, PX, PY, OVX, OVY, OR, DA, BON)
_KERNEL_CONSTANTS = {
    side: (*PY_BOUNDS[side][0], *PY_BOUNDS[side][1], *CROSSING_DPHI[side])
    + (3 * math.pi / 4, math.pi / 4, math.pi, TWO_PI, GOAL_MARGIN, NORM_REACH, ROUNDING)
    for side in SIDES.values()
}


def _kernel_ready(
    floats: tuple[Any, ...], flags: tuple[Any, ...] = (), kernel: Any = "norm"
) -> bool:
    """Whether the compiled ``kernel`` ("norm": ``_norm_kernel``, "step": ``_step_kernel``)
    is built and can read (and write) these arrays as they are: C-ordered numpy arrays of
    float64 (``floats``) and bool (``flags``). Other input (float32 joint states, whose
    numpy arithmetic rounds in float32 in places) takes the numpy path."""
    if (_norm_kernel if kernel == "norm" else _step_kernel) is None:
        return False
    # Plain loops: this runs several times per query, where a generator costs microseconds.
    for arrays, dtype in ((floats, _FLOAT64), (flags, _BOOL)):
        for a in arrays:
            if not (
                isinstance(a, np.ndarray)
                and (a.dtype is dtype or a.dtype == dtype)
                and a.flags.c_contiguous
            ):
                return False
    return True


_FLOAT64, _BOOL = np.dtype(np.float64), np.dtype(np.bool_)


@dataclass
class Lookahead(NumpyStep, TorchStep, NormOverHorizon, FreeRuns):
    """Scores every candidate action of every joint state in one batch."""

    #: For the parts in the other modules, which this one imports and so cannot be
    #: imported by: they ask through the instance, and the kernels are read as bound here.
    _kernel_ready = staticmethod(_kernel_ready)

    def action_values(self, value_fn: Any, js: Array, norm: bool = True) -> Array:
        """R(s, u) + gamma^(horizon v_pref) V(s_next) for every candidate action: (B, A).

        ``value_fn`` maps next joint states (..., D) to values (...): a torch network
        for torch input, a numpy callable (:class:`agents.fast_inference.NumpyValueNet`)
        for numpy input, which is given the (N, D) states of the non-terminal actions.
        ``norm=False`` (numpy) leaves R_norm out: :meth:`norm_penalty` is the rest."""
        if isinstance(js, torch.Tensor):
            nxt, reward, discount, terminal = self.step(js)
            v = value_fn(nxt)
            free = self.free_run_values(nxt)
            if free is not None:
                v = torch.where(free[0], free[1].to(v.dtype), v)
            if self.bound_values:
                bound = free[1] if free is not None else self.value_bound(nxt)
                v = torch.minimum(v, bound.to(v.dtype))
            return reward + ~terminal * discount * v
        nxt, reward, discount, terminal = self.step(js, norm=False)
        free = self.free_run_values(nxt)
        if self.bound_values and free is not None and self.compiled_step_for(nxt):
            q = self._compiled_scores(value_fn, nxt, reward, discount, terminal, free)
            return q + self.norm_penalty(js) if norm and self.config.norm != "none" else q
        live = ~terminal
        # Only the states whose value is unknown go through the network: a terminal
        # action has no future value (in a crowded scene, a fifth of the rows collide or
        # arrive), and a free run has its own.
        ask = live if free is None else live & ~free[0]
        bound = free[1] if free is not None else None
        if self.bound_values and bound is None:
            bound = self.value_bound(nxt)
        if ask.all():
            v = value_fn(nxt.astype(np.float32)).astype(np.float64)
            if self.bound_values:
                v = np.minimum(v, bound)
        else:
            # The rows not asked are free runs, worth their bound, or terminal, whose
            # value does not count.
            v = np.zeros(live.shape) if bound is None else bound.copy()
            if ask.any():
                est = value_fn(nxt[ask].astype(np.float32))
                v[ask] = np.minimum(est, bound[ask]) if self.bound_values else est
        q = reward + live * discount * v
        return q + self.norm_penalty(js) if norm and self.config.norm != "none" else q

    @property
    def compiled_norm(self) -> bool:
        """Whether the compiled kernel (``agents/_norm_kernel.c``, built by the install
        where a C compiler is found) computes R_norm rather than numpy: the same values
        bit for bit, in a few microseconds instead of a few hundred."""
        return _norm_kernel is not None

    def compiled_norm_for(self, js: np.ndarray) -> bool:
        """Whether the compiled kernel computes R_norm of the joint states ``js``: where
        it is built, for C-ordered float64 arrays (:func:`_kernel_ready`)."""
        return _kernel_ready((js,))

    def compiled_step_for(self, js: np.ndarray) -> bool:
        """Whether the compiled kernel (``agents/_step_kernel.c``) computes the step and
        the free runs of the joint states ``js``: where it is built, for C-ordered float64
        arrays (:func:`_kernel_ready`); the same values as the numpy path, at a few
        microseconds instead of a few hundred."""
        return _kernel_ready((js,), kernel="step")

    def _horizon_args(self) -> tuple[float, float, float, float, float]:
        """What the compiled kernels need to derive each agent's horizon as
        :meth:`horizons` does: the horizon, the lookahead distance (0 for none), the norm
        interval, and the fewest and most intervals."""
        distance = 0.0 if self.horizon_distance is None else float(self.horizon_distance)
        return (
            float(self._horizon_s),
            distance,
            float(self._norm_interval_s),
            self._fewest_steps,
            float(len(self._norm_times)),
        )

    def _compiled_step(
        self, js: np.ndarray, terms: _ActionTerms
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_step_numpy` without R_norm, by the compiled kernel."""
        cfg = self.config
        b, d = js.shape
        na = terms.ax.shape[0]
        nxt = np.empty((b, na, d))
        reward, discount = np.empty((b, na)), np.empty((b, na))
        terminal = np.empty((b, na), dtype=bool)
        per_agent = self.horizon_distance is not None
        built(_step_kernel).step(
            js,
            terms.ax,
            terms.ay,
            terms.heading,
            terms.moving,
            nxt,
            reward,
            discount,
            terminal,
            (b, na, (d - EGO_DIM) // OTHER_DIM, d, EGO_DIM, OTHER_DIM),
            _STEP_EGO_FIELDS,
            _STEP_NB_FIELDS,
            (per_agent, self._long, cfg.proximity_penalty == "monotone"),
            (
                *self._horizon_args(),
                float(terms.max_speed),
                float(cfg.goal_tolerance),
                cfg.goal_tolerance + 1e-9,
                float(cfg.comfort_distance),
                float(cfg.penalty_interval),
                float(cfg.reward_goal),
                float(cfg.reward_collision),
                float(self.gamma),
                REST_SPEED_SQ,
                math.pi,
                TWO_PI,
            ),
        )
        return nxt, reward, discount, terminal

    def _compiled_norm_penalty(
        self, heading: np.ndarray, ux: np.ndarray, uy: np.ndarray, dt: Any, js: np.ndarray
    ) -> np.ndarray | None:
        """:meth:`_norm_over_horizon` by the compiled kernel (``agents/_norm_kernel.c``),
        which counts each action's norm samples in a penalty set as the numpy path
        does, bit for bit; None where there are none."""
        b, na = ux.shape
        k = (js.shape[1] - EGO_DIM) // OTHER_DIM
        per_agent = self.horizon_distance is not None
        samples = self._sample_count(dt)
        out = np.empty((b, na))
        side = SIDES[self.config.norm]
        total = built(_norm_kernel).counts(
            js,
            np.ascontiguousarray(heading, dtype=np.float64),
            np.ascontiguousarray(ux, dtype=np.float64),
            np.ascontiguousarray(uy, dtype=np.float64),
            self._norm_times_np[:samples],
            np.ascontiguousarray(dt, dtype=np.float64).ravel() if per_agent else _NO_DT,
            out,
            (b, na, k, samples, js.shape[1], EGO_DIM, OTHER_DIM),
            _KERNEL_FIELDS,
            side,
            per_agent,
            k > _FEW_SLOTS,
            float(self._horizon_s),
            _KERNEL_CONSTANTS[side],
        )
        return out * norm_charge(self.config, self._norm_share) if total else None

    def _compiled_penalties(self, js: np.ndarray, terms: _ActionTerms) -> np.ndarray:
        """:meth:`norm_penalty` of every candidate action by the compiled kernel, which
        also derives each action's velocity, heading and horizon as the numpy path
        does: the same values, bit for bit."""
        b, na = js.shape[0], terms.ax.shape[0]
        k = (js.shape[1] - EGO_DIM) // OTHER_DIM
        out = np.empty((b, na))
        side = SIDES[self.config.norm]
        per_agent = self.horizon_distance is not None
        built(_norm_kernel).penalties(
            js,
            terms.ax,
            terms.ay,
            terms.heading,
            terms.moving,
            self._norm_times_np,
            out,
            (b, na, k, js.shape[1], EGO_DIM, OTHER_DIM, VPREF, PSI),
            _KERNEL_FIELDS,
            side,
            per_agent,
            k > _FEW_SLOTS,
            (*self._horizon_args(), float(self._window_samples or 0)),
            norm_charge(self.config, self._norm_share),
            _KERNEL_CONSTANTS[side],
        )
        return out

    def _compiled_free_runs(self, nxt: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`free_run_values` by the compiled kernels (``agents/_step_kernel.c``, and
        ``agents/_norm_kernel.c`` for the norm's test)."""
        lead, d = nxt.shape[:-1], nxt.shape[-1]
        n = math.prod(lead)
        clear, values = np.empty(lead, dtype=bool), np.empty(lead)
        dist = np.empty((*lead, k))
        clearance = self.free_run_clearance
        assert clearance is not None  # free_run_values comes here only with one
        started = built(_step_kernel).free_runs(
            nxt,
            clear,
            values,
            dist,
            (n, k, d, EGO_DIM, OTHER_DIM),
            _CLEAR_FIELDS,
            (
                float(self.config.goal_tolerance),
                float(clearance),
                float(self.gamma),
            ),
        )
        if started and self.config.norm != "none":
            self._compiled_run_sets(nxt, dist, clear)
        return clear, values

    def _compiled_run_sets(self, nxt: np.ndarray, dist: np.ndarray, clear: np.ndarray) -> None:
        """``clear`` (...) set False where the free run of the joint state ``nxt`` (..., D)
        meets a neighbour in a penalty set of eq. 6-8, by the compiled kernel
        (:func:`crowdnav_gym.norms.straight_run_meets_sets` in C); ``dist`` (..., K) is
        each neighbour's least centre distance to the run."""
        side = SIDES[self.config.norm]
        built(_norm_kernel).free_runs_meet_sets(
            nxt,
            dist,
            clear,
            (clear.size, dist.shape[-1], nxt.shape[-1], EGO_DIM, OTHER_DIM),
            _FREE_RUN_FIELDS,
            side,
            REST_SPEED_SQ,
            _KERNEL_CONSTANTS[side],
        )

    def _compiled_scores(
        self,
        value_fn: Any,
        nxt: np.ndarray,
        reward: np.ndarray,
        discount: np.ndarray,
        terminal: np.ndarray,
        free: tuple[np.ndarray, np.ndarray],
    ) -> np.ndarray:
        """:meth:`action_values`' scores before R_norm, with the selection of the states
        the network values and the sum around its estimates done by the compiled kernel:
        the same values as numpy's."""
        n, d = terminal.size, nxt.shape[-1]
        rows, index = np.empty((n, d), dtype=np.float32), np.empty(n, dtype=np.int64)
        m = built(_step_kernel).asked(nxt, terminal, free[0], rows, index, (n, d))
        est = value_fn(rows[:m]) if m else _NO_ESTIMATES
        q = np.empty(terminal.shape)
        # float32 estimates widen exactly, as numpy's minimum with the float64 bound does.
        est = np.ascontiguousarray(est, dtype=np.float64)
        built(_step_kernel).scores(reward, discount, terminal, free[1], index, est, q, m)
        return q
