"""A self-contained HTML report of a run folder, built from its ``results.sqlite`` alone.

At the top, a summary table gives one row per system: its headline claim, the paper's number,
ours, the verdict and a link to the section. For each experiment the report shows its title,
id, paper and summary; a table of every metric the paper gives a value for, with the paper's
value as the paper states it (a point, a bound, a range; which way is better; per run or a
total of the study) beside ours and a verdict that follows it
(:func:`focalnav.report.compare.verdict`: met, better, worse, differs, not comparable at this
scale); the list of departures from the paper; the figures (embedded as base64 PNG, so the file
can be mailed on its own, captioned from the PNG's ``Description``); failed trials with their
errors and skipped trials with what is missing. A quick-profile run is a smoke test: its rows
are marked so and never coloured against the paper. The report links the raw results: ``results.sqlite`` and
``results.csv``, a CSV export of the store's results table that :func:`write_report` writes
next to it (:func:`write_results_csv`). Plain HTML and CSS, no JavaScript.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
import math
from collections.abc import Sequence
from pathlib import Path

from focalnav.core.errors import FocalnavError
from focalnav.core.imageio import write_text_atomic
from focalnav.experiments.runner import sort_rows, trial_order
from focalnav.experiments.store import (
    STORE_NAME,
    ExperimentRecord,
    FigureRecord,
    ResultRow,
    ResultStore,
    TrialRecord,
)
from focalnav.report.compare import VERDICTS, Comparison, paper_text, verdict

#: Name of the report file inside a run folder.
REPORT_NAME = "report.html"
#: Name of the CSV export of the results table, next to ``results.sqlite``.
CSV_NAME = "results.csv"
#: Columns of :data:`CSV_NAME`.
CSV_COLUMNS = ("experiment_id", "trial_key", "metric", "value", "unit", "paper", "gap", "note",
               "seed", "params", "elapsed_s", "timestamp")
#: Relative gap ``|ours - paper| / |paper|`` up to which a gap is "small", and up to which
#: it is "medium" (above: "large").
GAP_SMALL, GAP_MEDIUM = 0.10, 0.50

_MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg",
         ".svg": "image/svg+xml", ".gif": "image/gif"}

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 2em auto;
       max-width: 72em; padding: 0 1em; color: #222; line-height: 1.45; }
h1 { border-bottom: 2px solid #444; padding-bottom: .2em; }
h2 { margin-top: 2.2em; border-bottom: 1px solid #bbb; padding-bottom: .15em; }
code { background: #f2f2f2; padding: 0 .25em; border-radius: 3px; }
table { border-collapse: collapse; margin: .8em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: .25em .6em; text-align: left; vertical-align: top; }
th { background: #eee; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.params { color: #666; font-size: 0.85em; word-break: break-word; min-width: 12em; }
.failed { color: #a00; font-weight: 600; }
.ok { color: #070; }
.muted { color: #777; }
figure { margin: 1em 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #ddd; }
figcaption { color: #333; font-size: 0.92em; max-width: 60em; }
div.figures { display: flex; flex-wrap: wrap; gap: 1em; }
div.figures figure { flex: 1 1 420px; max-width: 100%; }
ul.departures li { margin-bottom: .3em; }
details { margin: .8em 0; }
div.scroll { overflow: auto; max-width: 100%; max-height: 32em; }
div.scroll thead th { position: sticky; top: 0; z-index: 1; }
table.summary td, table.paper td { overflow-wrap: anywhere; }
tr[data-verdict="met"] td.verdict, tr[data-verdict="better"] td.verdict,
span[data-verdict="met"] { background: #e3f4e1; color: #1d5e17; font-weight: 600; }
tr[data-verdict="worse"] td.verdict, span[data-verdict="worse"] { background: #fde0de;
  color: #a00; font-weight: 600; }
tr[data-verdict="differs"] td.verdict, span[data-verdict="differs"] { background: #fff1d6;
  color: #8a4b00; }
tr[data-verdict="smoke"] td.verdict, tr[data-verdict="not-comparable"] td.verdict,
tr[data-verdict="na"] td.verdict { color: #666; font-style: italic; }
p.smoke { background: #f4f4f4; border-left: 4px solid #999; padding: .4em .8em; }
.skipped { color: #8a4b00; }
table.pivot td code { white-space: nowrap; }
summary { cursor: pointer; color: #335; }
table.paper td.gap { font-weight: 600; color: #8a4b00; }
tr[data-gap="small"] td.gap, span[data-gap="small"] { background: #e3f4e1; color: #1d5e17; }
tr[data-gap="medium"] td.gap, span[data-gap="medium"] { background: #fff1d6; color: #8a4b00; }
tr[data-gap="large"] td.gap, span[data-gap="large"] { background: #fde0de; color: #a00; }
span.legend { padding: 0 .4em; border-radius: 3px; }
nav.raw a { margin-right: 1em; }
"""


