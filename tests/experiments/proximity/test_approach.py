"""proximity-approach-v2: trial list, every predictor's metrics on short approaches, the linear
read-out against ridge solved as an augmented least-squares problem by scipy."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.experiments.proximity import approach as pa
from focalnav.experiments.registry import Trial
from focalnav.systems.proximity.approach import ApproachCourse, approach_courses, drive_approach
from focalnav.systems.proximity.data import DatasetSpec
from focalnav.systems.proximity.train import constant_predictor


def test_trials() -> None:
    quick = pa._trials("quick")
    assert [t.key for t in quick] == ["networks", "constant", "nearest-neighbour", "linear"]
    assert all(t.params["quick_courses"] for t in quick)
    full = pa._trials("full")
    assert not any(t.params["quick_courses"] for t in full)
    assert len(approach_courses()) == 10 and len(approach_courses(quick=True)) == 3
    # v2: chip set-up v2 in the test room v2 (its own textures), with the box approaches
    assert len(approach_courses(pa.SCENARIO)) == 12 and pa.SCENARIO == "proximity-test-room-v2"
    for t in (*quick, *full):
        spec = pa._spec_from(t.params)
        assert spec.features == "v2" and spec.driver is not None and spec.driver.near_goal_p == 0.8
    assert pa._spec_from(full[0].params) == pa.V2_FULL_SPEC


def test_linear_matches_augmented_lstsq() -> None:
    from scipy.linalg import lstsq

    from focalnav.systems.proximity.data import Dataset
    from focalnav.systems.proximity.trial import ProximityTrial

    rng = np.random.default_rng(3)

    def trial(seed: int, n: int) -> ProximityTrial:
        r = np.random.default_rng(seed)
        f = r.normal(2.0, 1.0, (n, 40)).astype(np.float32)
        ir = np.clip(0.5 + 0.05 * f[:, :3].astype(np.float64) + 0.01 * r.normal(size=(n, 3)), 0.1, 0.8)
        z = np.zeros((n, 3))
        return ProximityTrial("proximity-train-room-a-v1", seed, 50.0, n / 50, 0, np.arange(n) / 50.0, f, ir, ir, z,
                              np.zeros(n), np.zeros(n, bool))

    data = Dataset(DatasetSpec(n_trials=2, n_train=2), (trial(1, 80), trial(2, 60)), ())
    query = rng.normal(2.0, 1.0, (7, 40))
    ours = pa.linear_outputs(data, query, lead=3, lam=10.0)
    train = data.augmented().train
    x = np.concatenate([t.features[:-3] for t in train]).astype(np.float64)
    y = np.concatenate([t.ir[3:] for t in train])
    mu, sd = x.mean(axis=0), x.std(axis=0)
    a = (x - mu) / sd
    # ridge = least squares on [A; sqrt(lam) I] w = [y - mean; 0] (an independent formulation)
    w = lstsq(np.vstack([a, np.sqrt(10.0) * np.eye(40)]), np.vstack([y - y.mean(axis=0), np.zeros((40, 3))]))[0]
    ref = (query - mu) / sd @ w + y.mean(axis=0)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9)
    # a read-out that learnt something: it is not the constant
    assert np.ptp(ours[:, 0]) > 0.01


def test_predictors_on_short_approaches(monkeypatch) -> None:
    courses = approach_courses(quick=True)
    runs = tuple(drive_approach(ApproachCourse(c.name, c.target, c.start, c.speed, 0.3)) for c in courses[:2])
    monkeypatch.setattr(pa, "approaches", lambda scenario, quick, setup="v1", error=0: runs)
    spec = DatasetSpec(n_trials=1, n_train=1, min_duration_s=1.0, max_duration_s=1.0)
    base = {"n_hidden": 2, "epochs": 2, "scenario": pa.SCENARIO, "quick_courses": True, **pa._spec_params(spec)}
    out = {}
    for p in pa.PREDICTORS:
        out[p] = {m.name: m.value for m in pa._run(Trial(p, {"predictor": p, **base}))}
        assert {f"{s}_{k}" for s in ("left", "centre", "right")
                for k in ("spearman", "false_alarm_rate", "mean_output_in_range", "mean_output_far")} == set(out[p])
    # all steps of these short runs are > 1 m from anything ahead: no in-range steps at all
    assert all(np.isnan(v["centre_spearman"]) for v in out.values())
    const = constant_predictor(pa.dataset(spec).augmented().train, side="centre")
    assert out["constant"]["centre_mean_output_far"] == pytest.approx(const)
    assert out["constant"]["centre_false_alarm_rate"] == float(const < 0.7)
    nn = out["nearest-neighbour"]["centre_mean_output_far"]
    assert 0.1 <= nn <= 0.8  # an average of IR readings


def test_v3_trials_and_heldout_courses() -> None:
    from focalnav.experiments.proximity.avoidance import ENSEMBLE_NETS
    from focalnav.systems.proximity.approach import heldout_courses_v3

    quick, full = pa._trials_v3("quick"), pa._trials_v3("full")
    assert [t.key for t in full] == list(pa.PREDICTORS_V3) and "networks-v2" in pa.PREDICTORS_V3
    for t, prof in ((quick[0], ENSEMBLE_NETS["quick"]), (full[0], ENSEMBLE_NETS["full"])):
        assert {k: t.params[k] for k in prof} == prof and t.params["courses"] == "heldout-v3"
    assert pa._spec_from(full[0].params) == pa.V2_FULL_SPEC
    # the held-out set shares no course (start, heading, speed) with v2's, which are tuning data
    v3, v2 = heldout_courses_v3(), approach_courses(pa.SCENARIO)
    assert len(v3) == 18 and len(heldout_courses_v3(quick=True)) == 3
    assert not {(c.start, c.speed) for c in v3} & {(c.start, c.speed) for c in v2}
    assert not {c.speed for c in v3} & {c.speed for c in v2}


def test_v3_predictors_on_short_approaches(monkeypatch) -> None:
    courses = approach_courses(quick=True)
    runs = tuple(drive_approach(ApproachCourse(c.name, c.target, c.start, c.speed, 0.2)) for c in courses[:1])
    monkeypatch.setattr(pa, "heldout_approaches_v3", lambda quick, setup="v2", error=0: runs)
    spec = DatasetSpec(n_trials=1, n_train=1, min_duration_s=1.0, max_duration_s=1.0)
    base = {"n_hidden": 2, "epochs": 2, "samples": 2, "mirrored": True, "courses": "heldout-v3", "quick_courses": True,
            **pa._spec_params(spec)}
    out = {p: {m.name: m for m in pa._run_v3(Trial(p, {"predictor": p, **base}))} for p in pa.PREDICTORS_V3}
    assert all(len(v) == 12 for v in out.values())
    assert "mean of 4" in out["networks"]["left_spearman"].note  # 2 samples + their mirror twins
    assert "networks-v2.json" in out["networks-v2"]["left_spearman"].note
    const = constant_predictor(pa.dataset(spec).augmented().train, side="left")
    assert out["constant"]["left_mean_output_far"].value == pytest.approx(const)
    for p in ("networks", "networks-v2", "linear"):  # real outputs, not the constant
        assert out[p]["left_mean_output_far"].value != pytest.approx(const)


def test_heldout_courses_v3_are_pinned() -> None:
    # the held-out set as committed in 7365cc7 (before any predictor ran on it) and scored by the
    # full profile: a change here (or in test room v2's box layout) breaks the held-out claim
    from focalnav.systems.proximity.approach import heldout_courses_v3

    got = [(c.name, c.target, *(round(float(v), 4) for v in c.start), c.speed, c.length_m)
           for c in heldout_courses_v3()[:9]]
    assert got == [
        ("container/+8deg/0.9mps", "container", -2.0796, -0.2923, 0.1396, 0.9, 1.5),
        ("container/-8deg/0.9mps", "container", -2.0796, 0.2923, -0.1396, 0.9, 1.5),
        ("container/+25deg/0.9mps", "container", -1.9032, -0.8875, 0.4363, 0.9, 1.5),
        ("container/-25deg/0.9mps", "container", -1.9032, 0.8875, -0.4363, 0.9, 1.5),
        ("pass-right/0.9mps", "container", -2.2, 0.45, 0.0, 0.9, 3.0),
        ("pass-left/0.9mps", "container", -2.2, -0.45, 0.0, 0.9, 3.0),
        ("wall-south/0.9mps", "wall", -0.8, 0.3, -1.1708, 0.9, 2.1),
        ("wall-west/0.9mps", "wall", -1.0, -0.6, 2.7916, 0.9, 1.75),
        ("box-2/0.9mps", "box", 1.4, 0.6, -1.5708, 0.9, 1.4),
    ]
    # the 1.4 m/s half repeats the same starts
    assert [(c.start, c.length_m) for c in heldout_courses_v3()[9:]] == [
        (c.start, c.length_m) for c in heldout_courses_v3()[:9]]
    assert {c.speed for c in heldout_courses_v3()[9:]} == {1.4}


def test_v4_trials_and_heldout_courses_v4_are_pinned() -> None:
    # the held-out set as committed in b51cda1 (before any predictor ran on it): a change here (or
    # in test room v2's box layout) breaks the held-out claim of proximity-approach-v4
    from focalnav.experiments import registry
    from focalnav.systems.proximity.approach import heldout_courses_v3, heldout_courses_v4

    v4 = heldout_courses_v4()
    got = [(c.name, c.target, *(round(float(v), 4) for v in c.start), c.speed, c.length_m) for c in v4[:10]]
    assert got == [
        ("container/+4deg/0.8mps", "container", -1.8954, -0.1325, 0.0698, 0.8, 1.35),
        ("container/-4deg/0.8mps", "container", -1.8954, 0.1325, -0.0698, 0.8, 1.35),
        ("container/+18deg/0.8mps", "container", -1.807, -0.5871, 0.3142, 0.8, 1.35),
        ("container/-18deg/0.8mps", "container", -1.807, 0.5871, -0.3142, 0.8, 1.35),
        ("container-east/0.8mps", "container", 2.0, 0.08, 3.1416, 0.8, 1.4),
        ("cross-right/0.8mps", "container", -2.1, 0.7, -0.15, 0.8, 3.2),
        ("cross-left/0.8mps", "container", -2.1, -0.7, 0.15, 0.8, 3.2),
        ("wall-north-head-on/0.8mps", "wall", 0.6, 0.3, 1.5708, 0.8, 1.3),
        ("wall-east-skew/0.8mps", "wall", 0.9, -0.3, 0.12, 0.8, 1.65),
        ("box-1-south/0.8mps", "box", 1.6, -0.45, 1.5708, 0.8, 1.1),
    ]
    assert [(c.start, c.length_m) for c in v4[10:]] == [(c.start, c.length_m) for c in v4[:10]]
    assert {c.speed for c in v4[10:]} == {1.1} and len(heldout_courses_v4(quick=True)) == 3
    # no start or speed of the tuning sets (v2's courses, v3's held-out ones, now looked at)
    tuning = (*approach_courses(pa.SCENARIO), *heldout_courses_v3())
    assert not {c.start for c in v4} & {c.start for c in tuning}
    assert not {c.speed for c in v4} & {c.speed for c in tuning}
    full = pa._trials_v4("full")
    assert [t.key for t in full] == list(pa.PREDICTORS_V3) and {t.params["courses"] for t in full} == {"heldout-v4"}
    ids = {e.id for e in registry.all_experiments()}
    assert "proximity-approach-v4" in ids and "proximity-approach-v3" not in ids
