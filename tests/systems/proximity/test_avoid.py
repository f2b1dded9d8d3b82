"""Closed-loop avoidance: an oracle trial and a tiny-network trial end to end."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.systems.proximity.avoid import (
    ZONE_X,
    run_avoidance_trial,
    start_pose,
    train_avoidance_nets,
)
from focalnav.systems.proximity.data import DatasetSpec, collect_dataset


def _check_shapes(a) -> None:
    T = len(a.timestamps)
    assert a.trajectory.shape == (T, 3) and a.readings.shape == (T, 3)
    assert np.all(np.isfinite(a.trajectory))
    if a.collided:
        assert a.collision_object > 0
    else:
        assert a.collision_object == 0


def test_oracle_trial_deterministic() -> None:
    a = run_avoidance_trial("rover", "oracle", seed=1, duration_s=2.0)
    b = run_avoidance_trial("rover", "oracle", seed=1, duration_s=2.0)
    _check_shapes(a)
    assert np.array_equal(a.trajectory, b.trajectory) and a.collided == b.collided
    assert a.trajectory[0, 0] == pytest.approx(-2.5)
    assert a.start == start_pose(1)
    assert a.mode == "oracle" and a.vehicle == "rover"
    # the rover drives 0.64-0.74 m/s; in 2 s from x = -2.5 it has not reached the zone yet
    assert np.isnan(a.mean_speed) or ZONE_X[0] < a.trajectory[:, 0].max()
    car = run_avoidance_trial("car", "oracle", seed=0, duration_s=2.0)
    _check_shapes(car)
    assert 0.5 < car.max_speed < 2.0


def test_tiny_networks_trial() -> None:
    spec = DatasetSpec(n_trials=1, n_train=1, min_duration_s=1.0, max_duration_s=1.0)
    with tempfile.TemporaryDirectory() as tmp:
        data = collect_dataset(spec, Path(tmp))
    nets = train_avoidance_nets(data, n_hidden=2, epochs=2)
    assert [m.side for m in nets] == ["left", "centre", "right"]
    a = run_avoidance_trial("car", nets, seed=0, duration_s=0.6)
    _check_shapes(a)
    assert a.mode == "networks" and len(a.timestamps) <= 31
    assert np.all(np.isfinite(a.readings))
    with pytest.raises(InputError):
        run_avoidance_trial("car", nets[:2], seed=0)
    with pytest.raises(InputError):
        run_avoidance_trial("boat", "oracle", seed=0)
