"""Scene description: primitives with materials, lighting, and the 2-D shapes for collisions.

All coordinates are in the world frame (x east, y north, z up, metres; see
:mod:`focalnav.core.geometry`). Scenes are plain frozen data: the renderer
(:mod:`focalnav.world.render`), the ray caster (:mod:`focalnav.world.raycast`) and the
collision checks (:mod:`focalnav.world.collision`) read them.

Object ids: 0 is reserved for "nothing hit" (sky); every primitive carries a positive id
(several primitives may share one, e.g. the faces of a room).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from focalnav.core.errors import ConfigError


@dataclass(frozen=True)
class Material:
    """Surface appearance.

    Attributes
    ----------
    texture : str
        Name of a texture in :mod:`focalnav.world.textures` ("flat", "brick", "grass", ...).
    texture_scale_m : float
        Metres covered by one repeat of the texture image.
    albedo : float
        Reflectance multiplier (0..1) applied to the texture's grey level.
    color : tuple of 3 floats
        RGB tint (0..1) for colour output only: the grey/irradiance image is albedo x texture
        x lighting, and RGB is that times ``color``.
    ir_dark : bool
        Invisible to IR proximity sensors (the proximity paper's container).
    """

    texture: str = "flat"
    texture_scale_m: float = 1.0
    albedo: float = 0.7
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ir_dark: bool = False

    def __post_init__(self) -> None:
        if not self.texture_scale_m > 0:
            raise ConfigError(f"texture_scale_m must be > 0, got {self.texture_scale_m}")
        if not 0 <= self.albedo <= 1:
            raise ConfigError(f"albedo must be in [0, 1], got {self.albedo}")
        if len(self.color) != 3 or not all(0 <= c <= 1 for c in self.color):
            raise ConfigError(f"color must be 3 values in [0, 1], got {self.color}")


def _check_id(object_id: int) -> None:
    if not isinstance(object_id, (int, np.integer)) or object_id < 1:
        raise ConfigError(f"object_id must be a positive integer (0 means sky), got {object_id!r}")


@dataclass(frozen=True)
class GroundPlane:
    """The infinite horizontal plane z = ``height``."""

    height: float = 0.0
    material: Material = Material(texture="gravel", texture_scale_m=2.0)
    object_id: int = 1

    def __post_init__(self) -> None:
        _check_id(self.object_id)


@dataclass(frozen=True)
class Box:
    """A box with centre ``center`` (x, y, z), full extents ``size`` (sx, sy, sz) along its own
    axes, rotated by ``yaw`` rad about +z (0: axis-aligned). Walls, tables and low steps are
    boxes."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0
    material: Material = Material()
    object_id: int = 2

    def __post_init__(self) -> None:
        _check_id(self.object_id)
        if len(self.center) != 3 or len(self.size) != 3:
            raise ConfigError("Box center and size need 3 values each")
        if not all(s > 0 for s in self.size):
            raise ConfigError(f"Box size must be positive, got {self.size}")

    @property
    def z_range(self) -> tuple[float, float]:
        return (self.center[2] - self.size[2] / 2, self.center[2] + self.size[2] / 2)


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder (people, chair legs, posts): axis at ``center_xy``, from ``z_min`` to
    ``z_max``, with a flat top cap."""

    center_xy: tuple[float, float]
    radius: float
    z_min: float = 0.0
    z_max: float = 1.0
    material: Material = Material()
    object_id: int = 3

    def __post_init__(self) -> None:
        _check_id(self.object_id)
        if not self.radius > 0:
            raise ConfigError(f"Cylinder radius must be > 0, got {self.radius}")
        if not self.z_max > self.z_min:
            raise ConfigError(f"Cylinder needs z_max > z_min, got {self.z_min}, {self.z_max}")


Primitive = GroundPlane | Box | Cylinder


@dataclass(frozen=True)
class Lighting:
    """Ambient plus one directional light; irradiance = brightness * albedo * texture *
    (ambient + sun * max(0, n . sun_direction) * [not in shadow])."""

    ambient: float = 0.4
    sun: float = 0.6
    sun_direction: tuple[float, float, float] = (0.3, 0.2, 0.93)
    brightness: float = 1.0
    shadows: bool = False
    sky: float = 0.9

    def __post_init__(self) -> None:
        for name in ("ambient", "sun", "brightness", "sky"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"Lighting.{name} must be >= 0, got {getattr(self, name)}")
        if not np.linalg.norm(self.sun_direction) > 0:
            raise ConfigError("Lighting.sun_direction must not be zero")

    @property
    def sun_unit(self) -> np.ndarray:
        d = np.asarray(self.sun_direction, dtype=float)
        return d / np.linalg.norm(d)


@dataclass(frozen=True)
class Scene:
    """A static scene: primitives and lighting."""

    primitives: tuple[Primitive, ...]
    lighting: Lighting = field(default_factory=Lighting)
    name: str = "scene"

    def __post_init__(self) -> None:
        object.__setattr__(self, "primitives", tuple(self.primitives))
        for p in self.primitives:
            if not isinstance(p, (GroundPlane, Box, Cylinder)):
                raise ConfigError(f"unknown scene primitive {type(p).__name__}")

    @property
    def boxes(self) -> tuple[Box, ...]:
        return tuple(p for p in self.primitives if isinstance(p, Box))

    @property
    def cylinders(self) -> tuple[Cylinder, ...]:
        return tuple(p for p in self.primitives if isinstance(p, Cylinder))

    @property
    def ground(self) -> GroundPlane | None:
        """The first ground plane (the renderer and ray caster use all of them)."""
        for p in self.primitives:
            if isinstance(p, GroundPlane):
                return p
        return None

    def with_primitives(self, *extra: Primitive) -> Scene:
        """A copy with ``extra`` primitives added (e.g. a moving obstacle at one instant)."""
        return Scene(self.primitives + tuple(extra), self.lighting, self.name)
