"""laser-avoidance-v3: trial lists, a short run trial, the pooled summary and the figures."""

from __future__ import annotations

import math

from focalnav.experiments.laser import avoidance as la
from focalnav.experiments.registry import Trial


def test_trial_lists() -> None:
    quick, full = la._trials("quick"), la._trials("full")
    runs = [t for t in full if "pipeline" in t.params]
    assert len(runs) == 3 * 25 and sum(t.params["lighting"] == "dark" for t in runs) == 3 * 5
    assert [t.key for t in full if "summary" in t.params] == [
        "summary/faithful", "summary/best_no_memory", "summary/best"]
    assert len(next(t for t in full if t.key == "summary/best").params["runs"]) == 25
    assert len(quick) == 3 * 4 + 3 and any(t.params.get("lighting") == "dark" for t in quick)
    # only the best pipeline remembers obstacles; the other two decide as the paper does
    assert {t.params["pipeline"]: t.params["memory_s"] for t in runs} == {
        "faithful": 0.0, "best_no_memory": 0.0, "best": la.MEMORY_S}
    assert la.MEMORY_S > 0 and la.decisions("best").memory_s == la.MEMORY_S
    assert la.pipeline("best").calibration is la.pipeline("best_no_memory").calibration
    assert len({t.key for t in full}) == len(full)


def test_pooled_figures_of_no_runs() -> None:
    s = la.pooled([])
    assert s["runs"] == 0 and math.isnan(s["success_pct"]) and math.isnan(s["rms_pct"])


def test_short_trial_summary_and_figures(result_rows, tmp_path) -> None:
    params = {"pipeline": "best", "lighting": "normal", "duration_s": 3.0, "memory_s": la.MEMORY_S}
    trial = Trial("run/best/00", params, 1)
    metrics = {m.name: m for m in la._run_trial(trial)}
    assert metrics["success"].value == 1.0 and abs(metrics["driven_s"].value - 3.0) < 1e-9
    summary = Trial("summary/best", {"summary": "best", "runs": [{"seed": 1, "lighting": "normal"}],
                                     "duration_s": 3.0}, 0)
    listed = la._run_trial(summary)
    sm = {m.name: m for m in listed}
    assert len(sm) == len(listed)  # names unique
    assert sm["success_pct_best"].value == 100.0 and sm["success_pct_best"].paper == 92.0
    assert sm["rms_pct_best"].paper == 3.63 and sm["waypoints_best"].paper == 950
    assert sm["waypoints_best"].value == metrics["waypoints"].value
    # the one run is in normal lighting: the normal-lighting figures are the pooled ones
    assert sm["success_normal_best"].value == 1.0 and sm["waypoints_normal_best"].value == metrics["waypoints"].value
    # seed 1's one waypoint (a dot at 1.34 m) is ranged: it was lost by the detector's old side test
    assert sm["miscalculated_best"].value == 0.0 and 0.0 <= sm["rms_pct_best"].value < 2.0
    assert sm["rms_pct_normal_best"].value == sm["rms_pct_best"].value
    assert sm["success_dark_best"].value == 0.0 and math.isnan(sm["rms_pct_dark_best"].value)
    rows = result_rows(la.EXPERIMENT.id, trial.key, metrics.values(), seed=1, params=params)
    figs = la._figures(rows, tmp_path)
    assert [p.name for p in figs] == ["laser-avoidance-fig3.png", "laser-avoidance-fig4.png"]
    assert all(p.stat().st_size > 1000 for p in figs)
