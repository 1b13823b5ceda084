"""Collisions of the robot's disc: against the world's segments and against other robots.

A move that would bring the disc into a segment stops at the contact: :class:`Collider` tests the
end of each sub-step (at most ``SUBSTEP_RADII`` robot radii long, so nothing tunnels through a
thin wall), then bisects to the last clear point. Against the other robots of a shared world
(discs of the same radius) :func:`disc_free_fraction` solves the contact in closed form. Both
return the fraction of the move that is free; the simulator's stepping loop
(``server/sim/simulator.py``) applies it and keeps the contact episodes (``CONTACT_GAP``).
"""

from __future__ import annotations

import math

import numpy as np

from .world import World

#: Sub-steps of a long move are at most this fraction of the robot radius: a segment crossed
#: between two checks would come within half a radius of one of them, so it is always caught.
SUBSTEP_RADII = 1.0
#: Bisections locating the contact point of a blocked move: 2**-24 of a 5 cm step is 3 nm.
CONTACT_BISECTIONS = 24
#: A robot this close (m) to a surface after a blocked move is still touching it: the contact
#: episode goes on while it slides along or creeps off, and ends once it is clear by more.
CONTACT_GAP = 0.01


class Collider:
    """Disc-against-segments tests for one world, with a cache of the segments near the robot.

    Most cycles the robot is far from everything: the cache holds the segments within
    ``radius + CACHE_MARGIN + CONTACT_GAP`` of a centre, and while the robot stays within
    ``CACHE_MARGIN`` of that centre, only those can touch it (usually none, so the test is free).
    Moving further rebuilds the cache with one vectorised pass over all segments.
    """

    #: Radius (m) of the cached neighbourhood beyond the robot's own: about 20 ideal steps.
    CACHE_MARGIN = 1.0

    def __init__(self, world: World) -> None:
        seg = world.segments
        self.ax = np.ascontiguousarray(seg[:, 0])
        self.ay = np.ascontiguousarray(seg[:, 1])
        self.ex = seg[:, 2] - seg[:, 0]
        self.ey = seg[:, 3] - seg[:, 1]
        len2 = self.ex * self.ex + self.ey * self.ey
        self.inv_len2 = np.where(len2 > 0.0, 1.0 / np.where(len2 > 0.0, len2, 1.0), 0.0)
        self.radius = world.robot_radius
        self.r2 = world.robot_radius**2
        #: Segments this close to the cache centre are cached: enough for overlap tests and for
        #: the contact-gap test anywhere within CACHE_MARGIN of the centre.
        self.reach = self.radius + self.CACHE_MARGIN + CONTACT_GAP
        self._centre: tuple[float, float] | None = None
        self._near: list[tuple[float, float, float, float, float]] = []

    def _d2(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Squared distances ``(K, M)`` from the points ``x, y`` ``(K, 1)`` to every segment."""
        rx = x - self.ax
        ry = y - self.ay
        u = np.clip((rx * self.ex + ry * self.ey) * self.inv_len2, 0.0, 1.0)
        dx = rx - u * self.ex
        dy = ry - u * self.ey
        return dx * dx + dy * dy

    def _rebuild(self, x: float, y: float) -> None:
        reach = self.reach
        near = np.flatnonzero(self._d2(np.array([[x]]), np.array([[y]]))[0] < reach * reach)
        self._near = [
            (
                float(self.ax[i]),
                float(self.ay[i]),
                float(self.ex[i]),
                float(self.ey[i]),
                float(self.inv_len2[i]),
            )
            for i in near
        ]
        self._centre = (x, y)

    def clearance2(self, x: float, y: float) -> float:
        """Squared distance from (x, y) to the nearest segment, capped at the cache's reach."""
        c = self._centre
        if c is None or (x - c[0]) ** 2 + (y - c[1]) ** 2 > self.CACHE_MARGIN**2:
            self._rebuild(x, y)
        best = self.reach**2
        for ax, ay, ex, ey, inv in self._near:
            rx = x - ax
            ry = y - ay
            u = (rx * ex + ry * ey) * inv
            u = 0.0 if u < 0.0 else 1.0 if u > 1.0 else u
            dx = rx - u * ex
            dy = ry - u * ey
            d2 = dx * dx + dy * dy
            if d2 < best:
                best = d2
        return best

    def overlaps(self, x: float, y: float) -> bool:
        """Whether the robot disc at (x, y) overlaps a segment."""
        return self.clearance2(x, y) < self.r2

    def free_fraction(self, x0: float, y0: float, x1: float, y1: float) -> float:
        """How much of the move from a clear (x0, y0) to (x1, y1) the disc can make: 1.0 if all.

        1. test the end of each sub-step (at most a radius long) until one overlaps;
        2. bisect between it and the last clear one; return the clear bound (never overlapping).
        """
        n = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0) / (SUBSTEP_RADII * self.radius)))
        dx, dy = x1 - x0, y1 - y0
        lo = 0.0
        for k in range(1, n + 1):
            hi = k / n
            if self.overlaps(x0 + hi * dx, y0 + hi * dy):
                for _ in range(CONTACT_BISECTIONS):
                    mid = 0.5 * (lo + hi)
                    if self.overlaps(x0 + mid * dx, y0 + mid * dy):
                        hi = mid
                    else:
                        lo = mid
                return lo
            lo = hi
        return 1.0


def disc_free_fraction(
    x0: float, y0: float, x1: float, y1: float, centres: np.ndarray, reach: float
) -> float:
    """How much of the move (x0, y0) -> (x1, y1) keeps the robot's centre ``reach`` (two radii)
    from every other robot's centre ``(K, 2)``: 1.0 if all of it. Robots already overlapping
    (placed so by a reset) may move apart but not closer."""
    if len(centres) == 0:
        return 1.0
    dx, dy = x1 - x0, y1 - y0
    fx = x0 - centres[:, 0]
    fy = y0 - centres[:, 1]
    a = dx * dx + dy * dy
    if a == 0.0:
        return 1.0
    b = fx * dx + fy * dy  # half the linear coefficient
    c = fx * fx + fy * fy - reach * reach
    inside = c <= 0.0
    closing = b < 0.0
    frac = 1.0
    if np.any(inside & closing):
        return 0.0
    disc = b * b - a * c
    hit = ~inside & (disc >= 0.0) & closing
    if np.any(hit):
        s = (-b[hit] - np.sqrt(disc[hit])) / a
        s = s[(s >= 0.0) & (s <= 1.0)]
        if s.size:
            # stop just short of contact, as the segment collider's bisection does
            frac = max(0.0, float(s.min()) - 1e-9)
    return frac
