"""The embedded renderer: analytic ray casting in NumPy (no GL, no display).

Model
-----
Each pixel's ray ``d = R (xn, yn, 1)`` (camera frame z-normalised, so a hit at parameter t has
z-depth t) is intersected with the scene's primitives. Planar faces (the ground plane, the up to
three box faces turned towards the camera, or all six from inside a box, cylinder caps) are
handled in closed form: on a plane the *inverse* depth ``1 / z`` is an affine function of
``(xn, yn)``, and so are the face's edge tests multiplied by it, so each face costs a handful
of array operations inside its projected screen rectangle (the bounding box of its projected
corners; the full screen when a corner lies behind the camera). Cylinder sides solve a
quadratic inside the cylinder's rectangle. A z-buffer of inverse depth keeps the nearest face
per pixel; shading is then done once per pixel by looking up the winning face's parameters.

Shading (linear radiance, then times the camera's exposure)::

    irradiance = exposure * brightness * albedo * texture * (ambient + sun * max(0, n . s) * lit)

with ``lit`` = 0 where a shadow ray towards the sun hits a box or cylinder (only if
``lighting.shadows``). Sky pixels get ``exposure * brightness * sky``.

Textures are planar-mapped in metres / ``texture_scale_m``: the ground by world (x, y), a box
face by its two in-face axes (horizontal axis and -z on vertical faces, the box's x and y axes
on top and bottom faces) measured from the face centre, a cylinder side by (angle * radius, -z),
its caps by world (x, y). The mip level is ``log2`` of the texels per pixel along the pixel
footprint's major axis (``z^2 / (f h)`` metres on a plane at distance ``h``), so distant and
grazing surfaces blur instead of shimmering.

Tone mapping: :attr:`Frame.grey` and :attr:`Frame.rgb` are linear (no gamma):
``uint8 = clip(round(255 * irradiance), 0, 255)``; RGB multiplies the grey shading by the
material's colour (sky: :data:`SKY_COLOR`).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numba
import numpy as np

from focalnav.core.errors import ConfigError
from focalnav.core.geometry import Pose
from focalnav.world import raycast as rc
from focalnav.world.camera import Camera, StereoRig, as_pose
from focalnav.world.scene import Box, Cylinder, GroundPlane, Scene
from focalnav.world.textures import FILTERS, TEXTURE_SIZE, Texture, get_texture, sample_pyramid

#: RGB tint of the sky in colour output (times lighting.sky * brightness).
SKY_COLOR = (0.80, 0.88, 1.00)

_NEAR = 1e-6  # m: corners closer than this to the camera plane make a face's rectangle full-screen
_LOG_N = TEXTURE_SIZE.bit_length() - 1


@dataclass(frozen=True)
class Frame:
    """One rendered image with its ground truth.

    Attributes
    ----------
    irradiance : ndarray (H, W), float32, linear irradiance (what a PPA captures); about 0..1
        for normal scenes, times the camera's exposure
    depth : ndarray (H, W), float32, z-depth along the optical axis in m; inf for sky
    object_id : ndarray (H, W), int32, the scene object seen (0 = sky)
    rgb : ndarray (H, W, 3), uint8, or None when colour was not asked for
    """

    irradiance: np.ndarray
    depth: np.ndarray
    object_id: np.ndarray
    rgb: np.ndarray | None = None

    @property
    def grey(self) -> np.ndarray:
        """(H, W) uint8: ``clip(round(255 * irradiance), 0, 255)`` (linear, no gamma)."""
        return to_uint8(self.irradiance)

    @property
    def shape(self) -> tuple[int, int]:
        return self.irradiance.shape  # type: ignore[return-value]


def to_uint8(values: np.ndarray) -> np.ndarray:
    """Linear tone mapping ``clip(round(255 * values), 0, 255)`` as uint8."""
    return np.clip(np.rint(values * np.float32(255.0)), 0, 255).astype(np.uint8)


# ----------------------------------------------------------------------------- scene preparation

_FACE_AXES = {  # box axis -> (in-face u axis index, v axis index or -1 for world -z)
    0: (1, -1),
    1: (0, -1),
    2: (0, 1),
}


@dataclass(frozen=True, eq=False)
class _Prepared:
    textures: dict[str, int]  # texture name -> base offset in atlas
    atlas: np.ndarray
    # box faces (6 per box)
    f_center: np.ndarray  # (F, 3)
    f_normal: np.ndarray  # (F, 3) outward
    f_eu: np.ndarray
    f_ev: np.ndarray
    f_half: np.ndarray  # (F, 2)
    f_box: np.ndarray  # (F,) index into boxes
    f_axis: np.ndarray
    f_sign: np.ndarray
    f_prim: np.ndarray  # (F,) index into scene.primitives
    f_mat: np.ndarray  # (F, 8): base, scale, albedo, r, g, b, object_id, unused
    b_center: np.ndarray  # (B, 3)
    b_rot: np.ndarray  # (B, 3, 3) columns = box axes
    b_half: np.ndarray  # (B, 3)
    planes: tuple[tuple[int, GroundPlane], ...]
    cylinders: tuple[tuple[int, Cylinder], ...]
    boxes: tuple[tuple[int, Box], ...]


_PREPARED: dict[int, tuple[weakref.ref, _Prepared]] = {}


def _texture_for_atlas(name: str) -> Texture:
    tex = get_texture(name)
    if tex.size != TEXTURE_SIZE:  # pragma: no cover - registry textures are all TEXTURE_SIZE
        import cv2
        img = cv2.resize(tex.image, (TEXTURE_SIZE, TEXTURE_SIZE), interpolation=cv2.INTER_AREA)
        tex = Texture(name, img)
    return tex


_ATLASES: dict[tuple[str, ...], tuple[np.ndarray, dict[str, int]]] = {}


def _atlas(names: tuple[str, ...]) -> tuple[np.ndarray, dict[str, int]]:
    hit = _ATLASES.get(names)
    if hit is None:
        texs = [_texture_for_atlas(n) for n in names]
        bases, pos = {}, 0
        for n, t in zip(names, texs, strict=True):
            bases[n] = pos
            pos += t.flat.size
        flat = np.concatenate([t.flat for t in texs]) if texs else np.zeros(1, np.float32)
        flat.flags.writeable = False
        if len(_ATLASES) > 64:
            _ATLASES.clear()
        hit = _ATLASES[names] = (flat, bases)
    return hit


def _prepare(scene: Scene) -> _Prepared:
    key = id(scene)
    hit = _PREPARED.get(key)
    if hit is not None and hit[0]() is scene:
        return hit[1]
    if not isinstance(scene, Scene):
        raise ConfigError(f"render needs a Scene, got {type(scene).__name__}")
    names = tuple(sorted({p.material.texture for p in scene.primitives})) or ("flat",)
    atlas, bases = _atlas(names)
    boxes = tuple((k, p) for k, p in enumerate(scene.primitives) if isinstance(p, Box))
    fc, fn, feu, fev, fh, fb, fa, fs, fp, fm = ([] for _ in range(10))
    bc, br, bh = [], [], []
    for bi, (k, box) in enumerate(boxes):
        c, s = math.cos(box.yaw), math.sin(box.yaw)
        axes = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # rows: box x, y, z
        half = np.asarray(box.size, float) / 2
        center = np.asarray(box.center, float)
        bc.append(center)
        br.append(axes.T)
        bh.append(half)
        m = box.material
        for axis in range(3):
            iu, iv = _FACE_AXES[axis]
            eu = axes[iu]
            ev = axes[iv] if iv >= 0 else np.array([0.0, 0.0, -1.0])
            hu = half[iu]
            hv = half[iv] if iv >= 0 else half[2]
            for sign in (1.0, -1.0):
                fc.append(center + sign * half[axis] * axes[axis])
                fn.append(sign * axes[axis])
                feu.append(eu)
                fev.append(ev)
                fh.append((hu, hv))
                fb.append(bi)
                fa.append(axis)
                fs.append(sign)
                fp.append(k)
                fm.append((bases[m.texture], m.texture_scale_m, m.albedo, *m.color,
                           box.object_id, 0.0))

    def arr(x, shape, dtype=float):
        return np.array(x, dtype=dtype).reshape(shape)

    prep = _Prepared(
        textures=bases, atlas=atlas,
        f_center=arr(fc, (-1, 3)), f_normal=arr(fn, (-1, 3)), f_eu=arr(feu, (-1, 3)),
        f_ev=arr(fev, (-1, 3)), f_half=arr(fh, (-1, 2)), f_box=arr(fb, (-1,), np.intp),
        f_axis=arr(fa, (-1,), np.intp), f_sign=arr(fs, (-1,)), f_prim=arr(fp, (-1,), np.intp),
        f_mat=arr(fm, (-1, 8)),
        b_center=arr(bc, (-1, 3)), b_rot=arr(br, (-1, 3, 3)), b_half=arr(bh, (-1, 3)),
        planes=tuple((k, p) for k, p in enumerate(scene.primitives) if isinstance(p, GroundPlane)),
        cylinders=tuple((k, p) for k, p in enumerate(scene.primitives) if isinstance(p, Cylinder)),
        boxes=boxes,
    )
    if len(_PREPARED) > 256:
        for k in [k for k, (ref, _) in _PREPARED.items() if ref() is None]:
            del _PREPARED[k]
    _PREPARED[key] = (weakref.ref(scene), prep)
    return prep


# ----------------------------------------------------------------------------- per-frame faces

@dataclass
class _Faces:
    """Planar faces visible this frame (world frame), as parallel lists then arrays."""

    normal: list  # (3,) facing the camera
    dist: list  # h > 0: distance of the camera from the plane
    center: list
    eu: list
    ev: list
    half: list  # (hu, hv), inf for unbounded
    mat: list  # (8,) base, scale, albedo, r, g, b, object_id, _
    prim: list
    disc: list  # radius for cylinder caps, 0 for quads

    @classmethod
    def empty(cls) -> _Faces:
        return cls([], [], [], [], [], [], [], [], [])

    def add(self, normal, dist, center, eu, ev, half, mat, prim, disc=0.0) -> None:
        if not dist > 1e-12:  # the camera lies in the face's plane: it is seen edge-on
            return
        self.normal.append(normal)
        self.dist.append(dist)
        self.center.append(center)
        self.eu.append(eu)
        self.ev.append(ev)
        self.half.append(half)
        self.mat.append(mat)
        self.prim.append(prim)
        self.disc.append(disc)


def _mat_row(material, object_id: int, bases: dict[str, int]) -> tuple:
    return (bases[material.texture], material.texture_scale_m, material.albedo, *material.color,
            object_id, 0.0)


def _clip_near(poly: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman clip of a camera-frame polygon (M, 3) to z >= _NEAR."""
    out = []
    m = len(poly)
    for i in range(m):
        a, b = poly[i], poly[(i + 1) % m]
        ina, inb = a[2] >= _NEAR, b[2] >= _NEAR
        if ina:
            out.append(a)
        if ina != inb:
            t = (_NEAR - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out).reshape(-1, 3)


