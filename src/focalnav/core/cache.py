"""An opt-in on-disk cache for expensive, deterministic intermediate products.

Experiments that collect data sets or train networks can keep them between runs (and between
the processes of one run), so that an interrupted study resumes without recollecting or
retraining what it already has. The cache is off unless the environment variable
``FOCALNAV_CACHE_DIR`` names a folder (``focalnav reproduce --cache DIR`` sets it). An entry
lives in ``<root>/<kind>/<digest>/`` where the digest is a SHA-256 of the canonical JSON of
everything that determines the product (its key), including a version string that the
producing code bumps when its output changes; so a changed spec never reads a stale entry.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from focalnav.core.errors import InputError
from focalnav.core.imageio import write_text_atomic

#: Environment variable naming the cache folder; unset or empty means no cache.
CACHE_ENV = "FOCALNAV_CACHE_DIR"
_KIND = re.compile(r"^[a-z0-9][a-z0-9-]*$")


def cache_root() -> Path | None:
    """The cache folder from ``FOCALNAV_CACHE_DIR``, or None when caching is off."""
    value = os.environ.get(CACHE_ENV, "").strip()
    return Path(value) if value else None


def cache_key_digest(key: Mapping[str, Any]) -> str:
    """First 20 hex digits of the SHA-256 of ``key`` as canonical JSON (sorted keys)."""
    try:
        text = json.dumps(dict(key), sort_keys=True, allow_nan=False, separators=(",", ":"))
    except (TypeError, ValueError) as exc:
        raise InputError(f"cache key is not JSON-serialisable: {exc}") from None
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def cache_entry(kind: str, key: Mapping[str, Any]) -> Path | None:
    """The folder of the cache entry for ``key`` (created), or None when caching is off.

    Parameters
    ----------
    kind : str
        Lower-case words joined by '-', e.g. ``"proximity-dataset"``.
    key : mapping
        JSON-serialisable description of everything the product depends on.
    """
    if not isinstance(kind, str) or not _KIND.match(kind):
        raise InputError(f"cache kind must be lower-case words joined by '-', got {kind!r}")
    root = cache_root()
    if root is None:
        return None
    entry = root / kind / cache_key_digest(key)
    entry.mkdir(parents=True, exist_ok=True)
    key_file = entry / "key.json"
    if not key_file.exists():  # atomic: workers may create one entry at once
        write_text_atomic(key_file, json.dumps(dict(key), sort_keys=True, indent=1))
    return entry


__all__ = ["CACHE_ENV", "cache_entry", "cache_key_digest", "cache_root"]
