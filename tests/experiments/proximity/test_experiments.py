from __future__ import annotations

import pytest

from focalnav.experiments import registry
from focalnav.experiments.registry import Trial


def _metrics(exp_id: str, trial: Trial) -> dict[str, float]:
    return {m.name: m.value for m in registry.get(exp_id).run_trial(trial)}


@pytest.mark.parametrize("image", ["camera", "brick"])
def test_stage_references(image: str) -> None:
    fast = _metrics("proximity-stages-v1", Trial(f"fast/{image}", {"stage": "fast", "image": image}))
    assert fast["reference_agreement"] == 1.0
    assert 0.9 < fast["ours_near_opencv"] <= 1.0 and 0.5 < fast["opencv_near_ours"] <= 1.0
    bandpass = _metrics("proximity-stages-v1", Trial(f"bandpass/{image}", {"stage": "bandpass", "image": image}))
    assert bandpass["fill_rate_max_diff"] <= 0.05


def test_bars_and_egomotion() -> None:
    bars = _metrics("proximity-stages-v1", Trial("bars", {"stage": "bars", "widths": [1, 4, 7]}))
    assert bars == {"bar_width_equals_steps": 1.0, "real_pairs_equal_scipy": 1.0}
    for level, limit in ((0, 0.0), (3, 1.0)):
        ego = _metrics("proximity-stages-v1", Trial("e", {"stage": "egomotion", "image": "gravel",
                                                            "noise_level": level}, seed=5))
        assert ego["max_error"] <= limit


def test_latency_trial_reports_every_stage_and_the_baseline() -> None:
    exp = registry.get("proximity-latency-v1")
    (trial,) = exp.trials("quick")
    out = {m.name: m for m in exp.run_trial(trial)}
    for stage in ("exposure", "egomotion", "fast", "corner_scan", "parallax", "parallax_steps",
                  "bandpass", "bandpass_readout"):
        assert out[f"{stage}/chip_time"].value > 0
    assert out["egomotion/chip_time"].paper == 702.0
    for kind in ("parallax", "bandpass", "static_corners", "dynamic_corners"):
        assert out[f"baseline/{kind}/equal"].value == 1.0  # level 0: identical features
    assert len(exp.trials("full")) > 1
