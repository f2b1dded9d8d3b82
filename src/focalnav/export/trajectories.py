"""TUM, KITTI and EuRoC trajectory files of an episode's true poses (via
:mod:`focalnav.core.trajectory`, which reads them back: :func:`~focalnav.core.trajectory.read_trajectory`)."""

from __future__ import annotations

from pathlib import Path

from focalnav.core.errors import InputError
from focalnav.core.trajectory import FORMATS, Trajectory, write_trajectory
from focalnav.world.episode import Episode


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


def write_episode_trajectory(episode: Episode, path: str | Path, fmt: str = "tum") -> Path:
    """Write the episode's true trajectory to ``path`` in ``fmt`` (``tum``, ``kitti``,
    ``euroc``: see :mod:`focalnav.core.trajectory`; KITTI has no timestamps); returns ``path``."""
    if fmt not in FORMATS:
        raise InputError(f"unknown trajectory format {fmt!r} (known: {', '.join(FORMATS)})")
    return write_trajectory(path, episode_trajectory(episode), fmt)


__all__ = ["episode_trajectory", "write_episode_trajectory"]
