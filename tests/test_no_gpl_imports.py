"""evo is GPL-3.0: a test-time oracle only. No module of the package may import it."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "focalnav"


def test_package_never_imports_evo() -> None:
    offenders = []
    for path in sorted(SRC.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else [])
            offenders += [f"{path.relative_to(SRC)}:{node.lineno}" for n in names if n.split(".")[0] == "evo"]
    assert not offenders, f"evo imported from the package: {offenders}"
    assert len(list(SRC.rglob("*.py"))) > 50  # the scan saw the package
