"""The world: N encounters flown in lockstep, and what the simulator knows about them.

:class:`EncounterWorld` owns the ownship dynamics (kinematic or JSBSim), the intruders' flight and
the camera. Each :meth:`~EncounterWorld.step` advances every encounter by one camera frame and
measures, from the truth:

* the **obstacle state** ``(u, v, O)`` the method works with — the intruder's centre in image
  coordinates and the pixels it covers — computed analytically (no rendering): the centre is
  projected through the pinhole, and ``O`` is the intruder's orthographic projected area
  (``shapes.ShapeArea``: the primitives' closed-form areas, corrected for their overlaps)
  scaled by ``(f / depth)²`` and clipped to the image. The renderer's coverage gives the exact
  area of a drawn frame; this analytic ``O`` agrees with it to about 10% (tested), and is fast
  enough for millions of steps per second;
* the **separations** between ownship and intruder (horizontal, vertical, 3-D) with their minima
  over continuous time: between two frames the relative motion is taken as linear and the
  closest point on that segment is used, so a fast pass between frames is not missed;
* **NMAC** (the segment enters the intruder class's NMAC cylinder, ``sim/volumes.py``: 152.4 m
  and 30.48 m against aircraft, the small NMAC against drones and birds), **loss of well clear**
  (it enters the class's well-clear cylinder, where one is defined) and **collision** (3-D
  separation under the intruder type's collision radius: the bodies touch).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skydodge.geometry import body_to_world, project, world_to_camera
from skydodge.sim.camera import PinholeCamera
from skydodge.sim.encounters import EncounterSpec
from skydodge.sim.intruders import CATALOGUE, KINDS, IntruderTrack
from skydodge.sim.ownship import KinematicOwnship, OwnshipModel
from skydodge.sim.volumes import PROTECTION, ProtectionVolumes


@dataclass
class ObstacleState:
    """The true obstacle state of N encounters, in the method's image coordinates."""

    u: np.ndarray  # (N,) px, right of the image centre (0 when not visible)
    v: np.ndarray  # (N,) px, below the image centre (0 when not visible)
    pixels: np.ndarray  # (N,) O: projected area in pixels inside the image
    visible: np.ndarray  # (N,) bool: some of the intruder is inside the image
    range_m: np.ndarray  # (N,) 3-D distance camera → intruder


# The world's arrays with one entry per encounter (besides its track, ownship, cylinders and
# obstacle), which keep() subsets.
PER_ENCOUNTER = (
    "time",
    "duration",
    "collision_radius",
    "mission_heading",
    "min_horizontal",
    "min_vertical",
    "min_separation",
    "nmac",
    "lowc",
    "collision",
    "seen",
    "range_rate",
    "intruder_position",
    "intruder_heading",
    "relative",
)


@dataclass(frozen=True)
class Truth:
    """What the simulator knows of N encounters' obstacles beyond the ``Avoid-v0`` features:
    what the sensor model (``perception/sensor_model/``) conditions the chain's answer on."""

    pixels: np.ndarray  # (N,) the obstacle's true pixel count
    visible: np.ndarray  # (N,) bool: some of it in the image
    above_horizon: np.ndarray  # (N,) bool: the sky behind it, not the ground
    kind: np.ndarray  # (N,) int: its class, an index into sim/intruders.KINDS


