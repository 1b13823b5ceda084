"""VFH+: Ulrich & Borenstein's "VFH+: Reliable Obstacle Avoidance for Fast Mobile Robots" (1998).

The full method, one decision per cycle, in the odometry frame (the SIP's pose):

1. **the certainty grid**: ``grid x grid`` cells of ``cell`` m around the robot, moving with it
   (cells left behind are forgotten: its size is bounded), updated from each scan as VFH's
   histogramic in-motion mapping does: the cell a reading ends in gains ``hit`` certainty, the
   cells its beam crossed lose ``miss``, within ``[0, c_max]``;
2. **the primary polar histogram** from the active window, the ``window x window`` cells
   centred on the robot: a cell of certainty ``c`` at ``d`` has magnitude ``m = c^2 (a - b
   d^2)`` (``a - b d_max^2 = 1`` at the window's corner) and, enlarged by ``r_rs = radius +
   safety``, covers the directions within ``gamma = asin(r_rs / d)`` of its own; each sector
   sums the magnitudes of the cells covering it (:func:`primary_histogram`). Cells farther
   than the target (plus ``r_rs``) are left out, as the VFH baseline leaves out readings: the
   robot captures the target before it gets there, and a wall behind a target must not close
   the valley that leads to it (the paper's targets are in the open);
3. **the binary polar histogram** with hysteresis: blocked above ``tau_high``, free below
   ``tau_low``, as it was in between (:func:`binary_histogram`); the thresholds depend on how
   densely the ranger samples (:meth:`VFHPlus.thresholds`), since a sector sums its cells;
4. **the masked polar histogram**: the robot turns on circles of radius ``v / w_max`` at its
   speed ``v``; a cell (certainty at least ``mask_certainty``) nearer than ``radius + r_rs`` to
   the right circle's centre blocks every direction right of its own (``phi_r``), and
   likewise left (``phi_l``) (:func:`masked_histogram`);
5. **candidate directions** from the valleys of the masked histogram: a narrow valley's middle;
   for a wide one (more than ``s_max`` sectors) the directions ``s_max / 2`` sectors in from
   each border, and the target's if it lies between them (:func:`candidates`);
6. **the cost** ``g(c) = mu1 D(c, k_t) + mu2 D(c, theta / alpha) + mu3 D(c, k_prev)`` (target,
   heading, previous choice; ``mu1 > mu2 + mu3``, 5 : 2 : 2 as the paper) picks one
   (:func:`select`);
7. **speed control**: ``v = v_max (1 - min(h_c, h_m) / h_m)``, at least ``v_min``, where
   ``h_c`` is the primary histogram in the chosen direction (VFH's rule: slower where it is
   denser), never above ``v_max = 0.3`` m/s, the speed every controller drives at.

The turn toward the chosen direction is clipped to +-15 deg a step (the paper's limit), sent as
a heading change. With every direction blocked the robot stops and turns toward the side whose
histogram is lighter (:data:`BLOCKED_RULE`).

Typical use::

    act = VFHPlus().step(obs)       # Action(dhead=..., vel=...)

It sits beside the partial ``controller.baselines.VFH`` (the current scan's histogram alone),
which is left as it was.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .base import DEFAULT_ROBOT_RADIUS, DEFAULT_SPEED, MAX_TURN, Action, Observation
from .certainty import HIMM_HIT, HIMM_MAX, HIMM_MISS, CertaintyGrid
from .polar import valleys
from .scanpoints import DENSE_GAP

#: Cell size (m): the original VFH's 10 cm.
VFHP_CELL = 0.1
#: The active window (cells a side, odd so the robot's cell is its centre): 25 x 25 of 10 cm,
#: out to 1.2 m ahead and 1.7 m at the corners (the original's 33 x 33 saw 1.6 m ahead).
VFHP_WINDOW = 25
#: The certainty grid (cells a side): the window and 8 cells (0.8 m) more on each side, so what
#: the robot just drove past is still known when it turns back toward it.
VFHP_GRID = 41
#: 5 deg sectors (72), as both papers.
VFHP_SECTOR_DEG = 5.0
#: Enlargement: the robot's radius plus this safety distance (m).
VFHP_SAFETY = 0.1
#: ``b`` of ``m = c^2 (a - b d^2)`` (1/m^2); ``a = 1 + b d_max^2`` so that the window's corner
#: weighs 1. With b = 1 a cell next to the robot weighs 3.9 times one at the corner.
VFHP_B = 1.0
#: The binary histogram's thresholds ``(tau_low, tau_high)``, by ranger: a sector sums its
#: cells' magnitudes (the paper's sum), and a laser marks every cell of a surface where 7 sonars
#: mark a few, so one pair cannot serve both. A scan whose beams are at most DENSE_GAP apart is
#: dense. Chosen on BARN train worlds (docs/BASELINES.md, "VFH+").
VFHP_TAU_SPARSE = (600.0, 1200.0)
VFHP_TAU_DENSE = (1500.0, 3000.0)
#: The paper's s_max: a valley wider than 16 sectors (80 deg) is wide.
VFHP_S_MAX = 16
#: The paper's cost weights (target, heading, previous direction): mu1 > mu2 + mu3.
VFHP_MU = (5.0, 2.0, 2.0)
#: The turning radius at speed v is v / w_max: the realistic model's 100 deg/s (the ideal
#: model turns 15 deg a cycle, 150 deg/s, on a tighter circle), so the mask is never too small.
VFHP_W_MAX = math.radians(100.0)
#: Cells at least this certain can mask: one reading's worth (HIMM_HIT).
VFHP_MASK_CERTAINTY = float(HIMM_HIT)
#: Speed control: the slowest the robot drives while a direction is free (m/s).
VFHP_V_MIN = 0.05

#: What the robot does when every direction is blocked, for the dashboard and the docs.
BLOCKED_RULE = "stop and turn 15 deg a cycle toward the side whose primary histogram is lighter"

#: The control interval (s): one decision per SIP.
_CYCLE = 0.1


def _wrap(a: float | np.ndarray) -> np.ndarray:
    return np.mod(np.asarray(a, dtype=np.float64) + math.pi, 2.0 * math.pi) - math.pi


def window_constants(window: int, cell: float, b: float = VFHP_B) -> tuple[float, float]:
    """``(a, b)`` of the magnitude ``c^2 (a - b d^2)``: ``a - b d_max^2 = 1``, ``d_max`` the
    distance from the window's centre to its corner cell's centre."""
    d_max = math.sqrt(2.0) * (window - 1) / 2.0 * cell
    return 1.0 + b * d_max * d_max, b


def enlargement(d: np.ndarray | float, r_rs: float) -> np.ndarray:
    """The enlargement angle ``gamma = asin(r_rs / d)`` (rad); 90 deg for a cell within r_rs."""
    d = np.asarray(d, dtype=np.float64)
    with np.errstate(divide="ignore"):
        return np.arcsin(np.minimum(1.0, r_rs / np.maximum(d, 1e-12)))


def primary_histogram(
    dx: np.ndarray,
    dy: np.ndarray,
    c: np.ndarray,
    n_sectors: int,
    r_rs: float,
    a: float,
    b: float,
) -> np.ndarray:
    """The primary polar histogram, shape (n_sectors,): sector k is direction ``k alpha``.

    ``dx, dy``: (N,) cell centres relative to the robot (m, the frame the directions are in);
    ``c``: (N,) their certainties. Each cell adds ``c^2 (a - b d^2)`` to every sector whose
    direction is within its enlargement angle of the cell's direction, and to its own sector.
    """
    alpha = 2.0 * math.pi / n_sectors
    h = np.zeros(n_sectors)
    keep = np.asarray(c) > 0
    if not keep.any():
        return h
    dx, dy, c = np.asarray(dx)[keep], np.asarray(dy)[keep], np.asarray(c, dtype=np.float64)[keep]
    d = np.hypot(dx, dy)
    m = c * c * np.maximum(a - b * d * d, 0.0)
    beta = np.arctan2(dy, dx)
    gamma = enlargement(d, r_rs)
    k = np.arange(n_sectors) * alpha
    cover = np.abs(_wrap(k[None, :] - beta[:, None])) <= gamma[:, None]
    own = np.round(beta / alpha).astype(np.int64) % n_sectors
    cover[np.arange(beta.size), own] = True
    return (cover * m[:, None]).sum(axis=0)


def binary_histogram(
    primary: np.ndarray, previous: np.ndarray, tau_low: float, tau_high: float
) -> np.ndarray:
    """Blocked (True) above ``tau_high``, free below ``tau_low``, ``previous`` in between."""
    return np.where(primary > tau_high, True, np.where(primary < tau_low, False, previous))


@dataclass(frozen=True, slots=True)
class Mask:
    """The masked histogram (True: blocked) and its limit directions (rad, relative to the
    heading: ``phi_r`` in [-pi, 0], ``phi_l`` in [0, pi]; +-pi: nothing masked)."""

    blocked: np.ndarray
    phi_r: float
    phi_l: float


def masked_histogram(
    binary: np.ndarray,
    dx: np.ndarray,
    dy: np.ndarray,
    c: np.ndarray,
    heading: float,
    r_right: float,
    r_left: float,
    r_rs: float,
    certainty: float,
) -> Mask:
    """The masked polar histogram: ``binary`` plus the directions the robot cannot turn to.

    The robot at heading ``heading`` (rad, the histogram's frame) turns right on a circle of
    radius ``r_right`` centred on its right, left on one of ``r_left``. A cell (``c >=
    certainty``) within ``r + r_rs`` of a circle's centre is in the way of that turn: every
    direction beyond its own on that side is blocked. ``dx, dy``: (N,) cells relative to the
    robot; ``c``: (N,).
    """
    n = binary.size
    alpha = 2.0 * math.pi / n
    sin_t, cos_t = math.sin(heading), math.cos(heading)
    phi_r, phi_l = -math.pi, math.pi
    sel = np.asarray(c) >= certainty
    if sel.any():
        x, y = np.asarray(dx)[sel], np.asarray(dy)[sel]
        rel = _wrap(np.arctan2(y, x) - heading)
        # the right circle's centre is r_right to the right of the heading, the left's to the left
        dr2 = (x - r_right * sin_t) ** 2 + (y + r_right * cos_t) ** 2
        dl2 = (x + r_left * sin_t) ** 2 + (y - r_left * cos_t) ** 2
        right = (rel < 0.0) & (dr2 < (r_right + r_rs) ** 2)
        left = (rel > 0.0) & (dl2 < (r_left + r_rs) ** 2)
        if right.any():
            phi_r = float(rel[right].max())
        if left.any():
            phi_l = float(rel[left].min())
    rel_k = _wrap(np.arange(n) * alpha - heading)
    outside = (rel_k < phi_r) | (rel_k > phi_l)
    return Mask(blocked=binary | outside, phi_r=phi_r, phi_l=phi_l)


def candidates(blocked: np.ndarray, k_target: float, s_max: int) -> list[float]:
    """Candidate directions (fractional sector indices): per valley its middle if it is narrow
    (``s_max`` sectors or fewer), else ``s_max / 2`` sectors in from each border and the target
    ``k_target`` if it lies between those two. All free: the target alone; none free: []."""
    n = blocked.size
    if not np.asarray(blocked).any():
        return [k_target % n]
    out: list[float] = []
    half = s_max / 2.0
    for k_r, width in valleys(blocked):
        k_l = k_r + width - 1
        if width > s_max:
            c_r, c_l = k_r + half, k_l - half
            out += [c_r % n, c_l % n]
            pos = (k_target - k_r) % n  # the target, counted from the right border
            if half <= pos <= width - 1 - half:
                out.append(k_target % n)
        else:
            out.append(((k_r + k_l) / 2.0) % n)
    return out


def sector_gap(c1: float, c2: float, n: int) -> float:
    """The paper's ``Delta``: sectors between two directions around the circle."""
    d = abs(c1 - c2) % n
    return min(d, n - d)


def select(
    cands: list[float],
    k_target: float,
    k_heading: float,
    k_previous: float | None,
    mu: tuple[float, float, float],
    n: int,
) -> float:
    """The candidate of least cost ``mu1 D(c, k_t) + mu2 D(c, k_heading) + mu3 D(c,
    k_previous)`` (the last term left out before the first choice); the first on a tie."""

    def cost(c: float) -> float:
        g = mu[0] * sector_gap(c, k_target, n) + mu[1] * sector_gap(c, k_heading, n)
        return g + (mu[2] * sector_gap(c, k_previous, n) if k_previous is not None else 0.0)

    return min(cands, key=cost)


class VFHPlus:
    """Ulrich & Borenstein's VFH+ (see the module docs)."""

    name = "VFH+"

    def __init__(
        self,
        cell: float = VFHP_CELL,
        window: int = VFHP_WINDOW,
        grid: int = VFHP_GRID,
        sector_deg: float = VFHP_SECTOR_DEG,
        radius: float = DEFAULT_ROBOT_RADIUS,
        safety: float = VFHP_SAFETY,
        b: float = VFHP_B,
        tau_low: float | None = None,
        tau_high: float | None = None,
        s_max: int = VFHP_S_MAX,
        mu: tuple[float, float, float] = VFHP_MU,
        w_max: float = VFHP_W_MAX,
        mask_certainty: float = VFHP_MASK_CERTAINTY,
        v_max: float = DEFAULT_SPEED,
        v_min: float = VFHP_V_MIN,
        h_m: float | None = None,
        hit: int = HIMM_HIT,
        miss: int = HIMM_MISS,
        c_max: int = HIMM_MAX,
    ) -> None:
        n = round(360.0 / sector_deg) if sector_deg > 0 else 0
        if not 8 <= n <= 720 or abs(n * sector_deg - 360.0) > 1e-9:
            raise ValueError(f"sector_deg must divide 360 in 8 to 720 sectors, got {sector_deg!r}")
        if window < 3 or window % 2 == 0 or grid < window or grid > 401:
            raise ValueError(
                f"need an odd window >= 3 and window <= grid <= 401, got {window}, {grid}"
            )
        if not 0.01 <= cell <= 1.0:
            raise ValueError(f"cell must be 0.01 to 1 m, got {cell!r}")
        if (tau_low is None) != (tau_high is None):
            raise ValueError("give both tau_low and tau_high, or neither (by ranger)")
        if tau_low is not None and tau_high is not None and not 0 <= tau_low <= tau_high:
            raise ValueError(f"need 0 <= tau_low <= tau_high, got {tau_low!r}, {tau_high!r}")
        if cell <= 0 or radius <= 0 or safety < 0 or b <= 0 or w_max <= 0 or s_max < 1:
            raise ValueError("need cell, radius, b, w_max > 0, safety >= 0 and s_max >= 1")
        if not 0 <= v_min <= v_max:
            raise ValueError(f"need 0 <= v_min <= v_max, got {v_min!r}, {v_max!r}")
        if mu[0] <= mu[1] + mu[2]:
            raise ValueError(f"VFH+ needs mu1 > mu2 + mu3 (the target first), got {mu!r}")
        if hit < 1 or miss < 0 or c_max < hit:
            raise ValueError(
                f"need hit >= 1, miss >= 0 and c_max >= hit, got {hit}, {miss}, {c_max}"
            )
        self.n_sectors = n
        self.alpha = math.radians(sector_deg)
        self.cell, self.window = float(cell), int(window)
        self.radius, self.safety = float(radius), float(safety)
        self.r_rs = self.radius + self.safety
        self.a, self.b = window_constants(self.window, self.cell, b)
        self.tau: tuple[float, float] | None = (
            None if tau_low is None or tau_high is None else (float(tau_low), float(tau_high))
        )
        self.s_max = int(s_max)
        self.mu = (float(mu[0]), float(mu[1]), float(mu[2]))
        self.w_max = float(w_max)
        self.mask_certainty = float(mask_certainty)
        self.v_max, self.v_min = float(v_max), float(v_min)
        self.h_m_given = None if h_m is None else float(h_m)
        self.grid = CertaintyGrid(grid, cell, hit, miss, c_max)
        self.reset()

    def reset(self) -> None:
        self.grid.reset()
        self.binary = np.zeros(self.n_sectors, dtype=bool)
        self.primary = np.zeros(self.n_sectors)
        self._previous: float | None = None  # the last chosen direction (sector index)
        self._speed = 0.0
        self._tau_now = VFHP_TAU_SPARSE
        self._last: dict[str, float] = {"dhead": 0.0, "vel": 0.0, "valleys": 0.0, "blocked": 0.0}

    def _radii(self, v: float) -> tuple[float, float]:
        r = max(v, 0.0) / self.w_max
        return r, r

    def speed(self, h_c: float) -> float:
        """Speed control (m/s): ``v_max (1 - min(h_c, h_m) / h_m)``, at least ``v_min``, for a
        chosen direction whose primary histogram is ``h_c``."""
        h_m = self.h_m
        return max(self.v_min, self.v_max * (1.0 - min(h_c, h_m) / h_m))

    def thresholds(self, angles: np.ndarray) -> tuple[float, float]:
        """``(tau_low, tau_high)``: as given, else by the scan's density
        (:data:`VFHP_TAU_DENSE` for beams at most ``DENSE_GAP`` apart, else
        :data:`VFHP_TAU_SPARSE`)."""
        if self.tau is not None:
            return self.tau
        phi = np.sort(np.asarray(angles, dtype=np.float64))
        dense = phi.size > 1 and float(np.max(np.diff(phi))) <= DENSE_GAP
        self._tau_now = VFHP_TAU_DENSE if dense else VFHP_TAU_SPARSE
        return self._tau_now

    @property
    def h_m(self) -> float:
        """Speed control's ``h_m``: as given, else ``tau_high`` (a direction as dense as the
        blocking threshold is driven at ``v_min``)."""
        if self.h_m_given is not None:
            return self.h_m_given
        return (self.tau or self._tau_now)[1]

    def step(self, obs: Observation) -> Action:
        fresh = obs.pose is None
        pose = (0.0, 0.0, 0.0) if obs.pose is None else obs.pose
        x, y, th = pose
        if fresh:  # no odometry: nothing can be accumulated, the scan is all there is
            self.grid.reset()
        self.grid.follow(x, y)
        self.grid.update(pose, obs.ranges, obs.angles, obs.max_range)
        if fresh:
            self.grid.c[self.grid.c > 0] = self.grid.c_max
        dx, dy, c = self.grid.active(x, y, self.window)
        n = self.n_sectors
        seen = c
        if obs.target_distance is not None:  # what lies beyond the target does not block it
            beyond = np.hypot(dx, dy) > obs.target_distance + self.r_rs
            seen = np.where(beyond, 0.0, c)
        hp = primary_histogram(dx, dy, seen, n, self.r_rs, self.a, self.b)
        tau_low, tau_high = self.thresholds(np.asarray(obs.angles))
        hb = binary_histogram(hp, self.binary, tau_low, tau_high)
        self.primary, self.binary = hp, hb
        v_now = self._speed if obs.vel is None else float(obs.vel)
        r_r, r_l = self._radii(v_now)
        mask = masked_histogram(hb, dx, dy, c, th, r_r, r_l, self.r_rs, self.mask_certainty)
        bearing = obs.target_bearing if obs.target_bearing is not None else 0.0
        k_t = float(np.mod(th + bearing, 2.0 * math.pi) / self.alpha)
        k_h = float(np.mod(th, 2.0 * math.pi) / self.alpha)
        cands = candidates(mask.blocked, k_t, self.s_max)
        if cands:
            best = select(cands, k_t, k_h, self._previous, self.mu, n)
            self._previous = best
            direction = best * self.alpha
            dhead = float(_wrap(direction - th))
            dhead = min(max(dhead, -MAX_TURN), MAX_TURN)
            vel = self.speed(float(hp[round(best) % n]))
        else:  # the blocked rule
            rel = _wrap(np.arange(n) * self.alpha - th)
            left = float(hp[rel > 0].sum())
            right = float(hp[rel < 0].sum())
            dhead = MAX_TURN if left <= right else -MAX_TURN
            vel = 0.0
        self._speed = vel
        self._last = {
            "dhead": dhead,
            "vel": vel,
            "valleys": float(len(valleys(mask.blocked))),
            "blocked": float(not cands),
            "phi_r": mask.phi_r,
            "phi_l": mask.phi_l,
        }
        return Action(dhead=dhead, vel=vel, info=dict(self._last))

    def learn(self, event: str, obs: Observation | None = None) -> None:
        """VFH+ is fixed: never learns."""

    def introspect(self) -> dict[str, float]:
        return dict(self._last)
