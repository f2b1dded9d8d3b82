"""``focalnav stereo``: the NN stereo obstacle detector on a user's own stereo pairs.

- ``focalnav stereo fit LEFT RIGHT [LEFT RIGHT ...] --roi x0,y0,x1,y1 --out mapping.json``
- ``focalnav stereo fit --points POINTS.csv --out mapping.json``
- ``focalnav stereo detect LEFT RIGHT --mapping mapping.json [--roi ...] [--score ...] [--fuse ...] [--json] [--debug DIR]``
- ``focalnav stereo detect --left-dir L --right-dir R --mapping mapping.json [--csv OUT.csv] [--plot OUT.png]``
  (sequence mode: one line, or one JSON record with ``--json``, per frame)
- ``focalnav stereo calibrate-threshold LEFT RIGHT [LEFT RIGHT ...] --mapping mapping.json [--out T.toml]``
- ``focalnav stereo map --mapping mapping.json POINTS.csv --out OUT.csv``

The default score is ``match-norm`` (not the paper's NProd, which stays the library's
default for the reproduction): see ``--score``.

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

SCORES = ("nprod", "match", "match-lr", "match-norm")  # focalnav.systems.stereo.SCORES (not imported: lazy)
FUSE = ("none", "vdisp", "vdisp-half", "plane", "plane-fill")  # "none" + focalnav.systems.stereo.fused.FUSE_VDISP (not imported: lazy)
FUSE_HELP = ("OR match-norm with a disparity detector per sub-region (stereo-robust-v5, held-out road; misses of"
             " frames with an obstacle on >= 15 %% of a sub-region, where calibrated match-norm alone misses 30-37 %%"
             " at 0.3-0.9 %% false alarms): none (the default: match-norm alone, ~4.0-4.8 ms per 640 x 480 frame);"
             " plane: block matching on the pair reduced to ~160 px wide against the mapping's road disparity"
             " (misses 9-19 %% at 1.4-6.5 %%, ~1.2 times its time); plane-fill: the same with flat faces filled"
             " between their edges, margin 12 %% (19-21 %% at 0.5-2.1 %%, ~1.25 times); vdisp-half: SGBM v-disparity"
             " on the pair halved, the ROI's rows only (7-9 %% at 0.3-3.8 %%, ~2.6 times); vdisp: SGBM on the whole"
             " frame (5-10 %% at 1.3-4.7 %%, ~13 times). Needs --score match-norm; each flag says which detector"
             " raised it (v-disparity, or road-plane with --fuse plane/plane-fill)")
SCORE_HELP = ("match-norm (the default): the match score after a tone curve per sub-region maps the remapped left"
              " image's grey levels onto the right's and an online correction of the road's disparity (from the"
              " frame's road texture, pooled over recent frames): robust to camera gain/offset differences and"
              " rig pitch; T = 0.97. nprod: the paper's correlation of raw grey levels (insensitive: a box on"
              " 15-20 %% of a sub-region scores above 0.95); match: focalnav's misplacement-tolerant agreement"
              " score; match-lr: match, counting only the flagged pixels a disparity check confirms above the road."
              " Set T on obstacle-free pairs of your rig (calibrate-threshold) for every score: for match-norm"
              " 0.97 is a fallback, a calibrated T is more sensitive")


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
        rep = fit_points_file(args.points, args.out, config, seed=args.seed, cross_validation=args.cv,
                              overwrite=args.overwrite)
    else:
        if args.roi is None:
            raise InputError("fitting on stereo pairs needs --roi x0,y0,x1,y1 (an obstacle-free road region)")
        rep = fit_files(args.images, parse_roi(args.roi), args.out, config, seed=args.seed,
                        cross_validation=args.cv, overwrite=args.overwrite)
    m = rep.mapping
    if args.json:
        print(json.dumps({"mapping": str(rep.path), "n_points": m.n_points, "rms_px": _num(m.rms_px),
                          "loo_px": _num(m.loo_px), "verdict": m.verdict,
                          "plane_rms_px": _num(m.plane_rms_px), "rejected": m.n_rejected,
                          "roi": None if m.roi is None else list(m.roi),
                          "corners_left": rep.n_corners_left, "corners_right": rep.n_corners_right,
                          "warnings": list(rep.warnings)}, indent=2))
        return 0
    how = "leave-one-out" if m.n_points <= config.loo_max else "10-fold"
    held = f"{how} RMS {m.loo_px:.3f} px ({m.verdict})" if args.cv else "no cross-validation (--cv to check)"
    plane = (f"; plane check: {m.n_rejected} matches off the road plane rejected, the rest {m.plane_rms_px:.2f} px"
             " RMS from it" if m.homography is not None else "")
    print(f"{rep.path}: 2-{m.net.n_hidden}-2 network on {m.n_points} matched points;"
          f" fit RMS {m.rms_px:.3f} px, {held}{plane}")
    for w in rep.warnings:
        print(f"focalnav: warning: {w}", file=sys.stderr)
    return 0


def _warn(warnings) -> None:
    for w in warnings:
        print(f"focalnav: warning: {w}", file=sys.stderr)


def _cmd_detect(args: argparse.Namespace) -> int:
    from focalnav.systems.stereo import SUBREGIONS, parse_roi
    from focalnav.systems.stereo.files import detect_files_checked

    config = _config(args)
    if args.fuse not in FUSE:
        raise InputError(f"--fuse {args.fuse!r} is not one of {', '.join(FUSE)}")
    fuse = None if args.fuse == "none" else args.fuse
    if fuse is not None and config.score != "match-norm":
        raise InputError(f"--fuse {fuse} ORs a disparity cue with the match-norm score only (stereo-robust-v5 evaluated"
                         f" that); got score {config.score!r}: drop --score/the config's score or give --fuse none")
    if fuse is not None and args.debug is not None:
        raise InputError("--debug writes match-norm's images of one pair; it does not combine with --fuse"
                         " (run it with --fuse none)")
    roi = parse_roi(args.roi) if args.roi is not None else None
    if args.left_dir is not None or args.right_dir is not None or args.source is not None:
        return _detect_sequence(args, config, roi, fuse)
    if args.left is None or args.right is None:
        raise InputError("give LEFT RIGHT images, or --left-dir and --right-dir for a sequence")
    if args.csv is not None or args.plot is not None:
        raise InputError("--csv and --plot belong to sequence mode (--left-dir, --right-dir)")
    if fuse is not None:
        return _detect_pair_fused(args, config, roi, fuse)
    det, warnings = detect_files_checked(args.left, args.right, args.mapping, roi=roi, config=config,
                                         debug_dir=args.debug, allow_extrapolation=args.allow_extrapolation,
                                         overwrite=args.overwrite)
    _warn(warnings)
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
        if det.road_coef is not None:
            out["road_correction_px"] = {"at_top": _num(det.road_coef[0]),
                                         "per_row": _num(det.road_coef[1])}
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


def _by_text(names, by) -> str:
    """`` [front: v-disparity; right-front: both]`` for the flagged sub-regions ('' if none)."""
    flagged = [f"{n}: {b}" for n, b in zip(names, by, strict=True) if b is not None]
    return f" [{'; '.join(flagged)}]" if flagged else ""


def _detect_pair_fused(args: argparse.Namespace, config, roi, fuse: str) -> int:
    from focalnav.systems.stereo import SUBREGIONS
    from focalnav.systems.stereo.files import detect_files_fused
    from focalnav.systems.stereo.fused import flagged_by

    both, warnings = detect_files_fused(args.left, args.right, args.mapping, fuse, roi=roi, config=config,
                                        allow_extrapolation=args.allow_extrapolation)
    _warn(warnings)
    det, by = both.detection, flagged_by(both)
    if args.json:
        out = {"r": {n: _num(r) for n, r in zip(SUBREGIONS, det.r, strict=True)},
               "obstacle": {n: bool(o) for n, o in zip(SUBREGIONS, det.obstacle, strict=True)},
               "flagged_by": dict(zip(SUBREGIONS, by, strict=True)),
               "vdisp_fraction": {n: _num(v) for n, v in zip(SUBREGIONS, both.vdisp_fraction, strict=True)},
               "fuse": fuse, "threshold": config.threshold, "score": config.score,
               "thresholds": {n: float(t) for n, t in zip(SUBREGIONS, config.thresholds, strict=True)},
               "decision": det.decision,
               "time_ms": round(det.time_s * 1e3, 3)}
        if both.norm.road_coef is not None:
            out["road_correction_px"] = {"at_top": _num(both.norm.road_coef[0]),
                                         "per_row": _num(both.norm.road_coef[1])}
        print(json.dumps(out, indent=2))
        return 0
    parts = [f"{n} R={r:.4f}{f' obstacle ({b})' if b else ''}" for n, r, b in zip(SUBREGIONS, det.r, by, strict=True)]
    ts = config.thresholds
    tt = f"T = {ts[0]:g}" if len(set(ts.tolist())) == 1 else "T = " + "/".join(f"{t:g}" for t in ts)
    frac = "/".join(f"{v:.3f}" for v in both.vdisp_fraction)
    print(f"{'; '.join(parts)} ({config.score}, {tt}, OR {both.second} (--fuse {fuse}): obstacle fraction {frac});"
          f" decision {det.decision}")
    return 0


def _detect_sequence(args: argparse.Namespace, config, roi, fuse: str | None = None) -> int:
    from focalnav.core.output import check_targets, write_text_atomic
    from focalnav.systems.stereo import SUBREGIONS
    from focalnav.systems.stereo.files import detect_sequence, sequence_csv, sequence_plot

    if args.source is not None and (args.left_dir is not None or args.right_dir is not None):
        raise InputError("give either --source or --left-dir/--right-dir, not both")
    if args.source is None and (args.left_dir is None or args.right_dir is None):
        raise InputError("sequence mode needs both --left-dir and --right-dir")
    if args.left is not None or args.right is not None:
        raise InputError("give either LEFT RIGHT images or --left-dir/--right-dir, not both")
    if args.debug is not None:
        raise InputError("--debug is for one pair; sequence mode writes --csv and --plot")
    outs = [p for p in (args.csv, args.plot) if p is not None]
    if outs:
        check_targets(files=outs, overwrite=args.overwrite)

    def show(rec) -> None:
        if args.json:
            out = {"frame": rec.index, "left": rec.left, "right": rec.right,
                   "r": {n: _num(r) for n, r in zip(SUBREGIONS, rec.r, strict=True)},
                   "obstacle": {n: o for n, o in zip(SUBREGIONS, rec.obstacle, strict=True)}}
            if rec.by is not None:
                out["flagged_by"] = dict(zip(SUBREGIONS, rec.by, strict=True))
                out["vdisp_fraction"] = {n: _num(v) for n, v in zip(SUBREGIONS, rec.vdisp_fraction, strict=True)}
            out.update({"decision": rec.decision, "time_ms": round(rec.time_s * 1e3, 3)})
            print(json.dumps(out), flush=True)
        else:
            rs = " ".join(f"{r:.4f}{'*' if o else ''}" for r, o in zip(rec.r, rec.obstacle, strict=True))
            by = "" if rec.by is None else _by_text(SUBREGIONS, rec.by)
            print(f"{rec.index:5d} {rec.left}: {rs} {rec.decision} ({rec.time_s * 1e3:.2f} ms){by}", flush=True)

    records, warnings = detect_sequence(args.left_dir, args.right_dir, args.mapping, roi=roi, config=config,
                                        allow_extrapolation=args.allow_extrapolation, on_frame=show,
                                        source=args.source, fuse=fuse)
    _warn(warnings)
    if args.csv is not None:
        write_text_atomic(args.csv, sequence_csv(records))
    if args.plot is not None:
        sequence_plot(records, config.thresholds.tolist(), args.plot)
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from focalnav.core.output import check_targets, write_text_atomic
    from focalnav.systems.stereo import SUBREGIONS, parse_roi
    from focalnav.systems.stereo.files import calibrate_threshold_files

    config = _config(args)
    if args.out is not None:
        check_targets(files=[args.out], overwrite=args.overwrite)
    roi = parse_roi(args.roi) if args.roi is not None else None
    ts, scores = calibrate_threshold_files(args.images, args.mapping, roi=roi, config=config, margin=args.margin,
                                           allow_extrapolation=args.allow_extrapolation)
    text = f'score = "{config.score}"\nregion_thresholds = [{", ".join(f"{t:.6f}" for t in ts)}]\n'
    if args.out is not None:
        write_text_atomic(args.out, text)
    if args.json:
        print(json.dumps({"score": config.score, "margin": args.margin, "pairs": len(scores),
                          "thresholds": {n: round(t, 6) for n, t in zip(SUBREGIONS, ts, strict=True)},
                          "lowest": {n: _num(v) for n, v in zip(SUBREGIONS, scores.min(0), strict=True)},
                          "out": None if args.out is None else str(args.out)}, indent=2))
        return 0
    lows = ", ".join(f"{n} {v:.4f}" for n, v in zip(SUBREGIONS, scores.min(0), strict=True))
    print(f"{len(scores)} clear pair(s), {config.score}: lowest {lows}; less {args.margin:g}:")
    print(text, end="")
    if args.out is not None:
        print(f"(written to {args.out}; use it with --config)")
    return 0


def _cmd_map(args: argparse.Namespace) -> int:
    from focalnav.systems.stereo.files import map_points_file

    rows = map_points_file(args.mapping, args.points, args.out, overwrite=args.overwrite)
    print(f"{args.out}: {len(rows)} point(s) mapped left -> right")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``stereo fit|detect|calibrate-threshold|map`` to the top-level subparsers."""
    st = sub.add_parser("stereo", help="the NN stereo obstacle detector on your own stereo pairs")
    ssub = st.add_subparsers(dest="stereo_command", metavar="STEREO_COMMAND", required=True)
    fit = ssub.add_parser(
        "fit", help="learn the road's left -> right mapping (2-4-2 network) and save it as JSON",
        description="Learn the mapping from obstacle-free stereo pairs (corners in --roi matched by SSD, then"
                    " the plane check: matches off a RANSAC road homography rejected, corners re-matched"
                    " guided by it) or from matched points (CSV with columns u_left, v_left, u_right,"
                    " v_right); prints the fit and held-out RMS errors in pixels with a verdict.")
    fit.add_argument("images", nargs="*", type=Path, metavar="LEFT RIGHT",
                     help="stereo pairs, left then right (PNG, JPEG or .npy)")
    fit.add_argument("--points", type=Path, metavar="POINTS.csv", help="matched points instead of images")
    fit.add_argument("--roi", metavar="x0,y0,x1,y1", help="region of interest (pixels; x1, y1 exclusive)")
    fit.add_argument("--out", type=Path, required=True, metavar="mapping.json")
    fit.add_argument("--config", type=Path, metavar="FILE", help="StereoConfig settings (TOML or JSON)")
    fit.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the network's initial weights")
    fit.add_argument("--cv", action=argparse.BooleanOptionalAction, default=True,
                     help="cross-validate (leave-one-out, 10-fold above loo_max points) and give a verdict"
                          " (default on; --no-cv: faster)")
    fit.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    fit.add_argument("--json", action="store_true", help="print JSON")
    fit.set_defaults(handler=_cmd_fit)
    det = ssub.add_parser(
        "detect", help="scores per sub-region, obstacles (R < T) and the decision for a pair or a sequence",
        description="Remap the left image through the mapping, compare it with the right image in the"
                    " left-front, front and right-front thirds of the ROI and decide. With --left-dir and"
                    " --right-dir: every pair of the two folders (paired by file name), the remap table built"
                    " once, one line (or JSON record) per frame.")
    det.add_argument("left", type=Path, nargs="?", metavar="LEFT")
    det.add_argument("right", type=Path, nargs="?", metavar="RIGHT")
    det.add_argument("--left-dir", type=Path, metavar="L", help="sequence mode: folder of left images")
    det.add_argument("--right-dir", type=Path, metavar="R", help="sequence mode: folder of right images (same names)")
    det.add_argument("--source", metavar="SPEC",
                     help="sequence mode on a stereo recording: kitti:DIR[:NN], kitti-raw:DIR, euroc:DIR (docs/data.md)")
    det.add_argument("--csv", type=Path, metavar="OUT.csv", help="sequence mode: write the scores per frame")
    det.add_argument("--plot", type=Path, metavar="OUT.png", help="sequence mode: plot the scores over time")
    det.add_argument("--mapping", type=Path, required=True, metavar="mapping.json")
    det.add_argument("--roi", metavar="x0,y0,x1,y1", help="ROI (default: the one the mapping was fitted in)")
    det.add_argument("--threshold", type=float, metavar="T", help="threshold T for all sub-regions"
                     " (default 0.97 for match-norm; set it for other scores)")
    det.add_argument("--score", choices=SCORES, help=SCORE_HELP)
    # checked in the handler, not by choices=: an unknown value is then one `focalnav: error:` line
    det.add_argument("--fuse", default="none", metavar="{" + ",".join(FUSE) + "}", help=FUSE_HELP)
    det.add_argument("--config", type=Path, metavar="FILE", help="StereoConfig settings (TOML or JSON), e.g. the"
                     " thresholds calibrate-threshold writes")
    det.add_argument("--allow-extrapolation", action="store_true",
                     help="accept an ROI reaching outside the fitted region (warns with the fraction)")
    det.add_argument("--debug", type=Path, metavar="DIR", help="write the remapped and difference images here")
    det.add_argument("--overwrite", action="store_true", help="replace existing --csv / --plot files")
    det.add_argument("--json", action="store_true", help="print JSON (sequence mode: one record per line)")
    det.set_defaults(handler=_cmd_detect)
    cal = ssub.add_parser(
        "calibrate-threshold", help="T per sub-region from obstacle-free pairs (lowest score less a margin)",
        description="Score clear-road pairs with the mapping and print (or write, --out) the thresholds per"
                    " sub-region: each one's lowest score less --margin, as a config for detect --config.")
    cal.add_argument("images", nargs="+", type=Path, metavar="LEFT RIGHT", help="clear-road pairs, left then right")
    cal.add_argument("--mapping", type=Path, required=True, metavar="mapping.json")
    cal.add_argument("--roi", metavar="x0,y0,x1,y1", help="ROI (default: the mapping's)")
    cal.add_argument("--score", choices=SCORES, help="score to calibrate (default match-norm)")
    cal.add_argument("--margin", type=float, default=0.01, help="subtracted from the lowest score (default 0.01)")
    cal.add_argument("--config", type=Path, metavar="FILE", help="StereoConfig settings (TOML or JSON)")
    cal.add_argument("--allow-extrapolation", action="store_true", help="as for detect")
    cal.add_argument("--out", type=Path, metavar="T.toml", help="write the thresholds as a config file")
    cal.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    cal.add_argument("--json", action="store_true", help="print JSON")
    cal.set_defaults(handler=_cmd_calibrate)
    mp = ssub.add_parser(
        "map", help="map left points through a mapping (to check it against your own ground truth)",
        description="Read POINTS.csv (columns x_left,y_left, px) and write x_left,y_left,x_right,y_right.")
    mp.add_argument("points", type=Path, metavar="POINTS.csv")
    mp.add_argument("--mapping", type=Path, required=True, metavar="mapping.json")
    mp.add_argument("--out", type=Path, required=True, metavar="OUT.csv")
    mp.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    mp.set_defaults(handler=_cmd_map)


def run(argv: Sequence[str]) -> int:
    """``focalnav stereo ...`` on its own (``argv`` without the leading ``stereo``), with the
    same error handling as :func:`focalnav.cli.main.main`: one line on stderr, exit 2."""
    from focalnav.cli.parser import Parser

    parser = Parser(prog="focalnav")
    add_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["stereo", *argv])
    try:
        return int(args.handler(args))
    except (FocalnavError, OSError) as exc:
        message = " ".join(str(exc).split()) or type(exc).__name__
        print(f"focalnav: error: {message}", file=sys.stderr)
        return 2


__all__ = ["add_commands", "run"]
