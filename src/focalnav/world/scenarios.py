"""A library of named, versioned scenarios: one or more per paper.

A :class:`Scenario` is data: how to build its (seeded) scene, which vehicle drives where, the
cameras and sensors mounted on it, lasers, moving obstacles, and, for the downward multirotor
camera, the large textured field rendered by homography. Experiments build their trials from
scenarios; ``focalnav world scenarios`` lists them and ``focalnav world render`` previews one.

Ids are versioned like experiment ids (``proximity-train-room-a-v1``): a change that alters
what a scenario renders or how its vehicle moves gets a new version.

Units: metres, seconds, radians inside; ``*_deg`` only in camera fields of view. World frame
x east, y north, z up; mounts are ``*2body`` poses (body x forward, y left, z up).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from focalnav.core.errors import ConfigError
from focalnav.core.geometry import DOWNWARD_CAM2BODY, FORWARD_CAM2BODY, Pose, rot_y
from focalnav.core.rng import as_generator
from focalnav.world.scene import Box, Cylinder, GroundPlane, Lighting, Material, Scene

VEHICLES = ("ackermann-car", "diff-rover", "multirotor", "offroad-car")


@dataclass(frozen=True)
class CameraMount:
    """A camera on the vehicle: image size, horizontal field of view, ``cam2body`` pose,
    frame rate, and a stereo baseline (the right camera is displaced along camera +x)."""

    name: str
    width: int
    height: int
    fov_deg: float
    cam2body: Pose
    rate_hz: float
    baseline_m: float | None = None


@dataclass(frozen=True)
class SensorMount:
    """A sensor on the vehicle: its kind (``ir``, ``sonar``, ``imu``, ``gps``, ``gps-rtk``,
    ``rangefinder``, ``mocap``), the ``sensor2body`` pose (the sensor looks along its +x) and
    the rate (Hz)."""

    name: str
    kind: str
    sensor2body: Pose = field(default_factory=Pose)
    rate_hz: float = 50.0


@dataclass(frozen=True)
class LaserMount:
    """A laser pointer: ray origin and direction in the body frame."""

    name: str
    origin_body: tuple[float, float, float]
    direction_body: tuple[float, float, float]


@dataclass(frozen=True)
class MovingBox:
    """A box that moves linearly (``velocity`` m/s, xy) between ``t_start`` and ``t_end`` and
    optionally sways sideways (``sway_m`` amplitude at ``sway_hz``, like wind-moved grass)."""

    box: Box
    velocity: tuple[float, float] = (0.0, 0.0)
    t_start: float = 0.0
    t_end: float = np.inf
    sway_m: float = 0.0
    sway_hz: float = 0.0
    phase: float = 0.0

    def at(self, t: float) -> Box:
        """The box at time ``t`` (s): before ``t_start`` it waits, after ``t_end`` it stops."""
        tau = float(np.clip(t, self.t_start, self.t_end)) - self.t_start
        cx, cy, cz = self.box.center
        sway = self.sway_m * np.sin(2 * np.pi * self.sway_hz * t + self.phase)
        return Box((cx + self.velocity[0] * tau + sway, cy + self.velocity[1] * tau, cz),
                   self.box.size, self.box.yaw, self.box.material, self.box.object_id)


@dataclass(frozen=True)
class GroundField:
    """A large flat textured field for the downward camera (rendered by homography):
    ``texture`` tiled over ``size_m`` (x, y) centred on ``centre_xy``, with an optional ring
    target (``target_rings`` boundaries, ``target_diameter_m``) at ``target_xy``."""

    texture: str
    size_m: tuple[float, float]
    metres_per_pixel: float
    centre_xy: tuple[float, float] = (0.0, 0.0)
    texture_scale_m: float = 4.0
    target_xy: tuple[float, float] | None = None
    target_diameter_m: float = 1.0
    target_rings: int = 5


@dataclass(frozen=True)
class Scenario:
    """A named, versioned scenario. ``build(seed)`` makes its static scene; waypoints are the
    scripted route (x, y, z) the vehicle follows at ``speed_mps``."""

    id: str
    title: str
    paper: str
    summary: str
    build: Callable[[int], Scene]
    vehicle: str
    start: tuple[float, float, float, float]  # x, y, z, yaw
    waypoints: tuple[tuple[float, float, float], ...]
    speed_mps: float
    rate_hz: float
    duration_s: float
    cameras: tuple[CameraMount, ...] = ()
    sensors: tuple[SensorMount, ...] = ()
    lasers: tuple[LaserMount, ...] = ()
    moving: tuple[MovingBox, ...] = ()
    ground_field: GroundField | None = None
    loop_route: bool = False

    def __post_init__(self) -> None:
        if self.vehicle not in VEHICLES:
            raise ConfigError(f"scenario {self.id}: unknown vehicle {self.vehicle!r} (known: {', '.join(VEHICLES)})")
        if self.speed_mps <= 0 or self.rate_hz <= 0 or self.duration_s <= 0:
            raise ConfigError(f"scenario {self.id}: speed, rate and duration must be > 0")

    def scene(self, seed: int = 0, t: float = 0.0) -> Scene:
        """The scene at time ``t`` (s): the static scene of ``seed`` plus the moving boxes."""
        static = _built(self.build, int(seed))
        if not self.moving:
            return static
        return static.with_primitives(*(m.at(t) for m in self.moving))

    @property
    def route_length_m(self) -> float:
        pts = np.array([self.start[:3], *self.waypoints], dtype=float)
        if self.loop_route:
            pts = np.vstack([pts, pts[:1]])
        return float(np.linalg.norm(np.diff(pts[:, :2], axis=0), axis=1).sum())


def indoor_lighting(brightness: float = 1.0) -> Lighting:
    """Ceiling lights: mostly diffuse, from above, so walls facing any way stay visible."""
    return Lighting(ambient=0.6, sun=0.4, sun_direction=(0.25, 0.15, 0.95), brightness=brightness, sky=0.5)


@lru_cache(maxsize=64)
def _built(build: Callable[[int], Scene], seed: int) -> Scene:
    """Static scenes are deterministic in the seed: build each once."""
    return build(seed)


# ---------------------------------------------------------------------------- building blocks
WALL_T = 0.1


def room(width: float, depth: float, height: float, wall: Material, *, first_id: int = 10,
         centre: tuple[float, float] = (0.0, 0.0)) -> list[Box]:
    """Four walls (boxes) enclosing a ``width`` (x) by ``depth`` (y) room."""
    cx, cy = centre
    z = height / 2
    return [
        Box((cx, cy + depth / 2 + WALL_T / 2, z), (width + 2 * WALL_T, WALL_T, height), material=wall, object_id=first_id),
        Box((cx, cy - depth / 2 - WALL_T / 2, z), (width + 2 * WALL_T, WALL_T, height), material=wall, object_id=first_id + 1),
        Box((cx + width / 2 + WALL_T / 2, cy, z), (WALL_T, depth, height), material=wall, object_id=first_id + 2),
        Box((cx - width / 2 - WALL_T / 2, cy, z), (WALL_T, depth, height), material=wall, object_id=first_id + 3),
    ]


def _distance_to_path(x: float, y: float, path: np.ndarray) -> float:
    """Distance (m) from point (x, y) to the polyline ``path`` (K, 2)."""
    if len(path) == 0:
        return np.inf
    if len(path) == 1:
        return float(np.hypot(x - path[0, 0], y - path[0, 1]))
    a, b = path[:-1], path[1:]
    ab = b - a
    denom = np.maximum((ab ** 2).sum(axis=1), 1e-12)
    u = np.clip(((np.array([x, y]) - a) * ab).sum(axis=1) / denom, 0, 1)
    closest = a + u[:, None] * ab
    return float(np.hypot(closest[:, 0] - x, closest[:, 1] - y).min())


def scatter_boxes(rng: np.random.Generator, n: int, area: tuple[float, float, float, float], *,
                  keep_clear: tuple[float, float, float], sizes: tuple[float, float],
                  textures: tuple[str, ...], first_id: int,
                  path: tuple[tuple[float, float], ...] = (), path_clearance: float = 0.6) -> list[Box]:
    """``n`` boxes with random size/yaw/texture in ``area`` (x0, x1, y0, y1), at least
    ``keep_clear[2]`` m from point ``keep_clear[:2]`` (the start), ``path_clearance`` m from the
    polyline ``path`` (the scripted route), and not overlapping."""
    path_xy = np.array(path, dtype=float).reshape(-1, 2)
    boxes: list[Box] = []
    tries = 0
    while len(boxes) < n and tries < 2000:
        tries += 1
        sx, sy, sz = rng.uniform(sizes[0], sizes[1], 3)
        x = rng.uniform(area[0] + sx, area[1] - sx)
        y = rng.uniform(area[2] + sy, area[3] - sy)
        r = np.hypot(sx, sy) / 2
        if np.hypot(x - keep_clear[0], y - keep_clear[1]) < keep_clear[2] + r:
            continue
        if _distance_to_path(x, y, path_xy) < path_clearance + r:
            continue
        if any(np.hypot(x - b.center[0], y - b.center[1]) < r + np.hypot(*b.size[:2]) / 2 + 0.3 for b in boxes):
            continue
        tex = textures[int(rng.integers(len(textures)))]
        mat = Material(texture=tex, texture_scale_m=float(rng.uniform(0.4, 1.2)),
                       albedo=float(rng.uniform(0.4, 0.9)),
                       color=tuple(float(c) for c in rng.uniform(0.4, 1.0, 3)))
        boxes.append(Box((float(x), float(y), float(sz / 2)), (float(sx), float(sy), float(sz)),
                         yaw=float(rng.uniform(0, np.pi)), material=mat, object_id=first_id + len(boxes)))
    return boxes


def chair(x: float, y: float, yaw: float, object_id: int) -> list[Box | Cylinder]:
    """Four thin legs and a seat: the proximity paper's hard case for IR sensors."""
    c, s = np.cos(yaw), np.sin(yaw)
    legs: list[Box | Cylinder] = []
    for dx, dy in ((0.2, 0.2), (0.2, -0.2), (-0.2, 0.2), (-0.2, -0.2)):
        legs.append(Cylinder((x + c * dx - s * dy, y + s * dx + c * dy), 0.015, 0.0, 0.45,
                             material=Material(texture="flat", albedo=0.3), object_id=object_id))
    legs.append(Box((x, y, 0.47), (0.45, 0.45, 0.04), yaw=yaw,
                    material=Material(texture="noise", albedo=0.5), object_id=object_id))
    return legs


