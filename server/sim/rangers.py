"""The simulated rangers: a SICK PLS laser, Pioneer 1 sonars, and the paper's ideal sensors.

Each ranger owns its beam geometry and its error model, and reads a world through
:func:`server.sim.raycast.cast`. Readings are distances from the robot centre (m) along the
ranger's ``angles`` (robot frame, rad, ascending); a miss reads ``max_range``::

    ranger = make_ranger("sonar", model="realistic")
    ranges = ranger.read(pose, segs, unit_edges, rng)     # float32, shape (7,)
    ranger.geometry()                                      # protocol.SensorGeometry for RobotInfo

``model="ideal"`` is the paper's RS: exact readings. ``model="realistic"`` is Saphira's SS: laser
noise within the PLS's stated error, and sonars with a beam cone, specular misses at grazing
incidence, random dropouts and noise, averaged over repeated readings as the paper does.
"""

from __future__ import annotations

import math

import numpy as np

from hsoc.protocol import SensorGeometry

from .batch import cast_discs_many
from .geometry import Pose
from .raycast import Beams, Caster, Segments, cast, prepare_beams

#: Other robots seen as obstacles (a shared world, server/multi.py): centres ``(K, 2)``, radius.
Discs = tuple[np.ndarray, float]

# ---- SICK PLS (the paper: 180 deg, 0.5 deg resolution, 50 m range, 131 mm error)
#: 361 readings from -90 to +90 deg, as a PLS reports them.
LASER_ANGLES_DEG = np.linspace(-90.0, 90.0, 361)
LASER_MAX_RANGE = 50.0
#: The paper's 131 mm is the PLS's worst-case error: a Gaussian at a third of it, clipped there.
LASER_SIGMA = 0.044
LASER_ERROR_MAX = 0.131

# ---- Pioneer 1 sonar ring: 5 front sonars at 15 deg spacing plus the two sides
SONAR_ANGLES_DEG = np.array([-90.0, -30.0, -15.0, 0.0, 15.0, 30.0, 90.0])
#: Polaroid 6500 transducers, as fitted to a Pioneer 1, range to about 5 m.
SONAR_MAX_RANGE = 5.0
#: Main lobe of a Polaroid transducer: about 25 deg wide; the nearest echo inside it is reported.
SONAR_CONE_DEG = 25.0
#: Rays sampled across the cone: enough that a 0.3 m obstacle at 2 m is not missed between rays.
SONAR_CONE_RAYS = 5
#: Beyond this incidence angle (between the ray and the surface normal) a smooth wall reflects the
#: pulse away: no echo (the classic specular miss of sonar in corridors).
SONAR_SPECULAR_DEG = 65.0
#: Range noise: a fixed part (timing) plus a part proportional to range (speed of sound).
SONAR_SIGMA_FIXED = 0.01
SONAR_SIGMA_REL = 0.01
#: Chance that one ping returns nothing even from a good surface (crosstalk, soft surfaces).
SONAR_DROPOUT = 0.05
#: The paper reads each sonar several times and averages: readings per reported value.
SONAR_REPEATS = 3

# ---- the paper's ideal obstacle sensors
#: The paper does not give its obstacle sensors' range; 5 m is a Pioneer sonar's, and half the
#: 10 m rooms of the Table I and II worlds, so walls across the room stay visible.
IDEAL_MAX_RANGE = 5.0
#: The paper's 50 obstacle sensors spread over the front.
IDEAL_BEAMS = 50


