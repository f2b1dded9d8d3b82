"""The report's host-time table: proximity-avoidance-v6's per-stage loop times appear in the
experiment's section, one line per stage with the mean and range over trials, and not in the
paper-vs-ours table."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from focalnav.experiments import registry
from focalnav.experiments.proximity import avoidance as pa
from focalnav.experiments.registry import Experiment, Metric, Trial
from focalnav.experiments.runner import reproduce
from focalnav.report.html import write_report
from focalnav.systems.proximity.avoid import AvoidanceTrial, StageTimes


def _trial(mode: str, render_ms: float) -> AvoidanceTrial:
    st = StageTimes(render_ms=render_ms, features_ms=4.0, networks_ms=0.1, rest_ms=0.9,
                    total_ms=render_ms + 5.0, wall_ms=render_ms + 6.0, steps=50, rate_hz=50.0)
    z = np.zeros((2, 3))
    return AvoidanceTrial(vehicle="car", mode=mode, seed=0, collided=False, collision_object=0,
                          min_speed=1.0, max_speed=1.0, mean_speed=1.0, passed=False, trajectory=z,
                          timestamps=np.zeros(2), readings=z, start=(0.0, 0.0, 0.0), stage_times=st)


def test_avoidance_host_time_metrics_reach_the_report(tmp_path: Path) -> None:
    # a networks trial reports the seven loop metrics, a baseline none
    got = pa._host_time_metrics(_trial("networks", 3.0))
    assert [m.name for m in got] == list(pa.HOST_TIME_METRICS)
    assert all(m.note.startswith("host time") for m in got)
    by = {m.name: m.value for m in got}
    assert by["loop_render_ms"] == 3.0 and by["loop_total_ms"] == 8.0
    assert by["loop_realtime"] == 20.0 / 8.0 and by["loop_realtime_wall"] == 20.0 / 9.0
    assert pa._host_time_metrics(_trial("oracle", 3.0)) == []

    def run_trial(trial: Trial) -> list[Metric]:
        return [Metric("container_collided", 0.0, paper=2 / 30, note="networks"),
                *pa._host_time_metrics(_trial("networks", trial.params["render_ms"]))]

    exp = Experiment(id="fake-loop-v1", title="Fake loop", summary="host-time table test", paper=None,
                     trials=lambda p: [Trial(f"t{i}", {"render_ms": 2.0 + 2 * i}, seed=i) for i in range(2)],
                     run_trial=run_trial)
    registry.register(exp)
    try:
        reproduce(tmp_path / "run", only=[exp.id])
        text = write_report(tmp_path / "run").read_text(encoding="utf-8")
    finally:
        registry.unregister(exp.id)
    table = text[text.index("<h3>Host time (this machine)</h3>"):]
    table = table[:table.index("</table>")]
    rows = re.findall(r"<tr><td>(loop_\w+)</td><td class=\"num\">([^<]*)</td><td class=\"num\">([^<]*)</td>"
                      r"<td class=\"num\">(\d+)</td><td>([^<]*)</td><td>host time", table)
    assert [r[0] for r in rows] == list(pa.HOST_TIME_METRICS)
    render = rows[0]
    assert float(render[1]) == 3.0 and render[2] == "2 &ndash; 4" and render[3] == "2" and render[4] == "ms"
    assert "container_collided" not in table  # results stay in their own tables
    paper = text[text.index("<h3>Paper vs ours</h3>"):text.index("Results by trial (")]
    assert "loop_render_ms" not in paper
