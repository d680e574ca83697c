"""Agent 0's vehicle: holonomic or differential drive, simulated with pymunk.

Both are used by :class:`crowdnav_gym.world.World` only when the scene has static
obstacles or the vehicle is a differential drive; the plain holonomic world without
obstacles moves agent 0 with the crowd, in numpy, as before.

Differential drive
    State: position (m), heading theta (rad), forward speed v (m/s) and turn rate
    omega (rad/s). Commands (v, omega) are kept within the box |v| <= max_linear_speed,
    |omega| <= max_angular_speed and the wheel-speed diamond
    |v| + |omega| * wheel_base / 2 <= max_wheel_speed (the rim speed of each wheel is
    v +- omega * b / 2). Each substep of length h the state moves toward the command
    with |dv| <= max_linear_accel h and |d omega| <= max_angular_accel h, and stays in
    the diamond (:func:`accelerate`). The body then moves at v along its heading and
    turns at omega for h.

Velocity controller (:func:`track_velocity`)
    The env's actions and the value policies speak in velocity vectors u (m/s). The
    controller turns one into a command, every substep:

    - omega = sign(e) * min(max_angular_speed, |e| / dt, sqrt(2 max_angular_accel |e|))
      for the heading error e = wrap(angle(u) - theta): as fast as allowed, reaching
      the heading within one env step, and no faster than what the angular acceleration
      limit can still brake to zero at the target heading (no overshoot; the square
      root is corrected for braking in substeps);
    - v = |u| max(cos e, 0): the projection of u on the heading, which is the forward
      velocity closest to u (least squares) and is 0 for errors beyond 90 deg, where the
      vehicle turns on the spot rather than drive away from where it was sent;
    - v is lowered to fit the wheel-speed diamond (turning has priority, so a large
      heading error is corrected first, after which speed comes back).

    The stop action (u = 0) commands (0, 0): brake to a halt.

The action mask's rollouts (:meth:`DiffDriveVehicle.stopping_paths`) run in the optional
compiled kernel ``crowdnav_gym/_vehicle_kernel.c`` (see ``setup.py``) where it is built,
with the numpy path's values bit for bit; the numpy path runs where it is not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import ModuleType

import numpy as np

from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.maps import Polygons
from crowdnav_gym.physics import ObstacleSpace, substeps_for
from crowdnav_gym.raycast import point_edge_distance

_vehicle_kernel: ModuleType | None  # None where it is not built (or set so by tests)
try:  # the compiled stopping paths (setup.py); without it the numpy path, same results
    from crowdnav_gym import _vehicle_kernel
except ImportError:  # pragma: no cover - depends on the install
    _vehicle_kernel = None

_TWO_PI = 2.0 * math.pi


def _wrap(a: float) -> float:
    return (a + math.pi) % _TWO_PI - math.pi


@dataclass(frozen=True)
class DiffDriveLimits:
    """Limits of a differential-drive vehicle (see the config fields of the same
    meaning): speeds in m/s and rad/s, accelerations in m/s^2 and rad/s^2, wheel base
    in m."""

    max_speed: float = 1.2
    max_angular_speed: float = 2.0
    max_accel: float = 1.0
    max_angular_accel: float = 4.0
    wheel_base: float = 0.5
    max_wheel_speed: float = 1.6

    @classmethod
    def from_config(cls, config: CrowdNavConfig) -> DiffDriveLimits:
        return cls(
            config.max_linear_speed,
            config.max_angular_speed,
            config.max_linear_accel,
            config.max_angular_accel,
            config.wheel_base,
            config.max_wheel_speed,
        )

    def clip_command(self, v: float, omega: float) -> tuple[float, float]:
        """The command (m/s, rad/s) within the speed box and the wheel diamond; speed
        gives way to turning."""
        omega = min(max(omega, -self.max_angular_speed), self.max_angular_speed)
        spin = 2.0 * self.max_wheel_speed / self.wheel_base  # both wheels at full rim speed
        omega = min(max(omega, -spin), spin)
        room = self.max_wheel_speed - abs(omega) * self.wheel_base / 2.0
        top = min(self.max_speed, room)
        return min(max(v, -top), top), omega


def track_velocity(
    ux: float, uy: float, theta: float, limits: DiffDriveLimits, dt: float, h: float = 0.0
) -> tuple[float, float]:
    """The controller's command (v m/s, omega rad/s) that steers toward the world
    velocity (ux, uy) (m/s) from heading ``theta`` (rad); ``dt`` (s) is the env step
    within which the heading is to be reached, ``h`` (s) the substep the command is
    held for. See the module docstring."""
    speed = math.hypot(ux, uy)
    if speed < 1e-9:
        return 0.0, 0.0
    e = _wrap(math.atan2(uy, ux) - theta)
    # Braking in substeps of h turns omega^2 / (2 alpha) + omega h / 2 before stopping:
    # the largest omega that still stops at the target heading.
    alpha = limits.max_angular_accel
    brake = alpha * (math.sqrt(0.25 * h * h + 2.0 * abs(e) / alpha) - 0.5 * h)
    rate = min(limits.max_angular_speed, abs(e) / dt, brake)
    omega = math.copysign(rate, e)
    return limits.clip_command(speed * max(math.cos(e), 0.0), omega)


def accelerate(
    v: float, omega: float, v_cmd: float, omega_cmd: float, h: float, limits: DiffDriveLimits
) -> tuple[float, float]:
    """State (v, omega) after ``h`` s of moving toward the command (v m/s, omega rad/s)
    within both acceleration limits, staying inside the wheel-speed diamond.

    Each component moves toward its command by at most its acceleration limit times h;
    independently, so that braking a turn is never slowed by a speed change. If the
    result leaves the diamond, the speed gives way (within its own limit), and if that
    is not enough, the turn rate's change is cut short at the diamond's edge (never
    beyond the current rate, which is inside it)."""
    step_w = limits.max_angular_accel * h
    step_v = limits.max_accel * h
    omega_new = omega + min(max(omega_cmd - omega, -step_w), step_w)
    v_new = v + min(max(v_cmd - v, -step_v), step_v)
    half_b = limits.wheel_base / 2.0
    if abs(v_new) + abs(omega_new) * half_b > limits.max_wheel_speed:
        allowed = limits.max_wheel_speed - abs(omega_new) * half_b
        lowest = max(abs(v) - step_v, 0.0)
        sign = 1.0 if v_new >= 0.0 else -1.0
        if allowed >= lowest:
            v_new = sign * allowed
        else:
            v_new = sign * lowest
            top = (limits.max_wheel_speed - lowest) / half_b
            omega_new = min(max(omega_new, -top), top)
    return v_new, omega_new


# The mask's rollouts (:meth:`DiffDriveVehicle.stopping_paths`) run the controller and
# the acceleration model over every candidate action at once. These are the array forms
# of track_velocity (with clip_command) and accelerate, the same arithmetic element by
# element (a test holds them equal), kept apart because the vehicle's own loop of one
# command at a time runs several times faster on Python floats than on 1-element arrays.
# np.minimum / np.maximum stand in for np.clip, which costs several times more per call
# on arrays of this size.


def _track(
    head: np.ndarray,
    speed: np.ndarray,
    on: np.ndarray | float,
    theta: np.ndarray,
    limits: DiffDriveLimits,
    dt: float,
    h: float,
) -> tuple[np.ndarray, np.ndarray]:
    """track_velocity's commands toward velocities of direction ``head`` (rad) and
    ``speed`` (m/s) from headings ``theta`` (rad); ``on`` is 1 where the velocity is
    commanded and 0 where it is the stop command (0, 0), where ``speed`` must be 0."""
    e = (head - theta + math.pi) % _TWO_PI - math.pi
    abs_e = np.abs(e)
    alpha = limits.max_angular_accel
    brake = alpha * (np.sqrt(0.25 * h * h + 2.0 * abs_e / alpha) - 0.5 * h)
    # clip_command's turn-rate bounds, both above the controller's own rate bound.
    bound = min(limits.max_angular_speed, 2.0 * limits.max_wheel_speed / limits.wheel_base)
    rate = np.minimum(np.minimum(abs_e / dt, brake), bound) * on
    top = np.minimum(limits.max_wheel_speed - rate * (limits.wheel_base / 2.0), limits.max_speed)
    v = np.minimum(np.maximum(np.cos(e), 0.0) * speed, top)
    return v, np.copysign(rate, e)


def track_velocities(
    ux: np.ndarray, uy: np.ndarray, theta: np.ndarray, limits: DiffDriveLimits, dt: float, h: float
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`track_velocity` for arrays of world velocities (m/s) and headings (rad):
    the commands (v m/s, omega rad/s), element by element."""
    speed = np.hypot(ux, uy)
    on = (speed >= 1e-9).astype(np.float64)
    return _track(np.arctan2(uy, ux), speed * on, on, theta, limits, dt, h)


