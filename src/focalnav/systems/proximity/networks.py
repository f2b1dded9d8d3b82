"""Proximity system: a set of three trained networks in one file, and distance estimates on a
user's own frames (``focalnav proximity estimate``).

File format (JSON, no pickle; ``format`` ``focalnav-proximity-networks``, ``version`` 1)::

    {"format": ..., "version": 1,
     "setup": "v1",              # the chip set-up of the features (FEATURE_SETUPS)
     "error": 0,                 # the analog error level the networks were trained with
     "produced_by": "...",       # the command that reproduces the file
     "networks": [left, centre, right],   # each a save_trained_net document
     "sha256": "..."}            # of the canonical JSON of the fields above

A file whose checksum does not match its contents (edited, truncated, corrupt) is refused.

The package ships one set, :func:`default_network_set_path` (``focalnav/data/proximity/
networks-v2.json``): the networks of ``proximity-approach-v2``'s full profile (chip set-up
v2, error level 0); its ``produced_by`` names the command that reproduces it
(:func:`focalnav.experiments.proximity.approach.export_networks`).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.output import Outputs, check_targets
from focalnav.systems.proximity.features import extract_features, feature_setup, mask_features
from focalnav.systems.proximity.train import (
    TrainedProximityNet,
    trained_net_from_dict,
    trained_net_to_dict,
)

NETWORKS_FORMAT = "focalnav-proximity-networks"
#: Largest network-set file read (bytes): three N = 16 networks take ~100 kB.
MAX_FILE_BYTES = 8 * 1024 * 1024


@dataclass(frozen=True, eq=False)
class NetworkSet:
    """Three networks (left, centre, right) and how their features are made."""

    networks: tuple[TrainedProximityNet, TrainedProximityNet, TrainedProximityNet]
    setup: str
    error: int
    produced_by: str
    sha256: str


def _body(nets: Sequence[TrainedProximityNet], setup: str, error: int, produced_by: str) -> dict:
    return {"format": NETWORKS_FORMAT, "version": 1, "setup": setup, "error": int(error),
            "produced_by": produced_by, "networks": [trained_net_to_dict(m) for m in nets]}


def _digest(body: dict) -> str:
    return hashlib.sha256(json.dumps(body, sort_keys=True, allow_nan=True).encode()).hexdigest()


def save_network_set(networks: Sequence[TrainedProximityNet], path: str | Path, *, setup: str = "v1",
                     error: int = 0, produced_by: str = "", overwrite: bool = False) -> Path:
    """Write the three networks (sides left, centre, right) as one checksummed JSON file,
    atomically; an existing file is refused unless ``overwrite``."""
    nets = tuple(networks)
    if [m.side for m in nets] != ["left", "centre", "right"]:
        raise InputError("a network set needs three networks with sides left, centre, right")
    feature_setup(setup)
    body = _body(nets, setup, error, produced_by)
    path = Path(path)
    check_targets([path], overwrite=overwrite)
    with Outputs(files=[path], overwrite=overwrite) as outputs:
        outputs.write_text(path, json.dumps({**body, "sha256": _digest(body)}))
    return path


def load_network_set(path: str | Path) -> NetworkSet:
    """Read a file of :func:`save_network_set`; a missing, oversized, corrupt, foreign or
    altered (checksum) file raises InputError naming it."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"network file not found: {path}")
    if path.stat().st_size > MAX_FILE_BYTES:
        raise InputError(f"{path}: {path.stat().st_size} bytes, larger than a network file can be ({MAX_FILE_BYTES})")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: cannot read network file ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != NETWORKS_FORMAT or doc.get("version") != 1:
        raise InputError(f"{path}: not a {NETWORKS_FORMAT} file (version 1)")
    body = {k: v for k, v in doc.items() if k != "sha256"}
    if doc.get("sha256") != _digest(body):
        raise InputError(f"{path}: checksum mismatch (the file was altered or is corrupt)")
    nets = doc.get("networks")
    if not isinstance(nets, list) or len(nets) != 3:
        raise InputError(f"{path}: expected 3 networks, got {type(nets).__name__}")
    models = tuple(trained_net_from_dict(d, source=f"{path} network {i}") for i, d in enumerate(nets))
    if [m.side for m in models] != ["left", "centre", "right"]:
        raise InputError(f"{path}: networks must be left, centre, right, got {[m.side for m in models]}")
    setup = str(doc.get("setup"))
    feature_setup(setup)
    return NetworkSet(models, setup, int(doc.get("error", 0)), str(doc.get("produced_by", "")), str(doc["sha256"]))


#: File name of the shipped network set under ``focalnav/data/proximity``.
DEFAULT_NETWORKS = "networks-v2.json"


def default_network_set_path() -> Path:
    """Path of the network set shipped with the package (it may be missing in a source tree
    where it was never produced: :func:`load_network_set` then says so)."""
    return Path(__file__).resolve().parents[2] / "data" / "proximity" / DEFAULT_NETWORKS


@dataclass(frozen=True)
class Estimates:
    """Distance estimates of a frame sequence.

    Attributes
    ----------
    files : tuple of str, the frames in the order processed
    distances : ndarray (T, 3) float64, m, left / centre / right networks (each estimates its
        IR sensor's reading 3 steps ahead; the first frame has no previous one)
    """

    files: tuple[str, ...]
    distances: np.ndarray


def estimate_from_files(paths: Sequence[str | Path], model: str | Path | NetworkSet, *, seed: int = 0) -> Estimates:
    """Run the network set on an ordered image sequence (files, or a folder of PNG/JPEG/NPY in
    name order; grey 0..255 taken as irradiance / 255), with the set-up's chip and error level."""
    from focalnav.io import load_image_inputs

    nets = model if isinstance(model, NetworkSet) else load_network_set(model)
    if not paths:
        raise InputError("no frames given")
    # files, folders (name order) or recordings (video:, bag:, kitti:, ...; docs/data.md)
    inputs = load_image_inputs(paths)
    frames = [f.image / np.float32(255.0) for f in inputs]
    seq = extract_features(frames, config=feature_setup(nets.setup), error=nets.error, seed=seed)
    x = np.asarray(seq.vectors, np.float64)[None]
    out = np.column_stack([m.net.forward(mask_features(x, m.mask))[0, :, 0] for m in nets.networks])
    return Estimates(tuple(f.name for f in inputs), out)


__all__ = ["DEFAULT_NETWORKS", "MAX_FILE_BYTES", "NETWORKS_FORMAT", "Estimates", "NetworkSet",
           "default_network_set_path", "estimate_from_files", "load_network_set", "save_network_set"]
