"""The odometry system (ppa-visual-odometry-uas): a multirotor at 5 m over a field with a
downward 256 x 256 PPA camera running image-alignment VO and target extraction on the chip,
corrected with IMU attitude and a laser rangefinder (the paper's equations 1-5), compared with
GPS, a PX4FLOW-style flow sensor and a conventional OpenCV VO on the same frames.

Frames and conventions
----------------------
World ENU (x east, y north; the paper uses NED -- only the axis naming differs), body FLU,
camera OpenCV with ``DOWNWARD_CAM2BODY``: image columns run to the body's right, rows to the
body's rear. An image motion ``u = (u_col, u_row)`` px of the ground content corresponds to a
camera displacement ``forward = u_row m``, ``left = u_col m`` with ``m`` metres per pixel.

Post-processing (per frame k, :func:`integrate_track`)
------------------------------------------------------
- eq. (2): ``d_O = m(h) * u``, ``m(h) = h / (W / 2) * tan(F / 2) * f(h)`` with the field of view
  ``F`` (50 deg), ``W = 256`` and the rangefinder height ``h``; ``f(h)`` the fitted scaling;
- eq. (1): the view-centre displacement caused by the attitude change,
  ``omega = (-h (tan theta_k - tan theta_{k-1}), h (tan phi_k - tan phi_{k-1}))`` (forward,
  left; pitch theta positive nose down, roll phi positive right side down);
- eq. (3): ``d_VIO = d_O - omega``; eq. (4): rotation into the world by the IMU yaw; eq. (5):
  the sum, from the known start. By default (``imu_correction="world"``) omega is taken as the
  change of the view-centre offset rotated into the world, which equals eqs. (1), (3) while the
  yaw is constant and stays right during the yaw turns at the corners (the literal form,
  ``"paper"``, mistakes the tilt turning with the body for motion there).

Target correction: when the flood-and-invert extraction leaves a region of plausible size, the
position is reset to the one implied by the target's known location and its pixel position (the
paper reset to the target position, assuming zero error at detection).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.config import param, validate
from focalnav.core.errors import ConfigError, InputError
from focalnav.core.geometry import DOWNWARD_CAM2BODY, Pose, matrix_from_quat_wxyz
from focalnav.core.trajectory import TrackErrors, path_length, track_errors
from focalnav.ppa.kernels.alignment import AlignmentConfig, AlignmentVO
from focalnav.ppa.kernels.flood import FloodInvertConfig, flood_invert

FOV_DEG = 50.0
WIDTH_PX = 256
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


# ---------------------------------------------------------------------------- equations 1-5
def metres_per_pixel(height_m: np.ndarray | float, *, fov_deg: float = FOV_DEG, width_px: int = WIDTH_PX,
                     f_of_h: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
    """Eq. (2) without the motion: ``h / (W / 2) * tan(F / 2) * f(h)`` (m per px)."""
    h = np.asarray(height_m, float)
    m = h / (width_px / 2) * math.tan(math.radians(fov_deg) / 2)
    return m * (f_of_h(h) if f_of_h is not None else 1.0)


def image_motion_to_body(motion_px: np.ndarray, m_per_px: np.ndarray) -> np.ndarray:
    """Content motion (F, 2) (col, row) px -> camera displacement (F, 2) (forward, left) m."""
    u = np.asarray(motion_px, float)
    m = np.asarray(m_per_px, float)
    return np.stack([u[:, 1] * m, u[:, 0] * m], axis=1)


def rotation_motion(roll: np.ndarray, pitch: np.ndarray, height_m: np.ndarray) -> np.ndarray:
    """Eq. (1): view-centre displacement (F, 2) (forward, left) m from the attitude change
    since the previous sample (0 for the first)."""
    tr = np.tan(np.asarray(roll, float))
    tp = np.tan(np.asarray(pitch, float))
    h = np.asarray(height_m, float)
    d_tp = np.diff(tp, prepend=tp[:1])
    d_tr = np.diff(tr, prepend=tr[:1])
    return np.stack([-h * d_tp, h * d_tr], axis=1)


def body_to_world(d_body: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Eq. (4): (F, 2) (forward, left) -> (F, 2) (east, north) by the yaw (rad, ENU)."""
    d = np.asarray(d_body, float)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]], axis=1)


