"""VO-failure patch classifiers: CNN (PyTorch extra), baselines, metrics, model files."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.errors import ConfigError, InputError
from focalnav.learn.vofail_cnn import (
    CNNConfig,
    augment_batch,
    classification_metrics,
    fit_logistic,
    load_cnn,
    majority_predict,
    oversample,
    texture_features,
    train_cnn,
)


def test_cnn_learns_texture_and_round_trips(tmp_path, vofail_patches):
    pytest.importorskip("torch")
    x, y = vofail_patches(160, 0, 0.3)
    xt, yt = vofail_patches(100, 1, 0.3)
    cfg = CNNConfig(width=8, cardinality=2, blocks=1, epochs=12, lr=3e-3, batch_size=32, seed=0)
    model = train_cnn(x, y, xt, yt, cfg)
    assert len(model.train_loss) == 12 and model.train_loss[-1] < model.train_loss[0]
    p = model.predict_proba(xt)
    m = classification_metrics(yt, p)
    assert m["accuracy"] > 0.9 and m["balanced_accuracy"] > 0.9
    again = train_cnn(x, y, xt, yt, cfg)  # seeded: same weights bit for bit
    np.testing.assert_array_equal(again.predict_proba(xt), p)
    path = model.save(tmp_path / "m.npz")
    loaded = load_cnn(path)
    np.testing.assert_array_equal(loaded.predict_proba(xt), p)
    assert loaded.config == cfg and loaded.patch_shape == (8, 24)
    with pytest.raises(InputError, match="patches must be"):
        model.predict_proba(np.zeros((2, 9, 24)))


def test_corrupt_or_missing_model_file(tmp_path):
    bad = tmp_path / "bad.npz"
    for junk in (b"not a zip", b'{"format": "json"}', b"\x93NUMPY" + bytes(40)):
        bad.write_bytes(junk)
        with pytest.raises(InputError, match="not an NPZ archive") as err:
            load_cnn(bad)
        assert "pickle" not in str(err.value)
    with pytest.raises(InputError, match="is a folder"):
        load_cnn(tmp_path)
    truncated = tmp_path / "truncated.npz"
    np.savez(truncated, a=np.zeros(300))
    truncated.write_bytes(truncated.read_bytes()[:150])
    with pytest.raises(InputError, match="model file"):
        load_cnn(truncated)
    with pytest.raises(InputError, match="does not exist"):
        load_cnn(tmp_path / "none.npz")
    other = tmp_path / "other.npz"
    np.savez(other, a=np.zeros(3))
    with pytest.raises(InputError, match="corrupt"):
        load_cnn(other)


def test_baselines_and_metrics(vofail_patches):
    x, y = vofail_patches(200, 2, 0.3)
    xt, yt = vofail_patches(200, 3, 0.3)
    lm = fit_logistic(texture_features(x), y)
    m = classification_metrics(yt, lm.predict_proba(texture_features(xt)))
    assert m["balanced_accuracy"] > 0.95
    maj = majority_predict(y, len(yt))
    assert not maj.any()  # 30 % good: the majority says poor
    mm = classification_metrics(yt, maj.astype(float))
    assert mm["balanced_accuracy"] == 0.5 and mm["accuracy"] == pytest.approx(1 - yt.mean())
    assert mm["tp"] == 0 and mm["tn"] == int((~yt).sum())
    perfect = classification_metrics(np.array([True, False, True]), np.array([0.9, 0.1, 0.8]))
    assert perfect["roc_auc"] == 1.0 and perfect["accuracy"] == 1.0
    with pytest.raises(InputError, match="p_good"):
        classification_metrics(yt, np.full(len(yt), np.nan))
    with pytest.raises(InputError, match="patches"):
        texture_features(np.zeros((3, 8)))


def test_oversampling_balances_with_noise(vofail_patches):
    x, y = vofail_patches(100, 4, 0.3)
    xo, yo = oversample(x.astype(np.float32), y, np.random.default_rng(0), 4.0)
    assert yo.sum() == (~yo).sum() == (~y).sum()
    extra = xo[len(x):]
    assert not any(np.array_equal(e, xi) for e in extra[:5] for xi in x.astype(np.float32))


def test_config_and_input_checks():
    with pytest.raises(ConfigError, match="lr"):
        CNNConfig(lr=0.0)
    with pytest.raises(InputError, match="multiple of cardinality"):
        CNNConfig(width=10, cardinality=4)
    with pytest.raises(InputError, match="y_train"):
        train_cnn(np.zeros((4, 8, 8)), np.zeros(3, bool))


def test_model_info_round_trips_and_old_files_load_unknown(tmp_path, tiny_vofail_cnn, vofail_patches):
    import json

    from focalnav.learn.vofail_cnn import ModelInfo, load_cnn, patch_statistics, summarise_patches

    x, _ = vofail_patches(160, 0)
    summary = summarise_patches(x)
    # against an independent computation: numpy std / percentiles, scipy.ndimage-free gradients
    xf = x.astype(np.float64)
    grad = np.sqrt(((xf[:, :-1, 1:] - xf[:, :-1, :-1]) ** 2 + (xf[:, 1:, :-1] - xf[:, :-1, :-1]) ** 2).mean(axis=(1, 2)))
    np.testing.assert_allclose(patch_statistics(x)[:, 2], grad, rtol=1e-9)
    assert summary["std"]["p50"] == pytest.approx(np.median(xf.std(axis=(1, 2))), abs=1e-4)
    assert summary["mean"]["p99"] == pytest.approx(np.percentile(xf.mean(axis=(1, 2)), 99), abs=1e-4)
    info = ModelInfo(label="local", label_definition="good = ...", image_hw=(240, 320),
                     camera={"f_px": 160.0, "pp_px": [159.5, 119.5], "height_m": 1.4, "pitch_deg": 8.0,
                             "baseline_m": 0.24}, training_courses=(1, 2, 3), profile="full", data_summary=summary)
    path = tiny_vofail_cnn.with_info(info).save(tmp_path / "m.npz")
    again = load_cnn(path)
    assert again.info == info and not again.info.is_smoke
    # a format-1 file (no info) loads with every field unknown
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(bytes(arrays["__header__"]).decode())
    del header["info"]
    header["format"] = "focalnav-vofail-cnn-1"
    arrays["__header__"] = np.frombuffer(json.dumps(header).encode(), np.uint8)
    np.savez(tmp_path / "old.npz", **arrays)
    old = load_cnn(tmp_path / "old.npz")
    assert old.info == ModelInfo() and old.info.profile == "unknown" and old.info.data_summary is None
    np.testing.assert_array_equal(old.predict_proba(x[:5]), again.predict_proba(x[:5]))
    # a malformed record is refused, naming the file and the field
    header = {**header, "format": "focalnav-vofail-cnn-2", "info": {**info.as_dict(), "colour": "blue"}}
    arrays["__header__"] = np.frombuffer(json.dumps(header).encode(), np.uint8)
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(InputError, match=r"bad\.npz.*unknown keys \['colour'\]"):
        load_cnn(tmp_path / "bad.npz")
    # a malformed config field (v6's jitters included) is refused, naming the file and the field
    good = {**header, "info": info.as_dict()}
    for field, value in (("training_courses", [True]), ("image_hw", [240, 0]), ("image_hw", [True, 320])):
        arrays["__header__"] = np.frombuffer(json.dumps({**good, "info": {**good["info"], field: value}}).encode(),
                                             np.uint8)
        np.savez(tmp_path / "info.npz", **arrays)
        with pytest.raises(InputError, match=rf"info\.npz: model info {field} must be"):
            load_cnn(tmp_path / "info.npz")
    for field, value, why in (("offset_jitter", -5.0, "must be >= 0"), ("offset_jitter", "abc", "expected a number"),
                              ("gamma_jitter", None, "expected a number"), ("gain_jitter", True, "expected a number"),
                              ("colour", 1, "unknown config key colour")):
        arrays["__header__"] = np.frombuffer(json.dumps({**good, "config": {**good["config"], field: value}}).encode(),
                                             np.uint8)
        np.savez(tmp_path / "cfg.npz", **arrays)
        with pytest.raises(InputError, match=rf"cfg\.npz: config .*{why}"):
            load_cnn(tmp_path / "cfg.npz")
    header["info"] = {**info.as_dict(), "data_summary": {"mean": {"p1": 5.0, "p99": 1.0}}}
    arrays["__header__"] = np.frombuffer(json.dumps(header).encode(), np.uint8)
    np.savez(tmp_path / "bad2.npz", **arrays)
    with pytest.raises(InputError, match=r"bad2\.npz.*data_summary is malformed"):
        load_cnn(tmp_path / "bad2.npz")
    with pytest.raises(InputError, match="ModelInfo"):
        tiny_vofail_cnn.with_info({"profile": "full"})


def test_early_stopping_keeps_the_best_validation_epoch_and_round_trips(tmp_path, vofail_patches):
    pytest.importorskip("torch")
    x, y = vofail_patches(120, 0, 0.3)
    xv, yv = vofail_patches(80, 1, 0.3)
    cfg = CNNConfig(width=8, cardinality=2, blocks=1, epochs=4, lr=3e-3, batch_size=32, seed=0, augment=True,
                    cosine_lr=True, keep_best=True)
    model = train_cnn(x, y, xv, yv, cfg)
    bal = np.array(model.val_balanced_accuracy)
    assert len(bal) == 4 and model.kept_epoch == int(np.argmax(bal)) + 1  # first best on ties
    # the kept weights are that epoch's: they score its validation balanced accuracy again
    assert classification_metrics(yv, model.predict_proba(xv))["balanced_accuracy"] == pytest.approx(bal.max())
    loaded = load_cnn(model.save(tmp_path / "m.npz"))
    assert loaded.kept_epoch == model.kept_epoch and loaded.val_balanced_accuracy == pytest.approx(tuple(bal))
    last = train_cnn(x, y, xv, yv, CNNConfig(width=8, cardinality=2, blocks=1, epochs=2, lr=3e-3, batch_size=32))
    assert last.kept_epoch == 2  # without keep_best: the last epoch


def test_augment_batch_scales_each_patch_then_flips_about_half():
    x = np.random.default_rng(3).uniform(0, 255, (400, 4, 6)).astype(np.float32)
    got = augment_batch(x, np.random.default_rng(7), 0.2)
    # by hand, per patch, from the same draws (400 gains, then 400 flips)
    r = np.random.default_rng(7)
    gains, flips = r.uniform(0.8, 1.2, 400).astype(np.float32), r.random(400) < 0.5
    for k in range(400):
        want = np.clip(x[k] * gains[k], 0, 255)
        np.testing.assert_array_equal(got[k], np.fliplr(want) if flips[k] else want)
    assert got.dtype == np.float32 and got.max() <= 255 and 150 < flips.sum() < 250
    assert 0.8 <= gains.min() and gains.max() <= 1.2 and np.ptp(gains) > 0.35
    assert not np.shares_memory(got, x) and (x >= 0).all()  # the input is left alone
    np.testing.assert_array_equal(augment_batch(x, np.random.default_rng(7), 0.0)[~flips], x[~flips])
    # with the v6 jitters off (the defaults) the generator is left where v5's two draws leave it, so the
    # following batches and epochs are v5's too
    after = np.random.default_rng(7)
    augment_batch(x, after, 0.2, offset_jitter=0.0, gamma_jitter=0.0)
    assert after.bit_generator.state == r.bit_generator.state


def test_augment_batch_photometric_jitter_matches_a_per_patch_formula():
    x = np.random.default_rng(4).uniform(0, 255, (300, 3, 5)).astype(np.float32)
    got = augment_batch(x, np.random.default_rng(9), 0.3, offset_jitter=20.0, gamma_jitter=0.5)
    # by hand, per patch, in float64 from the same draws (gains, offsets, gammas, then flips)
    r = np.random.default_rng(9)
    gains = r.uniform(0.7, 1.3, 300).astype(np.float32)
    offs = r.uniform(-20.0, 20.0, 300).astype(np.float32)
    gam = np.exp(r.uniform(-np.log(1.5), np.log(1.5), 300)).astype(np.float32)
    flips = r.random(300) < 0.5
    for k in range(300):
        want = np.clip(255.0 * (x[k].astype(float) / 255.0) ** float(gam[k]) * float(gains[k]) + float(offs[k]), 0, 255)
        np.testing.assert_allclose(got[k], np.fliplr(want) if flips[k] else want, atol=1e-3)
    assert got.dtype == np.float32 and np.ptp(offs) > 35 and 1 / 1.5 <= gam.min() and gam.max() <= 1.5
    assert gam.min() < 0.75 and gam.max() > 1.35  # the gamma range is used, not a constant
    assert not np.shares_memory(got, x)


def test_ensemble_flip_average_grouped_early_stopping_and_round_trip(tmp_path, vofail_patches):
    pytest.importorskip("torch")
    from dataclasses import replace

    from focalnav.learn.vofail_cnn import TrainedCNN, group_balanced_accuracy

    x, y = vofail_patches(96, 0, 0.3)
    xv, yv = vofail_patches(60, 1, 0.3)
    groups = np.repeat([7, 8], 30)
    cfg = CNNConfig(width=8, cardinality=2, blocks=1, epochs=3, lr=3e-3, batch_size=32, seed=0, augment=True,
                    keep_best=True, min_epoch=2, members=2, flip_average=True)
    model = train_cnn(x, y, xv, yv, cfg, val_groups=groups)
    assert len(model.members) == 1 and len(model.member_kept_epochs) == 2
    assert all(2 <= k <= 3 for k in model.member_kept_epochs) and model.kept_epoch == model.member_kept_epochs[0]
    # member 0 is the single network of the same seed, trained the same way
    single = train_cnn(x, y, xv, yv, replace(cfg, members=1, flip_average=False), val_groups=groups)
    np.testing.assert_array_equal(single.state["0.weight"], model.state["0.weight"])
    # p(good) = mean over members and mirrors, recomputed by hand from the single networks
    one = replace(cfg, members=1, flip_average=False)
    nets = [TrainedCNN(one, st, model.patch_shape, (), ()) for st in (model.state, *model.members)]
    want = np.mean([n.predict_proba(v) for n in nets for v in (xv, xv[:, :, ::-1])], axis=0)
    np.testing.assert_allclose(model.predict_proba(xv), want, rtol=1e-6, atol=1e-7)
    loaded = load_cnn(model.save(tmp_path / "ens.npz"))
    np.testing.assert_array_equal(loaded.predict_proba(xv), model.predict_proba(xv))
    assert loaded.member_kept_epochs == model.member_kept_epochs
    # grouped balanced accuracy: the mean over groups; group 7 all rated good (0.5), group 8 right (1.0)
    p = np.r_[np.full(30, 0.9), np.where(yv[30:], 0.9, 0.1)]
    assert yv[:30].any() and not yv[:30].all() and yv[30:].any() and not yv[30:].all()
    assert group_balanced_accuracy(yv, p, groups) == pytest.approx(0.75)
    assert group_balanced_accuracy(yv, p, None) == pytest.approx(classification_metrics(yv, p)["balanced_accuracy"])
    with pytest.raises(InputError, match="val_groups"):
        train_cnn(x, y, xv, yv, cfg, val_groups=groups[:10])
    # a file whose member count disagrees with its config is refused
    bad = replace(model, members=())
    with pytest.raises(InputError, match="ensemble members"):
        load_cnn(bad.save(tmp_path / "bad.npz"))