def _car_mounts(camera_height: float = 0.15) -> tuple[tuple[CameraMount, ...], tuple[SensorMount, ...]]:
    """The proximity RC car: a forward SCAMP-5 (256 x 256) and three IR sensors at -30/0/+30 deg."""
    cam = CameraMount("ppa", 256, 256, 60.0, Pose(FORWARD_CAM2BODY, [0.12, 0.0, camera_height]), 50.0)
    irs = tuple(SensorMount(f"ir-{side}", "ir", Pose.from_xyz_rpy(0.2, 0.0, 0.08, yaw=np.deg2rad(a)), 50.0)
                for side, a in (("left", 30.0), ("centre", 0.0), ("right", -30.0)))
    return (cam,), (*irs, SensorMount("mocap", "mocap", rate_hz=50.0))


# ---------------------------------------------------------------------------- scenario builders
def _loop_path(points: tuple[tuple[float, float, float], ...],
               start: tuple[float, float] = (0.0, 0.0)) -> tuple[tuple[float, float], ...]:
    """The closed polyline (xy) of a looping route from ``start`` through ``points``."""
    return (start, *((p[0], p[1]) for p in points), start)


def _train_room(width: float, depth: float, wall_tex: str, floor_tex: str, n_boxes: int,
                brightness: float, route: tuple[tuple[float, float, float], ...]) -> Callable[[int], Scene]:
    def build(seed: int) -> Scene:
        rng = as_generator(seed)
        prims = [GroundPlane(material=Material(texture=floor_tex, texture_scale_m=1.5, albedo=0.55))]
        prims += room(width, depth, 1.0, Material(texture=wall_tex, texture_scale_m=1.5, albedo=0.75))
        prims += scatter_boxes(rng, n_boxes, (-width / 2, width / 2, -depth / 2, depth / 2),
                               keep_clear=(0.0, 0.0, 0.8), sizes=(0.3, 0.8),
                               textures=("brick", "gravel", "checker", "noise", "stripes"), first_id=20,
                               path=_loop_path(route), path_clearance=0.3)
        return Scene(tuple(prims), indoor_lighting(brightness), name=f"room-{width}x{depth}")
    return build