def intruder_track(specs: list[EncounterSpec]) -> IntruderTrack:
    """Batch the intruders of several specs into one closed-form track."""
    weaves = max((len(s.intruder.weave_amplitude_m) for s in specs), default=0)
    amplitude = np.zeros((len(specs), weaves))
    frequency = np.zeros((len(specs), weaves))
    start, duration = np.zeros(len(specs)), np.zeros(len(specs))
    turn_rate, climb_rate = np.zeros(len(specs)), np.zeros(len(specs))
    for i, spec in enumerate(specs):
        k = len(spec.intruder.weave_amplitude_m)
        amplitude[i, :k] = spec.intruder.weave_amplitude_m
        frequency[i, :k] = 2 * np.pi * np.asarray(spec.intruder.weave_frequency_hz)
        if (m := spec.intruder.manoeuvre) is not None:
            start[i], duration[i] = m.start_s, m.duration_s
            turn_rate[i], climb_rate[i] = np.radians(m.turn_rate_deg_s), m.climb_rate
        else:
            start[i] = np.inf
    return IntruderTrack(
        kind=np.array([KINDS.index(s.intruder.kind) for s in specs]),
        start_position=np.array(
            [[s.intruder.north_m, s.intruder.east_m, -s.intruder.altitude_m] for s in specs]
        ),
        heading=np.radians([s.intruder.heading_deg for s in specs]),
        speed=np.array([s.intruder.speed for s in specs]),
        climb_rate=climb_rate,
        turn_rate=turn_rate,
        manoeuvre_start=start,
        manoeuvre_duration=duration,
        weave_amplitude=amplitude,
        weave_frequency=frequency,
        time_to_cpa=np.array([s.cpa.time_s for s in specs]),
        flap_phase0=np.array([s.intruder.flap_phase for s in specs]),
    )


def norm(vectors: np.ndarray) -> np.ndarray:
    """Euclidean norms of the rows of (N, D) vectors (``np.linalg.norm`` is slower here)."""
    return np.sqrt(np.einsum("nd,nd->n", vectors, vectors))


