"""Closed-loop avoidance: an oracle trial and a tiny-network trial end to end."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from types import SimpleNamespace
from unittest import mock

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.systems.proximity import avoid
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
    # the rover drives 0.64-0.74 m/s: in 2 s from x = -2.5 it gets at most 1.5 m, so it never
    # reaches the zone x > -1 and has no zone speeds
    assert a.trajectory[:, 0].max() < ZONE_X[0] and np.isnan(a.mean_speed)
    assert 0.9 < a.distance < 1.5
    car = run_avoidance_trial("car", "oracle", seed=0, duration_s=2.0)
    _check_shapes(car)
    assert 0.5 < car.max_speed < 2.0


def test_tiny_networks_trial() -> None:
    spec = DatasetSpec(n_trials=1, n_train=1, min_duration_s=1.0, max_duration_s=1.0)
    with tempfile.TemporaryDirectory() as tmp:
        data = collect_dataset(spec, Path(tmp))
    nets = train_avoidance_nets(data, n_hidden=2, epochs=2)
    assert [m.side for m in nets] == ["left", "centre", "right"]
    # the stage calls wrapped from outside (as benchmarks/proximity_loop.py once did): an
    # independent measure of the same intervals
    outer = dict.fromkeys(("render", "features", "networks"), 0.0)

    def wrap(key, fn):
        def timed(*args, **kwargs):
            start = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                outer[key] += time.process_time() - start
        return timed

    import focalnav.world.render as render
    from focalnav.learn.recurrent import LayerRecurrentNet
    from focalnav.systems.proximity.features import ProximityFeatures

    with (mock.patch.object(render, "render_irradiance", wrap("render", render.render_irradiance)),
          mock.patch.object(ProximityFeatures, "step", wrap("features", ProximityFeatures.step)),
          mock.patch.object(LayerRecurrentNet, "step", wrap("networks", LayerRecurrentNet.step))):
        a = run_avoidance_trial("car", nets, seed=0, duration_s=0.6)
    _check_shapes(a)
    assert a.mode == "networks" and len(a.timestamps) <= 31
    assert np.all(np.isfinite(a.readings))
    # host time per stage (CPU ms per step): the library's clock reads enclose the wrapped
    # calls, so each stage is at least the wrapper's time and, the calls being nearly all of
    # it, at most 1.25 x it + 1 ms per step (Camera and scene set-up; the feature masking and
    # list building around the three network steps, ~0.1-0.3 ms; the slack is loose because
    # the machine's load moves CPU time per call -- 0.2 ms failed once under pytest -n 2 --
    # and still catches a stage that counts another's work: render and features are 3-6 ms)
    st = a.stage_times
    assert st.steps == len(a.timestamps) and st.rate_hz == 50.0
    for key in ("render", "features", "networks"):
        lib, wrapped = getattr(st, f"{key}_ms"), outer[key] * 1e3 / st.steps
        assert 0 < wrapped <= lib + 1e-9 <= 1.25 * wrapped + 1.0, (key, lib, wrapped)
    # the rest (physics, controller, bookkeeping) is what the whole run took beyond the stages:
    # not negative, and the four add up to the total (to rounding, 1e-9 ms)
    assert st.rest_ms > 0 and st.total_ms > st.render_ms + st.features_ms
    assert st.render_ms + st.features_ms + st.networks_ms + st.rest_ms == pytest.approx(st.total_ms, abs=1e-9)
    assert st.realtime_cpu == pytest.approx(20.0 / st.total_ms) and st.realtime_wall > 0
    # the clock reads change nothing simulated: frozen clocks give the same trial bit for bit
    frozen = SimpleNamespace(process_time=lambda: 0.0, perf_counter=lambda: 0.0)
    with mock.patch.object(avoid, "time", frozen):
        b = run_avoidance_trial("car", nets, seed=0, duration_s=0.6)
    assert b.stage_times.total_ms == 0.0
    for k in ("trajectory", "timestamps", "readings"):
        assert getattr(a, k).tobytes() == getattr(b, k).tobytes(), k
    assert (a.collided, a.collision_object, a.distance) == (b.collided, b.collision_object, b.distance)
    # side_margin_m and hold_turn in one run: the car's steering goes through TurnHold (the
    # oracle's does not), which gets the side readings tied where they differ by less than the
    # margin (1 m: every step); the trial keeps the networks' own outputs
    fed = []
    with mock.patch.object(avoid.TurnHold, "steer", lambda self, r, cfg: fed.append(np.array(r)) or 0.0):
        c = run_avoidance_trial("car", nets, seed=0, duration_s=0.3, side_margin_m=1.0, hold_turn=True)
        n_car = len(fed)
        run_avoidance_trial("car", "oracle", seed=0, duration_s=0.1, hold_turn=True)
    assert n_car >= 15 and len(fed) == n_car
    fed = np.array(fed)
    raw = c.readings[:len(fed)]
    assert np.array_equal(fed[:, 0], np.maximum(raw[:, 0], raw[:, 2])) and np.array_equal(fed[:, 0], fed[:, 2])
    assert np.array_equal(fed[:, 1], raw[:, 1]) and not np.array_equal(raw[:, 0], raw[:, 2])
    for bad in (-0.1, float("nan")):
        with pytest.raises(InputError, match="side_margin_m"):
            run_avoidance_trial("car", nets, seed=0, duration_s=0.1, side_margin_m=bad)
    with pytest.raises(InputError):
        run_avoidance_trial("car", nets[:2], seed=0)
    with pytest.raises(InputError):
        run_avoidance_trial("boat", "oracle", seed=0)


def test_collisions_name_the_container_or_the_wall() -> None:
    """No reaction, wide start headings: some runs end on the container, some on a wall; each
    kind agrees with where the run ended (the container's footprint vs the walls of the
    6 x 4 m room)."""
    from focalnav.systems.proximity.avoid import container_distance, false_positive_measures
    from focalnav.world.scenarios import get_scenario

    scene = get_scenario("proximity-test-room-v1").scene(0)
    kinds = []
    for seed, yaw_jitter in ((1, 0.15), (2, 0.15), (3, 0.15), (0, 1.0), (1, 1.0), (2, 1.0)):
        a = run_avoidance_trial("rover", "none", seed=seed, duration_s=8.0, yaw_jitter_rad=yaw_jitter)
        assert a.collided, seed  # driving straight for 8 s at ~0.7 m/s always ends on something
        x, y = a.trajectory[-1, :2]
        near_container = container_distance(a.trajectory[-1:], scene)[0] < 0.3
        near_wall = abs(y) > 2.0 - 0.3 or abs(x) > 3.0 - 0.3
        assert near_container != near_wall, (seed, x, y)
        assert a.container_collided == near_container and a.wall_collided == near_wall
        assert a.collision_kind == ("container" if near_container else "wall")
        lateral, turn = false_positive_measures(a, scene)
        assert lateral < 1e-6 and turn < 1e-6  # no reaction: it never left its start line
        kinds.append(a.collision_kind)
    assert set(kinds) == {"container", "wall"}


def test_seeing_ir_avoids_what_blind_ir_hits() -> None:
    """The IR that sees the container (upper bound) avoids it where the true, IR-dark-blind
    sensors and no reaction both drive into it."""
    # seeds 0-1 (seeds 1, 2 and 3 all head at it; 0 does not): one hit is enough to compare
    hit = [s for s in range(2) if run_avoidance_trial("rover", "oracle", seed=s, duration_s=6.0).container_collided]
    assert hit == [1], "start 1 heads at the container"
    for s in hit:
        assert run_avoidance_trial("rover", "none", seed=s, duration_s=6.0).container_collided
        seeing = run_avoidance_trial("rover", "ir-seeing", seed=s, duration_s=6.0)
        assert not seeing.collided and seeing.passed


def test_tie_break_keeps_the_turn_direction_of_a_head_on_obstacle() -> None:
    from focalnav.control.reactive import ReactiveConfig, car_steer

    cfg = ReactiveConfig(k_side_steer=4.0, k_centre_steer=5.0)
    # head-on: the centre reads an obstacle, both sides nothing (0.8 m) with a few cm of
    # seeded noise, as the side networks do (issue 24); the turn's sign follows the noise
    rng = np.random.default_rng(5)
    r = np.column_stack([0.8 + 0.02 * rng.standard_normal(50), np.linspace(0.68, 0.4, 50),
                         0.8 + 0.02 * rng.standard_normal(50)])
    plain = np.sign([car_steer(x, cfg) for x in r])
    tied = np.sign([car_steer(avoid.tie_break_sides(x, 0.06), cfg) for x in r])
    assert {-1.0, 1.0} <= set(plain)  # flips both ways without the margin
    assert np.all(tied == 1.0)  # a tie turns left, as the IR sensor's exact 0.8 / 0.8 does
    # beyond the margin the nearer side still decides: an obstacle at the left turns right
    x = np.array([0.5, 0.6, 0.8])
    assert np.array_equal(avoid.tie_break_sides(x, 0.06), x) and car_steer(avoid.tie_break_sides(x, 0.06), cfg) < 0
    # inside it both sides read the larger one; 0 is off; the input is not changed
    y = np.array([0.78, 0.6, 0.81])
    assert np.array_equal(avoid.tie_break_sides(y, 0.06), [0.81, 0.6, 0.81])
    assert np.array_equal(avoid.tie_break_sides(y, 0.0), y) and np.array_equal(y, [0.78, 0.6, 0.81])


def test_turn_hold_keeps_the_first_direction_while_the_centre_is_near() -> None:
    from focalnav.control.reactive import ReactiveConfig, car_steer

    cfg = ReactiveConfig(k_side_steer=4.0, k_centre_steer=5.0)
    rng = np.random.default_rng(7)
    # far (nothing below 0.7 m), then a head-on approach with seeded side noise, then clear
    n = 60
    centre = np.concatenate([np.full(10, 0.8), np.linspace(0.68, 0.3, n - 20), np.full(10, 0.8)])
    r = np.column_stack([0.8 + 0.02 * rng.standard_normal(n), centre, 0.8 + 0.02 * rng.standard_normal(n)])
    hold = avoid.TurnHold()
    held = np.array([hold.steer(x, cfg) for x in r])
    plain = np.array([car_steer(x, cfg) for x in r])
    near = centre < cfg.react_m
    # the plain rule flips with the noise; the hold keeps the sign of its first near step
    assert {-1.0, 1.0} <= set(np.sign(plain[near]))
    first = np.sign(plain[near][0])
    assert np.all(np.sign(held[near]) == first)
    # its magnitude is the plain rule's (only the centre term's sign is held; sides read > 0.7)
    assert np.allclose(np.abs(held), np.abs(plain))
    # released once the centre clears: the next near step chooses afresh
    assert hold.direction == 0 and held[0] == plain[0] == 0.0
    assert hold.steer(np.array([0.8, 0.5, 0.6]), cfg) > 0 and hold.direction == 1
    assert hold.steer(np.array([0.6, 0.5, 0.8]), cfg) > 0  # held left though the left is now nearer
    assert car_steer(np.array([0.6, 0.5, 0.8]), cfg) < 0
