"""Kinematics: how velocity and heading setpoints become one cycle's motion, and odometry noise.

Two drives with one interface, chosen by the simulator's ``model``:

- :class:`IdealDrive` is the paper's RS robot: no dynamics. Each cycle the heading moves toward
  its setpoint by at most 15 deg, then the robot moves one constant step, velocity * cycle.
- :class:`PioneerDrive` is Saphira's simulated Pioneer 1 (SS): differential drive with velocity
  and acceleration limits, heading setpoints reached over several cycles.

Typical use (the simulator's step)::

    m = drive.advance(setpoints, odometric_heading)   # -> Motion(dth, ds, along)
    # true pose: th += m.dth; (x, y) += m.ds * (cos, sin)(th_before + m.along)
    ds_o, dth_o = odometry_increment(m.ds, m.dth, rng)  # realistic: what the encoders measure

Heading control closes on the *odometric* heading, as a Pioneer's firmware does, so the true
heading drifts with the odometry in the realistic model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import wrap

#: The paper's steering limit per step (RS): |delta theta| <= 15 deg.
IDEAL_MAX_TURN = math.radians(15.0)
#: Default max speed of both models (m/s): a Pioneer 1's practical top speed.
DEFAULT_MAX_VEL = 0.6
#: SETV may raise the ideal model's max speed up to this (it has no motors to limit it); the
#: collision check sub-steps long moves, so nothing tunnels through a wall.
IDEAL_VEL_CEILING = 5.0

# ---- Pioneer 1 (SS), in SI units
P1_MAX_VEL = 0.6  # m/s, top translational speed; SETV cannot exceed it
P1_ACCEL = 0.3  # m/s^2, default translational acceleration (SETA +)
P1_DECEL = 0.3  # m/s^2, default translational deceleration (SETA -)
P1_MAX_RVEL = math.radians(100.0)  # rad/s, top rotational speed; SETRV cannot exceed it
P1_ROT_ACCEL = math.radians(200.0)  # rad/s^2, default rotational acceleration (SETRA +)
P1_ROT_DECEL = math.radians(200.0)  # rad/s^2, default rotational deceleration (SETRA -)
#: Heading loop gain (1/s): the rotational velocity asked per radian of heading error. Below
#: 1/cycle, so the discrete loop does not overshoot; the braking term below does the rest.
P1_HEAD_KP = 4.0

# ---- odometry errors of the realistic model (per-step Gaussian, seeded)
#: Distance error: standard deviation as a fraction of the distance travelled.
ODO_SIGMA_DIST = 0.01
#: Rotation error: standard deviation as a fraction of the rotation.
ODO_SIGMA_TURN = 0.02
#: Heading drift while translating (rad per metre): unequal wheel diameters.
ODO_SIGMA_DRIFT = 0.005


@dataclass(slots=True)
class Setpoints:
    """What the commands ask: a translational velocity, and a heading *or* a rotation rate.

    ``head`` is in the odometry frame (rad); ``rvel`` not None means rotate at that rate
    (RVEL/ROTATE) and ignore ``head`` until a HEAD/DHEAD replaces it.
    """

    vel: float = 0.0
    head: float = 0.0
    rvel: float | None = None


@dataclass(slots=True, frozen=True)
class Motion:
    """One cycle's true motion: rotate by ``dth``, translate ``ds`` along ``th0 + along``.

    ``along`` is ``dth`` for the ideal model (turn, then move: the paper's order) and ``dth / 2``
    for the differential drive (a chord of the arc driven during the cycle).
    """

    dth: float
    ds: float
    along: float


def _clip(x: float, lim: float) -> float:
    return lim if x > lim else -lim if x < -lim else x


class IdealDrive:
    """The paper's RS robot: heading first (at most 15 deg a step), then one constant step."""

    vel_ceiling = IDEAL_VEL_CEILING

    def __init__(self, cycle: float) -> None:
        self.cycle = cycle
        #: 15 deg per cycle: the paper's limit, as a rate, so SETRV speaks the same units.
        self.rvel_ceiling = IDEAL_MAX_TURN / cycle
        self.reset()

    def reset(self) -> None:
        """Back to the power-up limits, at rest."""
        self.max_vel = DEFAULT_MAX_VEL
        self.max_rvel = self.rvel_ceiling
        self.accel, self.decel = P1_ACCEL, P1_DECEL  # stored for SETA; no effect without dynamics
        self.rot_accel, self.rot_decel = P1_ROT_ACCEL, P1_ROT_DECEL
        self.v = 0.0
        self.w = 0.0

    def halt(self) -> None:
        """Stop dead (E_STOP, motors off, teleport): there is no momentum to lose."""
        self.v = self.w = 0.0

    def stalled(self) -> None:
        """The translation was blocked: no forward velocity this cycle."""
        self.v = 0.0

    def advance(self, sp: Setpoints, odo_th: float) -> Motion:
        """One cycle: turn toward the setpoint by at most ``max_rvel * cycle``, then step."""
        lim = self.max_rvel * self.cycle
        if sp.rvel is not None:
            dth = _clip(sp.rvel * self.cycle, lim)
        else:
            dth = _clip(wrap(sp.head - odo_th), lim)
        ds = _clip(sp.vel, self.max_vel) * self.cycle
        self.v = ds / self.cycle
        self.w = dth / self.cycle
        return Motion(dth, ds, dth)


class PioneerDrive:
    """Saphira's simulated Pioneer 1: velocity/acceleration-limited differential drive."""

    vel_ceiling = P1_MAX_VEL
    rvel_ceiling = P1_MAX_RVEL

    def __init__(self, cycle: float) -> None:
        self.cycle = cycle
        self.reset()

    def reset(self) -> None:
        """Back to the power-up limits, at rest."""
        self.max_vel = DEFAULT_MAX_VEL
        self.max_rvel = P1_MAX_RVEL
        self.accel, self.decel = P1_ACCEL, P1_DECEL
        self.rot_accel, self.rot_decel = P1_ROT_ACCEL, P1_ROT_DECEL
        self.v = 0.0
        self.w = 0.0

    def halt(self) -> None:
        """Stop dead: an emergency stop, motors off, or a teleport."""
        self.v = self.w = 0.0

    def stalled(self) -> None:
        """The wheels are blocked: the translational velocity collapses."""
        self.v = 0.0

    @staticmethod
    def _ramp(cur: float, goal: float, up: float, down: float) -> float:
        """Move ``cur`` toward ``goal`` by at most ``up`` speeding up, ``down`` slowing down."""
        diff = goal - cur
        faster = (cur >= 0.0 and diff > 0.0) or (cur <= 0.0 and diff < 0.0)
        return cur + _clip(diff, up if faster else down)

    def advance(self, sp: Setpoints, odo_th: float) -> Motion:
        """One cycle of the firmware's velocity loops, integrated over ``cycle``.

        1. ramp v toward the velocity setpoint within the acceleration limits;
        2. ask a rotational velocity: the RVEL setpoint, or from the heading error a P-term
           capped by the top speed and by the speed from which the decel still stops on target;
        3. ramp w toward it; 4. return the arc driven.
        """
        dt = self.cycle
        self.v = self._ramp(self.v, _clip(sp.vel, self.max_vel), self.accel * dt, self.decel * dt)
        if sp.rvel is not None:
            w_goal = _clip(sp.rvel, self.max_rvel)
        else:
            err = wrap(sp.head - odo_th)
            mag = min(
                self.max_rvel, P1_HEAD_KP * abs(err), math.sqrt(2.0 * self.rot_decel * abs(err))
            )
            w_goal = math.copysign(mag, err)
        self.w = _clip(
            self._ramp(self.w, w_goal, self.rot_accel * dt, self.rot_decel * dt), self.max_rvel
        )
        dth = self.w * dt
        return Motion(dth, self.v * dt, 0.5 * dth)


Drive = IdealDrive | PioneerDrive


def odometry_increment(ds: float, dth: float, rng: np.random.Generator) -> tuple[float, float]:
    """What the wheel encoders report for a true motion: ``(ds, dth)`` with proportional noise."""
    n_s, n_t = rng.standard_normal(2)
    ds_o = ds + ODO_SIGMA_DIST * abs(ds) * float(n_s)
    dth_o = dth + (ODO_SIGMA_TURN * abs(dth) + ODO_SIGMA_DRIFT * abs(ds)) * float(n_t)
    return ds_o, dth_o
