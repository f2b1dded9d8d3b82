"""The stereo system on a real road pair with ground-truth disparity (KITTI 2015 scene 0005_10).

Not a registered experiment: the pair is read from ``../shared/data/real/stereo/kitti2015-0005_10``
(KITTI is CC BY-NC-SA 3.0; never copied into the package). :func:`real_pair_check` fits the
2-4-2 mapping from the pair itself with the CLI's defaults (plane check on) on a lane region
reaching the van's bumper and wheels (:data:`LANE_ROI`), measures it against the ground truth
on the road-plane pixels of that region (:func:`road_plane_pixels`), and runs detection on the
lane (the van in front) and on its road-only lower part (:data:`ROAD_ROI`), with the paper's
score and the same fit without the plane check as the baselines beside it.

Run ``python -m focalnav.experiments.stereo.real_pair [FOLDER] [--figure OUT.png]``.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from focalnav.core.errors import InputError
from focalnav.systems.stereo import (
    StereoConfig,
    build_remap_table,
    detect,
    fit_from_pairs,
    subregions,
)
from focalnav.systems.stereo.files import DEFAULT_CONFIG, load_pair

#: the lane from the van's bumper (its wheels at rows ~225-245) down to the image bottom
LANE_ROI = (480, 205, 740, 372)
#: the lane's lower part: road only
ROAD_ROI = (480, 280, 740, 372)
DEFAULT_FOLDER = Path(__file__).resolve().parents[5] / "shared" / "data" / "real" / "stereo" / "kitti2015-0005_10"


def road_plane_pixels(gt: np.ndarray, roi, tol_px: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth pixels (N, 2) (u, v) of ``roi`` on the road plane and their disparity (N,):
    a plane ``d = a u + b v + c`` fitted to the ROI's valid ground truth (``gt`` (H, W), px, 0 =
    none) by least squares, trimmed ten times to the pixels within ``tol_px`` of it."""
    x0, y0, x1, y1 = roi
    vv, uu = np.nonzero(gt > 0)
    sel = (uu >= x0) & (uu < x1) & (vv >= y0) & (vv < y1)
    uu, vv = uu[sel], vv[sel]
    if len(uu) < 10:
        raise InputError(f"too few ground-truth pixels in the ROI {roi}: {len(uu)}")
    d = gt[vv, uu]
    A = np.c_[uu, vv, np.ones(len(uu))]
    keep = np.ones(len(d), bool)
    for _ in range(10):
        coef, *_ = np.linalg.lstsq(A[keep], d[keep], rcond=None)
        keep = np.abs(d - A @ coef) < tol_px
    return np.c_[uu, vv][keep].astype(np.float64), d[keep]


@dataclass(frozen=True, eq=False)
class RealPairResult:
    """What :func:`real_pair_check` measured.

    Attributes
    ----------
    n_points, n_rejected : matches the mapping was trained on / the plane check rejected
    median_px, p90_px : |u_right(mapping) - (u_left - d_gt)| over the road-plane pixels (px)
    median_plain_px : the same for the fit without the plane check (the paper's pipeline)
    n_road_pixels : road-plane ground-truth pixels compared
    lane_r, road_r : ndarray (3,), match-norm scores of the lane / road-only ROI (T = 0.97)
    lane_flag, road_flag : ndarray (3,) bool
    lane_nprod : ndarray (3,), the paper's NProd on the lane (T = 0.95)
    """

    n_points: int
    n_rejected: int
    median_px: float
    p90_px: float
    median_plain_px: float
    n_road_pixels: int
    lane_r: np.ndarray
    lane_flag: np.ndarray
    road_r: np.ndarray
    road_flag: np.ndarray
    lane_nprod: np.ndarray


