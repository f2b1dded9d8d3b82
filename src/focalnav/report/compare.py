"""Verdicts of our values against the papers', following what each paper value is.

A paper value (:class:`~focalnav.experiments.registry.Metric`) is a point to match, an upper or
lower bound, or a range; it may say which direction is better and whether it counts over the
paper's whole study (``scale="total"``). :func:`verdict` turns our mean and that description
into one of :data:`VERDICTS`; a quick-profile run is a smoke test and is never judged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Relative distance from a point value within which ours "meets" it.
POINT_TOLERANCE = 0.10

#: Verdict codes and the words the report shows for them.
VERDICTS = {
    "met": "met",
    "better": "better than the paper",
    "worse": "worse than the paper",
    "differs": "differs from the paper",
    "not-comparable": "not comparable at this scale",
    "smoke": "smoke test (quick profile): not judged",
    "na": "no value",
    "no-paper": "no paper value to judge against",
}


@dataclass(frozen=True)
class Comparison:
    """What a paper value is (as stored with each result row)."""

    paper: float
    paper_kind: str = "point"
    paper_high: float | None = None
    better: str = ""
    scale: str = "run"


def paper_text(c: Comparison, fmt=None) -> str:
    """The paper's value as a reader should read it: ``"0.61"``, ``"< 4"``, ``"> 0.9"``,
    ``"2500 - 3500"``, with ``"(total of the study)"`` for totals."""
    fmt = fmt or (lambda v: f"{v:.4g}")
    text = {"upper_bound": f"< {fmt(c.paper)}", "lower_bound": f"> {fmt(c.paper)}",
            "range": f"{fmt(c.paper)} – {fmt(c.paper_high if c.paper_high is not None else c.paper)}",
            }.get(c.paper_kind, fmt(c.paper))
    if c.better:
        text += f" ({c.better} is better)"
    if c.scale == "total":
        text += " (total of the study)"
    return text


def verdict(ours: float, c: Comparison, *, profile: str) -> str:
    """The verdict code (a key of :data:`VERDICTS`) of our value ``ours`` (a mean over trials)
    against the paper value ``c`` in a run of ``profile``.

    - ``"smoke"``: a quick-profile run (laptop scale) is never judged against the paper;
    - ``"na"``: ours is NaN;
    - ``"not-comparable"``: the paper's value is a total over its whole study
      (``scale="total"``) and the run is not at full (paper) scale;
    - bounds: within the bound is ``"met"``, outside ``"worse"``;
    - ranges: inside ``"met"``; outside on the better side ``"better"``, else ``"worse"``;
    - points: within :data:`POINT_TOLERANCE` (relative; exact for a paper value of 0) ``"met"``;
      else ``"better"`` / ``"worse"`` by ``c.better``, or ``"differs"`` where no direction
      is better.
    """
    if profile == "quick":
        return "smoke"
    if math.isnan(ours):
        return "na"
    if c.scale == "total" and profile != "full":
        return "not-comparable"
    if c.paper_kind == "upper_bound":
        return "met" if ours <= c.paper else "worse"
    if c.paper_kind == "lower_bound":
        return "met" if ours >= c.paper else "worse"
    if c.paper_kind == "range":
        high = c.paper if c.paper_high is None else c.paper_high
        if c.paper <= ours <= high:
            return "met"
        below = ours < c.paper
        return _direction(below, c.better)
    tol = POINT_TOLERANCE * abs(c.paper)
    if abs(ours - c.paper) <= tol:
        return "met"
    return _direction(ours < c.paper, c.better)


def _direction(below: bool, better: str) -> str:
    if not better:
        return "differs"
    return "better" if below == (better == "lower") else "worse"
