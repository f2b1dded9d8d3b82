"""The VO-failure pipeline, part 1: the configuration, the recorded drive and its ground regions.

Follows ``predicting-vo-failure-offroad`` (Sec. III):

- :func:`record_drive` renders the forward stereo camera of ``vofail-offroad-v2`` (default;
  ``vofail-offroad-v1`` is kept) along the scripted route (kinematic route poses, 15 Hz; the
  route is straight), with seeded camera noise.

Frames: world (x forward along the route, z up), camera (x right, y down, z forward), metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from focalnav.core.config import param, validate
from focalnav.core.errors import InputError
from focalnav.core.geometry import Pose
from focalnav.core.rng import as_generator
from focalnav.world.camera import Camera
from focalnav.world.preview import render_views
from focalnav.world.scenarios import get_scenario, offroad_v2_layout, route_poses
from focalnav.world.scene import Box

#: The off-road scenario the pipeline drives by default (``vofail-offroad-v1`` is kept).
SCENARIO_ID = "vofail-offroad-v2"
SCENARIOS = ("vofail-offroad-v1", "vofail-offroad-v2")
#: Labels: ``local`` (VO error over the last ``local_window_m`` before the place) or the
#: paper's ``since-restart`` (VO error since the last restart, at the time the place is reached).
LABELS = ("local", "since-restart")

#: Ground region of each patch texture of the off-road scene (texture, dark?) -> region name.
_REGION = {"flat": "low texture", "stripes": "repetitive", "checker": "repetitive", "grass": "grass",
           "noise": "dark"}


@dataclass(frozen=True)
class VOFailConfig:
    """Parameters of the VO-failure pipeline (defaults: the paper's, scaled to the simulation)."""

    seed: int = param(0, "scene layout (v1) and camera noise seed", ge=0)
    distance_m: float = param(400.0, "distance driven along the route (m; v1 has 195 m, v2 400 m)", gt=1, le=400)
    scenario: str = param(SCENARIO_ID, "off-road scenario driven", choices=SCENARIOS)
    camera_noise: float = param(2.0, "camera read noise (grey levels, 1 sigma)", ge=0, le=50)
    threshold_m: float = param(5.0, "VO restarts from ground truth beyond this error (m)", gt=0)
    calib_m: float = param(3.0, "sub-trajectories are similarity-calibrated after this travel (m)", gt=0)
    calib_scale_bound: float = param(0.0, "calibration scale clipped to [1/(1+b), 1+b]; 0: unbounded (v2)", ge=0,
                                     le=10)
    calib_collinear_ratio: float = param(0.0, "calibration uses the collinear fallback when the spread across the "
                                         "route is below this fraction of that along it; 0: only when Umeyama "
                                         "fails (v2)", ge=0, lt=1)
    good_m: float = param(1.0, "since-restart label: good when the later VO error is below this (m)", gt=0)
    label: str = param("local", "patch label: local window error or the paper's error since restart",
                       choices=LABELS)
    local_window_m: float = param(5.0, "local label: VO error over this much driving before the place (m)", gt=0)
    local_good_m: float = param(0.5, "local label: good when that windowed error is below this (m)", gt=0)
    local_lead_m: float = param(2.5, "local label: the window ends this far before the place, where the VO "
                                "was tracking the ground around it (m)", ge=0)
    sample_m: float = param(0.1, "true pose sampled every (m)", gt=0)
    back_step_m: float = param(0.3, "back-projection into images this far apart (m)", gt=0)
    back_max_m: float = param(10.0, "back-projection up to this far back (m)", gt=0)
    patch_h: int = param(16, "patch height (px); paper 100 on 600-row images", ge=2, le=240)
    patch_w: int = param(96, "patch width (px); paper 600 on 800-col images", ge=2, le=320)
    block_m: float = param(10.0, "road blocks of this length go whole into one split (m)", gt=0)
    guard_m: float = param(5.0, "training/validation patches this close to a held-out block are dropped (m)", ge=0)

    def __post_init__(self) -> None:
        validate(self)
        route = get_scenario(self.scenario).route_length_m
        if self.distance_m > route:
            raise InputError(f"distance_m {self.distance_m:g} is longer than the {self.scenario} route ({route:g} m)")

    @property
    def label_good_m(self) -> float:
        """The good/poor threshold of the chosen label (m)."""
        return self.local_good_m if self.label == "local" else self.good_m


@dataclass(frozen=True)
class DriveLog:
    """A recorded drive.

    Attributes
    ----------
    times_s : ndarray (N,), s
    body_xyz : ndarray (N, 3), true vehicle positions in the world (m)
    cam2world : ndarray (N, 4, 4), true left-camera poses
    left, right : ndarray (N, H, W), uint8, grey images of the rectified pair
    regions : tuple of N str, ground region under the vehicle
    focal_px, principal_point, baseline_m : left camera intrinsics (px) and stereo baseline (m)
    """

    times_s: np.ndarray
    body_xyz: np.ndarray
    cam2world: np.ndarray
    left: np.ndarray
    right: np.ndarray
    regions: tuple[str, ...]
    focal_px: float
    principal_point: tuple[float, float]
    baseline_m: float

    @property
    def K(self) -> np.ndarray:
        """Intrinsics (3, 3)."""
        cx, cy = self.principal_point
        return np.array([[self.focal_px, 0, cx], [0, self.focal_px, cy], [0, 0, 1.0]])

    @property
    def path_m(self) -> np.ndarray:
        """(N,) true distance driven up to each frame (m)."""
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.body_xyz, axis=0), axis=1))])


