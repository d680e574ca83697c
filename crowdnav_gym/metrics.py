"""The paper's Table 1 metrics, computed from finished trajectories.

- Extra time to goal of a case: t_e = mean over agents of t_g - |p0 - p_g| / v_pref
  (paper, footnote 2), in s. Only cases in which every agent reached its goal have an
  extra time: a case with a collision or a time-out counts in the collision or time-out
  rate instead, and is left out of the extra-time percentiles.
- Minimum separation of a case: the least surface gap (m) between any two agents at
  any recorded time while both were in the scene. Cases with a collision are left out
  (their separation is negative by definition and is counted as a collision).
- Norm preference: an agent's trajectory violates a kind (passing, crossing,
  overtaking) of the left- or right-handed norm when its joint state with the closest
  neighbour lies in that penalty set (eq. 6-8, the same code as the reward) for more
  than 0.5 s in total. Violating the right-handed set means behaving left-handed, and
  the other way round; the preference [left / right] of a kind is the share of
  left-handed and right-handed trajectories among those that violate either (%).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from crowdnav_gym.joint_state import EGO_DIM, OTHER_DIM, joint_states
from crowdnav_gym.norms import NORM_KINDS, SIDES, violations
from crowdnav_gym.world import Trajectory, World

#: A trajectory counts as following a norm kind after this long in its penalty set (s).
VIOLATION_TIME = 0.5
#: Rounding room (s) of "more than VIOLATION_TIME": steps * dt of exactly 0.5 s may
#: round to 0.5000000000000001 at some step lengths.
_VIOLATION_SLACK = 1e-9


def violates(seconds: Any) -> Any:
    """Whether time(s) in a penalty set (s, as :func:`norm_violation_times` gives them)
    are more than ``VIOLATION_TIME``: bool, or a bool array for an array."""
    return np.asarray(seconds) > VIOLATION_TIME + _VIOLATION_SLACK


@dataclass(frozen=True)
class CaseMetrics:
    """Metrics of one finished case."""

    success: bool  # every agent reached its goal
    collision: bool  # some agent collided
    timeout: bool  # no collision, but some agent had not arrived at the time limit
    extra_time: float  # s; NaN unless success
    min_separation: float  # m; NaN if collision
    # per kind: number of agent trajectories that violate the left / right-handed set
    left_violations: dict[str, int]
    right_violations: dict[str, int]


#: The fields of :class:`CaseMetrics`, as ``dataclasses.asdict`` (and so ``evaluate``'s
#: ``"cases"`` records) writes them.
CASE_FIELDS = tuple(f.name for f in fields(CaseMetrics))


def _trajectory_hint(obj: Any) -> str:
    """What to pass instead of ``obj``, for the things most often passed by mistake."""
    if obj is None:
        return "; a finished episode's record, e.g. env.unwrapped.trajectory()"
    owner = getattr(obj, "__self__", None)
    if callable(obj) and getattr(obj, "__name__", "") == "trajectory":
        # The method itself, not its result (the call's parentheses left off).
        if isinstance(owner, World):
            return "; got the method world.trajectory itself: call it: world.trajectory()"
        return (
            "; got the method env.unwrapped.trajectory itself: call it: env.unwrapped.trajectory()"
        )
    if isinstance(obj, World):
        return "; got the world: pass world.trajectory()"
    try:
        inner = getattr(obj, "trajectory", None)
        unwrapped = getattr(obj, "unwrapped", None)
    except Exception:  # a property that raises: no hint, the type is named anyway
        return ""
    if isinstance(inner, Trajectory):
        return "; got a record that holds one: pass its .trajectory (e.g. rollout.trajectory)"
    if unwrapped is not None and callable(getattr(unwrapped, "trajectory", None)):
        return "; got an env: pass its episode's record, env.unwrapped.trajectory()"
    return ""


def check_trajectory(traj: Any, where: str) -> Trajectory:
    """``traj`` if it is a :class:`Trajectory`; a ``TypeError`` that starts with ``where``
    and says what to pass otherwise (an env, a rollout, the uncalled method...): they
    would fail later on a missing attribute, far from the mistake."""
    if isinstance(traj, Trajectory):
        return traj
    raise TypeError(
        f"{where}: traj is {type(traj).__name__} {_short_repr(traj)}; allowed: a "
        f"crowdnav_gym.world.Trajectory{_trajectory_hint(traj)}"
    )


def _short_repr(obj: Any, limit: int = 80) -> str:
    text = repr(obj)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def extra_time(traj: Trajectory) -> float:
    """Mean over agents of t_g - |p0 - p_g| / v_pref (s); NaN if any agent did not
    arrive."""
    check_trajectory(traj, "extra_time")
    if not traj.reached.all():
        return float("nan")
    straight = np.hypot(*(traj.case.goal - traj.case.start).T) / traj.case.v_pref
    return float(np.mean(traj.time_to_goal - straight))


def min_separation(traj: Trajectory) -> float:
    """Least surface gap (m) between two agents present at the same recorded time."""
    check_trajectory(traj, "min_separation")
    n = traj.position.shape[1]
    if n < 2:
        return float("inf")
    p = traj.position
    d = np.hypot(p[:, :, None, 0] - p[:, None, :, 0], p[:, :, None, 1] - p[:, None, :, 1])
    gap = d - traj.case.radius[:, None] - traj.case.radius[None, :]
    # An agent counts at its last step too (where it arrived or collided).
    present = traj.active.copy()
    present[1:] |= traj.active[:-1]
    pair = present[:, :, None] & present[:, None, :] & ~np.eye(n, dtype=bool)
    return float(np.where(pair, gap, np.inf).min())


def norm_violation_times(traj: Trajectory, norm: str) -> dict[str, np.ndarray]:
    """Time (s) each agent spends in each penalty set of ``norm`` ("left" | "right"),
    judged on the joint state with the closest neighbour at every recorded time, built
    from the recorded (true) velocities: the evaluator's view, not the agents' windowed
    one (:attr:`crowdnav_gym.config.CrowdNavConfig.velocity_window`). A record in a set
    counts for the step that follows it, so the last record, at the episode's end,
    counts for nothing (an agent timed out in a set is not charged beyond the time
    limit), and each agent's time is its count of such steps times dt."""
    check_trajectory(traj, "norm_violation_times")
    # Checked before any step: norms.violations refuses it only once a step is judged.
    if not isinstance(norm, str) or norm not in SIDES:
        allowed = " | ".join(map(repr, sorted(SIDES)))
        raise ValueError(f"norm_violation_times: norm {norm!r}; allowed: {allowed}")
    steps, n = traj.active.shape
    case = traj.case
    counts = {kind: np.zeros(n, dtype=np.int64) for kind in NORM_KINDS}
    agents = np.arange(n)
    for t in range(steps - 1):
        active = traj.active[t]
        if not active.any():
            break
        js = joint_states(
            traj.position[t],
            traj.velocity[t],
            case.radius,
            case.goal,
            case.v_pref,
            traj.heading[t],
            active,
            agents,
            1,
        )
        hits = violations(js[:, :EGO_DIM], js[:, EGO_DIM : EGO_DIM + OTHER_DIM], norm)
        for kind in NORM_KINDS:
            counts[kind] += hits[kind] & active
    # One product, not a running sum of dt: the sum's rounding grows with the steps.
    return {kind: c * traj.dt for kind, c in counts.items()}


