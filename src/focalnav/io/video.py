"""Video files (anything OpenCV's FFmpeg backend opens: .mp4, .avi, .mkv, .mov, ...).

One stream, ``frames``: frame k's time is the container's presentation time of that frame
(OpenCV ``CAP_PROP_POS_MSEC`` after grabbing it), in s from the start of the video. Frames
outside the window or skipped by the stride are grabbed but not decoded to pixels.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.imageio import to_grey
from focalnav.io._deps import require
from focalnav.io.base import Source, check_file
from focalnav.io.records import WINDOW_TOLERANCE_S, ImageFrame, StreamInfo, TimeWindow, to_rgb8

__all__ = ["VIDEO_SUFFIXES", "VideoFile"]

#: Suffixes a plain path is taken as a video for (lower case).
VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".webm", ".m4v", ".mpg", ".mpeg")


class VideoFile(Source):
    """A video file read with OpenCV, one decoded frame at a time."""

    spec_kind = "video"

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        check_file(self.path, "video")

    def _open(self) -> Any:
        cv2 = require("cv2", f"{self.path}: reading a video")
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            raise InputError(f"{self.path}: OpenCV cannot open this video (corrupt or unknown format)")
        return cap

    def streams(self) -> tuple[StreamInfo, ...]:
        import cv2

        cap = self._open()
        try:
            count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
            fps = float(cap.get(cv2.CAP_PROP_FPS))
            size = f"{int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))} x {int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))}"
        finally:
            cap.release()
        end = (count - 1) / fps if count > 0 and fps > 0 else math.nan
        return (StreamInfo("frames", "image", max(count, 0), 0.0 if count > 0 else math.nan, end,
                           f"{size}, {fps:g} fps (container header)"),)

    def read(self, stream: str = "frames", window: TimeWindow | None = None, *,
             colour: bool = False) -> Iterator[ImageFrame]:
        self.stream(stream)
        return self._frames(window or TimeWindow(), colour)

    def _frames(self, window: TimeWindow, colour: bool = False) -> Iterator[ImageFrame]:
        import cv2

        cap = self._open()
        fps = float(cap.get(cv2.CAP_PROP_FPS))
        origin = 0.0  # times are from the start of the video, relative or not
        inside = kept = 0
        try:
            index = 0
            while True:
                if window.max_count is not None and kept >= window.max_count:
                    return
                if not cap.grab():
                    return
                t = cap.get(cv2.CAP_PROP_POS_MSEC) * 1e-3
                if index > 0 and t <= 0.0 and fps > 0:  # some containers give no times
                    t = index / fps
                rel = t - origin
                if window.end_s is not None and rel > window.end_s + WINDOW_TOLERANCE_S:
                    return
                take = window.start_s is None or rel >= window.start_s - WINDOW_TOLERANCE_S
                if take:
                    if inside % window.stride == 0:
                        ok, bgr = cap.retrieve()
                        if not ok or bgr is None:
                            raise InputError(f"{self.path}: frame {index} does not decode")
                        name = f"{self.path}#{index}"
                        rgb = bgr[..., ::-1] if bgr.ndim == 3 else bgr
                        rgb = np.ascontiguousarray(rgb)
                        image = to_rgb8(rgb, name) if colour else to_grey(rgb, name)
                        yield ImageFrame(float(t), image, index, name)
                        kept += 1
                    inside += 1
                index += 1
        finally:
            cap.release()