def _test_room(seed: int) -> Scene:
    del seed  # the systematic experiment's room is fixed
    prims: list = [GroundPlane(material=Material(texture="gravel", texture_scale_m=1.0, albedo=0.45))]
    prims += room(6.0, 4.0, 1.2, Material(texture="stripes", texture_scale_m=0.8, albedo=0.8))
    # the container: hard for IR (dark, glossy), visually like the boxes and desks of training
    prims.append(Box((0.0, 0.0, 0.2), (0.5, 0.35, 0.4),
                     material=Material(texture="noise", texture_scale_m=0.5, albedo=0.35,
                                       color=(0.3, 0.35, 0.8), ir_dark=True), object_id=40))
    return Scene(tuple(prims), indoor_lighting(0.75), name="test-room")


def _test_room_v2(seed: int) -> Scene:
    """proximity-test-room-v1's geometry and container, with textures and lighting of its own
    (no wall or floor texture of the training rooms: rings walls, grass-like carpet, dimmer
    light from another side) and two boxes off the course (the paper's room had furniture)."""
    del seed  # fixed, like v1
    prims: list = [GroundPlane(material=Material(texture="grass", texture_scale_m=1.2, albedo=0.4))]
    prims += room(6.0, 4.0, 1.2, Material(texture="rings", texture_scale_m=1.0, albedo=0.7, color=(0.95, 0.9, 0.8)))
    prims.append(Box((0.0, 0.0, 0.2), (0.5, 0.35, 0.4),
                     material=Material(texture="noise", texture_scale_m=0.5, albedo=0.35,
                                       color=(0.3, 0.35, 0.8), ir_dark=True), object_id=40))
    prims.append(Box((1.6, 1.3, 0.3), (0.6, 0.5, 0.6), yaw=0.3,
                     material=Material(texture="checker", texture_scale_m=0.6, albedo=0.6), object_id=20))
    prims.append(Box((1.4, -1.4, 0.25), (0.5, 0.5, 0.5), yaw=-0.2,
                     material=Material(texture="brick", texture_scale_m=0.8, albedo=0.55), object_id=21))
    lighting = Lighting(ambient=0.5, sun=0.5, sun_direction=(-0.4, 0.3, 0.85), brightness=0.65, sky=0.5)
    return Scene(tuple(prims), lighting, name="test-room-v2")


