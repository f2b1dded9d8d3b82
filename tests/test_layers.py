"""Imports go one way, down the layers of DESIGN.md; ppa and world never import each other;
no module reaches itself through a chain of focalnav imports (no import circle)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

#: Layer of each subpackage of focalnav (higher may import lower or equal, never higher).
LAYERS = {"core": 0, "io": 1, "ppa": 1, "world": 1, "learn": 2, "control": 2, "systems": 3,
          "experiments": 4, "envs": 4, "report": 5, "export": 5, "cli": 5}
TOP = 6  # focalnav/__init__.py and focalnav/__main__.py may import anything (e.g. cli)
FORBIDDEN = {("ppa", "world"), ("world", "ppa"), ("io", "ppa"), ("io", "world")}  # io: core only
ROOT_NAMES = {"__version__"}  # attributes of the top-level package any layer may import


def module_name(path: Path, src: Path = SRC) -> tuple[str, bool]:
    """Dotted name of a source file, and whether it is a package ``__init__``."""
    parts = list(path.relative_to(src).with_suffix("").parts)
    is_package = parts[-1] == "__init__"
    if is_package:
        parts = parts[:-1]
    return ".".join(parts), is_package


def all_modules(src: Path = SRC) -> dict[str, Path]:
    return {module_name(p, src)[0]: p for p in sorted((src / "focalnav").rglob("*.py"))}


def imported_modules(source: str, module: str, is_package: bool,
                     known: set[str]) -> list[tuple[int, str]]:
    """(line, target) of every focalnav import in ``source`` (any depth, relative ones resolved).

    ``from X import a`` counts as importing ``X.a`` when that is a module in ``known`` and as
    ``X`` otherwise; ``importlib.import_module("...")`` and ``__import__("...")`` with a literal
    name count too.
    """
    package = module if is_package else module.rpartition(".")[0]
    found: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.extend((node.lineno, a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                if node.level - 1 > len(base) - 1:
                    raise ValueError(f"{module}:{node.lineno}: relative import beyond the top")
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                found.append((node.lineno, sub if sub in known else target))
        elif (isinstance(node, ast.Call) and node.args
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)
              and ((isinstance(node.func, ast.Attribute) and node.func.attr == "import_module")
                   or (isinstance(node.func, ast.Name)
                       and node.func.id in ("import_module", "__import__")))):
            found.append((node.lineno, node.args[0].value))
    return [(line, t) for line, t in found if t == "focalnav" or t.startswith("focalnav.")]


def _layer(module: str) -> tuple[str, int]:
    parts = module.split(".")
    if len(parts) == 1 or parts[1] in ("__main__",):
        return "", TOP
    if parts[1] not in LAYERS:
        raise KeyError(f"{module}: subpackage {parts[1]!r} has no layer; add it to LAYERS")
    return parts[1], LAYERS[parts[1]]


def violations(source: str, module: str, is_package: bool, known: set[str]) -> list[str]:
    """Messages for every import in ``source`` that goes up a layer or across ppa/world."""
    src_pkg, src_layer = _layer(module)
    out = []
    for line, target in imported_modules(source, module, is_package, known):
        if target == "focalnav":
            continue  # `import focalnav` / `from focalnav import __version__`
        dst_pkg, dst_layer = _layer(target)
        if dst_layer == TOP and src_layer != TOP:
            out.append(f"{module}:{line} imports the top-level {target}")
        elif dst_layer > src_layer:
            out.append(f"{module}:{line} ({src_pkg}, layer {src_layer}) imports {target}"
                       f" ({dst_pkg}, layer {dst_layer}): imports must go down the layers")
        elif (src_pkg, dst_pkg) in FORBIDDEN:
            out.append(f"{module}:{line} ({src_pkg}) imports {target}: {src_pkg} and {dst_pkg}"
                       " must not know each other")
    return out


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the focalnav modules it imports (lazy and TYPE_CHECKING imports included).

    A target that is not a module itself (``from focalnav.x import SomeClass``) counts as its
    nearest enclosing module.
    """
    known = set(modules)
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        _, is_package = module_name(path)
        targets = set()
        for _, target in imported_modules(path.read_text(encoding="utf-8"), name, is_package,
                                          known):
            while target not in known and "." in target:
                target = target.rpartition(".")[0]
            if target in known and target != name:
                targets.add(target)
        graph[name] = targets
    return graph


