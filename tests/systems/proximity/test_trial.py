"""One logged trial of the proximity data set: shapes, timestamps, IR columns, mirroring, files."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.systems.proximity.features import mirror
from focalnav.systems.proximity.trial import (
    IR_NAMES,
    ProximityTrial,
    collect_trial,
    load_trial,
    mirror_trial,
    save_trial,
)
from focalnav.world.scenarios import get_scenario
from focalnav.world.vehicles import VehicleState

ROOM_A = "proximity-train-room-a-v1"


@pytest.fixture(scope="module")
def trial() -> ProximityTrial:
    return collect_trial(ROOM_A, seed=3, duration_s=1.0)


def test_trial_shapes_and_dtypes(trial: ProximityTrial) -> None:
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


def test_ir_features_and_truth_share_timestamps(trial: ProximityTrial) -> None:
    # one row per loop step at 50 Hz, IR read and camera rendered at the same step's state
    np.testing.assert_allclose(np.diff(trial.timestamps), 1 / 50, atol=1e-9)
    assert trial.timestamps[0] == 0.0
    # the camera started at the first step: the pipeline's first frame has no parallax
    assert np.all(trial.features[0, :10] == 0)
    assert trial.features[1:, :10].sum() > 0  # moving afterwards
    # the pose row k is the state the sensors saw: the car starts at the scenario start
    assert tuple(trial.pose[0, :2]) == get_scenario(ROOM_A).start[:2]
    assert trial.pose[0, 2] == pytest.approx(trial.info["start_yaw"])


def test_ir_columns_are_left_centre_right(trial: ProximityTrial) -> None:
    sc = get_scenario(ROOM_A)
    mounts = {m.name: m for m in sc.sensors}
    yaws = []
    for name in IR_NAMES:
        r = mounts[name].sensor2body.rotation
        yaws.append(np.rad2deg(np.arctan2(r[1, 0], r[0, 0])))
    np.testing.assert_allclose(yaws, [30.0, 0.0, -30.0], atol=1e-9)
    # the columns hold each sensor's reading: recompute the true distances at the logged poses
    from focalnav.world.sensors import make_sensor

    scene = sc.scene(trial.seed)
    for col, name in enumerate(IR_NAMES):
        sensor = make_sensor("ir", sensor2body=mounts[name].sensor2body)
        for k in (0, len(trial) - 1):
            x, y, yaw = trial.pose[k]
            st = VehicleState(position=(x, y, 0.0), yaw=yaw)
            got = sensor.read(scene, st, np.random.default_rng(0)).true_distance_m
            assert got == pytest.approx(trial.ir_true[k, col], abs=1e-9)


def test_same_seed_same_trial(trial: ProximityTrial) -> None:
    again = collect_trial(ROOM_A, seed=3, duration_s=1.0)
    assert again.equals(trial)
    other = collect_trial(ROOM_A, seed=4, duration_s=0.3)
    assert not np.array_equal(other.pose[:5], trial.pose[:5])


def test_mirror_involution_and_swap(trial: ProximityTrial) -> None:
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


def test_save_load_roundtrip(trial: ProximityTrial, tmp_path) -> None:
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
