"""Known answers for the pictures of crowdnav_gym.render, worked out by hand: the
limits, colours and pixels of a live frame (FrameRenderer), the circles, labels, ticks,
stars and limits of an episode's figure (plot_trajectory), and the refusals of bad
drawing arguments. The scenes are small and hand-made, so every expected number can be
checked with pencil and paper against the comments."""

from __future__ import annotations

import math
import warnings

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.patches import Circle, FancyArrow, Polygon

from crowdnav_gym import maps, render
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.crowd import NonCooperative
from crowdnav_gym.render import (
    COLORS,
    MAX_SIZE_PX,
    FrameRenderer,
    draw_obstacles,
    plot_trajectory,
)
from crowdnav_gym.scenarios import Case
from crowdnav_gym.world import Trajectory, World

BLUE = (31, 119, 180)  # tab10[0], agent 0 (0.1216, 0.4667, 0.7059) * 255
ORANGE = (255, 127, 14)  # tab10[1], agent 1


def _blend(rgb: tuple[int, int, int], alpha: float) -> np.ndarray:
    """``rgb`` drawn with ``alpha`` over the white frame."""
    return alpha * np.array(rgb, dtype=float) + (1.0 - alpha) * 255.0


# --- FrameRenderer ---------------------------------------------------------------------

#: Agent 0 (r 0.3) from (0, 0) east to (6, 0); agent 1 (r 0.5) from (6, 2) west to (0, 2).
#: Wider than tall, so swapped axes or a wrong half-width show in the limits.
FRAME_CASE = Case([[0.0, 0.0], [6.0, 2.0]], [[6.0, 0.0], [0.0, 2.0]], [0.3, 0.5], [1.0, 1.0])


def _frame(world: World, size: int = 480) -> tuple[FrameRenderer, np.ndarray]:
    renderer = FrameRenderer(size)
    return renderer, renderer.draw(world)


def _pixel(renderer: FrameRenderer, frame: np.ndarray, x: float, y: float) -> np.ndarray:
    """The frame's pixel under the scene point (x, y) m (rows count down from the top)."""
    px, py = renderer.ax.transData.transform((x, y))
    return frame[int(frame.shape[0] - py), int(px)].astype(float)


def test_a_frames_limits_are_the_squared_extent_of_starts_and_goals_plus_a_margin():
    """Points span x 0..6, y 0..2; margin 1 + the largest radius 0.5 = 1.5 m gives
    x -1.5..7.5 (9 m) and y -1.5..3.5 (5 m); squared on the larger, 9 m about the
    centre (3, 1): x -1.5..7.5, y -3.5..5.5."""
    renderer, frame = _frame(World(CrowdNavConfig(num_agents=2), FRAME_CASE))
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    assert renderer.ax.get_xlim() == pytest.approx((-1.5, 7.5))
    assert renderer.ax.get_ylim() == pytest.approx((-3.5, 5.5))
    assert renderer.ax.get_title() == "t = 0.0 s"


def test_a_frames_limits_take_in_the_obstacles():
    """A box centred (3, -6), 2 x 2 m, adds y down to -7: points x 0..6, y -7..2, margin
    1.5: x -1.5..7.5 (9), y -8.5..3.5 (12); squared on 12 about (3, -2.5)."""
    case = Case(
        FRAME_CASE.start,
        FRAME_CASE.goal,
        FRAME_CASE.radius,
        FRAME_CASE.v_pref,
        obstacles=(maps.box(3.0, -6.0, 2.0, 2.0),),
    )
    renderer, frame = _frame(World(CrowdNavConfig(num_agents=2), case))
    assert renderer.ax.get_xlim() == pytest.approx((-3.0, 9.0))
    assert renderer.ax.get_ylim() == pytest.approx((-8.5, 3.5))
    # The box is drawn, filled grey (0.35 at alpha 0.8 over white: 0.48 * 255 = 122).
    [box] = [p for p in renderer.ax.patches if type(p) is Polygon]  # not the arrow
    assert box.get_xy()[:4].tolist() == [[2.0, -7.0], [4.0, -7.0], [4.0, -5.0], [2.0, -5.0]]
    assert _pixel(renderer, frame, 3.0, -6.0) == pytest.approx([122.4] * 3, abs=3)


