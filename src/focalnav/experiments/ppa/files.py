"""Run a PPA kernel on a user's own image files (the library behind ``focalnav ppa run``).

The kernels live in :mod:`focalnav.ppa.kernels`; this module only reads files, pairs frames,
calls :func:`~focalnav.ppa.kernels.run_kernel` and writes one ``.npz`` per input plus a
``summary.json``.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from focalnav import __version__
from focalnav.core.errors import FocalnavError, InputError
from focalnav.core.output import Outputs, check_targets

SUMMARY_NAME = "summary.json"
_PARAM_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.-]*$")


def _kernels() -> ModuleType:
    """The kernel module, imported when first needed (so that listing experiments stays cheap)."""
    return importlib.import_module("focalnav.ppa.kernels")


def kernel_specs() -> tuple[Any, ...]:
    """Every available kernel's spec (``.name``, ``.summary``, ``.n_frames``, ``.parameters()``)."""
    return tuple(_kernels().list_kernels())


def kernel_spec(name: str) -> Any:
    """The spec of kernel ``name``.

    Raises
    ------
    FocalnavError
        Unknown kernel; the message lists the known ones.
    """
    specs = kernel_specs()
    for spec in specs:
        if spec.name == name:
            return spec
    known = ", ".join(s.name for s in specs) or "(none)"
    raise FocalnavError(f"unknown kernel {name!r} (known: {known})")


def parse_params(items: Sequence[str] | None) -> dict[str, str]:
    """Parse ``NAME=VALUE`` strings (from ``--param``) into a dict of strings.

    The kernel converts and checks the values; here only the syntax is checked.

    Raises
    ------
    InputError
        An item without ``=``, with an empty or invalid name, or a name given twice.
    """
    out: dict[str, str] = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not _PARAM_NAME.match(name):
            raise InputError(f"malformed --param {item!r}: expected NAME=VALUE")
        if name in out:
            raise InputError(f"--param {name} is given more than once")
        out[name] = value.strip()
    return out


def _jsonable(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _jsonable(dataclasses.asdict(value))
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float) and not np.isfinite(value):
        return str(value)
    return value


def run_kernel_on_files(kernel: str, paths: Sequence[str | os.PathLike[str]],
                        out_dir: str | os.PathLike[str], *, noise_level: int = 0, seed: int = 0,
                        params: Mapping[str, str | float | int] | None = None,
                        overwrite: bool = False) -> list[Path]:
    """Run a PPA kernel on image files and write its outputs.

    Every image is read with :func:`~focalnav.core.imageio.load_image` before anything is
    written. A 1-frame kernel treats each image as one input and writes ``<stem>.npz``; a
    2-frame kernel takes consecutive pairs (1-2, 2-3, ...) and writes ``<stem of the second>.npz``.
    Each ``.npz`` holds every named output of the kernel (loadable with
    ``allow_pickle=False``). ``summary.json`` records the kernel, params, noise level, seed,
    the kernel's config and, per input, the instruction counts and estimated chip time (s).

    Parameters
    ----------
    kernel : str
        Kernel name (see ``focalnav ppa kernels``).
    paths : sequence of path-like
        PNG, JPEG or NPY images, in order.
    out_dir : path-like
        Output folder, created if missing; one that holds files is refused unless
        ``overwrite`` (:mod:`focalnav.core.output`). Nothing is written unless every input
        ran: all outputs are staged and put in place together.
    noise_level : int
        PPA error level (0 = none ... 3).
    seed : int
        Seed of the error model, used for every input, so an image gives the same output
        whether it is run alone or in a batch.
    params : mapping, optional
        Kernel parameters by name (strings are converted by the kernel).

    Returns
    -------
    list of Path
        The files written: the ``.npz`` files in input order, then ``summary.json``.

    Raises
    ------
    FocalnavError
        Unknown kernel or parameter, too few images, a missing/corrupt image, an output file
        that already exists, or an error the kernel raises.
    """
    spec = kernel_spec(kernel)
    n_frames = int(spec.n_frames)
    from focalnav.io import load_image_inputs

    frames = load_image_inputs(paths)  # files, folders or recordings (video:, bag:, kitti:, ...)
    files = [Path(f.name) for f in frames]
    if len(files) < n_frames:
        raise InputError(f"kernel {kernel} needs {'at least ' if n_frames > 1 else ''}"
                         f"{n_frames} image{'s' if n_frames > 1 else ''}, got {len(files)}")
    images = [f.image for f in frames]  # all inputs read before anything is written
    if n_frames == 1:
        groups = [(i,) for i in range(len(files))]
    elif n_frames == 2:
        groups = [(i - 1, i) for i in range(1, len(files))]
    else:  # pragma: no cover - no kernel takes more than two frames yet
        groups = [tuple(range(i, i + n_frames)) for i in range(len(files) - n_frames + 1)]
    out = Path(out_dir)
    names = [frames[g[-1]].stem + ".npz" for g in groups]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"two inputs would both write {dup[0]}; rename one of the images")
    targets = [out / n for n in names] + [out / SUMMARY_NAME]
    params = dict(params or {})
    run_kernel = _kernels().run_kernel
    written: list[Path] = []
    entries: list[dict[str, Any]] = []
    config: Any = None
    results = []
    # every input runs before anything is written (a kernel error on the last one used to
    # leave the first ones' .npz behind)
    check_targets(folders=[out], overwrite=overwrite)  # refuse before minutes of simulation
    for group in groups:
        try:
            results.append(run_kernel(kernel, [images[k] for k in group], params=params,
                                      noise_level=noise_level, seed=seed))
        except FocalnavError as exc:
            if len(groups) == 1:
                raise
            # name the input(s), as a bad image file would be named
            raise type(exc)(f"{', '.join(str(files[k]) for k in group)}: {exc}") from None
    for result, group, target in zip(results, groups, targets, strict=False):
        arrays = {str(k): np.asarray(v) for k, v in result.outputs.items()}
        if config is None:
            config = _jsonable(result.config)
        entries.append({
            "inputs": [str(files[k]) for k in group],
            "output": target.name,
            "outputs": {k: {"shape": list(a.shape), "dtype": str(a.dtype)}
                        for k, a in arrays.items()},
            "counts": {str(k): int(v) for k, v in result.counts.to_dict().items()},
            "chip_time_s": float(result.chip_time_s),
        })
    summary = {
        "focalnav_version": __version__,
        "kernel": kernel,
        "n_frames": n_frames,
        "params": params,
        "noise_level": noise_level,
        "seed": seed,
        "config": config,
        "inputs": entries,
    }
    with Outputs(folders=[out], overwrite=overwrite) as outputs:
        for result, target in zip(results, targets, strict=False):
            written.append(outputs.write_npz(
                target, {str(k): np.asarray(v) for k, v in result.outputs.items()}))
        written.append(outputs.write_json(targets[-1], summary))
    return written
