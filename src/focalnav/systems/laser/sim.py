"""The laser robot in simulation: its webcam, its calibration, its obstacle course.

Webcam model (:class:`WebcamConfig`)
------------------------------------
The renderer gives linear colour with the dots drawn as Gaussian blobs whose light goes far
above white. A webcam pointed at a laser dot records more than that: the over-exposed light
blooms into the neighbouring pixels (lens glare and sensor blooming), the response is a
gamma curve, and the pixels are noisy. :func:`webcam_image` applies, to the linear float RGB
image (1 = white):

1. bloom: ``rgb += bloom_gain * gaussian_blur(max(rgb - 1, 0), bloom_sigma_px)``;
2. response: ``(clip(rgb, 0, 1)) ** (1 / gamma)``;
3. noise: Gaussian, ``noise_dn * sqrt(gain)`` digital numbers (8 bit), then rounding.

The camera's auto-exposure is modelled as converged: its gain (the renderer's exposure) is
``min(max_gain, target / brightness)`` for a scene of lighting brightness ``brightness``, so in
bad lighting the picture is as bright as in normal lighting but noisier, and the dots (whose
light does not depend on the room lighting) are over-exposed more.

Distances
---------
The distance of a dot is measured from the robot's front (body x = :data:`FRONT_X`, half the
rover's length) to the point its beam hits, along body x: the distance the paper's 0.3 m stop
threshold refers to. A wall straight ahead at front distance ``d`` gives both dots ``d``.

Calibration (:func:`measure_table`)
-----------------------------------
The paper's procedure on the simulated rig: a flat wall straight ahead at each of Table 1's
twelve distances (0.06 .. 1.4 m), the dots' pixel positions recorded by a detector; the table
is the median over a few frames with noise.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from focalnav.core.config import param, validate
from focalnav.core.errors import InputError
from focalnav.core.geometry import Pose
from focalnav.core.rng import RngLike, as_generator
from focalnav.systems.laser.calibration import paper_table
from focalnav.systems.laser.detect import DotDetection, RobustDetectorConfig, detect_dots
from focalnav.world.camera import Camera
from focalnav.world.laser import LaserDot, LaserPointer, cast_laser_dots, draw_laser_dots
from focalnav.world.preview import laser_pointers
from focalnav.world.render import render
from focalnav.world.scenarios import CameraMount, LaserMount, Scenario, get_scenario
from focalnav.world.scene import Box, GroundPlane, Lighting, Material, Scene

SCENARIOS = {"normal": "laser-course-v2", "dark": "laser-course-dark-v2"}
#: Body x of the robot's front (m): half the diff-rover's 0.30 m length.
FRONT_X = 0.15


@dataclass(frozen=True)
class WebcamConfig:
    """The laser robot's webcam response (see the module docstring)."""

    gamma: float = param(2.2, "response exponent (output = linear ** (1 / gamma))", gt=0, le=5)
    bloom_gain: float = param(2.0, "fraction of the over-exposed light that blooms", ge=0, le=10)
    bloom_sigma_px: float = param(1.0, "bloom spread (Gaussian sigma, px)", gt=0, le=50)
    noise_dn: float = param(2.0, "pixel noise std at gain 1 (8-bit DN)", ge=0, le=50)
    target: float = param(1.0, "auto-exposure: gain = min(max_gain, target / brightness)", gt=0, le=10)
    max_gain: float = param(4.0, "largest auto-exposure gain", ge=1, le=64)

    def __post_init__(self) -> None:
        validate(self)

    def gain(self, brightness: float) -> float:
        return float(min(self.max_gain, max(1.0, self.target / max(brightness, 1e-6))))


#: The bloom kernel: a sum of Gaussians (sigma in units of ``bloom_sigma_px``, weight), a
#: heavy-tailed point-spread function like a real lens's glare.
BLOOM_KERNEL = ((0.75, 0.5), (2.0, 0.3), (5.0, 0.2))


