from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.world.raycast import intersect_box, raycast
from focalnav.world.scene import Box, Cylinder, GroundPlane, Material, Scene


def _scene() -> Scene:
    return Scene((
        GroundPlane(height=0.0, object_id=1),
        Box((3.0, 0.0, 0.5), (1.0, 2.0, 1.0), object_id=2),
        Box((0.0, 3.0, 0.5), (1.0, 1.0, 1.0), yaw=np.pi / 4, object_id=5),
        Cylinder((-2.0, 0.0), 0.5, 0.0, 1.0, object_id=7),
        Box((0.0, -3.0, 0.5), (1.0, 1.0, 1.0), material=Material(ir_dark=True), object_id=9),
    ))


def test_distances_normals_and_ids_match_geometry() -> None:
    origins = np.array([[0, 0, 0.5]] * 5 + [[3, 0, 0.5], [0, 0, 2], [-2, 0, 3]])
    dirs = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, 0, -1], [0, -1, 0], [1, 0, 0],
                     [-1, 0, -1], [0, 0, -1]], float)
    hits = raycast(_scene(), origins, dirs)
    expected = [2.5, 3 - 0.5 * np.sqrt(2), 1.5, 0.5, 2.5, 0.5, 1.5 * np.sqrt(2), 2.0]
    np.testing.assert_allclose(hits.distance, expected, rtol=1e-12)
    np.testing.assert_array_equal(hits.object_id, [2, 5, 7, 1, 9, 2, 7, 7])
    normals = [[-1, 0, 0], [-np.sqrt(0.5), -np.sqrt(0.5), 0], [1, 0, 0], [0, 0, 1], [0, 1, 0],
               [-1, 0, 0], [1, 0, 0], [0, 0, 1]]
    np.testing.assert_allclose(hits.normal, normals, atol=1e-12)
    # every normal faces the ray
    assert (np.einsum("ij,ij->i", hits.normal, dirs) < 0).all()
    np.testing.assert_allclose(hits.point, origins + dirs / np.linalg.norm(dirs, axis=1)[:, None] * hits.distance[:, None])
    assert hits.ir_dark.tolist() == [False] * 4 + [True] + [False] * 3


def test_misses_skips_and_limits() -> None:
    scene = _scene()
    up = raycast(scene, [0, 0, 0.5], [0, 0, 1])
    assert np.isinf(up.distance[0]) and up.object_id[0] == 0 and up.primitive[0] == -1
    assert np.isnan(up.point).all()
    # the IR-dark box is skipped, the ray goes on to the ground far away (or nothing)
    through = raycast(scene, [0, 0, 0.5], [0, -1, 0], skip_ir_dark=True)
    assert through.object_id[0] == 0
    near = raycast(scene, [0, 0, 0.5], [1, 0, 0], max_distance=2.0)
    assert np.isinf(near.distance[0])


def test_random_rays_against_yawed_box_by_sampling() -> None:
    """The slab hit lies on the box surface, and no earlier point along the ray is inside."""
    rng = np.random.default_rng(0)
    box = Box((0.3, -0.2, 1.0), (1.2, 0.6, 0.8), yaw=0.7)
    o = rng.uniform(-3, 3, (400, 3))
    d = np.asarray(box.center) + rng.normal(scale=0.6, size=(400, 3)) - o  # aim near the box
    d /= np.linalg.norm(d, axis=1)[:, None]
    t, *_ = intersect_box(*o.T, *d.T, box)
    c, s = np.cos(box.yaw), np.sin(box.yaw)

    def inside(p: np.ndarray) -> np.ndarray:
        q = p - box.center
        lx, ly = c * q[..., 0] + s * q[..., 1], -s * q[..., 0] + c * q[..., 1]
        return (np.abs(lx) <= box.size[0] / 2 + 1e-9) & (np.abs(ly) <= box.size[1] / 2 + 1e-9) \
            & (np.abs(q[..., 2]) <= box.size[2] / 2 + 1e-9)

    hit = np.isfinite(t)
    assert 50 < hit.sum() < 390
    assert inside(o[hit] + d[hit] * t[hit, None]).all()
    samples = np.linspace(0, 1, 200)[:-1]
    outside_start = ~inside(o)
    for k in np.flatnonzero(hit & outside_start):
        pts = o[k] + d[k] * (samples * t[k])[:, None]
        assert not inside(pts).any()
    for k in np.flatnonzero(~hit & outside_start)[:50]:
        pts = o[k] + d[k] * np.linspace(0, 12, 400)[:, None]
        assert not inside(pts).any()


def test_bad_rays() -> None:
    with pytest.raises(InputError, match="must not be zero"):
        raycast(_scene(), [0, 0, 1], [0, 0, 0])
    with pytest.raises(InputError, match="finite"):
        raycast(_scene(), [0, np.nan, 1], [1, 0, 0])
    with pytest.raises(InputError, match=r"shape \(N, 3\)"):
        raycast(_scene(), [0, 1], [1, 0])


def test_random_rays_against_cylinder_by_sampling() -> None:
    from focalnav.world.raycast import intersect_cylinder

    rng = np.random.default_rng(1)
    cyl = Cylinder((0.5, -0.5), 0.4, 0.2, 1.4)
    o = rng.uniform(-3, 3, (400, 3))
    aim = np.array([0.5, -0.5, 0.8]) + rng.normal(scale=0.5, size=(400, 3))
    d = aim - o
    d /= np.linalg.norm(d, axis=1)[:, None]
    t, nx, ny, nz = intersect_cylinder(*o.T, *d.T, cyl)

    def inside(p: np.ndarray) -> np.ndarray:
        r2 = (p[..., 0] - 0.5) ** 2 + (p[..., 1] + 0.5) ** 2
        return (r2 <= 0.16 + 1e-9) & (p[..., 2] >= 0.2 - 1e-9) & (p[..., 2] <= 1.4 + 1e-9)

    hit = np.isfinite(t)
    assert 50 < hit.sum() < 390
    assert inside(o[hit] + d[hit] * t[hit, None]).all()
    np.testing.assert_allclose(np.sqrt(nx**2 + ny**2 + nz**2)[hit], 1.0)
    for k in np.flatnonzero(hit & ~inside(o)):
        pts = o[k] + d[k] * (np.linspace(0, 1, 200)[:-1] * t[k])[:, None]
        assert not inside(pts).any()
