"""Geometry shared by the world (numpy) and the lookahead (torch).

The functions use only operators and methods that numpy arrays and torch tensors share,
so one implementation serves the simulation and the batched value lookahead.
"""

from __future__ import annotations

import math
from functools import cached_property
from typing import Any

import numpy as np

Array = Any  # numpy.ndarray or torch.Tensor

TWO_PI = 2.0 * math.pi
#: Squared relative speed (m^2/s^2) at and below which two points count as at rest: 1e-15
#: m/s moves them 1e-14 m in a 10 s horizon, a few float64 ulps of a metre; any faster
#: motion keeps its own contact and proximity times. Also the floor of the divisors of
#: those times, representable in float32 (the torch lookahead's dtype in training).
REST_SPEED_SQ = 1e-30


def clip(x: Array, lo: float | None, hi: Any) -> Array:
    """``x`` clipped to [lo, hi] (either bound may be None, ``hi`` also an array of
    ``x``'s kind that broadcasts against it) for numpy arrays and
    scalars, torch tensors and Python floats. numpy's own ``clip`` method costs several
    times two plain ufunc calls on the small arrays of a query."""
    if isinstance(x, (np.ndarray, np.generic)):
        if lo is not None:
            x = np.maximum(x, lo)
        return x if hi is None else np.minimum(x, hi)
    if isinstance(x, (int, float)):
        x = x if lo is None else max(x, lo)
        return x if hi is None else min(x, hi)
    if hi is None or isinstance(hi, (int, float)):
        return x.clamp(lo, hi)
    # A tensor upper bound (one per element): torch's clamp takes no mix of a number
    # and a tensor.
    return (x if lo is None else x.clamp(lo, None)).minimum(hi)


