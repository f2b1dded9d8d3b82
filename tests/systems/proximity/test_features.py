from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.core.geometry import FORWARD_CAM2BODY, Pose, rot_z
from focalnav.ppa.chip import ChipConfig
from focalnav.systems.proximity.features import (
    STAGES,
    ProximityFeatureConfig,
    ProximityFeatures,
    extract_features,
    feature_names,
    mask_features,
    mirror,
)
from focalnav.world.camera import Camera
from focalnav.world.render import render
from focalnav.world.scene import Box, GroundPlane, Lighting, Material, Scene

CAM = Camera(256, 256, 60.0)


def _room(extra: tuple = ()) -> Scene:
    wall = Material(texture="brick", texture_scale_m=1.0, albedo=0.8)
    prims = (GroundPlane(material=Material(texture="gravel", texture_scale_m=1.0, albedo=0.5)),
             Box((6.0, 0.0, 1.0), (0.2, 12.0, 2.0), material=wall, object_id=10),
             Box((0.0, 6.0, 1.0), (12.0, 0.2, 2.0), material=wall, object_id=11),
             Box((0.0, -6.0, 1.0), (12.0, 0.2, 2.0), material=wall, object_id=12),
             Box((3.0, 2.0, 0.4), (0.6, 0.6, 0.8), material=Material(texture="checker", texture_scale_m=0.3), object_id=20),
             Box((3.5, -1.5, 0.3), (0.5, 0.7, 0.6), material=Material(texture="noise", texture_scale_m=0.4), object_id=21))
    return Scene(prims + tuple(extra), Lighting(ambient=0.6, sun=0.4, sky=0.5))


def _frames(poses: list[Pose], scene_at=None) -> list[np.ndarray]:
    out = []
    for k, body in enumerate(poses):
        scene = scene_at(k) if scene_at else _room()
        cam2world = body.compose(Pose(FORWARD_CAM2BODY, [0.0, 0.0, 0.15]))
        out.append(render(scene, CAM, cam2world).irradiance)
    return out


def test_vector_layout_names_mirror_and_masks() -> None:
    names = feature_names()
    assert len(names) == 40 and names[0] == "parallax/r0c0" and names[39] == "dynamic_corners/r1c4"
    v = np.arange(40.0)
    m = mirror(v)
    assert m[0] == 4 and m[4] == 0 and m[5] == 9 and m[10] == 14
    np.testing.assert_array_equal(mirror(m), v)
    assert mask_features(v, "1100").tolist() == list(range(20))
    assert mask_features(v, "0001").tolist() == list(range(30, 40))
    with pytest.raises(InputError, match="mask"):
        mask_features(v, "2100")
    with pytest.raises(InputError, match="length 40"):
        mirror(np.zeros(39))


def test_pipeline_runs_and_is_seeded() -> None:
    frames = _frames([Pose.from_xyz_rpy(x=0.05 * k) for k in range(4)])
    seq = extract_features(frames)
    assert seq.vectors.shape == (4, 40) and seq.vectors.dtype == np.float32
    assert (seq.vectors[0, :10] == 0).all()  # no previous frame: no parallax
    assert (seq.chip_time_s > 0).all()
    a = extract_features(frames, error=3, seed=1)
    b = extract_features(frames, error=3, seed=1)
    np.testing.assert_array_equal(a.vectors, b.vectors)


def test_fused_pipeline_equals_the_program() -> None:
    chip = ChipConfig(height=64, width=80)
    rng = np.random.default_rng(0)
    base = rng.random((72, 88)).astype(np.float32)
    frames = [base[k:k + 64, 2 * k:2 * k + 80] for k in range(3)]
    outs = []
    for fused in (True, False):
        p = ProximityFeatures(chip=chip, fused=fused)
        outs.append([p.step(f) for f in frames])
    for a, b in zip(*outs, strict=True):
        np.testing.assert_array_equal(a.vector, b.vector)
        np.testing.assert_array_equal(a.egomotion, b.egomotion)
        for stage in STAGES:
            assert a.stage_counts[stage].by_name == b.stage_counts[stage].by_name, stage