def _free_roam(seed: int) -> Scene:
    rng = as_generator(seed)
    prims: list = [GroundPlane(material=Material(texture="noise", texture_scale_m=2.0, albedo=0.5))]
    prims += room(8.0, 6.0, 1.0, Material(texture="brick", texture_scale_m=1.5, albedo=0.7))
    prims += scatter_boxes(rng, 5, (-4, 4, -3, 3), keep_clear=(0.0, 0.0, 1.0), sizes=(0.3, 0.9),
                           textures=("gravel", "checker", "noise"), first_id=20,
                           path=_loop_path(_ROUTE_ROAM), path_clearance=0.4)
    route = np.array(_loop_path(_ROUTE_ROAM))
    for k in range(4):
        x, y = rng.uniform(-3.5, 3.5), rng.uniform(-2.5, 2.5)
        if np.hypot(x, y) > 1.2 and _distance_to_path(x, y, route) > 0.7:
            prims += chair(float(x), float(y), float(rng.uniform(0, np.pi)), 50 + k)
    for k in range(3):  # low steps a car bumps into
        x, y = rng.uniform(-3.5, 3.5), rng.uniform(-2.5, 2.5)
        if np.hypot(x, y) > 1.2 and _distance_to_path(x, y, route) > 0.8:
            prims.append(Box((float(x), float(y), 0.03), (0.8, 0.3, 0.06), yaw=float(rng.uniform(0, np.pi)),
                             material=Material(texture="flat", albedo=0.6), object_id=60 + k))
    return Scene(tuple(prims), indoor_lighting(0.9), name="free-roam")


def _laser_course(brightness: float) -> Callable[[int], Scene]:
    def build(seed: int) -> Scene:
        rng = as_generator(seed)
        prims: list = [GroundPlane(material=Material(texture="gravel", texture_scale_m=1.0, albedo=0.5))]
        prims += room(5.0, 5.0, 0.8, Material(texture="flat", albedo=0.8, color=(0.9, 0.9, 0.85)))
        prims += scatter_boxes(rng, 6, (-2.5, 2.5, -2.5, 2.5), keep_clear=(-1.8, 0.0, 0.6),
                               sizes=(0.25, 0.6), textures=("flat", "noise", "checker"), first_id=20,
                               path=_loop_path(_ROUTE_LASER, (-1.8, 0.0)), path_clearance=0.35)
        return Scene(tuple(prims), indoor_lighting(brightness),
                     name=f"laser-course-{brightness}")
    return build


def _field(seed: int) -> Scene:
    del seed
    return Scene((GroundPlane(material=Material(texture="grass", texture_scale_m=4.0, albedo=0.6)),),
                 Lighting(brightness=1.0, sky=1.0), name="field")


def _offroad(seed: int) -> Scene:
    """An off-road course: patches of low texture, repetitive texture, grass, dark ground, and
    high-contrast buildings beside the track (the VO-failure paper's failure causes)."""
    rng = as_generator(seed)
    prims: list = [GroundPlane(material=Material(texture="gravel", texture_scale_m=3.0, albedo=0.55))]
    patches = (("flat", 0.6, "low texture"), ("stripes", 0.7, "repetitive"), ("checker", 0.7, "repetitive"),
               ("grass", 0.6, "grass"), ("noise", 0.12, "dark"), ("flat", 0.08, "dark"))
    x = 10.0
    k = 0
    while x < 190:
        tex, albedo, _ = patches[k % len(patches)]
        length = float(rng.uniform(12, 25))
        prims.append(Box((x + length / 2, 0.0, 0.005), (length, 14.0, 0.01),
                         material=Material(texture=tex, texture_scale_m=float(rng.uniform(0.5, 2.0)), albedo=albedo),
                         object_id=100 + k))
        x += length + float(rng.uniform(5, 15))
        k += 1
    for j in range(8):  # buildings: tall high-contrast boxes beside the track
        side = 1 if j % 2 else -1
        bx = float(rng.uniform(20, 190))
        prims.append(Box((bx, side * float(rng.uniform(12, 20)), 4.0), (float(rng.uniform(5, 10)), 6.0, 8.0),
                         yaw=float(rng.uniform(-0.3, 0.3)),
                         material=Material(texture="checker", texture_scale_m=2.0, albedo=0.9), object_id=200 + j))
    return Scene(tuple(prims), Lighting(brightness=1.0, shadows=False, sky=1.0), name="offroad")


def _offroad_grass() -> tuple[MovingBox, ...]:
    """Tufts of tall grass swaying in the wind along the track edges."""
    rng = as_generator(7)
    tufts = []
    for k in range(40):
        x = float(rng.uniform(30, 80))
        y = float(rng.choice([-1, 1]) * rng.uniform(3, 7))
        box = Box((x, y, 0.4), (0.08, 0.3, 0.8), yaw=float(rng.uniform(0, np.pi)),
                  material=Material(texture="grass", texture_scale_m=0.5, albedo=0.5), object_id=300 + k)
        tufts.append(MovingBox(box, sway_m=0.06, sway_hz=float(rng.uniform(0.5, 1.5)), phase=float(rng.uniform(0, 6.3))))
    return tuple(tufts)


#: Ground regions of ``vofail-offroad-v2`` (the VO-failure paper's causes, and buildings).
OFFROAD_V2_REGIONS = ("gravel", "low texture", "repetitive", "grass", "dark", "buildings")
_OFFROAD_V2_LENGTH_M = 400.0
_OFFROAD_V2_BUFFER_M = 12.0  # plain gravel between buildings and any other region


