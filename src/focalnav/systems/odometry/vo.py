"""The odometry system (ppa-visual-odometry-uas): a multirotor at 5 m over a field with a
downward 256 x 256 PPA camera running image-alignment VO and target extraction on the chip,
corrected with IMU attitude and a laser rangefinder (the paper's equations 1-5), compared with
GPS, a PX4FLOW-style flow sensor and a conventional OpenCV VO on the same frames.

:func:`measure` runs the sensors on a flight's frames (:mod:`focalnav.systems.odometry.mission`);
the tracks follow from the measurements by eqs. (1)-(5) (:mod:`focalnav.systems.odometry.geometry`)
and are evaluated against GPS and the truth.

Target correction: when the flood-and-invert extraction leaves a region of plausible size, the
position is reset to the one implied by the target's known location and its pixel position (the
paper reset to the target position, assuming zero error at detection).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from focalnav.core.config import param, validate
from focalnav.core.errors import InputError
from focalnav.core.geometry import DOWNWARD_CAM2BODY, wrap_angle
from focalnav.core.trajectory import TrackErrors, track_errors
from focalnav.ppa.kernels.alignment import AlignmentConfig, AlignmentVO
from focalnav.ppa.kernels.flood import FloodInvertConfig, flood_invert
from focalnav.systems.odometry.geometry import (
    CORRECTIONS,
    FOV_DEG,
    WIDTH_PX,
    ScaleFunction,
    body_to_world,
    image_motion_to_body,
    integrate_track,
    key_headings,
    metres_per_pixel,
)
from focalnav.systems.odometry.mission import Flight, render_frame


# ---------------------------------------------------------------------------- the chip's VO, predicted
@dataclass(frozen=True)
class TrackedStep:
    """One frame of :class:`TrackingVO`.

    Attributes
    ----------
    motion_px : (2,) content motion since the previous frame (col, row) px, the predicted shift
        included; rotation_rad : the frame's rotation against its key-frame (clockwise on the image)
    new_key : bool; strength : float 0..1 (alignment quality); iterations : int
    saturated : bool, the search still moved in its last allowed iteration: the motion may be
        under-read (faster than the search reaches in one frame)
    predicted_px : (2,) int, the shift the search started from (constant velocity)
    chip_time_s : float, estimated chip time of the frame
    """

    motion_px: np.ndarray
    rotation_rad: float
    new_key: bool
    strength: float
    iterations: int
    saturated: bool
    predicted_px: np.ndarray
    chip_time_s: float


class TrackingVO:
    """The chip's key-frame alignment VO (:class:`~focalnav.ppa.kernels.alignment.AlignmentVO`)
    whose search starts from a constant-velocity prediction: the alignment moves at most one PE
    per axis and iteration (6 iterations), so it under-reads motion above ~6 px/frame; started
    at the shift predicted from the last frames it follows up to ~6 px/frame of *change*.

    The prediction (the rounded mean motion of the last ``velocity_frames`` frames) is applied
    only above ``predict_above_px`` px/frame, so slow flight is processed exactly as without it.
    """

    def __init__(self, config: AlignmentConfig | None = None, *, height: int = 256, width: int = 256,
                 noise_level: int = 0, seed: int = 0, predict: bool = True, predict_above_px: float = 2.0,
                 velocity_frames: int = 4) -> None:
        self.vo = AlignmentVO(config, height=height, width=width, noise_level=noise_level, seed=seed)
        self.predict, self.predict_above_px = bool(predict), float(predict_above_px)
        self._recent: list[np.ndarray] = []
        self._n = max(1, int(velocity_frames))

    @property
    def ppa(self):
        return self.vo.ppa

    def step(self, irradiance: np.ndarray) -> TrackedStep:
        vo = self.vo
        pred = np.zeros(2, int)
        if self.predict and vo.has_key and len(self._recent) >= self._n:
            v = np.mean(self._recent[-self._n:], axis=0)
            if float(np.hypot(*v)) > self.predict_above_px:
                pred = np.round(v).astype(int)
                # u = (-tx, -ty): content moving by +u means the transform moves by -u
                vo.shift_search_start(-int(pred[0]), -int(pred[1]))
        st = vo.step(irradiance)
        motion = st.motion_px + pred if st.iterations else st.motion_px
        self._recent.append(np.asarray(motion, float))
        del self._recent[:-self._n]
        return TrackedStep(motion_px=np.asarray(motion, float), rotation_rad=float(st.rotation_rad),
                           new_key=bool(st.new_key), strength=float(st.strength), iterations=int(st.iterations),
                           saturated=bool(st.iterations >= vo.config.iterations), predicted_px=pred,
                           chip_time_s=float(st.counts.chip_time_s))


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
    predict: bool = param(True, "start the alignment search from a constant-velocity prediction (fast motion)")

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
    vo_rotation_rad : (F,) the chip's rotation of each frame against its key-frame
    vo_saturated : (F,) bool, the search was still moving in its last iteration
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
    vo_rotation_rad: np.ndarray = None  # type: ignore[assignment]
    vo_saturated: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        n = len(self.frame_times)
        if self.vo_rotation_rad is None:
            object.__setattr__(self, "vo_rotation_rad", np.zeros(n))
        if self.vo_saturated is None:
            object.__setattr__(self, "vo_saturated", np.zeros(n, bool))


def measure(flight: Flight, config: OdometryConfig | None = None, *, target: bool = False,
            px4flow: bool = False, opencv_every: int = 0, progress: Callable[[int, int], None] | None = None,
            frames: Callable[[int], np.ndarray] | None = None) -> Measurements:
    """Render every frame of ``flight`` and run the on-sensor VO (and, when asked, target
    extraction on the same chip after the VO, the PX4FLOW-style sensor on the central 64 x 64
    crop, and the OpenCV VO on every ``opencv_every``-th frame)."""
    from focalnav.systems.odometry.opencv_vo import OpenCVVO
    from focalnav.systems.odometry.px4flow import PX4Flow

    cfg = config or OdometryConfig()
    vo = TrackingVO(cfg.alignment, noise_level=cfg.noise_level, seed=flight.seed, predict=cfg.predict)
    f = WIDTH_PX / 2 / math.tan(math.radians(cfg.fov_deg) / 2)
    flow = PX4Flow(focal_px=f) if px4flow else None
    cv_vo = OpenCVVO() if opencv_every else None
    n = len(flight.frame_steps)
    out = {k: np.zeros(s) for k, s in (("motion", (n, 2)), ("strength", n), ("chip", n), ("tchip", n))}
    new_key = np.zeros(n, bool)
    rot = np.zeros(n)
    sat = np.zeros(n, bool)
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
        out["chip"][k] = st.chip_time_s
        new_key[k] = st.new_key
        rot[k] = st.rotation_rad
        sat[k] = st.saturated
        if target:
            before = vo.ppa.counts()
            bbox[k] = detect_target(vo, cfg)
            out["tchip"][k] = vo.ppa.counter.since(before).chip_time_s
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
                        target_chip_time_s=out["tchip"], flow_px=flow_px, flow_focal_px=f, cv_motion_px=cv_px,
                        vo_rotation_rad=rot, vo_saturated=sat)


def detect_target(vo: TrackingVO, cfg: OdometryConfig) -> tuple[int, int, int, int]:
    """Target extraction (flood-and-invert) on ``vo``'s chip after its step: the survivor box
    (row0, col0, row1, col1) when of plausible size, else (-1, -1, -1, -1)."""
    _mask, box, _ = flood_invert(vo.ppa, cfg.target, src="A", image="R10", black="R11", filled="R12")
    if box is not None:
        side = max(box[2] - box[0], box[3] - box[1]) + 1
        if cfg.target_min_px <= side <= cfg.target_max_px:
            return tuple(int(v) for v in box)
    return (-1, -1, -1, -1)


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
    return resets_from_boxes(meas.target_bbox, rpy, h, target_xy, f_of_h=f_of_h, fov_deg=fov_deg)


def resets_from_boxes(boxes: np.ndarray, rpy: np.ndarray, heights: np.ndarray, target_xy, *,
                      f_of_h: Callable | None = None, fov_deg: float = FOV_DEG,
                      width_px: int = WIDTH_PX) -> dict[int, np.ndarray]:
    """{frame: (2,) position} implied by target detections: ``boxes`` (F, 4) int (row0, col0,
    row1, col1; -1 = none), attitude ``rpy`` (F, 3) rad (the yaw in the output frame), heights
    (F,) m, ``target_xy`` the target's known position (m, output frame)."""
    out = {}
    for k in np.flatnonzero(np.asarray(boxes)[:, 0] >= 0):
        r0, c0, r1, c1 = boxes[k]
        du = np.array([[(c0 + c1) / 2 - (width_px - 1) / 2, (r0 + r1) / 2 - (width_px - 1) / 2]])
        m = metres_per_pixel(heights[k:k + 1], fov_deg=fov_deg, f_of_h=f_of_h, width_px=width_px)
        # the target sits at cam (x, y) = du m from the view centre: forward = -du_row m, left = -du_col m
        d_body = -image_motion_to_body(du, m)
        d_body = d_body + np.array([[-heights[k] * math.tan(rpy[k, 1]), heights[k] * math.tan(rpy[k, 0])]])
        out[int(k)] = np.asarray(target_xy, float) - body_to_world(d_body, rpy[k:k + 1, 2])[0]
    return out