def test_approaching_a_wall_raises_parallax_and_uniform_fill_in_the_centre() -> None:
    # drive straight at the textured far wall (x = 5.9): far, then near
    far = _frames([Pose.from_xyz_rpy(x=1.0 + 0.06 * k) for k in range(3)])
    near = _frames([Pose.from_xyz_rpy(x=5.3 + 0.06 * k) for k in range(3)])
    f_far, f_near = extract_features(far).vectors[-1], extract_features(near).vectors[-1]
    centre = [1, 2, 3, 6, 7, 8]  # the middle columns of both rows
    assert f_near[centre].sum() > f_far[centre].sum()            # parallax steps
    assert f_near[[10 + c for c in centre]].sum() > f_far[[10 + c for c in centre]].sum()  # uniform fill


def test_moving_object_gives_dynamic_corners_but_ego_rotation_does_not() -> None:
    mover = Material(texture="checker", texture_scale_m=0.25, albedo=0.9)

    def with_mover(k: int) -> Scene:
        return _room((Box((2.5, -0.6 + 0.08 * k, 0.35), (0.4, 0.4, 0.7), material=mover, object_id=30),))

    still = [Pose.from_xyz_rpy()] * 4
    moving = extract_features(_frames(still, with_mover)).vectors[-1]
    turning = extract_features(_frames([Pose(rot_z(0.01 * k), [0, 0, 0]) for k in range(4)])).vectors[-1]
    dynamic_moving, dynamic_turning = moving[30:40], turning[30:40]
    assert dynamic_moving.sum() > 3 * max(dynamic_turning.sum(), 1)
    assert turning[20:30].sum() > dynamic_turning.sum()  # under rotation corners stay static


def test_bad_input() -> None:
    with pytest.raises(InputError, match="differ in size"):
        extract_features([np.zeros((64, 64), np.float32), np.zeros((64, 80), np.float32)])
    with pytest.raises(InputError, match="no frames"):
        extract_features([])
    with pytest.raises(InputError):
        ProximityFeatures(chip=ChipConfig(height=64, width=64)).step(np.full((64, 64), np.nan))
    with pytest.raises(InputError, match="hdr_exposures"):
        ProximityFeatureConfig(hdr_exposures=())


def test_feature_setups_and_egomotion_saturation() -> None:
    from focalnav.systems.proximity.features import (
        FEATURE_SETUPS,
        egomotion_saturation,
        feature_setup,
    )

    v1, v2 = feature_setup("v1"), feature_setup("v2")
    assert v1 == ProximityFeatureConfig() and set(FEATURE_SETUPS) == {"v1", "v2"}
    with pytest.raises(InputError, match="v9"):
        feature_setup("v9")
    ego = np.array([[0, 0], [4, 0], [-4, 1], [3, 2], [16, 0], [0, -3]])
    assert egomotion_saturation(ego, v1) == pytest.approx(5 / 6)  # all but (0, 0) reach +-4 or +-2
    assert egomotion_saturation(ego, v2) == pytest.approx(2 / 6)  # |dx| = 16, |dy| = 3
    with pytest.raises(InputError):
        egomotion_saturation(np.zeros((3, 3)), v1)
    # v2's longer exposures use more of the 0..127 register on a rendered room (v1 stays dark)
    from focalnav.systems.proximity.features import scenario_frames

    frame = scenario_frames("proximity-train-room-a-v1", 2)[0]
    tops = []
    for cfg in (v1, v2):
        p = ProximityFeatures(cfg)
        p.step(frame)
        tops.append(float(np.percentile(p.ppa.peek("A"), 95)))
    assert tops[0] < 50 < tops[1] <= 127


def test_v2_search_recovers_shifts_beyond_v1s_window() -> None:
    """A 10 PE yaw shift: outside v1's +-4 window (saturates), recovered exactly by v2."""
    from focalnav.systems.proximity.features import feature_setup

    rng = np.random.default_rng(3)
    tex = np.clip(np.kron(rng.random((40, 40)), np.ones((8, 8))), 0, 1).astype(np.float32) * 0.1
    prev, cur = tex[20:276, 20:276], tex[20:276, 10:266]  # cur(r, c) = prev(r, c - 10)
    got = {}
    for name in ("v1", "v2"):
        p = ProximityFeatures(feature_setup(name))
        p.step(prev)
        got[name] = tuple(int(v) for v in p.step(cur).egomotion)
    assert got["v2"] == (10, 0) and abs(got["v1"][0]) == 4
