"""Optional dependencies of the reader layer, imported only when a reader needs them."""

from __future__ import annotations

from types import ModuleType

from focalnav.core.errors import InputError

EXTRA_HINT = 'pip install "focalnav[io]"'


def require(module: str, what: str) -> ModuleType:
    """Import ``module`` or raise InputError saying ``what`` needs it and which extra has it."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise InputError(f"{what} needs the optional package {module.split('.')[0]!r}"
                         f" ({EXTRA_HINT})") from None
