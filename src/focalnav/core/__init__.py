"""Core: errors, configuration, seeding and small numeric helpers (numpy/scipy only)."""

from focalnav.core.errors import ConfigError, FocalnavError, InputError
from focalnav.core.rng import as_generator

__all__ = ["ConfigError", "FocalnavError", "InputError", "as_generator"]
