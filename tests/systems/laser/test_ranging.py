"""Laser system: dot detectors, ranging estimators, calibration files."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
from scipy.interpolate import BarycentricInterpolator, PchipInterpolator, lagrange

from focalnav.core.errors import ConfigError, InputError
from focalnav.systems import laser as L

# REFERENCE.md section 3: a widely used webcam rig's calibration
RPC, RO = 0.0024259348, -0.056514344


def _ring_image(centres, *, radius: float = 5.0, width: int = 160, height: int = 120) -> np.ndarray:
    """Grey background with dots drawn like a webcam shows them: white core, pink halo."""
    img = np.full((height, width, 3), 90, np.uint8)
    rr, cc = np.mgrid[0:height, 0:width]
    for (r, c) in centres:
        dist = np.hypot(rr - r, cc - c)
        img[dist <= radius + 2.5] = (255, 170, 170)
        img[dist <= radius] = (255, 255, 255)
    return img


# ------------------------------------------------------------------------------ detection
def test_faithful_vectorised_equals_the_literal_loop() -> None:
    rng = np.random.default_rng(3)
    for k in range(30):
        img = rng.integers(0, 256, (24, 31, 3), dtype=np.uint8)
        # plant clusters of in-range pixels, some touching the borders
        for _ in range(rng.integers(0, 4)):
            r, c = rng.integers(0, 24), rng.integers(0, 31)
            img[max(0, r - 2):r + 2, max(0, c - 2):c + 3] = (250, 180, 150)
        frac = [0.4, 0.0, 0.9][k % 3]
        det = L.detect_faithful(img, start_frac=frac)
        lo, hi = L.detect_faithful_loop(img, start_frac=frac)
        assert (det.left_col, det.right_col) == (
            lo if math.isfinite(lo) else pytest.approx(math.nan, nan_ok=True),
            hi if math.isfinite(hi) else pytest.approx(math.nan, nan_ok=True))


def test_faithful_finds_ring_edges_and_skips_the_top() -> None:
    img = _ring_image([(80, 40), (82, 120)])
    det = L.detect_faithful(img)
    assert det.left_col == 40 - 7 and det.right_col == 120 + 7  # outer edges of the halos
    assert det.positions == (33.0, 159 - 127)
    top = _ring_image([(20, 40)])  # above 40 % of the height: not scanned
    assert np.isnan(L.detect_faithful(top).left_col)
    # a single isolated in-range pixel fails the neighbour test
    one = np.zeros((50, 50, 3), np.uint8)
    one[30, 30] = (250, 150, 150)
    assert L.detect_faithful(one).n_found == 0


def test_robust_centroids_match_opencv_components() -> None:
    img = _ring_image([(70.3, 37.6), (90.0, 118.2)], radius=4.0)
    det = L.detect_robust(img)
    grey = (img.astype(int).sum(axis=2) > 300).astype(np.uint8)
    n, _, _stats, cents = cv2.connectedComponentsWithStats(grey, connectivity=8)
    assert n == 3
    order = np.argsort(cents[1:, 0])
    # our centroid weights pixels by brightness above the background: within 0.3 px of the
    # plain centroid for these nearly flat blobs, and of the true centre
    assert det.left_col == pytest.approx(cents[1:][order[0], 0], abs=0.3)
    assert det.right_col == pytest.approx(cents[1:][order[1], 0], abs=0.3)
    assert det.left_row == pytest.approx(70.3, abs=0.3) and det.right_col == pytest.approx(118.2, abs=0.3)


def test_robust_rejects_red_objects_that_are_not_dots() -> None:
    img = _ring_image([(80, 40), (82, 120)])
    img[60:110, 60:100] = (250, 40, 40)  # a big red box
    img[100:103, 0:160] = (255, 30, 30)  # a red stripe
    det = L.detect_robust(img)
    assert det.left_col == pytest.approx(40, abs=0.3) and det.right_col == pytest.approx(120, abs=0.3)
    # the faithful colour test is fooled by nothing here, but a pink blotch fools it
    pink = img.copy()
    pink[70:90, 5:15] = (250, 170, 170)
    assert L.detect_faithful(pink).left_col == 5
    assert L.detect_robust(pink).left_col == pytest.approx(40, abs=0.3)  # no saturated core
    lenient = L.RobustDetectorConfig(require_core=False)
    assert L.detect_robust(pink, config=lenient).left_col == pytest.approx(9.5, abs=0.3)
    # a white patch beside a red object has laser red on one side only: not a dot
    edge = _ring_image([(80, 120)])
    edge[70:76, 30:36] = (255, 255, 255)
    edge[64:70, 30:36] = (255, 40, 40)
    det = L.detect_robust(edge)
    assert np.isnan(det.left_col) and det.right_col == pytest.approx(120, abs=0.3) and det.n_candidates == 1


def test_far_dot_with_a_dim_side_is_found() -> None:
    """A far dot's halo is one pixel thin; on its dimmer side the red can fall below the
    saturated laser red (1.3 m dots on the course were lost that way, issue 17): the side
    test takes a red fringe, a white patch with red on one side only stays rejected."""
    img = np.full((120, 160, 3), 100, np.uint8)
    img[78:84, 38:43] = 255  # a 5 x 6 saturated core
    img[77, 38:43] = img[78:84, 37] = img[78:84, 43] = (255, 185, 180)  # laser red: top, left, right
    img[84, 38:43] = (225, 160, 150)  # the dim bottom side: red 225 < 245, still red-dominated
    det = L.detect_robust(img)
    assert det.left_col == pytest.approx(40.0, abs=0.3) and det.left_row == pytest.approx(80.5, abs=0.5)
    strict = L.RobustDetectorConfig(side_r_min=245)  # the old side test loses it
    assert L.detect_robust(img, config=strict).n_found == 0
    grey = img.copy()
    grey[84, 38:43] = (200, 200, 200)  # no red below at all: not a dot
    assert L.detect_robust(grey).n_found == 0


def test_lone_dot_and_no_dot() -> None:
    det = L.detect_robust(_ring_image([(80, 120)]))
    assert np.isnan(det.left_col) and det.right_col == pytest.approx(120, abs=0.3)
    empty = np.full((60, 80, 3), 100, np.uint8)
    for name in L.DETECTORS:
        assert L.detect_dots(empty, name).n_found == 0


@pytest.mark.parametrize("bad, match", [
    (np.zeros((10, 10)), "colour image"),
    (np.zeros((10, 10, 3), np.float32), "uint8"),
    (np.zeros((2, 10, 3), np.uint8), "too small"),
    (np.full((10, 10, 3), 300, np.int32), "0..255"),
])
def test_bad_images(bad, match) -> None:
    with pytest.raises(InputError, match=match):
        L.detect_faithful(bad)
    with pytest.raises(ConfigError, match="detector"):
        L.detect_dots(np.zeros((10, 10, 3), np.uint8), "nope")


# ------------------------------------------------------------------------------ ranging
def test_lagrange_reproduces_table1_and_agrees_with_scipy() -> None:
    pos, dist = L.paper_table()
    assert len(pos) == 12 and pos[0] == 0 and dist[-1] == 1.4
    cal = L.Calibration.fit(pos, dist, "lagrange")
    assert np.array_equal(cal.distance(pos), dist)  # exactly at the nodes
    x = np.linspace(0, 150, 1201)
    np.testing.assert_allclose(cal.distance(x), BarycentricInterpolator(pos, dist)(x), rtol=0, atol=1e-11)
    np.testing.assert_allclose(cal.distance(x), lagrange(pos, dist)(x), rtol=0, atol=1e-6)
    # the degree-11 polynomial oscillates: it leaves the neighbours' range between nodes
    assert np.nanmin(cal.distance(np.linspace(30, 50, 200))) < 0.075 - 0.01


def test_pchip_and_local_against_scipy() -> None:
    pos, dist = L.paper_table()
    x = np.linspace(0, 150, 1501)
    pch = L.Calibration.fit(pos, dist, "pchip")
    np.testing.assert_allclose(pch.distance(x), PchipInterpolator(pos, dist)(x), rtol=0, atol=1e-13)
    assert np.all(np.diff(pch.distance(x)) >= -1e-15)  # monotone like the table
    loc = L.Calibration.fit(pos, dist, "local")
    # on [x5, x6] the stencil is nodes 4..7: scipy's polynomial through those four nodes
    xs = np.linspace(pos[5], pos[6], 50)
    ref = BarycentricInterpolator(pos[4:8], dist[4:8])(xs)
    np.testing.assert_allclose(loc.distance(xs), ref, rtol=0, atol=1e-13)
    assert np.array_equal(loc.distance(pos), dist)


def test_local_and_pchip_exact_on_simple_curves() -> None:
    xs = np.array([3.0, 10, 11, 30, 31, 60, 100, 140])
    cubic = np.polynomial.Polynomial([0.5, 0.01, -1e-4, 1e-6])
    x = np.linspace(3, 140, 700)
    loc = L.Calibration.fit(xs, cubic(xs), "local")
    np.testing.assert_allclose(loc.distance(x), cubic(x), rtol=1e-12)
    line = 0.2 + 0.01 * xs
    np.testing.assert_allclose(L.Calibration.fit(xs, line, "pchip").distance(x), 0.2 + 0.01 * x, rtol=1e-12)


def _beam_columns(front_m: np.ndarray, origin, direction, cam2body) -> np.ndarray:
    """Columns where the world camera (an independent pinhole projection) sees the points of a
    beam at front distances ``front_m`` (robot at the origin; FRONT_X = its front)."""
    from focalnav.systems.laser.sim import FRONT_X
    from focalnav.world.camera import Camera

    o, v = np.asarray(origin, float), np.asarray(direction, float)
    t = (FRONT_X + front_m - o[0]) / v[0]
    uv, z = Camera(320, 240, 60.0).project(o + t[:, None] * v, cam2body)
    assert np.all(z > 0)
    return uv[:, 0]


def test_triangulation_is_exact_for_a_pinhole_camera() -> None:
    """The model D = 1 / (alpha x + beta) - d0 is a pinhole camera's triangulation of a beam
    in any position: fitted to 10 projected points of the simulated rig's own beams (camera
    7 cm behind the front, beams turned outwards), it ranges 300 others exactly."""
    from focalnav.core.geometry import Pose
    from focalnav.systems.laser.sim import FRONT_X, rig

    mount, pointers = rig()
    for side, q in enumerate(pointers):
        nodes = np.array([0.1, 0.13, 0.18, 0.25, 0.35, 0.5, 0.7, 0.9, 1.1, 1.4])
        cols = _beam_columns(nodes, q.origin, q.direction, mount.cam2body)
        pos = cols if side == 0 else 319 - cols  # own-side convention
        cal = L.Calibration.fit(pos, nodes, "triangulation")
        assert cal.fit_rms < 1e-9
        held = np.linspace(0.1, 1.4, 300)
        hc = _beam_columns(held, q.origin, q.direction, mount.cam2body)
        np.testing.assert_allclose(cal.distance(hc if side == 0 else 319 - hc), held, rtol=1e-8)
    # a beam parallel to the optical axis, 6 cm beside it: d0 is the camera's setback from the front
    cam = Pose(mount.cam2body.rotation, [0.08, 0.0, 0.15])
    nodes = np.linspace(0.1, 1.4, 8)
    cols = _beam_columns(nodes, (0.1, 0.06, 0.15), (1.0, 0.0, 0.0), cam)
    cal = L.Calibration.fit(cols, nodes, "triangulation")
    assert cal.params[2] == pytest.approx(FRONT_X - 0.08, abs=1e-9)
    # the pre-issue-17 model (no setback, angle linear in the column) is only approximated
    pos = np.array([10.0, 15, 21, 30, 42, 60, 80, 100, 112, 120])
    old = 0.06 / np.tan(RPC * (160.0 - pos) + RO)
    assert 1e-4 < L.Calibration.fit(pos, old, "triangulation").fit_rms < 0.01
    with pytest.raises(InputError, match="at least 3"):
        L.Calibration.fit(pos[:2], old[:2], "triangulation")


def test_out_of_range_is_flagged_not_extrapolated() -> None:
    pos, dist = L.paper_table()
    for method in L.METHODS:
        cal = L.Calibration.fit(pos, dist, method)
        assert cal.estimate(-3.0).status == "near" and np.isnan(cal.estimate(-3.0).distance_m)
        assert cal.estimate(151.0).status == "far"
        assert cal.estimate(math.nan).status == "missing"
        assert np.isnan(cal.distance([200.0, -1.0])).all()
        if method != "triangulation":
            assert cal.estimate(96.0) == L.RangeEstimate(96.0, 0.28, "ok")
    # a table whose distances fall with position: low positions are far
    back = L.Calibration.fit(pos, dist[::-1], "pchip")
    assert back.estimate(-1).status == "far" and back.estimate(200).status == "near"


@pytest.mark.parametrize("positions, distances, match", [
    ([1, 2, 2, 5], [0.1, 0.2, 0.3, 0.4], "duplicate pixel position 2"),
    ([1], [0.1], "at least 2 points"),
    ([1, 2, np.nan], [0.1, 0.2, 0.3], "NaN"),
    ([1, 2, 3], [0.1, -0.2, 0.3], "> 0 m"),
    ([1, 2, 3], [0.1, 0.2], "3 positions but 2 distances"),
    (["a", "b"], [0.1, 0.2], "numeric"),
])
def test_bad_tables(positions, distances, match) -> None:
    with pytest.raises(InputError, match=match):
        L.Calibration.fit(positions, distances, "lagrange")


def test_unknown_method_and_bad_configs() -> None:
    with pytest.raises(ConfigError, match="method must be one of"):
        L.Calibration.fit([1, 2], [1, 2], "spline")
    with pytest.raises(ConfigError, match="red_dominance"):
        L.RobustDetectorConfig(red_dominance=0)
    with pytest.raises(ConfigError, match="r_min"):
        L.ColorRange(r_min=300)
    from focalnav.core.config import from_mapping

    with pytest.raises(ConfigError, match="unknown config key colour"):
        from_mapping(L.RobustDetectorConfig, {"colour": 1})


# ------------------------------------------------------------------------------ files
def test_csv_table_and_json_round_trip(tmp_path) -> None:
    table = tmp_path / "t.csv"
    table.write_text("# my rig\npos,dist\n10, 0.1\n20,0.2\n40 ,0.5\n", encoding="utf-8")
    for method in L.METHODS:
        out = tmp_path / f"{method}.json"
        cal = L.calibrate_file(table, out, method=method).calibration.left
        back = L.RigCalibration.load(out)
        assert back.left.method == back.right.method == method
        assert np.array_equal(back.left.positions, cal.positions)
        np.testing.assert_allclose(back.left.distance([15.0, 33.3]), cal.distance([15.0, 33.3]), rtol=1e-12)
    with pytest.raises(InputError, match="exists"):
        L.calibrate_file(table, tmp_path / "pchip.json", method="pchip")
    again = L.calibrate_file(table, tmp_path / "pchip.json", method="local", overwrite=True)
    assert L.RigCalibration.load(tmp_path / "pchip.json").left.method == "local" == again.calibration.method
    spaces = tmp_path / "s.txt"
    spaces.write_text("1 0.1\n2\t0.2\n", encoding="utf-8")
    assert L.read_table(spaces)[0].tolist() == [1.0, 2.0]


@pytest.mark.parametrize("text, match", [
    ("1,0.1\n2,abc\n", "line 2: non-numeric"),
    ("1,0.1\n1,0.2\n", "duplicate pixel position 1"),
    ("1,0.1\n", "at least 2 points"),
    ("1,0.1,7\n2,0.2\n", "line 1: expected 2 columns"),
    ("# nothing\n", "empty"),
    ("1,0.1\n2,inf\n", "non-finite"),
])
def test_bad_table_files(tmp_path, text, match) -> None:
    p = tmp_path / "t.csv"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(InputError, match=match):
        L.read_table(p)


def test_bad_calibration_files(tmp_path) -> None:
    with pytest.raises(InputError, match="no such calibration"):
        L.RigCalibration.load(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json", encoding="utf-8")
    with pytest.raises(InputError, match="invalid JSON"):
        L.RigCalibration.load(bad)
    # a version-1 file (one table) is read as both pointers' calibration
    good = {"format": L.CALIBRATION_FORMAT, "version": 1,
            **L.Calibration.fit([1, 2, 3], [0.1, 0.2, 0.4], "local").to_dict()}
    for change, match in (({"extra": 1}, "unknown key 'extra'"), ({"format": "x"}, "not a laser calibration"),
                          ({"method": "cubic"}, "method must be one of"),
                          ({"positions_px": [1, 1, 3]}, "duplicate"),
                          ({"distances_m": ["a", 1, 2]}, "lists of numbers")):
        bad.write_text(json.dumps({**good, **change}), encoding="utf-8")
        with pytest.raises(InputError, match=match):
            L.RigCalibration.load(bad)
    bad.write_text(json.dumps(good), encoding="utf-8")
    v1 = L.RigCalibration.load(bad)
    assert v1.left is v1.right and v1.left.method == "local" and v1.lines == (None, None)
    v2 = L.RigCalibration(v1.left, L.Calibration.fit([2, 3, 5], [0.1, 0.2, 0.4], "pchip"),
                          (L.ImageLine.fit([1.0, 5.0], [2.0, 4.0]), None), (320, 240)).to_dict()
    for change, match in (({"right": None}, "expected a JSON object"), ({"version": 3}, "unsupported version 3"),
                          ({"image_size_px": [0, 2]}, "image_size_px"), ({"extra": 1}, "unknown key 'extra'")):
        bad.write_text(json.dumps({**v2, **change}), encoding="utf-8")
        with pytest.raises(InputError, match=match):
            L.RigCalibration.load(bad)
    del v2["left"]
    bad.write_text(json.dumps(v2), encoding="utf-8")
    with pytest.raises(InputError, match="missing key 'left'"):
        L.RigCalibration.load(bad)


def test_range_frame_and_positions() -> None:
    pos, dist = L.paper_table()
    cal = L.Calibration.fit(pos, dist, "pchip")
    img = _ring_image([(80, 60), (80, 99)], width=160)  # symmetric: equal positions
    fr = L.range_frame(img, cal, detector="robust")
    assert fr.detection.positions[0] == pytest.approx(60, abs=0.3)
    assert fr.detection.positions[1] == pytest.approx(159 - 99, abs=0.3)
    assert fr.left.ok and fr.left.distance_m == pytest.approx(fr.right.distance_m, rel=1e-2)
    none = L.range_frame(np.full((60, 80, 3), 100, np.uint8), cal)
    assert none.left.status == none.right.status == "missing"


# ------------------------------------------------------------------------------ issue 17
def test_a_dot_nearer_than_the_table_never_gives_forward() -> None:
    """Acceptance: a table starting at 0.30 m and a dot at 0.22 m never gives "forward"."""
    from focalnav.systems.laser.sim import pinhole_position, pinhole_table

    pos, dist, params = pinhole_table(3, near_m=0.30, far_m=4.0)
    near_pos = float(pinhole_position(np.array([0.22]), params)[0])
    far_pos = float(pinhole_position(np.array([2.0]), params)[0])
    for method in (*L.METHODS, "auto"):
        rig = L.RigCalibration.mirrored(L.Calibration.fit(pos, dist, method))
        for pair in ((near_pos, near_pos), (near_pos, far_pos), (far_pos, near_pos), (near_pos, math.nan)):
            ests = rig.estimates(pair)
            assert any(e.status == "near" for e in ests), (method, ests)
            dec = L.decide(*rig.obstacle_distances(ests), rng=0)
            assert dec.action != "forward", (method, pair, dec)
    # a missing dot sees nothing on its side: the robot turns towards it (the larger distance)
    assert L.decide(math.inf, 0.2).action == "turn-left" and L.decide(0.2, math.inf).action == "turn-right"
    assert L.decide(math.inf, math.inf).action == "forward"


def test_default_method_on_held_out_pinhole_tables() -> None:
    """Acceptance: on pinhole tables (12 uneven points, 0.3-4 m, 0.1 px noise) the default's
    held-out rms error <= 1 %. Seeds 1000-1004 were not used to choose the default (0-9 were)."""
    from focalnav.systems.laser.sim import pinhole_position, pinhole_table

    for seed in range(1000, 1005):
        pos, dist, params = pinhole_table(seed)
        assert len(pos) == 12 and dist[0] == pytest.approx(0.3) and dist[-1] == pytest.approx(4.0)
        held = np.random.default_rng(seed + 1).uniform(0.3, 4.0, 300)
        cal = L.Calibration.fit(pos, dist)  # the default
        est = cal.distance(pinhole_position(held, params))
        ranged = np.isfinite(est)  # a held-out dot beyond a noisy end node is flagged, not ranged
        assert ranged.mean() >= 0.9, (seed, ranged.mean())
        rms = 100 * np.sqrt(np.mean(((est[ranged] - held[ranged]) / held[ranged]) ** 2))
        assert rms <= 1.0, (seed, cal.method, rms)
    assert L.DEFAULT_METHOD == "auto" and L.Calibration.fit(*L.paper_table()).method == "pchip"


def test_pchip_is_scipys() -> None:
    pos, dist = L.paper_table()
    x = np.linspace(0, 150, 3001)
    np.testing.assert_allclose(L.pchip_eval(pos, dist, x), PchipInterpolator(pos, dist)(x), rtol=0, atol=1e-13)


def test_assess_table_and_row_names() -> None:
    pos, dist = L.paper_table()
    reports = {r.method: r for r in L.assess_table(pos, dist)}
    assert reports["pchip"].monotone and reports["pchip"].overshoot_m == 0.0 and not reports["pchip"].warnings
    assert not reports["lagrange"].monotone and any("oscillates" in w for w in reports["lagrange"].warnings)
    assert reports["pchip"].loo_rms_pct < reports["lagrange"].loo_rms_pct
    with pytest.raises(InputError, match=r"duplicate pixel position 5 \(line 2 and line 4\)"):
        L.check_table([1, 5, 7, 5], [0.1, 0.2, 0.3, 0.4], rows=["line 1", "line 2", "line 3", "line 4"])
    with pytest.raises(InputError, match=r"not monotone.*row 2 \(5 px, 0.5 m\) and row 3 \(7 px, 0.3 m\)"):
        L.check_table([1, 5, 7, 9], [0.1, 0.5, 0.3, 0.9])
    # a 2000-point table: the global polynomial's products overflow (as the formula does);
    # the estimate is flagged "near" (fail safe), never a huge distance
    xs = np.linspace(0, 300, 2000)
    big = L.Calibration.fit(xs, 0.1 + xs / 100, "lagrange")
    assert big.estimate(10.05).status in ("near", "ok") and not big.estimate(10.05).distance_m > 10


def test_image_lines_reject_off_line_lights() -> None:
    img = _ring_image([(80, 40), (82, 120)])
    # a red light with a white core, like a dot, off the left pointer's line
    decoy = _ring_image([(100, 70)])
    img[90:111, 60:81] = decoy[90:111, 60:81]
    free = L.detect_robust(img)
    assert free.n_candidates == 3
    left_line = L.ImageLine.fit([20.0, 40.0, 60.0], [79.0, 80.0, 81.0])
    right_line = L.ImageLine.fit([100.0, 120.0, 140.0], [83.0, 82.0, 81.0])
    det = L.detect_robust(img, lines=(left_line, right_line))
    assert det.left_col == pytest.approx(40, abs=0.3) and det.right_col == pytest.approx(120, abs=0.3)
    assert left_line.offset(70.0, 100.0) > left_line.tolerance_px
    only = L.detect_robust(_ring_image([(100, 70)]), lines=(left_line, right_line))
    assert only.n_found == 0
