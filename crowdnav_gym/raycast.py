"""Vectorised geometry against static obstacle edges: distances, visibility, ray casts.

Edges are (E, 4) rows ``[x1, y1, x2, y2]`` in m (:func:`crowdnav_gym.maps.edges`). Every
function works on whole batches with numpy broadcasting: a lidar-like scan of K rays
against E edges is one (K, E) computation, about ten times faster than K pymunk
segment queries (pymunk 7.x), and the same code casts the few rays of the candidate
actions.

The feasible directions of agent 0 are :func:`disc_free_range` over ``num_rays``
headings: how far its disc (not just its centre) can travel along each heading before
touching a wall, capped at the planning horizon.
"""

from __future__ import annotations

from types import ModuleType

import numpy as np

_vehicle_kernel: ModuleType | None  # None where it is not built (or set so by tests)
try:  # the compiled paths_clear (setup.py); without it the numpy path, same results
    from crowdnav_gym import _vehicle_kernel
except ImportError:  # pragma: no cover - depends on the install
    _vehicle_kernel = None

_EPS = 1e-12


def point_edge_distance(points: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(M, E) distance (m) from each point (M, 2) to each edge segment (E, 4)."""
    p = np.asarray(points, dtype=np.float64)
    px, py = p[:, 0, None], p[:, 1, None]
    ax, ay = edges[:, 0], edges[:, 1]
    ex, ey = edges[:, 2] - ax, edges[:, 3] - ay
    t = ((px - ax) * ex + (py - ay) * ey) / np.maximum(ex * ex + ey * ey, _EPS)
    t = t.clip(0.0, 1.0)
    return np.hypot(ax + ex * t - px, ay + ey * t - py)


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


def segment_edge_distance(a: np.ndarray, b: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(M, E) least distance (m) between each segment a[m] -> b[m] ((M, 2) each) and
    each edge (E, 4): 0 where they cross, else the least of the four endpoint-to-segment
    distances."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    m = len(a)
    if len(edges) == 0:
        return np.full((m, 0), np.inf)
    c, d = edges[:, 0:2], edges[:, 2:4]
    d1 = point_edge_distance(a, edges)
    d2 = point_edge_distance(b, edges)
    seg = np.concatenate([a, b], axis=1)  # the moving segments, as edges
    d3 = point_edge_distance(c, seg).T
    d4 = point_edge_distance(d, seg).T
    dist = np.minimum(np.minimum(d1, d2), np.minimum(d3, d4))
    # Proper crossing: each segment's endpoints lie strictly on both sides of the other.
    abx, aby = (b - a)[:, None, 0], (b - a)[:, None, 1]
    cdx, cdy = (d - c)[None, :, 0], (d - c)[None, :, 1]
    o1 = _cross(abx, aby, c[None, :, 0] - a[:, None, 0], c[None, :, 1] - a[:, None, 1])
    o2 = _cross(abx, aby, d[None, :, 0] - a[:, None, 0], d[None, :, 1] - a[:, None, 1])
    o3 = _cross(cdx, cdy, a[:, None, 0] - c[None, :, 0], a[:, None, 1] - c[None, :, 1])
    o4 = _cross(cdx, cdy, b[:, None, 0] - c[None, :, 0], b[:, None, 1] - c[None, :, 1])
    crossing = (o1 * o2 < 0.0) & (o3 * o4 < 0.0)
    return np.where(crossing, 0.0, dist)


def visible(
    a: np.ndarray, b: np.ndarray, edges: np.ndarray, clearance: float | np.ndarray
) -> np.ndarray:
    """(M,) bool: a disc of radius ``clearance`` (m, scalar or (M,)) can slide from a[m]
    to b[m] without touching any edge."""
    if len(edges) == 0:
        return np.ones(len(a), dtype=bool)
    return segment_edge_distance(a, b, edges).min(axis=1) >= np.asarray(clearance)


def paths_clear(paths: np.ndarray, radius: float, edges: np.ndarray) -> np.ndarray:
    """(A,) bool: no point of path ``paths[a]`` ((A, S, 2), m) brings a disc of
    ``radius`` (m) to touch an edge (E, 4): every point farther than ``radius`` from
    every edge. Paths sampled at the physics substeps are judged as pymunk judges the
    body, which overlaps a wall only at a substep. The compiled kernel
    (``crowdnav_gym/_vehicle_kernel.c``) gives the same answers where it is built."""
    a, s = paths.shape[:2]
    points = paths.reshape(-1, 2)
    if a == 0:
        return np.ones(0, dtype=bool)
    if s == 0 or not np.isfinite(points).all():
        # A NaN would pass every bounding box test below and so every row as clear.
        raise ValueError(
            f"paths_clear: paths of shape {paths.shape}"
            f"{'' if s == 0 else ' with NaN or inf'}; allowed: finite (A, S >= 1, 2) m"
        )
    # Only edges meeting the paths' bounding box (grown by the radius) can be touched:
    # usually few or none, which saves the (A * S, E) distances.
    # Column by column: numpy's min over axis 0 of an (N, 2) array is some 15x slower.
    xs, ys = points[:, 0], points[:, 1]
    lo = (xs.min() - radius, ys.min() - radius)
    hi = (xs.max() + radius, ys.max() + radius)
    near = (
        (np.minimum(edges[:, 0], edges[:, 2]) <= hi[0])
        & (np.maximum(edges[:, 0], edges[:, 2]) >= lo[0])
        & (np.minimum(edges[:, 1], edges[:, 3]) <= hi[1])
        & (np.maximum(edges[:, 1], edges[:, 3]) >= lo[1])
    )
    if not near.any():
        return np.ones(a, dtype=bool)
    if _vehicle_kernel is not None:
        out = bytearray(a)
        pts = np.ascontiguousarray(points, dtype=np.float64)
        close = np.ascontiguousarray(edges[near], dtype=np.float64)
        _vehicle_kernel.clear(pts, close, out, (a, s, len(close)), float(radius))
        return np.frombuffer(bytes(out), dtype=np.uint8).astype(bool)
    gap = point_edge_distance(points, edges[near]).min(axis=1)
    return (gap.reshape(a, s) > radius).all(axis=1)


def disc_free_range(
    origins: np.ndarray,
    radius: float | np.ndarray,
    angles: np.ndarray,
    edges: np.ndarray,
    max_range: float,
) -> np.ndarray:
    """(M, K) distance (m) a disc of ``radius`` (m, scalar or (M,)) centred at each
    origin (M, 2) can move along each heading ``angles`` (rad, (K,) or (M, K)) before
    touching an edge, capped at ``max_range``; 0 for a disc already touching one.

    The disc touches edge AB when its centre comes within ``radius`` of it: the first
    contact is with one of the two faces offset by ``radius`` (within the edge's extent)
    or with one of the circles of ``radius`` around A and B (the rounded ends).
    """
    p = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
    m = len(p)
    ang = np.broadcast_to(np.asarray(angles, dtype=np.float64), (m, np.shape(angles)[-1]))
    k = ang.shape[1]
    if len(edges) == 0:
        return np.full((m, k), float(max_range))
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (m,))[:, None, None]
    dx, dy = np.cos(ang)[..., None], np.sin(ang)[..., None]  # (M, K, 1)
    px, py = p[:, 0, None, None], p[:, 1, None, None]  # (M, 1, 1)
    ax, ay, bx, by = (edges[None, None, :, i] for i in range(4))  # (1, 1, E)
    ux, uy = bx - ax, by - ay
    length = np.maximum(np.hypot(ux, uy), _EPS)
    ux, uy = ux / length, uy / length
    nx, ny = -uy, ux
    inf = np.inf
    # Faces: the signed distance s0 to the edge's line shrinks at rate -(d . n).
    s0 = (px - ax) * nx + (py - ay) * ny
    rate = dx * nx + dy * ny
    with np.errstate(divide="ignore", invalid="ignore"):
        t_pos = np.where((s0 > r) & (rate < -_EPS), (s0 - r) / -rate, inf)
        t_neg = np.where((s0 < -r) & (rate > _EPS), (-r - s0) / rate, inf)
    t_face = np.minimum(t_pos, t_neg)
    t_at = np.where(np.isfinite(t_face), t_face, 0.0)  # inf * 0 would make NaN
    along = (px + dx * t_at - ax) * ux + (py + dy * t_at - ay) * uy
    t_face = np.where((along >= 0.0) & (along <= length), t_face, inf)
    # Rounded ends: first root of |p + t d - C|^2 = r^2 in front of the disc.
    best = t_face
    for cx, cy in ((ax, ay), (bx, by)):
        ox, oy = px - cx, py - cy
        bq = ox * dx + oy * dy
        cq = ox * ox + oy * oy - r * r
        disc = bq * bq - cq
        root = -bq - np.sqrt(np.maximum(disc, 0.0))
        best = np.minimum(best, np.where((disc >= 0.0) & (root >= 0.0), root, inf))
    out = np.minimum(best.min(axis=2), max_range)
    # Already touching a wall: no direction is free.
    touching = point_edge_distance(p, edges).min(axis=1) <= r[:, 0, 0]
    out[touching] = 0.0
    return out
