"""Experiments: one per paper table or figure, the registry, the runner and the results store.

An experiment module builds an :class:`~focalnav.experiments.registry.Experiment` and calls
:func:`~focalnav.experiments.registry.register` at import time. The modules listed in
:data:`EXPERIMENT_MODULES` are imported the first time the registry is used.
"""

#: Modules that register experiments, imported (in this order) when the registry is first used.
EXPERIMENT_MODULES: tuple[str, ...] = (
    "focalnav.experiments.ppa_kernels",
    "focalnav.experiments.proximity_latency",
    "focalnav.experiments.proximity_stages",
    "focalnav.experiments.proximity_dataset",
    "focalnav.experiments.proximity_mn",
    "focalnav.experiments.proximity_avoidance",
    "focalnav.experiments.laser_calibration",
    "focalnav.experiments.laser_avoidance",
    "focalnav.experiments.proximity_control_latency",
    "focalnav.experiments.stereo_mapping",
    "focalnav.experiments.stereo_detection",
    "focalnav.experiments.odometry_circuits",
    "focalnav.experiments.odometry_comparison",
    "focalnav.experiments.vofail_dataset",
    "focalnav.experiments.vofail_prediction",
)
