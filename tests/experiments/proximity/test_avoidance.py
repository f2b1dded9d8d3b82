"""proximity-avoidance-v6 (and v3's, v4's and v5's trial lists): trial lists, baseline trials with known outcomes and the figures."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.experiments.proximity import avoidance as pa


def test_trial_lists() -> None:
    quick = pa._trials("quick")
    assert len(quick) == 2 * 5 * 3 + 2 and len({t.key for t in quick}) == len(quick)
    assert {t.params["mode"] for t in quick} == {"networks", "oracle", "optic-flow", "ir-seeing", "none"}
    assert pa._spec_from(quick[0].params) == pa.V2_QUICK_SPEC
    # v3: the test room with its own textures; networks on chip set-up v2
    assert {t.params["scenario"] for t in quick} == {pa.FREE_ROAM, "proximity-test-room-v2"}
    assert pa._spec_from(pa._trials("full")[0].params) == pa.V2_FULL_SPEC
    assert sum(t.params["scenario"] == pa.FREE_ROAM for t in quick) == 2
    full = pa._trials("full")
    assert len(full) == 2 * 5 * 30 + 2 * 5
    assert sum(t.params["vehicle"] == "car" and t.params["mode"] == "networks"
               and t.params["scenario"] != pa.FREE_ROAM for t in full) == 30


def test_baseline_trials_and_figure(result_rows, tmp_path) -> None:
    """Start 1 heads at the container: the IR-dark-blind true IR and no reaction hit it (not a
    wall), the IR that sees it gets past; none of them reacts while it is > 1 m away."""
    quick = {t.key: t for t in pa._trials("quick")}
    out = {}
    for mode in ("oracle", "none", "ir-seeing"):
        trial = quick[f"rover/{mode}/01"]
        assert trial.seed == 1 and trial.params["duration_s"] == 6.0
        out[mode] = (trial, {m.name: m for m in pa._run_trial(trial)})
    oracle = out["oracle"][1]
    assert set(oracle) == {f"oracle_{k}" for k in ("container_collided", "wall_collided", "box_collided", "fp_lateral", "fp_heading",
                                                    "min_speed", "max_speed", "mean_speed", "passed")}
    assert oracle["oracle_container_collided"].value == 1.0 and oracle["oracle_wall_collided"].value == 0.0
    assert oracle["oracle_box_collided"].value == 0.0
    assert oracle["oracle_container_collided"].paper == 0.0 and "rover" in oracle["oracle_container_collided"].note
    assert out["none"][1]["none_container_collided"].value == 1.0
    seeing = out["ir-seeing"][1]
    assert seeing["irsee_container_collided"].value == 0.0 and seeing["irsee_passed"].value == 1.0
    for mode, (_, ms) in out.items():
        prefix = pa.MODE_PREFIX[mode]
        assert ms[f"{prefix}fp_lateral"].value < 0.01 and ms[f"{prefix}fp_heading"].value < 0.01
        assert ms[f"{prefix}mean_speed"].paper is None
    assert 0.6 < seeing["irsee_mean_speed"].value < 0.8
    rows = [row for t, ms in out.values()
            for row in result_rows(pa.EXPERIMENT.id, t.key, ms.values(), seed=t.seed, params=t.params)]
    figs = pa._figures(rows, tmp_path)
    assert [p.name for p in figs] == ["proximity-avoidance-fig9.png"] and figs[0].stat().st_size > 1000


def test_optic_flow_and_free_roam_trials(result_rows, tmp_path) -> None:
    quick = {t.key: t for t in pa._trials("quick")}
    flow = quick["car/optic-flow/00"]
    flow = type(flow)(key=flow.key, seed=0, params={**flow.params, "duration_s": 1.0})
    metrics = {m.name: m for m in pa._run_trial(flow)}
    assert "optic-flow balance" in metrics["flow_container_collided"].note
    assert metrics["flow_container_collided"].paper == 2 / 30 and metrics["flow_max_speed"].paper is None
    roam = quick["free-roam/rover/00"]
    roam = type(roam)(key=roam.key, seed=0, params={**roam.params, "mode": "oracle", "duration_s": 1.0})
    rm = {m.name: m for m in pa._run_trial(roam)}
    assert set(rm) == {"roam_collided", "roam_distance", "roam_time", "roam_hit_chair_leg", "roam_hit_low_step"}
    assert 0.0 < rm["roam_distance"].value < 1.0 and rm["roam_time"].value == pytest.approx(1.0, abs=0.03)
    rows = [row for t, ms in ((flow, metrics), (roam, rm))
            for row in result_rows(pa.EXPERIMENT.id, t.key, ms.values(), seed=0, params=t.params)]
    figs = pa._figures(rows, tmp_path)
    assert [p.name for p in figs] == ["proximity-avoidance-fig9.png", "proximity-free-roam.png"]


def test_object_kinds() -> None:
    from focalnav.systems.proximity.avoid import object_kind

    assert [object_kind(i) for i in (0, 11, 23, 40, 52, 61, 99)] == [
        "none", "wall", "box", "container", "chair leg", "low step", "other"]


def test_v4_trials_name_the_ensemble() -> None:
    full = pa._trials_v4("full")
    assert len(full) == 2 * 5 * 30 + 2 * 5
    assert all(t.params["samples"] == pa.ENSEMBLE_NETS["full"]["samples"] and t.params["mirrored"] for t in full)
    key = pa._key(full[0].params, full[0].seed)
    assert key[-4:] == (pa.ENSEMBLE_NETS["full"]["samples"], True, None, 1.0)
    assert key[5] == pa.ENSEMBLE_NETS["full"]["n_hidden"]
    # v3's trials (one network per sensor) keep their keys
    assert pa._key(pa._trials("full")[0].params, 0)[-4:] == (1, False, None, 1.0)


def test_v5_trials_use_the_heldout_seeds_and_the_car_threshold(monkeypatch) -> None:
    from focalnav.experiments import registry

    full, quick = pa._trials_v5("full"), pa._trials_v5("quick")
    assert len(full) == 2 * 5 * 30 + 2 * 5 and pa.HELDOUT_SEEDS_V5 == tuple(range(100, 130))
    approach = [t for t in full if t.params["scenario"] != pa.FREE_ROAM]
    assert {t.seed for t in approach} == set(pa.HELDOUT_SEEDS_V5)
    assert not {t.seed for t in full} & set(range(30))  # v4's seeds are tuning data
    assert {t.seed for t in quick if t.params["scenario"] != pa.FREE_ROAM} == {100, 101, 102}
    assert full[0].key == "car/networks/100" and len({t.key for t in full}) == len(full)
    assert pa._key(full[0].params, full[0].seed)[-2:] == (pa.CAR_REACT_M, pa.CAR_STEER_GAIN)
    # only the car's networks trials carry the car's rule (the others' params do not depend on it)
    ruled = {(t.params["vehicle"], t.params["mode"]) for t in full if "car_react_m" in t.params}
    assert ruled == {("car", "networks")}
    ids = {e.id for e in registry.all_experiments()}
    assert "proximity-avoidance-v6" in ids and not ids & {"proximity-avoidance-v4", "proximity-avoidance-v5"}
    # the threshold reaches the controller of the car's networks trials only
    seen = {}

    def fake(vehicle, models, **kw):
        seen[(vehicle, models if isinstance(models, str) else "networks")] = kw.get("config")
        return None

    monkeypatch.setattr(pa, "run_avoidance_trial", fake)
    monkeypatch.setattr(pa, "ensemble_avoidance_nets", lambda *a, **k: ("nets",))
    spec = pa.V2_QUICK_SPEC
    for vehicle, mode in (("car", "networks"), ("car", "oracle"), ("rover", "networks")):
        pa._run.__wrapped__(vehicle, mode, 100, 1.0, spec, 4, 10, pa.SCENARIO, 1, True, 0.83, 2.0)
    cfg = seen[("car", "networks")]
    assert cfg.react_m == 0.83 and (cfg.k_side_steer, cfg.k_centre_steer) == (4.0, 5.0)
    assert seen[("car", "oracle")] is None and seen[("rover", "networks")] is None


def test_v6_trials_use_new_heldout_seeds_and_the_car_turn_hold(monkeypatch) -> None:
    full, quick, v5 = pa._trials_v6("full"), pa._trials_v6("quick"), pa._trials_v5("full")
    assert len(full) == 2 * 5 * 30 + 2 * 5 and pa.HELDOUT_SEEDS_V6 == tuple(range(200, 230))
    # the held-out seeds share none with the tuning seeds (v2-v4's 0-29, v5's 100-129)
    assert {t.seed for t in full if t.params["scenario"] != pa.FREE_ROAM} == set(pa.HELDOUT_SEEDS_V6)
    assert not {t.seed for t in full} & (set(range(30)) | set(pa.HELDOUT_SEEDS_V5))
    assert {t.seed for t in quick if t.params["scenario"] != pa.FREE_ROAM} == {200, 201}
    assert len(quick) == 2 * 5 * 2 + 2
    assert pa.EXPERIMENT.id == "proximity-avoidance-v6" and pa.EXPERIMENT.trials is pa._trials_v6
    assert pa.CAR_HOLD_TURN is True
    # the hold (and v5's threshold and gains) only on the car's networks and free-roaming
    # trials: every other trial's params are v5's but for the seed
    ruled = {(t.params["vehicle"], t.params["mode"], t.params["scenario"]) for t in full if "car_hold_turn" in t.params}
    assert ruled == {("car", "networks", pa.SCENARIO), ("car", "networks", pa.FREE_ROAM)}
    by_key = {t.key.rsplit("/", 1)[0] + str(t.seed - 100): t.params for t in v5}
    for t in full:
        if "car_hold_turn" not in t.params:
            assert t.params == by_key[t.key.rsplit("/", 1)[0] + str(t.seed - 200)], t.key
    key = pa._key(full[0].params, full[0].seed)
    assert key[-4:] == (pa.CAR_REACT_M, pa.CAR_STEER_GAIN, 0.0, True)
    assert pa._key(v5[0].params, v5[0].seed)[-2:] == (pa.CAR_REACT_M, pa.CAR_STEER_GAIN)  # v5's keys stay
    # the rule reaches run_avoidance_trial of the car's networks trials only
    seen = {}

    def fake(vehicle, models, **kw):
        seen[(vehicle, models if isinstance(models, str) else "networks")] = (kw.get("side_margin_m"), kw.get("hold_turn"))
        return None

    monkeypatch.setattr(pa, "run_avoidance_trial", fake)
    monkeypatch.setattr(pa, "ensemble_avoidance_nets", lambda *a, **k: ("nets",))
    for vehicle, mode in (("car", "networks"), ("car", "oracle"), ("rover", "networks")):
        pa._run.__wrapped__(vehicle, mode, 200, 1.0, pa.V2_QUICK_SPEC, 4, 10, pa.SCENARIO, 1, True, 0.7, 2.0, 0.05, True)
    assert seen == {("car", "networks"): (0.05, True), ("car", "oracle"): (None, None),
                    ("rover", "networks"): (None, None)}


def test_figures_read_paths_stored_by_worker_trials(result_rows, tmp_path, monkeypatch) -> None:
    # with the cache on, a trial keeps its path, so the parent's figures need not rerun trials
    # that ran in worker processes (here: _run is made to fail after the trial)
    monkeypatch.setenv("FOCALNAV_CACHE_DIR", str(tmp_path / "cache"))
    trial = {t.key: t for t in pa._trials_v5("quick")}["rover/none/100"]
    trial = type(trial)(key=trial.key, seed=trial.seed, params={**trial.params, "duration_s": 0.5})
    ms = pa._run_trial(trial)
    a = pa._run(*pa._key(trial.params, trial.seed))

    def fail(*args):
        raise AssertionError("trial rerun")

    monkeypatch.setattr(pa, "_run", fail)
    got = pa._trial_path(trial.params, trial.seed)
    np.testing.assert_array_equal(got.trajectory, a.trajectory)
    assert (got.mode, got.vehicle, got.collided) == ("none", "rover", a.collided)
    rows = result_rows(pa.EXPERIMENT.id, trial.key, ms, seed=trial.seed, params=trial.params)
    assert [p.name for p in pa._figures(rows, tmp_path)] == ["proximity-avoidance-fig9.png"]
    # the entry's key names the path format's version; an unreadable or incomplete entry is rerun
    entry = pa._path_entry(pa._key(trial.params, trial.seed))
    assert f'"version": {pa.PATH_CACHE_VERSION}' in (entry / "key.json").read_text()
    monkeypatch.setattr(pa, "_run", lambda *args: "rerun")
    for bad in (b"not an npz", b"PK\x03\x04 truncated"):
        (entry / "path.npz").write_bytes(bad)
        assert pa._trial_path(trial.params, trial.seed) == "rerun"
    np.savez(entry / "path.npz", trajectory=a.trajectory)  # no collided / collision_object
    assert pa._trial_path(trial.params, trial.seed) == "rerun"


def test_a_box_hit_is_counted_as_a_box(monkeypatch) -> None:
    from focalnav.systems.proximity.avoid import AvoidanceTrial

    traj = np.array([[-2.5, 0.0, 0.0], [1.2, -1.1, -0.5]])
    trial = next(t for t in pa._trials_v6("quick") if t.key == "car/ir-seeing/200")
    for obj, kind in ((21, "box"), (12, "wall"), (40, "container"), (0, None)):
        a = AvoidanceTrial(vehicle="car", mode="ir-seeing", seed=200, collided=obj > 0, collision_object=obj,
                           min_speed=1.0, max_speed=1.0, mean_speed=1.0, passed=True, trajectory=traj,
                           timestamps=np.array([0.0, 0.02]), readings=np.zeros((2, 3)), start=(-2.5, 0.0, 0.0),
                           scenario=pa.SCENARIO)
        monkeypatch.setattr(pa, "_run", lambda *key, a=a: a)
        ms = {m.name: m.value for m in pa._run_trial(trial)}
        hits = {k for k in ("container", "wall", "box") if ms[f"irsee_{k}_collided"] == 1.0}
        assert hits == ({kind} if kind else set()), obj
