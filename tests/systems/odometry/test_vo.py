"""Odometry: eqs. (1), (3) on the VO's output, target correction, and the pipeline on short
simulated flights."""

from __future__ import annotations

import math

import numpy as np
import pytest

from focalnav.core.geometry import Pose, euler_to_matrix
from focalnav.ppa.kernels.alignment import AlignmentVO
from focalnav.systems.odometry import mission
from focalnav.systems.odometry import vo as od
from focalnav.systems.odometry.geometry import integrate_track


def _hover_frames(pitches, rolls, xy=(25.0, 12.5), z=5.0):
    from focalnav.world.preview import render_views
    from focalnav.world.scenarios import get_scenario

    sc = get_scenario("odometry-rectangle-v1")
    mount = sc.cameras[0]
    return [render_views(sc, mount, Pose(euler_to_matrix(r, p, 0.0), [xy[0], xy[1], z]), 0.0)[mount.name].irradiance
            for p, r in zip(pitches, rolls, strict=True)]


def test_eq1_removes_rotation_induced_motion():
    """Hovering while pitching (nose down) and rolling: the VO sees the view sweep; eqs. (1)
    and (3) with the true attitude cancel it (sign conventions of the whole chain)."""
    n = 40
    pitch = np.linspace(0.0, 0.08, n)
    roll = np.linspace(0.0, -0.05, n)
    vo = AlignmentVO()
    motion = np.array([vo.step(f).motion_px for f in _hover_frames(pitch, roll)])
    rpy = np.column_stack([roll, pitch, np.zeros(n)])
    h = np.full(n, 5.05)  # the camera sits 5 cm below the body origin
    raw = integrate_track(motion, rpy, h, (0, 0), imu_correction=False)
    fixed = integrate_track(motion, rpy, h, (0, 0))
    sweep = 5.0 * np.array([-math.tan(0.08), math.tan(-0.05)])  # forward, left of the view centre
    np.testing.assert_allclose(raw[-1], sweep, atol=0.05)
    assert np.linalg.norm(fixed[-1]) < 0.05


def test_target_extraction_and_reset():
    """Over the ring target the flood-and-invert survivor is found; the reset puts the
    vehicle back where it is (within a few cm)."""
    sc_target = (48.0, 2.0)
    frames = _hover_frames([0.0], [0.0], xy=(47.6, 2.3))
    cfg = od.OdometryConfig()
    from focalnav.ppa.kernels.flood import flood_invert

    vo = AlignmentVO(cfg.alignment)
    vo.step(frames[0])
    _m, box, _ = flood_invert(vo.ppa, cfg.target, src="A", image="R10", black="R11", filled="R12")
    assert box is not None
    meas = od.Measurements(np.zeros(1), np.zeros((1, 2)), np.zeros(1), np.zeros(1, bool), np.zeros(1),
                           np.array([box]), np.zeros(1), np.zeros((1, 2)), 1.0, np.zeros((1, 2)))

    class _F:
        frame_steps = np.array([0])
        imu_rpy = np.zeros((1, 3))
        range_m = np.array([5.05])

    pos = od.target_resets(_F, meas, sc_target)[0]
    np.testing.assert_allclose(pos, [47.6, 2.3], atol=0.06)
    # plain grass away from the target leaves no plausible survivor
    vo.step(_hover_frames([0.0], [0.0], xy=(20.0, 20.0))[0])
    _m, box, _ = flood_invert(vo.ppa, cfg.target, src="A", image="R10", black="R11", filled="R12")
    assert box is None or max(box[2] - box[0], box[3] - box[1]) + 1 < cfg.target_min_px


@pytest.fixture(scope="module")
def short_flight():
    return mission.fly(waypoints=np.array([[8.0, 12.5, 5.0]]), start=(0.0, 12.5, 5.0, 0.0), frame_rate_hz=100.0, seed=3)


