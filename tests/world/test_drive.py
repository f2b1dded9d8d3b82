from __future__ import annotations

import numpy as np
import pytest

from focalnav.world.drive import drive_scenario
from focalnav.world.scenarios import get_scenario, list_scenarios


@pytest.mark.parametrize("scenario_id", [s.id for s in list_scenarios()])
def test_every_scenario_drives_with_its_sensors(scenario_id: str) -> None:
    s = get_scenario(scenario_id)
    ep = drive_scenario(s, duration_s=1.0)
    assert ep.metadata["scenario"] == scenario_id
    assert {k.split(".")[0] for k in ep.readings} == {m.name for m in s.sensors}
    assert ep.timestamps[0] == 0.0 and np.all(np.diff(ep.timestamps) > 0)
    moved = np.linalg.norm(ep.positions_xyz[-1, :2] - ep.positions_xyz[0, :2])
    assert moved > 0.05  # the route controller drives it


def test_same_seed_same_episode_other_seed_other_noise() -> None:
    a = drive_scenario("proximity-train-room-a-v1", duration_s=2.0, seed=4)
    b = drive_scenario("proximity-train-room-a-v1", duration_s=2.0, seed=4)
    c = drive_scenario("proximity-train-room-a-v1", duration_s=2.0, seed=5)
    assert a.equals(b)
    assert not np.array_equal(a.readings["ir-centre.voltage_v"], c.readings["ir-centre.voltage_v"])


def test_multirotor_flies_the_rectangle_legs() -> None:
    ep = drive_scenario("odometry-rectangle-v1", duration_s=25.0)
    assert np.allclose(ep.positions_xyz[:, 2], 5.0, atol=0.05)
    reached = np.flatnonzero(np.linalg.norm(ep.positions_xyz[:, :2] - [50.0, 0.0], axis=1) < 0.5)
    assert reached.size and 16.0 < ep.timestamps[reached[0]] < 25.0  # 50 m at <= 3 m/s


def test_test_room_run_meets_the_container_and_frames_render() -> None:
    ep = drive_scenario("proximity-test-room-v1")
    assert ep.truth["collision.collided"][-1] and ep.truth["collision.object_id"][-1] == 40
    framed = drive_scenario("stereo-road-v1", duration_s=0.4, frames=True)
    assert set(framed.frames) == {"stereo-left", "stereo-right"}
    left = framed.frames["stereo-left"]
    assert left.shape == (len(framed.frame_timestamps), 240, 320) and left.dtype == np.float32