def test_agent_0_is_a_filled_blue_disc_and_agent_1_an_orange_ring():
    """Agent 0's disc is filled with tab10[0] at alpha 0.9, agent 1's is only a ring of
    tab10[1]; each goal is a star of its agent's colour; each heading a black line from
    the centre to the rim (agent 0 faces east, agent 1 west)."""
    renderer, frame = _frame(World(CrowdNavConfig(num_agents=2), FRAME_CASE))
    # Inside agent 0's disc, behind its heading line: blue at 0.9 over white.
    assert _pixel(renderer, frame, -0.15, 0.0) == pytest.approx(_blend(BLUE, 0.9), abs=3)
    assert _pixel(renderer, frame, 0.0, 0.15) == pytest.approx(_blend(BLUE, 0.9), abs=3)
    # On agent 0's heading line, half way to the rim: black.
    assert _pixel(renderer, frame, 0.15, 0.0).max() < 60
    # Inside agent 1's ring, off its heading line: the white background.
    assert _pixel(renderer, frame, 6.0, 2.25) == pytest.approx([255.0] * 3, abs=1)
    assert _pixel(renderer, frame, 6.0, 1.75) == pytest.approx([255.0] * 3, abs=1)
    # On agent 1's heading line (west of its centre): black.
    assert _pixel(renderer, frame, 5.75, 2.0).max() < 60
    # The goals' stars, full colour: agent 0's at (6, 0), agent 1's at (0, 2).
    assert _pixel(renderer, frame, 6.0, 0.0) == pytest.approx(BLUE, abs=3)
    assert _pixel(renderer, frame, 0.0, 2.0) == pytest.approx(ORANGE, abs=3)
    # Nothing at the scene's centre.
    assert _pixel(renderer, frame, 3.0, 1.0) == pytest.approx([255.0] * 3, abs=1)
    # The artists behind those pixels: stars at the goals, heading lines to the rims.
    ax = renderer.ax
    stars = [
        (line.get_xydata().tolist(), line.get_color())
        for line in ax.lines
        if line.get_marker() == "*"
    ]
    assert stars == [([[6.0, 0.0]], COLORS[0]), ([[0.0, 2.0]], COLORS[1])]
    heads = [line for line in ax.lines if line.get_marker() != "*"]
    assert [h.get_xydata().tolist() for h in heads] == [[[0, 0], [0.3, 0]], [[6, 2], [5.5, 2]]]
    assert [h.get_linewidth() for h in heads] == [2.0, 1.0]
    discs = [p for p in ax.patches if isinstance(p, Circle)]
    assert [(tuple(d.center), d.radius, d.get_fill()) for d in discs] == [
        ((0.0, 0.0), 0.3, True),
        ((6.0, 2.0), 0.5, False),
    ]


def test_an_agent_out_of_the_scene_is_drawn_faint():
    """An inactive agent's disc has alpha 0.3: agent 0 inactive shows blue at 0.3 over
    white (188, 214, 233) where it was blue at 0.9 (53, 133, 187)."""
    world = World(CrowdNavConfig(num_agents=2), FRAME_CASE)
    world.active[0] = False
    renderer, frame = _frame(world)
    assert _pixel(renderer, frame, -0.15, 0.0) == pytest.approx(_blend(BLUE, 0.3), abs=3)
    assert [p.get_alpha() for p in renderer.ax.patches] == [0.3, 0.9]


def test_a_later_frame_shows_the_agents_where_they_are_and_the_time():
    """Both agents go straight at 1 m/s: after 5 steps of 0.1 s agent 0 is at (0.5, 0)
    and agent 1 at (5.5, 2); the title reads the time to 0.1 s."""
    world = World(CrowdNavConfig(num_agents=2), FRAME_CASE)
    crowd = NonCooperative()
    for _ in range(5):
        world.step(crowd.velocities(world, np.arange(world.n)))
    renderer, frame = _frame(world)
    assert renderer.ax.get_title() == "t = 0.5 s"
    assert _pixel(renderer, frame, 0.35, 0.0) == pytest.approx(_blend(BLUE, 0.9), abs=3)
    assert _pixel(renderer, frame, -0.15, 0.0) == pytest.approx([255.0] * 3, abs=1)
    # The limits stay the case's, not the agents' positions of the moment.
    assert renderer.ax.get_xlim() == pytest.approx((-1.5, 7.5))


