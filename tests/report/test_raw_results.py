"""The report's raw results: results.csv (written next to results.sqlite, rows in trial order
whatever order trials finished in) and the size classes of the paper-vs-ours gap."""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from pathlib import Path

import pytest

from focalnav.core.errors import FocalnavError
from focalnav.experiments.registry import Experiment
from focalnav.experiments.runner import reproduce
from focalnav.experiments.store import ResultStore
from focalnav.report.html import CSV_COLUMNS, gap_class, results_csv_text, write_report


@pytest.mark.parametrize("workers", [1, 2])
def test_results_csv_matches_the_store_in_trial_order(
        tmp_path: Path, register_fake: Callable[..., Experiment], workers: int) -> None:
    register_fake(n=6, fail=("t4",))
    out = tmp_path / "run"
    reproduce(out, only=["fake-exp-v1"], workers=workers)
    write_report(out)
    with open(out / "results.csv", newline="", encoding="utf-8") as fh:
        table = list(csv.reader(fh))
    assert tuple(table[0]) == CSV_COLUMNS
    body = [dict(zip(CSV_COLUMNS, row, strict=True)) for row in table[1:]]
    assert [(r["trial_key"], r["metric"]) for r in body] == [
        (f"t{i}", m) for i in (0, 1, 2, 3, 5) for m in ("double", "count")]
    with ResultStore.open(out / "results.sqlite") as store:
        stored = {(r.trial_key, r.metric): r for r in store.rows()}
    for r in body:
        s = stored[(r["trial_key"], r["metric"])]
        assert float(r["value"]) == s.value and int(r["seed"]) == s.seed
        assert (r["paper"] == "") == (s.paper is None)
        if s.paper is not None:
            assert float(r["gap"]) == s.value - s.paper
    assert results_csv_text(out) == (out / "results.csv").read_text(encoding="utf-8")
    with pytest.raises(FocalnavError, match="not a run folder"):
        results_csv_text(tmp_path)


def test_gap_classes() -> None:
    assert gap_class(1.05, 1.0) == "small" and gap_class(0.9, 1.0) == "small"
    assert gap_class(1.3, 1.0) == "medium" and gap_class(-1.4, -1.0) == "medium"
    assert gap_class(2.0, 1.0) == "large" and gap_class(1.0, 0.0) == "large"
    assert gap_class(0.0, 0.0) == "small" and gap_class(math.nan, 1.0) == ""