CORRECTIONS = ("world", "paper", "none")


def integrate_track(motion_px: np.ndarray, rpy: np.ndarray, height_m: np.ndarray, start_xy, *,
                    f_of_h: Callable | None = None, imu_correction: str | bool = "world", fov_deg: float = FOV_DEG,
                    width_px: int = WIDTH_PX, resets: dict[int, np.ndarray] | None = None) -> np.ndarray:
    """Equations (1)-(5): positions (F, 2) (east, north) m from per-frame image motion.

    Parameters
    ----------
    motion_px : (F, 2) content motion since the previous frame (col, row) px
    rpy : (F, 3) IMU roll, pitch, yaw (rad) at each frame
    height_m : (F,) rangefinder height (m)
    start_xy : (2,) position at frame 0 (m)
    f_of_h : the scaling function f(h) (default 1)
    imu_correction : ``"paper"`` (or True): eqs. (1) and (3) literally, the attitude change
        subtracted in the body frame; ``"world"`` (default): the change of the view-centre offset
        ``h (-tan theta, tan phi)`` rotated into the world by the yaw -- the same as eq. (1) while
        the yaw is constant, and still right during the corner yaw turns, where the literal form
        mistakes the tilt turning with the body for motion; ``"none"`` (or False)
    resets : {frame index: (2,) position}: target corrections, the position is set there
    """
    corr = {True: "paper", False: "none"}.get(imu_correction, imu_correction)
    if corr not in CORRECTIONS:
        raise ConfigError(f"imu_correction must be one of {', '.join(CORRECTIONS)}, got {imu_correction!r}")
    u = check_real_array(motion_px, "motion_px", ndim=2)
    n = len(u)
    rpy = check_real_array(rpy, "rpy", shape=(n, 3))
    h = check_real_array(height_m, "height_m", shape=(n,))
    if (h <= 0).any():
        raise InputError("height_m: heights must be > 0 m")
    d = image_motion_to_body(u, metres_per_pixel(h, fov_deg=fov_deg, width_px=width_px, f_of_h=f_of_h))
    if corr == "world":
        # the view-centre offset in the world, differenced: exact when the yaw changes too
        off = body_to_world(np.stack([-h * np.tan(rpy[:, 1]), h * np.tan(rpy[:, 0])], axis=1), rpy[:, 2])
        dw = body_to_world(d, rpy[:, 2]) - np.diff(off, axis=0, prepend=off[:1])
    elif corr == "paper":
        d = d - rotation_motion(rpy[:, 0], rpy[:, 1], h)
        dw = body_to_world(d, rpy[:, 2])
    else:
        dw = body_to_world(d, rpy[:, 2])
    dw[0] = 0.0
    pos = np.asarray(start_xy, float) + np.cumsum(dw, axis=0)
    if resets:
        offset = np.zeros(2)
        out = np.empty_like(pos)
        for k in range(n):
            if k in resets:
                offset = np.asarray(resets[k], float) - pos[k]
            out[k] = pos[k] + offset
        pos = out
    return pos