def test_the_vehicles_heading_arrow_is_drawn_for_a_vehicle_only():
    """With a differential-drive agent 0 (facing east, r 0.3) an arrow starts at its rim
    (0.3, 0) and runs east 0.6 r = 0.18 m plus its head (1.5 * 3 * 0.03 = 0.135 m) to
    x = 0.615, within the head's half-width 0.045 m of y = 0. A holonomic agent has none."""
    holo, _ = _frame(World(CrowdNavConfig(num_agents=2), FRAME_CASE), 64)
    assert not [p for p in holo.ax.patches if isinstance(p, FancyArrow)]
    world = World(CrowdNavConfig(num_agents=2, vehicle="diff_drive"), FRAME_CASE)
    renderer, _ = _frame(world, 64)
    [arrow] = [p for p in renderer.ax.patches if isinstance(p, FancyArrow)]
    v = arrow.get_path().vertices
    assert v[:, 0].min() == pytest.approx(0.3) and v[:, 0].max() == pytest.approx(0.615)
    assert np.abs(v[:, 1]).max() == pytest.approx(0.045)


def test_frame_renderer_takes_sizes_up_to_agg_limit():
    """1 and 2**16 - 1 pixels are allowed (the figure is only made, not drawn, here);
    2**16 is Agg's limit and is refused."""
    assert FrameRenderer(MAX_SIZE_PX).fig.bbox.width == pytest.approx(MAX_SIZE_PX)
    assert FrameRenderer(1).fig.bbox.height == pytest.approx(1)
    with pytest.raises(ValueError, match=r"size_px 65536; allowed: a number of pixels"):
        FrameRenderer(MAX_SIZE_PX + 1)


def test_a_frame_is_square_of_its_size_in_pixels():
    world = World(CrowdNavConfig(num_agents=2), FRAME_CASE)
    assert _frame(world, 100)[1].shape == (100, 100, 3)
    assert _frame(world, 37)[1].shape == (37, 37, 3)


# --- plot_trajectory -------------------------------------------------------------------


def hand_trajectory(obstacles: bool = True, turn: float = 0.1) -> Trajectory:
    """9 steps of 0.5 s (t 0..4 s). Agent 0 (r 0.3) goes east 0.5 m a step from (0, 0)
    to (4, 0), turning left ``turn`` rad a step, in the scene to the end (goal (5, 0) not
    reached). Agent 1 (r 0.5) goes west from (4, 2) and collides at step 5, at (1.5, 2);
    out of the scene from then on. Obstacles, unless left out: a 1 m box centred (2, -3)
    and a wall from (-2, 5) to (-2, 6)."""
    steps = 9
    t = np.arange(steps)
    pos = np.zeros((steps, 2, 2))
    pos[:, 0, 0] = 0.5 * t
    pos[:, 1, 0] = 4.0 - 0.5 * np.minimum(t, 5)
    pos[:, 1, 1] = 2.0
    active = np.ones((steps, 2), dtype=bool)
    active[5:, 1] = False
    heading = np.zeros((steps, 2))
    heading[:, 0] = turn * t
    heading[:, 1] = np.pi
    case = Case(
        [[0.0, 0.0], [4.0, 2.0]],
        [[5.0, 0.0], [0.0, 2.0]],
        [0.3, 0.5],
        [1.0, 1.0],
        "hand",
        obstacles=(maps.box(2.0, -3.0, 1.0, 1.0), maps.segment((-2.0, 5.0), (-2.0, 6.0)))
        if obstacles
        else (),
    )
    return Trajectory(
        time=0.5 * t,
        position=pos,
        velocity=np.zeros((steps, 2, 2)),
        heading=heading,
        active=active,
        case=case,
        reached=np.array([False, False]),
        collided=np.array([False, True]),
        time_to_goal=np.full(2, np.nan),
        dt=0.5,
    )


