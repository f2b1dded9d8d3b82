"""Features of a user's own image files (``focalnav proximity features``): the on-sensor
pipeline (:mod:`focalnav.systems.proximity.features`) or its conventional version
(:mod:`focalnav.systems.proximity.baseline`) over an ordered image sequence, saved as NPY.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.output import Outputs, check_targets
from focalnav.systems.proximity.baseline import baseline_features
from focalnav.systems.proximity.features import ProximityFeatureConfig, extract_features


def features_from_files(paths: Sequence[str | Path], out: str | Path, *, error: int = 0,
                        seed: int = 0, baseline: bool = False,
                        config: ProximityFeatureConfig | None = None,
                        overwrite: bool = False) -> Path:
    """Features of an ordered image sequence (files, or one folder of PNG/JPEG/NPY files in
    name order) into ``out`` (.npy, (T, 40) float32) and ``<out stem>.egomotion.npy`` (T, 2).
    Grey values 0..255 are taken as irradiance / 255. Both outputs are checked before any
    frame is read and written together atomically; an existing one (or a link) is refused
    unless ``overwrite`` (:mod:`focalnav.core.output`)."""
    out = Path(out)
    if out.suffix != ".npy":
        raise InputError(f"--out must end in .npy, got {out}")
    ego_out = out.with_name(out.stem + ".egomotion.npy")
    check_targets([out, ego_out], overwrite=overwrite)
    from focalnav.io import load_image_inputs

    # files, folders (name order) or recordings (video:, bag:, kitti:, ...; docs/data.md)
    frames = [f.image / np.float32(255.0) for f in load_image_inputs(paths)]
    if len(frames) < 2:
        raise InputError(f"need at least 2 frames, got {len(frames)}")
    shapes = {f.shape for f in frames}
    if len(shapes) != 1:
        raise InputError(f"frames differ in size: {sorted(shapes)}")
    if baseline:
        vectors, ego = baseline_features(frames, config=config)
    else:
        seq = extract_features(frames, config=config, error=error, seed=seed)
        vectors, ego = seq.vectors, seq.egomotion
    with Outputs(files=[out, ego_out], overwrite=overwrite) as outputs:
        outputs.write_npy(out, vectors.astype(np.float32))
        outputs.write_npy(ego_out, np.asarray(ego, np.int64))
    return out

__all__ = ["features_from_files"]
