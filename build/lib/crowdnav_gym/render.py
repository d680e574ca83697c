"""Pictures with matplotlib's Agg backend only: no display, no pygame.

``FrameRenderer`` draws the live scene for ``render_mode="rgb_array"``;
``plot_trajectory`` draws a finished episode as the paper's trajectory figures do:
circles at labelled times, stars at the goals, one colour per agent.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from crowdnav_gym.world import Trajectory, World  # noqa: E402

COLORS = plt.get_cmap("tab10").colors


def _color(i: int) -> tuple[float, float, float]:
    return COLORS[i % len(COLORS)]


def _extent(points: np.ndarray, margin: float = 1.0) -> tuple[float, float, float, float]:
    lo = points.min(axis=0) - margin
    hi = points.max(axis=0) + margin
    half = max(hi[0] - lo[0], hi[1] - lo[1]) / 2.0
    c = (lo + hi) / 2.0
    return c[0] - half, c[0] + half, c[1] - half, c[1] + half


OBSTACLE_COLOR = "0.35"


def draw_obstacles(ax, polygons) -> None:
    """Static obstacles: wall segments as thick lines, polygons filled grey."""
    for poly in polygons:
        v = np.asarray(poly, dtype=np.float64)
        if len(v) == 2:
            ax.plot(v[:, 0], v[:, 1], color=OBSTACLE_COLOR, lw=3, solid_capstyle="butt")
        else:
            ax.add_patch(Polygon(v, closed=True, color=OBSTACLE_COLOR, alpha=0.8))


def _obstacle_points(polygons) -> np.ndarray:
    pts = [np.asarray(p, dtype=np.float64) for p in polygons]
    return np.concatenate(pts) if pts else np.zeros((0, 2))


class FrameRenderer:
    """Draws a :class:`World` into an RGB array (H, W, 3) of uint8."""

    def __init__(self, size_px: int = 480) -> None:
        self.fig = Figure(figsize=(size_px / 96, size_px / 96), dpi=96)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes((0.06, 0.06, 0.9, 0.9))
        self._limits: tuple[float, float, float, float] | None = None
        self._case_id: int | None = None

    def draw(self, world: World) -> np.ndarray:
        if self._case_id != id(world.case):
            pts = np.concatenate(
                [world.case.start, world.case.goal, _obstacle_points(world.case.obstacles)]
            )
            self._limits = _extent(pts, margin=1.0 + float(world.radius.max()))
            self._case_id = id(world.case)
        ax = self.ax
        ax.clear()
        x0, x1, y0, y1 = self._limits
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        draw_obstacles(ax, world.case.obstacles)
        for i in range(world.n):
            col = _color(i)
            ax.plot(*world.goal[i], marker="*", color=col, markersize=12)
            alpha = 0.9 if world.active[i] else 0.3
            ax.add_patch(
                Circle(world.pos[i], world.radius[i], color=col, alpha=alpha, fill=i == 0, lw=2)
            )
            end = world.pos[i] + world.radius[i] * np.array(
                [np.cos(world.heading[i]), np.sin(world.heading[i])]
            )
            ax.plot(*np.stack([world.pos[i], end]).T, color="k", lw=2 if i == 0 else 1)
        if world.vehicle is not None:
            # The vehicle's heading as an arrow beyond its disc (it drives along it).
            c, s = np.cos(world.heading[0]), np.sin(world.heading[0])
            r = world.radius[0]
            tail = world.pos[0] + r * np.array([c, s])
            ax.arrow(*tail, 0.6 * r * c, 0.6 * r * s, width=0.03, color="k")
        ax.set_title(f"t = {world.t:.1f} s")
        self.canvas.draw()
        rgba = np.asarray(self.canvas.buffer_rgba())
        return rgba[..., :3].copy()

    def close(self) -> None:
        self.fig.clear()


def plot_trajectory(
    traj: Trajectory,
    path: str | Path | None = None,
    *,
    label_every: float = 2.0,
    title: str | None = None,
    ax=None,
):
    """Draw a finished episode like the paper's figures; save as PNG when ``path`` is
    given. Circles mark each agent every ``label_every`` seconds, with the time printed
    on agent 0's circles; stars mark goals. Returns the matplotlib Figure."""
    if ax is None:
        fig = Figure(figsize=(5, 5), dpi=110)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
    else:
        fig = ax.figure
    n = traj.position.shape[1]
    every = max(1, int(round(label_every / traj.dt)))
    draw_obstacles(ax, traj.case.obstacles)
    for i in range(n):
        col = _color(i)
        alive = _alive_until(traj, i)
        p = traj.position[: alive + 1, i]
        ax.plot(p[:, 0], p[:, 1], color=col, lw=1.5)
        for t in list(range(0, alive + 1, every)) + [alive]:
            ax.add_patch(
                Circle(
                    p[t],
                    traj.case.radius[i],
                    fill=False,
                    color=col,
                    lw=1.2,
                    alpha=0.35 + 0.65 * t / max(alive, 1),
                )
            )
            if i == 0 and (t % every == 0):
                ax.text(*p[t], f"{traj.time[t]:.0f}", fontsize=7, ha="center", va="center")
            if i == 0:
                # Agent 0's heading: a tick from the centre to the rim.
                h = traj.heading[t, 0]
                tip = p[t] + traj.case.radius[0] * np.array([np.cos(h), np.sin(h)])
                ax.plot(*np.stack([p[t], tip]).T, color=col, lw=1.2)
        ax.plot(*traj.case.goal[i], marker="*", color=col, markersize=13)
        if traj.collided[i]:
            ax.plot(*p[-1], marker="x", color="red", markersize=12, mew=2)
    pts = np.concatenate(
        [traj.position.reshape(-1, 2), traj.case.goal, _obstacle_points(traj.case.obstacles)]
    )
    x0, x1, y0, y1 = _extent(pts, margin=0.5 + float(traj.case.radius.max()))
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title)
    if path is not None:
        fig.savefig(path, bbox_inches="tight")
    return fig


def _alive_until(traj: Trajectory, i: int) -> int:
    """Index of the last step at which agent ``i`` was still in the scene."""
    active = traj.active[:, i]
    if active.all():
        return len(active) - 1
    return int(np.argmin(active))  # the first inactive step is where it stopped
