"""The proximity data set: trial plan, resumable collection, spec validation."""

from __future__ import annotations

import json

import pytest

from focalnav.core.errors import InputError
from focalnav.systems.proximity import data as pdm
from focalnav.systems.proximity.data import (
    DatasetSpec,
    collect_dataset,
    load_dataset,
    trial_plan,
)
from focalnav.systems.proximity.trial import collect_trial, mirror_trial, save_trial

ROOM_A = "proximity-train-room-a-v1"
ROOM_B = "proximity-train-room-b-v1"


def test_trial_plan_split_and_durations() -> None:
    spec = DatasetSpec()
    plans = trial_plan(spec)
    assert len(plans) == 50
    assert sum(p.split == "train" for p in plans) == 25
    assert all(10.0 <= p.duration_s <= 50.0 for p in plans)
    for split in ("train", "test"):
        assert {p.scenario_id for p in plans if p.split == split} == {ROOM_A, ROOM_B}
    assert len({p.seed for p in plans}) == 50
    assert trial_plan(spec) == plans


SMALL = DatasetSpec(n_trials=3, n_train=2, min_duration_s=0.3, max_duration_s=0.5, seed=1)


def test_collect_resume_and_load(tmp_path, monkeypatch) -> None:
    out = tmp_path / "ds"
    log: list[tuple[int, str]] = []
    ds = collect_dataset(SMALL, out, progress=lambda i, n, plan, status: log.append((i, status)))
    assert log == [(0, "collected"), (1, "collected"), (2, "collected")]
    assert len(ds.train) == 2 and len(ds.test) == 1
    manifest = json.loads((out / "manifest.json").read_text())
    assert [t["file"] for t in manifest["trials"]] == ["trial-000.npz", "trial-001.npz", "trial-002.npz"]
    # delete one: only that one is recollected
    (out / "trial-001.npz").unlink()
    calls: list[int] = []
    real = pdm.collect_trial

    def counting(*args, **kwargs):
        calls.append(kwargs["seed"])
        return real(*args, **kwargs)

    monkeypatch.setattr(pdm, "collect_trial", counting)
    log.clear()
    ds2 = collect_dataset(SMALL, out, progress=lambda i, n, plan, status: log.append((i, status)))
    assert log == [(0, "loaded"), (1, "collected"), (2, "loaded")]
    assert calls == [trial_plan(SMALL)[1].seed]
    assert all(a.equals(b) for a, b in zip(ds.trials, ds2.trials, strict=True))
    loaded = load_dataset(out)
    assert loaded.spec == SMALL
    assert all(a.equals(b) for a, b in zip(ds.trials, loaded.trials, strict=True))
    aug = loaded.augmented()
    assert len(aug) == 2 * len(loaded) and len(aug.train) == 4 and len(aug.test) == 2
    assert aug.train[2].mirrored and aug.train[2].equals(mirror_trial(loaded.train[0]))


def test_dataset_corrupt_and_foreign(tmp_path) -> None:
    out = tmp_path / "ds"
    collect_dataset(SMALL, out)
    (out / "trial-002.npz").write_bytes(b"garbage")
    with pytest.raises(InputError, match=r"trial-002\.npz"):
        collect_dataset(SMALL, out)
    with pytest.raises(InputError, match=r"trial-002\.npz"):
        load_dataset(out)
    (out / "trial-002.npz").unlink()
    with pytest.raises(InputError, match=r"incomplete.*trial-002\.npz"):
        load_dataset(out)
    other = DatasetSpec(n_trials=3, n_train=2, min_duration_s=0.3, max_duration_s=0.5, seed=2)
    with pytest.raises(InputError, match="another spec"):
        collect_dataset(other, out)
    # a trial file of another plan at the right name is refused, not silently used
    save_trial(out / "trial-002.npz", collect_trial(ROOM_A, seed=0, duration_s=0.1))
    with pytest.raises(InputError, match="does not match"):
        collect_dataset(SMALL, out)


def test_spec_validation() -> None:
    with pytest.raises(InputError):
        DatasetSpec(n_trials=2, n_train=3)
    with pytest.raises(InputError):
        DatasetSpec(min_duration_s=5, max_duration_s=1)
    with pytest.raises(Exception, match="unknown"):
        DatasetSpec(scenarios=("no-such-room-v1",))
    with pytest.raises(InputError):
        collect_trial("proximity-free-roam-v1", seed=0, duration_s=0.1)


def test_spec_with_a_driver_config(tmp_path) -> None:
    from focalnav.systems.proximity.data import load_dataset
    from focalnav.systems.proximity.driver import DriverConfig

    slow = DriverConfig(max_speed=1.0, near_goal_m=(0.35, 0.45))
    spec = DatasetSpec(n_trials=1, n_train=1, min_duration_s=0.6, max_duration_s=0.6, driver=slow)
    assert DatasetSpec.from_json(spec.to_json()) == spec
    assert "driver" not in DatasetSpec().to_json()  # default: the same JSON (and cache key) as before
    ds = collect_dataset(spec, tmp_path / "slow")
    default = collect_dataset(DatasetSpec(n_trials=1, n_train=1, min_duration_s=0.6, max_duration_s=0.6),
                              tmp_path / "default")
    assert ds.train[0].speed.max() <= 1.0 + 1e-9 < default.train[0].speed.max()
    assert load_dataset(tmp_path / "slow").spec == spec
    with pytest.raises(InputError, match="DriverConfig"):
        DatasetSpec(driver={"max_speed": 1.0})
    with pytest.raises(InputError, match="invalid spec"):
        DatasetSpec.from_json({"scenarios": ["proximity-train-room-a-v1"], "driver": {"bogus": 1}})


def test_spec_names_its_feature_setup() -> None:
    """The default set-up keeps the JSON (and cache keys) of before; v2 round-trips; an
    unknown set-up is refused by name."""
    assert "features" not in DatasetSpec().to_json()
    spec = DatasetSpec(features="v2", error=1)
    assert spec.to_json()["features"] == "v2"
    assert DatasetSpec.from_json(spec.to_json()) == spec
    with pytest.raises(InputError, match="v7"):
        DatasetSpec(features="v7")


def test_test_room_v2_has_its_own_textures() -> None:
    from focalnav.world.scenarios import get_scenario
    from focalnav.world.scene import GroundPlane

    def surfaces(scenario_id: str) -> set[str]:
        scene = get_scenario(scenario_id).scene(0)
        return {p.material.texture for p in scene.primitives
                if isinstance(p, GroundPlane) or 10 <= p.object_id < 20}  # floor and walls

    training = surfaces("proximity-train-room-a-v1") | surfaces("proximity-train-room-b-v1")
    assert surfaces("proximity-test-room-v2").isdisjoint(training)
    assert not surfaces("proximity-test-room-v1").isdisjoint(training)  # v1 reused room B's stripes and gravel