@lru_cache(maxsize=1)
def offroad_v2_layout() -> tuple[tuple[str, float, float], ...]:
    """The regions of ``vofail-offroad-v2`` along the route: ``(region, x0, x1)`` in metres.

    A 10 m gravel lead-in, then rounds of all six regions in shuffled order (each round a
    fresh permutation, never the same region twice in a row), each 18-24 m long, up to 400 m.
    A ``buildings`` stretch is always flanked by plain gravel: where its neighbour is another
    region a 12 m gravel buffer is put between them, so that no other region's places are
    tracked on facades ahead or behind (tall facades are seen from afar). The layout is one
    fixed draw (seed 2026): the moving grass of a scenario cannot depend on the scene seed, so
    every seed shares it (seeds vary camera noise and RANSAC draws)."""
    rng = as_generator(2026)
    segs = [("gravel", 0.0, 10.0)]
    x = 10.0
    while x < _OFFROAD_V2_LENGTH_M:
        order = [OFFROAD_V2_REGIONS[i] for i in rng.permutation(len(OFFROAD_V2_REGIONS))]
        if order[0] == segs[-1][0]:
            order = order[1:] + order[:1]
        for name in order:
            length = float(rng.uniform(18.0, 24.0))
            for part, size in ((("gravel", _OFFROAD_V2_BUFFER_M),) if "buildings" in (name, segs[-1][0])
                               and "gravel" not in (name, segs[-1][0]) else ()) + ((name, length),):
                x1 = min(x + size, _OFFROAD_V2_LENGTH_M + 10.0)
                segs.append((part, x, x1))
                x = x1
                if x >= _OFFROAD_V2_LENGTH_M:
                    break
            if x >= _OFFROAD_V2_LENGTH_M:
                break
    return tuple(segs)


#: Plain ground: fine gravel (4 m repeat, albedo 0.5) on which the VO tracks, but not perfectly
#: (its fine grain blurs out a few metres ahead); buildings stretches have the same ground.
_V2_GRAVEL = Material(texture="gravel", texture_scale_m=4.0, albedo=0.5)
_V2_GROUND = {"gravel": _V2_GRAVEL, "buildings": _V2_GRAVEL,
              "low texture": Material(texture="flat", albedo=0.6),
              "repetitive": Material(texture="checker", texture_scale_m=2.0, albedo=0.7),
              "grass": Material(texture="grass", texture_scale_m=2.0, albedo=0.7),
              "dark": Material(texture="gravel", texture_scale_m=6.0, albedo=0.35)}


def _offroad_v2(seed: int) -> Scene:
    """``vofail-offroad-v2``: contiguous 18-24 m regions (:func:`offroad_v2_layout`) across a
    40 m wide course; "buildings" stretches have gravel ground and rows of high-contrast
    facades 2.5 m either side of the track; the swaying grass is in :func:`_offroad_v2_grass`."""
    del seed  # one fixed layout (see offroad_v2_layout)
    rng = as_generator(2027)
    prims: list = [GroundPlane(material=_V2_GRAVEL)]
    facade = Material(texture="noise", texture_scale_m=0.8, albedo=0.9)
    j = 0
    for k, (name, x0, x1) in enumerate(offroad_v2_layout()):
        prims.append(Box(((x0 + x1) / 2, 0.0, 0.005), (x1 - x0, 40.0, 0.01), material=_V2_GROUND[name],
                         object_id=100 + k))
        if name != "buildings":
            continue
        for side in (-1.0, 1.0):
            bx = x0
            while bx < x1 - 2.0:
                length = float(rng.uniform(5.0, 8.0))
                prims.append(Box((bx + length / 2, side * 5.5, 3.0), (length, 6.0, 6.0), material=facade,
                                 object_id=200 + j))
                j += 1
                bx += length + 1.0
    return Scene(tuple(prims), Lighting(brightness=1.0, shadows=False, sky=1.0), name="offroad-v2")


def _offroad_v2_grass() -> tuple[MovingBox, ...]:
    """Wind-moved grass of the ``grass`` regions of ``vofail-offroad-v2``: overlapping 1.3 m
    strips of grass covering the ground, swaying 0.5 m along the track at 1.5 Hz with random
    phases, and 4 tall tufts per metre (0.5 x 0.5 x 0.9 m, 0.8-6 m beside the track) swaying
    0.4 m at 0.7-1.5 Hz."""
    rng = as_generator(2028)
    out: list[MovingBox] = []
    strip = Material(texture="grass", texture_scale_m=2.0, albedo=0.7)
    tuft = Material(texture="grass", texture_scale_m=0.5, albedo=0.6)
    for name, x0, x1 in offroad_v2_layout():
        if name != "grass":
            continue
        for i in range(int(x1 - x0)):
            box = Box((x0 + 0.5 + i, 0.0, 0.012 + 0.002 * (i % 3)), (1.3, 40.0, 0.004), material=strip,
                      object_id=300 + len(out))
            out.append(MovingBox(box, sway_m=0.5, sway_hz=1.5, phase=float(rng.uniform(0, 2 * np.pi))))
        for _ in range(int(4 * (x1 - x0))):
            x = float(rng.uniform(x0, x1))
            y = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.8, 6.0))
            box = Box((x, y, 0.45), (0.5, 0.5, 0.9), yaw=float(rng.uniform(0, np.pi)), material=tuft,
                      object_id=300 + len(out))
            out.append(MovingBox(box, sway_m=0.4, sway_hz=float(rng.uniform(0.7, 1.5)),
                                 phase=float(rng.uniform(0, 2 * np.pi))))
    return tuple(out)