def _rects_of(corners_cam: np.ndarray, f: float, cx: float, cy: float, width: int,
              height: int, *, polygon: bool = False) -> np.ndarray:
    """(N, 4) int rectangles (r0, r1, c0, c1) bounding the projections of point sets (N, M, 3)
    in the camera frame, clipped to the screen; empty where all points are behind the camera.

    Sets that straddle the near plane get the full screen, unless ``polygon`` says each set is
    a convex polygon's vertices in order, which is then clipped to the near plane first."""
    z = corners_cam[..., 2]
    front = z > _NEAR
    all_front = front.all(axis=1)
    zs = np.where(front, z, 1.0)
    u = np.clip(f * corners_cam[..., 0] / zs + cx, -1e9, 1e9)
    v = np.clip(f * corners_cam[..., 1] / zs + cy, -1e9, 1e9)
    box = np.stack([v.min(axis=1), v.max(axis=1), u.min(axis=1), u.max(axis=1)], axis=1)
    for i in np.flatnonzero(~all_front):
        if not front[i].any():
            box[i] = (0, -1, 0, -1)
        elif polygon:
            p = _clip_near(corners_cam[i])
            pu = np.clip(f * p[:, 0] / p[:, 2] + cx, -1e9, 1e9)
            pv = np.clip(f * p[:, 1] / p[:, 2] + cy, -1e9, 1e9)
            box[i] = (pv.min(), pv.max(), pu.min(), pu.max())
        else:
            box[i] = (0, height, 0, width)
    r0 = np.clip(np.floor(box[:, 0]), 0, height)
    r1 = np.clip(np.ceil(box[:, 1]) + 1, 0, height)
    c0 = np.clip(np.floor(box[:, 2]), 0, width)
    c1 = np.clip(np.ceil(box[:, 3]) + 1, 0, width)
    return np.stack([r0, r1, c0, c1], axis=1).astype(np.intp)


