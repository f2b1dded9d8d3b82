"""proximity-control-latency-v1: trials, metrics beside the paper, figure."""

from __future__ import annotations

from focalnav.experiments.proximity import control_latency as pcl


def test_quick_trial_and_figure(result_rows, tmp_path) -> None:
    assert [t.key for t in pcl._trials("quick")] == ["N12"]
    assert [t.params["n_hidden"] for t in pcl._trials("full")] == [4, 8, 12, 16]
    trial = pcl._trials("quick")[0]
    trial = type(trial)(key=trial.key, seed=0, params={**trial.params, "frames": 3})
    m = {x.name: x for x in pcl._run(trial)}
    assert m["networks_mcu_time"].paper == 220.0 and m["control_latency"].paper == 4.0
    assert m["control_latency"].value == m["chip_time"].value + m["networks_mcu_time"].value / 1e3
    assert m["under_4ms"].value == float(m["control_latency"].value < 4.0)
    assert m["network_params"].value == 649.0
    rows = result_rows(pcl.EXPERIMENT.id, trial.key, m.values(), seed=0, params=trial.params)
    figs = pcl._figures(rows, tmp_path)
    assert [p.name for p in figs] == ["proximity-control-latency.png"] and figs[0].stat().st_size > 1000
