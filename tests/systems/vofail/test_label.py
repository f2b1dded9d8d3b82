"""Labelling a user's own VO run (focalnav.systems.vofail.label) on a synthetic drift and on the
TUM freiburg1_xyz rgbdslam / ground-truth pair with generated images."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from focalnav.core.errors import InputError
from focalnav.systems.vofail.label import label_own_run, write_own_run_labels

REAL = Path("/work/shared/data/real/trajectories")


def _tum(path: Path, t: np.ndarray, xyz: np.ndarray) -> Path:
    rows = [f"{a:.6f} {p[0]:.9f} {p[1]:.9f} {p[2]:.9f} 0 0 0 1" for a, p in zip(t, xyz, strict=True)]
    path.write_text("# t tx ty tz qx qy qz qw\n" + "\n".join(rows) + "\n")
    return path


def _images(folder: Path, stamps: np.ndarray, seed: int = 0) -> Path:
    folder.mkdir()
    rng = np.random.default_rng(seed)
    for t in stamps:
        Image.fromarray(rng.integers(0, 256, (64, 128), dtype=np.uint8)).save(folder / f"{t:.6f}.png")
    return folder


@pytest.fixture
def drift(tmp_path: Path):
    """20 m straight, 0.1 m per frame at 10 Hz; the VO overestimates distance by 10 %."""
    t = np.arange(200) * 0.1
    x = np.arange(200) * 0.1
    ref = _tum(tmp_path / "gt.txt", t, np.column_stack([x, 0 * x, 0 * x]))
    vo = _tum(tmp_path / "vo.txt", t, np.column_stack([1.1 * x, 0 * x, 0 * x]))
    return t, x, ref, vo, _images(tmp_path / "img", t[::2])


def test_labels_of_a_synthetic_drift_match_a_hand_computation(drift, tmp_path: Path) -> None:
    t, x, ref, vo, img = drift
    lab = label_own_run(vo, ref, img, align="none", restart_m=1.0, good_m=0.5, window_m=2.0, local_good_m=0.25,
                        lead_m=1.0, patch_hw=(8, 32), row_fraction=0.5)
    # hand computation: error since anchor a is 0.1 (x_k - x_a); restart when it exceeds 1 m
    expect, anchor, restarts = np.zeros(len(x)), 0, 0
    for k in range(len(x)):
        e = 0.1 * (x[k] - x[anchor])
        if e > 1.0:
            anchor, restarts, e = k, restarts + 1, 0.0
        expect[k] = e
    assert lab.restarts == restarts == 1
    src = np.arange(0, 200, 2)
    tgt = src + 10  # 1 m later
    keep = tgt < 200
    np.testing.assert_allclose(lab.stamp_s, t[src[keep]], atol=1e-9)
    np.testing.assert_allclose(lab.target_stamp_s, t[tgt[keep]], atol=1e-9)
    np.testing.assert_allclose(lab.error_since_restart_m, expect[tgt[keep]], atol=1e-6)
    np.testing.assert_array_equal(lab.good_since_restart, expect[tgt[keep]] < 0.5)
    local = np.where(x[tgt[keep]] >= 2.0 - 1e-9, 0.2, np.nan)  # 10 % of the 2 m window
    np.testing.assert_allclose(lab.error_local_m, local, atol=1e-6)
    assert lab.good_local.sum() == np.isfinite(local).sum()  # 0.2 < 0.25 everywhere it is defined
    assert any("no local label" in w for w in lab.warnings) and any("less than 1 m before the end" in w
                                                                      for w in lab.warnings)
    assert any("local label is one class only (good)" in w for w in lab.warnings)
    # the patch is the image's centre band, cut from the file as it is
    first = np.asarray(Image.open(img / f"{t[0]:.6f}.png"))
    np.testing.assert_array_equal(lab.patches[0], first[28:36, 48:80])
    # sim3 on a straight line cannot fix the rotation: refused with the way out named
    with pytest.raises(InputError, match=r"collinear.*--align none"):
        label_own_run(vo, ref, img, lead_m=1.0, patch_hw=(8, 32))
    # on a curve, sim3 removes a pure scale (and offset) error: the VO then agrees with the reference
    curve = np.column_stack([5 * np.sin(x / 5), 5 * (1 - np.cos(x / 5)), 0 * x])
    ref_c, vo_c = _tum(tmp_path / "gt_c.txt", t, curve), _tum(tmp_path / "vo_c.txt", t, 0.5 * curve + 3.0)
    aligned = label_own_run(vo_c, ref_c, img, restart_m=1.0, good_m=0.5, window_m=2.0, lead_m=1.0,
                            patch_hw=(8, 32))
    assert aligned.restarts == 0 and aligned.error_since_restart_m.max() < 1e-6
    npz, _js = write_own_run_labels(lab, tmp_path / "out")
    with np.load(npz) as z:
        np.testing.assert_array_equal(z["good_local"], lab.good_local)
        assert z["patches"].shape == (len(lab), 8, 32) and z["image_names"][0] == f"{t[0]:.6f}.png"
    with pytest.raises(InputError, match="exists"):
        write_own_run_labels(lab, tmp_path / "out")
    write_own_run_labels(lab, tmp_path / "out", overwrite=True)


def test_bad_inputs_are_named(drift, tmp_path: Path) -> None:
    _t, _x, ref, vo, img = drift
    with pytest.raises(InputError, match="does not exist or is not a folder"):
        label_own_run(vo, ref, tmp_path / "none")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="holds no images"):
        label_own_run(vo, ref, tmp_path / "empty")
    Image.fromarray(np.zeros((64, 128), np.uint8)).save(img / "frame.png")
    with pytest.raises(InputError, match=r"frame\.png: image file names must be their timestamps"):
        label_own_run(vo, ref, img)
    (img / "frame.png").unlink()
    bad = tmp_path / "bad.txt"
    bad.write_text("0.0 1 2 3 0 0 0\n")
    with pytest.raises(InputError, match=r"bad\.txt:1: TUM lines need 8 numbers"):
        label_own_run(bad, ref, img)
    with pytest.raises(InputError, match="smaller than a patch"):
        label_own_run(vo, ref, img, align="none", lead_m=1.0, patch_hw=(100, 32))
    with pytest.raises(InputError, match="lead_m"):
        label_own_run(vo, ref, img, lead_m=float("nan"))


@pytest.mark.skipif(not (REAL / "freiburg1_xyz-rgbdslam.txt").is_file(), reason=f"real trajectories not in {REAL}")
def test_freiburg1_xyz_rgbdslam_against_ground_truth(tmp_path: Path) -> None:
    from focalnav.core.trajectory import associate, read_poses, umeyama

    vo_path, gt_path = REAL / "freiburg1_xyz-rgbdslam.txt", REAL / "freiburg1_xyz-groundtruth.txt"
    vo, gt = read_poses(vo_path), read_poses(gt_path)
    img = _images(tmp_path / "img", vo.timestamps[::20])
    # a hand-held 1.5 m sequence: thresholds scaled down to centimetres so both classes occur
    lab = label_own_run(vo_path, gt_path, img, restart_m=0.2, good_m=0.02, window_m=0.3, local_good_m=0.02,
                        lead_m=0.1, patch_hw=(8, 32))
    assert len(lab) > 10 and 0 < lab.good_since_restart.mean() < 1
    # oracle for the first patch (its target lies ~0.1 m into the run, before any restart): the
    # sim3-fitted VO re-anchored at the first pose, computed here with numpy from the raw files
    from focalnav.core.geometry import matrix_from_quat_wxyz

    gi, vi = associate(gt, vo, max_dt=0.02)
    o = np.argsort(gt.timestamps[gi], kind="stable")
    gi, vi = gi[o], vi[o]
    r, tr, c = umeyama(vo.positions_xyz[vi], gt.positions_xyz[gi], with_scale=True)
    est = c * vo.positions_xyz[vi] @ r.T + tr
    k = int(np.flatnonzero(np.abs(gt.timestamps[gi] - lab.target_stamp_s[0]) < 1e-6)[0])
    assert k > 0
    ra = r @ matrix_from_quat_wxyz(vo.quat_wxyz[vi[0]])
    ga = matrix_from_quat_wxyz(gt.quat_wxyz[gi[0]])
    p = gt.positions_xyz[gi[0]] + ga @ ra.T @ (est[k] - est[0])
    assert lab.error_since_restart_m[0] == pytest.approx(np.linalg.norm(p - gt.positions_xyz[gi[k]]), abs=1e-9)
