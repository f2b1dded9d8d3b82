"""Laser avoidance: the paper's decisions (focalnav.systems.laser.controller), manoeuvres, closed-loop runs.

(The controller's tests live here with the system that uses it.)"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from focalnav.core.errors import ConfigError, InputError
from focalnav.systems.laser import avoid as A
from focalnav.systems.laser.calibration import Calibration
from focalnav.systems.laser.controller import (
    Beam,
    LaserAvoidController,
    LaserDecisionConfig,
    decide,
    turn_angle,
)
from focalnav.world.sensors import RangeReading
from focalnav.world.vehicles import TwistCommand


def test_decisions_follow_the_paper() -> None:
    cfg = LaserDecisionConfig()
    assert cfg.stop_m == 0.3
    assert decide(0.5, 0.31) == decide(math.inf, math.inf) == decide(0.3, 0.3).__class__("forward", 0.0)
    left = decide(0.6, 0.2)  # obstacle nearer on the right: turn left
    right = decide(0.2, 0.25)
    assert left.action == "turn-left" and left.turn_rad > 0
    assert right.action == "turn-right" and right.turn_rad < 0
    # the bigger the difference, the smaller the rotation
    assert turn_angle(0.25, 0.2, cfg) > turn_angle(0.6, 0.2, cfg) > turn_angle(math.inf, 0.2, cfg)
    assert turn_angle(math.inf, 0.2, cfg) == pytest.approx(math.radians(cfg.min_turn_deg))
    # equal distances: back up and turn to a random side, both sides over seeds, seeded
    sides = {decide(0.2, 0.21, rng=s).turn_rad > 0 for s in range(20)}
    assert sides == {True, False}
    assert decide(0.2, 0.2, rng=7) == decide(0.2, 0.2, rng=7)
    assert decide(0.2, 0.2).action == "reverse"
    with pytest.raises(InputError, match="d_left"):
        decide(math.nan, 0.2)
    with pytest.raises(ConfigError, match="stop_m"):
        LaserDecisionConfig(stop_m=0.0)


def _state(x=0.0, y=0.0, yaw=0.0):
    return SimpleNamespace(position=(x, y, 0.0), yaw=yaw)


def test_controller_backs_up_turns_and_escapes() -> None:
    d = {"v": (0.2, 0.2)}
    cruise = lambda t, st, r: TwistCommand(0.3, 0.4)  # noqa: E731
    ctrl = LaserAvoidController(cruise, lambda: d["v"], lambda v, w: TwistCommand(v, w), rng=1)
    far = {"sonar-rear": RangeReading(2.0, True), "sonar-left": RangeReading(0.2, True),
           "sonar-right": RangeReading(2.0, True)}
    cmd = ctrl(0.0, _state(), far)
    assert ctrl.mode == "reverse" and cmd.v < 0 and cmd.omega == 0
    d["v"] = (math.inf, math.inf)
    # backed up far enough: turns away from the side sonar's obstacle (left is near -> right)
    cmd = ctrl(1.0, _state(-0.2, 0.0), far)
    assert ctrl.mode == "turn" and cmd.v == 0 and cmd.omega < 0
    cmd = ctrl(2.0, _state(-0.2, 0.0, ctrl.target_yaw), far)
    assert ctrl.mode == "escape" and cmd.v > 0 and cmd.omega == 0
    # the left sonar still sees something: the cruise turn towards it is vetoed
    cmd = ctrl(3.0, _state(0.5, 0.0, ctrl.target_yaw), far)
    assert ctrl.mode == "cruise" and cmd.omega == 0.0
    clear = {**far, "sonar-left": RangeReading(2.0, True)}
    assert ctrl(3.1, _state(0.5, 0.0), clear) == TwistCommand(0.3, 0.4)
    # the rear sonar stops backing up at once
    d["v"] = (0.1, 0.1)
    ctrl.reset()
    ctrl(0.0, _state(), far)
    blocked = {**far, "sonar-rear": RangeReading(0.05, True)}
    ctrl(0.1, _state(), blocked)
    assert ctrl.mode == "turn"
    assert [a for _, a, _ in ctrl.decisions] == ["reverse"]


def test_pipeline_distances_and_course_objects() -> None:
    cal = Calibration.fit([10.0, 50, 100], [0.1, 0.5, 1.0], "pchip")
    p = A.Pipeline("x", "robust", cal)
    img = np.full((120, 160, 3), 90, np.uint8)
    (d, st, est) = p.distances(img)
    assert d == (math.inf, math.inf) and st == ("missing", "missing") and np.isnan(est).all()
    objs = A.course_objects(3)
    assert len(objs) == 3 and [b.object_id for b in objs] == [100, 101, 102]
    assert objs == A.course_objects(3) and objs != A.course_objects(4)
    for b in objs:  # on the route, clear of the start
        assert np.hypot(b.center[0] + 1.8, b.center[1]) >= 1.2 - 1e-9


def test_short_run_records_waypoints() -> None:
    pipe = A.make_pipeline("best", "robust", "pchip")
    run = A.run_laser_trial(pipe, seed=1, duration_s=4.0)
    again = A.run_laser_trial(pipe, seed=1, duration_s=4.0)
    np.testing.assert_array_equal(run.trajectory, again.trajectory)
    assert run.duration_s == pytest.approx(4.0) and not run.collided
    assert len(run.waypoint_times) >= 2 and run.actual_m.shape == run.estimated_m.shape
    ok = run.counted & np.isfinite(run.estimated_m)
    assert ok.any() and np.all(np.abs(run.relative_errors) < 0.1)
    assert run.trajectory[-1, 0] > run.trajectory[0, 0] + 0.8  # it drove along the route
    with pytest.raises(InputError, match="lighting"):
        A.run_laser_trial(pipe, lighting="dim")


def test_vanished_dot_is_held_and_turns_go_on_until_clear() -> None:
    d = {"v": (0.35, 0.8)}
    cruise = lambda t, st, r: TwistCommand(0.3, 0.0)  # noqa: E731
    ctrl = LaserAvoidController(cruise, lambda: d["v"], lambda v, w: TwistCommand(v, w))
    assert ctrl.distances(0.0) == (0.35, 0.8)
    d["v"] = (math.inf, math.inf)
    assert ctrl.distances(0.3) == (0.35, math.inf)  # near dot lost: held; far one not
    assert ctrl.distances(0.9) == (math.inf, math.inf)  # held for hold_s only
    ctrl.reset()
    d["v"] = (0.25, 0.4)  # obstacle nearer on the left: turn right
    ctrl(0.0, _state(), {})
    assert ctrl.mode == "turn" and ctrl.turn_sign < 0
    first = ctrl.target_yaw
    d["v"] = (0.42, 0.6)  # done turning but a dot is still within clear_m: turn on
    cmd = ctrl(1.0, _state(yaw=first), {})
    assert ctrl.mode == "turn" and cmd.omega < 0 and ctrl.target_yaw < first
    d["v"] = (1.0, 1.0)
    ctrl(2.0, _state(yaw=ctrl.target_yaw), {})
    assert ctrl.mode == "escape"


def test_beam_layouts() -> None:
    from focalnav.systems.laser.sim import rig

    _, wide = rig()
    _, scen = rig("laser-course-v1")
    assert wide[0].direction[1] > 0.1 > scen[0].direction[1]  # left beam turned outwards
    assert np.allclose([p.origin for p in wide], [p.origin for p in scen])
    # laser-course-v2's own pointers are v1's turned outwards: the very beams v1's runs used
    _, v1_wide = rig("laser-course-v1", beams="wide")
    _, v2_wide = rig(beams="wide")
    for a, b, c in zip(wide, v1_wide, v2_wide, strict=True):
        for q in (b, c):
            np.testing.assert_array_equal(a.laser2body.matrix, q.laser2body.matrix)
    with pytest.raises(InputError, match="beams"):
        rig(beams="narrow")


# --------------------------------------------------------------------------- obstacle memory
BEAMS2 = (Beam((0.1, 0.06), (1.0, 0.15)), Beam((0.1, -0.06), (1.0, -0.15)))
SONARS = {"sonar-left": (0.0, 0.1, math.pi / 2), "sonar-right": (0.0, -0.1, -math.pi / 2)}


def _memory_ctrl(d, **cfg):
    cruise = lambda t, st, r: TwistCommand(0.3, 0.0)  # noqa: E731
    config = LaserDecisionConfig(memory_s=2.0, hold_s=0.0, **cfg)
    return LaserAvoidController(cruise, lambda: d["v"], lambda v, w: TwistCommand(v, w), config,
                                rng=0, beams=BEAMS2, sonar_mounts=SONARS)


def test_beam_points_and_bad_beams() -> None:
    x, y = BEAMS2[0].point(0.3, 0.15)  # front distance 0.3 m: body x 0.45, 0.35 m along the beam
    assert (x, y) == pytest.approx((0.45, 0.06 + 0.35 * 0.15))
    assert BEAMS2[1].point(0.3, 0.15) == pytest.approx((0.45, -(0.06 + 0.35 * 0.15)))
    with pytest.raises(InputError, match="forward direction"):
        Beam((0.1, 0.0), (-1.0, 0.0))
    with pytest.raises(InputError, match="two beams"):
        LaserAvoidController(lambda t, s, r: None, lambda: (1.0, 1.0), TwistCommand,
                             LaserDecisionConfig(memory_s=1.0))


def test_memory_keeps_ranged_dots_and_sonar_echoes_in_the_world_frame() -> None:
    d = {"v": (0.5, math.inf)}
    ctrl = _memory_ctrl(d)
    ctrl(0.0, _state(), {})  # left dot at 0.5 m: world point (0.65, 0.06 + 0.55 * 0.15)
    (_, px, py), = ctrl.memory
    assert (px, py) == pytest.approx((0.65, 0.06 + 0.55 * 0.15))
    d["v"] = (math.inf, math.inf)
    # 0.3 m further on, the dot is gone but the remembered point is 0.2 m ahead on the left
    assert ctrl.memory_distances(_state(0.3)) == pytest.approx((0.2, math.inf))
    # turned 90 deg left it is off the robot's path
    assert ctrl.memory_distances(_state(0.3, yaw=math.pi / 2)) == (math.inf, math.inf)
    # the decision uses it: nearer than stop_m on the left -> turn right
    ctrl(0.5, _state(0.3 + 0.15), {})
    assert ctrl.mode == "turn" and ctrl.turn_sign < 0
    # forgotten after memory_s
    ctrl.remember(3.0, _state(0.45), {})
    assert not ctrl.memory and ctrl.memory_distances(_state(0.45)) == (math.inf, math.inf)
    # a right-sonar echo at 0.2 m (sonar at y = -0.1 facing right) is a point at (0, -0.3);
    # turned to face it, it is 0.3 - 0.15 = 0.15 m ahead, in the middle of the path
    ctrl.reset()
    ctrl.remember(0.0, _state(), {"sonar-right": RangeReading(0.2, True), "sonar-left": RangeReading(0.9, True)})
    assert len(ctrl.memory) == 1 and ctrl.memory[0][1:] == pytest.approx((0.0, -0.3))
    assert min(ctrl.memory_distances(_state(yaw=-math.pi / 2))) == pytest.approx(0.15)
    # without memory (the paper's decisions) nothing is kept
    plain = LaserAvoidController(lambda t, s, r: TwistCommand(0.3, 0.0), lambda: (0.5, math.inf),
                                 TwistCommand, beams=BEAMS2, sonar_mounts=SONARS)
    plain(0.0, _state(), {})
    assert not plain.memory


def _sweep_excess(point, angle, half_x, half_y, n=3000):
    """Brute force: how much deeper than at the start (and inside at all) the body rectangle,
    turned in place from 0 to ``angle`` in fine steps (its axes turned in the world frame),
    ever holds ``point`` (m; > 0: the turn sweeps into it)."""
    def depth(phi):
        c, s = math.cos(phi), math.sin(phi)
        u = point[0] * c + point[1] * s  # the point along the turned body's x and y axes
        v = -point[0] * s + point[1] * c
        return min(half_x - abs(u), half_y - abs(v))
    start = max(depth(0.0), 0.0)
    deepest = max(depth(angle * k / n) for k in range(1, n + 1))
    return min(deepest, deepest - start - 1e-3)


def test_turn_sweep_and_rear_checks_against_remembered_points() -> None:
    d = {"v": (math.inf, math.inf)}
    ctrl = _memory_ctrl(d)
    cfg = ctrl.config
    hx, hy = cfg.body_front_m + cfg.sweep_margin_m, cfg.body_half_width_m + cfg.sweep_margin_m
    rng = np.random.default_rng(5)
    checked = set()
    for _ in range(300):
        p = (float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.3, 0.3)))
        angle = float(rng.choice([-1, 1]) * rng.uniform(0.1, 1.6))
        ctrl.memory.clear()
        ctrl.memory.append((0.0, *p))
        excess = _sweep_excess(p, angle, hx, hy)
        if abs(excess) < 1e-3:  # grazing: 1-degree steps may fall either side
            continue
        assert ctrl.turn_blocked(_state(), angle) == (excess > 0), (p, angle)
        checked.add(excess > 0)
    assert checked == {True, False}
    # beside the right front corner: turning right sweeps into it, turning left does not
    ctrl.memory.clear()
    ctrl.memory.append((0.0, 0.1, -0.2))
    assert ctrl.turn_blocked(_state(), -0.8) and not ctrl.turn_blocked(_state(), 0.8)
    # the decision says turn right (left dot nearer) but that sweeps into the point: left instead
    d["v"] = (0.2, 0.28)
    ctrl(0.0, _state(), {})
    assert ctrl.mode == "turn" and ctrl.turn_sign > 0
    # both ways blocked (a point abeam, within reach of the corners): back up first
    ctrl.reset()
    ctrl.memory.append((0.0, 0.0, -0.17))
    ctrl(0.0, _state(), {})
    assert ctrl.mode == "reverse"
    # backing up stops before a remembered point behind the robot
    ctrl.memory.append((0.0, -0.19, 0.0))
    ctrl(0.1, _state(), {})
    assert ctrl.mode == "turn" and ctrl.rear_blocked(_state())
    ctrl.memory.clear()
    ctrl.memory.append((0.0, -0.19, 0.0))
    assert ctrl.rear_blocked(_state()) and not ctrl.rear_blocked(_state(yaw=math.pi / 2))
    assert not ctrl.rear_blocked(_state(0.2))  # 0.39 m behind: room to back up
    # no memory, no checks
    off = LaserAvoidController(lambda t, s, r: None, lambda: (1.0, 1.0), TwistCommand)
    off.memory.append((0.0, 0.1, -0.2))
    assert not off.turn_blocked(_state(), -0.8) and not off.rear_blocked(_state())


# ------------------------------------------------------------------------------ dynamics (issue 17)
def test_delayed_commands_arrive_latency_later() -> None:
    class Echo:
        def reset(self) -> None:
            pass

        def __call__(self, t, state, readings):
            return t  # the command names the step that decided it

    idle = "idle"
    delayed = A._DelayedCommands(Echo(), 0.2, idle)
    steps = np.arange(0, 1.0, 1 / 30)
    got = [delayed(float(t), None, {}) for t in steps]
    for t, g in zip(steps, got, strict=True):
        if t < 0.2 - 1e-9:
            assert g == idle
        else:  # the newest command decided at least 0.2 s ago
            assert g == pytest.approx(steps[steps <= t - 0.2 + 1e-9].max())
    delayed.reset()
    assert delayed(0.0, None, {}) == idle


def test_moving_and_appearing_obstacles() -> None:
    from focalnav.core.geometry import Pose
    from focalnav.world.scene import Scene

    boxes = A.course_objects(4)
    base = Scene(())
    dyn = A.Dynamics(moving=1, appearing=1, sway_m=0.3, sway_period_s=10.0, appear_ahead_m=0.6)
    pose = {"p": Pose(translation=[1.0, 2.0, 0.0])}
    scene_at, appeared = A._moving_scene(base, boxes, dyn, 4, 20.0, lambda: pose["p"])
    ids = lambda sc: sorted(b.object_id for b in sc.boxes)  # noqa: E731
    start = scene_at(0.0)
    assert ids(start) == [100, 101, 102] and not appeared
    moved = next(b for b in scene_at(2.5).boxes if b.object_id == 100)
    # it sways along a line through where it started, by at most the amplitude
    shift = np.hypot(moved.center[0] - boxes[0].center[0], moved.center[1] - boxes[0].center[1])
    assert 0 < shift <= 0.3 + 1e-12
    still = next(b for b in scene_at(2.5).boxes if b.object_id == 101)
    assert still.center == boxes[1].center
    late = scene_at(19.9)  # after the seeded moment (middle half of the run) the box is there
    assert ids(late) == [100, 101, 102, 103] and len(appeared) == 1
    box = appeared[0]
    # ahead of the robot's front (x = 1 + 0.15) by 0.6 m to its near face, within 10 cm of its axis
    assert box.center[0] - box.size[0] / 2 == pytest.approx(1.0 + 0.15 + 0.6, abs=1e-9)
    assert abs(box.center[1] - 2.0) <= 0.1
    with pytest.raises(ConfigError):
        A.Dynamics(camera_fps=0)
    with pytest.raises(ConfigError):
        A.Dynamics(latency_s=-0.1)


@pytest.mark.slow
def test_dynamic_run_at_30_fps_with_latency() -> None:
    pipe = A.make_pipeline("best", "robust", "pchip")
    dyn = A.Dynamics(moving=1, appearing=1, camera_fps=30.0, latency_s=0.1)
    run = A.run_laser_trial(pipe, seed=3, duration_s=6.0, decision=LaserDecisionConfig(memory_s=8.0), dynamics=dyn)
    np.testing.assert_allclose(np.diff(run.timestamps), 1 / 30, rtol=1e-9)
    assert [b.object_id for b in run.objects] == [100, 101, 102, 103]
    assert 103 in run.encountered and not run.collided  # it met the box that appeared and avoided it
    # with the latency the robot stands still for the first 0.1 s
    assert np.allclose(run.trajectory[:3, :2], run.trajectory[0, :2])
