"""The procedural off-road course family (vofail-offroad-v3)."""

import itertools
from dataclasses import replace

import cv2
import numpy as np
import pytest

from focalnav.core.errors import ConfigError, InputError
from focalnav.world.offroad import (
    TERRAINS,
    camera_poses,
    ground_texture,
    make_course,
    render_course,
    route_poses,
)
from focalnav.world.textures import get_texture


def _max_autocorrelation(signal: np.ndarray, min_lag: int) -> float:
    """Largest normalised autocorrelation of a 1-D signal at lags >= min_lag (numpy FFT)."""
    s = signal - signal.mean()
    n = len(s)
    f = np.fft.rfft(s, 2 * n)
    ac = np.fft.irfft(f * np.conj(f))[:n]
    ac /= ac[0]
    overlap = (n - np.arange(n)) / n  # unbiased: a lag sees fewer pairs
    return float((ac[min_lag:n // 2] / overlap[min_lag:n // 2]).max())


def test_ground_texture_does_not_repeat_along_the_route():
    course = make_course(3, 400.0, terrains=("gravel",))
    x = np.arange(0.0, 400.0, 0.02)
    tex = ground_texture(course, x, np.full_like(x, 0.7))
    assert _max_autocorrelation(tex, min_lag=25) < 0.3  # beyond 0.5 m: no copy anywhere up to 200 m
    # the check can fail: a registry texture tiled every 4 m correlates ~1 at its period
    tile = get_texture("gravel").image
    tiled = np.tile(tile[256], 100)  # 4 m repeat at 512 texels per repeat, 1 cm texels
    assert _max_autocorrelation(tiled[::2], min_lag=25) > 0.9


def test_texture_is_band_limited_by_the_footprint():
    course = make_course(4, 100.0, terrains=("gravel",))
    region = course.regions[2]
    x = np.arange(region.x0_m, region.x1_m, 0.01)
    stds = [ground_texture(course, x, np.zeros_like(x), footprint_m=fp).std() for fp in (0.005, 0.2, 1.0, 8.0)]
    assert stds[0] > stds[1] > stds[2] > stds[3]
    assert stds[3] < 1e-9  # every octave (finest 3-6 cm, coarsest < 4 m) is below 2 footprints: the mean
    flat = ground_texture(course, x, np.zeros_like(x), footprint_m=8.0)
    assert flat == pytest.approx(region.albedo)


def test_course_generator_is_seeded_and_varied():
    a, b = make_course(5), make_course(5)
    assert a == b
    assert make_course(6) != a
    regs = a.regions
    assert all(r0.x1_m == r1.x0_m for r0, r1 in itertools.pairwise(regs))
    assert all(r0.terrain != r1.terrain for r0, r1 in itertools.pairwise(regs))
    assert regs[-1].x1_m >= a.length_m
    assert {r.terrain for r in regs} == set(TERRAINS)
    same = [r for r in regs if r.terrain == regs[3].terrain]
    assert len({r.albedo for r in same}) == len(same) > 1  # within-class variation
    with pytest.raises(ConfigError, match="unknown terrain"):
        make_course(1, terrains=("lava",))
    with pytest.raises(ConfigError, match="seed"):
        make_course(-1)


def test_render_matches_an_independent_ray_ground_intersection():
    course = replace(make_course(7, 200.0, terrains=("sand",)), cloud_depth=0.0, sun=1.0)
    xyz, yaw = route_poses(course, np.array([50.0]))
    left, right = camera_poses(xyz, yaw)
    img = render_course(course, left[0], 0.0)
    f = 160.0
    K = np.array([[f, 0, 159.5], [0, f, 119.5], [0, 0, 1.0]])
    # ground points ahead, projected with OpenCV; the pixel nearest each is compared
    pts = np.array([[xyz[0, 0] + d, xyz[0, 1] + lat, 0.0] for d in (4.0, 6.0, 9.0) for lat in (-1.0, 0.5)])
    w2c = np.linalg.inv(left[0])
    uv, _ = cv2.projectPoints(pts, cv2.Rodrigues(w2c[:3, :3])[0], w2c[:3, 3], K, None)
    uv = uv.reshape(-1, 2)
    for (u, v) in uv:
        c, r = round(u), round(v)
        ray = np.linalg.inv(K) @ np.array([c, r, 1.0])
        d = left[0][:3, :3] @ ray
        o = left[0][:3, 3]
        g = o + (-o[2] / d[2]) * d
        expect = ground_texture(course, np.array([g[0]]), np.array([g[1]]), footprint_m=1e-4)[0]
        assert img[r, c] == pytest.approx(np.clip(expect, 0, 1), abs=2e-3)
    # the right camera sees the same ground shifted by the baseline: rows identical at the horizon
    assert np.allclose(left[0][:3, :3], right[0][:3, :3])
    assert np.linalg.norm(right[0][:3, 3] - left[0][:3, 3]) == pytest.approx(0.24)
    with pytest.raises(InputError, match="above the ground"):
        render_course(course, np.eye(4), 0.0)


def test_render_is_deterministic_and_grass_moves_in_the_wind():
    course = make_course(8, 200.0, terrains=("grass", "gravel"))
    grass = next(r for r in course.regions if r.terrain == "grass" and r.x0_m > 5)
    xyz, yaw = route_poses(course, np.array([grass.x0_m + 2.0]))
    left, _ = camera_poses(xyz, yaw)
    a = render_course(course, left[0], 1.0)
    assert np.array_equal(a, render_course(course, left[0], 1.0))
    b = render_course(replace(course, cloud_depth=0.0), left[0], 1.0)
    moved = render_course(replace(course, cloud_depth=0.0), left[0], 1.2)
    assert np.abs(moved[200:] - b[200:]).mean() > 0.01  # near ground (grass) changed with time
    assert np.abs(moved[:40] - b[:40]).max() < 1e-6  # the sky and tree line did not