# ---------------------------------------------------------------------------- f(h)
@dataclass(frozen=True)
class ScaleFunction:
    """The height-dependent scaling f(h): a polynomial (``numpy.polyval`` coefficients) fitted
    to per-height scale factors. Outside the fitted heights it is held at the end values."""

    coeffs: tuple[float, ...]
    heights: tuple[float, ...]
    scales: tuple[float, ...]

    def __call__(self, h: np.ndarray) -> np.ndarray:
        hh = np.clip(np.asarray(h, float), min(self.heights), max(self.heights))
        return np.polyval(self.coeffs, hh)

    @classmethod
    def fit(cls, heights: Sequence[float], scales: Sequence[float], degree: int = 2) -> ScaleFunction:
        hs = np.asarray(heights, float)
        ss = np.asarray(scales, float)
        if hs.shape != ss.shape or hs.ndim != 1 or len(hs) == 0:
            raise InputError("f(h) needs as many scale factors as heights (at least one)")
        deg = min(degree, len(hs) - 1)
        coeffs = np.polyfit(hs, ss, deg) if deg > 0 else np.array([ss.mean()])
        return cls(tuple(float(c) for c in coeffs), tuple(map(float, hs)), tuple(map(float, ss)))

    @classmethod
    def constant(cls, value: float = 1.0) -> ScaleFunction:
        return cls((float(value),), (0.0,), (float(value),))


def fit_scale(est_xy: np.ndarray, ref_xy: np.ndarray) -> float:
    """The factor c minimising sum || (ref - mean) - c (est - mean) ||^2 (scale about the
    centroids, so that an offset of the reference does not matter)."""
    e = np.asarray(est_xy, float)
    r = np.asarray(ref_xy, float)
    e = e - e.mean(axis=0)
    r = r - r.mean(axis=0)
    den = float((e * e).sum())
    if den <= 0:
        raise InputError("cannot fit a scale: the estimated track does not move")
    return float((e * r).sum() / den)


# ---------------------------------------------------------------------------- flights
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

    @property
    def frame_times(self) -> np.ndarray:
        return self.times[self.frame_steps]

    @property
    def frame_rate_hz(self) -> float:
        return float(1.0 / np.median(np.diff(self.frame_times))) if len(self.frame_steps) > 1 else math.nan


def fly(scenario: str = "odometry-rectangle-v1", *, seed: int = 0, waypoints: np.ndarray | None = None,
        start: tuple[float, float, float, float] | None = None, frame_rate_hz: float = 200.0,
        gust_accel_std: float = GUST_ACCEL_STD, gps: dict | None = None, speed_mps: float | None = None,
        setpoint_accel: float = SETPOINT_ACCEL) -> Flight:
    """Fly the scenario's multirotor mission (or ``waypoints`` (K, 3) from ``start`` (x, y, z,
    yaw)) with the stop-yaw-go controller (setpoints slew-limited to ``setpoint_accel``
    m/s^2) until the last waypoint is reached."""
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
    sensors = {"imu": make_sensor("imu"),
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
    return Flight(scenario=sc.id, seed=int(seed), times=ep.timestamps[:n], positions_xyz=ep.positions_xyz[:n],
                  quat_wxyz=ep.quat_wxyz[:n], rpy_true=ep.truth["rpy"][:n], imu_rpy=r["imu.rpy"][:n],
                  imu_gyro=r["imu.gyro_body"][:n], range_m=r["rangefinder.range_m"][:n],
                  gps_times=ep.timestamps[:n][fresh], gps_xyz=r["gps.position_xyz"][:n][fresh],
                  frame_steps=np.arange(0, n, frame_every), waypoint_times=reached)


def render_frame(flight: Flight, step: int) -> np.ndarray:
    """The downward camera's irradiance (H, W) float32 at loop step ``step``."""
    from focalnav.world.preview import render_views
    from focalnav.world.scenarios import get_scenario

    sc = get_scenario(flight.scenario)
    mount = sc.cameras[0]
    pose = Pose(matrix_from_quat_wxyz(flight.quat_wxyz[step]), flight.positions_xyz[step])
    return render_views(sc, mount, pose, float(flight.times[step]), seed=flight.seed)[mount.name].irradiance


# ---------------------------------------------------------------------------- measurement
@dataclass(frozen=True)
class OdometryConfig:
    """Parameters of the on-sensor pipeline (VO + target extraction) and its post-processing."""

    alignment: AlignmentConfig = field(default_factory=AlignmentConfig)
    target: FloodInvertConfig = field(default_factory=lambda: FloodInvertConfig(threshold=32, operations=4))
    target_min_px: int = param(6, "smallest plausible target survivor box side (px)", ge=1)
    target_max_px: int = param(90, "largest plausible target survivor box side (px)", ge=1)
    noise_level: int = param(0, "chip error-model level 0-3", ge=0, le=3)
    fov_deg: float = param(FOV_DEG, "horizontal field of view of the PPA lens (deg)", gt=0, lt=180)
    imu_correction: str = param("world", "attitude correction: world (eq. 1 in the world frame), paper (eqs. 1, 3 "
                                "literally) or none", choices=CORRECTIONS)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True, eq=False)