def _e(text: object) -> str:
    return html.escape(str(text), quote=True)


def format_value(value: float | None) -> str:
    """Text for a number in the report: integers in full, others to 4 significant digits."""
    if value is None:
        return ""
    if math.isnan(value):
        return "n/a"
    if float(value).is_integer() and abs(value) < 1e12:
        return str(int(value))
    return f"{value:.4g}"


def format_gap(row: ResultRow) -> str:
    """``ours - paper`` and, where the paper's value is not 0, the gap relative to it."""
    gap = row.gap
    if gap is None or math.isnan(gap):
        return ""
    text = ("+" if gap > 0 else "") + format_value(gap)
    if row.paper:
        text += f" ({100.0 * gap / abs(row.paper):+.1f}%)"
    return text


def gap_class(mean: float, paper: float) -> str:
    """Size class of a gap (its table row's ``data-gap``): ``"small"`` (within :data:`GAP_SMALL` of
    the paper's value), ``"medium"`` (within :data:`GAP_MEDIUM`), ``"large"``; ``""`` when ours
    is NaN. A paper value of 0 is matched only by 0 (small) and otherwise counts as large."""
    if math.isnan(mean):
        return ""
    gap = abs(mean - paper)
    if paper == 0:
        return "small" if gap == 0 else "large"
    rel = gap / abs(paper)
    return "small" if rel <= GAP_SMALL else "medium" if rel <= GAP_MEDIUM else "large"


def _params_text(params: object) -> str:
    return json.dumps(params, sort_keys=True, separators=(", ", ": "))


def _metrics_table(rows: Sequence[ResultRow]) -> str:
    if not rows:
        return '<p class="muted">No results stored.</p>'
    out = ["<table class=\"metrics\"><thead><tr><th>trial</th><th>metric</th><th>ours</th>"
           "<th>paper</th><th>gap (ours &minus; paper)</th><th>unit</th><th>note</th>"
           "<th>seed</th><th>params</th></tr></thead><tbody>"]
    for r in rows:
        out.append(
            f"<tr><td><code>{_e(r.trial_key)}</code></td><td>{_e(r.metric)}</td>"
            f"<td class=\"num\">{_e(format_value(r.value))}</td>"
            f"<td class=\"num\">{_e(format_value(r.paper))}</td>"
            f"<td class=\"num\">{_e(format_gap(r))}</td><td>{_e(r.unit)}</td>"
            f"<td>{_e(r.note)}</td><td class=\"num\">{r.seed}</td>"
            f"<td class=\"params\">{_e(_params_text(r.params))}</td></tr>")
    out.append("</tbody></table>")
    return "".join(out)


def comparison_of(row: ResultRow) -> Comparison:
    """How ``row``'s paper value compares (``row.paper`` must not be None)."""
    assert row.paper is not None
    return Comparison(row.paper, row.paper_kind, row.paper_high, row.better, row.scale)


def _paper_groups(rows: Sequence[ResultRow]) -> dict[tuple, list[ResultRow]]:
    groups: dict[tuple, list[ResultRow]] = {}
    for r in rows:
        if r.paper is not None:
            key = (r.metric, r.unit, comparison_of(r))
            groups.setdefault(key, []).append(r)
    return groups


