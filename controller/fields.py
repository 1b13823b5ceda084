"""The paper's sensor fields: what the OA/TS modules and the OD/TA/TD networks read.

Calvo & Romero (section II) give the robot three fields of 50 sensors each: obstacle distances over
the front, target direction all around, target distance. CONTROLLER.md ("Reconstruction to start
from") fixes their encodings, which this module implements:

1. obstacle proximity ``o_k = 1 - min(d_k, R)/R``: 1 at contact, 0 when nothing is within the reach
   ``R``, for any ranger (7 sonars, 50 ideal beams, 361 laser beams);
2. target direction: triangular receptive fields around the full circle, at most two active,
   summing to 1, so :func:`decode_bearing` recovers the bearing exactly;
3. target distance: triangular receptive fields over ``delta = min(d, d_max)/d_max`` in [0, 1],
   decoded by :func:`decode_distance`.

With no target both target fields are all zeros, which every consumer reads as "no target".

Typical use::

    o = obstacle_field(scan.ranges, scan.max_range)          # (N,) in [0, 1]
    a = target_direction_field(obs.target_bearing)           # (50,), sums to 1 (or all 0)
    bearing = decode_bearing(a)                              # == obs.target_bearing, or None
"""

from __future__ import annotations

import math

import numpy as np

from . import kernels

#: The paper's field size: "There are 50 of each type of sensor" (section II).
N_SENSORS = 50

#: How far (m) an obstacle matters. A Pioneer 1 (radius 0.25 m) at the default 0.3 m/s turns with
#: a radius of about 0.3 m through its heading loop (0.11 m for the paper's ideal 15 deg a cycle),
#: so turning away takes about 0.65 m ahead and a U-turn 0.85 m of lateral room; 1.5 m is 50 cycles
#: of warning head-on: far enough that OA turns gently first and harder as it closes in, near
#: enough that the field goes dark crossing open floor (the middle of a 10 m room is 5 m from
#: every wall), so the output neuron's "w_OA = 0 when no obstacle is in range" (CONTROLLER.md)
#: happens. (OA alone hugs walls, so it is within reach of something most of the time.)
DEFAULT_REACH = 1.5

#: Distance (m) mapped to delta = 1 by the target distance field. The Table I-IV worlds are
#: 10 x 10 m: beyond 10 m a target is simply "far" (larger worlds saturate there), and the TD
#: network need not tell far distances apart; 50 sensors then resolve 0.2 m.
DEFAULT_D_MAX = 10.0

_TWO_PI = 2.0 * math.pi


def wrap_angle(a: float) -> float:
    """Wrap an angle (rad) to (-pi, pi]."""
    w = math.remainder(a, _TWO_PI)  # in [-pi, pi]
    return math.pi if w == -math.pi else w


# -- 1. obstacle proximity ---------------------------------------------------------------------


def obstacle_field(
    ranges: np.ndarray, max_range: float, reach: float = DEFAULT_REACH
) -> np.ndarray:
    """Obstacle proximity per beam, ``o_k = 1 - min(d_k, R)/R`` with ``R = reach``.

    ``ranges``: shape (N,), metres; a reading >= ``max_range`` (or NaN/inf) means nothing seen and
    gives 0 even when ``reach > max_range``; a negative reading is contact (1). Returns float64
    shape (N,), values in [0, 1].
    """
    if reach <= 0.0:
        raise ValueError(f"reach must be > 0, got {reach!r}")
    d = np.asarray(ranges, dtype=np.float64)
    return kernels.proximity(d, float(max_range), float(reach))


# -- 2. target direction -----------------------------------------------------------------------


def direction_centres(n: int = N_SENSORS) -> np.ndarray:
    """Preferred directions (rad) of the ``n`` direction sensors, shape (n,).

    Sensor 0 looks straight ahead, the others follow counter-clockwise every ``2 pi/n``, wrapped to
    (-pi, pi]: the paper's target sensors are "all around the robot".
    """
    return np.array([wrap_angle(j * _TWO_PI / n) for j in range(n)])


def target_direction_field(bearing: float | None, n: int = N_SENSORS) -> np.ndarray:
    """Triangular receptive fields of width ``2 pi/n`` around the circle, shape (n,).

    ``bearing``: rad in the robot frame (CCW+), any value (wrapped). At most two adjacent sensors
    are active and they sum to 1 (linear interpolation between the two nearest centres), so the
    bearing is recoverable exactly. ``None`` (no target) gives all zeros.
    """
    a = np.zeros(n)
    if bearing is None:
        return a
    u = (bearing % _TWO_PI) / (_TWO_PI / n)  # position in units of sensor spacing, [0, n]
    j = math.floor(u)
    t = u - j
    a[j % n] = 1.0 - t
    a[(j + 1) % n] += t
    return a


def decode_bearing(field: np.ndarray) -> float | None:
    """The bearing (rad, (-pi, pi]) a direction field encodes; None for an all-zero field.

    Interpolates around the most active sensor with its two neighbours, so it is exact for
    :func:`target_direction_field` and degrades gracefully for a noisy field.
    """
    a = np.asarray(field, dtype=np.float64)
    n = a.shape[0]
    j, lo, mid, hi = kernels.peak(a)
    total = lo + mid + hi
    if total <= 0.0:
        return None
    step = _TWO_PI / n
    return wrap_angle(j * step + step * (hi - lo) / total)


# -- 3. target distance ------------------------------------------------------------------------


def distance_centres(n: int = N_SENSORS) -> np.ndarray:
    """Preferred normalised distances of the ``n`` distance sensors: ``linspace(0, 1, n)``."""
    return np.linspace(0.0, 1.0, n)


def target_distance_field(
    distance: float | None, n: int = N_SENSORS, d_max: float = DEFAULT_D_MAX
) -> np.ndarray:
    """Triangular receptive fields over ``delta = min(d, d_max)/d_max``, shape (n,).

    Sensor ``i`` is tuned to ``delta_i = i/(n-1)``: "the closer the specific distance is to the real
    distance, the greater is the sensor output" (section II). At most two adjacent sensors are
    active, summing to 1. ``None`` (no target) gives all zeros.
    """
    if n < 2:
        raise ValueError(f"the distance field needs n >= 2 sensors, got {n}")
    b = np.zeros(n)
    if distance is None:
        return b
    delta = min(max(distance, 0.0), d_max) / d_max
    u = delta * (n - 1)
    i = min(math.floor(u), n - 2)  # delta = 1 sits on the last centre: t = 1 at i = n-2
    t = u - i
    b[i] = 1.0 - t
    b[i + 1] = t
    return b


def decode_distance(field: np.ndarray, d_max: float = DEFAULT_D_MAX) -> float | None:
    """The distance (m, at most ``d_max``) a distance field encodes; None for an all-zero field."""
    b = np.asarray(field, dtype=np.float64)
    n = b.shape[0]
    i = int(np.argmax(b))
    lo = b[i - 1] if i > 0 else 0.0
    hi = b[i + 1] if i < n - 1 else 0.0
    total = lo + b[i] + hi
    if total <= 0.0:
        return None
    delta = (i + (hi - lo) / total) / (n - 1)
    return min(max(delta, 0.0), 1.0) * d_max
