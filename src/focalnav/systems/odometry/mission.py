"""Odometry system, the simulated mission: the multirotor flies the scenario's waypoints at 5 m over
the field (stop-yaw-go, setpoints slew-limited, gusts), with IMU, rangefinder and GPS; the
downward camera's frames are rendered on demand (:func:`render_frame`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from dataclasses import field as dataclass_field

import numpy as np

from focalnav.core.errors import ConfigError
from focalnav.core.geometry import Pose, matrix_from_quat_wxyz
from focalnav.core.trajectory import path_length

#: GPS of the comparison: a consumer receiver whose error wanders slowly (Gauss-Markov).
GPS_CONFIG = {"horizontal_std_m": 0.8, "vertical_std_m": 1.5, "correlation_time_s": 60.0, "rate_hz": 5.0}
GUST_ACCEL_STD = 0.3  # m/s^2: a breezy day, so that roll and pitch vary as outdoors
SETPOINT_ACCEL = 1.5  # m/s^2: slew limit of the mission's velocity setpoints (as PX4's jerk-limited missions)


class _SmoothSetpoints:
    """Wrap a velocity-setpoint controller so that the horizontal setpoint changes by at most
    ``accel`` m/s^2 (the bare controller steps from hover to full speed, which tilts the
    vehicle by ~22 deg in 0.1 s; a mission planner ramps it)."""

    def __init__(self, inner, accel: float) -> None:
        self.inner, self.accel = inner, float(accel)
        self._v = np.zeros(2)
        self._t: float | None = None

    def reset(self) -> None:
        self.inner.reset()
        self._v = np.zeros(2)
        self._t = None

    def __call__(self, t, state, readings=None):
        from focalnav.world.vehicles import MultirotorCommand

        cmd = self.inner(t, state, readings)
        dt = 0.0 if self._t is None else float(t) - self._t
        self._t = float(t)
        want = np.array([cmd.vx, cmd.vy])
        if float(want @ self._v) > 0 and float(want @ want) <= float(self._v @ self._v):
            self._v = want  # slowing down along the same course: the controller ramps that itself
            return MultirotorCommand(float(want[0]), float(want[1]), cmd.vz, cmd.yaw_rate)
        step = want - self._v
        lim = self.accel * dt
        norm = float(np.hypot(*step))
        self._v = want if norm <= lim else self._v + step * (lim / norm)
        return MultirotorCommand(float(self._v[0]), float(self._v[1]), cmd.vz, cmd.yaw_rate)


@dataclass(frozen=True)
class FieldEffects:
    """A harder field for the downward camera (issue 21; our choices, the paper states none).

    - uneven lighting: static shadows (clouds, trees) over the field, the irradiance multiplied by
      ``1 - shadow_depth * s(x, y)``, ``s`` in [0, 1] a smooth seeded field whose blobs are
      ~``shadow_scale_m`` across (world-fixed: they move through the image with the vehicle);
    - height-varying texture scale: the field's texture blended (weight ``coarse_weight``) with
      the same texture tiled ``coarse_factor`` times larger, so the pattern the camera resolves
      changes with the height (fine detail blurs away higher up, the coarse octave remains).

    All zero: the scenario's field unchanged.
    """

    shadow_depth: float = 0.0
    shadow_scale_m: float = 6.0
    coarse_weight: float = 0.0
    coarse_factor: float = 8.0

    def __post_init__(self) -> None:
        if not (0.0 <= self.shadow_depth < 1.0 and 0.0 <= self.coarse_weight <= 1.0):
            raise ConfigError(f"shadow_depth must be in [0, 1) and coarse_weight in [0, 1], got {self}")
        if not (self.shadow_scale_m > 0 and self.coarse_factor >= 1):
            raise ConfigError(f"shadow_scale_m must be > 0 and coarse_factor >= 1, got {self}")

    @property
    def none(self) -> bool:
        return self.shadow_depth == 0 and self.coarse_weight == 0


#: Sensors whose clock may be offset from the camera's (``fly(clock_offsets=...)``).
CLOCKED_SENSORS = ("imu", "rangefinder")


@dataclass(frozen=True, eq=False)
class Flight:
    """One simulated flight without images (frames are rendered on demand).

    Attributes
    ----------
    scenario : str, scenario id (its field, camera and target); seed : int
    times : (N,) s, the loop steps (200 Hz)
    positions_xyz : (N, 3) m true positions; quat_wxyz : (N, 4) true body2world
    rpy_true : (N, 3) rad; imu_rpy : (N, 3) rad IMU attitude; imu_gyro : (N, 3) rad/s body
    range_m : (N,) rangefinder reading (m; held between its samples)
    gps_times : (M,) s and gps_xyz : (M, 3) m, the fresh GPS fixes
    frame_steps : (F,) int, the steps with a camera frame
    waypoint_times : (K,) s, when each waypoint was reached
    lens : the camera's lens model (:class:`~focalnav.world.render.LensModel`), None = the ideal
        pinhole
    field : :class:`FieldEffects` of the rendered field (uneven lighting, a coarse texture
        octave), None = the scenario's field as it is
    clock_offsets : {"imu" | "rangefinder": s} the sensors' clock ahead of the camera's
        (already applied to ``imu_rpy``/``imu_gyro``/``range_m``), {} = one clock
    """

    scenario: str
    seed: int
    times: np.ndarray
    positions_xyz: np.ndarray
    quat_wxyz: np.ndarray
    rpy_true: np.ndarray
    imu_rpy: np.ndarray
    imu_gyro: np.ndarray
    range_m: np.ndarray
    gps_times: np.ndarray
    gps_xyz: np.ndarray
    frame_steps: np.ndarray
    waypoint_times: np.ndarray
    lens: object = None
    field: FieldEffects | None = None
    clock_offsets: dict = dataclass_field(default_factory=dict)

    @property
    def frame_times(self) -> np.ndarray:
        return self.times[self.frame_steps]

    @property
    def frame_rate_hz(self) -> float:
        return float(1.0 / np.median(np.diff(self.frame_times))) if len(self.frame_steps) > 1 else math.nan


def fly(scenario: str = "odometry-rectangle-v1", *, seed: int = 0, waypoints: np.ndarray | None = None,
        start: tuple[float, float, float, float] | None = None, frame_rate_hz: float = 200.0,
        gust_accel_std: float = GUST_ACCEL_STD, gps: dict | None = None, speed_mps: float | None = None,
        setpoint_accel: float = SETPOINT_ACCEL, imu: dict | None = None, lens=None,
        field: FieldEffects | None = None, clock_offsets: dict | None = None) -> Flight:
    """Fly the scenario's multirotor mission (or ``waypoints`` (K, 3) from ``start`` (x, y, z,
    yaw)) with the stop-yaw-go controller (setpoints slew-limited to ``setpoint_accel``
    m/s^2) until the last waypoint is reached. ``imu``: IMU config overrides
    (:class:`~focalnav.world.sensors.IMUConfig`: biases, drift, attitude delay); ``lens``: the
    camera's :class:`~focalnav.world.render.LensModel` for :func:`render_frame` (None: ideal);
    ``field``: :class:`FieldEffects` of the rendered field (None: as the scenario has it);
    ``clock_offsets``: {"imu" | "rangefinder": s}, each sensor's clock ahead of the camera's by
    that much -- the reading stamped t was taken at t - offset (None: one clock for all)."""
    from focalnav.world.scenarios import get_scenario
    from focalnav.world.sensors import make_sensor
    from focalnav.world.sim import simulate
    from focalnav.world.vehicles import MultirotorWaypointController, VehicleState, make_vehicle

    sc = get_scenario(scenario)
    if sc.vehicle != "multirotor" or not sc.cameras:
        raise ConfigError(f"scenario {scenario} is not a multirotor with a downward camera")
    wp = np.asarray(sc.waypoints if waypoints is None else waypoints, float)
    x, y, z, yaw = sc.start if start is None else start
    speed = sc.speed_mps if speed_mps is None else float(speed_mps)
    rate = sc.rate_hz
    frame_every = round(rate / frame_rate_hz)
    if frame_every < 1 or abs(rate / frame_every - frame_rate_hz) > 1e-6:
        raise ConfigError(f"frame_rate_hz must divide the {rate:g} Hz loop rate, got {frame_rate_hz}")
    ctrl = MultirotorWaypointController(wp, speed=speed)
    smooth = _SmoothSetpoints(ctrl, setpoint_accel)
    mounts = {m.kind: m for m in sc.sensors}
    sensors = {"imu": make_sensor("imu", **(imu or {})),
               "rangefinder": make_sensor("rangefinder", sensor2body=mounts["rangefinder"].sensor2body,
                                          rate_hz=mounts["rangefinder"].rate_hz),
               "gps": make_sensor("gps", **(gps or GPS_CONFIG))}
    pts = np.vstack([[x, y, z], wp])
    duration = path_length(pts[:, :2]) / speed + 8.0 * len(wp) + 5.0
    ep = simulate(sc.scene(seed), make_vehicle("multirotor", gust_accel_std=gust_accel_std),
                  VehicleState(position=(x, y, z), yaw=yaw), smooth, rate_hz=rate, duration_s=duration,
                  sensors=sensors, seed=seed, footprint=None)
    reached = np.asarray(ctrl.reached_times, float)
    if len(reached) < len(wp):
        raise ConfigError(f"the mission did not finish in {duration:.0f} s ({len(reached)} of {len(wp)} waypoints)")
    n = int(np.searchsorted(ep.timestamps, reached[-1] + 1.0)) + 1
    n = min(n, len(ep))
    r = ep.readings
    fresh = np.asarray(r["gps.fresh"][:n], bool)
    offsets = _check_offsets(clock_offsets)
    t = ep.timestamps[:n]
    imu_rpy, imu_gyro, range_m = r["imu.rpy"][:n], r["imu.gyro_body"][:n], r["rangefinder.range_m"][:n]
    if offsets.get("imu"):
        imu_rpy = _on_other_clock(t, imu_rpy, offsets["imu"], unwrap=(2,))
        imu_gyro = _on_other_clock(t, imu_gyro, offsets["imu"])
    if offsets.get("rangefinder"):
        range_m = _on_other_clock(t, range_m, offsets["rangefinder"])
    return Flight(scenario=sc.id, seed=int(seed), times=t, positions_xyz=ep.positions_xyz[:n],
                  quat_wxyz=ep.quat_wxyz[:n], rpy_true=ep.truth["rpy"][:n], imu_rpy=imu_rpy,
                  imu_gyro=imu_gyro, range_m=range_m, field=None if field is None or field.none else field,
                  clock_offsets=offsets,
                  gps_times=ep.timestamps[:n][fresh], gps_xyz=r["gps.position_xyz"][:n][fresh],
                  frame_steps=np.arange(0, n, frame_every), waypoint_times=reached, lens=lens)


def _check_offsets(clock_offsets: dict | None) -> dict:
    out = dict(clock_offsets or {})
    bad = sorted(set(out) - set(CLOCKED_SENSORS))
    if bad:
        raise ConfigError(f"clock_offsets: unknown sensor(s) {', '.join(bad)} (known: {', '.join(CLOCKED_SENSORS)})")
    for k, v in out.items():
        if not (math.isfinite(v) and abs(v) <= 1.0):
            raise ConfigError(f"clock_offsets[{k!r}] must be a finite number of seconds within +-1, got {v}")
    return {k: float(v) for k, v in out.items() if v}


def _on_other_clock(t: np.ndarray, values: np.ndarray, offset_s: float, unwrap: tuple[int, ...] = ()) -> np.ndarray:
    """The readings a sensor whose clock is ``offset_s`` ahead stamps at ``t``: those taken at
    ``t - offset_s`` (linear between loop steps, held at the ends; angles in ``unwrap`` columns
    unwrapped first and wrapped back)."""
    v = np.asarray(values, float)
    flat = v.reshape(len(t), -1).copy()
    for c in unwrap:
        flat[:, c] = np.unwrap(flat[:, c])
    out = np.column_stack([np.interp(t - offset_s, t, flat[:, c]) for c in range(flat.shape[1])])
    for c in unwrap:
        out[:, c] = np.angle(np.exp(1j * out[:, c]))
    return out.reshape(v.shape)


def render_frame(flight: Flight, step: int) -> np.ndarray:
    """The downward camera's irradiance (H, W) float32 at loop step ``step`` (through the
    flight's lens and over its :class:`FieldEffects`, when it has them)."""
    from focalnav.world.preview import render_views
    from focalnav.world.scenarios import get_scenario

    sc = get_scenario(flight.scenario)
    mount = sc.cameras[0]
    pose = Pose(matrix_from_quat_wxyz(flight.quat_wxyz[step]), flight.positions_xyz[step])
    t = float(flight.times[step])
    if (flight.lens is None and flight.field is None) or sc.ground_field is None:
        return render_views(sc, mount, pose, t, seed=flight.seed)[mount.name].irradiance
    from focalnav.world.camera import Camera
    from focalnav.world.ground import render_ground
    from focalnav.world.render import LensModel, render_through_lens

    cam2world = pose.compose(mount.cam2body)
    ground, lighting = field_ground(sc.id, flight.seed, flight.field), sc.scene(flight.seed, t).lighting
    return render_through_lens(lambda cam: render_ground(ground, cam, cam2world, lighting=lighting).irradiance,
                               Camera(mount.width, mount.height, mount.fov_deg), flight.lens or LensModel())