def _road(seed: int) -> Scene:
    """A flat road with verges, lane stripes and roadside blocks that cast shadows across it."""
    rng = as_generator(seed)
    prims: list = [
        GroundPlane(material=Material(texture="grass", texture_scale_m=3.0, albedo=0.5, color=(0.5, 0.8, 0.4))),
        Box((100.0, 0.0, 0.002), (220.0, 7.0, 0.004), material=Material(texture="gravel", texture_scale_m=2.0,
                                                                            albedo=0.45), object_id=2),
    ]
    for k in range(20):  # dashed centre line
        prims.append(Box((5.0 + 10.0 * k, 0.0, 0.005), (3.0, 0.15, 0.002),
                         material=Material(texture="flat", albedo=0.95), object_id=3))
    for k in range(6):  # blocks beside the road, low sun: their shadows fall across it
        x = 15.0 + 30.0 * k + float(rng.uniform(-5, 5))
        prims.append(Box((x, 7.5, 3.0), (4.0, 3.0, 6.0), material=Material(texture="brick", texture_scale_m=2.0,
                                                                           albedo=0.7), object_id=10 + k))
    return Scene(tuple(prims), Lighting(brightness=1.0, ambient=0.35, sun=0.65,
                                        sun_direction=(0.2, 0.6, 0.45), shadows=True, sky=1.0), name="road")


def _road_obstacles() -> tuple[MovingBox, ...]:
    """Obstacles that enter and leave the left-front, front and right-front sub-regions."""
    mat = Material(texture="noise", texture_scale_m=0.5, albedo=0.6, color=(0.8, 0.3, 0.2))
    return (
        MovingBox(Box((25.0, 6.0, 0.5), (0.8, 0.6, 1.0), material=mat, object_id=400), (0.0, -1.5), 1.0, 5.0),
        MovingBox(Box((45.0, -6.0, 0.5), (0.8, 0.6, 1.0), material=mat, object_id=401), (0.0, 1.2), 4.0, 9.0),
        MovingBox(Box((70.0, 2.5, 0.6), (1.0, 0.8, 1.2), material=mat, object_id=402), (0.0, -1.0), 9.0, 14.0),
    )


def _complex_path() -> tuple[tuple[float, float, float], ...]:
    """A ~790 m path of straight legs with turns of various angles at 5 m height."""
    pts = [(0.0, 0.0), (60.0, 0.0), (60.0, 40.0), (20.0, 70.0), (-40.0, 70.0), (-70.0, 30.0),
           (-40.0, -10.0), (10.0, -40.0), (70.0, -40.0), (100.0, -5.0), (80.0, 45.0), (30.0, 20.0),
           (0.0, 0.0)]
    scale = 1.27  # stretches the legs to ~790 m in all
    return tuple((scale * x, scale * y, 5.0) for x, y in pts[1:])


_ROUTE_A = ((2.0, 0.0, 0.0), (2.0, 1.6, 0.0), (-2.0, 1.6, 0.0), (-2.0, -1.6, 0.0), (2.0, -1.6, 0.0))
_ROUTE_B = ((-2.5, 0.0, 0.0), (-2.5, 1.2, 0.0), (2.5, 1.2, 0.0), (2.5, -1.2, 0.0), (-2.5, -1.2, 0.0))
_ROUTE_ROAM = ((3.0, 0.0, 0.0), (3.0, 2.0, 0.0), (-3.0, 2.0, 0.0), (-3.0, -2.0, 0.0), (3.0, -2.0, 0.0))
_ROUTE_LASER = ((1.8, 0.0, 0.0), (1.8, 1.8, 0.0), (-1.8, 1.8, 0.0), (-1.8, -1.8, 0.0))
_DOWN_CAM = CameraMount("ppa-down", 256, 256, 50.0, Pose(DOWNWARD_CAM2BODY, [0.0, 0.0, -0.05]), 200.0)
_UAS_SENSORS = (SensorMount("imu", "imu", rate_hz=200.0), SensorMount("rangefinder", "rangefinder",
                Pose.from_xyz_rpy(0, 0, -0.05, pitch=np.pi / 2), 50.0), SensorMount("gps", "gps", rate_hz=5.0))
_LASERS = (LaserMount("left", (0.1, 0.06, 0.12), (1.0, -0.02, 0.0)),
           LaserMount("right", (0.1, -0.06, 0.12), (1.0, 0.02, 0.0)))
#: laser-course-v2's pointers: the same mounts turned outwards (lateral slope +-0.15), so the
#: dots are +-11 cm apart at the 0.3 m stop distance and cover most of the 26 cm wide robot
#: (v1's beams converge within +-6 cm of its axis and leave the front corners blind).
_LASERS_WIDE = (LaserMount("left", (0.1, 0.06, 0.12), (1.0, 0.15, 0.0)),
                LaserMount("right", (0.1, -0.06, 0.12), (1.0, -0.15, 0.0)))
_ROVER_SONARS = (SensorMount("sonar-left", "sonar", Pose.from_xyz_rpy(0, 0.1, 0.1, yaw=np.pi / 2), 10.0),
                 SensorMount("sonar-right", "sonar", Pose.from_xyz_rpy(0, -0.1, 0.1, yaw=-np.pi / 2), 10.0),
                 SensorMount("sonar-rear", "sonar", Pose.from_xyz_rpy(-0.12, 0, 0.1, yaw=np.pi), 10.0))
