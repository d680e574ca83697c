"""Static obstacles for ORCA: polygons, their processing, and their ORCA lines.

An obstacle is a polygon given as its vertices in counter-clockwise order (m), as in
RVO2: agents stay outside it. A clockwise polygon is an enclosure agents stay inside;
two vertices make a line segment (a wall with two faces). Each vertex starts an edge to
the next vertex of its polygon.

:func:`process_obstacles` validates the polygons and prepares what ORCA needs per edge:
the unit direction, whether each vertex is convex, the neighbouring edges. Like RVO2's
``processObstacles`` it also builds a binary space partition over the edges, which
splits edges that cross a partition line; the split pieces and the order in which the
partition visits edges (the tie-break between edges at the same distance) both change
which ORCA lines an agent gets, so they are reproduced for faithfulness to RVO2.
One departure from RVO2: an agent exactly on a two-vertex wall's line, beyond its
ends, sees the wall (:func:`_reach`), where RVO2's sees no edge and walks through it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from crowdnav_gym.orca_lp import RVO_EPSILON, pad_lines


class _DerivedArrays:
    """What :class:`ObstacleSet` derives from its fields in ``__post_init__``, declared
    for type checkers: a plain base class, so not dataclass fields (``fields()``,
    ``repr`` and the constructor are ObstacleSet's own)."""

    _p1: np.ndarray  # (V,) complex: each edge's start vertex
    _p2: np.ndarray  # (V,) complex: its end vertex
    _table: np.ndarray  # (E, 3) complex: unit directions of the edge, next and previous
    _cvx: np.ndarray  # (E, 2) bool: convexity of the edge's two vertices
    _in_left: np.ndarray  # (N, N) bool: in_left[x, a], node x in a's left subtree
    _in_right: np.ndarray  # (N, N) bool: likewise, the right subtree
    _left_size: np.ndarray  # (N,) float: edges in each node's left subtree
    _right_size: np.ndarray  # (N,) float: and in its right subtree
    _edge_node: np.ndarray  # (E,) the node of each edge
    _wall: np.ndarray  # (E,) bool: the edge is a piece of a two-vertex wall


@dataclass(frozen=True, eq=False)
class ObstacleSet(_DerivedArrays):
    """Processed static obstacles (build with :func:`process_obstacles`).

    Vertex arrays (length V, split vertices included): ``point`` (V, 2) in m,
    ``next``/``prev`` the neighbouring vertices of the same polygon, ``convex`` (bool),
    ``unit_dir`` (V, 2) the unit direction of the edge from each vertex to the next.
    ``polygons`` keeps the input vertex lists (m). The partition tree is stored as
    arrays over nodes: the edge of each node and its left/right children (-1: none).
    """

    polygons: tuple[np.ndarray, ...]
    point: np.ndarray
    next: np.ndarray
    prev: np.ndarray
    convex: np.ndarray
    unit_dir: np.ndarray
    node_edge: np.ndarray
    node_left: np.ndarray
    node_right: np.ndarray
    node_size: np.ndarray  # edges in the subtree rooted at each node

    @property
    def num_edges(self) -> int:
        return int(len(self.point))

    def __post_init__(self) -> None:
        for name in ("point", "next", "prev", "convex", "unit_dir"):
            getattr(self, name).setflags(write=False)
        c = self.point[:, 0] + 1j * self.point[:, 1]
        u = self.unit_dir[:, 0] + 1j * self.unit_dir[:, 1]
        object.__setattr__(self, "_p1", c)
        object.__setattr__(self, "_p2", c[self.next])
        # Per edge e (from vertex e to next[e]): what its ORCA line needs, gathered at once.
        table = np.stack([u, u[self.next], u[self.prev]], axis=1)  # (E, 3)
        object.__setattr__(self, "_table", table)
        object.__setattr__(self, "_cvx", np.stack([self.convex, self.convex[self.next]], 1))
        # The partition's visiting order, in closed form: a node comes after the near
        # subtree of itself and, for each ancestor it lies on the far side of, after
        # that ancestor's near subtree and the ancestor itself.
        N = len(self.node_edge)
        sizes = np.append(self.node_size, 0)  # index -1: an empty subtree
        in_left = np.zeros((N, N), dtype=bool)  # in_left[x, a]: x in the left subtree of a
        in_right = np.zeros((N, N), dtype=bool)
        for a in range(N):
            for child, mat in ((self.node_left[a], in_left), (self.node_right[a], in_right)):
                stack = [int(child)] if child >= 0 else []
                while stack:
                    x = stack.pop()
                    mat[x, a] = True
                    stack += [int(c) for c in (self.node_left[x], self.node_right[x]) if c >= 0]
        object.__setattr__(self, "_in_left", in_left)
        object.__setattr__(self, "_in_right", in_right)
        object.__setattr__(self, "_left_size", sizes[self.node_left].astype(float))
        object.__setattr__(self, "_right_size", sizes[self.node_right].astype(float))
        object.__setattr__(self, "_edge_node", np.argsort(self.node_edge))
        # Split vertices join their polygon's ring of next pointers, not its input list.
        wall = np.zeros(len(self.point), dtype=bool)
        base = 0
        for poly in self.polygons:
            if len(poly) == 2:
                v = base
                while not wall[v]:
                    wall[v] = True
                    v = int(self.next[v])
            base += len(poly)
        wall.setflags(write=False)
        object.__setattr__(self, "_wall", wall)


def _left_of(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """det(a - c, b - a): positive when c is left of the directed line a -> b."""
    return (a[..., 0] - c[..., 0]) * (b[..., 1] - a[..., 1]) - (a[..., 1] - c[..., 1]) * (
        b[..., 0] - a[..., 0]
    )


def _as_polygon(k: int, vertices: ArrayLike) -> np.ndarray:
    try:
        v = np.array(vertices, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"obstacle {k}: vertices are not numeric ({err})") from None
    if v.ndim != 2 or v.shape[1] != 2:
        raise ValueError(f"obstacle {k}: vertices of shape {v.shape}; allowed: (m, 2), m >= 2")
    if len(v) < 2:
        raise ValueError(
            f"obstacle {k}: {len(v)} vertex; allowed: at least 2 (2 make a line segment)"
        )
    if not np.all(np.isfinite(v)):
        raise ValueError(f"obstacle {k}: vertices contain NaN or inf; allowed: finite m")
    nxt = np.roll(v, -1, axis=0)
    length = np.hypot(*(nxt - v).T)
    scale = max(1.0, float(np.abs(v).max()))
    bad = np.flatnonzero(length <= 1e-9 * scale)
    if bad.size:
        i = int(bad[0])
        hint = " (do not repeat the first vertex at the end)" if i == len(v) - 1 else ""
        raise ValueError(
            f"obstacle {k}: edge from vertex {i} to vertex {(i + 1) % len(v)} has zero length "
            f"(repeated vertex {v[i].tolist()}); allowed: distinct consecutive vertices{hint}"
        )
    return v


def process_obstacles(polygons: Sequence[ArrayLike]) -> ObstacleSet:
    """Validate polygons (each an (m, 2) array of vertices in m, m >= 2) and prepare them.

    Raises ``ValueError`` for fewer than 2 vertices, repeated consecutive vertices
    (zero-length edges), NaN or inf, or a wrong shape.
    """
    if isinstance(polygons, np.ndarray) and polygons.ndim == 2:
        polygons = [polygons]
    polys = tuple(_as_polygon(k, p) for k, p in enumerate(polygons))
    points: list[np.ndarray] = []
    nxt: list[int] = []
    prv: list[int] = []
    convex: list[bool] = []
    for v in polys:
        m, base = len(v), len(points)
        for i in range(m):
            points.append(v[i])
            nxt.append(base + (i + 1) % m)
            prv.append(base + (i - 1) % m)
            if m == 2:
                convex.append(True)
            else:
                convex.append(bool(_left_of(v[i - 1], v[i], v[(i + 1) % m]) >= 0.0))
    pts = [np.asarray(p, dtype=np.float64) for p in points]
    unit = [(pts[j] - p) / np.hypot(*(pts[j] - p)) for p, j in zip(pts, nxt, strict=True)]
    tree = _Tree(pts, nxt, prv, convex, unit)
    if pts:
        tree.build(list(range(len(pts))))  # the root is node 0
    n_nodes = len(tree.edge)
    size = np.zeros(n_nodes, dtype=np.intp)
    for node in reversed(range(n_nodes)):  # children are created after their parent
        size[node] = 1 + sum(size[c] for c in (tree.left[node], tree.right[node]) if c >= 0)
    return ObstacleSet(
        polygons=polys,
        point=np.array(tree.pts, dtype=np.float64).reshape(-1, 2),
        next=np.array(tree.nxt, dtype=np.intp),
        prev=np.array(tree.prv, dtype=np.intp),
        convex=np.array(tree.convex, dtype=bool),
        unit_dir=np.array(tree.unit, dtype=np.float64).reshape(-1, 2),
        node_edge=np.array(tree.edge, dtype=np.intp),
        node_left=np.array(tree.left, dtype=np.intp),
        node_right=np.array(tree.right, dtype=np.intp),
        node_size=size,
    )


class _Tree:
    """RVO2's obstacle partition: each node splits space along one edge's line; edges
    crossing that line are cut in two. The splitting edge is the one that leaves the
    most even halves (fewest on the larger side, then on the smaller), first one on
    ties; an edge counts as on a side when both ends are within RVO_EPSILON of it."""

    def __init__(self, pts, nxt, prv, convex, unit) -> None:
        self.pts, self.nxt, self.prv, self.convex, self.unit = pts, nxt, prv, convex, unit
        self.edge: list[int] = []
        self.left: list[int] = []
        self.right: list[int] = []

    def build(self, edges: list[int]) -> int:
        if not edges:
            return -1
        p = np.array([self.pts[e] for e in edges])
        q = np.array([self.pts[self.nxt[e]] for e in edges])
        # side1[i, j], side2[i, j]: ends of edge j relative to the line of edge i.
        s1 = _left_of(p[:, None], q[:, None], p[None, :])
        s2 = _left_of(p[:, None], q[:, None], q[None, :])
        on_left = (s1 >= -RVO_EPSILON) & (s2 >= -RVO_EPSILON)
        on_right = ~on_left & (s1 <= RVO_EPSILON) & (s2 <= RVO_EPSILON)
        np.fill_diagonal(on_left, False)
        np.fill_diagonal(on_right, False)
        both = ~on_left & ~on_right
        np.fill_diagonal(both, False)
        n_left = on_left.sum(1) + both.sum(1)
        n_right = on_right.sum(1) + both.sum(1)
        hi, lo = np.maximum(n_left, n_right), np.minimum(n_left, n_right)
        best = int(np.lexsort((np.arange(len(edges)), lo, hi))[0])
        node = len(self.edge)
        self.edge.append(edges[best])
        self.left.append(-1)
        self.right.append(-1)
        a, b = p[best], q[best]
        left_edges: list[int] = []
        right_edges: list[int] = []
        for j, e in enumerate(edges):
            if j == best:
                continue
            if on_left[best, j]:
                left_edges.append(e)
            elif on_right[best, j]:
                right_edges.append(e)
            else:
                piece = self._split(e, a, b)
                if s1[best, j] > 0.0:
                    left_edges.append(e)
                    right_edges.append(piece)
                else:
                    right_edges.append(e)
                    left_edges.append(piece)
        self.left[node] = self.build(left_edges)
        self.right[node] = self.build(right_edges)
        return node

    def _split(self, e: int, a: np.ndarray, b: np.ndarray) -> int:
        """Cut edge e where it crosses the line a -> b; the new vertex starts the far
        piece and is convex (the boundary runs straight through it)."""
        j1, j2 = self.pts[e], self.pts[self.nxt[e]]
        ab = b - a
        t = (ab[0] * (j1[1] - a[1]) - ab[1] * (j1[0] - a[0])) / (
            ab[0] * (j1[1] - j2[1]) - ab[1] * (j1[0] - j2[0])
        )
        new = len(self.pts)
        self.pts.append(j1 + t * (j2 - j1))
        self.nxt.append(self.nxt[e])
        self.prv.append(e)
        self.convex.append(True)
        self.unit.append(self.unit[e])
        self.prv[self.nxt[e]] = new
        self.nxt[e] = new
        return new


def _reach(obs, pos, radius, max_speed, time_horizon_obst):
    """Per (agent, edge): the edge's vertices relative to the agent, their squared
    distances, the agent's projection on the edge and squared distances to its line
    and to the segment, and whether the agent sees the edge."""
    p1, p2 = obs._p1, obs._p2
    rel1 = p1[None, :] - pos[:, None]  # (n, E)
    rel2 = p2[None, :] - pos[:, None]
    edge = p2 - p1
    edge_len2 = edge.real * edge.real + edge.imag * edge.imag
    z = rel1.conj() * edge[None, :]  # dot(p1 - pos, edge) + i leftOf(p1, p2, pos)
    d1 = _abs2(rel1)
    d2 = _abs2(rel2)
    s = -z.real / edge_len2
    dline = _abs2(-rel1 - s * edge)
    dseg = np.where(s < 0.0, d1, np.where(s > 1.0, d2, dline))
    # Agents see an edge from its right (outside) side only, within reach of their
    # obstacle horizon at full speed. RVO2 also leaves out an edge whose line runs
    # exactly through the agent. A polygon then still shows the agent another edge, but
    # a two-vertex wall met end-on shows none, and RVO2's agent walks through it along
    # its line. So a wall's edge is also seen from its line beyond its ends, where
    # ORCA's oblique-view branch makes the cone of the end vertex the agent would hit.
    reach = (time_horizon_obst * max_speed + radius) ** 2
    end_on = obs._wall[None, :] & (z.imag == 0.0) & ((s < 0.0) | (s > 1.0))
    seen = ((z.imag < 0.0) | end_on) & (dseg < reach[:, None])
    return rel1, rel2, d1, d2, s, dline, dseg, seen


def obstacle_neighbors(
    obs: ObstacleSet,
    pos: np.ndarray,
    radius: np.ndarray,
    max_speed: np.ndarray,
    time_horizon_obst: float,
) -> list[list[int]]:
    """The edges (by start vertex) each agent considers, nearest first, as RVO2 orders
    them. pos: (n,) complex (m); radius, max_speed: (n,) in m and m/s."""
    *_, dseg, seen = _reach(obs, pos, radius, max_speed, time_horizon_obst)
    order = np.lexsort((_visit_rank(obs, pos), np.where(seen, dseg, np.inf)), axis=1)
    return [[int(e) for e in row[: int(c)]] for row, c in zip(order, seen.sum(1), strict=True)]


def obstacle_lines(
    obs: ObstacleSet,
    pos: np.ndarray,
    vel: np.ndarray,
    radius: np.ndarray,
    max_speed: np.ndarray,
    time_horizon_obst: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ORCA lines of every agent for the obstacles, in RVO2's order.

    pos, vel: (n,) complex positions (m) and current velocities (m/s); radius,
    max_speed: (n,) in m and m/s. Returns P, D (n, k) complex lines and whether each
    slot holds a line (padding where an agent has fewer), k the most lines of any
    agent.
    """
    # Degenerate branches (an agent seen obliquely, on a vertex) divide by zero in
    # lanes that are then discarded.
    with np.errstate(invalid="ignore", divide="ignore"):
        return _obstacle_lines(obs, pos, vel, radius, max_speed, time_horizon_obst)


def _obstacle_lines(
    obs: ObstacleSet,
    pos: np.ndarray,
    vel: np.ndarray,
    radius: np.ndarray,
    max_speed: np.ndarray,
    time_horizon_obst: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = len(pos)
    rel1, rel2, d1, d2, s, dline, dseg, seen = _reach(
        obs, pos, radius, max_speed, time_horizon_obst
    )
    if not seen.any():
        e = np.empty((n, 0), complex)
        return e, e, np.empty((n, 0), bool)
    # Nearest first; RVO2 breaks ties (an agent facing a vertex is equally near both
    # its edges) by the order in which its partition query meets the edges.
    order = np.lexsort((_visit_rank(obs, pos), np.where(seen, dseg, np.inf)), axis=1)
    k = int(seen.sum(1).max())
    order = order[:, :k]
    rows = np.arange(n)[:, None]
    valid = seen[rows, order]
    # Everything below is per (agent, seen edge) in distance order.
    r1 = rel1[rows, order]
    r2 = rel2[rows, order]
    P, D, makes = _edge_lines(
        obs,
        order,
        r1,
        r2,
        d1[rows, order],
        d2[rows, order],
        s[rows, order],
        dline[rows, order],
        vel,
        radius,
        time_horizon_obst,
    )
    makes &= valid
    # RVO2 skips an edge whose both cut-off centres already lie beyond an earlier line
    # by the agent's radius ("already covered").
    inv = 1.0 / time_horizon_obst
    rr = (inv * radius)[:, None, None]
    Dc = D.conj()[:, :, None]
    cover = -((Dc * (inv * r1[:, None, :] - P[:, :, None])).imag) - rr >= -RVO_EPSILON
    cover &= -((Dc * (inv * r2[:, None, :] - P[:, :, None])).imag) - rr >= -RVO_EPSILON
    added = np.zeros_like(makes)
    for b in range(k):
        covered = (added[:, :b] & cover[:, :b, b]).any(axis=1)
        added[:, b] = makes[:, b] & ~covered
    pad_p, pad_d = pad_lines(k)
    D = np.where(added, D, pad_d)
    P = np.where(added, P, pad_p)
    return P, D, added


def _visit_rank(obs: ObstacleSet, pos: np.ndarray) -> np.ndarray:
    """Order (n, E) in which RVO2's partition query meets each edge for each agent:
    near side of each node first, then the node, then the far side."""
    e = obs.node_edge
    near_left = ((obs._p1[e][None, :] - pos[:, None]).conj() * (obs._p2[e] - obs._p1[e])).imag
    near_left = near_left >= 0.0  # (n, N): the agent is on the left of node's line
    near = np.where(near_left, obs._left_size, obs._right_size)
    # far[a, x, b]: node x lies on the far side of its ancestor b, for agent a.
    far = np.where(near_left[:, None, :], obs._in_right, obs._in_left)
    rank = near + (far @ (near + 1.0)[:, :, None])[:, :, 0]
    return rank[:, obs._edge_node]


def _normalize(z: np.ndarray) -> np.ndarray:
    """z / |z|, and 1 where z is 0 (an agent exactly on a vertex or cut-off centre: any
    direction will do, RVO2 would produce NaN there)."""
    u = z / np.abs(z)
    if not np.isfinite(u).all():
        u = np.where(np.isfinite(u), u, 1.0 + 0j)
    return u


def _edge_lines(obs, edge, r1, r2, d1, d2, s, dline, vel, radius, tho):
    """The ORCA line each (agent, edge) pair would add, and whether it adds one.

    edge: (n, k) edges (by start vertex o1, ending at o2); r1, r2 the two vertices
    relative to the agent, d1, d2 their squared distances, s the agent's projection on
    the edge (0 at o1, 1 at o2), dline its squared distance to the edge's line.
    """
    attrs = obs._table.take(edge, axis=0)  # (n, k, 3)
    u1, u2, u_prev = attrs[..., 0], attrs[..., 1], attrs[..., 2]
    cvx = obs._cvx.take(edge, axis=0)
    cvx1, cvx2 = cvx[..., 0], cvx[..., 1]
    r = radius[:, None]
    rsq = r * r
    v = vel[:, None]
    inv = 1.0 / tho
    # Collisions: with the left vertex, the right vertex, the edge itself.
    before, after = s < 0.0, s > 1.0
    near_line = dline <= rsq
    hit1 = before & (d1 <= rsq)
    hit2 = ~hit1 & after & (d2 <= rsq)
    hit_e = ~before & (s < 1.0) & near_line
    hit = hit1 | hit2 | hit_e
    # No collision: legs of the velocity obstacle, tangent to the vertex circles; seen
    # obliquely (within a radius of the edge's line, beyond an end) both legs come from
    # the near vertex (obl1: o1, obl2: o2).
    obl1 = before & near_line
    obl2 = after & near_line
    same = obl1 | obl2
    rel_l, d_l, cvx_l = np.where(obl2, r2, r1), np.where(obl2, d2, d1), np.where(obl2, cvx2, cvx1)
    rel_r, d_r, cvx_r = np.where(obl1, r1, r2), np.where(obl1, d1, d2), np.where(obl1, cvx1, cvx2)
    ir = 1j * r
    left_leg = rel_l * ((np.sqrt(np.maximum(d_l - rsq, 0.0)) + ir) / d_l)
    right_leg = rel_r * ((np.sqrt(np.maximum(d_r - rsq, 0.0)) - ir) / d_r)
    # At a non-convex vertex the leg extends the cut-off line instead.
    left_leg = np.where(cvx_l, left_leg, -u1)
    right_leg = np.where(cvx_r, right_leg, u1)
    # A leg never points into the neighbouring edge at a convex vertex: the neighbour's
    # line is used instead, and projecting on such a "foreign" leg adds no line.
    back = np.where(obl2, -u1, -u_prev)
    fwd = np.where(obl1, u1, u2)
    left_foreign = cvx_l & ((left_leg.conj() * back).imag >= 0.0)
    left_leg = np.where(left_foreign, back, left_leg)
    right_foreign = cvx_r & ((right_leg.conj() * fwd).imag <= 0.0)
    right_leg = np.where(right_foreign, fwd, right_leg)
    # Where the current velocity projects: a cut-off circle, a leg or the cut-off line.
    left_cut = inv * rel_l
    right_cut = inv * rel_r
    cut = right_cut - left_cut
    wl = v - left_cut
    wr = v - right_cut
    t = np.where(same, 0.5, (wl.conj() * cut).real / np.abs(cut) ** 2)
    t_left = (wl.conj() * left_leg).real
    t_right = (wr.conj() * right_leg).real
    on_left_circle = ((t < 0.0) & (t_left < 0.0)) | (same & (t_left < 0.0) & (t_right < 0.0))
    on_right_circle = ~on_left_circle & (t > 1.0) & (t_right < 0.0)
    dcut = np.where((t < 0.0) | (t > 1.0) | same, np.inf, np.abs(wl - t * cut))
    dl = np.where(t_left < 0.0, np.inf, np.abs(wl - t_left * left_leg))
    dr = np.where(t_right < 0.0, np.inf, np.abs(wr - t_right * right_leg))
    use_cut = (dcut <= dl) & (dcut <= dr)
    use_left = ~use_cut & (dl <= dr)
    use_right = ~use_cut & ~use_left
    leg_dir = np.where(use_cut, -u1, np.where(use_left, left_leg, -right_leg))
    rinv = r * inv
    circle = on_left_circle | on_right_circle
    uw = _normalize(np.where(on_left_circle, wl, wr))
    D = np.where(circle, -1j * uw, leg_dir)
    base = np.where(on_left_circle | (~circle & ~use_right), left_cut, right_cut)
    P = base + rinv * np.where(circle, uw, 1j * leg_dir)
    makes = circle | ~((use_left & left_foreign) | (use_right & right_foreign))
    makes &= ~((obl1 & ~cvx1) | (obl2 & ~cvx2))  # a non-convex vertex seen obliquely
    if hit.any():
        hit_dir = np.where(hit1, 1j * _normalize(r1), np.where(hit2, 1j * _normalize(r2), -u1))
        hit_makes = (hit1 & cvx1) | (hit2 & cvx2 & ((r2.conj() * u2).imag >= 0.0)) | hit_e
        P = np.where(hit, 0j, P)
        D = np.where(hit, hit_dir, D)
        makes = np.where(hit, hit_makes, makes)
    return P, D, makes


def _abs2(z: np.ndarray) -> np.ndarray:
    return z.real * z.real + z.imag * z.imag