class Ranger:
    """One ranger: its beam fan, range, and (in the realistic model) error model.

    ``angles`` ``(N,)`` float64 ascending; ``angles32`` the same as read-only float32 for packets.
    """

    device: str = ""

    def __init__(self, angles_deg: np.ndarray, max_range: float, realistic: bool) -> None:
        self.angles = np.radians(np.asarray(angles_deg, dtype=np.float64))
        self.angles32 = self.angles.astype(np.float32)
        self.angles32.setflags(write=False)
        self.max_range = float(max_range)
        self.realistic = realistic
        self.cone = 0.0
        self._beams: Beams = prepare_beams(self.angles)
        #: The ray caster: the fast one; the benchmark swaps in ``cast_brute`` to compare.
        self.caster: Caster = cast
        #: Whether a batched cast (server/sim/batch.py) followed by :meth:`finish` gives this
        #: ranger's reading: true unless the reading needs more than ranges (realistic sonar).
        self.batchable = True

    @property
    def beams(self) -> Beams:
        """The prepared beam fan (for a batched cast)."""
        return self._beams

    def finish(self, raw: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Exact ranges ``(N,)`` of one sweep -> the reading (float32): the error model's part."""
        return raw.astype(np.float32)

    def _with_discs(
        self, ranges: np.ndarray, pose: Pose, beams: Beams, discs: Discs | None
    ) -> np.ndarray:
        """``ranges`` lowered where a beam meets another robot's disc first."""
        if discs is None or len(discs[0]) == 0:
            return ranges
        near = cast_discs_many(np.array([pose]), beams, discs[0], discs[1], self.max_range)[0]
        return np.minimum(ranges, near)

    def geometry(self) -> SensorGeometry:
        """What a client needs to interpret the readings (for RobotInfo)."""
        return SensorGeometry(
            device=self.device,
            angles=tuple(float(a) for a in self.angles),
            max_range=self.max_range,
            cone=self.cone,
        )

    def read(
        self,
        pose: Pose,
        segs: Segments,
        unit_edges: np.ndarray,
        rng: np.random.Generator,
        discs: Discs | None = None,
    ) -> np.ndarray:
        """One sweep from the true ``pose``: float32 ranges ``(N,)`` (``discs``: other robots)."""
        ranges, _ = self.caster(pose, self._beams, segs, self.max_range, False)
        return self.finish(self._with_discs(ranges, pose, self._beams, discs), rng)


class IdealRanger(Ranger):
    """The paper's N obstacle-distance sensors over -90..+90 deg: exact in every model."""

    device = "ideal"

    def __init__(self, beams: int = IDEAL_BEAMS) -> None:
        if isinstance(beams, bool) or not isinstance(beams, int) or beams < 1:
            raise ValueError(f"ideal_beams must be an integer >= 1, got {beams!r}")
        angles = np.zeros(1) if beams == 1 else np.linspace(-90.0, 90.0, beams)
        super().__init__(angles, IDEAL_MAX_RANGE, realistic=False)


class LaserRanger(Ranger):
    """A SICK PLS: 361 beams at 0.5 deg; realistic readings carry the PLS's +-131 mm error."""

    device = "laser"

    def __init__(self, realistic: bool) -> None:
        super().__init__(LASER_ANGLES_DEG, LASER_MAX_RANGE, realistic)

    def finish(self, raw: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        ranges = raw
        if self.realistic:
            noise = np.clip(
                rng.normal(0.0, LASER_SIGMA, ranges.size), -LASER_ERROR_MAX, LASER_ERROR_MAX
            )
            hit = ranges < self.max_range  # a miss stays a miss
            ranges = np.where(hit, np.clip(ranges + noise, 0.0, self.max_range), ranges)
        return ranges.astype(np.float32)


class SonarRanger(Ranger):
    """Pioneer 1's seven sonars. Realistic: cone, specular misses, noise, averaged repeats.

    A realistic reading is made in steps:
    1. cast ``SONAR_CONE_RAYS`` rays across each sonar's cone (all sonars in one cast);
    2. a ray echoes if it hits a surface at an incidence below ``SONAR_SPECULAR_DEG``;
    3. the sonar's true echo is its nearest echoing ray (max range when none);
    4. ``repeats`` noisy pings of it, each dropping out with ``SONAR_DROPOUT``, are averaged over
       those that returned (a miss only when all of them missed).
    """

    device = "sonar"

    def __init__(self, realistic: bool, repeats: int = SONAR_REPEATS) -> None:
        super().__init__(SONAR_ANGLES_DEG, SONAR_MAX_RANGE, realistic)
        self.batchable = not realistic
        if repeats < 1:
            raise ValueError(f"sonar repeats must be >= 1, got {repeats}")
        self.repeats = repeats
        if realistic:
            self.cone = math.radians(SONAR_CONE_DEG)
            offsets = np.linspace(-0.5, 0.5, SONAR_CONE_RAYS) * self.cone
            rays = (self.angles[:, None] + offsets[None, :]).ravel()  # (7 * R,), sonar-major
            rays = np.clip(rays, -math.pi, math.pi)
            self._rays = rays
            self._order = np.argsort(rays, kind="stable")
            self._ray_beams = prepare_beams(rays[self._order])
            self._cos_inc_min = math.cos(math.radians(SONAR_SPECULAR_DEG))

    def read(
        self,
        pose: Pose,
        segs: Segments,
        unit_edges: np.ndarray,
        rng: np.random.Generator,
        discs: Discs | None = None,
    ) -> np.ndarray:
        if not self.realistic:
            return super().read(pose, segs, unit_edges, rng, discs)
        n_sonar = self.angles.size
        # 1. all cone rays at once, back in sonar-major order
        r_sorted, h_sorted = self.caster(pose, self._ray_beams, segs, self.max_range, True)
        assert h_sorted is not None
        robot_echo = None
        if discs is not None and len(discs[0]):
            # another robot is round: the ray meets its surface head-on and always echoes
            near = self._with_discs(r_sorted, pose, self._ray_beams, discs)
            robot_echo = np.empty(near.size, dtype=bool)
            robot_echo[self._order] = near < r_sorted
            r_sorted = near
        ranges = np.empty_like(r_sorted)
        hits = np.empty_like(h_sorted)
        ranges[self._order] = r_sorted
        hits[self._order] = h_sorted
        # 2. specular test: |cos(incidence)| = |ray x unit edge|
        ray_world = pose[2] + self._rays
        edge = unit_edges[np.maximum(hits, 0)]  # (R, 2); rows of misses are ignored below
        cos_inc = np.abs(np.cos(ray_world) * edge[:, 1] - np.sin(ray_world) * edge[:, 0])
        echo = (hits >= 0) & (cos_inc >= self._cos_inc_min)
        if robot_echo is not None:
            echo |= robot_echo
        # 3. nearest echo per sonar
        true = np.where(echo, ranges, self.max_range).reshape(n_sonar, -1).min(axis=1)
        # 4. repeated noisy pings, averaged over those that returned
        seen = true < self.max_range
        sigma = SONAR_SIGMA_FIXED + SONAR_SIGMA_REL * true
        pings = true[:, None] + sigma[:, None] * rng.standard_normal((n_sonar, self.repeats))
        back = seen[:, None] & (rng.random((n_sonar, self.repeats)) >= SONAR_DROPOUT)
        n_back = back.sum(axis=1)
        mean = np.where(back, pings, 0.0).sum(axis=1) / np.maximum(n_back, 1)
        out = np.where(n_back > 0, np.clip(mean, 0.0, self.max_range), self.max_range)
        return out.astype(np.float32)


def make_ranger(kind: str, model: str, ideal_beams: int = IDEAL_BEAMS) -> Ranger:
    """The ranger named ``kind`` ("laser" | "sonar" | "ideal") under ``model``."""
    realistic = model == "realistic"
    if kind == "laser":
        return LaserRanger(realistic)
    if kind == "sonar":
        return SonarRanger(realistic)
    if kind == "ideal":
        return IdealRanger(ideal_beams)
    raise ValueError(f"ranger must be 'laser', 'sonar' or 'ideal', got {kind!r}")