def ground_regions(seed: int, x_m: np.ndarray, scenario: str = SCENARIO_ID) -> tuple[str, ...]:
    """Ground region of the off-road scene at route positions ``x_m`` (N,) m: ``gravel``,
    ``low texture``, ``repetitive``, ``grass``, ``dark`` (v1: albedo below 0.2) or, in v2,
    ``buildings`` (gravel with facades beside the track)."""
    if scenario == "vofail-offroad-v2":
        layout = offroad_v2_layout()
        edges = np.array([a for _n, a, _b in layout])
        k = np.clip(np.searchsorted(edges, np.asarray(x_m, float), side="right") - 1, 0, len(layout) - 1)
        return tuple(layout[i][0] for i in k)
    scene = get_scenario(scenario).scene(seed, 0.0)
    patches = [p for p in scene.primitives if isinstance(p, Box) and 100 <= p.object_id < 200]
    out = []
    for x in np.asarray(x_m, float):
        name = "gravel"
        for p in patches:
            if abs(x - p.center[0]) <= p.size[0] / 2:
                name = "dark" if p.material.albedo < 0.2 else _REGION.get(p.material.texture, p.material.texture)
        out.append(name)
    return tuple(out)


def record_drive(config: VOFailConfig | None = None) -> DriveLog:
    """Render the forward stereo camera of ``config.scenario`` along its route, with seeded
    Gaussian read noise (``camera_noise`` grey levels) on each image."""
    c = config or VOFailConfig()
    sc = get_scenario(c.scenario)
    mount = sc.cameras[0]
    camera = Camera(mount.width, mount.height, mount.fov_deg)
    n = int(np.floor(c.distance_m / sc.speed_mps * mount.rate_hz)) + 1
    times = np.arange(n) / mount.rate_hz
    poses = route_poses(sc, times)
    rng = as_generator(c.seed)
    half = Pose(np.eye(3), [-mount.baseline_m / 2, 0.0, 0.0])
    left, right, c2w = [], [], []
    for body2world, t in zip(poses, times, strict=True):
        views = render_views(sc, mount, body2world, float(t), seed=c.seed)
        for out, name in ((left, "left"), (right, "right")):
            img = views[f"{mount.name}-{name}"].irradiance * 255.0
            img = img + rng.normal(0.0, c.camera_noise, img.shape) if c.camera_noise else img
            out.append(np.clip(np.round(img), 0, 255).astype(np.uint8))
        c2w.append(body2world.compose(mount.cam2body).compose(half).matrix)
    body = np.array([p.translation for p in poses])
    return DriveLog(times, body, np.array(c2w), np.array(left), np.array(right),
                    ground_regions(c.seed, body[:, 0], c.scenario), camera.focal_px, camera.principal_point,
                    mount.baseline_m)


__all__ = ["LABELS", "SCENARIOS", "SCENARIO_ID", "DriveLog", "VOFailConfig", "ground_regions", "record_drive"]