@pytest.fixture(scope="module")
def traj() -> Trajectory:
    return hand_trajectory()


def _circles(ax, radius: float) -> list[tuple[float, float]]:
    return [tuple(c.center) for c in ax.patches if isinstance(c, Circle) and c.radius == radius]


def test_plot_trajectory_draws_circles_every_label_every_seconds_and_at_the_end(traj):
    """label_every 1.5 s is 3 steps of 0.5 s. Agent 0, in the scene to step 8: circles at
    steps 0, 3, 6 and its last, 8 (x 0, 1.5, 3, 4). Agent 1 stopped (collided) at step 5:
    circles at steps 0, 3 and 5 (x 4, 2.5, 1.5), none after."""
    ax = plot_trajectory(traj, label_every=1.5).axes[0]
    assert _circles(ax, 0.3) == [(0.0, 0.0), (1.5, 0.0), (3.0, 0.0), (4.0, 0.0)]
    assert _circles(ax, 0.5) == [(4.0, 2.0), (2.5, 2.0), (1.5, 2.0)]
    circles = [p for p in ax.patches if isinstance(p, Circle)]
    assert all(not c.get_fill() for c in circles)
    # Fading in along the way: 0.35 + 0.65 * step / last step (8 for agent 0, 5 for 1).
    assert [c.get_alpha() for c in circles] == pytest.approx(
        [0.35, 0.59375, 0.8375, 1.0, 0.35, 0.74, 1.0]
    )
    # One colour per agent: tab10 in order.
    assert [tuple(c.get_edgecolor()[:3]) for c in circles] == [COLORS[0]] * 4 + [COLORS[1]] * 3


def test_plot_trajectory_labels_agent_0s_circles_with_their_time_in_seconds(traj):
    """Labels on agent 0's circles at steps 0, 3, 6: 0, 1.5 and 3 s printed to whole
    seconds ("2" for 1.5, rounded half to even); none on the last circle (step 8), which
    is off the 3-step grid, nor on agent 1's."""
    ax = plot_trajectory(traj, label_every=1.5).axes[0]
    assert [(t.get_text(), t.get_position()) for t in ax.texts] == [
        ("0", (0.0, 0.0)),
        ("2", (1.5, 0.0)),
        ("3", (3.0, 0.0)),
    ]


def test_plot_trajectory_ticks_agent_0s_heading_of_each_step_on_its_circles(traj):
    """Agent 0's heading is 0.1 rad per step: at steps 0, 3, 6, 8 a tick from the centre
    0.3 m along 0, 0.3, 0.6 and 0.8 rad."""
    ax = plot_trajectory(traj, label_every=1.5).axes[0]
    ticks = [
        line.get_xydata()
        for line in ax.lines
        if len(line.get_xydata()) == 2 and line.get_color() == COLORS[0]
    ]
    want = []
    for step in (0, 3, 6, 8):
        x, h = 0.5 * step, 0.1 * step
        want.append([[x, 0.0], [x + 0.3 * math.cos(h), 0.3 * math.sin(h)]])
    assert np.allclose(np.array(ticks), np.array(want))


def test_plot_trajectory_draws_paths_goals_and_the_collision(traj):
    """Agent 0's path is its 9 positions; agent 1's ends at its collision (6 positions).
    Stars at the goals (5, 0) and (0, 2) in the agents' colours; a red x where agent 1
    collided, (1.5, 2), and none for agent 0."""
    ax = plot_trajectory(traj, label_every=1.5).axes[0]
    paths = [line for line in ax.lines if len(line.get_xydata()) > 2]
    assert [len(p.get_xydata()) for p in paths] == [9, 6]
    assert paths[0].get_xydata()[-1].tolist() == [4.0, 0.0]
    assert paths[1].get_xydata()[-1].tolist() == [1.5, 2.0]
    assert [p.get_color() for p in paths] == [COLORS[0], COLORS[1]]
    stars = [
        (line.get_xydata().tolist(), line.get_color())
        for line in ax.lines
        if line.get_marker() == "*"
    ]
    assert stars == [([[5.0, 0.0]], COLORS[0]), ([[0.0, 2.0]], COLORS[1])]
    crosses = [
        (line.get_xydata().tolist(), line.get_color())
        for line in ax.lines
        if line.get_marker() == "x"
    ]
    assert crosses == [([[1.5, 2.0]], "red")]


