"""``focalnav vofail``: the VO-failure CNN on a user's own images.

- ``focalnav vofail predict IMAGE...|SOURCE... --model MODEL.npz [--stride R[,C]] [--scale S]
  [--threshold T] [--grid] [--out DIR] [--json]``

Prints, per image, p(good) (predicted probability that VO tracking stays good) of a grid of
patches of the model's patch shape (:mod:`focalnav.systems.vofail.predict` documents the
grid); ``--grid`` also draws each image with its patches coloured red (poor) to green (good)
into ``<stem>-vofail.png`` in ``--out`` (default ``runs/vofail-predict-<UTC timestamp>``).
"""

from __future__ import annotations

import argparse
import json
import sys
from datetime import UTC, datetime
from pathlib import Path

from focalnav.core.errors import ConfigError, InputError


def _stride(text: str) -> tuple[int, int]:
    parts = text.split(",")
    try:
        values = [int(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected R or R,C (positive integers), got {text!r}") from None
    if len(values) not in (1, 2) or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected R or R,C (positive integers), got {text!r}")
    return (values[0], values[-1])


def _span(a: int, b: int) -> str:
    return f"{a}-{b - 1}"


def _table(path: str, pred, overlay: Path | None) -> str:
    h, w = pred.image_hw
    fh, fw = pred.footprint_hw
    sh, sw = pred.stride_hw
    n_good = int(pred.good.sum())
    size = f"{fh} x {fw} px" if (fh, fw) == tuple(pred.patch_hw) else \
        f"{fh} x {fw} px resized to {pred.patch_hw[0]} x {pred.patch_hw[1]}"
    lines = [f"{path}: {h} x {w} px, {len(pred)} patches of {size}, stride {sh} x {sw}:"
             f" {n_good} good, {len(pred) - n_good} poor (p_good >= {pred.threshold:g})"]
    nr, nc = pred.grid_hw
    boxes = pred.boxes.reshape(nr, nc, 4)
    cols = [_span(int(b[1]), int(b[3])) for b in boxes[0]]
    rows = [_span(int(b[0]), int(b[2])) for b in boxes[:, 0]]
    cw = max(7, *(len(c) for c in cols))
    rw = max(len("rows"), *(len(r) for r in rows))
    lines.append(f"  {'rows':>{rw}}  " + " ".join(f"{c:>{cw}}" for c in cols))
    grid = pred.p_grid()
    for i, r in enumerate(rows):
        lines.append(f"  {r:>{rw}}  " + " ".join(f"{grid[i, j]:>{cw}.3f}" for j in range(nc)))
    if overlay is not None:
        lines.append(f"  overlay: {overlay}")
    return "\n".join(lines)


def _record(path: str, pred, overlay: Path | None) -> dict:
    return {"image": str(path), "height_px": pred.image_hw[0], "width_px": pred.image_hw[1],
            "patch_hw": list(pred.patch_hw), "footprint_hw": list(pred.footprint_hw),
            "stride_hw": list(pred.stride_hw), "grid_hw": list(pred.grid_hw), "threshold": pred.threshold,
            "n_good": int(pred.good.sum()), "n_poor": int((~pred.good).sum()),
            "overlay": None if overlay is None else str(overlay), "warnings": list(pred.warnings),
            "patches": [{"row0": int(b[0]), "col0": int(b[1]), "row1": int(b[2]), "col1": int(b[3]),
                         "p_good": round(float(p), 6), "label": lab}
                        for b, p, lab in zip(pred.boxes, pred.p_good, pred.labels, strict=True)]}


def _cmd_predict(args: argparse.Namespace) -> int:
    from itertools import chain

    from focalnav.core.output import Outputs, check_targets
    from focalnav.io import is_recording, iter_image_inputs
    from focalnav.systems.vofail.predict import (
        PatchGrid,
        load_model,
        model_warnings,
        overlay_png,
        predict_patches,
    )

    try:
        grid = PatchGrid(*(args.stride or (0, 0)), scale=args.scale)
    except ConfigError as exc:
        raise InputError(f"--stride/--scale: {exc}") from None
    draw = args.grid or args.out is not None
    names: dict[str, str] = {}

    def overlay_name(stem: str, what: str) -> str:
        name = f"{stem}-vofail.png"
        if draw and name in names and names[name] != what:
            raise InputError(f"{names[name]} and {what} would both draw {name}; give images different names")
        names[name] = what
        return name

    for path in args.images:
        if not is_recording(path):  # recordings name their frames <recording>-<frame>, checked as read
            overlay_name(Path(path).stem, str(path))
    out = args.out
    if draw and out is None:
        out = Path("runs") / f"vofail-predict-{datetime.now(UTC):%Y%m%dT%H%M%SZ}"
    if draw:  # refused before the model is read and the images are run
        check_targets(folders=[out], overwrite=args.overwrite)
    # image files, folders or recordings (video:, bag:...:/camera, kitti:, euroc:, ...), one frame at a time
    frames = iter_image_inputs(args.images)
    first = next(frames, None)  # a bad first image is named before the model is
    if first is None:
        raise InputError("no image frames in the inputs")
    model = load_model(args.model)
    results = []  # (name, predictions, overlay); the images themselves are not kept
    with Outputs(folders=[out] if draw else [], overwrite=args.overwrite) as outputs:
        for frame in chain([first], frames):
            pred = predict_patches(frame.image, model, grid, threshold=args.threshold, what=frame.name)
            overlay = None
            if draw:
                overlay = outputs.write_bytes(out / overlay_name(frame.stem, frame.name),
                                              overlay_png(frame.image, pred))
            results.append((frame.name, pred, overlay))
    for warning in (*model_warnings(model), *(w for _, pred, _ in results for w in pred.warnings)):
        print(f"focalnav: warning: {warning}", file=sys.stderr)
    if args.json:
        print(json.dumps({"model": {"file": str(args.model), "patch_hw": list(model.patch_shape),
                                    **model.info.as_dict(), "warnings": list(model_warnings(model))},
                          "images": [_record(p, pred, ov) for p, pred, ov in results]},
                         indent=2))
        return 0
    print("\n".join(_table(p, pred, ov) for p, pred, ov in results))
    return 0


def _patch_hw(text: str) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HxW (e.g. 16x96), got {text!r}") from None
    return (h, w)


def _cmd_label(args: argparse.Namespace) -> int:
    from focalnav.core.output import check_targets
    from focalnav.systems.vofail.label import label_own_run, write_own_run_labels

    base = args.out.with_suffix("") if args.out.suffix.lower() == ".npz" else args.out
    check_targets([base.with_name(base.name + ".npz"), base.with_name(base.name + ".json")],
                  overwrite=args.overwrite)  # refused before any work
    settings = {"trajectory": str(args.trajectory), "reference": str(args.reference), "images": str(args.images),
                "format": args.format, "reference_format": args.reference_format or args.format,
                "max_dt_s": args.max_dt, "align": args.align, "restart_m": args.restart_m, "good_m": args.good_m,
                "window_m": args.window_m, "local_good_m": args.local_good_m, "lead_m": args.lead_m,
                "patch_hw": list(args.patch), "row_fraction": args.row}
    labels = label_own_run(args.trajectory, args.reference, args.images, fmt=args.format,
                           reference_fmt=args.reference_format, max_dt=args.max_dt, align=args.align,
                           restart_m=args.restart_m, good_m=args.good_m, window_m=args.window_m,
                           local_good_m=args.local_good_m, lead_m=args.lead_m, patch_hw=args.patch,
                           row_fraction=args.row)
    for warning in labels.warnings:
        print(f"focalnav: warning: {warning}", file=sys.stderr)
    npz, js = write_own_run_labels(labels, args.out, overwrite=args.overwrite, settings=settings)
    s = labels.summary()
    print(f"{len(labels)} patches, {labels.restarts} restarts; since-restart: {s['since_restart']['good']} good,"
          f" {s['since_restart']['poor']} poor; local: {s['local']['good']} good, {s['local']['poor']} poor"
          f" ({len(labels) - s['local']['n']} undefined)\n  wrote {npz}\n  wrote {js}")
    return 0


def _probability(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1), got {text!r}") from None
    if not 0 < v < 1:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1), got {text!r}")
    return v


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``vofail predict`` to the top-level subparsers."""
    vf = sub.add_parser("vofail", help="the VO-failure CNN: predicted tracking quality of your own images")
    vsub = vf.add_subparsers(dest="vofail_command", metavar="VOFAIL_COMMAND", required=True)
    pr = vsub.add_parser(
        "predict", help="p(good tracking) for a grid of patches of each image",
        description="Cut a grid of patches of the model's patch shape over each image (non-overlapping"
                    " tiles from the top-left, plus a row/column flush with the bottom/right edge where"
                    " the stride leaves a margin) and print the CNN's probability of good VO tracking"
                    " per patch. Needs PyTorch (pip install 'focalnav[torch]').")
    pr.add_argument("images", nargs="+", type=Path, metavar="IMAGE",
                    help="PNG, JPEG or .npy (grey or RGB), folders of them, or recordings read frame by frame:"
                         " video:clip.mp4, bag:run.bag:/camera, kitti:DIR:00, euroc:DIR, ... (docs/data.md);"
                         " a recording's frames are named <recording>-<frame>")
    pr.add_argument("--model", type=Path, required=True, metavar="MODEL.npz",
                    help="a VO-failure CNN saved by TrainedCNN.save (NPZ, no pickle)")
    pr.add_argument("--stride", type=_stride, metavar="R[,C]",
                    help="image px between patch tops (R) and lefts (C) (default: the patch footprint)")
    pr.add_argument("--scale", type=float, default=1.0, metavar="S",
                    help="model px per image px: a patch covers (h/S) x (w/S) image px, resized to the"
                         " model's shape (default 1; e.g. 320/W for a model trained on 320-px-wide images)")
    pr.add_argument("--threshold", type=_probability, default=0.5, metavar="T",
                    help="a patch is good when p_good >= T (default 0.5)")
    pr.add_argument("--grid", action="store_true",
                    help="also draw each image with its patches coloured by p_good: <stem>-vofail.png in --out")
    pr.add_argument("--out", type=Path, metavar="DIR",
                    help="folder for the --grid drawings (implies --grid;"
                         " default runs/vofail-predict-<UTC timestamp>)")
    pr.add_argument("--json", action="store_true",
                    help="print JSON: {model: what the model was trained on (label, image size, camera, training"
                         " courses, profile, data summary), images: [every patch's box, p_good and label, warnings]}")
    pr.set_defaults(handler=_cmd_predict)
    la = vsub.add_parser(
        "label", help="label patches of your own VO run (e.g. DSO) against a reference trajectory",
        description="Pair the images (file name = timestamp), the VO poses and the reference poses by"
                    " nearest stamp, label each image's patch by the VO error lead-m of driving later with"
                    " the paper's since-restart label and the local-window label, and write OUT.npz"
                    " (patches, labels, errors) and OUT.json (class balance, settings).")
    la.add_argument("--trajectory", type=Path, required=True, metavar="VO.txt", help="the VO's trajectory file")
    la.add_argument("--reference", type=Path, required=True, metavar="GT.txt", help="the reference trajectory")
    la.add_argument("--images", type=Path, required=True, metavar="DIR|SOURCE",
                    help="the camera images: a folder named by timestamp (TUM) or pose index (KITTI 000042.png),"
                         " or a recording whose own frame times are used (euroc:DIR, tum:DIR, kitti:DIR:00,"
                         " video:clip.mp4, bag:run.bag:/camera; docs/data.md), read frame by frame")
    la.add_argument("--out", type=Path, required=True, metavar="OUT", help="writes OUT.npz and OUT.json")
    la.add_argument("--format", choices=("tum", "kitti", "euroc"), default="tum", help="trajectory format")
    la.add_argument("--reference-format", choices=("tum", "kitti", "euroc"), help="default: --format")
    la.add_argument("--max-dt", type=float, default=0.02, metavar="S", help="stamp pairing tolerance (s)")
    la.add_argument("--align", choices=("sim3", "none"), default="sim3",
                    help="fit the whole VO run to the reference first (sim3: monocular VO has no scale)")
    la.add_argument("--restart-m", type=float, default=5.0, help="VO restarted beyond this error (m; paper 5)")
    la.add_argument("--good-m", type=float, default=1.0, help="since-restart label: good below this (m; paper 1)")
    la.add_argument("--window-m", type=float, default=5.0, help="local label: error over this much driving (m)")
    la.add_argument("--local-good-m", type=float, default=0.5, help="local label: good below this (m)")
    la.add_argument("--lead-m", type=float, default=5.0,
                    help="a patch is labelled by the frame this much driving later (m)")
    la.add_argument("--patch", type=_patch_hw, default=(16, 96), metavar="HxW", help="patch size (px)")
    la.add_argument("--row", type=float, default=0.75, metavar="F",
                    help="patch centre at this fraction of the image height (default 0.75)")
    la.set_defaults(handler=_cmd_label)


__all__ = ["add_commands"]