def vo_track(flight: Flight, meas: Measurements, *, f_of_h: Callable | None = None,
             imu_correction: str | bool = "world",
             resets: dict[int, np.ndarray] | None = None, fov_deg: float = FOV_DEG) -> np.ndarray:
    """On-sensor VO track (F, 2) by eqs. (1)-(5), each frame's motion rotated into the world by
    the heading of the key-frame it was measured against (the chip's rotation chained over the
    key-frames, fused with the IMU yaw: :func:`~focalnav.systems.odometry.geometry.key_headings`)."""
    rpy, h = frame_inputs(flight)
    axes, _ = key_headings(meas.vo_new_key, meas.vo_rotation_rad, imu_yaw=rpy[:, 2])
    return integrate_track(meas.vo_motion_px, rpy, h, start_xy(flight), f_of_h=f_of_h,
                           imu_correction=imu_correction, resets=resets, fov_deg=fov_deg, axes_yaw=axes)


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


def held_track(flight: Flight) -> np.ndarray:
    """The no-motion baseline (F, 2): the estimate held at the known start (a method doing
    nothing useful; its end-point error on a closed circuit is small by construction)."""
    return np.repeat(start_xy(flight)[None], len(flight.frame_steps), axis=0)


def planned_track(flight: Flight, waypoints: np.ndarray, speed_mps: float, *,
                  yaw_rate_rad_s: float = 0.8) -> np.ndarray:
    """The dead-reckoning-from-the-plan baseline (F, 2): no sensor at all, the vehicle assumed
    to fly the waypoints (K, >= 2) from the start at ``speed_mps`` m/s, stopping at each
    waypoint for the time its heading change takes at ``yaw_rate_rad_s`` (the stop-yaw-go
    mission); held at the last waypoint."""
    wp = np.vstack([start_xy(flight), np.asarray(waypoints, float)[:, :2]])
    legs = np.diff(wp, axis=0)
    length = np.hypot(legs[:, 0], legs[:, 1])
    heading = np.arctan2(legs[:, 1], legs[:, 0])
    turn = np.abs(wrap_angle(np.diff(heading))) / float(yaw_rate_rad_s)  # the pause at waypoint k + 1
    # knots: (time, position) at each leg's start and end, pauses between
    t, knots_t, knots_xy = 0.0, [], []
    for k in range(len(legs)):
        knots_t.append(t)
        knots_xy.append(wp[k])
        t += length[k] / float(speed_mps)
        knots_t.append(t)
        knots_xy.append(wp[k + 1])
        if k < len(turn):
            t += turn[k]
    kt, kxy = np.asarray(knots_t), np.asarray(knots_xy)
    rel = flight.frame_times - flight.frame_times[0]
    return np.column_stack([np.interp(rel, kt, kxy[:, i]) for i in range(2)])