def _halfplane_rect(coef: np.ndarray, xn: np.ndarray, yn: np.ndarray) -> tuple[int, int, int, int]:
    """Bounding rectangle of the pixels where ``coef . (xn, yn, 1) > 0`` (a half-plane)."""
    width, height = len(xn), len(yn)
    corners = [(0, 0), (width - 1, 0), (width - 1, height - 1), (0, height - 1)]
    val = [coef[0] * xn[c] + coef[1] * yn[r] + coef[2] for c, r in corners]
    pts = []
    for i in range(4):
        (ca, ra), (cb, rb) = corners[i], corners[(i + 1) % 4]
        va, vb = val[i], val[(i + 1) % 4]
        if va > 0:
            pts.append((ca, ra))
        if (va > 0) != (vb > 0):
            t = va / (va - vb)
            pts.append((ca + t * (cb - ca), ra + t * (rb - ra)))
    if not pts:
        return (0, 0, 0, 0)
    cs = [p[0] for p in pts]
    rs = [p[1] for p in pts]
    return (max(0, math.floor(min(rs)) - 1), min(height, math.ceil(max(rs)) + 2),
            max(0, math.floor(min(cs)) - 1), min(width, math.ceil(max(cs)) + 2))


def _collect_faces(prep: _Prepared, o: np.ndarray) -> _Faces:
    faces = _Faces.empty()
    for k, plane in prep.planes:
        above = o[2] >= plane.height
        n = np.array([0.0, 0.0, 1.0 if above else -1.0])
        faces.add(n, abs(o[2] - plane.height), np.array([0.0, 0.0, plane.height]),
                  np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), (np.inf, np.inf),
                  _mat_row(plane.material, plane.object_id, prep.textures), k)
    if len(prep.f_center):
        q = np.einsum("bji,bj->bi", prep.b_rot, o - prep.b_center)  # camera in box frames
        inside = (np.abs(q) <= prep.b_half).all(axis=1)
        qf = q[prep.f_box, prep.f_axis] * prep.f_sign - prep.b_half[prep.f_box, prep.f_axis]
        inside_f = inside[prep.f_box]
        visible = (qf > 1e-12) | (inside_f & (qf < -1e-12))
        sgn = np.where(qf > 0, 1.0, -1.0)
        for i in np.flatnonzero(visible):
            faces.add(prep.f_normal[i] * sgn[i], abs(qf[i]), prep.f_center[i], prep.f_eu[i],
                      prep.f_ev[i], tuple(prep.f_half[i]), tuple(prep.f_mat[i]),
                      int(prep.f_prim[i]))
    for k, cyl in prep.cylinders:
        mat = _mat_row(cyl.material, cyl.object_id, prep.textures)
        inside_xy = (o[0] - cyl.center_xy[0]) ** 2 + (o[1] - cyl.center_xy[1]) ** 2 < cyl.radius ** 2
        for z_cap, up in ((cyl.z_max, 1.0), (cyl.z_min, -1.0)):
            d = (o[2] - z_cap) * up
            if d > 1e-12 or (inside_xy and cyl.z_min < o[2] < cyl.z_max):
                n = np.array([0.0, 0.0, up if d > 0 else -up])
                faces.add(n, abs(d), np.array([cyl.center_xy[0], cyl.center_xy[1], z_cap]),
                          np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]),
                          (cyl.radius, cyl.radius), mat, k, disc=cyl.radius)
    return faces


# ----------------------------------------------------------------------------- the renderer

