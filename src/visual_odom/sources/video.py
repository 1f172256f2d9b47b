"""Video files (mp4, avi, mkv, mov) decoded with OpenCV at their native size; no ground truth."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import cv2

from ..errors import VideoError
from ..types import CameraIntrinsics, Frame
from ._base import PassthroughTopic, SourceItem, SourceKind

VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov")
# FFmpeg's own complaints about a bad file would precede our one-line error; read at first open.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")


class VideoSource:
    kind: SourceKind = "video"
    reads_frames_again = False
    intrinsics: CameraIntrinsics | None = None
    """A video carries no calibration: the runtime estimates it from the frame size."""
    has_ground_truth = False

    def __init__(self, path: str | Path, fps: float | None = None) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise VideoError(
                f"video file {self.path} does not exist; give the path of an mp4, avi, mkv or mov file"
            )
        capture = self._open()
        try:
            ok, first = capture.read()
            if not ok or first is None:
                raise VideoError(
                    f"{self.path} holds no video frames OpenCV can decode; pick an mp4, avi, mkv or mov file"
                )
            native_fps = capture.get(cv2.CAP_PROP_FPS)
            count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
        finally:
            capture.release()
        if fps is not None and fps <= 0:
            raise VideoError(f"--fps must be positive, got {fps}")
        self.fps = float(fps or (native_fps if native_fps and native_fps > 0 else 30.0))
        self.frame_count: int | None = count if count > 0 else None
        self.size = (first.shape[1], first.shape[0])
        self.name = f"video {self.path.name}"
        self.passthrough_topics: list[PassthroughTopic] = []

    def _open(self) -> cv2.VideoCapture:
        capture = cv2.VideoCapture(str(self.path))
        if not capture.isOpened():
            raise VideoError(f"OpenCV cannot open {self.path} as a video; pick an mp4, avi, mkv or mov file")
        return capture

    def items(self) -> Iterator[SourceItem]:
        capture = self._open()
        try:
            index = 0
            while True:
                ok, image = capture.read()
                if not ok or image is None:
                    return
                offset_s = index / self.fps
                yield SourceItem(offset_s, frame=Frame(index, round(offset_s * 1e9), image))
                index += 1
        finally:
            capture.release()

    def frame_again(self, number: int) -> Frame | None:
        """None: seeking a video is not frame-exact."""
        return None

    def close(self) -> None:
        """Nothing stays open between passes."""