def test_plot_trajectory_draws_the_obstacles_and_fits_them_in_its_limits(traj):
    """Points: positions x 0..4, y 0..2, goals (5, 0), (0, 2), the box's corners
    (1.5..2.5, -3.5..-2.5) and the wall (-2, 5..6): x -2..5, y -3.5..6. Margin
    0.5 + the largest radius 0.5 = 1: x -3..6 (9 m), y -4.5..7 (11.5 m); squared on 11.5
    about (1.5, 1.25): x -4.25..7.25, y -4.5..7."""
    fig = plot_trajectory(traj, label_every=1.5)
    ax = fig.axes[0]
    assert ax.get_xlim() == pytest.approx((-4.25, 7.25))
    assert ax.get_ylim() == pytest.approx((-4.5, 7.0))
    assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_title()) == ("x (m)", "y (m)", "")
    [box] = [p for p in ax.patches if type(p) is Polygon]
    assert box.get_xy()[:4].tolist() == [[1.5, -3.5], [2.5, -3.5], [2.5, -2.5], [1.5, -2.5]]
    walls = [line.get_xydata().tolist() for line in ax.lines if line.get_color() == "0.35"]
    assert walls == [[[-2.0, 5.0], [-2.0, 6.0]]]


def test_plot_trajectory_sets_a_title_only_when_given_one(traj):
    assert plot_trajectory(traj, title="passing").axes[0].get_title() == "passing"
    assert plot_trajectory(traj, title=None).axes[0].get_title() == ""


def test_plot_trajectory_rounds_label_every_to_whole_steps(traj):
    """1.3 s is 2.6 steps of 0.5 s: rounded to 3, as 1.5 s is (not cut to 2). 0.1 s is
    0.2 steps: at least 1, a circle and a label at every step, agent 0's 9 (its last
    step is on the grid, so it is drawn once, not again as the last)."""
    ax = plot_trajectory(traj, label_every=1.3).axes[0]
    assert _circles(ax, 0.3) == [(0.0, 0.0), (1.5, 0.0), (3.0, 0.0), (4.0, 0.0)]
    ax = plot_trajectory(traj, label_every=0.1).axes[0]
    assert _circles(ax, 0.3) == [(0.5 * k, 0.0) for k in range(9)]
    assert [t.get_text() for t in ax.texts] == ["0", "0", "1", "2", "2", "2", "3", "4", "4"]


def test_plot_trajectory_draws_on_the_axes_it_is_given_and_returns_their_figure(traj):
    """On a given subplot: its Figure back, nothing else added, the circles of the default
    label_every 2 s (4 steps: x 0, 2, 4). Its own figure otherwise: 5 x 5 in at 110 dpi."""
    fig = Figure()
    ax = fig.add_subplot(1, 2, 2)
    assert plot_trajectory(traj, ax=ax) is fig
    assert len(fig.axes) == 1 and _circles(ax, 0.3) == [(0, 0), (2, 0), (4, 0)]
    own = plot_trajectory(traj)
    assert tuple(own.get_size_inches()) == (5.0, 5.0) and own.dpi == 110