def wrap_angle(a: Array) -> Array:
    """Wrap angles (rad) into [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


class RelativeMotion:
    """The quadratic |dp + dv t|^2 = a t^2 + 2 b t + p2 of two points moving linearly,
    (a, b, p2) = (|dv|^2, dp . dv, |dp|^2), and the terms derived from it that
    :func:`min_distance_over_step`, :func:`time_to_contact` and :func:`time_within`
    share, each computed once, on first use. Pass one as their ``motion=`` to share it."""

    def __init__(self, a: Array, b: Array, p2: Array) -> None:
        self.a, self.b, self.p2 = a, b, p2

    @cached_property
    def neg_b(self) -> Array:
        return -self.b

    @cached_property
    def b2(self) -> Array:
        return self.b * self.b

    @cached_property
    def a_safe(self) -> Array:
        """``a`` kept off zero, as a divisor (the floor is :attr:`moving`'s)."""
        return clip(self.a, REST_SPEED_SQ, None)

    @cached_property
    def moving(self) -> Array:
        """Relative motion to speak of: faster than 1e-15 m/s (``REST_SPEED_SQ``)."""
        return self.a > REST_SPEED_SQ


def relative_motion(dpx: Array, dpy: Array, dvx: Array, dvy: Array) -> RelativeMotion:
    """The :class:`RelativeMotion` of relative position ``dp`` and velocity ``dv``."""
    return RelativeMotion(dvx * dvx + dvy * dvy, dpx * dvx + dpy * dvy, dpx * dpx + dpy * dpy)


def min_distance_over_step(
    dpx: Array,
    dpy: Array,
    dvx: Array,
    dvy: Array,
    dt: float,
    motion: RelativeMotion | None = None,
) -> Array:
    """Least centre distance (m) of two points moving linearly over one step.

    ``dp`` is the relative position at the start of the step (m), ``dv`` the relative
    velocity held over the step (m/s). The distance ``|dp + dv t|`` is minimised over
    ``t in [0, dt]``, so a pass-through between the two sampled positions is caught.
    ``motion``: see :class:`RelativeMotion`.
    """
    m = motion if motion is not None else relative_motion(dpx, dpy, dvx, dvy)
    # t* = -pv / vv clipped to [0, dt]; vv == 0 implies pv == 0, hence t* = 0.
    t = clip(m.neg_b / m.a_safe, 0.0, dt)
    x = dpx + dvx * t
    y = dpy + dvy * t
    return (x * x + y * y) ** 0.5


def segment_fraction(px: Array, py: Array, dx: Array, dy: Array, gx: Array, gy: Array) -> Array:
    """Fraction in [0, 1] along the segment ``p -> p + d`` of its point nearest ``g``."""
    dd = dx * dx + dy * dy
    return clip(((gx - px) * dx + (gy - py) * dy) / clip(dd, 1e-18, None), 0.0, 1.0)


def disc_entry_fraction(
    px: Array, py: Array, dx: Array, dy: Array, gx: Array, gy: Array, radius: float
) -> Array:
    """Fraction in [0, 1] along the segment ``p -> p + d`` at which it first comes within
    ``radius`` of ``g``: 0 when ``p`` already is; where the segment never does, the
    fraction of its point nearest ``g`` (:func:`segment_fraction`)."""
    rx, ry = gx - px, gy - py
    dd = clip(dx * dx + dy * dy, 1e-18, None)
    along = rx * dx + ry * dy
    # The smaller root of |s d - r|^2 = radius^2.
    disc = clip(along * along - dd * (rx * rx + ry * ry - radius * radius), 0.0, None)
    return clip((along - disc**0.5) / dd, 0.0, 1.0)


def segment_meets_box(
    px: Array,
    py: Array,
    dx: Array,
    dy: Array,
    duration: Array,
    x_bounds: tuple[Array, Array],
    y_bounds: tuple[Array, Array],
) -> Array:
    """Whether the point ``p + d t`` comes into the closed box ``x_bounds`` x
    ``y_bounds`` for some ``t`` in [0, ``duration``] (numpy or torch; ``duration`` and
    the bounds numbers or arrays that broadcast). Along each axis the point is within the box's
    band between two times; the box is met where the two spans and [0, duration]
    overlap. A negligible rate keeps its sign off zero (as :func:`_off_zero` does), so a
    point at rest along an axis is within the band at all times or at none."""
    enter_x, leave_x = _band_times(px, dx, *x_bounds)
    enter_y, leave_y = _band_times(py, dy, *y_bounds)
    enter = clip(_maximum(enter_x, enter_y), 0.0, None)
    return enter <= _minimum(_minimum(leave_x, leave_y), duration)


def _band_times(p: Array, rate: Array, lo: Array, hi: Array) -> tuple[Array, Array]:
    """The times between which ``p + rate t`` lies within [lo, hi]."""
    inv = 1.0 / _off_zero(rate)
    a, b = (lo - p) * inv, (hi - p) * inv
    return _minimum(a, b), _maximum(a, b)


def point_segment_distance(
    px: Array, py: Array, dx: Array, dy: Array, gx: Array, gy: Array
) -> Array:
    """Distance (m) from point ``g`` to the segment from ``p`` to ``p + d``."""
    s = segment_fraction(px, py, dx, dy, gx, gy)
    x = px + dx * s - gx
    y = py + dy * s - gy
    return (x * x + y * y) ** 0.5


def _reach_quadratic(
    dpx: Array, dpy: Array, dvx: Array, dvy: Array, reach: Array, motion: RelativeMotion | None
) -> tuple[RelativeMotion, Array, Array]:
    """|dp + dv t|^2 - reach^2 = a t^2 + 2 b t + c: the motion, c and the discriminant
    b^2 - a c."""
    m = motion if motion is not None else relative_motion(dpx, dpy, dvx, dvy)
    c = m.p2 - reach * reach
    return m, c, m.b2 - m.a * c


def _numpy(x: Array) -> bool:
    return isinstance(x, (np.ndarray, np.generic, int, float))


def _off_zero(q: Array) -> Array:
    """``q`` moved ``REST_SPEED_SQ`` away from zero, sign kept: a divisor that is never
    zero, and unchanged wherever it is not negligible."""
    if _numpy(q):
        return q + np.copysign(REST_SPEED_SQ, q)
    return q + ((q >= 0) * 2.0 - 1.0) * REST_SPEED_SQ


def _minimum(x: Array, y: Array) -> Array:
    return np.minimum(x, y) if _numpy(x) else x.minimum(y)


def _maximum(x: Array, y: Array) -> Array:
    return np.maximum(x, y) if _numpy(x) else x.maximum(y)


def time_to_contact(
    dpx: Array,
    dpy: Array,
    dvx: Array,
    dvy: Array,
    reach: Array,
    horizon: float,
    motion: RelativeMotion | None = None,
) -> Array:
    """Earliest time (s) in [0, horizon] at which two points moving linearly come within
    ``reach`` (m) of each other; ``horizon`` + 1 where they never do. ``dp`` relative
    position (m), ``dv`` relative velocity (m/s); ``motion`` see :class:`RelativeMotion`."""
    m, c, disc = _reach_quadratic(dpx, dpy, dvx, dvy, reach, motion)
    # The smaller root (-b - sqrt(disc)) / a, approaching (b < 0), in the form
    # c / (-b + sqrt(disc)), which has no cancellation: with a relative speed of 1e-11
    # m/s the other form loses every digit, and it needs no division by a. Where b >= 0
    # the divisor may vanish; it is kept positive, and the root is not used there.
    root = c / clip(m.neg_b + clip(disc, 0.0, None) ** 0.5, REST_SPEED_SQ, None)
    hit = (disc >= 0.0) & (m.b < 0.0) & (root <= horizon)
    never = horizon + 1.0
    t = root * hit + never * ~hit
    return t * (c > 0.0)  # already within reach: contact at t = 0


def time_within(
    dpx: Array,
    dpy: Array,
    dvx: Array,
    dvy: Array,
    reach: Array,
    horizon: float,
    motion: RelativeMotion | None = None,
) -> Array:
    """How long (s) within [0, horizon] two points moving linearly stay closer than
    ``reach`` (m): the length of the interval where |dp + dv t| < reach. ``dp`` relative
    position (m), ``dv`` relative velocity (m/s); ``motion`` see :class:`RelativeMotion`."""
    m, c, disc = _reach_quadratic(dpx, dpy, dvx, dvy, reach, motion)
    # The roots as q / a and c / q with q = -(b + sign(b) sqrt(disc)), which has no
    # cancellation: the textbook (-b -+ sqrt(disc)) / a loses every digit of one root when
    # the relative speed is tiny, e.g. 1e-11 m/s from the edge of the reach.
    half = clip(disc, 0.0, None) ** 0.5
    q = -(m.b + (np.copysign(half, m.b) if _numpy(half) else half.copysign(m.b)))
    r1, r2 = q / m.a_safe, c / _off_zero(q)
    enter = clip(_minimum(r1, r2), 0.0, horizon)
    leave = clip(_maximum(r1, r2), 0.0, horizon)
    moving = m.moving
    within = (leave - enter) * (moving & (disc > 0.0))
    if bool(moving.all()):  # the usual case; the term below adds zeros
        return within
    # At rest relative to each other: close for the whole horizon, or never.
    return within + horizon * (~moving & (c < 0.0))
