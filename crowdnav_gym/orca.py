"""ORCA (optimal reciprocal collision avoidance), vectorised over agents.

A numpy port of the agent algorithm of RVO2 (van den Berg, Guy, Lin and Manocha,
"Reciprocal n-body collision avoidance", ISRR 2011), computing one step for every agent
at once:

1. neighbours: the ``max_neighbors`` nearest agents whose squared distance is below
   ``neighbor_dist``², and the obstacle edges within reach of the obstacle time
   horizon at full speed, nearest first (ties broken as RVO2's partition does);
2. ORCA half-planes in velocity space from the *current* velocities: obstacle lines
   first (:mod:`crowdnav_gym.orca_obstacles`), then one line per neighbour, which takes
   half of the smallest change ``u`` of the relative velocity that leaves the truncated
   velocity obstacle (point ``v + u/2``); agents already overlapping use the time step
   instead of the time horizon;
3. the velocity nearest the preferred one within all half-planes and the max-speed disc;
   when there is none, the velocity that least violates the agent half-planes with the
   obstacle ones kept hard (:mod:`crowdnav_gym.orca_lp`).

With the same inputs it agrees with RVO2 (float32) to about 1e-6 m/s. Agents that go
through the infeasible fallback can differ more where RVO2's float32 arithmetic loses
the answer (nearly opposite half-planes, obstacle half-planes meeting in one point);
see ``tests/crowdnav_gym/test_orca_rvo2.py``.

Entry points: :func:`orca_velocities` (one step, all agents, from arrays),
:class:`ORCASimulator` (step after step), :class:`ORCACrowd` (the env's crowd),
:func:`process_obstacles` (polygons), :func:`rvo2_velocities` (the same step by the
RVO2 binding pyrvo), :func:`is_deadlocked` / :func:`deadlocked_agents`.

Units: positions and radii in m, velocities and speeds in m/s, times in s.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from crowdnav_gym.config import is_finite_number
from crowdnav_gym.orca_lp import pad_lines, solve, solve_reference
from crowdnav_gym.orca_obstacles import ObstacleSet, obstacle_lines, process_obstacles

__all__ = [
    "ORCACrowd",
    "ORCAInfo",
    "ORCAParams",
    "ORCASimulator",
    "ObstacleSet",
    "deadlocked_agents",
    "is_deadlocked",
    "orca_velocities",
    "process_obstacles",
    "rvo2_velocities",
]

PYRVO_HINT = "pip install --no-deps pyrvo==0.4.3"

#: Safety margin (m) of :class:`ORCACrowd` by default. ORCA drives agents into exact
#: contact (a gap of 0 up to rounding), which :class:`crowdnav_gym.world.World` counts
#: as a collision; 1 cm keeps them apart without visibly changing their paths.
CROWD_SAFETY_MARGIN = 0.01


@dataclass(frozen=True)
class ORCAParams:
    """Per-agent ORCA settings, shared by all agents.

    The defaults (10 m, 10, 5 s, 5 s) are the values of RVO2's examples, which CrowdNav
    and gym-collision-avoidance also use for their ORCA agents.

    neighbor_dist: agents farther than this (centre to centre, m) are ignored. (0, 1e4].
    max_neighbors: at most this many nearest agents are considered. [0, 1000].
    time_horizon: ORCA avoids agent collisions within this time (s). (0, 1e4].
    time_horizon_obst: the same for static obstacles (s). (0, 1e4].
    safety_margin: added to every agent's radius (m), so ORCA keeps agents at least
        twice this apart (and this far from obstacles). [0, 10]. Not an RVO2 setting;
        0 by default.
    """

    neighbor_dist: float = 10.0
    max_neighbors: int = 10
    time_horizon: float = 5.0
    time_horizon_obst: float = 5.0
    safety_margin: float = 0.0

    def __post_init__(self) -> None:
        for name, lo, lo_open, hi in (
            ("neighbor_dist", 0.0, True, 1e4),
            ("time_horizon", 0.0, True, 1e4),
            ("time_horizon_obst", 0.0, True, 1e4),
            ("safety_margin", 0.0, False, 10.0),
        ):
            value = getattr(self, name)
            ok = (
                isinstance(value, (int, float))
                and not isinstance(value, bool)
                and is_finite_number(value)
                and (value > lo if lo_open else value >= lo)
                and value <= hi
            )
            if not ok:
                bracket = "(" if lo_open else "["
                raise ValueError(
                    f"ORCAParams.{name}: got {value!r}; allowed: a finite number in "
                    f"{bracket}{lo}, {hi}]"
                )
        mn = self.max_neighbors
        if not isinstance(mn, (int, np.integer)) or isinstance(mn, bool) or not 0 <= mn <= 1000:
            raise ValueError(
                f"ORCAParams.max_neighbors: got {mn!r}; allowed: an integer in [0, 1000]"
            )


_DEFAULT_PARAMS = ORCAParams()


class ORCAInfo:
    """What happened in one ORCA step, for the n agents given.

    fallback: (n,) bool, the agent's half-planes left no velocity within its max speed,
        so it went through RVO2's fallback (least violation of the agent half-planes).
    reference: (n,) bool, the agent was solved by the line-by-line reference solver
        instead of the vectorised one (rare rounding trouble in the fallback).
    neighbors: (n, k) indices of the agents each agent avoided (the right set, in no
        particular order); -1 pads.
    num_obstacle_lines: (n,) obstacle half-planes of each agent.
    """

    __slots__ = ("fallback", "reference", "_nbr", "_valid", "_n_obst")

    def __init__(
        self,
        fallback: np.ndarray,
        reference: np.ndarray,
        nbr: np.ndarray,
        valid: np.ndarray,
        n_obst: int,
    ) -> None:
        self.fallback = fallback
        self.reference = reference
        # Kept raw: building the public arrays costs more than a whole small step.
        self._nbr, self._valid, self._n_obst = nbr, valid, n_obst

    @property
    def neighbors(self) -> np.ndarray:
        return np.where(self._valid[:, self._n_obst :], self._nbr, -1)

    @property
    def num_obstacle_lines(self) -> np.ndarray:
        return self._valid[:, : self._n_obst].sum(axis=1)

    @property
    def fallback_fraction(self) -> float:
        return float(self.fallback.mean()) if self.fallback.size else 0.0

    def __repr__(self) -> str:
        return (
            f"ORCAInfo(agents={len(self.fallback)}, fallback={int(self.fallback.sum())}, "
            f"reference={int(self.reference.sum())})"
        )


def _as_points(name: str, value: ArrayLike, n: int | None) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name}: not numeric ({err})") from None
    if a.ndim != 2 or a.shape[1] != 2 or (n is not None and a.shape[0] != n):
        want = "(n, 2)" if n is None else f"({n}, 2)"
        raise ValueError(f"{name}: shape {a.shape}; allowed: {want}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name}: contains NaN or inf; allowed: finite values")
    return a


def _as_positive(name: str, value: ArrayLike, n: int, unit: str) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name}: not numeric ({err})") from None
    if a.ndim == 0:
        a = np.full(n, float(a))
    elif a.shape != (n,):
        raise ValueError(f"{name}: shape {a.shape}; allowed: a scalar or ({n},)")
    if not (np.isfinite(a).all() and (a > 0.0).all()):
        bad = a[~(np.isfinite(a) & (a > 0.0))]
        raise ValueError(f"{name}: got {bad[:5].tolist()}; allowed: finite values > 0 {unit}")
    return a


def _as_mask(name: str, value: ArrayLike | None, n: int) -> np.ndarray | None:
    if value is None:
        return None
    a = np.asarray(value)
    if a.shape != (n,) or a.dtype != bool:
        raise ValueError(f"{name}: shape {a.shape}, dtype {a.dtype}; allowed: ({n},) bool")
    return a


def _complex(a: np.ndarray) -> np.ndarray:
    """(n, 2) float64 -> (n,) complex view (copies only if not contiguous)."""
    return np.ascontiguousarray(a, dtype=np.float64).view(np.complex128)[:, 0]


def _real(z: np.ndarray) -> np.ndarray:
    """(n,) complex -> (n, 2) float64 view."""
    return np.ascontiguousarray(z).view(np.float64).reshape(len(z), 2)


def _agent_lines(
    pos: np.ndarray,
    vel: np.ndarray,
    radius: np.ndarray,
    params: ORCAParams,
    dt: float,
    observable: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """ORCA lines of every agent for its neighbours: P, D (n, k) complex, whether each
    slot holds a line (else padding), and the neighbour of each slot.

    The solver's result does not depend on the order of the agent lines, so the
    neighbours are the right set but not sorted by distance.
    """
    n = len(pos)
    k = min(params.max_neighbors, n - 1)
    if k <= 0:
        e = np.empty((n, 0), complex)
        return e, e, np.empty((n, 0), bool), np.empty((n, 0), np.intp)
    ir = radius * 1j
    if k == n - 1:
        # Everybody is a candidate neighbour: no selection, just all the others.
        nbr = _others(n)
        p = pos.take(nbr) - pos[:, None]  # positions of the neighbours relative to i
        dist_sq = np.abs(p)
        dist_sq *= dist_sq
        if observable is not None:
            dist_sq[~observable[nbr]] = np.inf
    else:
        rel = pos[None, :] - pos[:, None]  # rel[i, j]: position of j relative to i
        rel.flat[:: n + 1] = 1e7  # an agent is no neighbour of itself
        d2 = np.abs(rel)
        d2 *= d2
        if observable is not None:
            d2[:, ~observable] = np.inf
        nbr = np.argpartition(d2, k - 1, axis=1)[:, :k]
        flat = nbr + (np.arange(n) * n)[:, None]
        dist_sq, p = d2.take(flat), rel.take(flat)
    v = vel[:, None] - vel.take(nbr)
    icr = ir[:, None] + ir.take(nbr)
    cr = icr.imag  # combined radius
    valid = dist_sq < params.neighbor_dist**2
    cr_sq = cr * cr
    collide = dist_sq <= cr_sq
    any_collide = collide.any()
    # The truncated velocity obstacle's cut-off circle, or, when already overlapping,
    # the circle of one time step (push apart within the step).
    inv_t = (
        np.where(collide, 1.0 / dt, 1.0 / params.time_horizon)
        if any_collide
        else (1.0 / params.time_horizon)
    )
    w = v - p * inv_t
    w_len = np.abs(w)
    wp = w.conj() * p  # dot(w, p) - i det(p, w)
    # RVO2's test dot < 0 and dot^2 > r^2 |w|^2, written as dot < -r |w|.
    on_circle = wp.real < -(cr * w_len)
    if any_collide:
        on_circle |= collide
    if not w_len.all():
        # Coincident agents with equal velocities have no direction to separate along;
        # choose opposite ones for the two so the pair still splits reciprocally.
        # Only w's direction is chosen: w itself stays 0, so the push keeps its length.
        tie = w_len == 0.0
        split = np.where(np.arange(n)[:, None] < nbr, 1.0, -1.0) + 0j
        unit_w = np.where(tie, split, w / np.where(tie, 1.0, w_len))
    else:
        unit_w = w / w_len
    # Otherwise project on the nearer leg of the cone: the left one if det(p, w) > 0.
    # Its direction is p rotated by the cone's half-angle: (+-leg + i r) p / |p|^2.
    leg = np.copysign(np.sqrt(np.maximum(dist_sq - cr_sq, 0.0)), wp.imag)
    leg_dir = (icr - leg) / p.conj()
    D = np.where(on_circle, -1j * unit_w, leg_dir)
    # RVO2's point v + u/2: on the circle u = (r / t - |w|) w^ = (r / t) w^ - w; on a leg
    # u = (v_rel . d) d - v_rel, and v - v_rel / 2 (the pair's mean velocity) lies on the
    # same line, so it gives the same half-plane.
    P = np.where(on_circle, w - (cr * inv_t) * unit_w, v)
    P *= -0.5
    P += vel[:, None]
    if not valid.all():
        pad_p, pad_d = pad_lines(P.shape[1])
        missing = ~valid
        np.copyto(D, pad_d, where=missing)
        np.copyto(P, pad_p, where=missing)
    return P, D, valid, nbr


@lru_cache(maxsize=32)
def _others(n: int) -> np.ndarray:
    """(n, n-1): row i lists every agent but i."""
    everyone = np.arange(n)
    a = np.broadcast_to(everyone, (n, n))[~np.eye(n, dtype=bool)].reshape(n, n - 1)
    a.setflags(write=False)
    return a


def _prepare_obstacles(obstacles: Any) -> ObstacleSet | None:
    if obstacles is None:
        return None
    if isinstance(obstacles, ObstacleSet):
        return obstacles if obstacles.num_edges else None
    obs = process_obstacles(obstacles)
    return obs if obs.num_edges else None


def orca_velocities(
    pos: ArrayLike,
    vel: ArrayLike,
    radius: ArrayLike,
    pref_vel: ArrayLike,
    max_speed: ArrayLike,
    dt: float,
    params: ORCAParams | None = None,
    obstacles: ObstacleSet | Sequence[ArrayLike] | None = None,
    active: ArrayLike | None = None,
    observable: ArrayLike | None = None,
) -> tuple[np.ndarray, ORCAInfo]:
    """One ORCA step for all agents: their new velocities (n, 2) in m/s.

    pos, vel, pref_vel: (n, 2) positions (m), current and preferred velocities (m/s);
    radius, max_speed: scalars or (n,) in m and m/s, > 0; dt: time step (s), used for
    agents already overlapping; params: :class:`ORCAParams` (RVO2's defaults if None);
    obstacles: an :class:`ObstacleSet` from :func:`process_obstacles`, or polygons
    (processed on each call: pass an ObstacleSet when stepping repeatedly).
    active: (n,) bool, agents that take part; the others are nobody's neighbour and
    get velocity 0. observable: (n,) bool, agents the others see as neighbours (an
    unobservable agent still avoids the others); default all.

    Agents are updated together from the current velocities, as RVO2's ``doStep``.
    Raises ValueError on bad shapes, NaN/inf, or non-positive radius/max_speed/dt.
    """
    params = _DEFAULT_PARAMS if params is None else params
    p = _as_points("pos", pos, None)
    n = p.shape[0]
    v = _as_points("vel", vel, n)
    pref = _as_points("pref_vel", pref_vel, n)
    r = _as_positive("radius", radius, n, "m")
    vmax = _as_positive("max_speed", max_speed, n, "m/s")
    if not (isinstance(dt, (int, float)) and is_finite_number(dt) and dt > 0):
        raise ValueError(f"dt: got {dt!r}; allowed: a finite number > 0 s")
    act = _as_mask("active", active, n)
    seen = _as_mask("observable", observable, n)
    obs = _prepare_obstacles(obstacles)
    if params.safety_margin:
        r = r + params.safety_margin
    if act is None or act.all():
        new, info = _step(_complex(p), _complex(v), _complex(pref), r, vmax, dt, params, obs, seen)
        return _real(new), info
    idx = np.flatnonzero(act)
    out = np.zeros((n, 2))
    fallback = np.zeros(n, bool)
    reference = np.zeros(n, bool)
    nbr = np.full((n, 0), -1, np.intp)
    valid = np.zeros((n, 0), bool)
    n_obst = 0
    if idx.size:
        new, si = _step(
            _complex(p[idx]),
            _complex(v[idx]),
            _complex(pref[idx]),
            r[idx],
            vmax[idx],
            dt,
            params,
            obs,
            None if seen is None else seen[idx],
        )
        out[idx] = _real(new)
        fallback[idx] = si.fallback
        reference[idx] = si.reference
        n_obst = si._n_obst
        nbr = np.full((n, si._nbr.shape[1]), -1, np.intp)
        nbr[idx] = idx[si._nbr]
        valid = np.zeros((n, si._valid.shape[1]), bool)
        valid[idx] = si._valid
    return out, ORCAInfo(fallback, reference, nbr, valid, n_obst)


def _step(
    pc: np.ndarray,
    vc: np.ndarray,
    oc: np.ndarray,
    r: np.ndarray,
    vmax: np.ndarray,
    dt: float,
    params: ORCAParams,
    obs: ObstacleSet | None,
    seen: np.ndarray | None,
) -> tuple[np.ndarray, ORCAInfo]:
    """One step on validated inputs: positions, velocities, preferred velocities (n,)
    complex; radii (safety margin included) and max speeds (n,). New velocities (n,)
    complex."""
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        P, D, valid, nbr = _agent_lines(pc, vc, r, params, dt, seen)
        n_obst = 0
        if obs is not None:
            Po, Do, vo = obstacle_lines(obs, pc, vc, r, vmax, params.time_horizon_obst)
            n_obst = Po.shape[1]
            if n_obst:
                P = np.concatenate([Po, P], axis=1)
                D = np.concatenate([Do, D], axis=1)
                valid = np.concatenate([vo, valid], axis=1)
        new, fallback, exact = solve(P, D, n_obst, oc, vmax)
    reference = np.zeros(len(pc), dtype=bool) if exact is None else ~exact
    if exact is not None:
        for a in np.flatnonzero(~exact):
            keep = valid[a]
            lines = [
                (z.real, z.imag, d.real, d.imag)
                for z, d in zip(P[a, keep], D[a, keep], strict=True)
            ]
            (x, y), _ = solve_reference(
                lines, int(keep[:n_obst].sum()), (oc[a].real, oc[a].imag), float(vmax[a])
            )
            new[a] = complex(x, y)
    return new, ORCAInfo(fallback, reference, nbr, valid, n_obst)


def rvo2_velocities(
    pos: ArrayLike,
    vel: ArrayLike,
    radius: ArrayLike,
    pref_vel: ArrayLike,
    max_speed: ArrayLike,
    dt: float,
    params: ORCAParams | None = None,
    obstacles: ObstacleSet | Sequence[ArrayLike] | None = None,
) -> np.ndarray:
    """The same step as :func:`orca_velocities`, computed by the RVO2 binding ``pyrvo``
    (float32), for comparison: new velocities (n, 2) in m/s.

    Builds a fresh simulator from the arrays (pyrvo simulators cannot be copied).
    """
    sim = _rvo2_simulator(pos, vel, radius, pref_vel, max_speed, dt, params, obstacles)
    sim.do_step()
    n = len(np.asarray(pos))
    return np.array([sim.get_agent_velocity(i).to_tuple() for i in range(n)], dtype=np.float64)


def _import_pyrvo() -> Any:
    try:
        import pyrvo
    except ImportError as err:
        raise ImportError(
            f"the 'rvo2' ORCA backend needs the RVO2 binding pyrvo: {PYRVO_HINT} "
            "(its declared dependencies are not needed)"
        ) from err
    return pyrvo


def _rvo2_simulator(pos, vel, radius, pref_vel, max_speed, dt, params, obstacles) -> Any:
    pyrvo = _import_pyrvo()
    params = _DEFAULT_PARAMS if params is None else params
    p = _as_points("pos", pos, None)
    n = p.shape[0]
    v = _as_points("vel", vel, n)
    pref = _as_points("pref_vel", pref_vel, n)
    r = _as_positive("radius", radius, n, "m") + params.safety_margin
    vmax = _as_positive("max_speed", max_speed, n, "m/s")
    nd, mn = float(params.neighbor_dist), int(params.max_neighbors)
    th, tho = float(params.time_horizon), float(params.time_horizon_obst)
    sim = pyrvo.RVOSimulator(float(dt), nd, mn, th, tho, 0.3, 1.0)
    for i in range(n):
        sim.add_agent(
            (p[i, 0], p[i, 1]), nd, mn, th, tho, float(r[i]), float(vmax[i]), (v[i, 0], v[i, 1])
        )
        sim.set_agent_pref_velocity(i, (pref[i, 0], pref[i, 1]))
    if obstacles is not None:
        polys = obstacles.polygons if isinstance(obstacles, ObstacleSet) else obstacles
        for poly in polys:
            sim.add_obstacle([(float(x), float(y)) for x, y in np.asarray(poly, np.float64)])
        sim.process_obstacles()
    return sim


class ORCASimulator:
    """Agents moved by ORCA step after step, as an RVO2 simulator.

    positions: (n, 2) m; radius, max_speed: scalars or (n,) in m and m/s; dt: step (s);
    velocities: initial (n, 2) m/s (default 0). Set the preferred velocities (n, 2) in
    m/s with :meth:`set_pref_velocities` before each :meth:`step`; read ``pos`` (m) and
    ``vel`` (m/s), (n, 2) arrays.
    """

    def __init__(
        self,
        positions: ArrayLike,
        radius: ArrayLike,
        max_speed: ArrayLike,
        dt: float,
        params: ORCAParams | None = None,
        obstacles: ObstacleSet | Sequence[ArrayLike] | None = None,
        velocities: ArrayLike | None = None,
    ) -> None:
        pos = _as_points("positions", positions, None)
        n = pos.shape[0]
        vel = np.zeros((n, 2)) if velocities is None else _as_points("velocities", velocities, n)
        self.params = _DEFAULT_PARAMS if params is None else params
        self.radius = _as_positive("radius", radius, n, "m")
        self.max_speed = _as_positive("max_speed", max_speed, n, "m/s")
        if not (isinstance(dt, (int, float)) and is_finite_number(dt) and dt > 0):
            raise ValueError(f"dt: got {dt!r}; allowed: a finite number > 0 s")
        self.dt = float(dt)
        self.obstacles = _prepare_obstacles(obstacles)
        self._r = self.radius + self.params.safety_margin
        self._pos = _complex(pos).copy()
        self._vel = _complex(vel).copy()
        self._pref = np.zeros(n, complex)
        self.time = 0.0
        self.last_info: ORCAInfo | None = None

    @property
    def pos(self) -> np.ndarray:
        """Positions (n, 2) in m (a read-only view)."""
        out = _real(self._pos)
        out.flags.writeable = False
        return out

    @property
    def vel(self) -> np.ndarray:
        """Velocities (n, 2) in m/s (a read-only view)."""
        out = _real(self._vel)
        out.flags.writeable = False
        return out

    def set_pref_velocities(self, pref_vel: ArrayLike) -> None:
        """Preferred velocities (n, 2) in m/s for the next step."""
        self._pref = _complex(_as_points("pref_vel", pref_vel, len(self._pos))).copy()

    def step(self) -> ORCAInfo:
        """New velocities for all agents, then move them for ``dt``."""
        self._vel, self.last_info = _step(
            self._pos,
            self._vel,
            self._pref,
            self._r,
            self.max_speed,
            self.dt,
            self.params,
            self.obstacles,
            None,
        )
        self._pos = self._pos + self._vel * self.dt
        self.time += self.dt
        return self.last_info


class ORCACrowd:
    """The :class:`crowdnav_gym.crowd.Crowd` of ORCA agents.

    Each step, the listed agents choose ORCA velocities among all active agents of the
    world: preferred velocity straight to the goal (``world.preferred_velocities``),
    max speed ``v_pref``, current velocities ``world.vel``. Agent 0 (the robot) is seen
    as a neighbour only if ``world.config.robot_visible``; inactive agents are ignored.

    params: :class:`ORCAParams`; default RVO2's with a safety margin of
    ``CROWD_SAFETY_MARGIN`` (1 cm). perturb: std (m/s) of Gaussian noise added to the
    preferred velocities each step, drawn from the generator given to :meth:`reset`
    (seeded, deterministic), so exactly symmetric starts do not deadlock for good;
    default 0. The jam of an exactly symmetric circle of 10 is robust: it takes about
    0.3 m/s to free it, where 5 cm of noise on the starts (``scenario_noise``) keeps it
    from forming at all.
    obstacles: static polygons (m), see :func:`process_obstacles`. backend: ``"numpy"``
    (this module) or ``"rvo2"`` (the RVO2 binding pyrvo, rebuilt each step).
    """

    def __init__(
        self,
        params: ORCAParams | None = None,
        perturb: float = 0.0,
        backend: str = "numpy",
        obstacles: ObstacleSet | Sequence[ArrayLike] | None = None,
    ) -> None:
        self.params = ORCAParams(safety_margin=CROWD_SAFETY_MARGIN) if params is None else params
        if not (
            isinstance(perturb, (int, float)) and is_finite_number(perturb) and 0 <= perturb <= 10
        ):
            raise ValueError(f"ORCACrowd perturb: got {perturb!r}; allowed: [0, 10] m/s")
        if backend not in ("numpy", "rvo2"):
            raise ValueError(f"ORCACrowd backend: got {backend!r}; allowed: 'numpy' | 'rvo2'")
        if backend == "rvo2":
            _import_pyrvo()
        self.perturb = float(perturb)
        self.backend = backend
        self.obstacles = _prepare_obstacles(obstacles)
        self._rng = np.random.default_rng(0)
        # Each world's generator, so that one crowd object shared by several envs (one
        # crowd= for a vector of them) draws each env's noise from that env's seed.
        self._rngs: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    def __getstate__(self) -> dict[str, Any]:
        # A WeakKeyDictionary cannot be pickled; its live (world, generator) pairs can.
        # Pickled with the env that holds them, they are that env's world and its own
        # np_random (pickle keeps the shared objects shared), so the unpickled env draws
        # the same noise as the original would.
        state = self.__dict__.copy()
        state["_rngs"] = list(self._rngs.items())
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        pairs = state.pop("_rngs", [])
        self.__dict__.update(state)
        self._rngs = weakref.WeakKeyDictionary(pairs)

    def reset(self, world: Any, rng: np.random.Generator) -> None:
        self._rngs[world] = rng

    def velocities(self, world: Any, agents: np.ndarray) -> np.ndarray:
        agents = np.asarray(agents, dtype=np.intp)
        out = np.zeros((len(agents), 2))
        if agents.size == 0:
            return out
        members = np.flatnonzero(world.active)
        movers = np.isin(agents, members)
        pref = world.preferred_velocities(members)
        if self.perturb > 0.0:
            rng = self._rngs.get(world, self._rng)
            pref = pref + rng.normal(0.0, self.perturb, size=pref.shape)
        hide = not world.config.robot_visible
        where = np.searchsorted(members, agents[movers])
        if self.backend == "numpy":
            observable = (members != 0) if hide else None
            new, _ = orca_velocities(
                world.pos[members],
                world.vel[members],
                world.radius[members],
                pref,
                world.v_pref[members],
                world.dt,
                self.params,
                self.obstacles,
                observable=observable,
            )
        else:
            new = self._rvo2(world, members, pref, hide)
        out[movers] = new[where]
        return out

    def _rvo2(self, world: Any, members: np.ndarray, pref: np.ndarray, hide: bool) -> np.ndarray:
        def run(sel: np.ndarray) -> np.ndarray:
            m = members[sel]
            return rvo2_velocities(
                world.pos[m],
                world.vel[m],
                world.radius[m],
                pref[sel],
                world.v_pref[m],
                world.dt,
                self.params,
                self.obstacles,
            )

        if not (hide and members.size and members[0] == 0):
            return run(np.ones(len(members), bool))
        # The others must not see the robot; the robot itself still sees them.
        new = np.zeros((len(members), 2))
        others = members != 0
        if others.any():
            new[others] = run(others)
        new[0] = run(np.ones(len(members), bool))[0]
        return new


def deadlocked_agents(
    positions: ArrayLike,
    goals: ArrayLike,
    dt: float,
    window: float = 5.0,
    tol: float = 0.05,
    goal_tol: float = 0.2,
) -> np.ndarray:
    """Agents stuck at the end of a trajectory: (n,) bool.

    positions: (T+1, n, 2) m; goals: (n, 2) m; dt: step (s). An agent is stuck when it
    ends farther than ``goal_tol`` (m) from its goal and has moved less than ``tol`` (m)
    in net over the last ``window`` seconds (so a short trajectory is never judged).
    """
    x = np.asarray(positions, dtype=np.float64)
    g = np.asarray(goals, dtype=np.float64)
    if x.ndim != 3 or x.shape[2] != 2 or g.shape != x.shape[1:]:
        raise ValueError(f"positions {x.shape} / goals {g.shape}; allowed: (T+1, n, 2) / (n, 2)")
    steps = int(round(window / dt))
    if steps < 1 or x.shape[0] <= steps:
        return np.zeros(x.shape[1], dtype=bool)
    away = np.hypot(*(x[-1] - g).T) > goal_tol
    moved = np.hypot(*(x[-1] - x[-1 - steps]).T)
    return away & (moved < tol)


def is_deadlocked(
    positions: ArrayLike,
    goals: ArrayLike,
    dt: float,
    window: float = 5.0,
    tol: float = 0.05,
    goal_tol: float = 0.2,
) -> bool:
    """Whether any agent is stuck at the end of the trajectory (:func:`deadlocked_agents`)."""
    return bool(deadlocked_agents(positions, goals, dt, window, tol, goal_tol).any())