_CAR_CAMS, _CAR_SENSORS = _car_mounts()


def _stereo_mount(name: str, width: int, height: int, fov: float, baseline: float, z: float,
                  pitch: float, rate: float) -> CameraMount:
    return CameraMount(name, width, height, fov, Pose(rot_y(pitch) @ FORWARD_CAM2BODY, [0.5, baseline / 2, z]),
                       rate, baseline_m=baseline)


def _laser_scenario(scenario_id: str, title: str, summary: str, brightness: float,
                    lasers: tuple[LaserMount, ...] = _LASERS) -> Scenario:
    """The laser paper's robot (webcam, two pointers, side and rear sonar) on its course."""
    webcam = CameraMount("webcam", 320, 240, 60.0, Pose(FORWARD_CAM2BODY, [0.08, 0.0, 0.15]), 15.0)
    return Scenario(scenario_id, title, "laser-pointer-monocular-navigation", summary,
                    _laser_course(brightness), "diff-rover", (-1.8, 0.0, 0.0, 0.0), _ROUTE_LASER,
                    0.3, 15.0, 40.0, (webcam,), (*_ROVER_SONARS, SensorMount("mocap", "mocap", rate_hz=15.0)),
                    lasers, loop_route=True)


SCENARIOS: dict[str, Scenario] = {s.id: s for s in (
    Scenario("proximity-train-room-a-v1", "Proximity training room A (6 x 5 m, 7 boxes)",
             "proximity-estimation-on-sensor-features",
             "Indoor room with textured boxes where the RC car is driven to collect features and IR readings.",
             _train_room(6.0, 5.0, "brick", "noise", 7, 1.0, _ROUTE_A), "ackermann-car", (0.0, 0.0, 0.0, 0.0),
             _ROUTE_A,
             1.2, 50.0, 30.0, _CAR_CAMS, _CAR_SENSORS, loop_route=True),
    Scenario("proximity-train-room-b-v1", "Proximity training room B (7 x 4 m, 6 boxes, dimmer)",
             "proximity-estimation-on-sensor-features",
             "A second training room with other textures and lighting.",
             _train_room(7.0, 4.0, "stripes", "gravel", 6, 0.8, _ROUTE_B), "ackermann-car", (0.0, 0.0, 0.0, np.pi),
             _ROUTE_B,
             1.2, 50.0, 30.0, _CAR_CAMS, _CAR_SENSORS, loop_route=True),
    Scenario("proximity-test-room-v1", "Proximity test room with an IR-dark container",
             "proximity-estimation-on-sensor-features",
             "A different room and lighting; a container invisible to IR sits on the vehicles' course (Fig. 6c, 9).",
             _test_room, "ackermann-car", (-2.5, 0.0, 0.0, 0.0), ((2.5, 0.0, 0.0),),
             1.15, 50.0, 6.0, _CAR_CAMS, _CAR_SENSORS),
    Scenario("proximity-test-room-v2", "Proximity test room v2: own textures and lighting, container and two boxes",
             "proximity-estimation-on-sensor-features",
             "proximity-test-room-v1's layout with wall, floor and light unlike the training rooms' and two boxes "
             "off the course (the paper's test room was another building and interior style).",
             _test_room_v2, "ackermann-car", (-2.5, 0.0, 0.0, 0.0), ((2.5, 0.0, 0.0),),
             1.15, 50.0, 6.0, _CAR_CAMS, _CAR_SENSORS),
    Scenario("proximity-free-roam-v1", "Cluttered free-roaming space: chair legs and low steps",
             "proximity-estimation-on-sensor-features",
             "Uncontrolled environment of section IV-C: boxes, chairs with thin legs, low steps.",
             _free_roam, "diff-rover", (0.0, 0.0, 0.0, 0.0), _ROUTE_ROAM,
             0.7, 50.0, 40.0, _CAR_CAMS, _CAR_SENSORS, loop_route=True),
    _laser_scenario("laser-course-v1", "Laser robot obstacle course, normal lighting",
                    "A 5 x 5 m room with coloured obstacles; a tracked robot with a webcam and two red laser pointers.",
                    1.0),
    _laser_scenario("laser-course-dark-v1", "Laser robot obstacle course, bad lighting",
                    "The same course at a third of the light, to test the dot detector in bad lighting.",
                    0.35),
    _laser_scenario("laser-course-v2", "Laser robot obstacle course, normal lighting, outward beams",
                    "laser-course-v1 with the two pointers turned outwards (+-0.15 lateral slope) so the dots "
                    "cover the robot's width.", 1.0, _LASERS_WIDE),
    _laser_scenario("laser-course-dark-v2", "Laser robot obstacle course, bad lighting, outward beams",
                    "laser-course-dark-v1 with laser-course-v2's outward beams.", 0.35, _LASERS_WIDE),
    Scenario("odometry-rectangle-v1", "Multirotor 50 x 25 m rectangle at 5 m over a field, ring target",
             "ppa-visual-odometry-uas",
             "Rectangular waypoint path at 5 m AGL and 3 m/s, yawing 90 deg at each corner; a ~1 m ring target by one corner.",
             _field, "multirotor", (0.0, 0.0, 5.0, 0.0),
             ((50.0, 0.0, 5.0), (50.0, 25.0, 5.0), (0.0, 25.0, 5.0), (0.0, 0.0, 5.0)), 3.0, 200.0, 60.0,
             (_DOWN_CAM,), _UAS_SENSORS,
             ground_field=GroundField("grass", (80.0, 55.0), 0.02, centre_xy=(25.0, 12.5),
                                      target_xy=(48.0, 2.0))),
    Scenario("odometry-complex-v1", "Multirotor ~790 m complex path at 5 m over a field",
             "ppa-visual-odometry-uas",
             "The long complex flight path (Fig. 12, ~790 m) over the same kind of field.",
             _field, "multirotor", (0.0, 0.0, 5.0, 0.0), _complex_path(), 3.0, 200.0, 300.0,
             (_DOWN_CAM,), _UAS_SENSORS, ground_field=GroundField("grass", (240.0, 170.0), 0.04, centre_xy=(19.0, 19.0))),
    Scenario("vofail-offroad-v1", "Off-road course: low and repetitive texture, grass, dark patches, buildings",
             "predicting-vo-failure-offroad",
             "A 200 m off-road track with regions that make VO fail, driven with a wide forward stereo camera at 15 Hz.",
             _offroad, "offroad-car", (0.0, 0.0, 0.0, 0.0), ((100.0, 0.0, 0.0), (195.0, 0.0, 0.0)), 4.0, 15.0, 48.0,
             (_stereo_mount("stereo", 320, 240, 90.0, 0.24, 1.4, np.deg2rad(8.0), 15.0),),
             (SensorMount("imu", "imu", rate_hz=100.0), SensorMount("gps", "gps-rtk", rate_hz=10.0)),
             moving=_offroad_grass()),
    Scenario("vofail-offroad-v2", "Off-road course v2: shuffled 18-24 m regions, swaying grass, buildings",
             "predicting-vo-failure-offroad",
             "A 400 m off-road course of contiguous regions (gravel, low texture, repetitive texture, wind-moved "
             "grass, dark ground, gravel with building facades) in shuffled rounds, driven with a wide forward "
             "stereo camera at 15 Hz.",
             _offroad_v2, "offroad-car", (0.0, 0.0, 0.0, 0.0), ((_OFFROAD_V2_LENGTH_M + 5.0, 0.0, 0.0),), 4.0, 15.0,
             (_OFFROAD_V2_LENGTH_M + 5.0) / 4.0,
             (_stereo_mount("stereo", 320, 240, 90.0, 0.24, 1.4, np.deg2rad(8.0), 15.0),),
             (SensorMount("imu", "imu", rate_hz=100.0), SensorMount("gps", "gps-rtk", rate_hz=10.0)),
             moving=_offroad_v2_grass()),
    Scenario("stereo-road-v1", "Stereo car on a flat road: obstacles crossing, shadows",
             "nn-stereo-obstacle-detection",
             "A flat road; obstacles enter and leave the left-front, front and right-front sub-regions; roadside blocks cast shadows across the road.",
             _road, "ackermann-car", (0.0, -1.5, 0.0, 0.0), ((150.0, -1.5, 0.0),), 5.0, 15.0, 20.0,
             (_stereo_mount("stereo", 320, 240, 60.0, 0.3, 1.2, np.deg2rad(10.0), 15.0),),
             (SensorMount("mocap", "mocap", rate_hz=15.0),), moving=_road_obstacles()),
)}


