"""Exports to the formats robotics tools read: MCAP logs (Foxglove) of episodes and run folders,
and TUM/KITTI/EuRoC trajectory files of episodes.

- :mod:`focalnav.export.mcap_log`: :func:`~focalnav.export.mcap_log.write_episode_mcap`,
  :func:`~focalnav.export.mcap_log.write_run_mcap`, :func:`~focalnav.export.mcap_log.read_mcap`
  (needs the optional ``mcap`` package: ``pip install "focalnav[mcap]"``).
- :mod:`focalnav.export.mcap_ros2`: :func:`~focalnav.export.mcap_ros2.write_episode_mcap_ros2`,
  the ROS 2 profile (``ros2msg`` schemas, CDR messages; needs ``mcap`` and ``rosbags``).
- :mod:`focalnav.export.trajectories`: :func:`~focalnav.export.trajectories.episode_trajectory`,
  :func:`~focalnav.export.trajectories.write_episode_trajectory` (through
  :mod:`focalnav.core.trajectory`, which also reads the files back).
"""
