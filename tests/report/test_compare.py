"""Verdicts follow what the paper value is (point, bound, range, direction, total); quick runs
are smoke tests. The cases are the issue's: odometry error 0.144 m vs 0.61 m, latency 1.03 ms
vs "under 4 ms", 42 waypoints vs the study's 950, 649 parameters vs "fewer than 700"."""

from __future__ import annotations

import math

import pytest

from focalnav.report.compare import Comparison, paper_text, verdict


@pytest.mark.parametrize(("ours", "comp", "profile", "expected"), [
    (0.144, Comparison(0.61, better="lower"), "full", "better"),
    (0.80, Comparison(0.61, better="lower"), "full", "worse"),
    (0.62, Comparison(0.61, better="lower"), "full", "met"),  # within 10 %
    (700.0, Comparison(620.0), "full", "differs"),  # no direction: a track length
    (1.03, Comparison(4.0, "upper_bound", better="lower"), "full", "met"),
    (4.5, Comparison(4.0, "upper_bound"), "full", "worse"),
    (649.0, Comparison(700.0, "upper_bound"), "full", "met"),
    (0.5, Comparison(0.9, "lower_bound"), "full", "worse"),
    (3000.0, Comparison(2500.0, "range", 3500.0, "lower"), "full", "met"),
    (1000.0, Comparison(2500.0, "range", 3500.0, "lower"), "full", "better"),
    (4000.0, Comparison(2500.0, "range", 3500.0, "lower"), "full", "worse"),
    (42.0, Comparison(950.0, scale="total"), "full", "differs"),
    (42.0, Comparison(950.0, scale="total"), "paper-scale-subset", "not-comparable"),
    (0.144, Comparison(0.61, better="lower"), "quick", "smoke"),
    (9.0, Comparison(4.0, "upper_bound"), "quick", "smoke"),  # never coloured in quick
    (math.nan, Comparison(4.0), "full", "na"),
    (0.0, Comparison(0.0), "full", "met"),
    (0.1, Comparison(0.0, better="lower"), "full", "worse"),
])
def test_verdict_follows_the_kind(ours, comp, profile, expected) -> None:
    assert verdict(ours, comp, profile=profile) == expected


def test_paper_text_says_the_kind() -> None:
    assert paper_text(Comparison(4.0, "upper_bound", better="lower")) == "< 4 (lower is better)"
    assert paper_text(Comparison(2500.0, "range", 3500.0)) == "2500 – 3500"
    assert paper_text(Comparison(950.0, scale="total")) == "950 (total of the study)"