@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _raster_face(ct, rt, r0, r1, c0, c1, edges, ibuf, fbuf, k):  # pragma: no cover - compiled
    """Depth test of one face over its pixel rectangle, in one pass: inverse depth
    inv = ct[0, c] + rt[0, r]; a pixel is won where inv > ibuf and (``edges``) every edge
    test ct[e, c] >= rt[e, r] (e = 1..4) holds; it then stores inv and ``k``."""
    for r in range(r0, r1):
        a = rt[0, r]
        e1, e2, e3, e4 = rt[1, r], rt[2, r], rt[3, r], rt[4, r]
        ib = ibuf[r]
        fb = fbuf[r]
        if edges:  # branch-free selects: the loops vectorise
            for c in range(c0, c1):
                inv = ct[0, c] + a
                old = ib[c]
                win = ((inv > old) & (ct[1, c] >= e1) & (ct[2, c] >= e2) & (ct[3, c] >= e3)
                       & (ct[4, c] >= e4))
                ib[c] = inv if win else old
                fb[c] = k if win else fb[c]
        else:
            for c in range(c0, c1):
                inv = ct[0, c] + a
                old = ib[c]
                win = inv > old
                ib[c] = inv if win else old
                fb[c] = k if win else fb[c]


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _point_samples(flat, base, size, log_n, u, v, level, out):  # pragma: no cover - compiled
    """:func:`~focalnav.world.textures.sample_pyramid`'s "point" filter in one pass: the same
    float32 operations per sample (u, v, level float32; base int32), no temporaries."""
    size2 = np.float32(size * size)
    below_one = np.float32(1.0 - 2.0 ** -24)
    for j in range(u.size):
        lv = min(np.int32(level[j] + np.float32(0.5)), log_n)
        n = np.float32(size >> lv)  # = ldexp(float32(size), -lv), exact
        start = (size2 - n * n) * np.float32(4.0)
        start = start / np.float32(3.0)
        uu = u[j]
        vv = v[j]
        uf = min(uu - np.floor(uu), below_one)
        vf = min(vv - np.floor(vv), below_one)
        off = np.floor(vf * n)
        off = off * n
        off = off + np.floor(uf * n)
        off = off + start
        out[j] = flat[np.int32(off) + base[j]]


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _face_terms(tab, ff, xn, yn, z, u, v, lod, shade, base):  # pragma: no cover - compiled
    """Per pixel p = (r, c) of face/side/sky index k = ff[p]: the texture coordinates
    u = ((tab[0, k] * xn[c] + tab[1, k] * yn[r]) + tab[2, k]) * z[p] (v likewise from rows
    3-5), the mip term tab[6, k], the shade tab[7, k] and the atlas base int32(tab[8, k]):
    the float32 operations of the take-and-broadcast numpy form, in its order."""
    h = yn.size
    w = xn.size
    for r in range(h):
        y = yn[r]
        for c in range(w):
            p = r * w + c
            k = ff[p]
            x = xn[c]
            zp = z[p]
            a = tab[0, k] * x
            a = a + tab[1, k] * y
            a = a + tab[2, k]
            u[p] = a * zp
            b = tab[3, k] * x
            b = b + tab[4, k] * y
            b = b + tab[5, k]
            v[p] = b * zp
            lod[p] = tab[6, k]
            shade[p] = tab[7, k]
            base[p] = np.int32(tab[8, k])


def _sample(flat, base, u, v, level, texture_filter: str) -> np.ndarray:
    """Texture samples of the shading pass: the compiled point filter for float32 inputs,
    sample_pyramid otherwise (bit-identical, tested)."""
    if (texture_filter == "point" and u.dtype == v.dtype == level.dtype == np.float32
            and base.dtype == np.int32 and u.shape == v.shape == level.shape == base.shape):
        out = np.empty(u.shape, np.float32)
        _point_samples(flat, base.reshape(-1), TEXTURE_SIZE, _LOG_N, u.reshape(-1), v.reshape(-1),
                       level.reshape(-1), out.reshape(-1))
        return out
    return sample_pyramid(flat, base, TEXTURE_SIZE, u, v, level, filter=texture_filter)


def render_irradiance(scene: Scene, camera: Camera, cam2world: Pose, *,
                      texture_filter: str = "point", shadows: bool | None = None,
                      lod_bias: float = 0.0) -> np.ndarray:
    """``render(...).irradiance`` (bit for bit) without the ground truth (depth, object ids)
    that :func:`render` also makes: for loops that use only the image (two full-image passes
    fewer). Arguments as :func:`render`'s; returns (H, W) float32."""
    return _render(scene, camera, cam2world, rgb=False, laser_dots=(),
                   texture_filter=texture_filter, shadows=shadows, lod_bias=lod_bias,
                   truth=False)


def render(scene: Scene, camera: Camera, cam2world: Pose, *, rgb: bool = False,
           laser_dots: tuple = (), texture_filter: str = "point",
           shadows: bool | None = None, lod_bias: float = 0.0) -> Frame:
    """Render ``scene`` seen by ``camera`` at ``cam2world``.

    Parameters
    ----------
    scene : Scene
    camera : Camera
    cam2world : Pose (or (4, 4) matrix), camera frame (x right, y down, z forward) to world
    rgb : bool
        Also produce the uint8 colour image.
    laser_dots : sequence of :class:`~focalnav.world.laser.LaserDot`
        Dots (from :func:`~focalnav.world.laser.cast_laser_dots`) drawn where visible.
    texture_filter : "point" (nearest texel of the nearest mip level; default, fastest),
        "nearest" (nearest texel, linear between the two nearest levels) or "trilinear"
        (bilinear within levels too; slowest, smoothest close up)
    shadows : bool or None
        Cast shadows from the sun; None follows ``scene.lighting.shadows``.
    lod_bias : float
        Added to every mip level (negative: sharper but aliased; a large negative value
        samples level 0 only, e.g. to show what mip-mapping removes).

    Returns
    -------
    Frame
    """
    return _render(scene, camera, cam2world, rgb=rgb, laser_dots=laser_dots,
                   texture_filter=texture_filter, shadows=shadows, lod_bias=lod_bias, truth=True)


