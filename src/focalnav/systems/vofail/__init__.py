"""Predicting VO failure off-road (the VO-failure paper): run VO, restart it at 5 m error, label
distant image patches by the VO error met there later, and train a CNN to predict failure ahead.
"""

from focalnav.systems.vofail.drive import (
    LABELS,
    SCENARIO_ID,
    SCENARIOS,
    DriveLog,
    VOFailConfig,
    ground_regions,
    record_drive,
)
from focalnav.systems.vofail.patches import (
    PatchSet,
    cut_patch,
    cut_patches,
    label_errors,
    lead_errors,
    project_points,
    split_by_place,
)
from focalnav.systems.vofail.predict import (
    GOOD_RGB,
    POOR_RGB,
    PatchGrid,
    PatchPredictions,
    as_grey,
    cut_grid,
    draw_overlay,
    grid_boxes,
    load_model,
    predict_patches,
    write_overlay,
)
from focalnav.systems.vofail.restarts import (
    RestartRun,
    VORun,
    run_vo,
    run_with_restarts,
    similarity_fit,
    windowed_errors,
)
from focalnav.systems.vofail.stereo_vo import StereoVO, StereoVOConfig, StereoVOStep

__all__ = [
    "GOOD_RGB", "LABELS", "POOR_RGB", "SCENARIOS", "SCENARIO_ID", "DriveLog", "PatchGrid",
    "PatchPredictions", "PatchSet", "RestartRun", "StereoVO", "StereoVOConfig", "StereoVOStep",
    "VOFailConfig", "VORun", "as_grey", "cut_grid", "cut_patch", "cut_patches", "draw_overlay",
    "grid_boxes", "ground_regions", "label_errors", "lead_errors", "load_model", "predict_patches",
    "project_points", "record_drive", "run_vo", "run_with_restarts", "similarity_fit",
    "split_by_place", "windowed_errors", "write_overlay",
]
