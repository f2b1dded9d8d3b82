"""TUM, KITTI and EuRoC trajectory files of an episode's true poses (via
:mod:`focalnav.core.trajectory`, which reads them back: :func:`~focalnav.core.trajectory.read_trajectory`)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from focalnav.core.errors import InputError
from focalnav.core.output import Outputs, check_targets
from focalnav.core.trajectory import FORMATS, Trajectory, trajectory_text
from focalnav.world.episode import Episode

#: Profiles of an episode's MCAP export: Foxglove's JSON schemas, or ROS 2 messages in CDR.
MCAP_PROFILES = ("foxglove", "ros2")


def episode_trajectory(episode: Episode) -> Trajectory:
    """The episode's true body2world poses as a :class:`~focalnav.core.trajectory.Trajectory`.

    Parameters
    ----------
    episode : Episode
        ``timestamps`` (N,) s, ``positions_xyz`` (N, 3) m in the world frame, ``quat_wxyz``
        (N, 4) body2world.

    Returns
    -------
    Trajectory
        The same arrays (quaternions normalised by ``Trajectory``).

    Raises
    ------
    InputError
        Not an episode, no steps, or timestamps not strictly increasing.
    """
    if not isinstance(episode, Episode):
        raise InputError(f"need an Episode, got {type(episode).__name__}")
    if len(episode) == 0:
        raise InputError("the episode has no steps, so no trajectory")
    return Trajectory(episode.timestamps, episode.positions_xyz, episode.quat_wxyz)


def write_episode_trajectory(episode: Episode, path: str | Path, fmt: str = "tum", *,
                             overwrite: bool = False) -> Path:
    """Write the episode's true trajectory to ``path`` in ``fmt`` (``tum``, ``kitti``,
    ``euroc``: see :mod:`focalnav.core.trajectory`; KITTI has no timestamps) atomically; an
    existing ``path`` is refused unless ``overwrite``. Returns ``path``."""
    return write_episode_trajectories(episode, {fmt: path}, overwrite=overwrite)[0]


def write_episode_trajectories(episode: Episode, outputs: Mapping[str, str | Path], *,
                               overwrite: bool = False, mcap: str | Path | None = None,
                               frames: bool = True, mcap_profile: str = "foxglove") -> list[Path]:
    """Write the episode's true trajectory in several formats (``{fmt: path}``) as one
    transaction (:class:`focalnav.core.output.Outputs`): every target is checked first (an
    existing one is refused unless ``overwrite``; the same path twice always), nothing appears
    unless all were written. With ``mcap`` an MCAP log of the episode
    (``mcap_profile`` ``"foxglove"``: :func:`~focalnav.export.mcap_log.write_episode_mcap`;
    ``"ros2"``: :func:`~focalnav.export.mcap_ros2.write_episode_mcap_ros2`; ``frames``) is part of the same
    transaction: it is written last, so a failure leaves none of the files. Returns the paths
    in the order given (the MCAP file first)."""
    unknown = [f for f in outputs if f not in FORMATS]
    if unknown:
        raise InputError(f"unknown trajectory format {unknown[0]!r} (known: {', '.join(FORMATS)})")
    if mcap_profile not in MCAP_PROFILES:
        raise InputError(f"unknown MCAP profile {mcap_profile!r} (known: {', '.join(MCAP_PROFILES)})")
    paths = {fmt: Path(p) for fmt, p in outputs.items()}
    extra = [] if mcap is None else [Path(mcap)]
    check_targets([*paths.values(), *extra], overwrite=overwrite)
    traj = episode_trajectory(episode) if paths else None
    with Outputs(files=paths.values(), overwrite=overwrite) as out:
        for fmt, path in paths.items():
            out.write_text(path, trajectory_text(traj, fmt))
        # the MCAP file is its own atomic file; the trajectories commit only if it worked
        if mcap is not None and mcap_profile == "ros2":
            from focalnav.export.mcap_ros2 import write_episode_mcap_ros2

            write_episode_mcap_ros2(episode, mcap, frames=frames, overwrite=overwrite)
        elif mcap is not None:
            from focalnav.export.mcap_log import write_episode_mcap

            write_episode_mcap(episode, mcap, frames=frames, overwrite=overwrite)
    return [*extra, *paths.values()]


__all__ = ["MCAP_PROFILES", "episode_trajectory", "write_episode_trajectories", "write_episode_trajectory"]
