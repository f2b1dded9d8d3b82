"""stereo-road-v2 (world/road.py): seeded, varied obstacle events on v1's road."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.systems.stereo.sim import road_sequence
from focalnav.world.road import KINDS, LAST_OBSTACLE_S, RoadObstacle, road_obstacles, road_scene


def test_obstacles_are_seeded_varied_and_end_in_time() -> None:
    a, b = road_obstacles(100), road_obstacles(100)
    assert a == b and road_obstacles(101) != a
    seen = set()
    heights = []
    for seed in range(40):
        obs = road_obstacles(seed)
        assert len(obs) == 6 and len({o.object_id for o in obs}) == 6
        for o in obs:
            assert isinstance(o, RoadObstacle) and o.kind in KINDS
            assert 0.0 <= o.t_on < o.t_off <= LAST_OBSTACLE_S
            assert o.object_id >= 10  # counts as an obstacle in the truth masks
            assert o.at(o.t_on - 0.01) is None and o.at(o.t_off + 0.01) is None and o.at(o.t_on) is not None
            seen.add(o.kind)
            if o.kind == "kerb":
                heights.append(o.size[2])
    assert seen == set(KINDS)
    assert 0.08 <= min(heights) and max(heights) <= 0.2  # low kerbs
    with pytest.raises(InputError):
        road_obstacles(0, events=7)


def test_moving_obstacles_move_and_the_scene_holds_them() -> None:
    obs = road_obstacles(100)
    for o in obs:
        t = 0.5 * (o.t_on + o.t_off)
        dt = min(0.5, o.t_off - t)
        b0, b1 = o.at(t), o.at(t + dt)
        moved = np.hypot(b1.center[0] - b0.center[0], b1.center[1] - b0.center[1])
        assert np.isclose(moved, dt * np.hypot(*o.velocity))
        assert (moved > 0) == (o.kind in ("crossing", "lead-car", "oncoming-car"))
        assert b0.center[2] == pytest.approx(o.size[2] / 2)  # standing on the road
        ids = {getattr(p, "object_id", None) for p in road_scene(100, t).primitives}
        assert o.object_id in ids


def test_v2_frames_show_obstacles_until_they_end_and_v1_is_unchanged() -> None:
    obs = road_obstacles(100)
    times = np.array([o.t0 for o in obs] + [15.6, 17.0])
    seq = road_sequence(times, seed=100, scenario="stereo-road-v2", shadow_truth=False)
    assert np.isnan(seq.shadow_fraction).all()
    assert (seq.obstacle_fraction[:len(obs)].max(axis=1) > 0).sum() >= 4  # most events are in the ROI at t0
    assert (seq.obstacle_fraction[len(obs):] == 0).all()  # after the last window: clear road
    # the dominant obstacle per sub-region: -1 exactly where none is; at its own t0 an event
    # in the ROI is (nearly always) the one covering most of some sub-region
    assert np.array_equal(seq.obstacle_id < 0, seq.obstacle_fraction == 0)
    present = [k for k in range(len(obs)) if seq.obstacle_fraction[k].max() > 0.05]
    assert sum(obs[k].object_id in seq.obstacle_id[k] for k in present) >= len(present) - 1
    assert ((seq.obstacle_id == -1) | (seq.obstacle_id >= 10)).all()
    v1 = road_sequence(np.array([8.4]), seed=3)
    again = road_sequence(np.array([8.4]), seed=3, scenario="stereo-road-v1")
    assert np.array_equal(v1.left, again.left) and np.array_equal(v1.obstacle_fraction, again.obstacle_fraction)
    v2 = road_sequence(np.array([8.4]), seed=3, scenario="stereo-road-v2", truth=False)
    assert not np.array_equal(v1.left, v2.left)  # v1's boxes are not in v2
    with pytest.raises(InputError, match="unknown stereo road scenario"):
        road_sequence(np.array([1.0]), scenario="stereo-road-v9")
