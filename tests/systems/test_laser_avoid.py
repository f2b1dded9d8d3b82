"""Laser avoidance: the paper's decisions (focalnav.control.laser), manoeuvres, closed-loop runs.

(The controller's tests live here with the system that uses it.)"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from focalnav.control.laser import LaserAvoidController, LaserDecisionConfig, decide, turn_angle
from focalnav.core.errors import ConfigError, InputError
from focalnav.systems import laser_avoid as A
from focalnav.systems.laser import Calibration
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
    from focalnav.systems.laser_sim import rig

    _, wide = rig()
    _, scen = rig(beams="scenario")
    assert wide[0].direction[1] > 0.1 > scen[0].direction[1]  # left beam turned outwards
    assert np.allclose([p.origin for p in wide], [p.origin for p in scen])
    with pytest.raises(InputError, match="beams"):
        rig(beams="narrow")
