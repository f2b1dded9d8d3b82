"""report.html in a real browser: headless Chromium (Debian's ``chromium``) loads a generated
quick-style report at 1400 x 900; its tables and embedded figures render, nothing is logged to
the console as an error, no figure is narrower than 300 px, no table overflows the page, the
summary table is in the first screen, and a screenshot of it is not blank. Skipped when no
Chromium is installed.

The browser is driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``: JSON
messages separated by NUL bytes on file descriptors 3 and 4), so no websocket client or
playwright is needed.
"""

from __future__ import annotations

import io
import json
import os
import select
import shutil
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from focalnav.experiments.registry import Experiment
from focalnav.experiments.runner import reproduce
from focalnav.report.html import write_report

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--remote-debugging-pipe",
                  "--window-size=1400,900")
#: The screen the report must fit: width x height, CSS px.
SCREEN_W, SCREEN_H = 1400, 900
#: Narrowest a figure may be shown, CSS px.
MIN_FIGURE_PX = 300


def find_chromium() -> str | None:
    env = os.environ.get("FOCALNAV_CHROMIUM")
    if env:
        return env
    for name in CHROMIUM_NAMES:
        found = shutil.which(name)
        if found:
            return found
    return None


class Browser:
    """A headless Chromium driven over ``--remote-debugging-pipe`` (one page)."""

    def __init__(self, exe: str, profile_dir: Path, *, timeout_s: float = 60.0) -> None:
        self.timeout_s = timeout_s
        to_child_r, self._to_child = os.pipe()
        self._from_child, from_child_w = os.pipe()
        # the child reads commands on fd 3 and writes replies/events on fd 4
        os.set_inheritable(to_child_r, True)
        os.set_inheritable(from_child_w, True)

        def fds() -> None:  # runs in the child before exec
            a, b = os.dup(to_child_r), os.dup(from_child_w)  # neither of them is 4 and 3 at once
            os.dup2(a, 3)
            os.dup2(b, 4)

        self.proc = subprocess.Popen(
            [exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile_dir}", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            preexec_fn=fds, close_fds=False)
        os.close(to_child_r)
        os.close(from_child_w)
        self._buf = b""
        self._next_id = 0
        self.events: list[dict[str, Any]] = []
        self.session: str | None = None

    def _read_message(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("no answer from chromium")
            ready, _, _ = select.select([self._from_child], [], [], left)
            if ready:
                chunk = os.read(self._from_child, 1 << 20)
                if not chunk:
                    raise RuntimeError(f"chromium exited (status {self.proc.poll()})")
                self._buf += chunk
        msg, _, self._buf = self._buf.partition(b"\0")
        return json.loads(msg)

    def send(self, method: str, params: dict[str, Any] | None = None, *,
             session: bool = True) -> dict[str, Any]:
        """Send a command and return its result (events that arrive meanwhile are kept)."""
        self._next_id += 1
        msg: dict[str, Any] = {"id": self._next_id, "method": method, "params": params or {}}
        if session and self.session is not None:
            msg["sessionId"] = self.session
        os.write(self._to_child, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + self.timeout_s
        while True:
            reply = self._read_message(deadline)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def wait_event(self, method: str) -> dict[str, Any]:
        for ev in self.events:
            if ev.get("method") == method:
                return ev
        deadline = time.monotonic() + self.timeout_s
        while True:
            ev = self._read_message(deadline)
            self.events.append(ev)
            if ev.get("method") == method:
                return ev

    def open_page(self) -> None:
        target = self.send("Target.createTarget", {"url": "about:blank"}, session=False)
        self.session = self.send("Target.attachToTarget", {"targetId": target["targetId"],
                                                           "flatten": True},
                                 session=False)["sessionId"]
        for domain in ("Page", "Runtime", "Log"):
            self.send(f"{domain}.enable")
        self.send("Emulation.setDeviceMetricsOverride", {
            "width": SCREEN_W, "height": SCREEN_H, "deviceScaleFactor": 1, "mobile": False})

    def load(self, url: str) -> None:
        self.events.clear()
        self.send("Page.navigate", {"url": url})
        self.wait_event("Page.loadEventFired")

    def evaluate(self, expression: str) -> Any:
        res = self.send("Runtime.evaluate", {"expression": expression, "returnByValue": True})
        if "exceptionDetails" in res:
            raise RuntimeError(f"evaluate failed: {res['exceptionDetails']}")
        return res["result"].get("value")

    def console_errors(self) -> list[str]:
        """Console errors, uncaught exceptions and error log entries (e.g. failed loads)."""
        out = []
        for ev in self.events:
            method, params = ev.get("method"), ev.get("params", {})
            if method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
                out.append("console: " + " ".join(str(a.get("value", a.get("description")))
                                                   for a in params.get("args", [])))
            elif method == "Runtime.exceptionThrown":
                out.append("exception: " + str(params["exceptionDetails"].get("text")))
            elif method == "Log.entryAdded" and params["entry"].get("level") == "error":
                out.append("log: " + str(params["entry"].get("text")))
        return out

    def screenshot(self) -> bytes:
        import base64

        return base64.b64decode(self.send("Page.captureScreenshot", {"format": "png"})["data"])

    def close(self) -> None:
        try:
            self.send("Browser.close", session=False)
        except (RuntimeError, TimeoutError, OSError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._to_child)
        os.close(self._from_child)


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory):
    exe = find_chromium()
    if exe is None:
        pytest.skip("no Chromium found (apt-get install chromium, or set FOCALNAV_CHROMIUM)")
    b = Browser(exe, tmp_path_factory.mktemp("chromium-profile"))
    try:
        b.open_page()
        yield b
    finally:
        b.close()


_DOM_CHECK = """(() => {
  const imgs = [...document.querySelectorAll('figure img')];
  const tables = [...document.querySelectorAll('table')];
  const visible = el => { const r = el.getBoundingClientRect(); return r.width > 0 && r.height > 0; };
  return {
    title: document.title,
    tables: tables.length,
    visibleTables: tables.filter(visible).length,
    paperRows: document.querySelectorAll('table.paper tbody tr').length,
    gapClasses: [...document.querySelectorAll('table.paper tbody tr')].map(r => r.dataset.gap),
    gapBackground: (() => { const c = document.querySelector('table.paper td.gap');
                            return c ? getComputedStyle(c).backgroundColor : null; })(),
    images: imgs.length,
    imagesRendered: imgs.filter(i => i.complete && i.naturalWidth > 0 && visible(i)).length,
    rawLinks: [...document.querySelectorAll('nav.raw a')].map(a => a.getAttribute('href')),
    failedText: document.body.innerText.includes('ValueError: boom in t2'),
    verdicts: [...document.querySelectorAll('table.paper tbody tr')].map(r => r.dataset.verdict),
    figureWidths: imgs.map(i => i.getBoundingClientRect().width),
    pageOverflow: document.documentElement.scrollWidth - document.documentElement.clientWidth,
    // a table overflows when it sticks out of the page, unless a scrolling box holds it
    overflowingTables: tables.filter(t => {
      const box = t.closest('div.scroll') || t;
      return box.getBoundingClientRect().right > document.documentElement.clientWidth + 0.5;
    }).length,
    summaryBottom: (() => { const t = document.querySelector('table.summary');
                            return t ? t.getBoundingClientRect().bottom + window.scrollY : null; })(),
    captions: [...document.querySelectorAll('figcaption')].map(c => c.innerText),
  };
})()"""


def check_layout(dom: dict[str, Any]) -> list[str]:
    """What breaks the report's layout rules at 1400 x 900 (empty when none)."""
    problems = [f"figure {i} is {w:.0f} px wide (< {MIN_FIGURE_PX})"
                for i, w in enumerate(dom["figureWidths"]) if w < MIN_FIGURE_PX]
    if dom["overflowingTables"]:
        problems.append(f"{dom['overflowingTables']} tables overflow the page")
    if dom["pageOverflow"] > 0:
        problems.append(f"the page scrolls sideways by {dom['pageOverflow']} px")
    if dom["summaryBottom"] is None or dom["summaryBottom"] > SCREEN_H:
        problems.append(f"the summary table is not in the first screen"
                        f" (bottom at {dom['summaryBottom']} px)")
    return problems


def _wide_figures(rows: Any, out_dir: Path) -> list[Path]:
    from focalnav.experiments.figures import new_figure, save_png

    fig = new_figure(5.0, 3.0)
    ax = fig.add_subplot()
    values = [r.value for r in rows if r.metric == "double"]
    ax.plot(range(len(values)), values, "o-", label="double")
    ax.set_xlabel("trial index")
    ax.set_ylabel("double (m)")
    ax.legend()
    return [save_png(fig, out_dir / "double.png", caption="Twice each trial's x, per trial.")]


def test_report_renders_in_chromium_without_console_errors(
        browser: Browser, tmp_path: Path, register_fake: Callable[..., Experiment]) -> None:
    register_fake(n=4, fail=("t2",), figures=_wide_figures)
    out = tmp_path / "run"
    reproduce(out, only=["fake-exp-v1"])
    report = write_report(out)
    browser.load(report.resolve().as_uri())
    dom = browser.evaluate(_DOM_CHECK)
    assert browser.console_errors() == []
    assert dom["title"] == "focalnav report — run"
    assert dom["tables"] >= 5 and dom["visibleTables"] >= 4  # the "all rows" table is folded
    # a quick run: the row is a smoke test, never coloured against the paper
    assert dom["paperRows"] == 1 and dom["verdicts"] == ["smoke"]
    assert dom["gapBackground"] in (None, "rgba(0, 0, 0, 0)")
    assert check_layout(dom) == []
    assert dom["captions"] and dom["captions"][0].startswith("Twice each trial's x")
    assert dom["images"] == 1 and dom["imagesRendered"] == 1
    assert dom["rawLinks"] == ["results.sqlite", "results.csv"]
    assert all((out / link).is_file() for link in dom["rawLinks"])
    assert dom["failedText"]
    png = browser.screenshot()
    from PIL import Image

    with Image.open(io.BytesIO(png)) as im:
        assert im.size[0] >= 800 and im.size[1] >= 600
        gray = im.convert("L")
        lo, hi = gray.getextrema()
        assert hi - lo > 100  # text and tables, not a blank page
    (tmp_path / "report.png").write_bytes(png)


def test_the_checker_sees_console_errors_and_broken_images(browser: Browser, tmp_path: Path) -> None:
    page = tmp_path / "bad.html"
    page.write_text("<!DOCTYPE html><html><head><title>bad</title></head><body><table><tr><td>1"
                    "</td></tr></table><figure><img src='missing.png'></figure>"
                    "<script>console.error('deliberate'); undefinedFunction();</script></body></html>")
    browser.load(page.as_uri())
    dom = browser.evaluate(_DOM_CHECK)
    errors = browser.console_errors()
    assert any("deliberate" in e for e in errors)
    assert any("undefinedFunction" in e or "Uncaught" in e for e in errors)
    assert dom["images"] == 1 and dom["imagesRendered"] == 0


def test_the_layout_check_fails_narrow_figures_wide_tables_and_a_low_summary(
        browser: Browser, tmp_path: Path) -> None:
    import base64

    from PIL import Image

    buf = io.BytesIO()
    Image.new("L", (120, 80), 128).save(buf, format="PNG")
    tiny = base64.b64encode(buf.getvalue()).decode()
    wide_row = "".join(f"<td>{'x' * 30}</td>" for _ in range(40))
    page = tmp_path / "layout.html"
    page.write_text("<!DOCTYPE html><html><head><title>l</title></head><body>"
                    "<div style='height:1200px'>filler</div><table class='summary'><tr><td>s</td>"
                    f"</tr></table><table><tr>{wide_row}</tr></table><figure>"
                    f"<img src='data:image/png;base64,{tiny}'></figure></body></html>")
    browser.load(page.as_uri())
    problems = check_layout(browser.evaluate(_DOM_CHECK))
    assert any("figure 0 is 120 px wide" in p for p in problems)
    assert any("tables overflow the page" in p for p in problems)
    assert any("summary table is not in the first screen" in p for p in problems)


#: A real run folder whose report the next test opens: ``FOCALNAV_REPORT_RUN=runs/quick
#: pytest tests/report/test_browser.py -k real_run`` (a quick run takes minutes, so the suite
#: does not make one; without the variable the test is not collected at all).
REAL_RUN = os.environ.get("FOCALNAV_REPORT_RUN")

if REAL_RUN:
    def test_a_real_run_report_renders_and_fits(browser: Browser, tmp_path: Path) -> None:
        """The report of a real run (``reproduce --quick --only ...``): no console error, every
        figure decoded and >= 300 px wide, no table overflowing, the summary in the first screen,
        every figure with a caption; the screenshot lands beside the report
        (``report-1400x900.png``)."""
        run = Path(REAL_RUN)
        report = run / "report.html" if (run / "report.html").is_file() else write_report(run)
        browser.load(report.resolve().as_uri())
        dom = browser.evaluate(_DOM_CHECK)
        assert browser.console_errors() == []
        assert check_layout(dom) == []
        assert dom["images"] > 0 and dom["imagesRendered"] == dom["images"]
        assert len(dom["captions"]) == dom["images"] and all(c.strip() for c in dom["captions"])
        from focalnav.experiments.runner import META_PROFILE
        from focalnav.experiments.store import STORE_NAME, ResultStore

        with ResultStore.open(run / STORE_NAME, readonly=True) as store:
            quick = store.meta().get(META_PROFILE) == "quick"
        assert dom["paperRows"] > 0
        if quick:  # quick rows are smoke tests, never judged against the paper
            assert set(dom["verdicts"]) == {"smoke"}
        (run / "report-1400x900.png").write_bytes(browser.screenshot())
