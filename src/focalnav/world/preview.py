"""Previews of scenarios: frames along the scripted route and a contact sheet, for people.

:func:`render_preview` is what ``focalnav world render SCENARIO`` runs. It samples the route
(:func:`~focalnav.world.scenarios.route_poses`) at evenly spaced times, renders every camera of
the scenario there (both views of a stereo rig; laser dots drawn in; the flat field by
homography for the downward multirotor camera), and writes one PNG per view and frame plus a
labelled contact sheet. Each view's frames get a folder of their own (``OUT/frames/<view>/``)
and the contact sheet sits beside ``frames/``, so a frame folder holds frames of one size only
and can be handed to frame readers such as ``focalnav proximity features``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.geometry import Pose
from focalnav.core.output import Outputs, check_targets
from focalnav.world.camera import Camera, StereoRig
from focalnav.world.ground import GroundImage, render_ground
from focalnav.world.laser import LaserPointer, cast_laser_dots
from focalnav.world.render import Frame, render, render_stereo
from focalnav.world.scenarios import CameraMount, Scenario, get_scenario, route_poses


@dataclass(frozen=True)
class PreviewResult:
    """Files written by :func:`render_preview`."""

    out_dir: Path
    frame_dirs: tuple[Path, ...]  # one folder per camera view, under out_dir/frames
    frame_paths: tuple[Path, ...]
    contact_sheet: Path
    times_s: tuple[float, ...]


@lru_cache(maxsize=4)
def ground_image(scenario_id: str, seed: int) -> GroundImage:
    """The flat field of a scenario with a ground field (cached: it is large)."""
    spec = get_scenario(scenario_id).ground_field
    if spec is None:
        raise InputError(f"scenario {scenario_id} has no ground field")
    ground = GroundImage.from_texture(spec.texture, size_m=spec.size_m,
                                      metres_per_pixel=spec.metres_per_pixel,
                                      texture_scale_m=spec.texture_scale_m,
                                      center_xy=spec.centre_xy, rng=seed)
    if spec.target_xy is not None:
        ground = ground.with_target(spec.target_xy, spec.target_diameter_m)
    return ground


def laser_pointers(scenario: Scenario) -> tuple[LaserPointer, ...]:
    """The scenario's laser mounts as pointers (beam along each mount's direction)."""
    pointers = []
    for mount in scenario.lasers:
        d = np.asarray(mount.direction_body, float)
        d /= np.linalg.norm(d)
        yaw = float(np.arctan2(d[1], d[0]))
        pitch = float(-np.arcsin(np.clip(d[2], -1, 1)))
        pose = Pose.from_xyz_rpy(*mount.origin_body, pitch=pitch, yaw=yaw)
        pointers.append(LaserPointer(laser2body=pose))
    return tuple(pointers)


def render_views(scenario: Scenario, mount: CameraMount, body2world: Pose, t: float, *,
                 seed: int = 0) -> dict[str, Frame]:
    """Every view of camera ``mount`` with the vehicle at ``body2world`` at time ``t``:
    ``{mount.name: frame}``, or ``{name-left, name-right}`` for a stereo rig."""
    camera = Camera(mount.width, mount.height, mount.fov_deg)
    cam2world = body2world.compose(mount.cam2body)
    if scenario.ground_field is not None:
        scene = scenario.scene(seed, t)
        return {mount.name: render_ground(ground_image(scenario.id, seed), camera, cam2world,
                                          lighting=scene.lighting)}
    scene = scenario.scene(seed, t)
    if mount.baseline_m:
        # the mount is the rig's centre; the left camera sits half a baseline to its left
        left = cam2world.compose(Pose(np.eye(3), [-mount.baseline_m / 2, 0.0, 0.0]))
        lf, rf = render_stereo(scene, StereoRig(camera, mount.baseline_m), left, rgb=True)
        return {f"{mount.name}-left": lf, f"{mount.name}-right": rf}
    dots = tuple(cast_laser_dots(scene, laser_pointers(scenario), body2world)) if scenario.lasers else ()
    return {mount.name: render(scene, camera, cam2world, rgb=True, laser_dots=dots)}


def _image_of(frame: Frame) -> np.ndarray:
    """BGR uint8 image of a frame for PNG writing (colour when rendered)."""
    if frame.rgb is not None:
        return np.ascontiguousarray(frame.rgb[..., ::-1])
    return cv2.cvtColor(frame.grey, cv2.COLOR_GRAY2BGR)


def contact_sheet(tiles: dict[str, list[np.ndarray]], times: list[float], *, tile_width: int = 200) -> np.ndarray:
    """One row per view, one column per time, labelled; BGR uint8."""
    rows = []
    for name, images in tiles.items():
        row = []
        for img, t in zip(images, times, strict=True):
            h, w = img.shape[:2]
            small = cv2.resize(img, (tile_width, max(1, round(h * tile_width / w))), interpolation=cv2.INTER_AREA)
            cv2.putText(small, f"{name} t={t:.1f}s", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.38,
                        (0, 255, 255), 1, cv2.LINE_AA)
            row.append(np.pad(small, ((2, 2), (2, 2), (0, 0))))
        height = max(r.shape[0] for r in row)
        row = [np.pad(r, ((0, height - r.shape[0]), (0, 0), (0, 0))) for r in row]
        rows.append(np.concatenate(row, axis=1))
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0))) for r in rows]
    return np.concatenate(rows, axis=0)


def _png_bytes(path: Path, image: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".png", image)
    if not ok:  # pragma: no cover - OpenCV failing to encode a uint8 image
        raise InputError(f"could not encode {path}")
    return data.tobytes()


def render_preview(scenario_id: str, out_dir: str | Path, *, frames: int = 8, seed: int = 0,
                   overwrite: bool = False) -> PreviewResult:
    """Render ``frames`` evenly spaced instants of a scenario's route into ``out_dir``.

    Writes ``frames/<view>/<view>-<k>.png`` for every camera view and ``contact-sheet.png``
    beside ``frames/``, all together once every frame rendered. An ``out_dir`` that holds any file is refused unless
    ``overwrite`` (:mod:`focalnav.core.output`).
    """
    scenario = get_scenario(scenario_id)
    if isinstance(frames, bool) or not isinstance(frames, int) or not 1 <= frames <= 200:
        raise InputError(f"frames must be an integer in [1, 200], got {frames!r}")
    if not scenario.cameras:
        raise InputError(f"scenario {scenario_id} has no camera")
    out = Path(out_dir)
    sheet_path = out / "contact-sheet.png"
    check_targets(folders=[out], overwrite=overwrite)
    travel_s = min(scenario.duration_s, scenario.route_length_m / scenario.speed_mps)
    times = [float(t) for t in np.linspace(0.0, travel_s, frames)]
    poses = route_poses(scenario, np.array(times))
    tiles: dict[str, list[np.ndarray]] = {}
    for body2world, t in zip(poses, times, strict=True):
        for mount in scenario.cameras:
            for name, frame in render_views(scenario, mount, body2world, t, seed=seed).items():
                tiles.setdefault(name, []).append(_image_of(frame))
    paths, dirs = [], []
    with Outputs(folders=[out], overwrite=overwrite) as outputs:
        for name, images in tiles.items():
            dirs.append(out / "frames" / name)
            for k, img in enumerate(images):
                path = dirs[-1] / f"{name}-{k:03d}.png"
                outputs.write_bytes(path, _png_bytes(path, img))
                paths.append(path)
        outputs.write_bytes(sheet_path, _png_bytes(sheet_path, contact_sheet(tiles, times)))
    return PreviewResult(out, tuple(dirs), tuple(paths), sheet_path, tuple(times))
