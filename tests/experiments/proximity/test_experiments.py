from __future__ import annotations

import numpy as np
import pytest

from focalnav.experiments import registry
from focalnav.experiments.registry import Trial


def _metrics(exp_id: str, trial: Trial) -> dict[str, float]:
    return {m.name: m.value for m in registry.get(exp_id).run_trial(trial)}


@pytest.mark.parametrize("image", ["camera", "brick"])
def test_stage_references(image: str) -> None:
    fast = _metrics("proximity-stages-v2", Trial(f"fast/{image}", {"stage": "fast", "image": image}))
    assert fast["reference_agreement"] == 1.0
    assert 0.9 < fast["ours_near_opencv"] <= 1.0 and 0.5 < fast["opencv_near_ours"] <= 1.0
    # OpenCV's count, recomputed here on the 0..255 grey image (v1 gave it the 0..127 register)
    import cv2

    from focalnav.experiments.proximity.stages import SIZE, _grey
    from focalnav.ppa.kernels.fast import FAST_MARGIN, FastConfig, opencv_threshold

    grey = np.clip(np.rint(_grey(image)[8:8 + SIZE, 8:8 + SIZE] * 255.0), 0, 255).astype(np.uint8)
    det = cv2.FastFeatureDetector_create(threshold=opencv_threshold(FastConfig()), nonmaxSuppression=False,
                                         type=cv2.FastFeatureDetector_TYPE_9_16)
    pts = np.array([k.pt for k in det.detect(grey)])
    inside = np.all((pts >= FAST_MARGIN) & (pts < SIZE - FAST_MARGIN), axis=1)
    assert fast["opencv_corners"] == float(inside.sum())
    bandpass = _metrics("proximity-stages-v2", Trial(f"bandpass/{image}", {"stage": "bandpass", "image": image}))
    assert bandpass["fill_rate_max_diff"] <= 0.05


def test_bars_and_egomotion() -> None:
    bars = _metrics("proximity-stages-v2", Trial("bars", {"stage": "bars", "widths": [1, 4, 7]}))
    assert bars == {"bar_width_equals_steps": 1.0, "real_pairs_equal_scipy": 1.0}
    for level, limit in ((0, 0.0), (3, 1.0)):
        ego = _metrics("proximity-stages-v2", Trial("e", {"stage": "egomotion", "image": "gravel",
                                                            "noise_level": level}, seed=5))
        assert ego["max_error"] <= limit


def test_latency_trial_reports_every_stage_and_the_baseline() -> None:
    exp = registry.get("proximity-latency-v1")
    (trial,) = exp.trials("quick")
    out = {m.name: m for m in exp.run_trial(trial)}
    for stage in ("exposure", "egomotion", "fast", "corner_scan", "parallax", "parallax_steps",
                  "bandpass", "bandpass_readout"):
        assert out[f"{stage}/chip_time"].value > 0
    from focalnav.systems.proximity.features import PAPER_TABLE_I

    for stage, (_, low, high) in PAPER_TABLE_I.items():
        assert out[f"{stage}/chip_time"].paper == (low if low == high else None)
    stages = sum(out[f"{s}/chip_time"].value for s in PAPER_TABLE_I)
    assert out["total/chip_time"].value == pytest.approx(stages, rel=1e-9)
    # the egomotion search is the stage whose cost the search window sets: wider, dearer
    assert out["egomotion/instructions"].value > out["exposure/instructions"].value
    for kind in ("parallax", "bandpass", "static_corners", "dynamic_corners"):
        assert out[f"baseline/{kind}/equal"].value == 1.0  # level 0: identical features
    assert len(exp.trials("full")) > 1