def gps_errors(flight: Flight, *, t0: float | None = None, t1: float | None = None) -> TrackErrors:
    """The simulated GPS's own error against the truth at its fix times in [t0, t1] (what a
    comparison against GPS cannot see below)."""
    sel, _tg, truth = _fixes(flight, t0, t1)
    return track_errors(truth, flight.gps_xyz[sel, :2])


def _fixes(flight: Flight, t0: float | None, t1: float | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The GPS fixes in [t0, t1] (default: the frames' span): mask (M,), times (S,), true
    positions (S, 2) there."""
    ft = flight.frame_times
    t0 = float(ft[0]) if t0 is None else float(t0)
    t1 = float(ft[-1]) if t1 is None else float(t1)
    sel = (flight.gps_times >= t0) & (flight.gps_times <= t1)
    if sel.sum() < 3:
        raise InputError(f"fewer than 3 GPS fixes between {t0:.1f} and {t1:.1f} s")
    tg = flight.gps_times[sel]
    return sel, tg, np.stack([np.interp(tg, flight.times, flight.positions_xyz[:, i]) for i in range(2)], axis=1)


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
    sel, tg, truth = _fixes(flight, t0, t1)
    t0 = float(ft[0]) if t0 is None else float(t0)
    est = np.stack([np.interp(tg, ft, track_xy[:, i]) for i in range(2)], axis=1)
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


__all__ = ["Measurements", "OdometryConfig", "SegmentErrors", "TrackedStep", "TrackingVO", "circuit_spans", "detect_target", "evaluate", "flow_track",
           "frame_inputs", "gps_errors", "held_track", "measure", "opencv_track", "planned_track", "resets_from_boxes", "start_xy", "target_resets", "vo_track"]