@functools.lru_cache(maxsize=4)
def field_ground(scenario_id: str, seed: int, effects: FieldEffects | None):
    """The scenario's ground image (:func:`focalnav.world.preview.ground_image`) with ``effects``
    applied (None or all zero: that image itself). Seeded by ``seed`` (the shadows draw from
    ``seed + 7919``, apart from the field's own draws)."""
    import cv2

    from focalnav.world.ground import GroundImage
    from focalnav.world.preview import ground_image
    from focalnav.world.textures import get_texture

    g = ground_image(scenario_id, seed)
    if effects is None or effects.none:
        return g
    img = g.image.astype(np.float32)
    h, w = img.shape
    if effects.coarse_weight > 0:
        from focalnav.world.scenarios import get_scenario

        spec = get_scenario(scenario_id).ground_field
        tile = max(2, round(spec.texture_scale_m * effects.coarse_factor / g.metres_per_pixel))
        base = cv2.resize(get_texture(spec.texture).image, (tile, tile), interpolation=cv2.INTER_AREA)
        coarse = np.tile(base, (-(-h // tile), -(-w // tile)))[:h, :w]
        img = (1 - effects.coarse_weight) * img + effects.coarse_weight * coarse
    if effects.shadow_depth > 0:
        rng = np.random.default_rng(seed + 7919)
        cells = max(1.0, effects.shadow_scale_m / g.metres_per_pixel)
        noise = rng.standard_normal((max(2, round(h / cells)) + 1, max(2, round(w / cells)) + 1)).astype(np.float32)
        smooth = cv2.resize(noise, (w, h), interpolation=cv2.INTER_CUBIC)
        shade = np.clip(0.5 + 0.5 * smooth, 0.0, 1.0)  # ~half the field in some shadow
        img = img * (1.0 - effects.shadow_depth * shade)
    return GroundImage(np.clip(img, 0, 1).astype(np.float32), g.metres_per_pixel, g.center_xy, g.height, g.albedo,
                       g.targets)


__all__ = ["CLOCKED_SENSORS", "GPS_CONFIG", "GUST_ACCEL_STD", "SETPOINT_ACCEL", "FieldEffects", "Flight", "field_ground", "fly",
           "render_frame"]