def webcam_image(rgb_linear: np.ndarray, config: WebcamConfig, rng: np.random.Generator, *,
                 gain: float = 1.0) -> np.ndarray:
    """The webcam's 8-bit picture (H, W, 3) uint8 of a linear float RGB image (H, W, 3),
    1 = white (see the module docstring; bloom only near over-exposed pixels)."""
    import cv2

    img = np.array(rgb_linear, np.float32)
    over = np.maximum(img - 1.0, 0.0)
    hot = over.max(axis=2) > 0
    if config.bloom_gain > 0 and hot.any():
        rows, cols = np.nonzero(hot.any(axis=1))[0], np.nonzero(hot.any(axis=0))[0]
        m = math.ceil(3 * config.bloom_sigma_px * max(s for s, _ in BLOOM_KERNEL))
        r0, r1 = max(0, rows[0] - m), min(img.shape[0], rows[-1] + m + 1)
        c0, c1 = max(0, cols[0] - m), min(img.shape[1], cols[-1] + m + 1)
        crop = np.ascontiguousarray(over[r0:r1, c0:c1])
        glow = np.zeros_like(crop)
        for s, w in BLOOM_KERNEL:
            glow += np.float32(w) * cv2.GaussianBlur(crop, (0, 0), s * config.bloom_sigma_px,
                                                     borderType=cv2.BORDER_CONSTANT)
        img[r0:r1, c0:c1] += np.float32(config.bloom_gain) * glow
    out = np.clip(img, 0.0, 1.0) ** np.float32(1.0 / config.gamma) * np.float32(255.0)
    if config.noise_dn > 0:
        out = out + rng.standard_normal(out.shape, dtype=np.float32) * np.float32(
            config.noise_dn * math.sqrt(gain))
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


@dataclass(frozen=True)
class SimFrame:
    """One simulated webcam frame with its ground truth.

    Attributes
    ----------
    rgb : ndarray (H, W, 3), uint8, the webcam picture
    true_distance_m : ndarray (2,), float64, (left, right) front distance of each dot's hit
        point (m); NaN where the beam hits nothing
    visible : ndarray (2,), bool, whether each dot is in view and not occluded
    true_cols : ndarray (2,), float64, projected column of each dot's centre (NaN if behind)
    object_ids : ndarray (2,), int64, the object each beam hits (0 = none)
    """

    rgb: np.ndarray
    true_distance_m: np.ndarray
    visible: np.ndarray
    true_cols: np.ndarray
    object_ids: np.ndarray


def front_distance(dot: LaserDot, body2world: Pose) -> float:
    """Front distance (m) of a dot's hit point: its body-frame x minus :data:`FRONT_X`."""
    if not dot.hit:
        return math.nan
    return float(body2world.inverse().apply(dot.point[None])[0, 0] - FRONT_X)


def render_laser_frame(scene: Scene, mount: CameraMount, pointers: Sequence[LaserPointer],
                       body2world: Pose, *, webcam: WebcamConfig, rng: np.random.Generator,
                       gain: float = 1.0) -> SimFrame:
    """Render the webcam's view with the laser dots and apply the webcam model."""
    from focalnav.world.laser import dot_pixel, dot_visible

    camera = Camera(mount.width, mount.height, mount.fov_deg, exposure=gain)
    cam2world = body2world.compose(mount.cam2body)
    frame = render(scene, camera, cam2world, rgb=True)
    dots = cast_laser_dots(scene, pointers, body2world)
    rgb = frame.rgb.astype(np.float32) / np.float32(255.0)
    irr = frame.irradiance.copy()
    draw_laser_dots(irr, rgb, frame.depth, camera, cam2world, dots)
    cols = []
    for d in dots:
        px = dot_pixel(d, camera, cam2world)
        cols.append(math.nan if px is None else px[0])
    return SimFrame(
        rgb=webcam_image(rgb, webcam, rng, gain=gain),
        true_distance_m=np.array([front_distance(d, body2world) for d in dots]),
        visible=np.array([dot_visible(d, camera, cam2world, frame.depth) for d in dots]),
        true_cols=np.array(cols), object_ids=np.array([d.object_id for d in dots], np.int64))


#: Laser beam layouts of the robot: ``"scenario"`` (default) keeps the scenario's mounts --
#: ``laser-course-v2``'s pointers are turned outwards (lateral slope +-0.15), so at the 0.3 m
#: stop distance the dots are +-11 cm apart and cover most of the 26 cm wide robot (the
#: paper's Fig. 2 shows its dots well apart); ``"wide"`` turns any scenario's pointers
#: outwards by that slope (``laser-course-v1``'s beams, from y = +-6 cm converging to cross
#: 3 m ahead, stay within +-6 cm of the axis and leave the front corners blind; on v2 it
#: changes nothing).
BEAMS = {"scenario": None, "wide": 0.15}


def rig(scenario: str | Scenario = SCENARIOS["normal"], *, beams: str = "scenario"
        ) -> tuple[CameraMount, tuple[LaserPointer, ...]]:
    """The laser robot's webcam mount and its two pointers (left, right); see :data:`BEAMS`."""
    sc = get_scenario(scenario) if isinstance(scenario, str) else scenario
    if beams not in BEAMS:
        raise InputError(f"beams must be one of {sorted(BEAMS)}, got {beams!r}")
    cams = [m for m in sc.cameras if m.name == "webcam"]
    if not cams or len(sc.lasers) != 2:
        raise InputError(f"scenario {sc.id} has no webcam and two lasers")
    slope = BEAMS[beams]
    if slope is not None:
        left, right = sorted(sc.lasers, key=lambda m: -m.origin_body[1])
        sc = dataclasses.replace(sc, lasers=(
            LaserMount(left.name, left.origin_body, (1.0, slope, 0.0)),
            LaserMount(right.name, right.origin_body, (1.0, -slope, 0.0))))
    return cams[0], laser_pointers(sc)


