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