def _render(scene, camera, cam2world, *, rgb, laser_dots, texture_filter, shadows, lod_bias,
            truth):
    """:func:`render`; ``truth`` False: only the irradiance, returned as the array."""
    if not isinstance(camera, Camera):
        raise ConfigError(f"camera must be a Camera, got {type(camera).__name__}")
    if not math.isfinite(lod_bias):
        raise ConfigError(f"lod_bias must be finite, got {lod_bias}")
    if texture_filter not in FILTERS:
        raise ConfigError(f"texture_filter must be one of {FILTERS}, got {texture_filter!r}")
    pose = as_pose(cam2world)
    prep = _prepare(scene)
    lighting = scene.lighting
    use_shadows = lighting.shadows if shadows is None else bool(shadows)
    H, W = camera.height, camera.width
    f = camera.focal_px
    cx, cy = camera.principal_point
    xn64, yn64 = camera.normalized_coords()
    xn = xn64.astype(np.float32)
    yn = yn64.astype(np.float32)
    R = pose.rotation
    o = pose.translation

    faces = _collect_faces(prep, o)
    nf = len(faces.dist)
    n_cyl = len(prep.cylinders)
    sky = nf + n_cyl  # table index of the sky; cylinder sides are nf .. nf + n_cyl - 1
    ibuf = np.zeros((H, W), np.float32)  # inverse depth (0 = sky)
    fbuf = np.full((H, W), sky, np.intp)

    if nf:
        N = np.array(faces.normal)
        h = np.array(faces.dist)
        C = np.array(faces.center)
        EU = np.array(faces.eu)
        EV = np.array(faces.ev)
        HALF = np.array(faces.half)
        DISC = np.array(faces.disc)
        L = -(N @ R) / h[:, None]  # invz = L . (xn, yn, 1)
        au = np.einsum("fi,fi->f", EU, o - C)
        av = np.einsum("fi,fi->f", EV, o - C)
        NU = au[:, None] * L + EU @ R  # u_face * invz
        NV = av[:, None] * L + EV @ R
        with np.errstate(invalid="ignore"):
            coefs = np.stack([L, NU + HALF[:, :1] * L, HALF[:, :1] * L - NU,
                              NV + HALF[:, 1:] * L, HALF[:, 1:] * L - NV], axis=1)  # (F, 5, 3)
        bounded = np.isfinite(HALF).all(axis=1)
        coefs[~bounded, 1:] = 0.0
        coefs = coefs.astype(np.float32)
        col_t = coefs[:, :, 0:1] * xn  # (F, 5, W)
        row_t = coefs[:, :, 1:2] * yn + coefs[:, :, 2:3]  # (F, 5, H)
        row_t[:, 1:] *= -1  # edge test: col_t >= -row_t
        # rectangles from the face corners
        rects = np.tile(np.array([0, H, 0, W], np.intp), (nf, 1))
        if bounded.any():
            signs = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], float)
            hb = HALF[bounded]
            corners = (C[bounded, None, :]
                       + (signs[None, :, 0:1] * hb[:, None, 0:1]) * EU[bounded, None, :]
                       + (signs[None, :, 1:2] * hb[:, None, 1:2]) * EV[bounded, None, :])
            rects[bounded] = _rects_of((corners - o) @ R, f, cx, cy, W, H, polygon=True)
        for k in np.flatnonzero(~bounded):
            rects[k] = _halfplane_rect(L[k], xn64, yn64)
        for k in range(nf):
            r0, r1, c0, c1 = rects[k]
            if r0 >= r1 or c0 >= c1:
                continue
            ct = col_t[k]
            rt = row_t[k]
            if not (bounded[k] and DISC[k] > 0):  # one compiled pass (same values)
                _raster_face(ct, rt, r0, r1, c0, c1, bool(bounded[k]), ibuf, fbuf, k)
                continue
            inv = ct[0, c0:c1][None, :] + rt[0, r0:r1][:, None]
            ib = ibuf[r0:r1, c0:c1]
            win = inv > ib
            if bounded[k]:
                if DISC[k] > 0:
                    win &= _disc_mask(k, faces, o, R, xn, yn, inv, r0, r1, c0, c1)
                else:
                    for e in (1, 2, 3, 4):
                        win &= ct[e, c0:c1][None, :] >= rt[e, r0:r1][:, None]
            np.copyto(ib, inv, where=win)
            np.copyto(fbuf[r0:r1, c0:c1], k, where=win)

    cyl_rects = []
    for j, (_, cyl) in enumerate(prep.cylinders):
        cyl_rects.append(_cylinder_side(cyl, nf + j, o, R, f, cx, cy, xn, yn, ibuf, fbuf))

    # ---- shading
    mats = np.array(faces.mat, float).reshape(-1, 8)
    K = nf + n_cyl + 1
    tab = np.zeros((12, K), np.float32)
    if nf:
        sun_u = lighting.sun_unit
        nd = N @ sun_u
        scale = mats[:, 1]
        tab[0:3, :nf] = (NU / scale[:, None]).T
        tab[3:6, :nf] = (NV / scale[:, None]).T
        with np.errstate(divide="ignore"):
            tab[6, :nf] = np.log2(TEXTURE_SIZE / (f * h * scale))
        tab[7, :nf] = mats[:, 2] * (lighting.ambient + lighting.sun * np.maximum(nd, 0.0))
        tab[8, :nf] = mats[:, 0]
        tab[9, :nf] = nd
    for j, (_, cyl) in enumerate(prep.cylinders):
        tab[7, nf + j] = cyl.material.albedo  # refined per pixel below
        tab[8, nf + j] = prep.textures[cyl.material.texture]
    tab[6, sky] = _LOG_N

    ibf = ibuf.ravel()
    ff = fbuf.ravel()
    inv_z = np.maximum(ibf, np.float32(1e-30))  # shared by the depth and the mip level
    z = np.float32(1.0) / inv_z
    # per pixel: texture coordinates, mip term, shade and atlas base of its face (one pass)
    U, V, lod, shade = (np.empty(H * W, np.float32) for _ in range(4))
    base = np.empty(H * W, np.int32)
    _face_terms(tab, ff, xn, yn, z, U, V, lod, shade, base)
    np.log2(inv_z, out=inv_z)  # > 0 everywhere: no divide warning
    inv_z *= np.float32(2)
    level = np.subtract(lod, inv_z, out=lod)  # = lod - 2 * log2(max(invz, 1e-30))
    if lod_bias:
        level += np.float32(lod_bias)
    np.clip(level, 0.0, _LOG_N, out=level)
    tex = _sample(prep.atlas, base, U, V, level, texture_filter)
    side_px = None
    if n_cyl:
        side_px = _shade_cylinder_sides(prep, ff, z, o, R, xn, yn, f, W, lighting, tex, shade,
                                        texture_filter, nf, cyl_rects, lod_bias)
    if use_shadows and lighting.sun > 0 and (prep.boxes or prep.cylinders):
        ndots = np.take(tab[9], ff)
        if side_px is not None:
            ndots[side_px[0]] = side_px[1]
        lit = _shadow_mask(scene, prep, faces, nf, ff, z, ndots, o, R, xn, yn, H, W, lighting)
        if lit is not None:
            # irradiance = brightness * albedo * tex * (ambient + sun * max(0, n.s) * lit)
            albedo = np.take(np.concatenate([mats[:, 2], [c.material.albedo for _, c in
                                                          prep.cylinders], [0.0]]), ff)
            loss = (albedo * lighting.sun * np.maximum(ndots, 0.0) * (1.0 - lit)).astype(np.float32)
            shade = shade - loss
    irr = shade * tex * np.float32(lighting.brightness * camera.exposure)
    sky_mask = ff == sky
    np.copyto(irr, np.float32(lighting.sky * lighting.brightness * camera.exposure),
              where=sky_mask)
    irr = irr.reshape(H, W)
    if not truth:
        return irr
    depth = np.full(H * W, np.inf, np.float32)
    np.divide(np.float32(1.0), ibf, out=depth, where=~sky_mask)
    depth = depth.reshape(H, W)
    ids_tab = np.zeros(K, np.int32)
    ids_tab[:nf] = mats[:, 6]
    for j, (_, cyl) in enumerate(prep.cylinders):
        ids_tab[nf + j] = cyl.object_id
    object_id = np.take(ids_tab, ff).reshape(H, W)
    colour = None
    if rgb:
        ctab = np.zeros((3, K), np.float32)
        ctab[:, :nf] = mats[:, 3:6].T
        for j, (_, cyl) in enumerate(prep.cylinders):
            ctab[:, nf + j] = cyl.material.color
        ctab[:, sky] = SKY_COLOR
        colour = (np.take(ctab, ff, axis=1).T * irr.reshape(-1, 1)).reshape(H, W, 3)
    if laser_dots:
        from focalnav.world.laser import draw_laser_dots
        irr = irr.copy()
        colour = draw_laser_dots(irr, colour, depth, camera, pose, laser_dots)
    return Frame(irradiance=irr, depth=depth, object_id=object_id,
                 rgb=None if colour is None else to_uint8(colour))