def wall_scene(front_distance_m: float, *, yaw: float = 0.0, lateral_m: float = 0.0,
               brightness: float = 1.0, texture: str = "flat", albedo: float = 0.7,
               color: tuple[float, float, float] = (0.9, 0.9, 0.85)) -> Scene:
    """A flat wall ahead of a robot at the origin facing +x: its face at body x =
    ``FRONT_X + front_distance_m`` (before yaw), turned by ``yaw`` about the vertical."""
    if not (math.isfinite(front_distance_m) and front_distance_m > 0):
        raise InputError(f"front_distance_m must be > 0, got {front_distance_m}")
    x = FRONT_X + front_distance_m + 0.05
    return Scene((GroundPlane(material=Material(texture="gravel", texture_scale_m=1.0, albedo=0.5)),
                  Box((x, lateral_m, 0.5), (0.1, 4.0, 1.0), yaw=yaw,
                      material=Material(texture=texture, texture_scale_m=0.6, albedo=albedo, color=color),
                      object_id=5)),
                 Lighting(ambient=0.6, sun=0.4, sun_direction=(0.25, 0.15, 0.95), brightness=brightness, sky=0.5),
                 name=f"wall-{front_distance_m:.3f}")


def wall_detections(front_distance_m: float, detector: str, *, n_frames: int = 3, rng: RngLike = 0,
                    webcam: WebcamConfig | None = None, brightness: float = 1.0, yaw: float = 0.0,
                    texture: str = "flat", robust: RobustDetectorConfig | None = None,
                    beams: str = "scenario") -> tuple[list[DotDetection], SimFrame]:
    """Detections of ``n_frames`` noisy frames of a wall at ``front_distance_m``."""
    gen = as_generator(rng)
    webcam = webcam or WebcamConfig()
    mount, pointers = rig(beams=beams)
    scene = wall_scene(front_distance_m, yaw=yaw, brightness=brightness, texture=texture)
    body = Pose()
    out = []
    frame = None
    for _ in range(n_frames):
        frame = render_laser_frame(scene, mount, pointers, body, webcam=webcam, rng=gen,
                                   gain=webcam.gain(brightness))
        kw = {"config": robust} if detector == "robust" and robust is not None else {}
        out.append(detect_dots(frame.rgb, detector, **kw))
    assert frame is not None
    return out, frame


def measure_table(detector: str, *, distances_m: Sequence[float] | None = None, n_frames: int = 3,
                  rng: RngLike = 0, webcam: WebcamConfig | None = None,
                  beams: str = "scenario") -> tuple[np.ndarray, np.ndarray]:
    """The paper's calibration on the simulated rig: the dots' position (median of
    ``n_frames``, over both dots, the right one mirrored) at a wall at each distance (default: Table 1's distances).

    Returns ``(positions px, distances m)``; a distance where the dot was never found, was
    clipped by the image edge, or was not further out than at the previous distance is left
    out (so positions strictly increase)."""
    gen = as_generator(rng)
    dist = paper_table()[1] if distances_m is None else np.asarray(distances_m, float)
    pos: list[float] = []
    kept: list[float] = []
    for d in dist:
        dets, _ = wall_detections(float(d), detector, n_frames=n_frames, rng=gen, webcam=webcam,
                                  beams=beams)
        p = np.array([x for det in dets for x in det.positions], float)
        p = p[np.isfinite(p)]
        if not p.size:
            continue
        m = float(np.median(p))
        # a dot clipped by the image edge (position <= 1 px) or not further out than the
        # previous, nearer distance's is not a usable table entry
        if m <= 1.0 or (pos and m <= pos[-1]):
            continue
        pos.append(m)
        kept.append(float(d))
    return np.array(pos), np.array(kept)