def _unpaired_headline(store: ResultStore, exps: Sequence[ExperimentRecord]
                       ) -> tuple[ExperimentRecord, list[ResultRow]] | None:
    """The first experiment's headline metric that has no paper value, with its rows."""
    for exp in exps:
        groups: dict[tuple[str, str], list[ResultRow]] = {}
        for r in store.rows(exp.experiment_id):
            if r.headline and r.paper is None:
                groups.setdefault((r.metric, r.unit), []).append(r)
        if groups:
            return exp, next(iter(groups.values()))
    return None


def _mean(values: Sequence[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return sum(finite) / len(finite) if finite else math.nan


def _verdict_cell(code: str) -> str:
    return f'<td class="verdict">{_e(VERDICTS[code])}</td>'


def _paper_table(rows: Sequence[ResultRow], profile: str) -> str:
    """Each metric the paper gives a figure for: the paper's value as it states it beside our
    mean over trials, and the verdict (:func:`~focalnav.report.compare.verdict`)."""
    groups = _paper_groups(rows)
    if not groups:
        return ""
    smoke = ('<p class="smoke">Quick profile: a smoke test at laptop scale. These rows show'
             " that the pipeline runs end to end; they are not judged against the paper (run"
             " <code>--full</code> for that).</p>" if profile == "quick" else "")
    out = [f"<h3>Paper vs ours</h3>{smoke}<div class=\"scroll\"><table class=\"paper\"><thead>"
           "<tr><th>metric</th><th>paper</th><th>ours (mean)</th><th>ours (min &ndash; max)</th>"
           "<th>trials</th><th>gap (mean &minus; paper)</th><th>verdict</th><th>unit</th>"
           "<th>source</th></tr></thead><tbody>"]
    for (metric, unit, comp), group in groups.items():
        values = [r.value for r in group]
        finite = [v for v in values if not math.isnan(v)]
        mean = _mean(values)
        span = (f"{format_value(min(finite))} &ndash; {format_value(max(finite))}"
                if finite else "n/a")
        gap = mean - comp.paper
        gap_text = "" if math.isnan(gap) else ("+" if gap > 0 else "") + format_value(gap)
        if comp.paper and not math.isnan(gap):
            gap_text += f" ({100.0 * gap / abs(comp.paper):+.1f}%)"
        code = verdict(mean, comp, profile=profile)
        out.append(f"<tr data-verdict=\"{code}\"><td>{_e(metric)}</td>"
                   f"<td class=\"num\">{_e(paper_text(comp, format_value))}</td>"
                   f"<td class=\"num\">{_e(format_value(mean))}</td><td class=\"num\">{span}</td>"
                   f"<td class=\"num\">{len(values)}</td>"
                   f"<td class=\"num gap\">{_e(gap_text)}</td>{_verdict_cell(code)}"
                   f"<td>{_e(unit)}</td><td>{_e(group[0].note)}</td></tr>")
    out.append("</tbody></table></div>")
    return "".join(out)


#: Systems in the order the summary lists them: experiment id prefix -> name.
SYSTEMS = {"proximity": "Proximity (on-sensor features + networks)",
           "laser": "Laser ranging and avoidance", "odometry": "On-sensor visual odometry",
           "vofail": "VO-failure prediction", "stereo": "Stereo obstacle detection",
           "ppa": "PPA kernels (SCAMP-5 simulation)"}


def system_of(experiment_id: str) -> str:
    """The system an experiment belongs to: its id's first word (``laser-avoidance-v4`` ->
    ``laser``)."""
    return experiment_id.split("-", 1)[0]


def _summary_table(store: ResultStore, exps: Sequence[ExperimentRecord], profile: str) -> str:
    """One row per system: its headline metric (:attr:`Metric.headline`) against the paper."""
    by_system: dict[str, list[ExperimentRecord]] = {}
    for exp in exps:
        by_system.setdefault(system_of(exp.experiment_id), []).append(exp)
    order = [k for k in SYSTEMS if k in by_system] + [k for k in by_system if k not in SYSTEMS]
    out = ['<div class="scroll"><table class="summary"><thead><tr><th>system</th>'
           "<th>headline claim</th><th>paper</th><th>ours</th><th>verdict</th><th>section</th>"
           "</tr></thead><tbody>"]
    for system in order:
        found = None
        for exp in by_system[system]:
            for key, group in _paper_groups(store.rows(exp.experiment_id)).items():
                if group[0].headline:
                    found = (exp, key, group)
                    break
            if found:
                break
        name = _e(SYSTEMS.get(system, system))
        if found is None:  # a headline the paper gives no number for (e.g. another data set's)
            unpaired = _unpaired_headline(store, by_system[system])
            if unpaired is not None:
                exp, group = unpaired
                u = f" {group[0].unit}" if group[0].unit else ""
                ours = format_value(_mean([r.value for r in group]))
                code = "smoke" if profile == "quick" else "no-paper"
                out.append(f'<tr data-verdict="{code}"><td>{name}</td><td>{_e(group[0].headline)}</td>'
                           f'<td class="num muted">no paper value</td><td class="num">{_e(ours)}{_e(u)}</td>'
                           f'{_verdict_cell(code)}<td><a href="#{_e(exp.experiment_id)}"><code>'
                           f"{_e(exp.experiment_id)}</code></a></td></tr>")
                continue
        if found is None:
            first = by_system[system][0].experiment_id
            out.append(f'<tr data-verdict="na"><td>{name}</td><td class="muted" colspan="3">no'
                       " headline result stored in this run</td>"
                       f'<td class="verdict">&ndash;</td><td><a href="#{_e(first)}">'
                       f"<code>{_e(first)}</code></a></td></tr>")
            continue
        exp, (_metric, unit, comp), group = found
        mean = _mean([r.value for r in group])
        code = verdict(mean, comp, profile=profile)
        u = f" {unit}" if unit else ""
        out.append(f'<tr data-verdict="{code}"><td>{name}</td><td>{_e(group[0].headline)}</td>'
                   f'<td class="num">{_e(paper_text(comp, format_value))}{_e(u)}</td>'
                   f'<td class="num">{_e(format_value(mean))}{_e(u)}</td>{_verdict_cell(code)}'
                   f'<td><a href="#{_e(exp.experiment_id)}"><code>{_e(exp.experiment_id)}'
                   "</code></a></td></tr>")
    out.append("</tbody></table></div>")
    return "".join(out)


def _pivot_table(rows: Sequence[ResultRow]) -> str:
    """One line per trial, one column per metric (units in the header)."""
    metrics: dict[str, str] = {}
    by_trial: dict[str, dict[str, float]] = {}
    for r in rows:
        metrics.setdefault(r.metric, r.unit)
        by_trial.setdefault(r.trial_key, {})[r.metric] = r.value
    if not by_trial:
        return ""
    head = "".join(f"<th>{_e(m)}" + (f"<br><span class=\"muted\">{_e(u)}</span>" if u else "")
                   + "</th>" for m, u in metrics.items())
    out = [f'<details><summary>Results by trial ({len(by_trial)} trials, {len(metrics)}'
           ' metrics)</summary><div class="scroll"><table class="pivot"><thead><tr>'
           f"<th>trial</th>{head}</tr></thead><tbody>"]
    for key, values in by_trial.items():
        cells = "".join(f'<td class="num">{_e(format_value(values.get(m)))}</td>' for m in metrics)
        out.append(f"<tr><td><code>{_e(key)}</code></td>{cells}</tr>")
    out.append("</tbody></table></div></details>")
    return "".join(out)


def _host_time_table(rows: Sequence[ResultRow]) -> str:
    """The metrics that measure this machine (note "host time ..."), e.g. a closed loop's time
    per stage: one line each, mean and range over trials. Not results: they differ per run."""
    groups: dict[tuple[str, str], list[ResultRow]] = {}
    for r in rows:
        if r.note.startswith("host time"):
            groups.setdefault((r.metric, r.unit), []).append(r)
    if not groups:
        return ""
    out = ['<h3>Host time (this machine)</h3><p class="muted">Where the run\'s time went on the '
           "machine that made this report; it differs between runs and machines and is not "
           'compared with the paper.</p><div class="scroll"><table class="host-time"><thead><tr>'
           "<th>metric</th><th>mean</th><th>min &ndash; max</th><th>trials</th><th>unit</th>"
           "<th>note</th></tr></thead><tbody>"]
    for (metric, unit), group in groups.items():
        finite = [r.value for r in group if not math.isnan(r.value)]
        span = (f"{format_value(min(finite))} &ndash; {format_value(max(finite))}"
                if finite else "n/a")
        out.append(f"<tr><td>{_e(metric)}</td><td class=\"num\">{_e(format_value(_mean([r.value for r in group])))}"
                   f"</td><td class=\"num\">{span}</td><td class=\"num\">{len(group)}</td>"
                   f"<td>{_e(unit)}</td><td>{_e(group[0].note)}</td></tr>")
    out.append("</tbody></table></div>")
    return "".join(out)


def _figure_html(run_dir: Path, fig: FigureRecord) -> str:
    if fig.error is not None:
        return f'<p class="failed">Figure function failed: {_e(fig.error)}</p>'
    assert fig.path is not None
    path = run_dir / fig.path
    # The store is data, not trust: a figure row naming an absolute path, '../' or a link
    # leading out of the run folder is not read (it could embed any file of the machine).
    root = run_dir.resolve()
    resolved = path.resolve()
    if Path(fig.path).is_absolute() or not resolved.is_relative_to(root):
        return (f'<p class="failed">Figure <code>{_e(fig.path)}</code> is outside the run folder;'
                " not embedded</p>")
    mime = _MIME.get(path.suffix.lower())
    try:
        data = resolved.read_bytes()
    except OSError:
        return f'<p class="failed">Figure file missing: <code>{_e(fig.path)}</code></p>'
    if mime is None:
        return f'<p>Figure <code>{_e(fig.path)}</code> (not an image type the report embeds)</p>'
    b64 = base64.b64encode(data).decode("ascii")
    caption = figure_caption(data) if mime == "image/png" else ""
    name = Path(fig.path).name
    text = (f"{_e(caption)} <span class=\"muted\">({_e(name)})</span>" if caption
            else f'<span class="muted">{_e(name)} (no caption given)</span>')
    return (f'<figure><img src="data:{mime};base64,{b64}" alt="{_e(caption or name)}">'
            f"<figcaption>{text}</figcaption></figure>")


def figure_caption(png: bytes) -> str:
    """The caption a PNG carries in its ``Description`` text chunk (written by
    :func:`focalnav.experiments.figures.save_png`), or "" if none."""
    from PIL import Image

    try:
        with Image.open(io.BytesIO(png)) as im:
            return str(getattr(im, "text", {}).get("Description", "")).strip()
    except (OSError, ValueError, SyntaxError):
        return ""


def _failed_table(failed: Sequence[TrialRecord]) -> str:
    out = ['<h3 class="failed">Failed trials</h3><table><thead><tr><th>trial</th><th>error</th>'
           "<th>seed</th><th>params</th></tr></thead><tbody>"]
    for t in failed:
        out.append(f"<tr><td><code>{_e(t.trial_key)}</code></td><td class=\"failed\">"
                   f"{_e(t.error or '')}</td><td class=\"num\">{t.seed}</td>"
                   f"<td class=\"params\">{_e(_params_text(t.params))}</td></tr>")
    out.append("</tbody></table>")
    return "".join(out)


def _skipped_table(skipped: Sequence[TrialRecord]) -> str:
    out = ['<h3 class="skipped">Skipped trials</h3><table><thead><tr><th>trial</th><th>why</th>'
           "</tr></thead><tbody>"]
    for t in skipped:
        out.append(f"<tr><td><code>{_e(t.trial_key)}</code></td><td class=\"skipped\">skipped:"
                   f" {_e(t.error or '')}</td></tr>")
    out.append("</tbody></table>")
    return "".join(out)


def _experiment_section(run_dir: Path, store: ResultStore, exp: ExperimentRecord,
                        profile: str = "full") -> str:
    rows = sort_rows(store.rows(exp.experiment_id), trial_order(store, exp.experiment_id))
    trials = list(store.iter_trials(exp.experiment_id))
    failed = [t for t in trials if t.status == "failed"]
    skipped = [t for t in trials if t.status == "skipped"]
    n_ok = len(trials) - len(failed) - len(skipped)
    parts = [f'<section id="{_e(exp.experiment_id)}">',
             f"<h2>{_e(exp.title)}</h2>",
             f"<p><code>{_e(exp.experiment_id)}</code>"
             + (f" &middot; paper: <code>{_e(exp.paper)}</code>" if exp.paper else "")
             + f" &middot; trials: {n_ok} ok"
             + (f', <span class="failed">{len(failed)} failed</span>' if failed else "")
             + (f', <span class="skipped">{len(skipped)} skipped</span>' if skipped else "")
             + (f" of {exp.n_trials}" if exp.n_trials != len(trials) else "")
             + "</p>",
             f"<p>{_e(exp.summary)}</p>",
             _paper_table(rows, profile), _pivot_table(rows), _host_time_table(rows),
             f"<details><summary>All stored rows ({len(rows)}), with notes, seeds and "
             "parameters</summary>", _metrics_table(rows), "</details>"]
    parts.append("<h3>Departures from the paper</h3>")
    if exp.departures:
        parts.append('<ul class="departures">'
                     + "".join(f"<li>{_e(d)}</li>" for d in exp.departures) + "</ul>")
    else:
        parts.append('<p class="muted">None listed.</p>')
    figures = store.figures(exp.experiment_id)
    if figures:
        parts.append('<h3>Figures</h3><div class="figures">')
        parts.extend(_figure_html(run_dir, f) for f in figures)
        parts.append("</div>")
    if skipped:
        parts.append(_skipped_table(skipped))
    if failed:
        parts.append(_failed_table(failed))
    parts.append("</section>")
    return "\n".join(parts)


def render_report(run_dir: str | Path) -> str:
    """The report's HTML text for the run folder ``run_dir`` (see :func:`write_report`)."""
    run_dir = Path(run_dir)
    store_path = run_dir / STORE_NAME
    if not store_path.is_file():
        raise FocalnavError(f"{run_dir}: not a run folder (no {STORE_NAME})")
    with ResultStore.open(store_path, readonly=True) as store:
        runs = store.runs()
        exps = store.experiments()
        profile = store.meta().get("profile") or (runs[0].profile if runs else "full")
        body = [f"<h1>focalnav run report</h1><p class=\"muted\">{_e(run_dir.resolve())}"
                f" &middot; profile <b>{_e(profile)}</b></p>"]
        if profile == "quick":
            body.append('<p class="smoke">Quick profile: a smoke test. Every value is at laptop'
                        " scale and is marked &ldquo;smoke test&rdquo;, never judged against the"
                        " paper; <code>focalnav reproduce --full</code> gives the comparison.</p>")
        if exps:
            body.append("<h2 id=\"summary\">Summary: each system&#39;s headline claim</h2>"
                        + _summary_table(store, exps, profile))
        body.append(f'<nav class="raw">Raw results: <a href="{STORE_NAME}">{STORE_NAME}</a>'
                    f' <a href="{CSV_NAME}">{CSV_NAME}</a> (every stored metric row)</nav>')
        if runs:
            body.append("<table><thead><tr><th>run</th><th>focalnav</th><th>profile</th>"
                        "<th>command</th><th>started (UTC)</th><th>finished (UTC)</th>"
                        "<th>status</th></tr></thead><tbody>")
            for r in runs:
                cls = "ok" if r.status == "finished" else "failed"
                body.append(f"<tr><td class=\"num\">{r.run_id}</td><td>{_e(r.focalnav_version)}"
                            f"</td><td>{_e(r.profile)}</td><td><code>{_e(r.command)}</code></td>"
                            f"<td>{_e(r.started)}</td><td>{_e(r.finished or '')}</td>"
                            f"<td class=\"{cls}\">{_e(r.status)}</td></tr>")
            body.append("</tbody></table>")
        if exps:
            body.append("<h3>Experiments</h3><div class=\"scroll\"><table class=\"overview\">"
                        "<thead><tr><th>id</th><th>title</th><th>trials ok</th><th>failed</th>"
                        "<th>skipped</th></tr></thead><tbody>")
            for exp in exps:
                trials = list(store.iter_trials(exp.experiment_id))
                n_failed = sum(t.status == "failed" for t in trials)
                skips = [t for t in trials if t.status == "skipped"]
                why = "; ".join(dict.fromkeys(f"skipped: {t.error}" for t in skips))
                body.append(
                    f"<tr><td><a href=\"#{_e(exp.experiment_id)}\"><code>"
                    f"{_e(exp.experiment_id)}</code></a></td><td>{_e(exp.title)}</td>"
                    f"<td class=\"num\">{len(trials) - n_failed - len(skips)}</td>"
                    f"<td class=\"num{' failed' if n_failed else ''}\">{n_failed}</td>"
                    f"<td class=\"skipped\">{len(skips)}{' &mdash; ' + _e(why) if skips else ''}"
                    "</td></tr>")
            body.append("</tbody></table></div>")
        else:
            body.append('<p class="muted">The store holds no experiments.</p>')
        body.extend(_experiment_section(run_dir, store, exp, profile) for exp in exps)
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>focalnav report — {_e(run_dir.name)}</title><style>{_CSS}</style></head>"
            "<body>\n" + "\n".join(body) + "\n</body></html>\n")


def results_csv_text(run_dir: str | Path) -> str:
    """The results table of ``run_dir``'s store as CSV text (:data:`CSV_COLUMNS`), experiments
    in run order and each one's rows in trial order; NaN and missing values are empty."""
    run_dir = Path(run_dir)
    store_path = run_dir / STORE_NAME
    if not store_path.is_file():
        raise FocalnavError(f"{run_dir}: not a run folder (no {STORE_NAME})")
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)

    def num(v: float | None) -> str:
        return "" if v is None or math.isnan(v) else repr(float(v))

    with ResultStore.open(store_path, readonly=True) as store:
        ids = [e.experiment_id for e in store.experiments()]
        ids += sorted({r.experiment_id for r in store.rows()} - set(ids))
        for exp_id in ids:
            for r in sort_rows(store.rows(exp_id), trial_order(store, exp_id)):
                writer.writerow([r.experiment_id, r.trial_key, r.metric, num(r.value), r.unit,
                                 num(r.paper), num(r.gap), r.note, r.seed,
                                 json.dumps(r.params, sort_keys=True), repr(r.elapsed_s),
                                 r.timestamp])
    return buf.getvalue()


def write_results_csv(run_dir: str | Path) -> Path:
    """Write :func:`results_csv_text` to ``run_dir / "results.csv"`` (atomically); returns it."""
    path = Path(run_dir) / CSV_NAME
    write_text_atomic(path, results_csv_text(run_dir))
    return path


def write_report(run_dir: str | Path) -> Path:
    """Build ``report.html`` (and ``results.csv``, which it links) in ``run_dir`` from its
    ``results.sqlite`` (both written atomically).

    Parameters
    ----------
    run_dir : str or Path
        A run folder written by :func:`focalnav.experiments.runner.reproduce`.

    Returns
    -------
    path : Path
        ``run_dir / "report.html"``.

    Raises
    ------
    FocalnavError
        ``run_dir`` has no results store, or it is not a focalnav store or is corrupt.
    """
    run_dir = Path(run_dir)
    text = render_report(run_dir)
    write_results_csv(run_dir)
    path = run_dir / REPORT_NAME
    write_text_atomic(path, text)
    return path