def _disc_mask(k, faces, o, R, xn, yn, inv, r0, r1, c0, c1) -> np.ndarray:
    """Pixels of the rectangle inside cylinder cap ``k``: |P_xy - C_xy|^2 <= r^2 (times invz^2)."""
    c = faces.center[k]
    r = faces.disc[k]
    q = []
    for axis in (0, 1):
        dcol = (R[axis, 0] * xn[c0:c1]).astype(np.float32)
        drow = (R[axis, 1] * yn[r0:r1] + R[axis, 2]).astype(np.float32)
        q.append((o[axis] - c[axis]) * inv + dcol[None, :] + drow[:, None])
    return q[0] * q[0] + q[1] * q[1] <= (r * r) * (inv * inv)


def _world_dirs(R, xn, yn, r0, r1, c0, c1):
    """World ray directions (z-normalised in the camera) on a rectangle, float64 components."""
    xs = xn[c0:c1].astype(np.float64)[None, :]
    ys = yn[r0:r1].astype(np.float64)[:, None]
    return tuple(R[i, 0] * xs + (R[i, 1] * ys + R[i, 2]) for i in range(3))


def _cylinder_side(cyl: Cylinder, index: int, o, R, f, cx, cy, xn, yn, ibuf, fbuf):
    H, W = ibuf.shape
    r = cyl.radius
    ccx, ccy = cyl.center_xy
    pts = np.array([[ccx + sx * r, ccy + sy * r, z] for sx in (-1, 1) for sy in (-1, 1)
                     for z in (cyl.z_min, cyl.z_max)])
    r0, r1, c0, c1 = _rects_of(((pts - o) @ R)[None], f, cx, cy, W, H)[0]
    if r0 >= r1 or c0 >= c1:
        return None
    dx, dy, dz = _world_dirs(R, xn, yn, r0, r1, c0, c1)
    px, py = o[0] - ccx, o[1] - ccy
    a = dx * dx + dy * dy
    b = 2 * (px * dx + py * dy)
    c = px * px + py * py - r * r
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = b * b - 4 * a * c
        root = np.sqrt(disc)
        t = (-b + root) / (2 * a) if c < 0 else (-b - root) / (2 * a)
        zw = o[2] + t * dz
        ok = (disc >= 0) & (t > 1e-9) & (zw >= cyl.z_min) & (zw <= cyl.z_max) & (a > 0)
        inv = np.where(ok, 1.0 / t, 0.0).astype(np.float32)
    ib = ibuf[r0:r1, c0:c1]
    win = inv > ib
    np.copyto(ib, inv, where=win)
    np.copyto(fbuf[r0:r1, c0:c1], index, where=win)
    return (r0, r1, c0, c1)


