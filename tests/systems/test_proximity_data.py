"""The proximity data set: scripted driver, trial logging, mirroring, resumable collection."""

from __future__ import annotations

import json

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.systems import proximity_data as pdm
from focalnav.systems.proximity import mirror
from focalnav.systems.proximity_data import (
    DatasetSpec,
    HumanDriver,
    collect_dataset,
    collect_trial,
    load_dataset,
    load_trial,
    mirror_trial,
    save_trial,
    trial_plan,
)
from focalnav.world.scenarios import get_scenario
from focalnav.world.sim import simulate
from focalnav.world.vehicles import VehicleState, make_vehicle

ROOM_A = "proximity-train-room-a-v1"
ROOM_B = "proximity-train-room-b-v1"


@pytest.fixture(scope="module")
def trial() -> pdm.ProximityTrial:
    return collect_trial(ROOM_A, seed=3, duration_s=1.0)


def test_trial_shapes_and_dtypes(trial: pdm.ProximityTrial) -> None:
    n = round(1.0 * 50) + 1
    assert len(trial) == n and not trial.collided
    assert trial.features.shape == (n, 40) and trial.features.dtype == np.float32
    assert trial.ir.shape == (n, 3) and trial.ir.dtype == np.float64
    assert trial.ir_true.shape == (n, 3)
    assert trial.pose.shape == (n, 3) and trial.speed.shape == (n,)
    assert trial.collisions.shape == (n,) and trial.collisions.dtype == np.bool_
    assert np.all((trial.ir >= 0.1) & (trial.ir <= 0.8))
    assert np.isfinite(trial.features).all()
    assert not trial.features.flags.writeable


def test_ir_features_and_truth_share_timestamps(trial: pdm.ProximityTrial) -> None:
    # one row per loop step at 50 Hz, IR read and camera rendered at the same step's state
    np.testing.assert_allclose(np.diff(trial.timestamps), 1 / 50, atol=1e-9)
    assert trial.timestamps[0] == 0.0
    # the camera started at the first step: the pipeline's first frame has no parallax
    assert np.all(trial.features[0, :10] == 0)
    assert trial.features[1:, :10].sum() > 0  # moving afterwards
    # the pose row k is the state the sensors saw: the car starts at the scenario start
    assert tuple(trial.pose[0, :2]) == get_scenario(ROOM_A).start[:2]
    assert trial.pose[0, 2] == pytest.approx(trial.info["start_yaw"])


def test_ir_columns_are_left_centre_right(trial: pdm.ProximityTrial) -> None:
    sc = get_scenario(ROOM_A)
    mounts = {m.name: m for m in sc.sensors}
    yaws = []
    for name in pdm.IR_NAMES:
        r = mounts[name].sensor2body.rotation
        yaws.append(np.rad2deg(np.arctan2(r[1, 0], r[0, 0])))
    np.testing.assert_allclose(yaws, [30.0, 0.0, -30.0], atol=1e-9)
    # the columns hold each sensor's reading: recompute the true distances at the logged poses
    from focalnav.world.sensors import make_sensor

    scene = sc.scene(trial.seed)
    for col, name in enumerate(pdm.IR_NAMES):
        sensor = make_sensor("ir", sensor2body=mounts[name].sensor2body)
        for k in (0, len(trial) - 1):
            x, y, yaw = trial.pose[k]
            st = VehicleState(position=(x, y, 0.0), yaw=yaw)
            got = sensor.read(scene, st, np.random.default_rng(0)).true_distance_m
            assert got == pytest.approx(trial.ir_true[k, col], abs=1e-9)


def test_same_seed_same_trial(trial: pdm.ProximityTrial) -> None:
    again = collect_trial(ROOM_A, seed=3, duration_s=1.0)
    assert again.equals(trial)
    other = collect_trial(ROOM_A, seed=4, duration_s=0.3)
    assert not np.array_equal(other.pose[:5], trial.pose[:5])


def test_mirror_involution_and_swap(trial: pdm.ProximityTrial) -> None:
    m = mirror_trial(trial)
    assert m.mirrored and not trial.mirrored
    np.testing.assert_array_equal(m.features, mirror(trial.features))
    np.testing.assert_array_equal(m.ir[:, 0], trial.ir[:, 2])
    np.testing.assert_array_equal(m.ir[:, 2], trial.ir[:, 0])
    np.testing.assert_array_equal(m.ir[:, 1], trial.ir[:, 1])
    np.testing.assert_array_equal(m.pose[:, 1], -trial.pose[:, 1])
    np.testing.assert_array_equal(m.pose[:, 2], -trial.pose[:, 2])
    np.testing.assert_array_equal(m.pose[:, 0], trial.pose[:, 0])
    assert mirror_trial(m).equals(trial)


def test_save_load_roundtrip(trial: pdm.ProximityTrial, tmp_path) -> None:
    path = save_trial(tmp_path / "t.npz", trial)
    assert load_trial(path).equals(trial)
    assert [p.name for p in tmp_path.iterdir()] == ["t.npz"]  # no temp files left
    with np.load(path, allow_pickle=False) as npz:
        assert "features" in npz.files


def test_corrupt_trial_file_names_it(tmp_path) -> None:
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip file")
    with pytest.raises(InputError, match=r"bad\.npz"):
        load_trial(bad)
    with pytest.raises(InputError, match="not found"):
        load_trial(tmp_path / "missing.npz")


@pytest.mark.parametrize("scenario", [ROOM_A, ROOM_B])
def test_driver_avoids_collisions(scenario: str) -> None:
    # the driver alone (no rendering): seeded 20 s runs from random headings
    sc = get_scenario(scenario)
    collisions, yaw_spread = 0, []
    for seed in range(3):
        scene = sc.scene(seed)
        vehicle = make_vehicle(sc.vehicle)
        yaw = float(np.random.default_rng(seed).uniform(-np.pi, np.pi))
        driver = HumanDriver(scene, seed=seed, params=vehicle.params)
        ep = simulate(scene, vehicle, VehicleState(position=sc.start[:3], yaw=yaw), driver,
                      rate_hz=50, duration_s=20.0, seed=seed)
        collisions += bool(ep.metadata["collided"])
        speed = ep.truth["speed"][50:]
        assert 0.7 < speed.mean() < 1.9
        assert len(driver.goals) >= 3  # replanned as goals were reached
        yaw_spread.append(np.ptp(np.unwrap(ep.truth["rpy"][:, 2])))
    assert collisions == 0
    assert min(yaw_spread) > np.pi  # it turns around the room, not along one route


def test_driver_reaction_delay() -> None:
    # a wall appears only to a driver with no delay within the first steps
    sc = get_scenario(ROOM_A)
    scene = sc.scene(0)
    st = VehicleState(position=(2.4, 0.0, 0.0), yaw=0.0)  # 0.5 m from the +x wall, facing it
    quick = HumanDriver(scene, seed=0, config=pdm.DriverConfig(reaction_s=0.0))
    slow = HumanDriver(scene, seed=0, config=pdm.DriverConfig(reaction_s=0.25))
    far = VehicleState(position=(-1.0, 0.0, 0.0), yaw=np.pi)
    for drv in (quick, slow):
        drv(0.0, far, {})  # first look: open space behind
    cq = quick(0.02, st, {})
    cs = slow(0.02, st, {})
    assert cq.speed < 0 or abs(cq.steer) > abs(cs.steer) or cq.speed < cs.speed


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
    from focalnav.systems.proximity_data import DriverConfig, load_dataset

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