class Measurements:
    """Per-frame outputs of the sensors run on one flight's frames (F frames).

    Attributes
    ----------
    frame_times : (F,) s
    vo_motion_px : (F, 2) on-sensor VO content motion since the previous frame (col, row)
    vo_strength : (F,); vo_new_key : (F,) bool; vo_chip_time_s : (F,) estimated chip time
    target_bbox : (F, 4) int (row0, col0, row1, col1), -1 when no plausible target
    target_chip_time_s : (F,)
    flow_px : (F, 2) PX4FLOW-style content motion in its own image px (NaN if not run)
    flow_focal_px : float
    cv_motion_px : (F, 2) OpenCV VO content motion since its previous frame (NaN where not run)
    """

    frame_times: np.ndarray
    vo_motion_px: np.ndarray
    vo_strength: np.ndarray
    vo_new_key: np.ndarray
    vo_chip_time_s: np.ndarray
    target_bbox: np.ndarray
    target_chip_time_s: np.ndarray
    flow_px: np.ndarray
    flow_focal_px: float
    cv_motion_px: np.ndarray


def measure(flight: Flight, config: OdometryConfig | None = None, *, target: bool = False,
            px4flow: bool = False, opencv_every: int = 0, progress: Callable[[int, int], None] | None = None,
            frames: Callable[[int], np.ndarray] | None = None) -> Measurements:
    """Render every frame of ``flight`` and run the on-sensor VO (and, when asked, target
    extraction on the same chip after the VO, the PX4FLOW-style sensor on the central 64 x 64
    crop, and the OpenCV VO on every ``opencv_every``-th frame)."""
    from focalnav.systems.odometry_opencv import OpenCVVO
    from focalnav.systems.px4flow import PX4Flow

    cfg = config or OdometryConfig()
    vo = AlignmentVO(cfg.alignment, noise_level=cfg.noise_level, seed=flight.seed)
    f = WIDTH_PX / 2 / math.tan(math.radians(cfg.fov_deg) / 2)
    flow = PX4Flow(focal_px=f) if px4flow else None
    cv_vo = OpenCVVO() if opencv_every else None
    n = len(flight.frame_steps)
    out = {k: np.zeros(s) for k, s in (("motion", (n, 2)), ("strength", n), ("chip", n), ("tchip", n))}
    new_key = np.zeros(n, bool)
    bbox = np.full((n, 4), -1, np.int32)
    flow_px = np.full((n, 2), np.nan)
    cv_px = np.full((n, 2), np.nan)
    cam2body = DOWNWARD_CAM2BODY
    ft = flight.frame_times
    for k, step in enumerate(flight.frame_steps):
        img = frames(k) if frames is not None else render_frame(flight, int(step))
        st = vo.step(img)
        out["motion"][k] = st.motion_px
        out["strength"][k] = st.strength
        out["chip"][k] = st.counts.chip_time_s
        new_key[k] = st.new_key
        if target:
            before = vo.ppa.counts()
            _mask, box, _ = flood_invert(vo.ppa, cfg.target, src="A", image="R10", black="R11", filled="R12")
            out["tchip"][k] = vo.ppa.counter.since(before).chip_time_s
            if box is not None:
                side = max(box[2] - box[0], box[3] - box[1]) + 1
                if cfg.target_min_px <= side <= cfg.target_max_px:
                    bbox[k] = box
        if flow is not None or cv_vo is not None:
            grey = np.clip(np.round(img * 255.0), 0, 255).astype(np.uint8)
            if flow is not None:
                dt = float(ft[k] - ft[k - 1]) if k else 0.0
                gyro_cam = cam2body.T @ flight.imu_gyro[step]
                flow_px[k] = flow.step(grey, gyro_cam, dt).flow_px
            if cv_vo is not None and k % opencv_every == 0:
                cv_px[k] = cv_vo.step(grey).motion_px
        if progress is not None:
            progress(k + 1, n)
    return Measurements(frame_times=ft.copy(), vo_motion_px=out["motion"], vo_strength=out["strength"],
                        vo_new_key=new_key, vo_chip_time_s=out["chip"], target_bbox=bbox,
                        target_chip_time_s=out["tchip"], flow_px=flow_px, flow_focal_px=f, cv_motion_px=cv_px)


