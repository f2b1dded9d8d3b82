"""Stereo obstacle detection, paper nn-stereo-obstacle-detection: a 2-4-2 net learns the left->right
road mapping; remapped-left vs right scores per sub-region -> obstacles and turn."""

# Modules, each importing only those before it: config (StereoConfig, ROI, input checks) ->
# matching (corners + SSD) -> mapping (the 2-4-2 fit, affine / homography fits) -> remap_table
# (the LUT of the remap) -> scores (NProd, match score, disparity check) -> detector (decisions,
# StereoDetector, thresholds); points (point CSV files, the paper's Table 1) stands alone.
# Built on them: files (a user's images and points), sim (the simulated road), baselines (IPM,
# v-disparity), fused (match-norm OR v-disparity).
from focalnav.systems.stereo.baselines import (
    IpmConfig,
    IpmDetector,
    VDisparityConfig,
    VDisparityDetector,
    fit_road_line,
    road_homography,
)
from focalnav.systems.stereo.config import (
    DECISIONS,
    SCORES,
    SUBREGIONS,
    Roi,
    StereoConfig,
    as_grey,
    check_pair,
    check_roi,
    config_dict,
    parse_roi,
    subregions,
)
from focalnav.systems.stereo.detector import (
    StereoDetection,
    StereoDetector,
    calibrate_region_thresholds,
    calibrate_threshold,
    decide,
    detect,
)
from focalnav.systems.stereo.files import (
    FitReport,
    detect_files,
    fit_files,
    fit_points_file,
    load_pair,
    read_config,
    write_debug,
)
from focalnav.systems.stereo.fused import FusedDetection, FusedDetector
from focalnav.systems.stereo.mapping import (
    MAPPING_FORMAT,
    MAPPING_VERSION,
    StereoMapping,
    affine_fit,
    apply_homography,
    consistent_matches,
    cross_validate,
    fit_from_pairs,
    fit_mapping,
    homography_dlt,
    homography_fit,
    train_network,
)
from focalnav.systems.stereo.matching import Matches, detect_corners, match_corners, ssd_matrix
from focalnav.systems.stereo.points import (
    POINT_COLUMNS,
    load_points_csv,
    paper_table1,
    parse_points_csv,
)
from focalnav.systems.stereo.remap_table import (
    RemapTable,
    build_remap_table,
    invert_mapping,
    remap,
    table_from_source,
)
from focalnav.systems.stereo.scores import (
    DisparityCheck,
    disparity_check,
    match_scores,
    nprod,
    search_band,
)
from focalnav.systems.stereo.sim import (
    RegionScores,
    RoadCalibration,
    SequenceRun,
    StereoSequence,
    cached_sequence,
    default_roi,
    road_sequence,
    run_on_sequence,
    score_regions,
)

__all__ = [
    "DECISIONS", "MAPPING_FORMAT", "MAPPING_VERSION", "POINT_COLUMNS", "SCORES", "SUBREGIONS",
    "DisparityCheck", "FitReport", "FusedDetection", "FusedDetector", "IpmConfig", "IpmDetector", "Matches", "RegionScores",
    "RemapTable", "RoadCalibration", "Roi", "SequenceRun", "StereoConfig", "StereoDetection",
    "StereoDetector", "StereoMapping", "StereoSequence", "VDisparityConfig", "VDisparityDetector",
    "affine_fit", "apply_homography", "as_grey", "build_remap_table", "cached_sequence",
    "calibrate_region_thresholds", "calibrate_threshold", "check_pair", "check_roi", "config_dict",
    "consistent_matches", "cross_validate", "decide", "default_roi", "detect", "detect_corners",
    "detect_files", "disparity_check", "fit_files", "fit_from_pairs", "fit_mapping",
    "fit_points_file", "fit_road_line", "homography_dlt", "homography_fit", "invert_mapping",
    "load_pair", "load_points_csv", "match_corners", "match_scores", "nprod", "paper_table1",
    "parse_points_csv", "parse_roi", "read_config", "remap", "road_homography", "road_sequence",
    "run_on_sequence", "score_regions", "search_band", "ssd_matrix", "subregions",
    "table_from_source", "train_network", "write_debug",
]
