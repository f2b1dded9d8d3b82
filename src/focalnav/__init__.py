"""focalnav: lightweight vision-based robot navigation on simulated pixel processor arrays.

Layers (imports go one way, down this list): ``cli``/``report``/``export`` -> ``experiments``/``envs``
-> ``systems`` -> ``learn``/``control`` -> ``ppa``/``world`` -> ``core``; the five systems are
``focalnav.systems.{proximity, laser, odometry, vofail, stereo}`` (docs/architecture.md).
Subpackages are imported on first attribute access (``focalnav.ppa``), so ``import focalnav``
stays cheap.
"""

from __future__ import annotations

import importlib
from types import ModuleType

__version__ = "0.1.0"

#: The subpackages, in layer order (lowest first).
SUBPACKAGES: tuple[str, ...] = (
    "core", "io", "ppa", "world", "learn", "control", "systems", "experiments", "envs", "report",
    "export", "cli",
)

__all__ = ["SUBPACKAGES", "__version__", *SUBPACKAGES]


def __getattr__(name: str) -> ModuleType:
    if name in SUBPACKAGES:
        module = importlib.import_module(f"{__name__}.{name}")
        globals()[name] = module
        return module
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(SUBPACKAGES))
