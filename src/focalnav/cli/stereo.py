"""``focalnav stereo``: the NN stereo obstacle detector on a user's own stereo pairs.

- ``focalnav stereo fit LEFT RIGHT [LEFT RIGHT ...] --roi x0,y0,x1,y1 --out mapping.json``
- ``focalnav stereo fit --points POINTS.csv --out mapping.json``
- ``focalnav stereo detect LEFT RIGHT --mapping mapping.json [--roi ...] [--score nprod|match|match-lr]
  [--json] [--debug DIR]``

Each command calls one library function of :mod:`focalnav.systems.stereo.files` and prints.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from focalnav.core.errors import FocalnavError, InputError

SCORES = ("nprod", "match", "match-lr")  # focalnav.systems.stereo.SCORES (not imported: the CLI loads lazily)


def _num(v: float) -> float | None:
    return None if not math.isfinite(v) else round(float(v), 6)


def _config(args: argparse.Namespace):
    from focalnav.systems.stereo.files import read_config

    return read_config(args.config, threshold=getattr(args, "threshold", None), score=getattr(args, "score", None))


def _cmd_fit(args: argparse.Namespace) -> int:
    from focalnav.systems.stereo import parse_roi
    from focalnav.systems.stereo.files import fit_files, fit_points_file

    config = _config(args)
    if args.points is not None:
        if args.images:
            raise InputError("give either stereo pairs or --points, not both")
        if args.roi is not None:
            raise InputError("--roi applies to stereo pairs; a points file needs none")
        rep = fit_points_file(args.points, args.out, config, seed=args.seed)
    else:
        if args.roi is None:
            raise InputError("fitting on stereo pairs needs --roi x0,y0,x1,y1 (an obstacle-free road region)")
        rep = fit_files(args.images, parse_roi(args.roi), args.out, config, seed=args.seed)
    m = rep.mapping
    if args.json:
        print(json.dumps({"mapping": str(rep.path), "n_points": m.n_points, "rms_px": _num(m.rms_px),
                          "loo_px": _num(m.loo_px), "roi": None if m.roi is None else list(m.roi),
                          "corners_left": rep.n_corners_left, "corners_right": rep.n_corners_right},
                         indent=2))
        return 0
    how = "leave-one-out" if m.n_points <= config.loo_max else "10-fold"
    print(f"{rep.path}: 2-{m.net.n_hidden}-2 network on {m.n_points} matched points;"
          f" fit RMS {m.rms_px:.3f} px, {how} RMS {m.loo_px:.3f} px")
    return 0


def _cmd_detect(args: argparse.Namespace) -> int:
    from focalnav.systems.stereo import SUBREGIONS, parse_roi
    from focalnav.systems.stereo.files import detect_files

    config = _config(args)
    roi = parse_roi(args.roi) if args.roi is not None else None
    det = detect_files(args.left, args.right, args.mapping, roi=roi, config=config, debug_dir=args.debug)
    pixels = None
    if det.check is not None:
        c = det.check
        pixels = {"flagged": int(c.disagree.sum()), "obstacle": int(c.obstacle.sum()),
                  "occluded": int(c.occluded.sum()), "beyond": int(c.beyond.sum()),
                  "max_disparity": c.max_disparity}
    if args.json:
        out = {"r": {n: _num(r) for n, r in zip(SUBREGIONS, det.r, strict=True)},
               "obstacle": {n: bool(o) for n, o in zip(SUBREGIONS, det.obstacle, strict=True)},
               "threshold": config.threshold, "score": config.score,
               "thresholds": {n: float(t) for n, t in zip(SUBREGIONS, config.thresholds, strict=True)},
               "decision": det.decision,
               "time_ms": round(det.time_s * 1e3, 3)}
        if pixels is not None:
            out["pixels"] = pixels
        print(json.dumps(out, indent=2))
        return 0
    parts = [f"{n} R={r:.4f}{' obstacle' if o else ''}" for n, r, o in zip(SUBREGIONS, det.r, det.obstacle, strict=True)]
    ts = config.thresholds
    tt = f"T = {ts[0]:g}" if len(set(ts.tolist())) == 1 else "T = " + "/".join(f"{t:g}" for t in ts)
    print(f"{'; '.join(parts)} ({config.score}, {tt}); decision {det.decision}")
    if pixels is not None:
        print(f"disparity check: {pixels['flagged']} flagged pixels, {pixels['obstacle']} confirmed above the road,"
              f" {pixels['beyond']} beyond the left image (counted), {pixels['occluded']} occluded road (dropped)")
    if args.debug is not None:
        print(f"debug images in {args.debug}")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``stereo fit|detect`` to the top-level subparsers."""
    st = sub.add_parser("stereo", help="the NN stereo obstacle detector on your own stereo pairs")
    ssub = st.add_subparsers(dest="stereo_command", metavar="STEREO_COMMAND", required=True)
    fit = ssub.add_parser(
        "fit", help="learn the road's left -> right mapping (2-4-2 network) and save it as JSON",
        description="Learn the mapping from obstacle-free stereo pairs (corners in --roi matched by SSD)"
                    " or from matched points (CSV with columns u_left, v_left, u_right, v_right);"
                    " prints the fit and leave-one-out RMS errors in pixels.")
    fit.add_argument("images", nargs="*", type=Path, metavar="LEFT RIGHT",
                     help="stereo pairs, left then right (PNG, JPEG or .npy)")
    fit.add_argument("--points", type=Path, metavar="POINTS.csv", help="matched points instead of images")
    fit.add_argument("--roi", metavar="x0,y0,x1,y1", help="region of interest (pixels; x1, y1 exclusive)")
    fit.add_argument("--out", type=Path, required=True, metavar="mapping.json")
    fit.add_argument("--config", type=Path, metavar="FILE", help="StereoConfig settings (TOML or JSON)")
    fit.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the network's initial weights")
    fit.add_argument("--json", action="store_true", help="print JSON")
    fit.set_defaults(handler=_cmd_fit)
    det = ssub.add_parser(
        "detect", help="R per sub-region, obstacles (R < T) and the decision for one stereo pair",
        description="Remap the left image through the mapping, correlate it with the right image in the"
                    " left-front, front and right-front thirds of the ROI (NProd) and decide.")
    det.add_argument("left", type=Path, metavar="LEFT")
    det.add_argument("right", type=Path, metavar="RIGHT")
    det.add_argument("--mapping", type=Path, required=True, metavar="mapping.json")
    det.add_argument("--roi", metavar="x0,y0,x1,y1", help="ROI (default: the one the mapping was fitted in)")
    det.add_argument("--threshold", type=float, metavar="T", help="threshold T for all sub-regions (default 0.95)")
    det.add_argument("--score", choices=SCORES,
                     help="nprod: the paper's correlation (default); match: focalnav's misplacement-tolerant"
                          " agreement score; match-lr: match, counting only the flagged pixels a disparity"
                          " check confirms above the road (drops the remap's ghosts). For match and match-lr"
                          " set T, or region_thresholds in --config, on obstacle-free pairs")
    det.add_argument("--config", type=Path, metavar="FILE", help="StereoConfig settings (TOML or JSON)")
    det.add_argument("--debug", type=Path, metavar="DIR", help="write the remapped and difference images here")
    det.add_argument("--json", action="store_true", help="print JSON")
    det.set_defaults(handler=_cmd_detect)


def run(argv: Sequence[str]) -> int:
    """``focalnav stereo ...`` on its own (``argv`` without the leading ``stereo``), with the
    same error handling as :func:`focalnav.cli.main.main`: one line on stderr, exit 2."""
    parser = argparse.ArgumentParser(prog="focalnav")
    add_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["stereo", *argv])
    try:
        return int(args.handler(args))
    except (FocalnavError, OSError) as exc:
        message = " ".join(str(exc).split()) or type(exc).__name__
        print(f"focalnav: error: {message}", file=sys.stderr)
        return 2


__all__ = ["add_commands", "run"]
