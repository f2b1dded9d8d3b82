"""Experiments: one per paper table or figure, grouped per system, and the machinery that runs them.

The machinery lives here, one module each, importing one way (``registry`` <- ``store`` <-
``runner``/``backends``): :mod:`~focalnav.experiments.registry` (Experiment, Trial, Metric,
ResultRow and the id registry), :mod:`~focalnav.experiments.store` (the SQLite results store),
:mod:`~focalnav.experiments.runner` (``reproduce`` and resume), :mod:`~focalnav.experiments.backends`
(sequential, process pool, Ray) and :mod:`~focalnav.experiments.figures` (shared plotting).
The experiments themselves are in one subpackage per system (``proximity``, ``laser``, ``stereo``,
``odometry``, ``vofail``, and ``ppa`` for the simulator's own kernels).

An experiment module builds an :class:`~focalnav.experiments.registry.Experiment` and calls
:func:`~focalnav.experiments.registry.register` at import time. The modules listed in
:data:`EXPERIMENT_MODULES` are imported the first time the registry is used.
"""

#: Modules that register experiments, imported (in this order) when the registry is first used.
EXPERIMENT_MODULES: tuple[str, ...] = (
    "focalnav.experiments.ppa.kernels",
    "focalnav.experiments.proximity.latency",
    "focalnav.experiments.proximity.stages",
    "focalnav.experiments.proximity.dataset",
    "focalnav.experiments.proximity.mn",
    "focalnav.experiments.proximity.avoidance",
    "focalnav.experiments.proximity.approach",
    "focalnav.experiments.laser.calibration",
    "focalnav.experiments.laser.avoidance",
    "focalnav.experiments.proximity.control_latency",
    "focalnav.experiments.stereo.mapping",
    "focalnav.experiments.stereo.detection",
    "focalnav.experiments.stereo.robust",
    "focalnav.experiments.odometry.circuits",
    "focalnav.experiments.odometry.comparison",
    "focalnav.experiments.vofail.dataset",
    "focalnav.experiments.vofail.prediction",
)