def test_pipeline_on_a_short_flight(short_flight):
    fl = short_flight
    assert fl.frame_rate_hz == pytest.approx(100.0)
    assert len(fl.gps_times) > 20 and fl.waypoint_times.shape == (1,)
    meas = od.measure(fl, px4flow=True, opencv_every=2)
    truth = fl.positions_xyz[fl.frame_steps, :2]
    for track, tol, lateral in ((od.vo_track(fl, meas), 0.08, 0.5), (od.flow_track(fl, meas, scale=0.85), 0.25, 1.5),
                                (od.opencv_track(fl, meas), 0.05, 0.5)):
        # each estimate covers the 8 m leg eastwards, within its own scale error
        d = track[-1] - track[0]
        assert d[0] == pytest.approx(truth[-1, 0] - truth[0, 0], rel=tol)
        assert abs(d[1] - (truth[-1, 1] - truth[0, 1])) < lateral
    e = od.evaluate(fl, od.vo_track(fl, meas))
    assert e.vs_truth.mean_abs_error_m < 0.6
    assert 0 < meas.vo_chip_time_s.max() < 1e-3  # > 1000 Hz on the chip


def test_fly_rejects_bad_frame_rate():
    from focalnav.core.errors import ConfigError

    with pytest.raises(ConfigError, match="frame_rate_hz"):
        mission.fly(waypoints=np.array([[1.0, 0, 5.0]]), start=(0.0, 0.0, 5.0, 0.0), frame_rate_hz=70.0)


def test_baseline_tracks_no_motion_and_plan(short_flight):
    """The no-motion baseline stays at the start; the plan dead reckoning follows the commanded
    speed along the leg (an independent closed form: x = x0 + v t, clamped at the waypoint)."""
    fl = short_flight
    held = od.held_track(fl)
    assert held.shape == (len(fl.frame_steps), 2) and np.ptp(held, axis=0).max() == 0
    assert np.allclose(held[0], fl.positions_xyz[fl.frame_steps[0], :2])
    plan = od.planned_track(fl, np.array([[8.0, 12.5, 5.0]]), 2.0)
    t = fl.frame_times - fl.frame_times[0]
    x0 = fl.positions_xyz[fl.frame_steps[0], 0]
    np.testing.assert_allclose(plan[:, 0], np.minimum(x0 + 2.0 * t, 8.0), atol=1e-9)
    np.testing.assert_allclose(plan[:, 1], np.interp(t, [0, (8.0 - x0) / 2.0], [fl.positions_xyz[0, 1], 12.5]),
                               atol=1e-9)
    # a 90 deg corner pauses for (pi / 2) / yaw rate before the second leg
    wp = np.array([[x0 + 2.0, 12.5, 5.0], [x0 + 2.0, 14.5, 5.0]])
    start_y = fl.positions_xyz[fl.frame_steps[0], 1]
    wp[:, 1] += start_y - 12.5
    p2 = od.planned_track(fl, wp, 1.0, yaw_rate_rad_s=math.pi / 2)  # 1 s pause
    at = np.searchsorted(t, [2.5, 3.5])
    assert np.allclose(p2[at[0]], wp[0, :2], atol=1e-9)  # still pausing at the corner
    assert p2[at[1], 1] == pytest.approx(wp[0, 1] + (t[at[1]] - 3.0), abs=1e-9)


def test_gps_errors_measure_the_gps_against_the_truth(short_flight):
    g = od.gps_errors(short_flight)
    sel = short_flight.gps_times <= short_flight.frame_times[-1]
    truth = short_flight.positions_xyz[np.searchsorted(short_flight.times, short_flight.gps_times[sel]), :2]
    expect = np.linalg.norm(short_flight.gps_xyz[sel, :2] - truth, axis=1).mean()
    assert g.mean_abs_error_m == pytest.approx(expect, rel=1e-9) and g.mean_abs_error_m > 0.05