def real_pair_check(folder: str | Path = DEFAULT_FOLDER, *, seed: int = 0,
                    figure: str | Path | None = None) -> RealPairResult:
    """Fit, compare with the ground truth and detect on the KITTI pair (module docstring);
    ``figure`` writes a PNG (the ROIs with their flags, the training points, the error map)."""
    import cv2

    folder = Path(folder)
    left, right = load_pair(folder / "stereo_left.png", folder / "stereo_right.png")
    raw = cv2.imread(str(folder / "gt_disparity.png"), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise InputError(f"{folder / 'gt_disparity.png'}: missing or unreadable")
    gt = raw.astype(np.float64) / 256.0
    mapping, matches = fit_from_pairs([(left, right)], LANE_ROI, DEFAULT_CONFIG, rng=seed, cross_validation=False)
    plain, _ = fit_from_pairs([(left, right)], LANE_ROI, StereoConfig(), rng=seed, cross_validation=False)
    pts, d = road_plane_pixels(gt, LANE_ROI)
    err = np.abs(mapping(pts)[:, 0] - (pts[:, 0] - d))
    err_plain = np.abs(plain(pts)[:, 0] - (pts[:, 0] - d))
    lane_table = build_remap_table(mapping, LANE_ROI, left.shape)
    lane = detect(left, right, lane_table, DEFAULT_CONFIG)
    road = detect(left, right, build_remap_table(mapping, ROAD_ROI, left.shape), DEFAULT_CONFIG)
    paper = detect(left, right, lane_table, StereoConfig())
    res = RealPairResult(len(matches), mapping.n_rejected, float(np.median(err)), float(np.percentile(err, 90)),
                         float(np.median(err_plain)), len(pts), lane.r, lane.obstacle, road.r, road.obstacle,
                         paper.r)
    if figure is not None:
        _figure(figure, folder, left, matches, pts, err, res)
    return res


def _figure(path, folder: Path, left: np.ndarray, matches, pts: np.ndarray, err: np.ndarray,
            res: RealPairResult) -> None:
    from matplotlib.patches import Rectangle

    from focalnav.experiments.figures import new_figure, save_png

    fig = new_figure(11, 8)
    axes = fig.subplots(2, 1)
    ax = axes[0]
    ax.imshow(left, cmap="gray", vmin=0, vmax=255)
    for roi, r, flag, style in ((LANE_ROI, res.lane_r, res.lane_flag, "-"),
                                (ROAD_ROI, res.road_r, res.road_flag, "--")):
        for (a, b, c, e), rk, fk in zip(subregions(roi), r, flag, strict=True):
            ax.add_patch(Rectangle((a - 0.5, b - 0.5), c - a, e - b, fill=False, ls=style, lw=1.5,
                                   ec="tab:red" if fk else "tab:green"))
            ax.text(a + 3, (b + 12) if style == "-" else (e - 4), f"{rk:.3f}", color="tab:red" if fk else "lime",
                    fontsize=8)
    ax.plot(matches.left[:, 0], matches.left[:, 1], ".", ms=2.5, color="cyan", label="training points kept")
    ax.set_xlim(300, 920)
    ax.set_ylim(375, 140)
    ax.set_title("KITTI 2015 0005_10: lane ROI (solid) and road-only ROI (dashed), match-norm R per"
                 " sub-region; red = obstacle (R < 0.97)", fontsize=9)
    ax.legend(loc="upper right", fontsize=7)
    ax = axes[1]
    sc = ax.scatter(pts[:, 0], pts[:, 1], c=err, s=1, cmap="viridis", vmin=0, vmax=2)
    ax.set_xlim(300, 920)
    ax.set_ylim(375, 140)
    ax.set_aspect("equal")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    fig.colorbar(sc, ax=ax, label="|error| px")
    ax.set_title(f"learned mapping vs ground-truth disparity on {res.n_road_pixels} road-plane pixels:"
                 f" median {res.median_px:.2f} px (without the plane check {res.median_plain_px:.2f} px)",
                 fontsize=9)
    if Path(path).exists():
        raise InputError(f"{path} exists; nothing is overwritten")
    save_png(fig, path, caption="The real KITTI pair: where the detector flags (top) and how far the mapping"
             " fitted from the pair itself is from the ground-truth disparity on road-plane pixels (bottom).")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", nargs="?", type=Path, default=DEFAULT_FOLDER)
    parser.add_argument("--figure", type=Path)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    r = real_pair_check(args.folder, seed=args.seed, figure=args.figure)
    names = ("left-front", "front", "right-front")

    def fmt(rs, fs):
        return ", ".join(f"{n} {v:.3f}{' obstacle' if f else ''}" for n, v, f in zip(names, rs, fs, strict=True))

    print(f"fit: {r.n_points} points kept, {r.n_rejected} rejected by the plane check")
    print(f"error vs ground truth on {r.n_road_pixels} road-plane pixels: median {r.median_px:.3f} px,"
          f" 90th percentile {r.p90_px:.3f} px; without the plane check median {r.median_plain_px:.3f} px")
    print(f"lane {LANE_ROI}: {fmt(r.lane_r, r.lane_flag)}")
    print(f"road-only {ROAD_ROI}: {fmt(r.road_r, r.road_flag)}")
    print(f"lane, the paper's NProd (T = 0.95): {fmt(r.lane_nprod, r.lane_nprod < 0.95)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
