"""camera_irradiance (the proximity loops' renderer entry, issue 20) equals render_views'
irradiance bit for bit; it only skips the colour image."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.systems.proximity.trial import camera_irradiance
from focalnav.world.preview import render_views
from focalnav.world.scenarios import get_scenario
from focalnav.world.vehicles import VehicleState


@pytest.mark.parametrize("scenario_id", ["proximity-test-room-v1", "proximity-test-room-v2", "proximity-train-room-a-v1",
                                         "proximity-free-roam-v1"])
def test_camera_irradiance_equals_render_views(scenario_id: str) -> None:
    sc = get_scenario(scenario_id)
    cam = next(m for m in sc.cameras if m.name == "ppa")
    rng = np.random.default_rng(3)
    x, y, z, yaw = sc.start
    for k in range(3):
        st = VehicleState(position=(x + rng.uniform(-0.3, 0.3), y + rng.uniform(-0.3, 0.3), z),
                          yaw=float(yaw + rng.uniform(-1.0, 1.0)))
        t = 0.7 * k
        ours = camera_irradiance(sc, cam, st.body2world, t, seed=k)
        ref = render_views(sc, cam, st.body2world, t, seed=k)[cam.name].irradiance
        assert ours.dtype == ref.dtype and ours.shape == ref.shape
        assert np.array_equal(ours.view(np.uint32), ref.view(np.uint32))
        assert ref.std() > 0  # a real image, not an empty frame
