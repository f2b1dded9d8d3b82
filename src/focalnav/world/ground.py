"""Flat-ground fast path: a downward (or any) camera over a large textured field.

The ground z = ``height`` carries one large grey image (:class:`GroundImage`, north up: image
rows run towards -y, columns towards +x). A pinhole view of a plane is a homography of that
image, so :func:`render_ground` is one ``cv2.warpPerspective`` of the mip level whose texel size
best matches the largest ground footprint of a pixel in the view (so it does not alias), plus
closed-form depth ``z = (height - o_z) / d_z`` (``d`` the world ray with camera z-component 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.errors import ConfigError, InputError
from focalnav.core.geometry import Pose
from focalnav.core.rng import as_generator
from focalnav.world.camera import Camera, as_pose
from focalnav.world.render import Frame
from focalnav.world.scene import Lighting
from focalnav.world.textures import get_texture


@dataclass(frozen=True)
class GroundTarget:
    """A disc painted on the ground (e.g. the odometry paper's ring target).

    Attributes
    ----------
    center_xy : (x, y) m, world frame
    diameter_m : float
    object_id : int, its id in rendered frames
    """

    center_xy: tuple[float, float]
    diameter_m: float
    object_id: int = 2


@dataclass(frozen=True, eq=False)
class GroundImage:
    """A large grey ground texture.

    Attributes
    ----------
    image : ndarray (H, W), float32, grey 0..1; row 0 is the north (+y) edge
    metres_per_pixel : float
    center_xy : (x, y) m, world position of the image centre
    height : float, z of the ground plane (m)
    albedo : float, reflectance multiplier
    targets : tuple of GroundTarget
    """

    image: np.ndarray
    metres_per_pixel: float
    center_xy: tuple[float, float] = (0.0, 0.0)
    height: float = 0.0
    albedo: float = 0.8
    targets: tuple[GroundTarget, ...] = ()
    _pyramid: list = field(default_factory=list, init=False, repr=False)

    def __post_init__(self) -> None:
        img = check_real_array(self.image, "ground image", ndim=2).astype(np.float32)
        if min(img.shape) < 2:
            raise InputError(f"ground image too small: {img.shape}")
        if not self.metres_per_pixel > 0:
            raise ConfigError(f"metres_per_pixel must be > 0, got {self.metres_per_pixel}")
        if not 0 <= self.albedo <= 1:
            raise ConfigError(f"albedo must be in [0, 1], got {self.albedo}")
        img.flags.writeable = False
        object.__setattr__(self, "image", img)

    @classmethod
    def from_texture(cls, texture: str = "grass", *, size_m: tuple[float, float] = (100.0, 60.0),
                     metres_per_pixel: float = 0.025, texture_scale_m: float = 2.0,
                     center_xy: tuple[float, float] = (0.0, 0.0), variation: float = 0.3,
                     rng: np.random.Generator | int | None = 0, **kw) -> GroundImage:
        """Tile ``texture`` (one repeat per ``texture_scale_m``) over a ``size_m`` field, each
        tile randomly flipped/rotated and blended with a smooth seeded brightness variation
        (relative amplitude ``variation``) so the field does not look periodic."""
        if not (metres_per_pixel > 0 and texture_scale_m > 0 and min(size_m) > 0):
            raise ConfigError("size_m, metres_per_pixel and texture_scale_m must be > 0")
        import cv2
        gen = as_generator(rng)
        w = round(size_m[0] / metres_per_pixel)
        h = round(size_m[1] / metres_per_pixel)
        if w * h > 60_000_000:
            raise ConfigError(f"ground image of {w} x {h} px is too large; raise metres_per_pixel")
        tile_px = max(2, round(texture_scale_m / metres_per_pixel))
        base = get_texture(texture).image
        tile = cv2.resize(base, (tile_px, tile_px), interpolation=cv2.INTER_AREA)
        variants = [tile, tile[::-1], tile[:, ::-1], tile.T, tile[::-1, ::-1], tile.T[::-1]]
        ny, nx = -(-h // tile_px), -(-w // tile_px)
        choice = gen.integers(0, len(variants), (ny, nx))
        rows = [np.concatenate([variants[c] for c in choice[i]], axis=1) for i in range(ny)]
        img = np.concatenate(rows, axis=0)[:h, :w]
        if variation > 0:
            coarse = gen.standard_normal((max(2, h // 200), max(2, w // 200))).astype(np.float32)
            smooth = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
            img = img * (1 + variation * 0.5 * np.tanh(smooth))
        return cls(np.clip(img, 0, 1).astype(np.float32), metres_per_pixel, center_xy, **kw)

    def with_target(self, center_xy: tuple[float, float], diameter_m: float, *,
                    texture: str = "rings", object_id: int = 2) -> GroundImage:
        """A copy with ``texture`` (one repeat, its inscribed disc) painted at ``center_xy``."""
        import cv2
        if not diameter_m > 0:
            raise ConfigError(f"diameter_m must be > 0, got {diameter_m}")
        img = self.image.copy()
        d_px = max(2, round(diameter_m / self.metres_per_pixel))
        patch = cv2.resize(get_texture(texture).image, (d_px, d_px), interpolation=cv2.INTER_AREA)
        col, row = self.world_to_pixel(np.array([center_xy], float))[0]
        c0 = round(col - (d_px - 1) / 2)
        r0 = round(row - (d_px - 1) / 2)
        yy, xx = np.mgrid[0:d_px, 0:d_px]
        disc = (xx - (d_px - 1) / 2) ** 2 + (yy - (d_px - 1) / 2) ** 2 <= (d_px / 2) ** 2
        rs = slice(max(r0, 0), min(r0 + d_px, img.shape[0]))
        cs = slice(max(c0, 0), min(c0 + d_px, img.shape[1]))
        if rs.start < rs.stop and cs.start < cs.stop:
            pr = slice(rs.start - r0, rs.stop - r0)
            pc = slice(cs.start - c0, cs.stop - c0)
            region = img[rs, cs]
            region[disc[pr, pc]] = patch[pr, pc][disc[pr, pc]]
        target = GroundTarget((float(center_xy[0]), float(center_xy[1])), float(diameter_m),
                              object_id)
        return GroundImage(img, self.metres_per_pixel, self.center_xy, self.height, self.albedo,
                           (*self.targets, target))

    @property
    def size_m(self) -> tuple[float, float]:
        return (self.image.shape[1] * self.metres_per_pixel,
                self.image.shape[0] * self.metres_per_pixel)

    def world_to_pixel(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) world (x, y) m -> (N, 2) image (col, row) float pixel coordinates."""
        xy = np.asarray(xy, float)
        h, w = self.image.shape
        col = (xy[:, 0] - self.center_xy[0]) / self.metres_per_pixel + (w - 1) / 2
        row = -(xy[:, 1] - self.center_xy[1]) / self.metres_per_pixel + (h - 1) / 2
        return np.stack([col, row], axis=1)

    def level(self, index: int) -> np.ndarray:
        """Mip level ``index`` (INTER_AREA halvings), cached."""
        import cv2
        pyr = self._pyramid
        if not pyr:
            pyr.append(self.image)
        while len(pyr) <= index:
            a = pyr[-1]
            if min(a.shape) < 4:
                break
            pyr.append(cv2.resize(a, (a.shape[1] // 2, a.shape[0] // 2),
                                  interpolation=cv2.INTER_AREA))
        return pyr[min(index, len(pyr) - 1)]


def ground_homography(ground: GroundImage, camera: Camera, cam2world: Pose) -> np.ndarray:
    """(3, 3) float64 homography mapping output pixels (col, row, 1) to ground-image pixels
    (level 0), for pixels whose ray hits the ground in front of the camera."""
    pose = as_pose(cam2world)
    R, o = pose.rotation, pose.translation
    g = ground.height - o[2]
    A = np.array([[g, 0.0, o[0]], [0.0, g, o[1]], [0.0, 0.0, 1.0]])  # d_w -> (X, Y, 1)*d_z
    h, w = ground.image.shape
    m = ground.metres_per_pixel
    S = np.array([[1 / m, 0.0, -ground.center_xy[0] / m + (w - 1) / 2],
                  [0.0, -1 / m, ground.center_xy[1] / m + (h - 1) / 2],
                  [0.0, 0.0, 1.0]])
    return S @ A @ R @ np.linalg.inv(camera.K)


def render_ground(ground: GroundImage, camera: Camera, cam2world: Pose, *,
                  lighting: Lighting | None = None, ground_id: int = 1) -> Frame:
    """Render the flat ground seen by ``camera`` (sky above the horizon).

    Shading is ``exposure * brightness * albedo * image * (ambient + sun * max(0, s_z))``;
    outside the ground image the texture is mirrored. Object ids: ``ground_id`` on the ground,
    each target's id on its disc, 0 for sky.

    Returns
    -------
    Frame (rgb None)
    """
    import cv2
    if not isinstance(ground, GroundImage):
        raise ConfigError(f"ground must be a GroundImage, got {type(ground).__name__}")
    lighting = Lighting() if lighting is None else lighting
    pose = as_pose(cam2world)
    R, o = pose.rotation, pose.translation
    H, W = camera.height, camera.width
    f = camera.focal_px
    xn, yn = camera.normalized_coords()
    g = ground.height - o[2]
    # world ray z-component (camera z = 1) is affine in (xn, yn)
    dz = ((R[2, 0] * xn).astype(np.float32)[None, :]
          + (R[2, 1] * yn + R[2, 2]).astype(np.float32)[:, None])
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.float32(g) / dz
    valid = depth > 0
    depth = np.where(valid, depth, np.float32(np.inf)).astype(np.float32)
    Hm = ground_homography(ground, camera, pose)
    # anti-aliasing: texels per pixel along the major axis, z^2 / (f |g|) m at the largest depth
    zmax = float(depth[valid].max()) if valid.any() else 1.0
    fp = zmax * zmax / (f * max(abs(g), 1e-9)) / ground.metres_per_pixel
    lvl = max(0, math.floor(math.log2(fp))) if fp > 1 else 0
    src = ground.level(lvl)
    scale = np.diag([src.shape[1] / ground.image.shape[1], src.shape[0] / ground.image.shape[0],
                     1.0])
    M = scale @ Hm
    # pixel centres: level-0 pixel c maps to (c + 0.5) * s - 0.5 at level with scale s
    shift = np.array([[1.0, 0.0, 0.5 * scale[0, 0] - 0.5], [0.0, 1.0, 0.5 * scale[1, 1] - 0.5],
                      [0.0, 0.0, 1.0]])
    M = shift @ M
    img = cv2.warpPerspective(src, M, (W, H), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                              borderMode=cv2.BORDER_REFLECT_101)
    shade = lighting.brightness * ground.albedo * (lighting.ambient + lighting.sun *
                                                   max(0.0, float(lighting.sun_unit[2])))
    irr = img * np.float32(shade * camera.exposure)
    ids = np.where(valid, np.int32(ground_id), np.int32(0)).astype(np.int32)
    if not valid.all():
        irr = np.where(valid, irr, np.float32(lighting.sky * lighting.brightness *
                                              camera.exposure)).astype(np.float32)
    if ground.targets:
        from focalnav.world.render import _rects_of
        for t in ground.targets:
            rad = t.diameter_m / 2
            corners = np.array([[t.center_xy[0] + a, t.center_xy[1] + b, ground.height]
                                for a in (-rad, rad) for b in (-rad, rad)])
            r0, r1, c0, c1 = _rects_of(((corners - o) @ R)[None], f, *camera.principal_point,
                                       W, H)[0]
            if r0 >= r1 or c0 >= c1:
                continue
            xs, ys = xn[c0:c1][None, :], yn[r0:r1][:, None]
            zs = np.where(valid[r0:r1, c0:c1], depth[r0:r1, c0:c1], 0.0)
            X = o[0] + zs * (R[0, 0] * xs + (R[0, 1] * ys + R[0, 2])) - t.center_xy[0]
            Y = o[1] + zs * (R[1, 0] * xs + (R[1, 1] * ys + R[1, 2])) - t.center_xy[1]
            inside = valid[r0:r1, c0:c1] & (X * X + Y * Y <= rad * rad)
            ids[r0:r1, c0:c1][inside] = t.object_id
    return Frame(irradiance=irr.astype(np.float32, copy=False), depth=depth, object_id=ids)
