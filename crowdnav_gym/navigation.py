"""Subgoals around static obstacles: shortest paths on a visibility graph.

The paper's vehicle takes a subgoal within its 5 m planning horizon from a global
planner (a diffusion map) that knows the static obstacles, and lets SA-CADRL avoid the
people. Here the global planner is a visibility graph, which gives exact shortest paths
among polygons for a disc:

- nodes: around every convex corner of every obstacle (and both ends of every wall
  segment), points on an arc at ``radius + NODE_MARGIN`` from the corner, at most
  45 deg apart, pushed out by 1 / cos(22.5 deg) so that the straight chords between
  neighbouring nodes keep the full offset from the corner; nodes too close to another
  wall are dropped. Concave corners are never on a shortest path and get no nodes.
  Along a finely divided outline (corners turning less than ``FINE_TURN``, 22.5 deg:
  a round pillar as a many-sided polygon), the nodes are thinned to chords that keep
  the clearance (after the nodes too close to other walls are dropped), which keeps
  the graph small (a 256-sided pillar's took 14 s to build, and takes 0.1 s) and
  lengthens paths a little: by up to 0.6-1.0 % at worst over thousands of random start
  and goal pairs round 32- and 64-sided pillars, 0.12 % on a straight way past one.
- edges: node pairs the disc can slide between with at least ``radius + NODE_MARGIN/2``
  clearance (:func:`crowdnav_gym.raycast.visible`), weighted by length.
- per episode and agent, Dijkstra from the goal gives every node's cost-to-go. The
  ways into a goal nearer a wall than that clearance (the world takes goals down to
  ``radius - goal_tolerance`` from one) ask only 0.999 of the goal's own distance to
  it, as the ways out of a squeezed start do.
- each step, the subgoal is the visible candidate (node or the goal itself) that
  minimises ``|p - c| + cost(c)``: the first corner of the shortest path from the
  agent's position. When the path bends out of sight, the subgoal is the last point
  of the path in view, the "farthest visible point". A subgoal beyond the planning
  horizon is pulled in to it along the same direction.

The graph depends only on the map and the radius, so it is cached per map and radius
rounded up to 5 cm (conservative: a larger disc). Agents that see no candidate (rare:
squeezed against a wall) fall back to their goal.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from crowdnav_gym.maps import Polygons, edges, inside_solid
from crowdnav_gym.raycast import point_edge_distance, visible

#: Offset of graph nodes beyond an agent's radius (m): paths keep this from corners.
NODE_MARGIN = 0.15
RADIUS_STEP = 0.05  # m
_CHUNK = 16
_ARC_STEP = math.pi / 4
_PUSH = 1.0 / math.cos(_ARC_STEP / 2)


#: Convex corners turning less than this (rad) are the fine corners of a finely divided
#: outline (a round pillar as a many-sided polygon); their nodes are thinned (:func:`_graph`).
FINE_TURN = _ARC_STEP / 2


def _corner_arcs(polygons: Polygons) -> list[tuple[np.ndarray, float, float, int]]:
    """(corner, start angle, sweep, run) of the free-space arc around each convex
    corner. Consecutive fine corners (turning less than ``FINE_TURN``) of one polygon
    share a run number; every other corner has one of its own."""
    out = []
    run = 0
    for poly in polygons:
        v = np.asarray(poly, dtype=np.float64)
        run += 1
        if len(v) == 2:
            u = v[1] - v[0]
            a = math.atan2(u[1], u[0])
            out.append((v[1], a - math.pi / 2, math.pi, run))  # the tip beyond v[1]
            out.append((v[0], a + math.pi / 2, math.pi, run + 1))  # the tip beyond v[0]
            run += 2
            continue
        m = len(v)
        for i in range(m):
            prev, cur, nxt = v[i - 1], v[i], v[(i + 1) % m]
            e1, e2 = cur - prev, nxt - cur
            turn = math.atan2(e1[0] * e2[1] - e1[1] * e2[0], e1 @ e2)
            if turn <= 0.0:  # concave (or flat) for a counter-clockwise polygon
                run += 1
                continue
            # Outward normals of the incoming and outgoing edges (right of travel).
            a1 = math.atan2(e1[1], e1[0]) - math.pi / 2
            # The margin keeps a 16-sided outline (turns of exactly pi/8) unthinned.
            if turn >= FINE_TURN - 1e-9:
                run += 1  # a corner of its own, and the end of any fine run
                out.append((cur, a1, turn, run))
                run += 1
            else:
                out.append((cur, a1, turn, run))
    return out


def _thinned(nodes: np.ndarray, runs: np.ndarray, spacing: float) -> np.ndarray:
    """(V,) bool: the nodes kept of ``nodes`` (V, 2), listed in order along their runs:
    every node of a run of one corner; of a run of fine corners its first and last, and
    in between each node at least ``spacing`` (m) from the last one kept."""
    keep = np.ones(len(nodes), dtype=bool)
    start = 0
    while start < len(nodes):
        end = start
        while end + 1 < len(nodes) and runs[end + 1] == runs[start]:
            end += 1
        last = start
        for i in range(start + 1, end):
            if math.hypot(*(nodes[i] - nodes[last])) >= spacing:
                last = i
            else:
                keep[i] = False
        start = end + 1
    return keep


@lru_cache(maxsize=64)
def _graph(polygons: Polygons, radius_bin: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes (V, 2) and pairwise path lengths (V, V), inf where not visible."""
    r = radius_bin * RADIUS_STEP
    e = edges(polygons)
    off = (r + NODE_MARGIN) * _PUSH
    pts, runs = [], []
    arcs = _corner_arcs(polygons)
    for corner, start, sweep, run in arcs:
        k = max(1, math.ceil(sweep / _ARC_STEP - 1e-9))
        for ang in start + sweep * np.arange(k + 1) / k:
            pts.append(corner + off * np.array([math.cos(ang), math.sin(ang)]))
            runs.append(run)
    nodes = np.array(pts).reshape(-1, 2)
    if len(nodes):
        keep = point_edge_distance(nodes, e).min(axis=1) >= r + NODE_MARGIN - 1e-9
        keep &= ~inside_solid(nodes, polygons)
        runs_kept = np.array(runs)[keep]
        nodes = nodes[keep]
        if len(arcs) > len(set(runs)):
            # A finely divided outline gives two nodes per corner a few cm apart, and the
            # visibility test is quadratic in the nodes: a 256-sided pillar took 7 s a
            # reset. Along a fine run the nodes lie on a convex curve of radius >= off,
            # so a chord of length c between kept nodes comes at most c^2 / (8 off)
            # closer to the outline than they are: with c = sqrt(off * slack), an eighth
            # of the slack the nodes have over the visibility clearance, consecutive
            # kept nodes still see each other. Thinned after the nodes too close to other
            # walls are dropped, and a run split where one was: the nodes either side of
            # such a gap are the ones that see past it.
            dropped_before = np.cumsum(~keep)[keep]
            split = np.concatenate([[True], dropped_before[1:] != dropped_before[:-1]])
            split |= np.concatenate([[True], runs_kept[1:] != runs_kept[:-1]])
            slack = off - (r + NODE_MARGIN / 2)
            nodes = nodes[_thinned(nodes, np.cumsum(split), math.sqrt(off * slack))]
    v = len(nodes)
    dist = np.full((v, v), np.inf)
    if v:
        i, j = np.triu_indices(v, k=1)
        ok = visible(nodes[i], nodes[j], e, r + NODE_MARGIN / 2)
        length = np.hypot(*(nodes[i] - nodes[j]).T)
        dist[i[ok], j[ok]] = length[ok]
        dist[j[ok], i[ok]] = length[ok]
    nodes.setflags(write=False)
    return nodes, dist


