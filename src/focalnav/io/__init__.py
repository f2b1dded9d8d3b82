"""Real recordings in: KITTI / EuRoC / TUM RGB-D folders, ROS 1/2 bags, PX4 logs, videos.

Readers yield typed records (:mod:`focalnav.io.records`) lazily, inside a time window with a
stride; a *source spec* names what to read (:mod:`focalnav.io.source`). Only ``core`` is
imported; ``rosbags`` and ``pyulog`` (``pip install "focalnav[io]"``) and OpenCV are imported
when a reader needs them.

Modules: ``records`` (records, series, :class:`TimeWindow`), ``ulog`` (PX4 logs).
"""

from focalnav.io.records import (
    KINDS,
    Attitude,
    AttitudeSeries,
    GpsFix,
    GpsSeries,
    ImageFrame,
    ImuSample,
    ImuSeries,
    OpticalFlow,
    OpticalFlowSeries,
    Pose,
    RangeReading,
    RangeSeries,
    StereoFrame,
    StreamInfo,
    TimeWindow,
    poses_to_trajectory,
    trajectory_records,
    windowed,
)

__all__ = [
    "KINDS",
    "Attitude",
    "AttitudeSeries",
    "GpsFix",
    "GpsSeries",
    "ImageFrame",
    "ImuSample",
    "ImuSeries",
    "OpticalFlow",
    "OpticalFlowSeries",
    "Pose",
    "RangeReading",
    "RangeSeries",
    "StereoFrame",
    "StreamInfo",
    "TimeWindow",
    "poses_to_trajectory",
    "trajectory_records",
    "windowed",
]
