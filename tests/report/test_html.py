from __future__ import annotations

import base64
import re
from collections.abc import Callable
from pathlib import Path

import pytest

from focalnav.core.errors import FocalnavError
from focalnav.experiments.registry import Experiment
from focalnav.experiments.runner import reproduce
from focalnav.experiments.store import ResultRow
from focalnav.report.html import format_gap, format_value, write_report


@pytest.fixture
def run_dir(tmp_path: Path, register_fake: Callable[..., Experiment]) -> Path:
    register_fake(fail=("t2",))
    out = tmp_path / "run"
    reproduce(out, only=["fake-exp-v1"])
    return out


def test_report_sections(run_dir: Path) -> None:
    path = write_report(run_dir)
    assert path == run_dir / "report.html"
    text = path.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>") and "<script" not in text
    assert "Fake experiment fake-exp-v1" in text and "<code>fake-exp-v1</code>" in text
    assert "fake-paper" in text
    # summary is escaped, not interpreted
    assert "Doubles numbers &lt;for tests&gt; &amp; checks escaping." in text
    # our value next to the paper's, and the gap ours - paper (t1: double = 2.0 vs 2.0; t0: 0 vs 2)
    assert re.search(r"<td class=\"num\">0</td><td class=\"num\">2</td>"
                     r"<td class=\"num\">-2 \(-100.0%\)</td><td>m</td><td>Table 1</td>", text)
    assert "<li>Not a real experiment.</li>" in text and "<li>Paper value is invented.</li>" in text
    assert "Failed trials" in text and "ValueError: boom in t2" in text
    # the figure is embedded, byte for byte
    png = (run_dir / "figures" / "fake-exp-v1" / "double.png").read_bytes()
    assert f"data:image/png;base64,{base64.b64encode(png).decode()}" in text


def test_report_survives_missing_figure(run_dir: Path) -> None:
    (run_dir / "figures" / "fake-exp-v1" / "double.png").unlink()
    text = write_report(run_dir).read_text(encoding="utf-8")
    assert "Figure file missing" in text


def test_report_needs_a_store(tmp_path: Path) -> None:
    with pytest.raises(FocalnavError, match="not a run folder"):
        write_report(tmp_path)


def test_report_on_corrupt_store(tmp_path: Path) -> None:
    (tmp_path / "results.sqlite").write_bytes(b"not sqlite at all" * 100)
    with pytest.raises(FocalnavError, match="not a focalnav results store"):
        write_report(tmp_path)
    assert not (tmp_path / "report.html").exists()


def _row(value: float, paper: float | None) -> ResultRow:
    return ResultRow("e-v1", "t", "m", value, "", paper, "", 0, {}, 0.0, "")


def test_number_formatting() -> None:
    assert format_value(123456.0) == "123456"
    assert format_value(0.000123456) == "0.0001235"
    assert format_value(float("nan")) == "n/a"
    assert format_value(None) == ""
    assert format_gap(_row(1.5, 1.0)) == "+0.5 (+50.0%)"
    assert format_gap(_row(1.0, 0.0)) == "+1"
    assert format_gap(_row(1.0, None)) == ""


def test_report_paper_summary_and_pivot(run_dir: Path) -> None:
    text = write_report(run_dir).read_text(encoding="utf-8")
    # paper vs ours over the two successful trials: double = 0 and 2 against the paper's 2
    paper = text[text.index("<h3>Paper vs ours</h3>"):text.index("Results by trial (")]
    assert re.search(r"<td>double</td><td class=\"num\">2</td><td class=\"num\">1</td>"
                     r"<td class=\"num\">0 &ndash; 2</td><td class=\"num\">2</td>"
                     r"<td class=\"num gap\">-1 \(-50.0%\)</td>"
                     r"<td class=\"verdict\">smoke test \(quick profile\): not judged</td>", paper)
    assert 'data-verdict="smoke"' in paper  # a quick run is never coloured against the paper
    assert "count" not in paper  # no paper figure for it
    # one line per trial, one column per metric
    pivot = text[text.index("Results by trial ("):text.index("All stored rows")]
    assert re.search(r"<code>t1</code></td><td class=\"num\">2</td><td class=\"num\">2</td>", pivot)
    assert "<code>t2</code>" not in pivot  # the failed trial has no results


def test_report_embeds_only_files_inside_the_run_folder(run_dir: Path, tmp_path: Path) -> None:
    import sqlite3

    secret = tmp_path / "secret.png"
    secret.write_bytes(b"\x89PNG\r\n\x1a\nSECRET-BYTES")
    link = run_dir / "figures" / "fake-exp-v1" / "link.png"
    link.symlink_to(secret)
    forged = [str(secret), "../secret.png", "figures/fake-exp-v1/link.png"]
    with sqlite3.connect(run_dir / "results.sqlite") as conn:
        conn.executemany("INSERT INTO figures VALUES ('fake-exp-v1', ?, ?, NULL)",
                         [(10 + i, p) for i, p in enumerate(forged)])
    text = write_report(run_dir).read_text(encoding="utf-8")
    assert base64.b64encode(secret.read_bytes()).decode() not in text
    assert text.count("is outside the run folder; not embedded") == 3
    png = (run_dir / "figures" / "fake-exp-v1" / "double.png").read_bytes()
    assert base64.b64encode(png).decode() in text  # the real figure still is


def test_summary_shows_a_headline_the_paper_gives_no_number_for(tmp_path: Path) -> None:
    """A system whose headline metric has no paper value (the VO-failure CNN's balanced accuracy
    on our courses: the paper's 86 % is another data set's accuracy) gets its row with our value,
    "no paper value" and no verdict against the paper, not "no headline result"."""
    from focalnav.experiments import registry
    from focalnav.experiments.registry import Metric, Trial

    exp = Experiment(id="unpaired-exp-v1", title="Unpaired headline", summary="A headline without a paper value.",
                     paper=None, trials=lambda profile: [Trial("a", {}, 0), Trial("b", {}, 1)],
                     run_trial=lambda t: [Metric("score", 0.6 if t.key == "a" else 0.8, "",
                                                 headline="score on held-out data"),
                                          Metric("other", 1.0)])
    registry.register(exp)
    try:
        for profile, verdict_text in (("quick", "smoke test (quick profile): not judged"),
                                      ("full", "no paper value to judge against")):
            out = tmp_path / profile
            assert reproduce(out, only=[exp.id], profile=profile).ok
            text = write_report(out).read_text(encoding="utf-8")
            summary = text[text.index('id="summary"'):]
            summary = summary[:summary.index("</table>")]
            row = next(r for r in summary.split("<tr")[1:] if "score on held-out data" in r)
            assert "no paper value" in row and ">0.7</td>" in row, row  # the mean of 0.6 and 0.8
            assert verdict_text in row, row
            assert "no headline result" not in summary
    finally:
        registry.unregister(exp.id)
