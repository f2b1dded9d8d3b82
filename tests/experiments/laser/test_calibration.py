"""laser-calibration-v2: trial lists, Table 1 trials, one simulated trial and the figure."""

from __future__ import annotations

import numpy as np

from focalnav.experiments.laser import calibration as lc
from focalnav.experiments.registry import Trial


def test_trial_lists() -> None:
    quick, full = lc._trials("quick"), lc._trials("full")
    assert len(quick) == len(full) == 4 + 2 * 2
    assert {t.key for t in quick} >= {"table1/lagrange", "sim/robust/dark"}
    assert full[-1].params["walls"] > quick[-1].params["walls"]


def test_table1_trials() -> None:
    got = {t.params["method"]: {m.name: m.value for m in lc._run_trial(t)}
           for t in lc._trials("quick") if "method" in t.params}
    assert got["lagrange"]["node_max_error"] == 0.0
    # the global polynomial is the worst of the interpolants between Table 1's nodes
    assert got["pchip"]["loo_rms_pct"] < got["lagrange"]["loo_rms_pct"]
    assert got["pchip"]["overshoot"] == 0.0 < got["lagrange"]["overshoot"]


def test_sim_trial_and_figure(result_rows, tmp_path) -> None:
    trial = Trial("sim/robust/normal", {"detector": "robust", "lighting": "normal", "walls": 4, "frames": 1}, 3)
    metrics = {m.name: m for m in lc._run_trial(trial)}
    assert metrics["rms_pct_lagrange"].paper == lc.PAPER_RMS_PCT
    assert metrics["detected_pct"].value == 100.0
    assert metrics["rms_pct_pchip"].value < 5.0
    assert all(np.isfinite(metrics[f"ranged_{m}"].value) for m in lc.METHODS)
    rows = result_rows(lc.EXPERIMENT.id, trial.key, metrics.values(), seed=3, params=trial.params)
    figs = lc._figures(rows, tmp_path)
    assert [p.name for p in figs] == ["laser-calibration-table1.png"] and figs[0].stat().st_size > 1000
