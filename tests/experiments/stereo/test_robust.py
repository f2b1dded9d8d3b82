"""stereo-robust-v5: held-out seeds fixed and disjoint from the tuning ones, every condition
and baseline present, the counts behind the metrics; the quick profile's smoke run (slow)."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.experiments.registry import get as get_experiment
from focalnav.experiments.stereo import robust


def test_held_out_seeds_are_fixed_and_disjoint() -> None:
    # fixed (and committed) before any run of v2 / v3 / v4: do not change
    assert robust.HELD_OUT_SEEDS_V2 == (300, 301, 302, 303, 304)
    assert robust.HELD_OUT_SEEDS_V3 == (400, 401, 402, 403, 404)
    assert robust.HELD_OUT_SEEDS_V4 == (500, 501, 502, 503, 504)
    assert robust.HELD_OUT_SEEDS_V5 == (600, 601, 602, 603, 604)
    assert not set(robust.HELD_OUT_SEEDS_V5) & set(robust.TUNING_SEEDS_V5)
    assert set(robust.TUNING_SEEDS_V5) >= set(robust.TUNING_SEEDS_V4) | set(robust.HELD_OUT_SEEDS_V4)
    assert not set(robust.HELD_OUT_SEEDS_V3) & set(robust.TUNING_SEEDS_V3)
    assert not set(robust.HELD_OUT_SEEDS_V4) & set(robust.TUNING_SEEDS_V4)
    assert set(robust.TUNING_SEEDS_V4) >= set(robust.HELD_OUT_SEEDS) | set(robust.TUNING_SEEDS) | set(
        robust.HELD_OUT_SEEDS_V2) | set(robust.HELD_OUT_SEEDS_V3)
    exp = get_experiment("stereo-robust-v5")
    full = exp.trials("full")
    assert len(full) == len(robust.HELD_OUT_SEEDS_V5) * len(robust.CONDITIONS)
    assert {t.seed for t in full} == set(robust.HELD_OUT_SEEDS_V5)
    assert {"match-norm", "match-norm-0.97", "nprod", "always-go", "vdisp-sgbm", "plane",
            "match-norm-or-plane", "plane-fill", "match-norm-or-plane-fill"} <= set(robust.METHODS)
    quick = exp.trials("quick")
    assert {t.seed for t in quick} <= set(robust.HELD_OUT_SEEDS_V5) and len(quick) == 1
    both = robust.CONDITIONS["both"]
    assert both["roll_deg"] and both["pitch_deg"] and both["right_gain"] != 1 and both["right_offset"]
    assert len(robust.frame_times(robust.FULL_STEP)) == 39 and robust.frame_times(0.2)[-1] < 15.5


def test_counts_split_frames_by_coverage() -> None:
    frac = np.array([0.0, 0.0, 0.05, 0.12, 0.15, 0.4, 0.9])
    flagged = np.array([True, False, True, True, False, True, False])
    c = robust._counts(flagged, frac)
    # 0 and 0.0: clear (one flagged); 0.05 not scored; 0.12, 0.15, 0.4, 0.9 obstacle frames
    assert c == {"tp": 2, "fp": 1, "fn": 2, "tn": 1, "big": 3, "big_missed": 2}
    m = {x.name: x.value for x in robust._region_metrics("a/b", c)}
    assert m["a/b/f1"] == pytest.approx(2 * 2 / (2 * 2 + 1 + 2))
    assert m["a/b/miss15"] == pytest.approx(2 / 3) and m["a/b/false_alarm"] == 0.5


@pytest.mark.slow
def test_quick_trial_runs_and_the_do_nothing_baseline_scores_as_it_must() -> None:
    import dataclasses

    exp = get_experiment("stereo-robust-v5")
    (trial,) = exp.trials("quick")
    # every other quick frame (10 of 20, a frame every 1.6 s): the same trial code, half the renders
    trial = dataclasses.replace(trial, params={**trial.params, "step": 1.6})
    metrics = exp.run_trial(trial)
    m = {x.name: x.value for x in metrics}
    # the report's stereo headline: the default score's pooled miss rate on large obstacles, alone
    assert {x.name for x in metrics if x.headline} == {"match-norm/all/miss15"}
    assert next(x for x in metrics if x.headline).headline == robust.HEADLINE
    # the 10 frames hold obstacle sub-region frames (3 here), so the checks below are not vacuous
    assert m["always-go/all/fn"] > 0 and m["always-go/all/tn"] > 0
    for name in ("left-front", "front", "right-front", "all"):
        assert m[f"always-go/{name}/false_alarm"] == 0
        if m[f"always-go/{name}/tp"] + m[f"always-go/{name}/fn"] > 0:
            assert m[f"always-go/{name}/miss"] == 1.0
        # every method is scored on the same frames
        n = {meth: sum(m[f"{meth}/{name}/{k}"] for k in ("tp", "fp", "fn", "tn")) for meth in robust.METHODS}
        assert len(set(n.values())) == 1
        # the OR of two detectors flags at least what each flags
        for fused, vdisp in (("match-norm-or-vdisp", "vdisp-sgbm"), ("match-norm-or-vdisp-half", "vdisp-half"),
                             ("match-norm-or-plane", "plane"), ("match-norm-or-plane-fill", "plane-fill")):
            assert m[f"{fused}/{name}/tp"] >= max(m[f"match-norm/{name}/tp"], m[f"{vdisp}/{name}/tp"])
    # the per-kind counts split the frames with a large obstacle (each has one dominant obstacle)
    for meth in robust.METHODS:
        kinds = [m[f"{meth}/kind-{k}/big"] for k in robust.OBSTACLE_KINDS]
        assert sum(kinds) == m[f"{meth}/all/big"]
        assert sum(m[f"{meth}/kind-{k}/big_missed"] for k in robust.OBSTACLE_KINDS) == m[f"{meth}/all/big_missed"]
    assert m["always-go/all/big"] > 0
    for name in ("left-front", "front", "right-front"):
        assert 0.5 < m[f"match-norm/{name}/threshold"] <= 1.0 and np.isfinite(m[f"match/{name}/threshold"])
    assert m["fit_matches"] > 100


def test_pooled_table_sums_seeds_and_refuses_bad_input(tmp_path) -> None:
    from types import SimpleNamespace

    # two seeds of one condition: counts of match-norm's front sub-region and its pooled "all"
    def rows(seed: int, c: dict[str, int]) -> list[SimpleNamespace]:
        return [SimpleNamespace(metric=f"match-norm/{region}/{k}", trial_key=f"both/seed{seed}", value=float(v))
                for region in ("front", "all") for k, v in c.items()] + [
            SimpleNamespace(metric="match-norm/front/threshold", trial_key=f"both/seed{seed}", value=0.98)]

    got = rows(400, {"tp": 3, "fp": 1, "fn": 1, "tn": 9, "big": 2, "big_missed": 1}) + rows(
        401, {"tp": 1, "fp": 0, "fn": 3, "tn": 10, "big": 3, "big_missed": 2})
    assert robust.pooled(got)[("both", "match-norm", "front")] == {
        "tp": 4, "fp": 1, "fn": 4, "tn": 19, "big": 5, "big_missed": 3}
    # F1 = 2 * 4 / (8 + 1 + 4); false alarm 1/20; miss 4/8; miss on >= 15 % 3/5
    assert robust.markdown_table(got, "front").splitlines()[2] == (
        "| both | match-norm | 0.62 | 0.050 (1/20) | 0.50 (4/8) | 0.60 (3/5) |")
    kind_rows = [SimpleNamespace(metric=f"match-norm/kind-kerb/{k}", trial_key=f"{c}/seed{seed}", value=float(v))
                 for seed, c in ((600, "both"), (601, "pose")) for k, v in (("big", 4), ("big_missed", 3))]
    table = robust.kinds_table(kind_rows).splitlines()
    assert table[0].startswith("| method | crossing |") and table[2] == "| match-norm | - | - | - | - | 6/8 | - |"
    with pytest.raises(InputError, match="sub-region 'frnt'"):
        robust.markdown_table(got, "frnt")
    for argv in ([str(tmp_path)], [str(tmp_path), "frnt"], []):
        with pytest.raises(SystemExit) as exc:
            robust.main(argv)
        assert exc.value.code == 2
