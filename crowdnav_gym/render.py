"""Pictures with matplotlib, no pygame.

``FrameRenderer`` draws the live scene for ``render_mode="rgb_array"``;
``plot_trajectory`` draws a finished episode as the paper's trajectory figures do:
circles at labelled times, stars at the goals, one colour per agent. Both draw on their
own Agg canvases, so they need no display and leave pyplot's backend, and the user's
figures, as they are. ``HumanWindow`` shows the frames in a pyplot window for
``render_mode="human"``, on a machine with a display.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure, SubFigure
from matplotlib.patches import Circle, Polygon

from crowdnav_gym.config import is_finite_number, is_number
from crowdnav_gym.metrics import check_trajectory
from crowdnav_gym.world import Trajectory, World

if TYPE_CHECKING:
    from types import FrameType

# tab10 is a ListedColormap of RGB tuples; the stubs promise only a Colormap from the
# registry, and any colour list as a ListedColormap's colors.
_TAB10 = cast(ListedColormap, matplotlib.colormaps["tab10"])
COLORS = cast("tuple[tuple[float, float, float], ...]", _TAB10.colors)


def _color(i: int) -> tuple[float, float, float]:
    return COLORS[i % len(COLORS)]


def _extent(points: np.ndarray, margin: float = 1.0) -> tuple[float, float, float, float]:
    lo = points.min(axis=0) - margin
    hi = points.max(axis=0) + margin
    half = max(hi[0] - lo[0], hi[1] - lo[1]) / 2.0
    c = (lo + hi) / 2.0
    return c[0] - half, c[0] + half, c[1] - half, c[1] + half


OBSTACLE_COLOR = "0.35"


#: Agg's limit: an image must be under 2**16 pixels in each direction.
MAX_SIZE_PX = 2**16 - 1

#: Where a frame's axes start (left, bottom, right, top; fractions of the frame) before
#: they are fitted to their labels, and stay if the frame is too small to fit them.
#: Square, as the scene is: the equal aspect then shrinks nothing, so the labels'
#: overhang is measured in full.
FRAME_AXES = (0.06, 0.06, 0.96, 0.96)
#: Room left around a frame's labels when they are fitted, in font sizes.
FRAME_PAD = 0.4


def _check_ax(ax: Any, where: str) -> None:
    # Anything else fails later on a missing attribute ('int' has no 'figure').
    if not isinstance(ax, Axes):
        raise TypeError(
            f"{where}: ax is {type(ax).__name__} {ax!r}; allowed: a matplotlib Axes "
            "(e.g. fig.add_subplot(1, 1, 1))"
        )


def _check_polygons(polygons: Any, where: str) -> list[np.ndarray]:
    """``polygons`` as float arrays of (k, 2) finite vertices, k >= 2 (m)."""
    if isinstance(polygons, (str, bytes)) or not hasattr(polygons, "__iter__"):
        raise TypeError(
            f"{where}: polygons is {type(polygons).__name__} {polygons!r}; allowed: a "
            "sequence of polygons, each of >= 2 (x, y) vertices (m), e.g. case.obstacles"
        )
    out = []
    for k, poly in enumerate(polygons):
        try:
            v = np.asarray(poly, dtype=np.float64)
        except (TypeError, ValueError):
            v = None
        if v is None or v.ndim != 2 or v.shape[0] < 2 or v.shape[1] != 2:
            raise ValueError(f"{where}: polygons[{k}] {poly!r}; allowed: >= 2 (x, y) vertices (m)")
        if not np.isfinite(v).all():
            raise ValueError(f"{where}: polygons[{k}] contains NaN or inf; allowed: finite m")
        out.append(v)
    return out


def _check_path(path: Any, where: str) -> None:
    """Refuse before drawing a ``path`` that ``Figure.savefig`` would get wrong: a
    folder (it would write ``folder.png`` beside it), ``""`` (a hidden ``.png``), a
    missing or non-folder parent (PIL's bare FileNotFoundError) or a non-path (``'int'
    object has no attribute 'write'``). A binary file object is passed on as it is."""
    if hasattr(path, "write"):
        return
    if not isinstance(path, (str, bytes, os.PathLike)):
        raise TypeError(
            f"{where}: path is {type(path).__name__} {path!r}; allowed: None, a file path "
            "(str, bytes or pathlib.Path, e.g. 'episode.png') or a binary file object"
        )
    text = os.fspath(path)
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    if text == "":
        raise ValueError(f"{where}: path ''; allowed: a file path such as 'episode.png'")
    target = Path(text)
    if target.is_dir():
        raise ValueError(
            f"{where}: path {text!r} is a folder; allowed: a file path, e.g. "
            f"{str(target / 'episode.png')!r}"
        )
    if not target.suffix:
        # savefig adds its default format's suffix to a path without one.
        target = target.with_name(target.name + "." + matplotlib.rcParams["savefig.format"])
        if target.is_dir():
            raise ValueError(
                f"{where}: path {text!r} would be saved as {str(target)!r}, a folder; "
                "allowed: a file path with a suffix, e.g. 'episode.png'"
            )
    parent = target.parent
    if not parent.is_dir():
        why = "is a file, not a folder" if parent.exists() else "does not exist"
        raise ValueError(
            f"{where}: path {text!r}: its folder {str(parent)!r} {why}; allowed: a path in "
            "an existing folder (make it first, e.g. Path(path).parent.mkdir(parents=True))"
        )


def draw_obstacles(ax: Axes, polygons: Any) -> None:
    """Static obstacles: wall segments as thick lines, polygons filled grey."""
    _check_ax(ax, "draw_obstacles")
    for v in _check_polygons(polygons, "draw_obstacles"):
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
        # matplotlib takes 0, NaN or a negative size here and fails only at the first
        # draw ("cannot convert float NaN to integer", "figure size must be positive").
        if not (is_finite_number(size_px) and 1 <= size_px <= MAX_SIZE_PX):
            raise ValueError(
                f"FrameRenderer: size_px {size_px!r}; allowed: a number of pixels in "
                f"[1, {MAX_SIZE_PX}]"
            )
        self.fig = Figure(figsize=(size_px / 96, size_px / 96), dpi=96)
        self.canvas = FigureCanvasAgg(self.fig)
        # A subplot, not add_axes: tight_layout places only subplots.
        self.ax = self.fig.add_subplot(1, 1, 1)
        self._limits: tuple[float, float, float, float] | None = None
        # The case itself, not its id(): a freed case's address can be reused by the next.
        self._case: Any = None
        self._closed = False

    def draw(self, world: World) -> np.ndarray:
        if self._closed:
            # close() cleared the figure, so a draw now would return a blank frame.
            raise RuntimeError(
                "FrameRenderer.draw: this renderer is closed; make a new FrameRenderer"
            )
        if not isinstance(world, World):
            hint = (
                ": pass env.unwrapped.world, or call env.render()"
                if hasattr(world, "unwrapped")
                else ""
            )
            raise TypeError(
                f"FrameRenderer.draw: world is {type(world).__name__}; allowed: a "
                f"crowdnav_gym.world.World{hint}"
            )
        new_case = self._case is not world.case
        if new_case:
            pts = np.concatenate(
                [world.case.start, world.case.goal, _obstacle_points(world.case.obstacles)]
            )
            self._limits = _extent(pts, margin=1.0 + float(world.radius.max()))
            self._case = world.case
        ax = self.ax
        ax.clear()
        assert self._limits is not None  # set with the first case drawn, above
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
            ax.arrow(tail[0], tail[1], 0.6 * r * c, 0.6 * r * s, width=0.03, color="k")
        ax.set_title(f"t = {world.t:.1f} s")
        if new_case:
            # The tick labels change only with the limits, which are the case's.
            self._fit_labels()
        self.canvas.draw()
        rgba = np.asarray(self.canvas.buffer_rgba())
        return rgba[..., :3].copy()

    def _fit_labels(self) -> None:
        """Place the axes so that their tick labels and title lie inside the frame.

        Fixed margins cut off the labels of a scene far from the origin: "-994" is
        wider than the margin that fits "-4". The frame keeps its size; the scene
        shrinks to make room."""
        left, bottom, right, top = FRAME_AXES
        # From the same start for every case, so a frame depends on its case alone.
        self.fig.subplots_adjust(left=left, bottom=bottom, right=right, top=top)
        with warnings.catch_warnings():
            # A frame too small for any labels (a few dozen pixels) keeps FRAME_AXES.
            warnings.filterwarnings("ignore", "Tight layout not applied", UserWarning)
            self.fig.tight_layout(pad=FRAME_PAD)

    def close(self) -> None:
        """Free the figure; :meth:`draw` refuses afterwards."""
        self.fig.clear()
        self._closed = True


def _non_interactive_backends() -> set[str]:
    try:
        from matplotlib.backends import BackendFilter, backend_registry

        names = backend_registry.list_builtin(BackendFilter.NON_INTERACTIVE)
    except ImportError:  # matplotlib < 3.9
        from matplotlib import rcsetup

        # Gone from matplotlib 3.9 on, whose stubs are the ones installed for checking
        names = rcsetup.non_interactive_bk  # type: ignore[attr-defined]
    return {name.lower() for name in names}


def windowless_backend() -> str | None:
    """The name of pyplot's backend where it cannot open a window (Agg, the fallback on
    a machine without a display); None where it can."""
    import matplotlib.pyplot as plt

    backend = str(plt.get_backend())
    return backend if backend.lower() in _non_interactive_backends() else None


def check_can_show() -> None:
    """``RuntimeError`` where pyplot's backend cannot open a window (Agg, the fallback
    on a machine without a display), naming it and what to use instead."""
    backend = windowless_backend()
    if backend is not None:
        raise RuntimeError(
            f"render_mode='human' shows the scene in a matplotlib window, which "
            f"matplotlib's backend {backend!r} cannot open (no display?); allowed here: "
            "render_mode='rgb_array' (frames as arrays) or None, or on a machine with a "
            "display an interactive backend, e.g. MPLBACKEND=TkAgg or QtAgg"
        )


def warn_if_windowless() -> bool:
    """Whether pyplot's backend can open a window; where it cannot, a ``UserWarning``
    naming the backend, that nothing will be shown, and how to get frames or a window."""
    backend = windowless_backend()
    if backend is None:
        return True
    warnings.warn(
        f"render_mode='human': matplotlib's backend {backend!r} cannot open a window (no "
        "display?), so this env shows nothing; for frames as arrays use "
        "render_mode='rgb_array', for a window run on a machine with a display with an "
        "interactive backend, e.g. MPLBACKEND=TkAgg or QtAgg",
        UserWarning,
        stacklevel=_callers_level(),
    )
    return False


def _callers_level() -> int:
    """warnings.warn's stacklevel for the user's line that made the env: the first frame
    outside this package and gymnasium (gym.make adds frames of its own)."""
    import sys

    frame: FrameType | None = sys._getframe(2)  # the caller of warn_if_windowless
    level = 2
    while frame is not None:
        module = frame.f_globals.get("__name__", "")
        if module.split(".")[0] not in ("crowdnav_gym", "gymnasium"):
            return level
        frame, level = frame.f_back, level + 1
    return level


class HumanWindow:
    """Shows frames in a pyplot window at ``fps`` frames per second: the env's
    ``render_mode="human"``. ``RuntimeError`` at once where pyplot's backend cannot open
    a window (:func:`check_can_show`), rather than frames drawn where nobody sees them."""

    def __init__(self, fps: float) -> None:
        check_can_show()
        import matplotlib.pyplot as plt

        self._plt = plt
        self.interval = 1.0 / fps
        self.fig = plt.figure("CrowdNav")
        self.ax = self.fig.add_axes((0.0, 0.0, 1.0, 1.0))
        self.ax.set_axis_off()
        self.image: Any = None

    def show(self, frame: np.ndarray) -> None:
        if self.image is None:
            self.image = self.ax.imshow(frame)
            self._plt.show(block=False)
        else:
            self.image.set_data(frame)
        # Draws, and runs the window's event loop for one env step's time: real time.
        self._plt.pause(self.interval)

    def close(self) -> None:
        self._plt.close(self.fig)


def plot_trajectory(
    traj: Trajectory,
    path: str | Path | None = None,
    *,
    label_every: float = 2.0,
    title: str | None = None,
    ax: Axes | None = None,
) -> Figure:
    """Draw a finished episode like the paper's figures; save as PNG when ``path`` is
    given. Circles mark each agent every ``label_every`` seconds, with the time printed
    on agent 0's circles; stars mark goals. Returns the matplotlib Figure.

    Bad input is refused before anything is drawn (``TypeError`` / ``ValueError`` naming
    the argument): ``traj`` that is not a Trajectory (e.g. the uncalled method
    ``env.unwrapped.trajectory``), ``label_every`` that is not a finite number > 0, an
    ``ax`` that is not an Axes, and a ``path`` that is a folder, empty, in a folder
    that does not exist, or neither a path nor a file object."""
    check_trajectory(traj, "plot_trajectory")
    if not is_number(label_every):
        raise TypeError(
            f"plot_trajectory: label_every {label_every!r}; allowed: a finite number > 0 (s)"
        )
    if not (is_finite_number(label_every) and label_every > 0):
        # NaN and inf would fail in int(round(...)); <= 0 would silently label every step.
        raise ValueError(
            f"plot_trajectory: label_every {label_every!r}; allowed: a finite number > 0 (s)"
        )
    if ax is not None:
        _check_ax(ax, "plot_trajectory")
    if path is not None:
        _check_path(path, "plot_trajectory")
    if ax is None:
        fig = Figure(figsize=(5, 5), dpi=110)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
    else:
        # The Figure itself: the axes of a SubFigure give that SubFigure, which cannot
        # be saved and is not the Figure the docstring promises.
        parent: Any = ax.figure
        while isinstance(parent, SubFigure):
            parent = parent.figure
        fig = cast(Figure, parent)
    n = traj.position.shape[1]
    every = max(1, int(round(label_every / traj.dt)))
    draw_obstacles(ax, traj.case.obstacles)
    for i in range(n):
        col = _color(i)
        alive = _alive_until(traj, i)
        p = traj.position[: alive + 1, i]
        ax.plot(p[:, 0], p[:, 1], color=col, lw=1.5)
        marks = list(range(0, alive + 1, every))
        if marks[-1] != alive:
            marks.append(alive)  # the last position, off the label grid
        for t in marks:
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
                ax.text(
                    p[t, 0], p[t, 1], f"{traj.time[t]:.0f}", fontsize=7, ha="center", va="center"
                )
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
