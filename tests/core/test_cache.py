"""The opt-in on-disk cache: off by default, one folder per key, keys recorded."""

from __future__ import annotations

import json

import pytest

from focalnav.core.cache import CACHE_ENV, cache_entry, cache_key_digest, cache_root
from focalnav.core.errors import InputError


def test_off_without_the_variable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(CACHE_ENV, raising=False)
    assert cache_root() is None
    assert cache_entry("proximity-net", {"a": 1}) is None
    monkeypatch.setenv(CACHE_ENV, "  ")
    assert cache_root() is None


def test_entry_per_key(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    a = cache_entry("proximity-net", {"n": 12, "mask": "1111"})
    b = cache_entry("proximity-net", {"mask": "1111", "n": 12})  # key order does not matter
    c = cache_entry("proximity-net", {"n": 4, "mask": "1111"})
    assert a == b != c
    assert a.parent == tmp_path / "proximity-net" and a.is_dir()
    assert json.loads((a / "key.json").read_text()) == {"mask": "1111", "n": 12}
    assert len(cache_key_digest({"x": 1})) == 20
    assert cache_key_digest({"x": 1}) != cache_key_digest({"x": 2})


def test_bad_kind_and_key(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    with pytest.raises(InputError, match="kind"):
        cache_entry("../up", {})
    with pytest.raises(InputError, match="JSON"):
        cache_entry("ok", {"x": object()})
    with pytest.raises(InputError, match="JSON"):
        cache_key_digest({"x": float("nan")})