def wall_frames(distances_m: Sequence[float], *, n_frames: int = 3, rng: RngLike = 0,
                webcam: WebcamConfig | None = None, beams: str = "scenario", brightness: float = 1.0,
                texture: str = "flat", mount: CameraMount | None = None) -> tuple[list[np.ndarray], list[float], list[SimFrame]]:
    """``n_frames`` noisy webcam frames of a wall square ahead at each distance (the frames
    ``focalnav laser calibrate-frames`` takes): ``(rgb frames, their distances, SimFrames)``.
    ``mount`` replaces the rig's webcam (e.g. a 640 x 480 one)."""
    gen = as_generator(rng)
    webcam = webcam or WebcamConfig()
    cam, pointers = rig(beams=beams)
    cam = mount or cam
    rgbs, dists, sims = [], [], []
    for d in distances_m:
        scene = wall_scene(float(d), brightness=brightness, texture=texture)
        for _ in range(n_frames):
            fr = render_laser_frame(scene, cam, pointers, Pose(), webcam=webcam, rng=gen,
                                    gain=webcam.gain(brightness))
            rgbs.append(fr.rgb)
            dists.append(float(d))
            sims.append(fr)
    return rgbs, dists, sims


def measure_rig(detector: str, method: str, *, distances_m: Sequence[float] | None = None, n_frames: int = 3,
                rng: RngLike = 0, webcam: WebcamConfig | None = None, beams: str = "scenario"):
    """The paper's calibration on the simulated rig, one table per pointer: frames of a wall at
    each distance (default Table 1's) through :func:`~focalnav.systems.laser.ranging.calibrate_frames`
    with ``detector`` and ``method``. A distance where a dot was clipped by the image edge
    (position <= 1 px) or not further out than at the previous distance is left out of that
    pointer's table (as :func:`measure_table` does). Returns the FramesCalibration."""
    from focalnav.systems.laser.ranging import calibrate_frames

    dist = paper_table()[1] if distances_m is None else np.asarray(distances_m, float)
    rgbs, ds, _ = wall_frames(dist, n_frames=n_frames, rng=rng, webcam=webcam, beams=beams)
    dets = [detect_dots(f, detector) for f in rgbs]
    keep = np.ones(len(rgbs), bool)
    for side in (0, 1):
        last = -np.inf
        for d in dist:
            idx = [k for k, dk in enumerate(ds) if dk == float(d)]
            p = np.array([dets[k].positions[side] for k in idx])
            fin = p[np.isfinite(p)]
            m = float(np.median(fin)) if fin.size else np.nan
            if not np.isfinite(m) or m <= 1.0 or m <= last:
                keep[idx] = False  # the frames of this distance are not usable
            else:
                last = m
    rgbs = [f for f, k in zip(rgbs, keep, strict=True) if k]
    ds = [d for d, k in zip(ds, keep, strict=True) if k]
    return calibrate_frames(rgbs, ds, method=method, detector=detector)


def pinhole_table(rng: RngLike, *, n: int = 12, near_m: float = 0.3, far_m: float = 4.0,
                  noise_px: float = 0.1) -> tuple[np.ndarray, np.ndarray, tuple[float, float, float, float]]:
    """A calibration table of a seeded pinhole rig: a laser ``h`` m beside the camera (drawn
    in 3-8 cm), its beam turned ``eps`` rad towards the axis (0-1 deg), focal length ``f`` px
    (400-800) with the image centre at column ``c`` (320); ``n`` uneven distances (geometric
    steps from ``near_m`` to ``far_m``, the inner ones jittered by up to +-35 % of a step);
    the dot's column
    ``c - f * (h - D tan(eps)) / D`` plus Gaussian noise of ``noise_px`` (default 0.1 px,
    twice the robust detector's scatter on the simulated rig's walls; the left pointer:
    position = column). Returns ``(positions, distances, (h, eps, f, c))``; :func:`pinhole_position`
    gives noise-free positions for held-out distances."""
    gen = as_generator(rng)
    h = float(gen.uniform(0.03, 0.08))
    eps = float(np.radians(gen.uniform(0.0, 1.0)))
    f = float(gen.uniform(400.0, 800.0))
    c = 320.0
    t = np.arange(n) / (n - 1)
    t[1:-1] += gen.uniform(-0.35, 0.35, n - 2) / (n - 1)
    dist = near_m * (far_m / near_m) ** t
    pos = pinhole_position(dist, (h, eps, f, c)) + gen.normal(0.0, noise_px, n)
    return pos, dist, (h, eps, f, c)


def pinhole_position(distances_m: np.ndarray, rig_params: tuple[float, float, float, float]) -> np.ndarray:
    """The noise-free dot column of :func:`pinhole_table`'s rig at ``distances_m``."""
    h, eps, f, c = rig_params
    d = np.asarray(distances_m, float)
    return c - f * (h - d * np.tan(eps)) / d


__all__ = ["BEAMS", "FRONT_X", "SCENARIOS", "SimFrame", "WebcamConfig", "front_distance", "measure_rig",
           "measure_table", "pinhole_position", "pinhole_table", "render_laser_frame", "rig", "wall_detections",
           "wall_frames", "wall_scene", "webcam_image"]