def _shade_cylinder_sides(prep, ff, z, o, R, xn, yn, f, W, lighting, tex, shade,
                          texture_filter, nf, cyl_rects, lod_bias):
    """Texture and shade cylinder-side pixels in place; returns (pixel indices, n . sun)."""
    fb = ff.reshape(-1, W)
    found = []
    for j, rect in enumerate(cyl_rects):
        if rect is None:
            continue
        r0, r1, c0, c1 = rect
        rr, cc = np.nonzero(fb[r0:r1, c0:c1] == nf + j)
        found.append((rr + r0) * W + (cc + c0))
    px = np.unique(np.concatenate(found)) if found else np.zeros(0, np.intp)
    if not px.size:
        return None
    rows, cols = np.divmod(px, W)
    zc = z[px].astype(np.float64)
    xs = xn[cols].astype(np.float64)
    ys = yn[rows].astype(np.float64)
    dw = [R[i, 0] * xs + R[i, 1] * ys + R[i, 2] for i in range(3)]
    P = [o[i] + zc * dw[i] for i in range(3)]
    nds = np.empty(px.size)
    for j, (_, cyl) in enumerate(prep.cylinders):
        sel = ff[px] == nf + j
        if not sel.any():
            continue
        ex = P[0][sel] - cyl.center_xy[0]
        ey = P[1][sel] - cyl.center_xy[1]
        nx, ny = ex / cyl.radius, ey / cyl.radius
        inside = (o[0] - cyl.center_xy[0]) ** 2 + (o[1] - cyl.center_xy[1]) ** 2 < cyl.radius ** 2
        if inside:
            nx, ny = -nx, -ny
        m = cyl.material
        u = np.arctan2(ey, ex) * cyl.radius / m.texture_scale_m
        v = -P[2][sel] / m.texture_scale_m
        hdist = np.abs(nx * (o[0] - P[0][sel]) + ny * (o[1] - P[1][sel]))
        with np.errstate(divide="ignore"):
            lvl = np.log2(zc[sel] ** 2 * TEXTURE_SIZE / (f * np.maximum(hdist, 1e-12)
                                                         * m.texture_scale_m))
        lvl = np.clip(lvl + lod_bias, 0, _LOG_N).astype(np.float32)
        t = sample_pyramid(prep.atlas, np.int32(prep.textures[m.texture]), TEXTURE_SIZE, u, v,
                           lvl, filter=texture_filter)
        s = lighting.sun_unit
        nd = nx * s[0] + ny * s[1]
        nds[sel] = nd
        idx = px[sel]
        tex[idx] = t
        shade[idx] = m.albedo * (lighting.ambient + lighting.sun * np.maximum(nd, 0.0))
    return px, nds


def _occluder_corners(prim) -> np.ndarray:
    """(8, 3) corners of a box or of a cylinder's bounding square prism (world frame)."""
    if isinstance(prim, Box):
        cc, ss = math.cos(prim.yaw), math.sin(prim.yaw)
        hx, hy, hz = (v / 2 for v in prim.size)
        return np.array([[prim.center[0] + cc * a - ss * b, prim.center[1] + ss * a + cc * b,
                          prim.center[2] + zz] for a in (-hx, hx) for b in (-hy, hy)
                         for zz in (-hz, hz)])
    r = prim.radius
    return np.array([[prim.center_xy[0] + a, prim.center_xy[1] + b, zz]
                     for a in (-r, r) for b in (-r, r) for zz in (prim.z_min, prim.z_max)])