def test_plot_trajectory_on_a_subfigures_axes_returns_and_saves_the_figure(traj, tmp_path):
    """The axes of a SubFigure (nested two deep) belong to the root Figure: that is
    returned, and saved to ``path``; a SubFigure has no savefig."""
    root = Figure()
    inner = root.subfigures(1, 2)[0].subfigures(2, 1)[1]
    ax = inner.add_subplot(1, 1, 1)
    assert plot_trajectory(traj, ax=ax) is root
    path = tmp_path / "episode.png"
    assert plot_trajectory(traj, path, ax=ax) is root
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_closed_frame_renderer_refuses_to_draw():
    """close() frees the figure; a draw after it would give a blank frame."""
    renderer, frame = _frame(World(CrowdNavConfig(num_agents=2), FRAME_CASE), 64)
    assert frame.min() < 255  # the scene was drawn
    renderer.close()
    with pytest.raises(RuntimeError, match="closed; make a new FrameRenderer"):
        renderer.draw(World(CrowdNavConfig(num_agents=2), FRAME_CASE))


def test_an_agent_in_the_scene_to_the_end_is_drawn_to_its_last_step():
    """A one-agent run of 4 steps (0.5 s) that never leaves the scene: path and circles
    run to step 3 (x 3), with label_every 1 s every 2 steps: circles at 0, 2 and 3."""
    steps = 4
    pos = np.zeros((steps, 1, 2))
    pos[:, 0, 0] = np.arange(steps, dtype=float)
    traj = Trajectory(
        time=0.5 * np.arange(steps),
        position=pos,
        velocity=np.zeros((steps, 1, 2)),
        heading=np.zeros((steps, 1)),
        active=np.ones((steps, 1), dtype=bool),
        case=Case([[0.0, 0.0]], [[5.0, 0.0]], [0.3], [1.0]),
        reached=np.array([False]),
        collided=np.array([False]),
        time_to_goal=np.array([np.nan]),
        dt=0.5,
    )
    ax = plot_trajectory(traj, label_every=1.0).axes[0]
    assert _circles(ax, 0.3) == [(0.0, 0.0), (2.0, 0.0), (3.0, 0.0)]
    assert len(ax.lines[0].get_xydata()) == 4


# --- refusals --------------------------------------------------------------------------


def test_draw_obstacles_refuses_a_string_as_a_sequence_of_polygons():
    """A string is iterable but is no sequence of polygons: a TypeError naming it, not a
    complaint about its first character."""
    ax = Figure().add_subplot(1, 1, 1)
    with pytest.raises(TypeError, match=r"polygons is str 'box'; allowed: a sequence"):
        draw_obstacles(ax, "box")
    with pytest.raises(TypeError, match=r"polygons is bytes b'box'; allowed: a sequence"):
        draw_obstacles(ax, b"box")
    assert not ax.patches and not ax.lines


def test_draw_obstacles_draws_walls_as_lines_and_polygons_as_patches():
    """Two vertices make a wall (a line); three or more a filled polygon, even a
    triangle."""
    ax = Figure().add_subplot(1, 1, 1)
    draw_obstacles(ax, [[(0, 0), (1, 0), (0, 1)], [(2, 0), (2, 1)]])
    assert [p.get_xy()[:3].tolist() for p in ax.patches] == [[[0, 0], [1, 0], [0, 1]]]
    assert [line.get_xydata().tolist() for line in ax.lines] == [[[2, 0], [2, 1]]]
    assert ax.lines[0].get_linewidth() == 3 and ax.patches[0].get_alpha() == 0.8


# --- HumanWindow -----------------------------------------------------------------------


def test_the_window_shows_each_frame_for_one_over_fps_seconds(monkeypatch):
    """At 4 frames per second each frame is shown for 0.25 s (the env's 10 fps gives
    0.1 s, which the env's own test pins); the second frame replaces the first."""
    # Agg taken as a backend that can show, and pyplot's pause recorded, not waited.
    monkeypatch.setattr(render, "_non_interactive_backends", set)
    pauses = []
    monkeypatch.setattr(plt, "pause", pauses.append)
    window = render.HumanWindow(4)
    first = np.zeros((8, 8, 3), dtype=np.uint8)
    second = np.full((8, 8, 3), 200, dtype=np.uint8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # Agg's "cannot be shown"
        window.show(first)
        window.show(second)
    assert pauses == [0.25, 0.25]
    assert np.array_equal(window.image.get_array(), second)
    number = window.fig.number
    window.close()
    assert not plt.fignum_exists(number)
