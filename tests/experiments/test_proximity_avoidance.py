"""proximity-avoidance-v1: trial lists, one oracle trial and the figure."""

from __future__ import annotations

import numpy as np

from focalnav.experiments import proximity_avoidance as pa
from focalnav.experiments.store import ResultRow


def test_trial_lists() -> None:
    quick = pa._trials("quick")
    assert len(quick) == 2 * 2 * 3 and len({t.key for t in quick}) == len(quick)
    assert {t.params["mode"] for t in quick} == {"networks", "oracle"}
    assert pa._spec_from(quick[0].params) == pa.QUICK_SPEC
    full = pa._trials("full")
    assert len(full) == 2 * 2 * 30
    assert sum(t.params["vehicle"] == "car" and t.params["mode"] == "networks" for t in full) == 30


def test_oracle_trial_and_figure(tmp_path) -> None:
    trial = next(t for t in pa._trials("quick") if t.key == "rover/oracle/00")
    trial = type(trial)(key=trial.key, seed=0, params={**trial.params, "duration_s": 1.0})
    metrics = {m.name: m for m in pa._run_trial(trial)}
    assert set(metrics) == {"collided", "min_speed", "max_speed", "mean_speed", "passed"}
    assert metrics["collided"].value in (0.0, 1.0) and metrics["collided"].paper is None
    rows = [ResultRow(experiment_id=pa.EXPERIMENT.id, trial_key=trial.key, metric=m.name, value=m.value,
                      unit=m.unit, paper=m.paper, note=m.note, seed=0, params=dict(trial.params),
                      elapsed_s=0.0, timestamp="") for m in metrics.values()]
    figs = pa._figures(rows, tmp_path)
    assert [p.name for p in figs] == ["proximity-avoidance-fig9.png"] and figs[0].stat().st_size > 1000
    assert np.isnan(metrics["mean_speed"].value) or metrics["mean_speed"].value > 0
