"""Open-loop approaches: the truth geometry, the scores, and a trained tiny network on a
synthetic approach that must follow distance."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import spearmanr

from focalnav.core.errors import InputError
from focalnav.systems.proximity.approach import (
    Approach,
    ApproachCourse,
    approach_courses,
    approach_scores,
    drive_approach,
    network_outputs,
)
from focalnav.systems.proximity.data import Dataset, DatasetSpec
from focalnav.systems.proximity.train import train_proximity_nets
from focalnav.systems.proximity.trial import ProximityTrial


def _approach(true: np.ndarray) -> Approach:
    n = len(true)
    return Approach(ApproachCourse("synthetic", "wall", (0.0, 0.0, 0.0), 1.0, 1.0), np.arange(n) / 50.0,
                    np.repeat(true[:, None], 3, axis=1), np.zeros((n, 40), np.float32))


def test_scores_against_scipy_and_by_hand() -> None:
    true = np.linspace(1.6, 0.05, 80)
    a = _approach(true)
    rng = np.random.default_rng(0)
    noisy = true + rng.normal(0, 0.2, true.shape)
    out = np.column_stack([true ** 2, noisy, np.full_like(true, 0.5)])
    s_left, s_centre, s_right = (approach_scores([a], [out], c) for c in range(3))
    near = (true >= 0.1) & (true <= 0.8)
    assert s_left.spearman == pytest.approx(1.0)  # monotone in distance
    assert s_centre.spearman == pytest.approx(spearmanr(noisy[near], true[near]).statistic)
    assert np.isnan(s_right.spearman)  # a constant has no rank order
    far = true > 1.0
    assert s_right.false_alarm_rate == 1.0 and s_left.false_alarm_rate == 0.0
    assert s_centre.false_alarm_rate == pytest.approx(np.mean(noisy[far] < 0.7))
    assert (s_left.n_in_range, s_left.n_far) == (int(near.sum()), int(far.sum()))
    with pytest.raises(InputError):
        approach_scores([a], [], 0)


def test_drive_approach_truth_is_the_geometry() -> None:
    courses = {c.name: c for c in approach_courses(quick=True)}
    assert len(courses) == 3 and all(c.speed == 0.7 for c in courses.values())
    course = courses["container/+0deg/0.7mps"]
    short = ApproachCourse(course.name, course.target, course.start, course.speed, 0.1)
    a = drive_approach(short)
    # the centre IR sits 0.2 m ahead of the body at x = -2.3; the container's face is x = -0.25
    expected = -0.25 - (-2.3 + 0.2) - course.speed * a.timestamps
    assert a.features.shape == (len(a.timestamps), 40) and len(a.timestamps) == 8
    np.testing.assert_allclose(a.true_distance[:, 1], expected, atol=1e-9)
    # the +-30 deg rays miss the container and meet the side walls (y = +-2) beyond 1 m
    assert np.all(a.true_distance[:, [0, 2]] > 1.0)


def _synthetic_approach(seed: int, n: int) -> ProximityTrial:
    """An approach towards a wall and back, whose parallax block grows as the wall nears (as
    image motion does) and whose band-pass block is noise; IR targets clip at 0.8 m."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 50.0
    dist = 0.9 + 0.75 * np.cos(2 * np.pi * t / (n / 50.0) + rng.uniform(0, 2 * np.pi))
    feats = rng.normal(0, 0.3, (n, 40))
    feats[:, :10] += (3.0 / np.maximum(dist, 0.1))[:, None]
    ir = np.repeat(np.clip(dist, 0.1, 0.8)[:, None], 3, axis=1)
    z = np.zeros(n)
    return ProximityTrial(scenario_id="proximity-train-room-a-v1", seed=seed, rate_hz=50.0, duration_s=n / 50,
                          error=0, timestamps=t, features=feats.astype(np.float32), ir=ir,
                          ir_true=np.repeat(dist[:, None], 3, axis=1), pose=np.zeros((n, 3)), speed=z + 1.0,
                          collisions=z.astype(bool))


def test_trained_tiny_network_follows_distance_on_a_held_out_approach() -> None:
    """Trained on synthetic approaches whose features carry distance, a tiny network's output
    must fall as the wall nears on an approach it never saw; an untrained one need not."""
    data = Dataset(DatasetSpec(n_trials=5, n_train=4, min_duration_s=2.0, max_duration_s=4.0),
                   tuple(_synthetic_approach(s, 150) for s in range(4)), (_synthetic_approach(9, 150),))
    # only the centre column is scored: one trained network stands in for all three sides
    # 12 trainbr epochs: Spearman 0.97-0.98 on the held-out approach at 10, 15, 20 and 40 epochs
    centre = train_proximity_nets(data, mask="1100", n_hidden=3, side="centre", epochs=12)
    nets = tuple(replace(centre, side=side) for side in ("left", "centre", "right"))
    held_out = data.test[0]
    a = Approach(ApproachCourse("held-out", "wall", (0.0, 0.0, 0.0), 1.0, 1.0), held_out.timestamps,
                 held_out.ir_true, held_out.features)
    scores = approach_scores([a], [network_outputs(nets, a)], 1)
    assert scores.n_in_range > 30 and scores.spearman > 0.8
    assert scores.mean_output_in_range < scores.mean_output_far
    untrained = tuple(train_proximity_nets(data, mask="1100", n_hidden=3, side=s, epochs=0)
                      for s in ("left", "centre", "right"))
    assert approach_scores([a], [network_outputs(untrained, a)], 1).spearman < scores.spearman


def test_heldout_courses_v5_are_stratified_seeded_and_clear() -> None:
    from collections import Counter

    from focalnav.systems.proximity.approach import HELDOUT_V5_SCENARIO, heldout_courses_v5
    from focalnav.world.rangecast import RangeCaster
    from focalnav.world.scenarios import get_scenario

    courses = heldout_courses_v5()
    assert courses == heldout_courses_v5() and heldout_courses_v5(quick=True) == courses[:3]
    faces = Counter(c.name.split("/")[0] for c in courses)
    # every face that can be approached twice (boxes from each open side), none beside a wall
    assert set(faces.values()) == {2} and len(faces) == 12 and len({c.name for c in courses}) == 24
    assert not {"box-1-east", "box-1-north", "box-2-east", "box-2-south"} & set(faces)
    assert {f.rsplit("-", 1)[1] for f in faces if f.startswith("container")} == {"west", "east", "south", "north"}
    sc = get_scenario(HELDOUT_V5_SCENARIO)
    caster = RangeCaster(sc.scene(0))
    z = next(m for m in sc.sensors if m.name == "ir-centre").sensor2body.translation[2]
    for c in courses:
        x, y, yaw = c.start
        assert 0.7 <= c.speed <= 1.4 and 1.0 <= c.length_m <= 1.9 and abs(x) <= 2.7 and abs(y) <= 1.7
        # the centre line meets the target 0.3 m past the course's end: the drawn aim point
        d = caster.distances(np.array([[x, y, z]]), np.array([[np.cos(yaw), np.sin(yaw), 0.0]]), skip_ground=True)
        assert d[0] == pytest.approx(c.length_m + 0.3, abs=1e-6), c.name
