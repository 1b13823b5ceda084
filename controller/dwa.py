"""DWA: Fox, Burgard & Thrun's dynamic window approach (1997), in the controller interface.

The local planner of ROS move_base and Nav2, and BARN's baseline. Each 0.1 s cycle:

1. **the dynamic window**: the velocities ``(v, w)`` reachable within one control interval
   ``dt`` from the measured ones under the acceleration limits, ``[v - decel dt, v + accel dt]
   x [w - rot_accel dt, w + rot_accel dt]``, intersected with the velocity limits ``[0, v_max]
   x [-w_max, w_max]`` (:meth:`DWA.window`), sampled on a ``v_samples x w_samples`` grid;
2. **the trajectories**: each pair is a circular arc of radius ``v / w`` (a line when ``w =
   0``) driven for ``horizon`` seconds, checked against the obstacle points of the scan (robot
   frame, :func:`controller.scanpoints.scan_points`) and of a short memory of recent scans
   (:class:`controller.scanpoints.PointMemory`, carried by the odometric pose: a 180 deg laser
   and 7 sonars see only forward, and an arc that turns hard sweeps what is beside the robot);
3. **admissibility**: ``dist(v, w)`` is the arc length the robot's disc (``radius + margin``)
   travels before it first touches a point (:func:`arc_contact`: exact per point, the limit of
   simulating the arc in ever smaller steps; compiled in ``controller.dwa_kernel``). A pair is
   admissible if the disc touches nothing within the horizon (``dist > v * horizon``) and the
   robot can still brake before the obstacle (the paper's ``V_a``: ``v <= sqrt(2 dist
   decel)`` and ``|w| <= sqrt(2 (dist / r) rot_decel)``, the second with the angle the arc
   turns before the contact);
4. **the objective** ``G = sigma(alpha heading + beta dist + gamma vel)``, each term
   normalised to [0, 1] as the paper does: ``heading = 1 - |theta| / pi`` with ``theta`` the
   target's bearing from the trajectory's end pose, ``dist = min(dist, clearance_cap) /
   clearance_cap``, ``vel = v / v_max``; ``sigma`` smooths G over neighbouring pairs (the
   paper's smoothing, which keeps the choice off the edge of what is blocked); inadmissible
   pairs count 0 in it and are never chosen;
5. the best pair is sent as velocities: ``Action(dhead=w dt, vel=v, rvel=w)``.

When no pair is admissible the robot brakes as hard as it can and rotates in place toward the
freer side (:data:`RECOVERY_RULE`: as move_base's rotate recovery; the side whose points within
reach weigh less, each ``reach - d``), keeping that side until some pair is admissible again.
When it makes no progress for 5 s (:data:`STUCK_RULE`, move_base's oscillation check) the
planner's costmap is cleared beyond 3 m and the robot turns once round in place.

Robot limits are constructor parameters; ``profile`` gives their defaults: ``"pioneer"`` is the
realistic model's Pioneer 1 (``server/sim/motion.py``: accel/decel 0.3 m/s^2, |w| <= 100 deg/s,
rot accel 200 deg/s^2), ``"ideal"`` the ideal model's robot (no acceleration limit, |w| <= 15
deg a cycle). Both drive at most ``v_max = 0.3`` m/s, the speed every other controller drives
at (``controller.base.DEFAULT_SPEED``; the Pioneer could do 0.6), so that a comparison is
about steering. Typical use::

    act = DWA().step(obs)                 # Action(dhead=..., vel=..., rvel=...)
    act = DWA(profile="ideal").step(obs)  # the ideal model's limits
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from .base import DEFAULT_ROBOT_RADIUS, DEFAULT_SPEED, MAX_TURN, Action, Observation, within
from .dwa_kernel import V_STAND, W_STRAIGHT, arc_clearance_min, arc_contact_min
from .gridplanner import GP_LOOKAHEAD, GP_RESETS, GridPlanner
from .scanpoints import PointMemory, median_ranges, scan_points

#: The control interval (s): one decision per SIP, the simulator's and a Pioneer's 10 Hz cycle.
CONTROL_CYCLE = 0.1


@dataclass(frozen=True, slots=True)
class RobotLimits:
    """Velocity and acceleration limits (m/s, rad/s, m/s^2, rad/s^2); inf: no limit."""

    v_max: float
    w_max: float
    accel: float
    decel: float
    rot_accel: float


#: The robots of the simulator's two models (server/sim/motion.py), at the common 0.3 m/s.
PROFILES: dict[str, RobotLimits] = {
    "pioneer": RobotLimits(
        v_max=DEFAULT_SPEED,
        w_max=math.radians(100.0),
        accel=0.3,
        decel=0.3,
        rot_accel=math.radians(200.0),
    ),
    "ideal": RobotLimits(
        v_max=DEFAULT_SPEED,
        w_max=MAX_TURN / CONTROL_CYCLE,
        accel=math.inf,
        decel=math.inf,
        rot_accel=math.inf,
    ),
}

#: The trajectory horizon (s): ROS's dwa_local_planner and Nav2's DWB simulate 1.7 s.
DWA_HORIZON = 1.7
#: The paper's weights of heading, clearance and velocity (Fox et al. 1997, section 5).
DWA_WEIGHTS = (2.0, 0.2, 0.2)
#: The disc checked against the points is the robot's plus this (m). On 40 BARN train worlds
#: 0 to 0.05 succeed alike, and 0 let it touch once (docs/BASELINES.md, "DWA"): a small value
#: that keeps it off the points (BARN's narrowest gaps are a few cm wider than the robot).
DWA_MARGIN = 0.02
#: The clearance term is capped here (m) before it is normalised: farther is as good as free
#: (a round value, not tuned).
DWA_CLEARANCE_CAP = 1.0
#: The window's sampling: 7 speeds and 21 turn rates (the Pioneer's window is 0.06 m/s by
#: 40 deg/s wide: 1 cm/s and 2 deg/s apart; ROS's defaults are 3-20 by 20).
DWA_V_SAMPLES = 7
DWA_W_SAMPLES = 21
#: Cycles of scans remembered (3 s, 0.9 m at 0.3 m/s): what went out of the laser's view as
#: the robot drove past it stays known while the robot could still turn into it.
DWA_MEMORY = 30
#: A dense scan (the laser) is median-filtered over this many beams before it becomes points:
#: the realistic laser's noise (sigma 4.4 cm) would otherwise put points inside the margin.
DWA_MEDIAN = 5
#: The paper's sigma: G smoothed over each pair and its neighbours in the window, with these
#: binomial weights along the turn-rate axis (a 3-tap Gaussian).
SMOOTHING = (0.25, 0.5, 0.25)

#: The rule when no pair is admissible, for the dashboard and the docs.
RECOVERY_RULE = "brake and rotate in place toward the side with less obstacle within reach"
#: move_base's recovery when the robot makes no progress: it has moved less than
#: STUCK_DISTANCE (m, two costmap cells) in STUCK_CYCLES cycles (5 s) with a target to reach;
#: then the costmap is cleared beyond 3 m and the robot turns once round in place toward the
#: freer side (move_base's conservative reset and rotate recovery), seeing all round again.
STUCK_RULE = "no progress for 5 s: clear the costmap beyond 3 m and turn once round in place"
STUCK_CYCLES = 50
STUCK_DISTANCE = 0.1

#: Below this |w| (rad/s) an arc is a straight line; below this v (m/s) the robot stands.
_W_STRAIGHT = W_STRAIGHT
_V_STAND = V_STAND
#: A point already inside the checked disc (noise, or the margin) may not come nearer: its own
#: contact radius is its distance now less this (m).
_INSIDE_SLACK = 1e-3
#: Heading is scored 1 when the end pose is this close (m) to the target: its bearing is moot.
_AT_TARGET = 0.05


def window(
    v: float, w: float, limits: RobotLimits, dt: float = CONTROL_CYCLE
) -> tuple[float, float, float, float]:
    """The dynamic window ``(v_lo, v_hi, w_lo, w_hi)``: reachable within ``dt`` from ``(v,
    w)`` under the accelerations, intersected with ``[0, v_max] x [-w_max, w_max]``.

    A robot already outside the limits (faster than ``v_max``) gets the nearest it can reach:
    the window collapses to the fastest deceleration.
    """
    lim = limits
    v_lo = max(0.0, v - lim.decel * dt)
    v_hi = min(lim.v_max, v + lim.accel * dt)
    if v_lo > v_hi:
        v_hi = v_lo if v_lo > lim.v_max else v_hi
        v_lo = min(v_lo, v_hi)
    w_lo = max(-lim.w_max, w - lim.rot_accel * dt)
    w_hi = min(lim.w_max, w + lim.rot_accel * dt)
    if w_lo > w_hi:  # spinning faster than w_max: slow the spin as fast as allowed
        w_lo = w_hi = w_lo if w > 0 else w_hi
    return v_lo, v_hi, w_lo, w_hi


def arc_contact(v: np.ndarray, w: np.ndarray, points: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Arc length (m) each trajectory drives before its disc first touches a point: (K,).

    ``v``, ``w``: (K,) velocities (m/s, rad/s; v >= 0); ``points``: (P, 2) robot frame;
    ``radii``: (P,) each point's contact radius (the disc's, or less for a point already
    inside it). The arc of ``(v, w)`` is the circle of radius ``v / |w|`` through the robot,
    centred on its left (``w > 0``) or right; a point at ``rho`` from the centre is first
    touched where the robot's centre comes within ``radius`` of it, ``Delta = acos((R^2 +
    rho^2 - r^2) / (2 R rho))`` before the point's own angle on the circle (law of cosines).
    inf: nothing on the arc (one full turn) or the robot does not translate.
    """
    v = np.asarray(v, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    out = np.full(v.shape, math.inf)
    if points.shape[0] == 0:
        return out
    px, py = points[:, 0][None, :], points[:, 1][None, :]
    r2 = (radii * radii)[None, :]
    moving = v > _V_STAND
    straight = moving & (np.abs(w) <= _W_STRAIGHT)
    if straight.any():
        lateral2 = py * py
        hit = lateral2 < r2
        s1 = px - np.sqrt(np.where(hit, r2 - lateral2, 0.0))
        s = np.where(hit & (s1 >= 0.0), s1, math.inf)
        out[straight] = np.broadcast_to(s.min(axis=1), (int(straight.sum()),))
    arc = moving & ~straight
    if arc.any():
        va, wa = v[arc][:, None], w[arc][:, None]
        big_r = va / np.abs(wa)  # (A, 1)
        y = np.sign(wa) * py  # mirror a right turn into a left one
        rho2 = px * px + (y - big_r) ** 2  # (A, P)
        rho = np.sqrt(rho2)
        with np.errstate(divide="ignore", invalid="ignore"):
            k = (big_r * big_r + rho2 - r2) / (2.0 * big_r * rho)
        hit = np.isfinite(k) & (k < 1.0)
        delta = np.arccos(np.clip(k, -1.0, 1.0))
        beta = np.mod(np.arctan2(y - big_r, px) + math.pi / 2.0, 2.0 * math.pi)
        theta = np.mod(beta - delta, 2.0 * math.pi)
        s = np.where(hit, big_r * theta, math.inf)
        out[arc] = s.min(axis=1)
    return out


def arc_clearance(v: np.ndarray, w: np.ndarray, t: float, points: np.ndarray) -> np.ndarray:
    """Least distance (m) from the robot's centre, along each ``(v, w)`` arc driven for ``t``
    s, to a point: (K,), inf without points. ``points``: (P, 2) robot frame.

    Along a line of length ``L = v t`` a point's distance is to the segment ``[0, L]``; along an
    arc of radius ``R = v / |w|`` turning ``|w| t``, it is ``|rho - R|`` for a point whose angle
    about the centre lies within the turn, else the nearer of the start and the end; standing
    (or turning in place), the distance to the centre.
    """
    v = np.asarray(v, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    out = np.full(v.shape, math.inf)
    if points.shape[0] == 0:
        return out
    px, py = points[:, 0][None, :], points[:, 1][None, :]
    moving = v > _V_STAND
    line = ~moving | (np.abs(w) <= _W_STRAIGHT)
    if line.any():
        length = np.where(moving[line], v[line] * t, 0.0)[:, None]
        ex = np.where(px < 0.0, px, np.where(px > length, px - length, 0.0))
        out[line] = np.sqrt(ex * ex + py * py).min(axis=1)
    arc = ~line
    if arc.any():
        va, wa = v[arc][:, None], w[arc][:, None]
        big_r = va / np.abs(wa)
        turn = np.abs(wa) * t
        y = np.sign(wa) * py
        dy = y - big_r
        rho = np.sqrt(px * px + dy * dy)
        beta = np.mod(np.arctan2(dy, px) + math.pi / 2.0, 2.0 * math.pi)
        full = np.minimum(turn, 2.0 * math.pi)
        ex_end, ey_end = big_r * np.sin(full), big_r * (1.0 - np.cos(full))
        ends = np.minimum(np.hypot(px, y), np.hypot(px - ex_end, y - ey_end))
        d = np.where((turn >= 2.0 * math.pi) | (beta <= turn), np.abs(rho - big_r), ends)
        out[arc] = d.min(axis=1)
    return out


def end_pose(v: np.ndarray, w: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where each ``(v, w)`` arc ends after ``t`` s: ``(x, y, th)``, each (K,), robot frame."""
    v = np.asarray(v, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    th = w * t
    straight = np.abs(w) <= _W_STRAIGHT
    safe_w = np.where(straight, 1.0, w)
    x = np.where(straight, v * t, v / safe_w * np.sin(th))
    y = np.where(straight, 0.0, v / safe_w * (1.0 - np.cos(th)))
    return x, y, th


def heading_score(
    v: np.ndarray, w: np.ndarray, t: float, bearing: float | None, distance: float | None
) -> np.ndarray:
    """The paper's heading term, normalised: ``1 - |theta| / pi``, (K,).

    ``theta`` is the target's bearing seen from each trajectory's end pose; 1 everywhere
    without a target, and 1 for an end pose on the target itself.
    """
    v = np.asarray(v, dtype=np.float64)
    if bearing is None or distance is None:
        return np.ones(v.shape)
    x, y, th = end_pose(v, w, t)
    tx, ty = distance * math.cos(bearing), distance * math.sin(bearing)
    theta = np.arctan2(ty - y, tx - x) - th
    theta = np.abs(np.arctan2(np.sin(theta), np.cos(theta)))
    at = np.hypot(tx - x, ty - y) < _AT_TARGET
    return np.where(at, 1.0, 1.0 - theta / math.pi)


class DWA:
    """Fox, Burgard & Thrun's dynamic window approach (see the module docs)."""

    name = "DWA"

    def __init__(
        self,
        profile: str = "pioneer",
        v_max: float | None = None,
        w_max: float | None = None,
        accel: float | None = None,
        decel: float | None = None,
        rot_accel: float | None = None,
        radius: float = DEFAULT_ROBOT_RADIUS,
        margin: float = DWA_MARGIN,
        horizon: float = DWA_HORIZON,
        weights: tuple[float, float, float] = DWA_WEIGHTS,
        clearance_cap: float = DWA_CLEARANCE_CAP,
        v_samples: int = DWA_V_SAMPLES,
        w_samples: int = DWA_W_SAMPLES,
        memory: int = DWA_MEMORY,
        median: int = DWA_MEDIAN,
        smoothing: bool = True,
        dt: float = CONTROL_CYCLE,
        planner: bool = True,
        lookahead: float = GP_LOOKAHEAD,
    ) -> None:
        if profile not in PROFILES:
            raise ValueError(f"unknown profile {profile!r}; known: {', '.join(sorted(PROFILES))}")
        within("v_samples", v_samples, 1, 101)
        within("w_samples", w_samples, 1, 201)
        within("memory", memory, 0, 1000, " cycles")
        within("dt", dt, 0.01, 1.0, " s")
        within("horizon", horizon, 0.0, 10.0, " s")
        base = PROFILES[profile]
        self.profile = profile
        self.limits = RobotLimits(
            v_max=base.v_max if v_max is None else float(v_max),
            w_max=base.w_max if w_max is None else float(w_max),
            accel=base.accel if accel is None else float(accel),
            decel=base.decel if decel is None else float(decel),
            rot_accel=base.rot_accel if rot_accel is None else float(rot_accel),
        )
        lim = self.limits
        if not (lim.v_max > 0 and lim.w_max > 0):
            raise ValueError(f"need v_max > 0 and w_max > 0, got {lim.v_max!r}, {lim.w_max!r}")
        if not (lim.accel > 0 and lim.decel > 0 and lim.rot_accel > 0):
            raise ValueError("accelerations must be > 0 (inf: no limit)")
        if radius <= 0 or margin < 0 or horizon <= 0 or clearance_cap <= 0 or dt <= 0:
            raise ValueError(
                "need radius > 0, margin >= 0, horizon > 0, clearance_cap > 0 and dt > 0"
            )
        if v_samples < 2 or w_samples < 3:
            raise ValueError(
                f"need v_samples >= 2 and w_samples >= 3, got {v_samples}, {w_samples}"
            )
        if len(weights) != 3 or min(weights) < 0:
            raise ValueError(f"weights are (alpha, beta, gamma) >= 0, got {weights!r}")
        self.radius = float(radius)
        self.margin = float(margin)
        self.horizon = float(horizon)
        self.weights = (float(weights[0]), float(weights[1]), float(weights[2]))
        self.clearance_cap = float(clearance_cap)
        self.v_samples = int(v_samples)
        self.w_samples = int(w_samples)
        self.smoothing = bool(smoothing)
        self.median = int(median)
        self.dt = float(dt)
        # farther points neither touch the disc within the horizon nor count in the clearance
        self.reach = max(self.limits.v_max * self.horizon, self.clearance_cap) + (
            self.radius + self.margin
        )
        self.memory = PointMemory(memory, reach=self.reach)
        disc = self.radius + self.margin  # the planner's lethal core: paths DWA can drive
        self.planner = GridPlanner(radius=disc, lookahead=lookahead) if planner else None
        self.reset()

    def reset(self) -> None:
        self.memory.reset()
        if self.planner is not None:
            self.planner.reset()
        self._commanded = (0.0, 0.0)
        self._recovery_side = 0.0
        self._aim: tuple[float, float] | None = None  # what the heading term aimed at
        self._track: deque[tuple[float, float]] = deque(maxlen=STUCK_CYCLES)
        self._spin = 0.0  # rad still to turn in the stuck recovery
        self._spin_side = 1.0
        self._heading: float | None = None  # the odometric heading the spin counts from
        self.stuck_recoveries = 0
        self._last: dict[str, float] = {
            "v": 0.0,
            "w": 0.0,
            "admissible": 0.0,
            "recovery": 0.0,
            "points": 0.0,
            "dist": math.inf,
        }

    # -- 1. the window

    def window(self, v: float, w: float) -> tuple[float, float, float, float]:
        """The dynamic window ``(v_lo, v_hi, w_lo, w_hi)`` from ``(v, w)`` (:func:`window`)."""
        return window(v, w, self.limits, self.dt)

    def samples(self, v: float, w: float) -> tuple[np.ndarray, np.ndarray]:
        """The window's grid: ``(V, W)``, each (v_samples, w_samples)."""
        v_lo, v_hi, w_lo, w_hi = self.window(v, w)
        vs = np.linspace(v_lo, v_hi, self.v_samples)
        ws = np.linspace(w_lo, w_hi, self.w_samples)
        return np.meshgrid(vs, ws, indexing="ij")

    # -- 2. the points

    def points(self, obs: Observation) -> np.ndarray:
        """This cycle's obstacle points and the remembered ones within reach, nearest first:
        (P, 2), robot frame."""
        ranges = median_ranges(obs.ranges, obs.angles, self.median)
        now = scan_points(ranges, obs.angles, obs.max_range)
        old = self.memory.update(obs.pose, np.asarray(obs.angles), now)
        pts = np.concatenate((now, old)) if old.shape[0] else now
        d2 = np.einsum("ij,ij->i", pts, pts)
        near = d2 <= self.reach**2
        pts, d2 = pts[near], d2[near]
        return pts[np.argsort(d2, kind="stable")]  # nearest first, as the kernels want

    # -- 3. admissibility

    def contact_radii(self, points: np.ndarray) -> np.ndarray:
        """Each point's contact radius (P,): the disc's (``radius + margin``); the body's for a
        point already inside the margin (noise, or a close pass: the margin is not a wall); and
        for a point inside the body its distance now less a slack (it may not come nearer)."""
        d0 = np.sqrt(np.einsum("ij,ij->i", points, points))
        disc = self.radius + self.margin
        r = np.where(d0 >= disc, disc, self.radius)
        return np.minimum(r, np.maximum(d0 - _INSIDE_SLACK, 0.0))

    def admissible(self, v: np.ndarray, w: np.ndarray, dist: np.ndarray) -> np.ndarray:
        """Pairs whose disc touches nothing within the horizon and that can brake before the
        obstacle (the paper's V_a): bool, the shape of ``v``."""
        lim = self.limits
        clear = dist > v * self.horizon
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            brake_v = v <= np.sqrt(2.0 * dist * lim.decel)
            big_r = np.where(np.abs(w) > _W_STRAIGHT, v / np.abs(w), np.inf)
            turned = np.where(np.isfinite(big_r) & (big_r > 0), dist / big_r, np.inf)
            brake_w = np.abs(w) <= np.sqrt(2.0 * turned * lim.rot_accel)
        return clear & brake_v & brake_w

    # -- 4. the objective

    def clearance(self, v: np.ndarray, w: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Clearance (m) of the robot's body along each pair's arc over the horizon: the least
        distance from its centre to a point less the radius, v's shape (inf: no points)."""
        px = np.ascontiguousarray(points[:, 0])
        py = np.ascontiguousarray(points[:, 1])
        c = arc_clearance_min(v.ravel(), w.ravel(), self.horizon, px, py)
        return (c - self.radius).reshape(v.shape)

    def objective(
        self,
        v: np.ndarray,
        w: np.ndarray,
        clearance: np.ndarray,
        target: tuple[float, float] | None,
    ) -> np.ndarray:
        """``alpha heading + beta dist + gamma vel``, each normalised to [0, 1]: v's shape.

        ``dist`` is the ``clearance`` along the arc, capped at ``clearance_cap``; ``target``:
        (bearing, distance) in the robot frame, or None."""
        alpha, beta, gamma = self.weights
        bearing, distance = target if target is not None else (None, None)
        head = heading_score(v.ravel(), w.ravel(), self.horizon, bearing, distance).reshape(v.shape)
        clear = np.clip(clearance, 0.0, self.clearance_cap) / self.clearance_cap
        return alpha * head + beta * clear + gamma * (v / self.limits.v_max)

    def _smooth(self, g: np.ndarray) -> np.ndarray:
        if not self.smoothing:
            return g
        k = np.asarray(SMOOTHING)
        padded = np.pad(g, ((0, 0), (1, 1)), mode="edge")
        return k[0] * padded[:, :-2] + k[1] * padded[:, 1:-1] + k[2] * padded[:, 2:]

    # -- 5. the decision

    def _measured(self, obs: Observation) -> tuple[float, float]:
        v = self._commanded[0] if obs.vel is None else float(obs.vel)
        w = self._commanded[1] if obs.rvel is None else float(obs.rvel)
        return v, w

    def _freer_side(self, pts: np.ndarray, obs: Observation) -> float:
        """+1 (left) or -1 (right): the side with less obstacle within reach, the sum of ``reach
        - d`` over its points; the target's side (then left) on a tie."""
        d = np.sqrt(np.einsum("ij,ij->i", pts, pts))
        mass = np.maximum(self.reach - d, 0.0)
        left, right = float(mass[pts[:, 1] > 0].sum()), float(mass[pts[:, 1] < 0].sum())
        if left != right:
            return 1.0 if left < right else -1.0
        bearing = obs.target_bearing
        return -1.0 if bearing is not None and bearing < 0 else 1.0

    def aim(self, obs: Observation) -> tuple[float, float] | None:
        """What the heading term aims at, (bearing, distance) in the robot frame: the target,
        or with the planner the waypoint on its path to the target; None without a target."""
        if obs.target_bearing is None or obs.target_distance is None:
            return None
        target = (obs.target_bearing, obs.target_distance)
        if self.planner is None or obs.pose is None:
            return target
        x, y, th = obs.pose
        self.planner.update(obs)
        b, d = target
        wp = self.planner.waypoint(obs.pose, (x + d * math.cos(th + b), y + d * math.sin(th + b)))
        if wp is None:  # no path in what the robot has seen: steer at the target itself
            return target
        dx, dy = wp[0] - x, wp[1] - y
        return math.remainder(math.atan2(dy, dx) - th, 2.0 * math.pi), math.hypot(dx, dy)

    def _stuck(self, obs: Observation) -> bool:
        """The progress check (:data:`STUCK_RULE`): a target, and the robot has moved less than
        :data:`STUCK_DISTANCE` over the last :data:`STUCK_CYCLES` cycles."""
        if obs.pose is None or obs.target_bearing is None:
            self._track.clear()
            return False
        self._track.append((obs.pose[0], obs.pose[1]))
        if len(self._track) < STUCK_CYCLES:
            return False
        x0, y0 = self._track[0]
        moved = max(math.hypot(x - x0, y - y0) for x, y in self._track)
        return moved < STUCK_DISTANCE

    def step(self, obs: Observation) -> Action:
        v0, w0 = self._measured(obs)
        target = self._aim = self.aim(obs)
        pts = self.points(obs)
        if not self._spin and self._stuck(obs):  # move_base's recovery: clear, turn round
            self._spin = 2.0 * math.pi
            self._spin_side = self._freer_side(pts, obs)
            self._heading = None
            self.stuck_recoveries += 1
            if self.planner is not None and obs.pose is not None:
                self.planner.clear_beyond((obs.pose[0], obs.pose[1]), GP_RESETS[0])
        vv, ww = self.samples(v0, w0)
        r = self.contact_radii(pts)
        dist = arc_contact_min(
            vv.ravel(),
            ww.ravel(),
            np.ascontiguousarray(pts[:, 0]),
            np.ascontiguousarray(pts[:, 1]),
            r * r,
        ).reshape(vv.shape)
        ok = self.admissible(vv, ww, dist)
        if self._spin:  # turning round in place, braking first
            if obs.pose is not None and self._heading is not None:
                turned = abs(math.remainder(obs.pose[2] - self._heading, 2.0 * math.pi))
                self._spin = max(self._spin - turned, 0.0)
            self._heading = None if obs.pose is None else obs.pose[2]
            v_lo, _, w_lo, w_hi = self.window(v0, w0)
            v, w = v_lo, (w_hi if self._spin_side > 0 else w_lo)
            best = 0.0
            if not self._spin:
                self._track.clear()
        elif ok.any():
            clear = self.clearance(vv, ww, pts)
            g = self._smooth(np.where(ok, self.objective(vv, ww, clear, target), 0.0))
            i = int(np.argmax(np.where(ok, g, -np.inf)))
            v, w = float(vv.flat[i]), float(ww.flat[i])
            best = float(dist.flat[i])
            self._recovery_side = 0.0
        else:  # no admissible pair: the recovery rule
            if not self._recovery_side:
                self._recovery_side = self._freer_side(pts, obs)
            v_lo, _, w_lo, w_hi = self.window(v0, w0)
            v, w = v_lo, (w_hi if self._recovery_side > 0 else w_lo)
            best = 0.0
        self._commanded = (v, w)
        dhead = min(max(w * self.dt, -MAX_TURN), MAX_TURN)
        self._last = {
            "v": v,
            "w": w,
            "admissible": float(ok.sum()),
            "recovery": float(not ok.any()),
            "spin": float(self._spin > 0.0),
            "stuck_recoveries": float(self.stuck_recoveries),
            "points": float(pts.shape[0]),
            "dist": best,
        }
        return Action(dhead=dhead, vel=v, rvel=w, info=dict(self._last))

    def learn(self, event: str, obs: Observation | None = None) -> None:
        """DWA is fixed: never learns."""

    def introspect(self) -> dict[str, float]:
        return dict(self._last)
