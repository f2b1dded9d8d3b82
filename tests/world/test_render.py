"""The ray-casting renderer against analytic geometry and the independent ray caster."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from focalnav.core.errors import ConfigError, InputError
from focalnav.core.geometry import FORWARD_CAM2BODY, Pose
from focalnav.world.camera import Camera, StereoRig
from focalnav.world.raycast import raycast
from focalnav.world.render import Frame, render, render_irradiance, render_stereo
from focalnav.world.scene import Box, Cylinder, GroundPlane, Lighting, Material, Scene

CAM = Camera(96, 72, 70.0)


def forward(x: float, y: float, z: float, yaw: float = 0.0, pitch: float = 0.0) -> Pose:
    """cam2world of a camera looking along body +x of a body at (x, y, z, yaw, pitch)."""
    return Pose.from_xyz_rpy(x, y, z, 0.0, pitch, yaw).compose(Pose(FORWARD_CAM2BODY, np.zeros(3)))


def room() -> Scene:
    prims: list = [GroundPlane(0.0, Material("gravel", 2.0, 0.6), 1)]
    wall = Material("brick", 1.5, 0.7, (0.8, 0.5, 0.4))
    for c, s in (((5, 0, 1.25), (0.2, 10, 2.5)), ((-5, 0, 1.25), (0.2, 10, 2.5)),
                 ((0, 5, 1.25), (10, 0.2, 2.5)), ((0, -5, 1.25), (10, 0.2, 2.5))):
        prims.append(Box(c, s, 0.0, wall, 2))
    rng = np.random.default_rng(1)
    for i in range(8):
        x, y = rng.uniform(-4, 4, 2)
        prims.append(Box((x, y, 0.4), (0.6, 0.8, 0.8), float(rng.uniform(0, 3)),
                         Material("noise", 0.5, 0.8), 10 + i))
    prims.append(Cylinder((1.0, -1.0), 0.25, 0.0, 1.7, Material("checker", 0.5), 30))
    prims.append(Cylinder((-2.0, 2.0), 0.1, 0.2, 0.7, Material("flat"), 31))
    return Scene(tuple(prims), Lighting(), name="test-room")


def reference(scene: Scene, camera: Camera, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
    """z-depth and ids from focalnav.world.raycast.raycast, one ray per pixel centre."""
    d = camera.ray_directions()
    hits = raycast(scene, np.broadcast_to(pose.translation, (d.size // 3, 3)),
                   pose.rotate(d.reshape(-1, 3)))
    z = hits.distance * d.reshape(-1, 3)[:, 2]
    return z.reshape(camera.shape), hits.object_id.reshape(camera.shape)


def interior(ids: np.ndarray) -> np.ndarray:
    """Pixels whose 3 x 3 neighbourhood shows one object (edges excluded)."""
    lo = cv2.erode(ids.astype(np.float32), np.ones((3, 3)))
    hi = cv2.dilate(ids.astype(np.float32), np.ones((3, 3)))
    return lo == hi


def test_wall_at_known_distance() -> None:
    scene = Scene((Box((3.1, 0.0, 0.0), (0.2, 40.0, 40.0), object_id=7),))
    fr = render(scene, CAM, forward(0.0, 0.0, 0.0))
    assert isinstance(fr, Frame)
    assert fr.depth.dtype == np.float32 and fr.object_id.dtype == np.int32
    assert fr.irradiance.dtype == np.float32 and fr.rgb is None
    np.testing.assert_allclose(fr.depth, 3.0, rtol=1e-4)
    assert (fr.object_id == 7).all()


def test_ground_plane_depth_closed_form() -> None:
    h = 1.3
    scene = Scene((GroundPlane(0.0, Material("grass"), 1),))
    pose = forward(0.5, -0.2, h, yaw=0.4, pitch=0.3)
    fr = render(scene, CAM, pose)
    dw = pose.rotate(CAM.ray_directions(normalized=False))  # camera z = 1
    down = -dw[..., 2]
    ground = down > 0
    np.testing.assert_allclose(fr.depth[ground], (h / down[ground]), rtol=1e-4)
    assert (fr.object_id[ground] == 1).all()
    assert np.isinf(fr.depth[~ground]).all() and (fr.object_id[~ground] == 0).all()


def test_box_corner_pixel_and_depth() -> None:
    box = Box((4.0, 0.3, 0.5), (1.0, 1.0, 1.0), yaw=0.6, object_id=5)
    scene = Scene((box,))
    pose = forward(0.0, 0.0, 0.2)
    c, s = np.cos(box.yaw), np.sin(box.yaw)
    corners = np.array([[box.center[0] + c * a - s * b, box.center[1] + s * a + c * b, 1.0]
                        for a in (-0.5, 0.5) for b in (-0.5, 0.5)])
    uv, z = CAM.project(corners, pose)
    near = int(np.argmin(z))  # the vertical edge nearest the camera
    col, row = uv[near]
    fr = render(scene, CAM, pose)
    ci, ri = round(col), round(row)
    below, above = (ri + 3, ci), (ri - 3, ci)
    assert fr.object_id[below] == 5 and fr.object_id[above] == 0
    zref, _ = reference(scene, CAM, pose)
    assert fr.depth[below] == pytest.approx(zref[below], rel=1e-4)
    # along the edge the depth is the corner's (the edge is vertical, the camera level)
    assert fr.depth[ri + 2, ci] == pytest.approx(zref[ri + 2, ci], rel=1e-4)


@pytest.mark.parametrize("pose", [forward(-3, -3, 0.5, 0.6), forward(2, 3.5, 1.2, -2.0, 0.2),
                                  forward(0.0, 0.0, 3.5, 0.3, 0.9), forward(4.7, 0.0, 1.0, 3.1)])
def test_room_matches_raycast(pose: Pose) -> None:
    scene = room()
    fr = render(scene, CAM, pose)
    zref, idref = reference(scene, CAM, pose)
    agree = fr.object_id == idref
    assert agree.mean() > 0.99
    m = agree & interior(idref) & np.isfinite(zref)
    assert m.mean() > 0.5
    np.testing.assert_allclose(fr.depth[m], zref[m], rtol=1e-4)


def test_primitives_partly_behind_camera() -> None:
    """Faces straddling the camera plane (rectangles clipped at the near plane)."""
    scene = room()
    for pose in (forward(4.85, 0.0, 1.0, 2.0), forward(0.0, 4.85, 2.0, -1.2, -0.5)):
        fr = render(scene, CAM, pose)
        zref, idref = reference(scene, CAM, pose)
        m = interior(idref) & np.isfinite(zref)
        assert (fr.object_id == idref).mean() > 0.99
        np.testing.assert_allclose(fr.depth[m], zref[m], rtol=1e-4)


def test_inside_a_box_and_cylinders() -> None:
    hall = Box((0, 0, 1.5), (8, 6, 3), object_id=2)
    post = Cylinder((2.0, 0.5), 0.3, 0.0, 1.0, object_id=3)
    scene = Scene((hall, post))
    for pose in (forward(-2, 0, 1.5, 0.1, 0.1), forward(0, 0, 2.5, 0.2, 0.8)):
        fr = render(scene, CAM, pose)
        zref, idref = reference(scene, CAM, pose)
        assert (fr.object_id == idref).mean() > 0.99
        assert (fr.object_id == 3).any()
        m = interior(idref)
        np.testing.assert_allclose(fr.depth[m], zref[m], rtol=1e-4)


def test_object_ids_and_sky() -> None:
    scene = Scene((GroundPlane(0.0, object_id=1), Box((5, 1.0, 0.5), (1, 1, 1), object_id=8),
                   Box((5, -1.0, 0.5), (1, 1, 1), object_id=9)))
    pose = forward(0, 0, 0.5)
    fr = render(scene, CAM, pose)
    (pa, pb), _ = CAM.project(np.array([[4.5, 1.0, 0.5], [4.5, -1.0, 0.5]]), pose)
    assert fr.object_id[round(pa[1]), round(pa[0])] == 8
    assert fr.object_id[round(pb[1]), round(pb[0])] == 9
    assert fr.object_id[0, CAM.width // 2] == 0 and np.isinf(fr.depth[0, CAM.width // 2])
    assert fr.object_id[-1, CAM.width // 2] == 1
    assert fr.irradiance[0, 0] == pytest.approx(scene.lighting.sky * scene.lighting.brightness)


def test_shading_exposure_and_tone_mapping() -> None:
    light = Lighting(ambient=0.3, sun=0.5, sun_direction=(0, 0, 1), brightness=0.8)
    scene = Scene((GroundPlane(0.0, Material("flat", albedo=0.5, color=(1.0, 0.5, 0.0))),),
                  light)
    pose = forward(0, 0, 1.0, pitch=0.5)
    fr = render(scene, CAM, pose, rgb=True)
    ground = fr.object_id == 1
    np.testing.assert_allclose(fr.irradiance[ground], 0.8 * 0.5 * (0.3 + 0.5), rtol=1e-5)
    bright = render(scene, Camera(96, 72, 70.0, exposure=2.0), pose)
    np.testing.assert_allclose(bright.irradiance, 2 * fr.irradiance, rtol=1e-6)
    assert fr.grey.dtype == np.uint8
    assert fr.grey[ground][0] == round(255 * 0.32)
    assert tuple(fr.rgb[ground][0]) == (round(255 * 0.32), round(255 * 0.16), 0)


def test_determinism() -> None:
    scene = room()
    pose = forward(-3, -3, 0.5, 0.6)
    a = render(scene, CAM, pose, rgb=True, shadows=True)
    b = render(scene, CAM, pose, rgb=True, shadows=True)
    for name in ("irradiance", "depth", "object_id", "rgb"):
        assert np.array_equal(getattr(a, name), getattr(b, name))


@pytest.mark.parametrize("shadows", [False, True])
@pytest.mark.parametrize("texture_filter", ["point", "trilinear"])
def test_render_irradiance_equals_render(shadows: bool, texture_filter: str) -> None:
    """The image-only entry (no depth or object ids) gives render's irradiance bit for bit:
    boxes, cylinders, ground, sky, shadows, both filters."""
    scene = room()
    for pose in (forward(0.0, 0.0, 0.3, 0.4), forward(-3.0, 1.0, 1.5, -2.0, 0.3)):
        kw = {"texture_filter": texture_filter, "shadows": shadows}
        full = render(scene, CAM, pose, **kw).irradiance
        only = render_irradiance(scene, CAM, pose, **kw)
        assert only.dtype == np.float32 and only.shape == full.shape
        assert np.array_equal(only.view(np.uint32), full.view(np.uint32))


def test_shadow_of_a_box_on_the_ground() -> None:
    sun = np.array([0.5, 0.0, 1.0]) / np.hypot(0.5, 1.0)
    light = Lighting(ambient=0.4, sun=0.6, sun_direction=tuple(sun), shadows=True)
    box = Box((4.0, 0.0, 1.0), (0.5, 0.5, 2.0), material=Material("flat", albedo=0.5))
    scene = Scene((GroundPlane(0.0, Material("flat", albedo=1.0)), box), light)
    pose = forward(0.0, 0.0, 1.5, pitch=0.35)
    shaded = render(scene, CAM, pose)
    plain = render(scene, CAM, pose, shadows=False)
    # the box's shadow falls towards -x: the ground point below the sun ray through the box
    in_shadow = np.array([[4.0 - 1.0 * 0.5, 0.0, 0.0]])  # from (4, 0, 1) along -sun to z = 0
    lit = np.array([[2.0, 1.5, 0.0]])
    (ps,), _ = CAM.project(in_shadow, pose)
    (pl,), _ = CAM.project(lit, pose)
    rs, cs = round(ps[1]), round(ps[0])
    assert shaded.object_id[rs, cs] == 1
    assert shaded.irradiance[rs, cs] == pytest.approx(0.4, rel=1e-5)  # ambient only
    assert plain.irradiance[rs, cs] == pytest.approx(0.4 + 0.6 * sun[2], rel=1e-5)
    rl, cl = round(pl[1]), round(pl[0])
    assert shaded.irradiance[rl, cl] == plain.irradiance[rl, cl]
    # the box's own sunlit face is not self-shadowed
    box_px = shaded.object_id == box.object_id
    assert np.array_equal(shaded.irradiance[box_px], plain.irradiance[box_px])


def test_stereo_road_satisfies_plane_homography() -> None:
    cam = Camera(128, 96, 60.0)
    rig = StereoRig(cam, 0.3)
    road = Scene((GroundPlane(0.0, Material("noise", 1.0, 0.8), 1),))
    left = forward(0.0, 0.0, 1.2, yaw=0.1, pitch=0.25)
    fl, fr = render_stereo(road, rig, left, texture_filter="trilinear")
    lpose, rpose = rig.poses(left)
    # plane n . X = d in the left camera frame
    n_c = lpose.rotation.T @ np.array([0.0, 0.0, -1.0])
    d = lpose.translation[2]
    left2right = rpose.inverse().compose(lpose)
    Rm, t = left2right.rotation, left2right.translation
    K = cam.K
    H = K @ (Rm + np.outer(t, n_c) / d) @ np.linalg.inv(K)
    rows, cols = np.mgrid[50:96:5, 10:118:7]
    p = H @ np.stack([cols.ravel(), rows.ravel(), np.ones(cols.size)])
    pc, pr = p[0] / p[2], p[1] / p[2]
    ok = (pc > 1) & (pc < cam.width - 2)
    assert ok.sum() > 50
    # the warped points land where the right view sees the same 3-D point
    dl = fl.depth[rows.ravel(), cols.ravel()][ok]
    zr = cv2.remap(fr.depth, pc[ok].astype(np.float32)[None], pr[ok].astype(np.float32)[None],
                   cv2.INTER_LINEAR)[0]
    np.testing.assert_allclose(zr, dl + t[2], rtol=2e-3)  # t_z = 0 for a rectified pair
    # and their images agree: left warped into the right view vs the right view
    warped = cv2.warpPerspective(fl.irradiance, H, (cam.width, cam.height),
                                 flags=cv2.INTER_LINEAR)
    valid = cv2.warpPerspective(np.ones_like(fl.irradiance), H, (cam.width, cam.height)) > 0.999
    valid &= fr.object_id == 1
    valid[:, :3] = False
    err = np.abs(warped - fr.irradiance)[valid]
    assert err.mean() < 0.1 * fr.irradiance[valid].std()


def test_mip_mapping_reduces_aliasing() -> None:
    floor = Scene((GroundPlane(0.0, Material("checker", 0.25, 1.0), 1),),
                  Lighting(ambient=1.0, sun=0.0))
    cam = Camera(128, 96, 60.0)
    pose = forward(0.0, 0.0, 1.0, pitch=0.12)
    big = Camera(128 * 8, 96 * 8, 60.0)
    ref = render(floor, big, pose, texture_filter="trilinear").irradiance
    ref = cv2.resize(ref, (128, 96), interpolation=cv2.INTER_AREA)  # prefiltered reference
    far = render(floor, cam, pose).depth > 12.0  # far floor, many squares per pixel
    assert far.sum() > 200
    mip = render(floor, cam, pose).irradiance
    raw = render(floor, cam, pose, lod_bias=-20.0).irradiance  # level 0 only: aliased
    err_mip = np.abs(mip - ref)[far].mean()
    err_raw = np.abs(raw - ref)[far].mean()
    assert err_mip < 0.5 * err_raw
    # variance: the mip-mapped image is about as smooth as the reference, the raw one is not
    ref_std = ref[far].std()
    assert abs(mip[far].std() - ref_std) < 0.5 * abs(raw[far].std() - ref_std)


def test_texture_filters_agree_on_average() -> None:
    scene = room()
    pose = forward(-3, -3, 0.5, 0.6)
    imgs = [render(scene, CAM, pose, texture_filter=f).irradiance
            for f in ("point", "nearest", "trilinear")]
    for img in imgs[1:]:
        assert abs(img.mean() - imgs[0].mean()) < 0.01


def test_bad_input() -> None:
    scene = room()
    bad = np.eye(4)
    bad[1, 3] = np.nan
    with pytest.raises(InputError, match="cam2world"):
        render(scene, CAM, bad)
    with pytest.raises(ConfigError, match="camera"):
        render(scene, "camera", Pose())  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="texture_filter"):
        render(scene, CAM, Pose(), texture_filter="cubic")
    with pytest.raises(ConfigError, match="unknown texture"):
        render(Scene((GroundPlane(0.0, Material("marble")),)), CAM, Pose())
    with pytest.raises(ConfigError, match="rig"):
        render_stereo(scene, CAM, Pose())  # type: ignore[arg-type]
