"""``focalnav ppa run-kernel`` and ``focalnav ppa export``: SCAMP-5d SDK kernel code in and out.

- ``focalnav ppa run-kernel KERNEL.txt IMAGE... [--noise LEVEL] [--seed N] [--out DIR]``: run an
  SDK kernel-language file on each image (:func:`focalnav.ppa.sdk.interpreter.run_kernel_files`);
- ``focalnav ppa export KERNEL IMAGE... [--param NAME=VALUE] [--format auto|text|cpp] --out FILE``:
  the instruction stream a registered focalnav kernel issues on the images, as SDK
  kernel-language text, or as SDK host code (C++) where the kernel reads values back to the host
  (:func:`focalnav.ppa.sdk.export.export_recording`).
"""

from __future__ import annotations

import argparse
from datetime import UTC, datetime
from pathlib import Path


def _cmd_run_kernel(args: argparse.Namespace) -> int:
    from focalnav.ppa.sdk.interpreter import run_kernel_files

    out = args.out or Path("runs") / f"ppa-sdk-{args.kernel.stem}-{datetime.now(UTC):%Y%m%dT%H%M%SZ}"
    for path in run_kernel_files(args.kernel, args.images, out, noise_level=args.noise,
                                 seed=args.seed, overwrite=args.overwrite):
        print(path)
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from focalnav.core.imageio import load_image
    from focalnav.core.output import check_targets, write_text_atomic
    from focalnav.experiments.ppa.files import parse_params
    from focalnav.ppa.sdk.export import export_recording, record_kernel

    check_targets(files=[args.out], overwrite=args.overwrite)
    frames = [load_image(p) for p in args.images]
    rec = record_kernel(args.kernel, frames, params=parse_params(args.param))
    print(write_text_atomic(args.out, export_recording(rec, args.format).text))
    return 0


def add_sdk_commands(ppa_sub: argparse._SubParsersAction) -> None:
    """Add ``run-kernel`` and ``export`` to the ``ppa`` subparsers."""
    run = ppa_sub.add_parser(
        "run-kernel", help="run a SCAMP-5d SDK kernel (kernel-language text) on images",
        description="Run an SDK kernel file on each image; writes <stem>.npz (every register the"
                    " program wrote: int16 analog read-outs, bool digital) and summary.json"
                    " (instruction counts, chip time).")
    run.add_argument("kernel", type=Path, metavar="KERNEL.txt")
    run.add_argument("images", nargs="+", type=Path, metavar="IMAGE")
    run.add_argument("--noise", type=int, choices=(0, 1, 2, 3), default=0, help="error level (default 0)")
    run.add_argument("--seed", type=int, default=0, help="seed of the chip's random draws")
    run.add_argument("--out", type=Path, metavar="DIR", help="output folder (default: runs/ppa-sdk-<name>-<UTC>)")
    run.add_argument("--overwrite", action="store_true", help="replace existing output files")
    run.set_defaults(handler=_cmd_run_kernel)
    exp = ppa_sub.add_parser(
        "export", help="write a focalnav kernel's instruction stream as SDK kernel code",
        description="Run a registered kernel (see 'focalnav ppa kernels') on the images"
                    " instruction by instruction and write what it issued as SDK kernel-language text"
                    " or SDK host code (C++).")
    exp.add_argument("kernel", metavar="KERNEL")
    exp.add_argument("images", nargs="+", type=Path, metavar="IMAGE")
    exp.add_argument("--param", action="append", metavar="NAME=VALUE", help="kernel parameter (repeatable)")
    exp.add_argument("--format", choices=("auto", "text", "cpp"), default="auto",
                     help="text: kernel language; cpp: SDK host code with scamp5_kernel_begin/end and"
                          " host loops; auto (default): cpp when the kernel reads values back to the host")
    exp.add_argument("--out", type=Path, required=True, metavar="FILE")
    exp.add_argument("--overwrite", action="store_true", help="replace an existing FILE")
    exp.set_defaults(handler=_cmd_export)


__all__ = ["add_sdk_commands"]
