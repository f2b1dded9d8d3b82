"""Proximity estimation on sensor features (the proximity paper): on-sensor features -> 40 values
-> 3 tiny recurrent nets imitate IR proximity sensors -> reactive collision avoidance.
"""

from focalnav.systems.proximity.avoid import (
    MODES,
    SCENARIO,
    VEHICLES,
    ZONE_X,
    AvoidanceTrial,
    object_kind,
    run_avoidance_trial,
    start_pose,
    train_avoidance_nets,
)
from focalnav.systems.proximity.baseline import baseline_features
from focalnav.systems.proximity.data import (
    SCENARIOS,
    Dataset,
    DatasetSpec,
    TrialPlan,
    collect_dataset,
    feature_type_means,
    load_dataset,
    trial_plan,
)
from focalnav.systems.proximity.driver import DriverConfig, HumanDriver
from focalnav.systems.proximity.features import (
    FEATURE_TYPES,
    PAPER_TABLE_I,
    PAPER_TOTAL_US,
    STAGES,
    FeatureFrame,
    FeatureSequence,
    LatencyRow,
    ProximityFeatureConfig,
    ProximityFeatures,
    extract_features,
    feature_names,
    format_latency_table,
    latency_table,
    mask_features,
    mirror,
    scenario_frames,
)
from focalnav.systems.proximity.files import features_from_files
from focalnav.systems.proximity.flow import FlowNearness, flow_nearness
from focalnav.systems.proximity.latency import (
    CORTEX_M4,
    PAPER_LATENCY_MS,
    PAPER_NETWORKS_US,
    ControlLatency,
    McuModel,
    control_latency,
    networks_wall_time,
)
from focalnav.systems.proximity.train import (
    ALL_MASKS,
    SIDES,
    TRAINERS,
    TrainedProximityNet,
    evaluate,
    load_trained_net,
    predict,
    save_trained_net,
    sequences,
    train_proximity_nets,
)
from focalnav.systems.proximity.trial import (
    IR_NAMES,
    ProximityTrial,
    collect_trial,
    load_trial,
    mirror_trial,
    save_trial,
)

__all__ = [
    "ALL_MASKS", "CORTEX_M4", "FEATURE_TYPES", "IR_NAMES", "MODES", "PAPER_LATENCY_MS",
    "PAPER_NETWORKS_US", "PAPER_TABLE_I", "PAPER_TOTAL_US", "SCENARIO", "SCENARIOS", "SIDES",
    "STAGES", "TRAINERS", "VEHICLES", "ZONE_X", "AvoidanceTrial", "ControlLatency", "Dataset",
    "DatasetSpec", "DriverConfig", "FeatureFrame", "FeatureSequence", "FlowNearness", "HumanDriver",
    "LatencyRow", "McuModel", "ProximityFeatureConfig", "ProximityFeatures", "ProximityTrial",
    "TrainedProximityNet", "TrialPlan", "baseline_features", "collect_dataset", "collect_trial",
    "control_latency", "evaluate", "extract_features", "feature_names", "feature_type_means",
    "features_from_files", "flow_nearness", "format_latency_table", "latency_table", "load_dataset",
    "load_trained_net", "load_trial", "mask_features", "mirror", "mirror_trial",
    "networks_wall_time", "object_kind", "predict", "run_avoidance_trial", "save_trained_net",
    "save_trial", "scenario_frames", "sequences", "start_pose", "train_avoidance_nets",
    "train_proximity_nets", "trial_plan",
]