def _dijkstra(dist: np.ndarray, source_cost: np.ndarray) -> np.ndarray:
    """Least cost-to-go of every node, given each node's direct cost to the goal
    (inf where the goal is not visible); dense O(V^2), V is small."""
    cost = source_cost.copy()
    done = np.zeros(len(cost), dtype=bool)
    for _ in range(len(cost)):
        open_cost = np.where(done, np.inf, cost)
        u = int(np.argmin(open_cost))
        if not np.isfinite(open_cost[u]):
            break
        done[u] = True
        cost = np.minimum(cost, cost[u] + dist[u])
    return cost


class Navigator:
    """Subgoals of every agent of a scene toward its goal around ``polygons``.

    radius, goal: (n,) m and (n, 2) m of the agents; horizon: farthest subgoal (m).
    """

    def __init__(
        self, polygons: Polygons, radius: np.ndarray, goal: np.ndarray, horizon: float
    ) -> None:
        self.polygons = polygons
        self.edges = edges(polygons)
        self.horizon = float(horizon)
        self.radius = np.asarray(radius, dtype=np.float64)
        self.goal = np.asarray(goal, dtype=np.float64)
        self._cand: list[np.ndarray] = []  # per agent: candidates (V+1, 2), goal last
        self._cost: list[np.ndarray] = []  # their cost-to-go (m)
        # The clearance of a way into each goal: a goal may lie closer to a wall than
        # the paths' clearance (the world takes goals down to radius - goal_tolerance
        # from one), and a way in must still reach it, as a way out of a squeezed start
        # does in subgoals().
        self._goal_clear = np.minimum(
            self.radius + NODE_MARGIN / 2, 0.999 * self._wall_distance(self.goal)
        )
        for i in range(len(self.radius)):
            nodes, dist = _graph(polygons, math.ceil(self.radius[i] / RADIUS_STEP - 1e-9))
            g = self.goal[i]
            clear = self._goal_clear[i]
            direct = np.full(len(nodes), np.inf)
            if len(nodes):
                seen = visible(nodes, np.broadcast_to(g, nodes.shape), self.edges, clear)
                direct[seen] = np.hypot(*(nodes[seen] - g).T)
            cost = _dijkstra(dist, direct)
            self._cand.append(np.concatenate([nodes, g[None]]))
            self._cost.append(np.append(cost, 0.0))

    def _wall_distance(self, points: np.ndarray) -> np.ndarray:
        """(k,) distance (m) of each of ``points`` (k, 2) to the nearest wall edge."""
        if len(self.edges) == 0:
            return np.full(len(points), np.inf)
        return point_edge_distance(points, self.edges).min(axis=1)

    def subgoals(self, pos: np.ndarray, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Subgoals (m, 2) (m, within ``horizon``) and remaining path lengths (m,) (m)
        of ``agents`` at positions ``pos`` ((n, 2), the whole scene)."""
        agents = np.asarray(agents, dtype=np.intp)
        m = len(agents)
        p = pos[agents]
        clear = np.minimum(self.radius[agents] + NODE_MARGIN / 2, 0.999 * self._wall_distance(p))
        goal_clear = np.minimum(clear, self._goal_clear[agents])
        # Per agent, candidates by score |p - c| + cost(c), best first.
        cands, orders, scores, dists = [], [], [], []
        for row, i in enumerate(agents):
            cand, cost = self._cand[i], self._cost[i]
            d = np.hypot(cand[:, 0] - p[row, 0], cand[:, 1] - p[row, 1])
            score = d + cost
            order = np.argsort(score, kind="stable")
            cands.append(cand)
            orders.append(order[np.isfinite(score[order])])
            scores.append(score)
            dists.append(d)
        # Nothing in sight: straight for the goal (the last candidate).
        pick = np.array([len(c) - 1 for c in cands], dtype=np.intp)
        best = np.array([d[-1] for d in dists])
        # Visibility a chunk of candidates at a time, for all unresolved agents in one
        # call: the goal or a near corner is usually in sight, so one chunk suffices.
        todo = np.arange(m)
        lo = 0
        while todo.size:
            rows, idx = [], []
            for todo_row in todo:
                chunk = orders[todo_row][lo : lo + _CHUNK]
                rows.append(np.full(len(chunk), todo_row))
                idx.append(chunk)
            rows_a = np.concatenate(rows)
            if rows_a.size == 0:
                break
            ends = np.concatenate([cands[r][c] for r, c in zip(todo, idx, strict=True)])
            to_goal = np.concatenate(
                [c == len(cands[r]) - 1 for r, c in zip(todo, idx, strict=True)]
            )
            sight = np.where(to_goal, goal_clear[rows_a], clear[rows_a])
            seen = visible(p[rows_a], ends, self.edges, sight)
            still = []
            start = 0
            for todo_row, chunk in zip(todo, idx, strict=True):
                hit = seen[start : start + len(chunk)]
                start += len(chunk)
                if hit.any():
                    k = int(chunk[np.argmax(hit)])
                    pick[todo_row], best[todo_row] = k, scores[todo_row][k]
                elif len(orders[todo_row]) > lo + _CHUNK:
                    still.append(todo_row)
            todo = np.array(still, dtype=np.intp)
            lo += _CHUNK
        sub = np.empty((m, 2))
        for row in range(m):
            target, dk = cands[row][pick[row]], dists[row][pick[row]]
            if dk > self.horizon:
                target = p[row] + (target - p[row]) * (self.horizon / dk)
            sub[row] = target
        return sub, best