def accelerate_all(
    v: np.ndarray,
    omega: np.ndarray,
    v_cmd: np.ndarray,
    omega_cmd: np.ndarray,
    h: float,
    limits: DiffDriveLimits,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`accelerate` for arrays of states and commands, element by element."""
    step_w = limits.max_angular_accel * h
    step_v = limits.max_accel * h
    omega_new = omega + np.minimum(np.maximum(omega_cmd - omega, -step_w), step_w)
    v_new = v + np.minimum(np.maximum(v_cmd - v, -step_v), step_v)
    half_b = limits.wheel_base / 2.0
    over = np.abs(v_new) + np.abs(omega_new) * half_b > limits.max_wheel_speed
    if not over.any():
        return v_new, omega_new
    allowed = limits.max_wheel_speed - np.abs(omega_new) * half_b
    lowest = np.maximum(np.abs(v) - step_v, 0.0)
    sign = np.where(v_new >= 0.0, 1.0, -1.0)
    fits = allowed >= lowest
    v_new = np.where(over, sign * np.where(fits, allowed, lowest), v_new)
    top = (limits.max_wheel_speed - lowest) / half_b
    cut = np.minimum(np.maximum(omega_new, -top), top)
    return v_new, np.where(over & ~fits, cut, omega_new)


class Vehicle:
    """Agent 0 in a pymunk :class:`ObstacleSpace`: ``advance`` moves it for one env step.

    ``pos`` (2,) m and ``heading`` rad are its state after the last call.
    """

    def __init__(
        self,
        polygons: Polygons,
        pos: np.ndarray,
        heading: float,
        radius: float,
        max_speed: float,
        dt: float,
        least_substeps: int,
    ) -> None:
        self.space = ObstacleSpace(polygons, pos, heading, radius)
        self.radius = float(radius)
        self.dt = float(dt)
        self.substeps = substeps_for(max_speed, radius, dt, least_substeps)
        self.h = self.dt / self.substeps
        self.pos = np.array(pos, dtype=np.float64)
        self.heading = float(heading)

    def advance(self, ux: float, uy: float) -> bool:
        """One env step toward the world velocity (ux, uy) (m/s); True if agent 0
        touched a wall (it stops where the contact began)."""
        raise NotImplementedError

    def _sync(self) -> None:
        self.pos[:] = self.space.position
        self.heading = _wrap(self.space.angle)


class HolonomicVehicle(Vehicle):
    """Moves at the commanded velocity, held over the step (the holonomic agent among
    walls)."""

    def advance(self, ux: float, uy: float) -> bool:
        hit = False
        for _ in range(self.substeps):
            if self.space.step(ux, uy, 0.0, self.h):
                hit = True
                break
        self._sync()
        if math.hypot(ux, uy) > 1e-9:
            self.heading = math.atan2(uy, ux)
        return hit


class DiffDriveVehicle(Vehicle):
    """A differential drive with :class:`DiffDriveLimits`, steered by
    :func:`track_velocity` every substep. ``v`` (m/s) and ``omega`` (rad/s) are its
    current forward speed and turn rate."""

    def __init__(self, *args, limits: DiffDriveLimits, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.limits = limits
        self.v = 0.0
        self.omega = 0.0

    def advance(self, ux: float, uy: float) -> bool:
        lim, h, space = self.limits, self.h, self.space
        theta = space.angle
        for _ in range(self.substeps):
            v_cmd, w_cmd = track_velocity(ux, uy, theta, lim, self.dt, h)
            self.command(v_cmd, w_cmd, theta)
            if space.hit:
                break
            theta = space.angle
        self._sync()
        return space.hit

    def stopping_paths(self, velocities: np.ndarray, hold: np.ndarray) -> np.ndarray:
        """(A, S, 2) positions (m) of the vehicle, where it is and then one per substep,
        if it steered toward each world velocity ``velocities[a]`` (m/s, (A, 2)) for
        ``hold[a]`` s ((A,)) from its current state and then braked to a halt: the
        controller and the limits of :meth:`advance`, the body's motion of
        :meth:`command` (first-order, as pymunk integrates it). Rows that halt early
        stay where they halted.

        Computed by the compiled kernel (``crowdnav_gym/_vehicle_kernel.c``) where it is
        built, by :meth:`_stopping_paths_numpy` otherwise: the same values, bit for bit,
        some 15 times faster (the mask's 46 rows held 1 s: about 0.2 ms instead of 3).

        Raises ``ValueError`` naming the argument for velocities that are not finite
        (A, 2) and holds that are not finite, non-negative (A,)."""
        vel = np.ascontiguousarray(velocities, dtype=np.float64)
        held = np.asarray(hold, dtype=np.float64)
        if vel.ndim != 2 or vel.shape[1] != 2 or not np.isfinite(vel).all():
            raise ValueError(
                f"stopping_paths: velocities of shape {vel.shape}"
                f"{'' if np.isfinite(vel).all() else ' with NaN or inf'}; allowed: finite "
                "(A, 2) world velocities in m/s"
            )
        if held.shape != (len(vel),) or not np.isfinite(held).all() or (held < 0.0).any():
            least = f" (least {float(held.min()):g} s)" if held.size else ""
            raise ValueError(
                f"stopping_paths: hold of shape {held.shape}{least} for {len(vel)} "
                f"velocities; allowed: ({len(vel)},) finite times >= 0 s"
            )
        hold_steps = np.ceil(held / self.h - 1e-9)
        if _vehicle_kernel is not None and len(vel):
            return self._stopping_paths_compiled(vel, hold_steps)
        return self._stopping_paths_numpy(vel, hold_steps)

    def _stopping_paths_compiled(self, vel: np.ndarray, hold_steps: np.ndarray) -> np.ndarray:
        """:meth:`stopping_paths` by the compiled kernel, for velocities (A, 2) (m/s,
        C-ordered float64) and whole substeps of hold (A,)."""
        lim, h = self.limits, self.h
        a, k = len(vel), int(hold_steps.max(initial=0.0))
        path, end = np.empty((a, k + 1, 2)), np.empty((5, a))
        px, py = self.space.position
        state = (px, py, float(self.space.angle))
        kernel = _vehicle_kernel
        assert kernel is not None  # stopping_paths comes here only where it is built
        fastest = kernel.hold(
            vel,
            hold_steps,
            path,
            end,
            (a, k),
            (*state, float(self.v), float(self.omega)),
            self._kernel_params(),
        )
        sv, sw = lim.max_accel * h, lim.max_angular_accel * h
        kb = self._braking_steps(fastest)
        paths = np.empty((a, k + 1 + kb, 2))
        paths[:, : k + 1] = path
        kernel.brake(end, paths, (a, k + 1 + kb, k + 1, kb), (h, sv, sw))
        return paths

    def _kernel_params(self) -> tuple[float, ...]:
        """The compiled kernel's constants (its ``Params``), derived as the numpy path
        derives them in :func:`_track` and :func:`accelerate_all`."""
        lim, h = self.limits, self.h
        return (
            h,
            self.dt,
            math.pi,
            _TWO_PI,
            lim.max_angular_accel,
            0.25 * h * h,
            0.5 * h,
            min(lim.max_angular_speed, 2.0 * lim.max_wheel_speed / lim.wheel_base),
            lim.wheel_base / 2.0,
            lim.max_wheel_speed,
            lim.max_speed,
            lim.max_angular_accel * h,
            lim.max_accel * h,
            1e-9,
        )

    def _stopping_paths_numpy(self, vel: np.ndarray, hold_steps: np.ndarray) -> np.ndarray:
        """:meth:`stopping_paths` in numpy, for velocities (A, 2) (m/s) and whole
        substeps of hold (A,): the reference the compiled kernel is held to."""
        lim, h = self.limits, self.h
        a = len(vel)
        head, speed = np.arctan2(vel[:, 1], vel[:, 0]), np.hypot(vel[:, 0], vel[:, 1])
        moving = speed >= 1e-9
        # The body's own position, current after a bare command() too (pos is synced by
        # advance only).
        px, py = self.space.position
        x = np.full(a, px)
        y = np.full(a, py)
        theta = np.full(a, self.space.angle)
        v = np.full(a, self.v)
        omega = np.full(a, self.omega)
        xs, ys = [x], [y]
        on = moving.astype(np.float64)
        speed = speed * on
        first_stop = hold_steps.min(initial=np.inf)
        for k in range(int(hold_steps.max(initial=0.0))):
            if k >= first_stop:
                # Rows past their hold brake: the stop command, as for a zero velocity.
                on = on * (k < hold_steps)
                speed = speed * on
            v_cmd, w_cmd = _track(head, speed, on, theta, lim, self.dt, h)
            v, omega = accelerate_all(v, omega, v_cmd, w_cmd, h, lim)
            # Velocity along the heading at the start of the substep, as command() sets.
            x = x + v * np.cos(theta) * h
            y = y + v * np.sin(theta) * h
            theta = theta + omega * h
            xs.append(x)
            ys.append(y)
        bx, by = self._braking(x, y, theta, v, omega)
        return np.stack(
            [
                np.concatenate([np.array(xs).T, bx], axis=1),
                np.concatenate([np.array(ys).T, by], axis=1),
            ],
            axis=2,
        )

    def surely_clear(self, speed: np.ndarray, hold: np.ndarray, edges: np.ndarray) -> np.ndarray:
        """(..., A) bool: rows of :meth:`stopping_paths` (commanded speeds (A,) m/s, hold
        times (..., A) s, several holds at once) that cannot reach any edge (E, 4), by a
        bound on their path length alone: the
        vehicle is never faster than its current speed or the command (at most its top
        speed), and braking from v covers at most v^2 / (2 a) plus one substep."""
        if len(edges) == 0:
            return np.ones(np.broadcast_shapes(np.shape(speed), np.shape(hold)), dtype=bool)
        lim, h = self.limits, self.h
        # The command is capped at the top speed; the vehicle's own speed (raw command()s
        # aside, never above it) is taken as it is.
        top = np.maximum(
            np.minimum(np.asarray(speed, dtype=np.float64), lim.max_speed), abs(self.v)
        )
        reach = top * (np.asarray(hold, dtype=np.float64) + top / (2.0 * lim.max_accel) + h)
        here = np.array([self.space.position])
        gap = point_edge_distance(here, edges).min() - self.radius
        return reach < gap

    def _braking_steps(self, speed: float) -> int:
        """Substeps to brake from ``speed`` (m/s) to a halt, both paths' count."""
        return math.ceil(speed / (self.limits.max_accel * self.h) - 1e-9)

    def _braking(
        self, x: np.ndarray, y: np.ndarray, theta: np.ndarray, v: np.ndarray, omega: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(A, K) x and y (m), per substep, while braking to a halt under the command
        (0, 0) from these states. accelerate then moves v and omega toward 0 by their
        acceleration steps and never leaves the wheel diamond (both shrink), so the
        speeds follow in closed form and only the positions need a running sum."""
        lim, h = self.limits, self.h
        sv, sw = lim.max_accel * h, lim.max_angular_accel * h
        k = np.arange(1, self._braking_steps(float(np.abs(v).max(initial=0.0))) + 1)
        vk = np.sign(v)[:, None] * np.maximum(np.abs(v)[:, None] - k * sv, 0.0)
        wk = np.sign(omega)[:, None] * np.maximum(np.abs(omega)[:, None] - k * sw, 0.0)
        # The heading at the start of each substep, which the body moves along.
        th = np.cumsum(wk * h, axis=1)
        th = theta[:, None] + np.concatenate([np.zeros((len(x), 1)), th[:, :-1]], axis=1)
        return (
            x[:, None] + np.cumsum(vk * np.cos(th) * h, axis=1),
            y[:, None] + np.cumsum(vk * np.sin(th) * h, axis=1),
        )

    def command(self, v_cmd: float, omega_cmd: float, theta: float | None = None) -> bool:
        """One substep under the command (v m/s, omega rad/s), clipped to the limits;
        True once the vehicle has touched a wall."""
        lim = self.limits
        v_cmd, omega_cmd = lim.clip_command(v_cmd, omega_cmd)
        self.v, self.omega = accelerate(self.v, self.omega, v_cmd, omega_cmd, self.h, lim)
        theta = self.space.angle if theta is None else theta
        # Velocity along the heading at the start of the substep, turning meanwhile:
        # the first-order unicycle step, exact as the substep shrinks.
        hit = self.space.step(
            self.v * math.cos(theta), self.v * math.sin(theta), self.omega, self.h
        )
        if hit:
            self.v = self.omega = 0.0
        return hit


def make_vehicle(
    config: CrowdNavConfig,
    polygons: Polygons,
    pos: np.ndarray,
    heading: float,
    radius: float,
    v_pref: float,
) -> Vehicle:
    """The vehicle of ``config.vehicle`` for agent 0 (m, rad, m, m/s)."""
    if config.vehicle == "diff_drive":
        limits = DiffDriveLimits.from_config(config)
        top = min(v_pref, limits.max_speed)
        return DiffDriveVehicle(
            polygons, pos, heading, radius, top, config.dt, config.physics_substeps, limits=limits
        )
    return HolonomicVehicle(
        polygons, pos, heading, radius, v_pref, config.dt, config.physics_substeps
    )
