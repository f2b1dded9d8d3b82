"""The real-texture acceptance sequence (issue 21): 600 frames cut from upsampled skimage
photographs, sub-pixel steps (0.6 px/frame) and a slow 30 deg yaw, through ``focalnav odometry
run`` with and without an IMU; and the search range on fast motion. Textures and paths were
fixed before the integration was changed (gravel and grass held out; tuning on moon / camera)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from skimage import data

from focalnav.cli.main import main
from focalnav.core.trajectory import read_trajectory
from focalnav.systems.odometry.geometry import metres_per_pixel
from focalnav.systems.odometry.vo import TrackingVO

HEIGHT_M = 5.0


def _texture(name):
    tex = getattr(data, name)()
    if tex.ndim == 3:
        tex = cv2.cvtColor(tex, cv2.COLOR_RGB2GRAY)
    return cv2.resize(tex, None, fx=4, fy=4, interpolation=cv2.INTER_CUBIC).astype(np.float32)


def _frame(big, east_px, north_px, yaw, size=256):
    """The downward view centred at (east, north) texture px from the middle, heading ``yaw``
    (image columns to the body's right, rows to its rear; texture columns east, rows south)."""
    h, w = big.shape
    c0 = (size - 1) / 2
    s, c = math.sin(yaw), math.cos(yaw)
    px, py = w / 2 + east_px, h / 2 - north_px
    m = np.array([[s, -c, px - s * c0 + c * c0], [c, s, py - c * c0 - s * c0]], np.float32)
    return cv2.warpAffine(big, m, (size, size), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)


def _sequence(tmp_path, name, n=600, step_px=0.6, yaw_deg=30.0, course_deg=20.0):
    big = _texture(name)
    yaw = np.radians(np.linspace(0.0, yaw_deg, n))
    course = yaw + math.radians(course_deg)
    d = step_px * np.column_stack([np.cos(course), np.sin(course)])
    d[0] = 0
    pos = np.cumsum(d, axis=0)
    pos -= pos.mean(axis=0)
    paths = []
    for k in range(n):
        p = tmp_path / f"f{k:04d}.npy"
        np.save(p, np.clip(_frame(big, *pos[k], yaw[k]), 0, 255).astype(np.uint8))
        paths.append(str(p))
    imu = tmp_path / "imu.csv"
    imu.write_text("t,roll,pitch,yaw\n" + "".join(f"{k / 100.0!r},0,0,{math.degrees(a)!r}\n" for k, a in enumerate(yaw)))
    truth = (pos - pos[0]) * metres_per_pixel(HEIGHT_M)
    return paths, imu, truth


def _end_point_pct(tmp_path, paths, truth, extra, name):
    out = tmp_path / f"{name}.tum"
    assert main(["odometry", "run", *paths, "--fps", "100", "--height-m", str(HEIGHT_M), "--out", str(out), *extra]) == 0
    est = read_trajectory(out).positions_xyz[:, :2]
    length = float(np.sum(np.hypot(*np.diff(truth, axis=0).T)))
    return 100 * float(np.hypot(*(est[-1] - truth[-1]))) / length


@pytest.fixture(scope="module", params=["gravel", "grass"])
def real_sequence(request, tmp_path_factory):
    d = tmp_path_factory.mktemp(request.param)
    return (request.param, d, *_sequence(d, request.param))


@pytest.mark.slow
def test_real_texture_end_point_error(real_sequence, capsys):
    """Key-frame-axes integration with IMU yaw, and the chip's own rotation without an IMU, are
    far better than a track that ignores the rotation (the old no-IMU CLI: ~23 %)."""
    name, d, paths, imu, truth = real_sequence
    with_imu = _end_point_pct(d, paths, truth, ["--imu", str(imu), "--attitude-units", "deg"], "imu")
    without = _end_point_pct(d, paths, truth, [], "vo")
    print(f"{name}: end-point error {with_imu:.3f} % with --imu, {without:.3f} % without")
    # the baseline that exposes doing nothing useful: the estimate held at the start
    assert 100 * np.hypot(*truth[-1]) / np.sum(np.hypot(*np.diff(truth, axis=0).T)) > 50
    assert with_imu < 1.5 and without < 1.5


@pytest.mark.slow
def test_real_texture_acceptance(real_sequence):
    """Issue 21's acceptance: <= 0.6 % with --imu, <= 1 % without (sub-step refinement of the
    transform, AlignmentConfig.subpixel, chosen on moon / camera before this was run)."""
    name, d, paths, imu, truth = real_sequence
    with_imu = _end_point_pct(d, paths, truth, ["--imu", str(imu), "--attitude-units", "deg"], "imu2")
    without = _end_point_pct(d, paths, truth, [], "vo2")
    print(f"{name}: acceptance end-point error {with_imu:.3f} % with --imu, {without:.3f} % without")
    assert with_imu <= 0.6
    assert without <= 1.0


def test_prediction_follows_fast_motion():
    """8 px/frame (ramped up over 80 frames): the plain search under-reads it by far and flags
    the frames as saturated; with the constant-velocity prediction it is within 1 %."""
    big = _texture("grass")
    n = 160
    speed = np.minimum(np.arange(n) / 80.0, 1.0) * 8.0
    c = math.radians(30)
    pos = np.cumsum(speed[:, None] * [math.cos(c), math.sin(c)], axis=0)
    pos -= pos.mean(axis=0)
    frames = [_frame(big, e, nn, 0.0) / 255.0 for e, nn in pos]
    true = np.array([pos[-1, 1] - pos[0, 1], pos[-1, 0] - pos[0, 0]])  # content (col, row) at heading 0
    ratios, saturated = {}, {}
    for predict in (False, True):
        vo = TrackingVO(predict=predict)
        steps = [vo.step(f) for f in frames]
        total = np.sum([s.motion_px for s in steps], axis=0)
        ratios[predict] = float(total @ true / (true @ true))
        saturated[predict] = sum(s.saturated for s in steps)
    assert ratios[False] < 0.9 and saturated[False] > 10
    assert ratios[True] == pytest.approx(1.0, abs=0.01)
    assert saturated[True] < saturated[False]
