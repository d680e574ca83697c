"""pymunk space of one scene: static obstacles and the controlled agent's body.

Obstacle edges are static ``pymunk.Segment`` shapes of zero thickness (a polygon of
any shape, concave ones included, is the set of its edges). Agent 0 is a dynamic disc
with infinite moment, so contacts never spin it: its vehicle model sets its velocity
and angular velocity every substep (pymunk 7.x).

pymunk has no continuous collision detection, so a body could jump over a zero-width
wall between two substeps; :func:`substeps_for` picks enough substeps that the disc
moves at most half its radius per substep, which makes any crossing overlap the wall
at some substep. A contact is recorded by a ``begin`` callback (pymunk fires it when
the shapes overlap) and is not resolved (``process_collision = False``): the episode
ends there as a collision, with the body where the contact began.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from crowdnav_gym.maps import Polygons, edges

AGENT_TYPE = 1
WALL_TYPE = 2


def substeps_for(max_speed: float, radius: float, dt: float, least: int) -> int:
    """Substeps per step of ``dt`` (s) so that a disc of ``radius`` (m) at ``max_speed``
    (m/s) moves at most radius / 2 per substep; at least ``least``."""
    return max(int(least), math.ceil(max_speed * dt / (0.5 * radius) - 1e-9))


class ObstacleSpace:
    """A pymunk space with ``polygons`` as static walls and one agent disc.

    pos: (2,) m, heading: rad, radius: m of the agent.
    """

    def __init__(self, polygons: Polygons, pos: np.ndarray, heading: float, radius: float) -> None:
        self.space = pymunk.Space()
        for x1, y1, x2, y2 in edges(polygons):
            seg = pymunk.Segment(self.space.static_body, (x1, y1), (x2, y2), 0.0)
            seg.collision_type = WALL_TYPE
            self.space.add(seg)
        # Any positive mass works: velocities are set, never produced by forces.
        self.body = pymunk.Body(1.0, math.inf)
        self.body.position = (float(pos[0]), float(pos[1]))
        self.body.angle = float(heading)
        shape = pymunk.Circle(self.body, float(radius))
        shape.collision_type = AGENT_TYPE
        self.space.add(self.body, shape)
        self.hit = False
        self.space.on_collision(AGENT_TYPE, WALL_TYPE, begin=self._begin)

    def _begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        self.hit = True
        arbiter.process_collision = False

    def step(self, vx: float, vy: float, omega: float, h: float) -> bool:
        """Move the body for ``h`` s at velocity (vx, vy) (m/s) and turn rate ``omega``
        (rad/s); True once it has touched a wall."""
        body = self.body
        body.velocity = (vx, vy)
        body.angular_velocity = omega
        self.space.step(h)
        return self.hit

    @property
    def position(self) -> tuple[float, float]:
        p = self.body.position
        return float(p.x), float(p.y)

    @property
    def angle(self) -> float:
        return float(self.body.angle)
