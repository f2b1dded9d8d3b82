"""Record a scenario into an episode file: the input of ``focalnav export``.

:func:`record_episode` is what ``focalnav world record SCENARIO --out EPISODE.npz`` runs: it
drives the scenario's scripted route (:func:`~focalnav.world.drive.drive_scenario`: the
scenario's vehicle, every mounted sensor with its noise, and optionally every camera rendered
at its rate) and writes the :class:`~focalnav.world.episode.Episode` as NPZ
(:func:`~focalnav.world.episode.save_episode`'s layout), atomically and never over an existing
file unless ``overwrite``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.output import check_targets
from focalnav.world.drive import drive_scenario
from focalnav.world.episode import save_episode
from focalnav.world.scenarios import Scenario, get_scenario

#: Longest recording accepted (s): the longest scenario runs 300 s; beyond that a typo (3000)
#: would silently start a long render.
MAX_RECORD_S = 600.0
#: Largest frame payload accepted (bytes, float32 frames held in memory before writing): the
#: downward camera renders 200 frames/s of 256 x 256, 50 MB per simulated second.
MAX_FRAME_BYTES = 2 * 1024**3


@dataclass(frozen=True)
class RecordResult:
    """What :func:`record_episode` wrote.

    ``path`` the episode file; ``steps`` loop steps recorded; ``duration_s`` simulated time
    covered (s, shorter than asked when a collision ended the run); ``cameras`` camera views
    with frames and ``n_frames`` frames per view; ``sensors`` sensor names with readings.
    """

    path: Path
    scenario: str
    seed: int
    steps: int
    duration_s: float
    cameras: tuple[str, ...]
    n_frames: int
    sensors: tuple[str, ...]
    collided: bool


def _duration(value: float | None, default: float) -> float:
    if value is None:
        return default
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"duration must be a number of seconds, got {value!r}")
    value = float(value)
    if not (math.isfinite(value) and 0 < value <= MAX_RECORD_S):
        raise InputError(f"duration must be in (0, {MAX_RECORD_S:g}] s, got {value}")
    return value


def frame_payload_bytes(scenario: Scenario, duration_s: float) -> int:
    """Bytes of float32 frames :func:`record_episode` holds for ``duration_s`` of
    ``scenario`` (every view of every camera at the rate :func:`drive_scenario` renders)."""
    if not scenario.cameras:
        return 0
    frame_every = max(1, round(scenario.rate_hz / min(m.rate_hz for m in scenario.cameras)))
    n_frames = round(duration_s * scenario.rate_hz) // frame_every + 1
    per_instant = sum(m.width * m.height * 4 * (2 if m.baseline_m else 1) for m in scenario.cameras)
    return n_frames * per_instant


def record_episode(scenario_id: str, path: str | Path, *, seed: int = 0,
                   duration_s: float | None = None, frames: bool = True,
                   overwrite: bool = False) -> RecordResult:
    """Drive ``scenario_id``'s route and write the episode to ``path`` (NPZ).

    Parameters
    ----------
    scenario_id : a scenario id (``focalnav world scenarios``)
    path : the episode file to write; it must end in ``.npz``
    seed : int, the scene layout's and all noise's seed
    duration_s : float, optional
        Simulated seconds, (0, :data:`MAX_RECORD_S`]; default the scenario's duration.
    frames : bool
        Render every camera at its rate into ``episode.frames`` (float32 (F, H, W) linear
        irradiance per view); False records poses, sensors and truth only (much faster).
    overwrite : bool, replace an existing file

    Returns
    -------
    RecordResult
    """
    path = Path(path)
    if path.suffix != ".npz":
        raise InputError(f"episode file must end in .npz, got {path}")
    scenario = get_scenario(scenario_id)
    duration = _duration(duration_s, scenario.duration_s)
    if frames:
        frame_bytes = frame_payload_bytes(scenario, duration)
        if frame_bytes > MAX_FRAME_BYTES:
            raise InputError(
                f"{scenario.id}: {duration:g} s of frames would take {frame_bytes / 1024**3:.1f} GiB "
                f"(limit {MAX_FRAME_BYTES / 1024**3:.0f} GiB); record a shorter --duration or --no-frames")
    check_targets([path], overwrite=overwrite)  # refuse before minutes of simulation
    episode = drive_scenario(scenario, seed=seed, duration_s=duration, frames=frames)
    save_episode(path, episode, compress=True)  # atomic: temporary sibling, then rename
    sensors = sorted({key.split(".", 1)[0] for key in episode.readings})
    return RecordResult(path, scenario.id, int(seed), len(episode),
                        float(episode.timestamps[-1] - episode.timestamps[0]),
                        tuple(episode.frames), len(episode.frame_timestamps), tuple(sensors),
                        bool(episode.metadata.get("collided", False)))


__all__ = ["MAX_FRAME_BYTES", "MAX_RECORD_S", "RecordResult", "frame_payload_bytes", "record_episode"]