def _shadow_mask(scene, prep, faces, nf, ff, z, ndots, o, R, xn, yn, H, W, lighting):
    """(H*W,) float32 1 = lit, 0 = in the shadow of a box or cylinder; None if nothing is.

    Each occluder is tested only inside the screen rectangle of its shadow volume (the
    occluder swept away from the sun down to the lowest point of the scene), and there only
    on pixels facing the sun whose projection along the sun direction falls on the occluder's
    projection; those get an exact shadow ray (:func:`focalnav.world.raycast.intersect`)."""
    s = lighting.sun_unit
    e1 = np.cross(s, [1.0, 0.0, 0.0] if abs(s[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(s, e1)
    f = float((W - 1) / 2 / xn[-1]) if W > 1 else 1.0
    cx, cy = (W - 1) / 2, (H - 1) / 2
    zz = z.reshape(H, W)
    sunny = (ndots > 1e-6).reshape(H, W)
    if not sunny.any():
        return None
    prim_tab = np.array(list(faces.prim) + [k for k, _ in prep.cylinders] + [-1], np.intp)
    owner = np.take(prim_tab, ff).reshape(H, W)
    lows = [p.height for _, p in prep.planes] + [b.z_range[0] for _, b in prep.boxes] + \
        [c.z_min for _, c in prep.cylinders]
    z_low = min(lows) if lows else 0.0
    ec = [(R.T @ e).astype(np.float32) for e in (e1, e2, s)]
    shadowed = np.zeros((H, W), bool)
    # every pixel's world point in the sun frame: p_e = o . e + z (R^T e) . (xn, yn, 1)
    proj = []
    for e, evec in zip((e1, e2, s), ec, strict=True):
        p = (evec[0] * xn)[None, :] + (evec[1] * yn + evec[2])[:, None]
        p *= zz
        p += np.float32(o @ e)
        proj.append(p)
    occluders = [(k, b) for k, b in prep.boxes] + [(k, c) for k, c in prep.cylinders]
    corners = np.array([_occluder_corners(prim) for _, prim in occluders])  # (N, 8, 3)
    if s[2] > 0.02:
        swept = corners - ((corners[..., 2] - z_low) / s[2])[..., None] * s
        rects = _rects_of((np.concatenate([corners, swept], axis=1) - o) @ R, f, cx, cy, W, H)
    else:
        rects = np.tile(np.array([0, H, 0, W], np.intp), (len(occluders), 1))
    for (k, prim), pts, (r0, r1, c0, c1) in zip(occluders, corners, rects, strict=True):
        if r0 >= r1 or c0 >= c1:
            continue
        cand = sunny[r0:r1, c0:c1] & (owner[r0:r1, c0:c1] != k) & ~shadowed[r0:r1, c0:c1]
        if not cand.any():
            continue
        zr = zz[r0:r1, c0:c1]
        pad = np.float32(1e-3)
        for j, e in enumerate((e1, e2)):
            q = pts @ e
            p = proj[j][r0:r1, c0:c1]
            cand &= (p >= np.float32(q.min()) - pad) & (p <= np.float32(q.max()) + pad)
        cand &= proj[2][r0:r1, c0:c1] < np.float32((pts @ s).max()) + pad
        rr, cc = np.nonzero(cand)
        if not rr.size:
            continue
        zc = zr[rr, cc].astype(np.float64)
        xsc = xn[c0 + cc].astype(np.float64)
        ysc = yn[r0 + rr].astype(np.float64)
        P = [o[i] + zc * (R[i, 0] * xsc + R[i, 1] * ysc + R[i, 2]) for i in range(3)]
        ones = np.ones(rr.size)
        t, _, _, _ = rc.intersect(prim, P[0], P[1], P[2], s[0] * ones, s[1] * ones, s[2] * ones)
        hit = np.isfinite(t)
        shadowed[r0 + rr[hit], c0 + cc[hit]] = True
    if not shadowed.any():
        return None
    return np.where(shadowed.ravel(), np.float32(0.0), np.float32(1.0))


def render_stereo(scene: Scene, rig: StereoRig, left_cam2world: Pose, **kw) -> tuple[Frame, Frame]:
    """Render the left and right views of ``rig`` (keywords as :func:`render`)."""
    if not isinstance(rig, StereoRig):
        raise ConfigError(f"rig must be a StereoRig, got {type(rig).__name__}")
    left, right = rig.poses(left_cam2world)
    return render(scene, rig.camera, left, **kw), render(scene, rig.camera, right, **kw)


# ---------------------------------------------------------------------------- lens model (optional)
@dataclass(frozen=True)
class LensModel:
    """A real lens over the ideal pinhole: Brown radial distortion and vignetting.

    A camera ray with undistorted normalised coordinates ``(x, y)`` (``r^2 = x^2 + y^2``) lands
    at ``(x, y) (1 + k1 r^2 + k2 r^4)`` (OpenCV's model, ``k1 < 0`` barrel); the irradiance is
    multiplied by ``cos(theta) ** vignetting_power`` (theta the ray's angle to the axis; 4 is
    the natural cos^4 fall-off of a thin lens). All zero: the ideal pinhole (no lens applied).
    """

    k1: float = 0.0
    k2: float = 0.0
    vignetting_power: float = 0.0

    def __post_init__(self) -> None:
        for name in ("k1", "k2", "vignetting_power"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ConfigError(f"LensModel.{name} must be a finite number, got {v!r}")
        if not (-1.0 <= self.k1 <= 1.0 and -1.0 <= self.k2 <= 1.0 and 0.0 <= self.vignetting_power <= 8.0):
            raise ConfigError(f"LensModel out of range (k1, k2 in [-1, 1], vignetting_power in [0, 8]): {self}")

    @property
    def ideal(self) -> bool:
        return self.k1 == 0 and self.k2 == 0 and self.vignetting_power == 0


_LENS_MAPS: dict = {}


def _lens_maps(camera: Camera, lens: LensModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """For each output (distorted) pixel: the undistorted normalised coordinates (H, W) x2 and
    the vignetting gain (H, W) float32, and the margin (px) an ideal render needs around the
    frame to cover them."""
    key = (camera.width, camera.height, camera.fov_deg, lens)
    if key in _LENS_MAPS:
        return _LENS_MAPS[key]
    xn, yn = camera.normalized_coords()
    xd, yd = np.meshgrid(xn, yn)
    rd = np.hypot(xd, yd)
    # the radius r with r (1 + k1 r^2 + k2 r^4) = rd, by Newton from rd (monotone over the frame
    # for the lenses LensModel allows up to where the derivative stays positive)
    r = rd.copy()
    for _ in range(50):
        r2 = r * r
        g = r * (1 + lens.k1 * r2 + lens.k2 * r2 * r2) - rd
        dg = 1 + 3 * lens.k1 * r2 + 5 * lens.k2 * r2 * r2
        if (dg <= 0).any():
            raise ConfigError(f"{lens} folds the image inside the frame (distortion not monotone)")
        r = r - g / dg
    scale = np.divide(r, rd, out=np.ones_like(rd), where=rd > 0)
    xu, yu = xd * scale, yd * scale
    gain = (1.0 / np.sqrt(1.0 + xu * xu + yu * yu)) ** lens.vignetting_power  # cos(theta)^p
    f = camera.focal_px
    cx, cy = camera.principal_point
    need = max(float(np.max(np.abs(xu * f))) - cx, float(np.max(np.abs(yu * f))) - cy, 0.0)
    out = (xu, yu, gain.astype(np.float32), math.ceil(need) + 2)
    if len(_LENS_MAPS) > 16:
        _LENS_MAPS.clear()
    _LENS_MAPS[key] = out
    return out


def render_through_lens(render_ideal, camera: Camera, lens: LensModel) -> np.ndarray:
    """The irradiance (H, W) float32 that ``camera`` sees through ``lens``: ``render_ideal(cam)``
    renders the ideal pinhole irradiance (h, w) for a camera of the same focal length
    (``cam``, with a margin around ``camera``'s frame where the lens sees beyond it), which is
    resampled bilinearly at each pixel's undistorted position and vignetted. An ideal lens
    returns ``render_ideal(camera)`` unchanged."""
    import cv2

    if not isinstance(lens, LensModel):
        raise ConfigError(f"lens must be a LensModel, got {type(lens).__name__}")
    if lens.ideal:
        return np.asarray(render_ideal(camera), np.float32)
    xu, yu, gain, pad = _lens_maps(camera, lens)
    f = camera.focal_px
    wide_w, wide_h = camera.width + 2 * pad, camera.height + 2 * pad
    wide = Camera(wide_w, wide_h, math.degrees(2 * math.atan((wide_w / 2) / f)), exposure=camera.exposure)
    ideal = np.asarray(render_ideal(wide), np.float32)
    if ideal.shape != (wide_h, wide_w):
        raise ConfigError(f"render_ideal returned {ideal.shape}, expected {(wide_h, wide_w)}")
    wcx, wcy = wide.principal_point
    mx = (xu * wide.focal_px + wcx).astype(np.float32)
    my = (yu * wide.focal_px + wcy).astype(np.float32)
    out = cv2.remap(ideal, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
    return (out * gain).astype(np.float32)
