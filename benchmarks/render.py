"""Benchmark of the embedded renderer on one core (OpenCV threads set to 1).

Run: ``python benchmarks/render.py [--quick]``. Prints frames/s at 256 x 256 for

- a room (floor, 4 walls) with 10 textured boxes, irradiance + depth + object ids
  (target >= 300 frames/s), for each texture filter, with and without shadows and RGB;
- the flat-ground homography warp of a downward camera over a 100 x 60 m field;
- stereo pairs/s of a road with 5 obstacles;
- if ``pybullet`` is importable, its TinyRenderer on the same room scene (depth and
  segmentation) in the same run, and our speed-up over it.

Timings are the best of several repeats: machines are shared.
"""

from __future__ import annotations

import argparse
import timeit

import cv2
import numpy as np

from focalnav.core.geometry import DOWNWARD_CAM2BODY, FORWARD_CAM2BODY, Pose
from focalnav.world.camera import Camera, StereoRig
from focalnav.world.ground import GroundImage, render_ground
from focalnav.world.render import render, render_stereo
from focalnav.world.scene import Box, GroundPlane, Lighting, Material, Scene

SIZE = 256


def room_scene() -> Scene:
    """10 x 10 m room, 2.5 m walls, 10 textured boxes."""
    prims: list = [GroundPlane(0.0, Material("gravel", 2.0, 0.6), 1)]
    wall = Material("brick", 1.5, 0.7, (0.8, 0.5, 0.4))
    half = 5.0
    for center, size in (((half, 0, 1.25), (0.2, 2 * half, 2.5)),
                         ((-half, 0, 1.25), (0.2, 2 * half, 2.5)),
                         ((0, half, 1.25), (2 * half, 0.2, 2.5)),
                         ((0, -half, 1.25), (2 * half, 0.2, 2.5))):
        prims.append(Box(center, size, 0.0, wall, 2))
    rng = np.random.default_rng(1)
    textures = ("checker", "noise", "grass", "stripes", "brick")
    for i in range(10):
        x, y = rng.uniform(-4, 4, 2)
        prims.append(Box((x, y, 0.4), (0.6, 0.8, 0.8), float(rng.uniform(0, 3)),
                         Material(textures[i % 5], 0.5, 0.8, (0.3, 0.6, 0.9)), 10 + i))
    return Scene(tuple(prims), Lighting(shadows=False), name="bench-room")


def road_scene() -> Scene:
    prims: list = [GroundPlane(0.0, Material("gravel", 1.0, 0.5), 1)]
    for i in range(5):
        prims.append(Box((6.0 + 3 * i, (-1) ** i * 1.0, 0.4), (0.5, 0.5, 0.8), 0.3 * i,
                         Material("noise", 0.5, 0.8), 10 + i))
    return Scene(tuple(prims), Lighting(shadows=True), name="bench-road")


def forward_pose(x: float, y: float, z: float, yaw: float) -> Pose:
    return Pose.from_xyz_rpy(x, y, z, 0.0, 0.0, yaw).compose(Pose(FORWARD_CAM2BODY, np.zeros(3)))


def best(fn, number: int, repeat: int) -> float:
    """Minimum seconds per call."""
    fn()
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number


def pybullet_fps(scene: Scene, pose: Pose, camera: Camera, number: int, repeat: int) -> float | None:
    """TinyRenderer frames/s on the room scene (boxes and a floor), or None without pybullet."""
    try:
        import pybullet as pb
    except ImportError:
        return None
    cid = pb.connect(pb.DIRECT)
    try:
        for prim in scene.primitives:
            if isinstance(prim, GroundPlane):
                shape = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[50, 50, 0.01],
                                             physicsClientId=cid)
                pb.createMultiBody(0, -1, shape, [0, 0, prim.height - 0.01], physicsClientId=cid)
            elif isinstance(prim, Box):
                shape = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[s / 2 for s in prim.size],
                                             physicsClientId=cid)
                quat = pb.getQuaternionFromEuler([0, 0, prim.yaw])
                pb.createMultiBody(0, -1, shape, list(prim.center), quat, physicsClientId=cid)
        eye = pose.translation
        target = eye + pose.rotation[:, 2]
        up = -pose.rotation[:, 1]
        view = pb.computeViewMatrix(eye.tolist(), target.tolist(), up.tolist())
        proj = pb.computeProjectionMatrixFOV(camera.vfov_deg, camera.width / camera.height,
                                             0.05, 50.0)

        def shot():
            pb.getCameraImage(camera.width, camera.height, view, proj,
                              renderer=pb.ER_TINY_RENDERER, physicsClientId=cid)
        return 1.0 / best(shot, number, repeat)
    finally:
        pb.disconnect(cid)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    number, repeat = (10, 3) if args.quick else (30, 7)
    camera = Camera(SIZE, SIZE, 60.0)
    room = room_scene()
    poses = [forward_pose(-3.0, -3.0, 0.5, 0.6), forward_pose(2.0, 3.5, 1.2, -2.0),
             forward_pose(0.0, 0.0, 0.8, 0.0)]
    print(f"renderer benchmark, {SIZE} x {SIZE}, one core (best of {repeat} x {number})")
    ours = None
    for filt in ("point", "nearest", "trilinear"):
        for shadows, rgb in ((False, False), (True, False), (False, True)):
            t = np.mean([best(lambda p=p, f=filt, s=shadows, c=rgb: render(
                room, camera, p, texture_filter=f, shadows=s, rgb=c), number, repeat)
                for p in poses])
            label = f"room, 10 boxes, {filt:9s}" + (" +shadows" if shadows else "") + \
                (" +rgb" if rgb else "")
            print(f"  {label:45s} {1 / t:8.0f} frames/s")
            if filt == "point" and not shadows and not rgb:
                ours = 1 / t
    print(f"  (target >= 300 frames/s with depth and object ids: "
          f"{'met' if ours >= 300 else 'NOT met'} at {ours:.0f})")

    ground = GroundImage.from_texture("grass").with_target((3.0, 2.0), 1.0)
    down = Pose.from_xyz_rpy(1.0, 0.5, 5.0, 0.05, -0.03, 0.4).compose(
        Pose(DOWNWARD_CAM2BODY, np.zeros(3)))
    t = best(lambda: render_ground(ground, camera, down), number * 5, repeat)
    print(f"  {'flat ground warp (target drawn)':45s} {1 / t:8.0f} frames/s")
    plain = GroundImage(ground.image, ground.metres_per_pixel)
    t = best(lambda: render_ground(plain, camera, down), number * 5, repeat)
    print(f"  {'flat ground warp (no target)':45s} {1 / t:8.0f} frames/s")

    road = road_scene()
    rig = StereoRig(camera, 0.12)
    left = forward_pose(0.0, 0.0, 1.2, 0.0).compose(Pose.from_xyz_rpy(0, 0, 0, -0.15, 0, 0))
    for shadows in (False, True):
        t = best(lambda s=shadows: render_stereo(road, rig, left, shadows=s), number, repeat)
        label = "stereo road, 5 obstacles" + (" +shadows" if shadows else "")
        print(f"  {label:45s} {1 / t:8.0f} pairs/s")

    pb_fps = pybullet_fps(room, poses[0], camera, number, repeat)
    if pb_fps is None:
        print("  pybullet not installed: no TinyRenderer comparison")
    else:
        print(f"  {'pybullet TinyRenderer, same room':45s} {pb_fps:8.0f} frames/s "
              f"(ours {ours / pb_fps:.1f}x)")


if __name__ == "__main__":
    main()