def list_scenarios() -> tuple[Scenario, ...]:
    """Every scenario, sorted by id."""
    return tuple(SCENARIOS[k] for k in sorted(SCENARIOS))


def get_scenario(scenario_id: str) -> Scenario:
    """The scenario ``scenario_id``; an unknown id raises ConfigError listing the known ones."""
    try:
        return SCENARIOS[scenario_id]
    except KeyError:
        raise ConfigError(f"unknown scenario {scenario_id!r} (known: {', '.join(sorted(SCENARIOS))})") from None


def route_poses(scenario: Scenario, times: np.ndarray) -> list[Pose]:
    """Body poses along the scripted route at ``times`` (s), moving at ``speed_mps`` along the
    waypoint polyline (looping if ``loop_route``) with the heading of the current leg. A
    kinematic preview of where the vehicle goes; experiments drive real vehicle models."""
    pts = np.array([scenario.start[:3], *scenario.waypoints], dtype=float)
    if scenario.loop_route:
        pts = np.vstack([pts, pts[:1]])
    seg = np.diff(pts, axis=0)
    lengths = np.linalg.norm(seg[:, :2], axis=1)
    total = float(lengths.sum())
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    poses = []
    for t in np.asarray(times, dtype=float):
        s = scenario.speed_mps * t
        s = s % total if scenario.loop_route else min(s, total)
        k = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(lengths) - 1))
        frac = 0.0 if lengths[k] == 0 else (s - cum[k]) / lengths[k]
        p = pts[k] + frac * seg[k]
        yaw = float(np.arctan2(seg[k, 1], seg[k, 0])) if lengths[k] > 0 else scenario.start[3]
        poses.append(Pose.from_xyz_rpy(p[0], p[1], p[2], yaw=yaw))
    return poses
