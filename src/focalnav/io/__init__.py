"""Real recordings in: KITTI / EuRoC / TUM RGB-D folders, ROS 1/2 bags, PX4 logs, videos.

Readers yield typed records (:mod:`focalnav.io.records`) lazily, inside a time window with a
stride; a *source spec* names what to read (:mod:`focalnav.io.source`). Only ``core`` is
imported; ``rosbags`` and ``pyulog`` (``pip install "focalnav[io]"``) and OpenCV are imported
when a reader needs them.

Modules: ``records`` (records, series, :class:`TimeWindow`), ``base`` (:class:`Source`),
``folders`` (KITTI odometry, KITTI raw, EuRoC, TUM RGB-D, image and trajectory files), ``bag``
(ROS 1/2 bags), ``ulog`` (PX4 logs), ``video`` (OpenCV), ``source`` (specs and the helpers the
commands call: :func:`resolve_trajectory`, :func:`iter_images`, :func:`iter_image_inputs`, :func:`iter_stereo`,
:func:`evaluate_sources`).
"""

from focalnav.io.base import Source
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
from focalnav.io.source import (
    SPEC_KINDS,
    SourceContents,
    SourceSpec,
    evaluate_sources,
    guess_kind,
    has_frame_times,
    inspect_source,
    is_recording,
    is_source_spec,
    iter_image_inputs,
    iter_images,
    iter_stereo,
    load_image_inputs,
    open_source,
    parse_source,
    resolve_trajectory,
)

__all__ = [
    "KINDS",
    "SPEC_KINDS",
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
    "Source",
    "SourceContents",
    "SourceSpec",
    "StereoFrame",
    "StreamInfo",
    "TimeWindow",
    "evaluate_sources",
    "guess_kind",
    "has_frame_times",
    "inspect_source",
    "is_recording",
    "is_source_spec",
    "iter_image_inputs",
    "iter_images",
    "iter_stereo",
    "load_image_inputs",
    "open_source",
    "parse_source",
    "poses_to_trajectory",
    "resolve_trajectory",
    "trajectory_records",
    "windowed",
]
