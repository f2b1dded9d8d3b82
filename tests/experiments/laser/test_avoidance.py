"""laser-avoidance-v4: trial lists, a short run trial, the pooled summary and the figures."""

from __future__ import annotations

import math

from focalnav.experiments.laser import avoidance as la
from focalnav.experiments.registry import Trial
from focalnav.systems.laser.avoid import FIRST_OBSTACLE_ID


def test_trial_lists() -> None:
    quick, full = la._trials("quick"), la._trials("full")
    runs = [t for t in full if "pipeline" in t.params]
    assert len(runs) == 4 * 25 and sum(t.params["lighting"] == "dark" for t in runs) == 4 * 5
    assert [t.key for t in full if "summary" in t.params] == [
        "summary/faithful", "summary/best_no_memory", "summary/best", "summary/no_reaction"]
    assert len(next(t for t in full if t.key == "summary/best").params["runs"]) == 25
    assert len(quick) == 4 * 2 + 4
    assert [t.params["lighting"] for t in quick if t.params.get("pipeline") == "best"] == ["normal", "dark"]
    # only the best pipeline remembers obstacles; the others decide as the paper does (or not at all)
    assert {t.params["pipeline"]: t.params["memory_s"] for t in runs} == {
        "faithful": 0.0, "best_no_memory": 0.0, "best": la.MEMORY_S, "no_reaction": 0.0}
    assert [n for n in la.PIPELINES if not la.reacts(n)] == ["no_reaction"]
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


def test_no_reaction_baseline_drives_blind_where_the_pipeline_avoids() -> None:
    # seed 0: an obstacle lies on the route within the first 4 s
    blind = la.run("no_reaction", "normal", 0, 4.5)
    best = la.run("best", "normal", 0, 4.5)
    assert blind.decisions == 0 and blind.collided and blind.collision_object >= FIRST_OBSTACLE_ID
    assert best.decisions >= 1 and not best.collided
    # the baseline still ranges its dots: the same detector and table as best
    assert len(blind.waypoint_times) >= 1
    summary = Trial("summary/no_reaction", {"summary": "no_reaction", "runs": [{"seed": 0, "lighting": "normal"}],
                                            "duration_s": 4.5}, 0)
    metrics = {m.name: m for m in la._run_trial(summary)}
    assert metrics["success_pct_no_reaction"].value == 0.0
    # a baseline is never compared with the paper and carries no headline
    assert all(m.paper is None and not m.headline for m in metrics.values())
    assert all(m.note.startswith("baseline, no reaction") for m in metrics.values())