def passing_side(traj: Trajectory) -> str:
    """Side on which agent 0 passed agent 1: ``"right"`` when agent 1 was on agent 0's
    left at their closest approach while both were in the scene, else ``"left"``. Left
    is judged against the case's own line from agent 0's start to its goal, as a
    picture of the case shows it, not against the agent's heading or its goal direction
    from where it then was (which turn with a detour). An agent that has arrived stays
    where it stopped; the other may later walk over that point."""
    check_trajectory(traj, "passing_side")
    n = traj.position.shape[1]
    if n < 2:
        # Indexing agent 1 would fail with a bare IndexError.
        raise ValueError(
            f"passing_side: a trajectory of {n} agent; allowed: at least 2 agents "
            "(the side on which agent 0 passes agent 1)"
        )
    p = traj.position
    rel = p[:, 1] - p[:, 0]
    both = traj.active[:, 0] & traj.active[:, 1]
    if not both.any():
        # argmin over nothing but inf would pick step 0 and name a side at random.
        raise ValueError(
            "passing_side: agents 0 and 1 are never in the scene together; allowed: a "
            "trajectory in which both are active at some recorded time"
        )
    t = int(np.argmin(np.where(both, np.hypot(rel[:, 0], rel[:, 1]), np.inf)))
    g = traj.case.goal[0] - traj.case.start[0]
    lateral = g[0] * rel[t, 1] - g[1] * rel[t, 0]  # cross product: > 0 means left
    return "right" if lateral > 0 else "left"


def case_metrics(traj: Trajectory) -> CaseMetrics:
    """All metrics of one finished case: every agent arrived, collided or ran out of
    time. ``ValueError`` for a trajectory that ends before its time limit with agents
    still on their way, such as an env episode (``env.unwrapped.trajectory()``), which
    ends when agent 0 is done: its other agents would count as timed out."""
    check_trajectory(traj, "case_metrics")
    going = np.flatnonzero(traj.active[-1] & ~traj.reached & ~traj.collided)
    limit = traj.time_limit
    if going.size and limit is not None and traj.time[-1] < limit - 1e-9:
        raise ValueError(
            f"case_metrics: the trajectory ends at t = {traj.time[-1]:.6g} s, before its "
            f"time limit ({limit:.6g} s), with agents {going.tolist()} still on their way "
            "(an env episode ends when agent 0 is done); allowed: a case run to its end, "
            "e.g. agents.rollout.simulate(case, crowd, config).trajectory"
        )
    collision = bool(traj.collided.any())
    success = bool(traj.reached.all())
    left, right = norm_violation_times(traj, "left"), norm_violation_times(traj, "right")
    return CaseMetrics(
        success=success,
        collision=collision,
        timeout=not success and not collision,
        extra_time=extra_time(traj),
        min_separation=float("nan") if collision else min_separation(traj),
        left_violations={k: int(violates(v).sum()) for k, v in left.items()},
        right_violations={k: int(violates(v).sum()) for k, v in right.items()},
    )


