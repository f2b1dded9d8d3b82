from __future__ import annotations

from pathlib import Path

import pytest

from focalnav.experiments import registry
from focalnav.experiments.ppa.kernels import IMAGES, KERNEL_NAMES, _run_trial
from focalnav.experiments.registry import Trial


def _metrics(trial: Trial) -> dict[str, float]:
    return {m.name: m.value for m in _run_trial(trial)}


def test_registered_with_trials_for_every_kernel_and_image() -> None:
    exp = registry.get("ppa-kernels-v1")
    quick = exp.trials("quick")
    full = exp.trials("full")
    assert {t.params["kernel"] for t in quick} == set(KERNEL_NAMES)
    assert {t.params["image"] for t in quick} == set(IMAGES)
    assert {t.params["noise_level"] for t in full} == {0, 1, 2, 3}
    assert len(full) > len(quick)
    assert exp.departures


@pytest.mark.parametrize("kernel", KERNEL_NAMES)
def test_level0_agrees_with_reference_and_program(kernel: str) -> None:
    out = _metrics(Trial(f"{kernel}/camera/noise0/seed0",
                         {"kernel": kernel, "image": "camera", "noise_level": 0}, seed=0))
    assert out["agreement"] == 1.0
    assert out["fused_matches_program"] == 1.0
    assert out["instructions"] > 0 and out["chip_time"] > 0
    if kernel == "flood-invert":
        assert out["target_found"] == 1.0
    if kernel == "erosion-steps":
        assert out["max_steps"] >= 1 and out["motion_parallax_time"] > 0


def test_noise_changes_results_reproducibly() -> None:
    trial = Trial("edges/grass/noise3/seed1", {"kernel": "edges", "image": "grass", "noise_level": 3}, seed=1)
    first, second = _metrics(trial), _metrics(trial)
    assert first["agreement"] < 1.0
    assert first["agreement"] == second["agreement"]


def test_figures(tmp_path: Path) -> None:
    from focalnav.experiments.store import ResultRow

    exp = registry.get("ppa-kernels-v1")
    rows = []
    for trial in exp.trials("quick")[:4]:
        rows += [ResultRow(exp.id, trial.key, m.name, m.value, m.unit, m.paper, m.note, trial.seed,
                           dict(trial.params), 0.0, "") for m in _run_trial(trial)]
    paths = exp.figures(rows, tmp_path)
    assert [p.name for p in paths] == ["ppa-kernels-summary.png", "ppa-kernels-gallery.png"]
    assert all(p.read_bytes().startswith(b"\x89PNG") for p in paths)
