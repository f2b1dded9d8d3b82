from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from focalnav.core import config as cfg
from focalnav.core.errors import ConfigError, InputError
from focalnav.core.rng import as_generator
from focalnav.ppa.kernels import EdgesConfig
from focalnav.ppa.noise import ErrorModel


@dataclass(frozen=True)
class Inner:
    gain: float = cfg.param(1.0, "a gain", gt=0)


@dataclass(frozen=True)
class Outer:
    name: str = cfg.param("x", "a name", choices=("x", "y"))
    count: int = cfg.param(3, "a count", ge=0, le=10)
    ratio: float = cfg.param(0.5, "a ratio", ge=0, lt=1)
    flag: bool = cfg.param(False, "a flag")
    shape: tuple[int, int] = cfg.param((2, 5), "a grid")
    inner: Inner = Inner()


def test_from_mapping_coerces_strings_like_the_cli() -> None:
    out = cfg.from_mapping(Outer, {"count": "7", "ratio": "0.25", "flag": "true", "name": "y",
                                   "shape": [3, 4], "inner": {"gain": 2}})
    assert out == Outer(name="y", count=7, ratio=0.25, flag=True, shape=(3, 4), inner=Inner(2.0))


@pytest.mark.parametrize(("data", "match"), [
    ({"cuont": 1}, "unknown config key cuont"),
    ({"count": 11}, "count: 11 must be <= 10"),
    ({"count": -1}, "count: -1 must be >= 0"),
    ({"count": 1.5}, "count: expected an integer"),
    ({"count": True}, "count: expected an integer"),
    ({"ratio": float("nan")}, "ratio: NaN is not allowed"),
    ({"ratio": "abc"}, "ratio: expected a number"),
    ({"ratio": 1.0}, "ratio: 1.0 must be < 1"),
    ({"flag": "maybe"}, "flag: expected true or false"),
    ({"name": "z"}, "name: 'z' is not one of"),
    ({"shape": [1]}, "shape: expected 2 values"),
    ({"inner": {"gain": 0}}, r"inner.gain: 0.0 must be > 0"),
    ({"inner": {"gian": 1}}, "unknown config key inner.gian"),
])
def test_bad_values_name_the_field(data: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        cfg.from_mapping(Outer, data)


def test_toml_and_json_round_trip(tmp_path: Path) -> None:
    original = Outer(name="y", count=9, ratio=0.125, flag=True, shape=(1, 2), inner=Inner(3.5))
    text = cfg.dumps_toml(original)
    assert cfg.loads_toml(Outer, text) == original
    (tmp_path / "c.toml").write_text(text)
    (tmp_path / "c.json").write_text(json.dumps(cfg.to_mapping(original)))
    assert cfg.load(Outer, tmp_path / "c.toml") == original
    assert cfg.load(Outer, tmp_path / "c.json") == original
    for config in (EdgesConfig(threshold=33), ErrorModel(level=2, fpn_sigma=0.1)):
        assert cfg.loads_toml(type(config), cfg.dumps_toml(config)) == config


def test_bad_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="config file not found"):
        cfg.load(Outer, tmp_path / "missing.toml")
    (tmp_path / "bad.toml").write_text("count = = 3")
    with pytest.raises(ConfigError, match="invalid TOML"):
        cfg.load(Outer, tmp_path / "bad.toml")
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(ConfigError, match="invalid JSON"):
        cfg.load(Outer, tmp_path / "bad.json")


def test_replace_and_describe() -> None:
    assert cfg.replace(Outer(), count=4).count == 4
    with pytest.raises(ConfigError, match="must be <= 10"):
        cfg.replace(Outer(), count=40)
    assert ("count", 3, "a count") in cfg.describe(Outer)
    with pytest.raises(TypeError, match="mutable defaults"):
        cfg.param([1, 2])


def test_as_generator_is_explicit_and_reproducible() -> None:
    assert as_generator(5).random() == as_generator(5).random()
    assert as_generator(None).random() == as_generator(0).random()
    gen = np.random.default_rng(1)
    assert as_generator(gen) is gen
    with pytest.raises(InputError, match="non-negative"):
        as_generator(-3)
    with pytest.raises(InputError, match="rng must be"):
        as_generator(1.5)  # type: ignore[arg-type]