# ---------------------------------------------------------------------------- tracks
def frame_inputs(flight: Flight) -> tuple[np.ndarray, np.ndarray]:
    """IMU attitude (F, 3) and rangefinder height (F,) at the frames."""
    s = flight.frame_steps
    return flight.imu_rpy[s], flight.range_m[s]


def start_xy(flight: Flight) -> np.ndarray:
    """The known take-off position (the true position at the first frame)."""
    return flight.positions_xyz[flight.frame_steps[0], :2].copy()


def target_resets(flight: Flight, meas: Measurements, target_xy, *, f_of_h: Callable | None = None,
                  fov_deg: float = FOV_DEG) -> dict[int, np.ndarray]:
    """{frame: position} implied by each detection: the target's known ``target_xy`` minus the
    ground offset of the box centre from the image centre (by eq. (2) and the IMU yaw)."""
    rpy, h = frame_inputs(flight)
    out = {}
    for k in np.flatnonzero(meas.target_bbox[:, 0] >= 0):
        r0, c0, r1, c1 = meas.target_bbox[k]
        du = np.array([[(c0 + c1) / 2 - (WIDTH_PX - 1) / 2, (r0 + r1) / 2 - (WIDTH_PX - 1) / 2]])
        m = metres_per_pixel(h[k:k + 1], fov_deg=fov_deg, f_of_h=f_of_h)
        # the target sits at cam (x, y) = du m from the view centre: forward = -du_row m, left = -du_col m
        d_body = -image_motion_to_body(du, m)
        d_body = d_body + np.array([[-h[k] * math.tan(rpy[k, 1]), h[k] * math.tan(rpy[k, 0])]])
        out[int(k)] = np.asarray(target_xy, float) - body_to_world(d_body, rpy[k:k + 1, 2])[0]
    return out


def vo_track(flight: Flight, meas: Measurements, *, f_of_h: Callable | None = None,
             imu_correction: str | bool = "world",
             resets: dict[int, np.ndarray] | None = None, fov_deg: float = FOV_DEG) -> np.ndarray:
    """On-sensor VO track (F, 2) by eqs. (1)-(5)."""
    rpy, h = frame_inputs(flight)
    return integrate_track(meas.vo_motion_px, rpy, h, start_xy(flight), f_of_h=f_of_h,
                           imu_correction=imu_correction, resets=resets, fov_deg=fov_deg)


def flow_track(flight: Flight, meas: Measurements, *, scale: float = 1.0) -> np.ndarray:
    """PX4FLOW-style track (F, 2): flow x distance / focal length (its gyro compensation
    replaces eqs. (1) and (3)), a constant scale factor, the IMU yaw, summed."""
    rpy, h = frame_inputs(flight)
    u = np.nan_to_num(meas.flow_px)
    d = image_motion_to_body(u, h / meas.flow_focal_px * scale)
    dw = body_to_world(d, rpy[:, 2])
    dw[0] = 0.0
    return start_xy(flight) + np.cumsum(dw, axis=0)


