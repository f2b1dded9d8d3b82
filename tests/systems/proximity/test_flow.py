"""Optic-flow nearness: de-rotation, translation, and its checks (rendered room frames)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.core.geometry import Pose
from focalnav.systems.proximity.flow import flow_nearness
from focalnav.world.preview import render_views
from focalnav.world.scenarios import get_scenario

SC = get_scenario("proximity-test-room-v1")
CAM = next(m for m in SC.cameras if m.name == "ppa")
DT = 0.02


def _frame(x: float, y: float, yaw: float) -> np.ndarray:
    return render_views(SC, CAM, Pose.from_xyz_rpy(x, y, 0.0, yaw=yaw), 0.0)[CAM.name].irradiance


@pytest.mark.parametrize("yaw_rate", [0.5, -0.5, 1.0])
def test_derotation_removes_pure_yaw(yaw_rate: float) -> None:
    a, b = _frame(-1.5, 0.3, 0.2), _frame(-1.5, 0.3, 0.2 + yaw_rate * DT)
    raw = flow_nearness(a, b, dt=DT, yaw_rate=0.0, fov_deg=CAM.fov_deg)
    fixed = flow_nearness(a, b, dt=DT, yaw_rate=yaw_rate, fov_deg=CAM.fov_deg)
    # uncorrected, a yaw looks like strong flow on one side; de-rotated, little is left
    assert raw.nearness.max() > 1.0
    assert fixed.nearness.max() < 0.35 * raw.nearness.max()


def test_forward_motion_gives_nearness_on_both_sides() -> None:
    yaw = 0.2
    a = _frame(-1.5, 0.3, yaw)
    b = _frame(-1.5 + DT * np.cos(yaw), 0.3 + DT * np.sin(yaw), yaw)  # 1 m/s forward
    n = flow_nearness(a, b, dt=DT, yaw_rate=0.0, fov_deg=CAM.fov_deg).nearness
    # nearness = speed / distance: the walls and the container are 0.5-5 m away
    assert np.all(n[[0, 2]] > 0.15) and np.all(n < 3.0)
    # walking nearer to the right wall (y = -2) than ... makes the nearer side's flow larger
    c = _frame(-1.5, -1.4, 0.0)
    d = _frame(-1.5 + DT, -1.4, 0.0)
    near_right = flow_nearness(c, d, dt=DT, yaw_rate=0.0, fov_deg=CAM.fov_deg).nearness
    assert near_right[2] > near_right[0]


def test_flow_matches_a_known_image_shift() -> None:
    # a texture shifted by 1.5 px right in the 64 x 64 flow image reads as that shift
    rng = np.random.default_rng(0)
    base = cv2.GaussianBlur(rng.uniform(0, 1, (256, 256)).astype(np.float32), (0, 0), 6)
    base = (base - base.min()) / (base.max() - base.min())
    shift = 1.5 * 4  # px at 256, i.e. 1.5 px at 64
    M = np.float32([[1, 0, shift], [0, 1, 0]])
    moved = cv2.warpAffine(base, M, (256, 256), borderMode=cv2.BORDER_REFLECT)
    out = flow_nearness(base, moved, dt=1.0, yaw_rate=0.0, fov_deg=60.0)
    f = 32 / np.tan(np.deg2rad(30))
    centre = out.flow[16:48, 16:48, 0] * f  # back to px per frame
    assert np.median(centre) == pytest.approx(1.5, abs=0.15)


def test_bad_input() -> None:
    a = np.zeros((32, 32))
    with pytest.raises(InputError, match="one shape"):
        flow_nearness(a, np.zeros((32, 33)), dt=DT, yaw_rate=0.0, fov_deg=60.0)
    with pytest.raises(InputError, match="dt"):
        flow_nearness(a, a, dt=0.0, yaw_rate=0.0, fov_deg=60.0)
    with pytest.raises(InputError):
        flow_nearness(a, np.full((32, 32), np.nan), dt=DT, yaw_rate=0.0, fov_deg=60.0)
    with pytest.raises(InputError, match="size"):
        flow_nearness(a, a, dt=DT, yaw_rate=0.0, fov_deg=60.0, size=8)
