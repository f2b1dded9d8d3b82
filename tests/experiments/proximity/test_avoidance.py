"""proximity-avoidance-v1: trial lists, one oracle trial and the figure."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.experiments.proximity import avoidance as pa


def test_trial_lists() -> None:
    quick = pa._trials("quick")
    assert len(quick) == 2 * 3 * 3 + 2 and len({t.key for t in quick}) == len(quick)
    assert {t.params["mode"] for t in quick} == {"networks", "oracle", "optic-flow"}
    assert pa._spec_from(quick[0].params) == pa.QUICK_SPEC
    assert sum(t.params["scenario"] == pa.FREE_ROAM for t in quick) == 2
    full = pa._trials("full")
    assert len(full) == 2 * 3 * 30 + 2 * 5
    assert sum(t.params["vehicle"] == "car" and t.params["mode"] == "networks"
               and t.params["scenario"] != pa.FREE_ROAM for t in full) == 30


def test_oracle_trial_and_figure(result_rows, tmp_path) -> None:
    trial = next(t for t in pa._trials("quick") if t.key == "rover/oracle/00")
    trial = type(trial)(key=trial.key, seed=0, params={**trial.params, "duration_s": 1.0})
    metrics = {m.name: m for m in pa._run_trial(trial)}
    assert set(metrics) == {"oracle_collided", "min_speed", "max_speed", "mean_speed", "passed"}
    assert metrics["oracle_collided"].value in (0.0, 1.0) and metrics["oracle_collided"].paper == 0.0
    assert metrics["mean_speed"].paper is None and "rover" in metrics["oracle_collided"].note
    rows = result_rows(pa.EXPERIMENT.id, trial.key, metrics.values(), seed=0, params=trial.params)
    figs = pa._figures(rows, tmp_path)
    assert [p.name for p in figs] == ["proximity-avoidance-fig9.png"] and figs[0].stat().st_size > 1000
    assert np.isnan(metrics["mean_speed"].value) or metrics["mean_speed"].value > 0


def test_optic_flow_and_free_roam_trials(result_rows, tmp_path) -> None:
    quick = {t.key: t for t in pa._trials("quick")}
    flow = quick["car/optic-flow/00"]
    flow = type(flow)(key=flow.key, seed=0, params={**flow.params, "duration_s": 1.0})
    metrics = {m.name: m for m in pa._run_trial(flow)}
    assert "optic-flow balance" in metrics["flow_collided"].note
    assert metrics["flow_collided"].paper == 2 / 30 and metrics["max_speed"].paper is None
    roam = quick["free-roam/rover/00"]
    roam = type(roam)(key=roam.key, seed=0, params={**roam.params, "mode": "oracle", "duration_s": 1.0})
    rm = {m.name: m for m in pa._run_trial(roam)}
    assert set(rm) == {"roam_collided", "roam_distance", "roam_time", "roam_hit_chair_leg", "roam_hit_low_step"}
    assert 0.0 < rm["roam_distance"].value < 1.0 and rm["roam_time"].value == pytest.approx(1.0, abs=0.03)
    rows = [row for t, ms in ((flow, metrics), (roam, rm))
            for row in result_rows(pa.EXPERIMENT.id, t.key, ms.values(), seed=0, params=t.params)]
    figs = pa._figures(rows, tmp_path)
    assert [p.name for p in figs] == ["proximity-avoidance-fig9.png", "proximity-free-roam.png"]


def test_object_kinds() -> None:
    from focalnav.systems.proximity.avoid import object_kind

    assert [object_kind(i) for i in (0, 11, 23, 40, 52, 61, 99)] == [
        "none", "wall", "box", "container", "chair leg", "low step", "other"]