def opencv_track(flight: Flight, meas: Measurements, *, scale: float = 1.0, fov_deg: float = FOV_DEG) -> np.ndarray:
    """OpenCV VO track (F, 2) by eqs. (1)-(5) on the frames it ran on (held in between)."""
    ran = np.flatnonzero(~np.isnan(meas.cv_motion_px[:, 0]))
    rpy, h = frame_inputs(flight)
    pos = integrate_track(meas.cv_motion_px[ran], rpy[ran], h[ran], start_xy(flight),
                          f_of_h=ScaleFunction.constant(scale), fov_deg=fov_deg)
    idx = np.searchsorted(ran, np.arange(len(meas.frame_times)), side="right") - 1
    return pos[np.clip(idx, 0, len(ran) - 1)]


# ---------------------------------------------------------------------------- evaluation
@dataclass(frozen=True)
class SegmentErrors:
    """Errors of one track over one time span: against GPS (as the paper) and the truth."""

    vs_gps: TrackErrors
    vs_truth: TrackErrors


def evaluate(flight: Flight, track_xy: np.ndarray, *, t0: float | None = None, t1: float | None = None,
             reanchor: bool = False) -> SegmentErrors:
    """Compare ``track_xy`` (F, 2) (at the frame times) with GPS and truth at the GPS fix
    times in [t0, t1]. Lengths are those of the positions at the fix times (5 Hz) for all.
    ``reanchor`` shifts the track so that it starts at the true position at t0 (a circuit
    assessed on its own)."""
    ft = flight.frame_times
    t0 = float(ft[0]) if t0 is None else float(t0)
    t1 = float(ft[-1]) if t1 is None else float(t1)
    sel = (flight.gps_times >= t0) & (flight.gps_times <= t1)
    if sel.sum() < 3:
        raise InputError(f"fewer than 3 GPS fixes between {t0:.1f} and {t1:.1f} s")
    tg = flight.gps_times[sel]
    est = np.stack([np.interp(tg, ft, track_xy[:, i]) for i in range(2)], axis=1)
    truth = np.stack([np.interp(tg, flight.times, flight.positions_xyz[:, i]) for i in range(2)], axis=1)
    if reanchor:
        est0 = np.array([np.interp(t0, ft, track_xy[:, i]) for i in range(2)])
        true0 = np.array([np.interp(t0, flight.times, flight.positions_xyz[:, i]) for i in range(2)])
        est = est - est0 + true0
    gps = flight.gps_xyz[sel, :2]
    return SegmentErrors(vs_gps=track_errors(gps, est), vs_truth=track_errors(truth, est))


def circuit_spans(flight: Flight, corners_per_circuit: int = 4) -> list[tuple[float, float]]:
    """(t0, t1) of each circuit of a mission whose waypoints start with the start corner
    (:func:`~focalnav.world.vehicles.rectangle_waypoints`): from reaching corner ``4 k`` to
    reaching corner ``4 k + 4``."""
    wt = flight.waypoint_times
    return [(float(wt[i]), float(wt[i + corners_per_circuit]))
            for i in range(0, len(wt) - corners_per_circuit, corners_per_circuit)]


__all__ = ["FOV_DEG", "GPS_CONFIG", "Flight", "Measurements", "OdometryConfig", "ScaleFunction", "SegmentErrors",
           "body_to_world", "circuit_spans", "evaluate", "fit_scale", "flow_track", "fly", "frame_inputs",
           "image_motion_to_body", "integrate_track", "measure", "metres_per_pixel", "opencv_track",
           "render_frame", "rotation_motion", "start_xy", "target_resets", "vo_track"]