def segment_closest(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Point of each segment start→end (N, D) closest to the origin: the relative position at
    the continuous-time closest approach between two frames."""
    delta = end - start
    length2 = np.einsum("nd,nd->n", delta, delta)
    safe = np.where(length2 > 0, length2, 1.0)
    s = np.clip(-np.einsum("nd,nd->n", start, delta) / safe, 0.0, 1.0)
    return start + s[:, None] * delta


def segment_enters_cylinder(
    start: np.ndarray, end: np.ndarray, radius: np.ndarray, half_height: np.ndarray
) -> np.ndarray:
    """Does each segment start→end (N, 3) pass through the vertical cylinder of ``radius`` and
    ``half_height`` (scalars, or one per segment) about the origin? A cylinder of zero size is
    never entered. Exactly: the parameters ``s ∈ [0, 1]`` inside the radius
    form an interval (a quadratic inequality), those inside the height another (a linear one),
    and the segment enters the cylinder where the two overlap. This is the NMAC test."""
    delta = end - start
    # Horizontal: |p + s d|² < r²  ⇔  a s² + b s + c < 0.
    a = np.einsum("ni,ni->n", delta[:, :2], delta[:, :2])
    b = 2.0 * np.einsum("ni,ni->n", start[:, :2], delta[:, :2])
    c = np.einsum("ni,ni->n", start[:, :2], start[:, :2]) - radius**2
    moving = a > 1e-12
    root = np.sqrt(np.maximum(b**2 - 4 * a * c, 0.0))
    safe_a = np.where(moving, a, 1.0)
    h_low = np.where(moving, (-b - root) / (2 * safe_a), np.where(c < 0, -np.inf, np.inf))
    h_high = np.where(moving, (-b + root) / (2 * safe_a), np.where(c < 0, np.inf, -np.inf))
    h_high = np.where(moving & (b**2 - 4 * a * c <= 0), -np.inf, h_high)
    # Vertical: |z + s dz| < h.
    dz, z = delta[:, 2], start[:, 2]
    climbing = np.abs(dz) > 1e-12
    safe_dz = np.where(climbing, dz, 1.0)
    bounds = np.sort(np.stack([(-half_height - z) / safe_dz, (half_height - z) / safe_dz]), axis=0)
    inside_level = np.abs(z) < half_height
    v_low = np.where(climbing, bounds[0], np.where(inside_level, -np.inf, np.inf))
    v_high = np.where(climbing, bounds[1], np.where(inside_level, np.inf, -np.inf))
    low = np.maximum(np.maximum(h_low, v_low), 0.0)
    high = np.minimum(np.minimum(h_high, v_high), 1.0)
    return low < high


class EncounterWorld:
    """N encounters flown in lockstep at the camera's frame rate ``dt``, each judged by its
    intruder class's ``volumes``."""

    def __init__(
        self,
        camera: PinholeCamera,
        ownship: OwnshipModel | None = None,
        dt: float = 0.1,
        volumes: ProtectionVolumes = PROTECTION,
    ) -> None:
        self.camera = camera
        self.ownship = ownship or KinematicOwnship()
        self.dt = dt
        self.volumes = volumes
        self.specs: list[EncounterSpec] = []

    # ---------------------------------------------------------------- reset
    def reset(self, specs: list[EncounterSpec]) -> None:
        """Start the given encounters at t = 0."""
        self.specs = list(specs)
        n = len(specs)
        self.time = np.zeros(n)
        self.track = intruder_track(specs)
        self.duration = np.array([spec.duration_s for spec in specs])
        self.collision_radius = np.array(
            [CATALOGUE[s.intruder.kind].collision_radius for s in specs]
        )
        self.cylinders = self._cylinders(specs)
        self.ownship.reset(*self._ownship_initial(specs))
        self.mission_heading = self.ownship.state.yaw.copy()
        self.min_horizontal, self.min_vertical, self.min_separation = np.full((3, n), np.inf)
        self.nmac, self.lowc, self.collision, self.seen = np.zeros((4, n), bool)
        self.range_rate = np.zeros(n)
        self.intruder_position, self.intruder_heading = np.zeros((n, 3)), np.zeros(n)
        self.relative = np.zeros((n, 3))
        self.obstacle = ObstacleState(
            u=np.zeros(n),
            v=np.zeros(n),
            pixels=np.zeros(n),
            visible=np.zeros(n, bool),
            range_m=np.zeros(n),
        )
        self._start_measurements(np.arange(n))

    def reset_rows(self, rows: np.ndarray, specs: list[EncounterSpec]) -> None:
        """Restart only the encounters at ``rows`` with new specs, leaving the others flying
        (the vector env's autoreset; kinematic backend only)."""
        if not isinstance(self.ownship, KinematicOwnship):
            raise TypeError("partial resets need the kinematic ownship")
        for row, spec in zip(rows, specs, strict=True):
            self.specs[row] = spec
        fresh = intruder_track(specs)
        extra = fresh.weave_amplitude.shape[1] - self.track.weave_amplitude.shape[1]
        if extra > 0:  # a spec with more weave terms than any so far: widen, with zeros
            self.track.weave_amplitude = np.pad(self.track.weave_amplitude, ((0, 0), (0, extra)))
            self.track.weave_frequency = np.pad(self.track.weave_frequency, ((0, 0), (0, extra)))
        for name, value in vars(fresh).items():
            array = getattr(self.track, name)
            if name.startswith("weave"):
                array[rows] = 0.0
                array[rows, : value.shape[1]] = value
            else:
                array[rows] = value
        self.time[rows] = 0.0
        self.duration[rows] = [spec.duration_s for spec in specs]
        self.collision_radius[rows] = [CATALOGUE[s.intruder.kind].collision_radius for s in specs]
        for name, values in self._cylinders(specs).items():
            self.cylinders[name][rows] = values
        self.ownship.reset_rows(rows, *self._ownship_initial(specs))
        self.mission_heading[rows] = self.ownship.state.yaw[rows]
        self._start_measurements(rows)

    def keep(self, rows: np.ndarray) -> None:
        """Fly on with the encounters at ``rows`` only, in that order (a rollout drops those
        that have ended, ``rollout.py``; kinematic backend only)."""
        if not isinstance(self.ownship, KinematicOwnship):
            raise TypeError("dropping encounters needs the kinematic ownship")
        self.specs = [self.specs[row] for row in rows]
        self.track = self.track.subset(rows)
        self.ownship.keep(rows)
        self.cylinders = {name: values[rows] for name, values in self.cylinders.items()}
        self.obstacle = ObstacleState(**{k: v[rows] for k, v in vars(self.obstacle).items()})
        for name in PER_ENCOUNTER:
            setattr(self, name, getattr(self, name)[rows])

    def _cylinders(self, specs: list[EncounterSpec]) -> dict[str, np.ndarray]:
        """Each encounter's NMAC and well-clear cylinders, from its intruder's class (a class
        without a well clear gets a cylinder of zero size, never entered)."""
        classes = [self.volumes.of(spec.intruder.kind) for spec in specs]
        well_clear = [c.well_clear for c in classes]
        return {
            "nmac_horizontal": np.array([c.nmac.horizontal_m for c in classes]),
            "nmac_vertical": np.array([c.nmac.vertical_m for c in classes]),
            "wc_horizontal": np.array([w.horizontal_m if w else 0.0 for w in well_clear]),
            "wc_vertical": np.array([w.vertical_m if w else 0.0 for w in well_clear]),
        }

    @staticmethod
    def _ownship_initial(specs: list[EncounterSpec]):
        position = np.array(
            [[s.ownship.north_m, s.ownship.east_m, -s.ownship.altitude_m] for s in specs]
        )
        heading = np.radians([s.ownship.heading_deg for s in specs])
        airspeed = np.array([s.ownship.airspeed for s in specs])
        return position, heading, airspeed

    def _start_measurements(self, rows: np.ndarray) -> None:
        """Zero the records of the encounters at ``rows`` and measure their first frame."""
        for record, value in (
            (self.min_horizontal, np.inf),
            (self.min_vertical, np.inf),
            (self.min_separation, np.inf),
            (self.nmac, False),
            (self.lowc, False),
            (self.collision, False),
            (self.seen, False),
            (self.range_rate, 0.0),
        ):
            record[rows] = value
        track = self.track.subset(rows)
        position, heading = track.position_and_heading(self.time[rows])
        self.intruder_position[rows], self.intruder_heading[rows] = position, heading
        self.relative[rows] = position - self.ownship.state.position[rows]
        self._update_separations(self.relative, self.relative, rows)
        first = self.observe(rows)
        for name, value in vars(first).items():
            getattr(self.obstacle, name)[rows] = value
        self.seen[rows] |= first.visible

    # ----------------------------------------------------------------- step
    def step(self, heading_ref: np.ndarray, bank_ref: np.ndarray) -> None:
        """Fly one frame: the ownship tracks the references; the intruders follow their tracks."""
        self.ownship.step(heading_ref, bank_ref, self.dt)
        self.time = self.time + self.dt
        self.intruder_position, self.intruder_heading = self.track.position_and_heading(self.time)
        previous = self.relative
        self.relative = self.intruder_position - self.ownship.state.position
        self._update_separations(previous, self.relative, slice(None))
        self.range_rate = (norm(self.relative) - norm(previous)) / self.dt
        self.obstacle = self.observe()
        self.seen |= self.obstacle.visible

    def _update_separations(self, previous: np.ndarray, current: np.ndarray, rows) -> None:
        """Fold the continuous-time minima over the segment previous → current into the record."""
        previous, current = previous[rows], current[rows]
        closest_3d = segment_closest(previous, current)
        separation = norm(closest_3d)
        min_horizontal = norm(segment_closest(previous[:, :2], current[:, :2]))
        crosses_level = previous[:, 2] * current[:, 2] <= 0
        min_vertical = np.where(
            crosses_level, 0.0, np.minimum(np.abs(previous[:, 2]), np.abs(current[:, 2]))
        )
        self.min_horizontal[rows] = np.minimum(self.min_horizontal[rows], min_horizontal)
        self.min_vertical[rows] = np.minimum(self.min_vertical[rows], min_vertical)
        self.min_separation[rows] = np.minimum(self.min_separation[rows], separation)
        cylinders = {name: values[rows] for name, values in self.cylinders.items()}
        self.nmac[rows] |= segment_enters_cylinder(
            previous, current, cylinders["nmac_horizontal"], cylinders["nmac_vertical"]
        )
        self.lowc[rows] |= segment_enters_cylinder(
            previous, current, cylinders["wc_horizontal"], cylinders["wc_vertical"]
        )
        self.collision[rows] |= separation < self.collision_radius[rows]

    # -------------------------------------------------------------- observe
    def truth(self) -> Truth:
        """The obstacles' truth as the sensor model reads it (:class:`Truth`)."""
        above = self.relative[:, 2] < 0.0  # NED: the intruder higher than the ownship
        return Truth(self.obstacle.pixels, self.obstacle.visible, above, self.track.kind)

    def camera_pose(self, rows=slice(None)) -> tuple[np.ndarray, np.ndarray]:
        s = self.ownship.state
        attitude = body_to_world(s.roll[rows], s.pitch[rows], s.yaw[rows])
        return self.camera.pose(s.position[rows], attitude)

    def intruder_attitude(self) -> np.ndarray:
        return self.track.attitude(self.intruder_heading, self.time)

    def observe(self, rows: np.ndarray | None = None) -> ObstacleState:
        """The true obstacle state ``(u, v, O)`` (module docstring), of all encounters or of
        those at ``rows``."""
        track = self.track if rows is None else self.track.subset(rows)
        rows = slice(None) if rows is None else rows
        camera_position, camera_to_world = self.camera_pose(rows)
        intruder = self.intruder_position[rows]
        uv, depth = project(
            world_to_camera(intruder, camera_position, camera_to_world), self.camera.focal_px
        )
        line_of_sight = intruder - camera_position
        range_m = np.sqrt(np.einsum("ni,ni->n", line_of_sight, line_of_sight))
        direction_body = track.to_body(
            -line_of_sight / range_m[:, None], self.intruder_heading[rows], self.time[rows]
        )
        area_m2 = np.zeros(len(range_m))
        for code, kind in enumerate(KINDS):
            of_kind = track.kind == code
            if of_kind.any():
                area_m2[of_kind] = CATALOGUE[kind].area.area(direction_body[of_kind])
        in_front = depth > 0
        safe_depth = np.where(in_front, depth, 1.0)
        area_px = np.where(in_front, area_m2 * (self.camera.focal_px / safe_depth) ** 2, 0.0)
        # Clip the intruder, as an equal-area square about its centre, to the image.
        half = 0.5 * np.sqrt(area_px)
        uv = np.where(in_front[:, None], uv, 0.0)
        w2, h2 = 0.5 * self.camera.width, 0.5 * self.camera.height
        u0, u1 = np.clip(uv[:, 0] - half, -w2, w2), np.clip(uv[:, 0] + half, -w2, w2)
        v0, v1 = np.clip(uv[:, 1] - half, -h2, h2), np.clip(uv[:, 1] + half, -h2, h2)
        inside = np.where(half > 0, (u1 - u0) * (v1 - v0) / np.maximum(4 * half**2, 1e-12), 0.0)
        pixels = area_px * inside
        visible = in_front & (pixels > 0)
        u = np.where(visible, 0.5 * (u0 + u1), 0.0)
        v = np.where(visible, 0.5 * (v0 + v1), 0.0)
        return ObstacleState(
            u=u, v=v, pixels=np.where(visible, pixels, 0.0), visible=visible, range_m=range_m
        )

    # --------------------------------------------------------------- render
    def scenes(self) -> list:
        """One renderer :class:`~skydodge.sim.render.Scene` per encounter, at the current time."""
        from skydodge.sim.render import IntruderPose, Scene

        camera_position, camera_to_world = self.camera_pose()
        attitude = self.intruder_attitude()
        shapes = self.track.shapes(self.time)
        return [
            Scene(
                camera_position=camera_position[i],
                camera_to_world=camera_to_world[i],
                intruders=[IntruderPose(self.intruder_position[i], attitude[i], shapes[i])],
                time=float(self.time[i]),
            )
            for i in range(len(self.specs))
        ]

    @property
    def finished(self) -> np.ndarray:
        """Encounters whose scheduled duration is over."""
        return self.time >= self.duration - 1e-9