def as_case_metrics(item: Any, where: str = "summarize") -> CaseMetrics:
    """``item`` as a :class:`CaseMetrics`: one already, or its ``dataclasses.asdict``
    form (what ``agents.evaluation.evaluate`` returns under ``"cases"``, also after a
    JSON round trip); a ``TypeError`` / ``ValueError`` that starts with ``where`` and
    says what is wrong otherwise."""
    if isinstance(item, CaseMetrics):
        m = item
    elif isinstance(item, Mapping):
        missing = [k for k in CASE_FIELDS if k not in item]
        unknown = sorted(str(k) for k in item if k not in CASE_FIELDS)
        if missing or unknown:
            raise ValueError(
                f"{where}: a dict with missing fields {missing} and unknown fields "
                f"{unknown}; allowed: CaseMetrics or a dict of exactly its fields "
                f"{list(CASE_FIELDS)} (dataclasses.asdict, evaluate(...)['cases'])"
            )
        m = CaseMetrics(**{k: item[k] for k in CASE_FIELDS})
    else:
        raise TypeError(
            f"{where}: got {type(item).__name__} {_short_repr(item)}; allowed: CaseMetrics "
            "(metrics.case_metrics(traj)) or its dict (evaluate(...)['cases'] items)"
        )
    for key in ("left_violations", "right_violations"):
        counts = getattr(m, key)
        if not isinstance(counts, Mapping) or any(k not in counts for k in NORM_KINDS):
            raise ValueError(
                f"{where}: {key} {_short_repr(counts)}; allowed: a dict of counts with "
                f"keys {list(NORM_KINDS)}"
            )
    return m


def summarize(cases: Iterable[CaseMetrics | Mapping[str, Any]]) -> dict[str, Any]:
    """Table 1 figures over a test set: extra time avg / 75th / 90th percentile (s),
    minimum separation 10th percentile / average (m), norm preference [left, right] (%)
    per kind, and success / collision / time-out rates (%).

    ``cases``: :class:`CaseMetrics`, or their dicts as ``evaluate`` returns them (its
    ``["cases"]``), so that a saved evaluation can be summarised again."""
    if isinstance(cases, Mapping):
        # Iterating a dict would walk its keys: refused with what to pass instead.
        hint = (
            "evaluate()'s whole result: pass its ['cases'] (or read its ['summary'])"
            if "cases" in cases
            else "one dict: pass a list of per-case metrics"
        )
        raise TypeError(f"summarize: cases is {hint}")
    if isinstance(cases, (CaseMetrics, str, bytes)) or not isinstance(cases, Iterable):
        raise TypeError(
            f"summarize: cases is {type(cases).__name__} {_short_repr(cases)}; allowed: a "
            "list of CaseMetrics or of their dicts (evaluate(...)['cases'])"
        )
    checked = [as_case_metrics(c, f"summarize: cases[{i}]") for i, c in enumerate(cases)]
    n = len(checked)
    te = np.array([c.extra_time for c in checked if c.success])
    # A case of one agent has no separation (inf): no pair to separate.
    sep = np.array([c.min_separation for c in checked if not c.collision])
    sep = sep[np.isfinite(sep)]
    out: dict = {
        "cases": n,
        "success_rate": 100.0 * sum(c.success for c in checked) / max(n, 1),
        "collision_rate": 100.0 * sum(c.collision for c in checked) / max(n, 1),
        "timeout_rate": 100.0 * sum(c.timeout for c in checked) / max(n, 1),
        "extra_time_avg": float(te.mean()) if te.size else float("nan"),
        "extra_time_p75": float(np.percentile(te, 75)) if te.size else float("nan"),
        "extra_time_p90": float(np.percentile(te, 90)) if te.size else float("nan"),
        "min_sep_p10": float(np.percentile(sep, 10)) if sep.size else float("nan"),
        "min_sep_avg": float(sep.mean()) if sep.size else float("nan"),
        "norm_preference": {},
    }
    for kind in NORM_KINDS:
        # Violating the right-handed set is left-handed behaviour and vice versa.
        lefty = sum(c.right_violations[kind] for c in checked)
        righty = sum(c.left_violations[kind] for c in checked)
        total = lefty + righty
        out["norm_preference"][kind] = (
            [100.0 * lefty / total, 100.0 * righty / total] if total else [float("nan")] * 2
        )
        out[f"{kind}_trajectories"] = total
    return out
