"""Proximity system: a set of three trained networks in one file, and distance estimates on a
user's own frames (``focalnav proximity estimate``).

File format (JSON, no pickle; ``format`` ``focalnav-proximity-networks``, ``version`` 1)::

    {"format": ..., "version": 1,
     "setup": "v1",              # the chip set-up of the features (FEATURE_SETUPS)
     "error": 0,                 # the analog error level the networks were trained with
     "produced_by": "...",       # the command that reproduces the file
     "networks": [left, centre, right],   # each a save_trained_net document
     "sha256": "..."}            # of the canonical JSON of the fields above

Version 2 (issue 24) holds, per side, the members of an
:class:`~focalnav.systems.proximity.ensemble.EnsembleNet` (the estimate is their mean)::

    {"format": ..., "version": 2, "setup": ..., "error": ..., "produced_by": ...,
     "sides": [{"side": "left", "members": [{"mirrored": false, "network": {...}}, ...]}, ...],
     "sha256": "..."}

A file whose checksum does not match its contents (edited, truncated, corrupt) is refused.

The package ships two sets. The default, :func:`default_network_set_path` (``focalnav/data/
proximity/networks-v3.json``, version 2): ``proximity-approach-v3``'s full-profile networks,
per sensor the mean of the N = 12 networks of two initialisations and their mirror twins
(better than v2 on the held-out approaches; docs/proximity.md), made by
:func:`focalnav.experiments.proximity.approach.export_networks_v3`. ``networks-v2.json``
(version 1): one network per sensor, ``proximity-approach-v2``'s
(:func:`~focalnav.experiments.proximity.approach.export_networks`). Both: chip set-up v2,
error level 0; ``produced_by`` names the command that reproduces the file.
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
    """Three networks (left, centre, right; each a TrainedProximityNet, or an EnsembleNet in
    a version-2 file) and how their features are made."""

    networks: tuple
    setup: str
    error: int
    produced_by: str
    sha256: str


def _body(nets: Sequence, setup: str, error: int, produced_by: str) -> dict:
    from focalnav.systems.proximity.ensemble import EnsembleNet

    head = {"format": NETWORKS_FORMAT, "setup": setup, "error": int(error), "produced_by": produced_by}
    if not any(isinstance(m, EnsembleNet) for m in nets):
        # key order as when networks-v2.json was written, so export_networks rebuilds it byte for byte
        return {"format": NETWORKS_FORMAT, "version": 1, **head, "networks": [trained_net_to_dict(m) for m in nets]}
    sides = []
    for m in nets:
        members = m.members if isinstance(m, EnsembleNet) else ((m, False),)
        sides.append({"side": m.side, "members": [{"mirrored": bool(mir), "network": trained_net_to_dict(n)}
                                                   for n, mir in members]})
    return {**head, "version": 2, "sides": sides}


def _ensembles_from(doc: dict, path: Path) -> tuple:
    from focalnav.systems.proximity.ensemble import EnsembleNet, _MeanNet

    sides = doc.get("sides")
    if not isinstance(sides, list) or len(sides) != 3:
        raise InputError(f"{path}: expected 3 sides, got {type(sides).__name__}")
    out = []
    for i, sd in enumerate(sides):
        members = sd.get("members") if isinstance(sd, dict) else None
        if not isinstance(members, list) or not members:
            raise InputError(f"{path}: side {i} has no members")
        try:
            ms = tuple((trained_net_from_dict(m["network"], source=f"{path} side {i} member {j}"), m["mirrored"])
                       for j, m in enumerate(members))
        except (KeyError, TypeError):
            raise InputError(f"{path}: side {i}: members need 'network' and 'mirrored'") from None
        if not all(isinstance(mir, bool) for _, mir in ms):  # bool("false") would be True
            raise InputError(f"{path}: side {i}: 'mirrored' must be true or false")
        out.append(EnsembleNet(str(sd.get("side")), _MeanNet(ms)))
    return tuple(out)


def _digest(body: dict) -> str:
    return hashlib.sha256(json.dumps(body, sort_keys=True, allow_nan=True).encode()).hexdigest()


def save_network_set(networks: Sequence[TrainedProximityNet], path: str | Path, *, setup: str = "v1",
                     error: int = 0, produced_by: str = "", overwrite: bool = False) -> Path:
    """Write the three networks (sides left, centre, right; TrainedProximityNet, or
    EnsembleNet for a version-2 file) as one checksummed JSON file, atomically; an existing
    file is refused unless ``overwrite``."""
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
    from focalnav.systems.proximity.ensemble import EnsembleNet

    if (not isinstance(doc, dict) or doc.get("format") != NETWORKS_FORMAT or isinstance(doc.get("version"), bool)
            or doc.get("version") not in (1, 2)):
        raise InputError(f"{path}: not a {NETWORKS_FORMAT} file (version 1 or 2)")
    body = {k: v for k, v in doc.items() if k != "sha256"}
    if doc.get("sha256") != _digest(body):
        raise InputError(f"{path}: checksum mismatch (the file was altered or is corrupt)")
    if doc["version"] == 2:
        models = _ensembles_from(doc, path)
    else:
        nets = doc.get("networks")
        if not isinstance(nets, list) or len(nets) != 3:
            raise InputError(f"{path}: expected 3 networks, got {type(nets).__name__}")
        models = tuple(trained_net_from_dict(d, source=f"{path} network {i}") for i, d in enumerate(nets))
    if [m.side for m in models] != ["left", "centre", "right"]:
        raise InputError(f"{path}: networks must be left, centre, right, got {[m.side for m in models]}")
    for m in models:  # each network's input size must match its mask (else it fails only when run)
        for n, _ in (m.members if isinstance(m, EnsembleNet) else ((m, False),)):
            if n.net.n_in != 10 * n.mask.count("1"):
                raise InputError(f"{path}: a {n.side} network with mask {n.mask!r} takes {n.net.n_in} inputs, "
                                 f"not {10 * n.mask.count('1')}")
    setup = str(doc.get("setup"))
    try:
        feature_setup(setup)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    error = doc.get("error", 0)
    if isinstance(error, bool) or not isinstance(error, int) or not 0 <= error <= 3:
        raise InputError(f"{path}: error level must be an integer 0-3, got {error!r}")
    return NetworkSet(models, setup, error, str(doc.get("produced_by", "")), str(doc["sha256"]))


#: File name of the shipped network set under ``focalnav/data/proximity``.
DEFAULT_NETWORKS = "networks-v3.json"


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
