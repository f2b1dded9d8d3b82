"""The laser system (paper ``laser-pointer-monocular-navigation``): two red laser dots seen by one
camera -> their pixel positions -> distances by interpolation over a calibration table -> avoidance."""

# detect: the two dots in a colour frame (the paper's Algorithms 1-2, and a robust detector)
# interpolate: the estimators position -> distance (Lagrange, local, PCHIP, triangulation)
# calibration: a fitted table (Calibration), table CSV and calibration JSON files
# ranging: one frame detected and ranged (range_frame), reading a colour image
# controller: the paper's decisions and the manoeuvres; avoid: closed-loop runs on the course
# sim: the simulated robot (webcam, beam layouts, wall calibration)
from focalnav.systems.laser.avoid import (
    ENCOUNTER_M,
    FIRST_OBSTACLE_ID,
    MISCALC_REL,
    N_OBJECTS,
    LaserRun,
    Pipeline,
    course_objects,
    make_pipeline,
    run_laser_trial,
)
from focalnav.systems.laser.calibration import (
    CALIBRATION_FORMAT,
    DEFAULT_METHOD,
    METHODS,
    POINTERS,
    ROBUST_METHODS,
    STATUSES,
    Calibration,
    ImageLine,
    MethodReport,
    RangeEstimate,
    RigCalibration,
    TableCalibration,
    assess_table,
    calibrate_file,
    check_table,
    loo_errors,
    overshoot,
    paper_table,
    parse_table_csv,
    read_table,
    table_csv,
)
from focalnav.systems.laser.controller import (
    ACTIONS,
    Beam,
    Decision,
    LaserAvoidController,
    LaserDecisionConfig,
    decide,
    turn_angle,
)
from focalnav.systems.laser.detect import (
    DETECTORS,
    ColorRange,
    DotDetection,
    RobustDetectorConfig,
    detect_dots,
    detect_faithful,
    detect_faithful_loop,
    detect_robust,
)
from focalnav.systems.laser.interpolate import (
    fit_triangulation,
    lagrange_eval,
    local_lagrange_eval,
    pchip_eval,
    triangulation_eval,
)
from focalnav.systems.laser.ranging import LaserFrame, range_frame, read_rgb
from focalnav.systems.laser.sim import (
    BEAMS,
    FRONT_X,
    SCENARIOS,
    SimFrame,
    WebcamConfig,
    front_distance,
    measure_table,
    render_laser_frame,
    rig,
    wall_detections,
    wall_scene,
    webcam_image,
)

__all__ = [
    "ACTIONS", "BEAMS", "CALIBRATION_FORMAT", "DEFAULT_METHOD", "DETECTORS", "ENCOUNTER_M",
    "FIRST_OBSTACLE_ID", "FRONT_X", "METHODS", "MISCALC_REL", "N_OBJECTS", "POINTERS",
    "ROBUST_METHODS", "SCENARIOS", "STATUSES", "Beam", "Calibration", "ColorRange", "Decision",
    "DotDetection", "ImageLine", "LaserAvoidController", "LaserDecisionConfig", "LaserFrame",
    "LaserRun", "MethodReport", "Pipeline", "RangeEstimate", "RigCalibration",
    "RobustDetectorConfig", "SimFrame", "TableCalibration", "WebcamConfig", "assess_table",
    "calibrate_file", "check_table", "course_objects", "decide", "detect_dots", "detect_faithful",
    "detect_faithful_loop", "detect_robust", "fit_triangulation", "front_distance", "lagrange_eval",
    "local_lagrange_eval", "loo_errors", "make_pipeline", "measure_table", "overshoot",
    "paper_table", "parse_table_csv", "pchip_eval", "range_frame", "read_rgb", "read_table",
    "render_laser_frame", "rig", "run_laser_trial", "table_csv", "triangulation_eval", "turn_angle",
    "wall_detections", "wall_scene", "webcam_image",
]
