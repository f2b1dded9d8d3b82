"""Every figure an experiment saves carries a caption (what it shows, how to read it), checked
on the source: each save_png call under src/focalnav/experiments passes a non-empty caption
(a literal or an expression), and every plot_tracks call passes one too."""

from __future__ import annotations

import ast
from pathlib import Path

import focalnav.experiments

EXPERIMENTS = Path(focalnav.experiments.__file__).parent


def _calls(name: str) -> list[tuple[Path, ast.Call]]:
    out = []
    for path in sorted(EXPERIMENTS.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and getattr(node.func, "id", getattr(node.func, "attr", "")) == name:
                out.append((path, node))
    return out


def _caption(call: ast.Call) -> ast.expr | None:
    return next((k.value for k in call.keywords if k.arg == "caption"), None)


def test_every_saved_figure_has_a_caption() -> None:
    calls = [(p, c) for p, c in _calls("save_png") if p.name != "figures.py"]
    assert len(calls) >= 17  # every experiment module's figures (laser, odometry, ppa, proximity, stereo, vofail)
    missing = [f"{p.relative_to(EXPERIMENTS)}:{c.lineno}" for p, c in calls
               if _caption(c) is None or (isinstance(_caption(c), ast.Constant) and not _caption(c).value)]
    assert not missing, f"save_png without a caption: {missing}"
    tracks = _calls("plot_tracks")
    assert tracks and all(_caption(c) is not None for _, c in tracks), "plot_tracks without a caption"


def test_a_title_wider_than_its_axes_is_wrapped_to_fit(tmp_path: Path) -> None:
    """save_png raises fonts to 9 pt, which pushes long titles past the figure's edge and long
    y labels past its top; it wraps each such text at spaces until it fits its axes (measured by
    matplotlib's own layout)."""
    from PIL import Image

    from focalnav.experiments.figures import MIN_FONT_PT, new_figure, save_png

    fig = new_figure(4.0, 5.0)
    long = ("NN remap, match score (focalnav), own T per sub-region; shaded: obstacle on >= 10 % "
            "(truth), seed 0 (axis cut at 0.8; dips to 0.16)")
    top, bottom = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)
    for ax in (top, bottom):
        ax.plot([0, 1], [0, 1])
        ax.set_xlabel("frame")
    top.set_ylabel("R")
    tall = "loss (cross-entropy) / accuracy (fraction) on the validation courses"
    bottom.set_ylabel(tall, fontsize=6)
    top.set_title(long, fontsize=6)
    bottom.set_title("short", fontsize=6)
    path = save_png(fig, tmp_path / "t.png", caption="test")
    assert top.title.get_fontsize() == MIN_FONT_PT
    assert "\n" in top.title.get_text() and top.title.get_text().replace("\n", " ") == long
    assert bottom.title.get_text() == "short" and top.yaxis.label.get_text() == "R"
    assert "\n" in bottom.yaxis.label.get_text() and bottom.yaxis.label.get_text().replace("\n", " ") == tall
    fig.draw_without_rendering()
    for ax in (top, bottom):
        t, y, a = ax.title.get_window_extent(), ax.yaxis.label.get_window_extent(), ax.get_window_extent()
        assert t.width <= a.width and t.x0 >= 0 and t.x1 <= fig.bbox.width, ax.title.get_text()
        assert y.height <= a.height and y.y0 >= 0 and y.y1 <= fig.bbox.height, ax.yaxis.label.get_text()
    with Image.open(path) as im:
        assert im.size == (600, 750)  # 4 x 5 in at 150 dpi