def import_circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles: list[list[str]] = []
    counter = 0

    def visit(node: str) -> None:
        nonlocal counter
        index[node] = low[node] = counter
        counter += 1
        stack.append(node)
        on_stack.add(node)
        for nxt in sorted(graph.get(node, ())):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return circles


def test_no_import_circles() -> None:
    circles = import_circles(import_graph(all_modules()))
    assert not circles, "import circles:\n" + "\n".join(" <-> ".join(c) for c in circles)


def test_circle_finder_finds_a_circle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert import_circles(graph) == [["a", "b", "c"]]
    assert import_circles({"a": {"b"}, "b": set()}) == []


def test_every_subpackage_has_a_layer() -> None:
    subpackages = {p.name for p in (SRC / "focalnav").iterdir()
                   if p.is_dir() and not p.name.startswith(("_", "."))}
    assert subpackages - {"data"} <= set(LAYERS), subpackages - set(LAYERS)


def test_imports_follow_the_layers() -> None:
    modules = all_modules()
    assert "focalnav.core.errors" in modules and len(modules) > 10
    known = set(modules)
    problems: list[str] = []
    for name, path in modules.items():
        _, is_package = module_name(path)
        problems += violations(path.read_text(encoding="utf-8"), name, is_package, known)
    assert not problems, "\n".join(problems)


KNOWN = {"focalnav", "focalnav.core", "focalnav.core.errors", "focalnav.ppa", "focalnav.ppa.chip",
         "focalnav.world", "focalnav.world.scene", "focalnav.cli", "focalnav.cli.main",
         "focalnav.experiments", "focalnav.experiments.runner", "focalnav.report",
         "focalnav.report.html"}


@pytest.mark.parametrize(("module", "is_package", "source"), [
    ("focalnav.core.util", False, "from focalnav.cli.main import main\n"),
    ("focalnav.core.util", False, "import focalnav.ppa.chip\n"),
    ("focalnav.ppa.chip", False, "def f():\n    from focalnav.world import scene\n"),
    ("focalnav.world.scene", False, "from ..ppa import chip\n"),
    ("focalnav.ppa", True, "from ..experiments import runner\n"),
    ("focalnav.ppa.chip", False, "import importlib\nimportlib.import_module('focalnav.world.scene')\n"),
    ("focalnav.experiments.runner", False, "from focalnav.report.html import write_report\n"),
    ("focalnav.experiments.runner", False, "from focalnav import cli\n"),
    ("focalnav.core.errors", False, "from focalnav.__main__ import main\n"),
])
def test_checker_catches_violations(module: str, is_package: bool, source: str) -> None:
    assert len(violations(source, module, is_package, KNOWN)) == 1


@pytest.mark.parametrize(("module", "is_package", "source"), [
    ("focalnav.ppa.chip", False, "from . import kernels\nfrom .chip import Chip\n"),
    ("focalnav.ppa", True, "from .chip import Chip\nfrom ..core import errors\n"),
    ("focalnav.cli.main", False, "from focalnav.experiments.runner import reproduce\n"
                                 "from focalnav.report import html\nimport numpy\n"),
    ("focalnav.report.html", False, "from ..experiments import runner\n"),
    ("focalnav.experiments.runner", False, "from focalnav import __version__\n"),
    ("focalnav", True, "from focalnav.cli.main import main\n"),
    ("focalnav.__main__", False, "from .cli.main import main\n"),
])
def test_checker_allows_downward_imports(module: str, is_package: bool, source: str) -> None:
    assert violations(source, module, is_package, KNOWN) == []


def test_relative_imports_are_resolved() -> None:
    found = imported_modules("from .. import ppa\nfrom ..core.errors import X\nfrom . import html\n",
                             "focalnav.report.html", False, KNOWN)
    assert found == [(1, "focalnav.ppa"), (2, "focalnav.core.errors"), (3, "focalnav.report.html")]
