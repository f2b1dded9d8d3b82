"""The odometry system (paper ``ppa-visual-odometry-uas``): on-sensor image-alignment VO and target
extraction on a downward PPA camera, IMU-corrected, compared with GPS and a PX4FLOW-style sensor."""

# geometry: the paper's eqs. (1)-(5) (integrate_track) and the scaling f(h) (ScaleFunction)
# mission: the simulated multirotor flight (fly) and its frames (render_frame)
# vo: the sensors on a flight's frames (measure), the tracks, errors against GPS and truth;
#     its ``evaluate`` function is not re-exported here: ``focalnav.systems.odometry.evaluate``
#     is the module below (import the function from ``focalnav.systems.odometry.vo``)
# evaluate: calibration flights, every system's track on a flight, a user's frames (run_frames)
# px4flow, opencv_vo: the baselines (PX4FLOW-style flow sensor, OpenCV VO)
from focalnav.systems.odometry.evaluate import (
    Calibration,
    FramesRun,
    as_trajectory,
    calibrate,
    gps_trajectory,
    run_frames,
    tracks,
)
from focalnav.systems.odometry.geometry import (
    CORRECTIONS,
    FOV_DEG,
    WIDTH_PX,
    ScaleFunction,
    body_to_world,
    fit_scale,
    image_motion_to_body,
    integrate_track,
    metres_per_pixel,
    rotation_motion,
)
from focalnav.systems.odometry.inputs import read_csv_columns
from focalnav.systems.odometry.mission import (
    GPS_CONFIG,
    GUST_ACCEL_STD,
    SETPOINT_ACCEL,
    FieldEffects,
    Flight,
    fly,
    render_frame,
)
from focalnav.systems.odometry.opencv_vo import OpenCVVO, OpenCVVOConfig, OpenCVVOStep
from focalnav.systems.odometry.px4flow import FlowReading, PX4Flow, PX4FlowConfig, block_flow
from focalnav.systems.odometry.vo import (
    Measurements,
    OdometryConfig,
    SegmentErrors,
    circuit_spans,
    flow_track,
    frame_inputs,
    gps_errors,
    held_track,
    measure,
    opencv_track,
    planned_track,
    start_xy,
    target_resets,
    vo_track,
)

__all__ = [
    "CORRECTIONS",
    "FOV_DEG",
    "GPS_CONFIG",
    "GUST_ACCEL_STD",
    "SETPOINT_ACCEL",
    "WIDTH_PX",
    "Calibration",
    "FieldEffects",
    "Flight",
    "FlowReading",
    "FramesRun",
    "Measurements",
    "OdometryConfig",
    "OpenCVVO",
    "OpenCVVOConfig",
    "OpenCVVOStep",
    "PX4Flow",
    "PX4FlowConfig",
    "ScaleFunction",
    "SegmentErrors",
    "as_trajectory",
    "block_flow",
    "body_to_world",
    "calibrate",
    "circuit_spans",
    "fit_scale",
    "flow_track",
    "fly",
    "frame_inputs",
    "gps_errors",
    "gps_trajectory",
    "held_track",
    "image_motion_to_body",
    "integrate_track",
    "measure",
    "metres_per_pixel",
    "opencv_track",
    "planned_track",
    "read_csv_columns",
    "render_frame",
    "rotation_motion",
    "run_frames",
    "start_xy",
    "target_resets",
    "tracks",
    "vo_track",
]
