"""The 2-D linear programs of ORCA: one velocity per agent, from its half-planes.

Each agent has a set of ORCA lines (half-planes in velocity space, m/s). A line is a
point ``p`` and a unit direction ``d``; the allowed side is on the left of ``d``, so a
velocity ``v`` violates the line by ``det(d, p - v)`` when that is positive. The new
velocity is the one closest to the preferred velocity inside every half-plane and the
max-speed disc. When the half-planes leave nothing (crowded agents), the fallback
("linearProgram3" in RVO2) minimises the largest violation of the agent lines while
keeping the obstacle lines hard.

RVO2 solves these programs incrementally, line by line, agent by agent. Here every
agent is solved at once: the optimum of a 2-D program lies on one of a few candidate
points (the unconstrained optimum, a projection on one line, a line/disc crossing, a
line/line crossing), so all candidates of all agents are built with array operations
and the best feasible one is kept; likewise the fallback's optimum is one of the
vertices where three of {agent lines at equal violation, obstacle lines, the disc}
meet. These are the optima the incremental method reaches, up to rounding; where
RVO2's order of processing matters (obstacle lines that alone leave nothing: RVO2 then
keeps the optimum of the lines before the first failing one), that order is
reproduced from the candidates.

Vectors are complex numbers (x + iy): det(a, b) = Im(conj(a) b), dot(a, b) =
Re(conj(a) b). Missing lines are padding (:func:`pad_lines`): far away on their
forbidden side, so they never constrain and never produce a valid candidate.

:func:`solve_reference` is a line-by-line port of the incremental method (RVO2's
linearProgram1-3 as the paper describes them), used for the rare agents the vectorised
solver cannot settle and as a test oracle.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

#: RVO2's tolerance for nearly parallel lines and "already covered" tests.
RVO_EPSILON = 1e-5
#: Slack (m/s) allowed when checking a candidate against a line it was not built from;
#: float64 rounding on a candidate built from two lines is far below it.
_FEAS_TOL = 1e-9


@lru_cache(maxsize=64)
def _pairs(m: int) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.triu_indices(m, 1)
    return a, b


@lru_cache(maxsize=64)
def _triples(m: int) -> tuple[np.ndarray, np.ndarray]:
    """For each triple a < b < c of m lines: the indices of the pairs (a, b) and (a, c)."""
    a, b = _pairs(m)
    pair_index = np.full((m, m), -1, dtype=np.intp)
    pair_index[a, b] = np.arange(len(a))
    t = np.array(
        [(i, j, k) for i in range(m) for j in range(i + 1, m) for k in range(j + 1, m)],
        dtype=np.intp,
    ).reshape(-1, 3)
    return pair_index[t[:, 0], t[:, 1]], pair_index[t[:, 0], t[:, 2]]


@lru_cache(maxsize=64)
def _lp2_birth(m: int) -> np.ndarray:
    """For each LP2 candidate: how many leading lines it needs to exist (see lp2)."""
    a, b = _pairs(m)
    k = np.arange(1, m + 1)
    return np.concatenate([[0], k, k, k, b + 1])


@lru_cache(maxsize=256)
def _arange(n: int) -> np.ndarray:
    a = np.arange(n)
    a.setflags(write=False)
    return a


@lru_cache(maxsize=64)
def pad_lines(m: int) -> tuple[np.ndarray, np.ndarray]:
    """Padding lines for m slots: (P, D) (m,) complex.

    Each slot gets its own direction and a point 1e9 m/s away on its forbidden side, so
    a padding line is never violated and meets the disc and the other lines (padding
    or not) only far away: the candidates it produces are all discarded, without the
    NaNs that zero directions would bring.
    """
    D = np.exp(1j * (0.3 + 2.399963 * np.arange(m)))
    P = -1e9j * D
    D.setflags(write=False)
    P.setflags(write=False)
    return P, D


def _violations(D: np.ndarray, bound: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Violation of each line by each candidate: (..., m, C) for lines D, bound (..., m)
    and candidates c (..., C) complex. The violation of v is det(D, P - v) =
    bound - det(D, v), a matrix product with rows (D.y, -D.x) and columns (x, y)."""
    rows: np.ndarray = (-1j * D).view(np.float64).reshape(D.shape + (2,))
    cols = c.view(np.float64).reshape(c.shape + (2,))
    if rows.shape[-2] * c.shape[-1] * max(1, c.size // c.shape[-1]) <= 12_000:
        X = rows @ cols.swapaxes(-1, -2)
        X += bound[..., None]
        return X
    # Larger: add the bound inside the product (x, y, 1), cheaper than broadcasting.
    A = np.empty(D.shape + (3,))
    A[..., :2] = rows
    A[..., 2] = bound
    H = np.empty(c.shape[:-1] + (3, c.shape[-1]))
    H[..., :2, :] = cols.swapaxes(-1, -2)
    H[..., 2, :] = 1.0
    return A @ H


def _pair_crossings(D: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """Crossing of each pair of lines a < b, (bound_a D_b - bound_b D_a) / det(D_a, D_b)
    (inf or NaN for exactly parallel lines)."""
    a, b = _pairs(D.shape[-1])
    Da, Db = D.take(a, axis=-1), D.take(b, axis=-1)
    bc = bound.astype(np.complex128)
    return (bc.take(a, axis=-1) * Db - bc.take(b, axis=-1) * Da) / (Da.conj() * Db).imag


def _line_candidates(
    P: np.ndarray, D: np.ndarray, dp: np.ndarray, bound: np.ndarray, R2: np.ndarray
) -> list[np.ndarray]:
    """Crossings of each line with the disc (2 per line) and of each pair of lines.

    P, D: (..., m) complex lines; dp = dot(P, D) and bound = det(D, P); R2: (..., 1)
    squared radius (m²/s²). A crossing that does not exist comes out outside the disc
    (or inf/NaN for exactly parallel lines).
    """
    # Line/disc: the foot of the line P - dp D, plus or minus the half chord.
    foot = P - D * dp
    s = D * np.sqrt(np.maximum(R2 - bound * bound, 0.0))
    return [foot + s, foot - s, _pair_crossings(D, bound)]


def lp2(
    P: np.ndarray, D: np.ndarray, opt: np.ndarray, R: np.ndarray, n_obst: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
    """The velocity nearest ``opt`` within every line and the disc of radius ``R``.

    P, D: (n, m) complex lines (padding from :func:`pad_lines` allowed), the first
    ``n_obst`` from obstacles; opt: (n,) complex preferred velocities (m/s); R: (n,)
    max speeds (m/s).

    Returns ``(result, feasible, obstacles_feasible, bound)``: where the lines leave
    nothing, ``result`` is undefined -- except where the obstacle lines alone already
    leave nothing (``obstacles_feasible`` False; None when there is no such agent):
    there RVO2 keeps the optimum of the lines before the first one that makes the
    program infeasible, and so does ``result``. ``bound`` = det(D, P), for :func:`lp3`.
    """
    n, m = P.shape
    c0 = opt * np.minimum(1.0, R / np.abs(opt))
    if m == 0:
        return c0, np.ones(n, dtype=bool), None, np.empty((n, 0))
    # Shortcut: agents whose preferred velocity (capped) breaks no line keep it. In open
    # space most do, and the full set of candidates is then built for the others only.
    bound = (D.conj() * P).imag
    free = np.maximum.reduce(bound - (D.conj() * c0[:, None]).imag, axis=1) <= _FEAS_TOL
    n_free = int(free.sum())
    if n_free == n:
        return c0, free, None, bound
    if 2 * n_free < n:
        return _lp2_full(P, D, opt, R, n_obst)
    busy = np.flatnonzero(~free)
    res, feas, obst_ok, _ = _lp2_full(P[busy], D[busy], opt[busy], R[busy], n_obst)
    c0[busy] = res
    free[busy] = feas
    if obst_ok is not None:
        ok = np.ones(n, dtype=bool)
        ok[busy] = obst_ok
        obst_ok = ok
    return c0, free, obst_ok, bound


def _lp2_full(
    P: np.ndarray, D: np.ndarray, opt: np.ndarray, R: np.ndarray, n_obst: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
    """:func:`lp2` on every agent, without the shortcut."""
    n, m = P.shape
    c0 = opt * np.minimum(1.0, R / np.abs(opt))
    Dc = D.conj()
    DP = Dc * P
    dp, bound = DP.real, DP.imag
    # One line alone: from its foot (nearest the origin), the projection of opt and the
    # two crossings with the disc, all along the line.
    foot = P - D * dp
    T = np.empty((n, 3, m))
    T[:, 0] = (Dc * opt[:, None]).real
    np.sqrt(np.maximum((R * R)[:, None] - bound * bound, 0.0), out=T[:, 1])
    np.negative(T[:, 1], out=T[:, 2])
    along = foot[:, None, :] + D[:, None, :] * T
    cands = np.concatenate([c0[:, None], along.reshape(n, 3 * m), _pair_crossings(D, bound)], 1)
    X = _violations(D, bound, cands)  # (n, m, C)
    good = np.maximum.reduce(X, axis=1) <= _FEAS_TOL
    good &= np.abs(cands) <= (R * (1.0 + 1e-12) + 1e-15)[:, None]
    dist = np.abs(cands - opt[:, None])
    dist[~good] = np.inf
    best = dist.argmin(axis=1)
    rows = _arange(n)
    result = cands[rows, best]
    feasible = good[rows, best]
    obst_ok = None
    if n_obst and not feasible.all():
        obst_ok = np.ones(n, dtype=bool)
        bad = np.flatnonzero(~feasible)
        # A candidate built from the first k lines that violates none of them is a
        # feasible point of those k lines, so the first infeasible prefix is where no
        # candidate reaches.
        over = X[bad] > _FEAS_TOL
        first = np.where(over.any(axis=1), over.argmax(axis=1), m)
        birth = _lp2_birth(m)
        ins = np.abs(cands[bad]) <= (R[bad] * (1.0 + 1e-12) + 1e-15)[:, None]
        fail = np.where(ins & (birth <= first), first, -1).max(axis=1)
        hard = fail < n_obst
        if hard.any():
            sel = bad[hard]
            f = fail[hard, None]
            keep = ins[hard] & (birth <= f) & (first[hard] >= f)
            d = np.where(keep, np.abs(cands[sel] - opt[sel, None]), np.inf)
            result[sel] = cands[sel, d.argmin(axis=1)]
            obst_ok[sel] = False
    return result, feasible, obst_ok, bound


def lp3(
    D: np.ndarray, bound: np.ndarray, n_obst: int, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """RVO2's fallback for agents whose lines leave no velocity.

    D, bound: (n, m) line directions and bound = det(D, P), the first ``n_obst`` from
    obstacles; R: (n,) max speeds (m/s). The result minimises the largest violation of
    the agent lines within the disc, the obstacle lines kept hard (they must leave
    room).

    RVO2 reaches that point incrementally (a 3-D linear program in velocity and
    violation, one line at a time); its optimum is a vertex where three of {agent
    lines at equal violation, obstacle lines, the disc} meet, so here all such
    vertices are built at once and the best is kept. Where the optimum is not unique
    (two opposite agent lines bind alone) any optimal point may come out, as RVO2's
    own choice then hinges on rounding. Returns ``(result, ok)``; ``ok`` is False
    where no candidate passed (rounding trouble; use :func:`solve_reference`).
    """
    n, m = D.shape
    k = m - n_obst
    # Violation of agent line j at v: Re(conj(g_j) v) + b_j, with g_j = -i D_j.
    ga = -1j * D[:, n_obst:]
    b = bound[:, n_obst:]
    R2 = (R * R)[:, None]
    parts = [ga * -R[:, None]]  # one line alone: least violation on the disc
    if k >= 2:
        pa, pb = _pairs(k)
        h = ga.take(pa, axis=1) - ga.take(pb, axis=1)  # equal violation: Re(conj(h) v) = e
        e = b.take(pb, axis=1) - b.take(pa, axis=1)
        h2 = np.abs(h)
        h2 *= h2
        q = h / h2
        base = q * e
        side = (1j * q) * np.sqrt(np.maximum(R2 * h2 - e * e, 0.0))
        parts += [base + side, base - side]
        if k >= 3:
            t1, t2 = _triples(k)
            h1, h3 = h.take(t1, axis=1), h.take(t2, axis=1)
            ec = e.astype(np.complex128)
            cross = ec.take(t2, axis=1) * h1
            cross -= ec.take(t1, axis=1) * h3
            cross *= 1j
            cross /= (h1.conj() * h3).imag
            parts.append(cross)
        if n_obst:
            # On obstacle line o, where two agent lines are equally violated.
            Do, bo = D[:, :n_obst], bound[:, :n_obst]
            Po = 1j * Do * bo  # the foot of line o: det(D, P) = bo
            hc = h[:, None, :].conj()
            s = (e[:, None, :] - (hc * Po[:, :, None]).real) / (hc * Do[:, :, None]).real
            parts.append((Po[:, :, None] + s * Do[:, :, None]).reshape(n, -1))
    if n_obst:
        Do, bo = D[:, :n_obst], bound[:, :n_obst]
        parts += _line_candidates(1j * Do * bo, Do, np.zeros_like(bo), bo, R2)
    cands = np.concatenate(parts, axis=1)
    X = _violations(D, bound, cands)
    good = np.abs(cands) <= (R * (1.0 + 1e-12) + 1e-15)[:, None]
    if n_obst:
        good &= np.maximum.reduce(X[:, :n_obst], axis=1) <= _FEAS_TOL
    worst = np.maximum.reduce(X[:, n_obst:], axis=1)
    worst[~good] = np.inf
    best = worst.argmin(axis=1)
    rows = _arange(n)
    return cands[rows, best], good[rows, best]


def solve(
    P: np.ndarray, D: np.ndarray, n_obst: int, opt: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """New velocities (n,) complex for lines P, D (n, m), obstacle lines first.

    Returns ``(velocity, fallback, exact)``: fallback marks agents that needed the
    infeasible fallback; ``exact`` is None, or False for the rare agents this
    vectorised solver cannot settle (the caller re-solves them with
    :func:`solve_reference`). Call it
    under ``np.errstate(invalid="ignore", divide="ignore", over="ignore")``: parallel
    lines give inf/NaN candidates, which are discarded.
    """
    result, feasible, obst_ok, bound = lp2(P, D, opt, R, n_obst)
    fallback = ~feasible
    exact = None
    if fallback.any():
        sel = np.flatnonzero(fallback if obst_ok is None else fallback & obst_ok)
        if sel.size:
            r3, ok3 = lp3(D[sel], bound[sel], n_obst, R[sel])
            result[sel] = r3
            if not ok3.all():
                exact = np.ones(len(opt), dtype=bool)
                exact[sel[~ok3]] = False
    return result, fallback, exact


# --- line-by-line reference ---------------------------------------------------------


Line = tuple[float, float, float, float]  # point x, point y, direction x, direction y


def _det(ax: float, ay: float, bx: float, by: float) -> float:
    return ax * by - ay * bx


def _lp1(
    lines: list[Line],
    no: int,
    radius: float,
    opt: tuple[float, float],
    direction: bool,
) -> tuple[float, float] | None:
    px, py, dx, dy = lines[no]
    dot = px * dx + py * dy
    disc = dot * dot + radius * radius - (px * px + py * py)
    if disc < 0.0:
        return None  # the max-speed disc lies wholly outside this line
    sq = math.sqrt(disc)
    t_left, t_right = -dot - sq, -dot + sq
    for i in range(no):
        qx, qy, ex, ey = lines[i]
        den = _det(dx, dy, ex, ey)
        num = _det(ex, ey, px - qx, py - qy)
        if abs(den) <= RVO_EPSILON:
            if num < 0.0:
                return None  # parallel and on the wrong side
            continue
        t = num / den
        if den >= 0.0:
            t_right = min(t_right, t)
        else:
            t_left = max(t_left, t)
        if t_left > t_right:
            return None
    if direction:
        t = t_right if opt[0] * dx + opt[1] * dy > 0.0 else t_left
    else:
        t = dx * (opt[0] - px) + dy * (opt[1] - py)
        t = min(max(t, t_left), t_right)
    return px + t * dx, py + t * dy


def _lp2_ref(
    lines: list[Line],
    radius: float,
    opt: tuple[float, float],
    direction: bool,
    result: tuple[float, float],
) -> tuple[int, tuple[float, float]]:
    if direction:
        result = (opt[0] * radius, opt[1] * radius)
    elif opt[0] * opt[0] + opt[1] * opt[1] > radius * radius:
        norm = math.hypot(*opt)
        result = (opt[0] / norm * radius, opt[1] / norm * radius)
    else:
        result = opt
    for i, (px, py, dx, dy) in enumerate(lines):
        if _det(dx, dy, px - result[0], py - result[1]) > 0.0:
            new = _lp1(lines, i, radius, opt, direction)
            if new is None:
                return i, result
            result = new
    return len(lines), result


def _lp3_ref(
    lines: list[Line], n_obst: int, begin: int, radius: float, result: tuple[float, float]
) -> tuple[float, float]:
    distance = 0.0
    for i in range(begin, len(lines)):
        px, py, dx, dy = lines[i]
        if _det(dx, dy, px - result[0], py - result[1]) > distance:
            proj = list(lines[:n_obst])
            for j in range(n_obst, i):
                qx, qy, ex, ey = lines[j]
                det = _det(dx, dy, ex, ey)
                if abs(det) <= RVO_EPSILON:
                    if dx * ex + dy * ey > 0.0:
                        continue  # same direction: line j is no stricter than line i
                    lx, ly = 0.5 * (px + qx), 0.5 * (py + qy)
                else:
                    s = _det(ex, ey, px - qx, py - qy) / det
                    lx, ly = px + s * dx, py + s * dy
                bx, by = ex - dx, ey - dy
                norm = math.hypot(bx, by)
                proj.append((lx, ly, bx / norm, by / norm))
            fail, new = _lp2_ref(proj, radius, (-dy, dx), True, result)
            if fail >= len(proj):
                result = new
            # else rounding: keep the current result, as RVO2 does
            distance = _det(dx, dy, px - result[0], py - result[1])
    return result


def solve_reference(
    lines: list[Line], n_obst: int, opt: tuple[float, float], radius: float
) -> tuple[tuple[float, float], bool]:
    """Line-by-line port of RVO2's programs for one agent: ``(velocity, fallback)``.

    ``lines`` are the agent's ORCA lines in order, the first ``n_obst`` obstacle lines;
    ``opt`` the preferred velocity and ``radius`` the max speed (m/s).
    """
    fail, result = _lp2_ref(lines, radius, opt, False, (0.0, 0.0))
    if fail < len(lines):
        return _lp3_ref(lines, n_obst, fail, radius, result), True
    return result, False
