"""A KITTI ROS 2 bag: frames and ground truth for the algorithm, every topic for the bus."""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterator
from pathlib import Path

from ..bagtools import BagReader
from ..bus import topics
from ..bus.images import decode_image
from ..bus.messages import pose_to_stamped
from ..calibration import intrinsics_from_camera_info
from ..errors import BagError, ImageEncodingError
from ..types import CameraIntrinsics, Frame
from ._base import ImageFrames, PassthroughTopic, SourceItem, SourceKind

log = logging.getLogger(__name__)


class BagSource:
    kind: SourceKind = "bag"
    reads_frames_again = True

    def __init__(self, path: str | Path, start_s: float = 0.0, max_frames: int | None = None) -> None:
        self.reader = BagReader(path)
        self.image_topic = self.reader.require_topic(topics.KITTI_IMAGE.name, topics.KITTI_IMAGE.type_name)
        self.has_ground_truth = topics.GT_POSE.name in self.reader.topics
        if self.has_ground_truth:
            self.reader.require_topic(topics.GT_POSE.name, topics.GT_POSE.type_name)
        self.start_ns = self.reader.start_ns + round(start_s * 1e9)
        self.max_frames = max_frames
        self.frame_count: int | None = (
            self.image_topic.count if max_frames is None else min(max_frames, self.image_topic.count)
        )
        self.name = f"bag {self.reader.path.name}"
        self.passthrough_topics = [
            PassthroughTopic(topic.name, topic.msgtype, topic.qos) for topic in self.reader.topics.values()
        ]
        self.intrinsics = self._recorded_intrinsics()
        self._frame_log_ns: list[int] = []
        """Log time of each frame a pass has yielded, by number (8 bytes a frame)."""
        self._again_lock = threading.Lock()
        self._again_reader: BagReader | None = None
        self._check_first_frame()

    def _check_first_frame(self) -> None:
        """A bag with no frame, or whose first frame cannot be decoded, is refused at once
        (rather than running a student on nothing, which ended in "success" or a HAL error)."""
        name = topics.KITTI_IMAGE.name
        messages = self.reader.messages([name])
        try:
            first = next(messages, None)
            if first is None:
                raise BagError(
                    f"{self.reader.path} holds no message on {name}; record some frames or pick another bag"
                )
            try:
                decode_image(first[2])
            except ImageEncodingError as err:
                raise BagError(f"{self.reader.path}: the frames on {name} cannot be decoded: {err}") from err
        except BagError:
            messages.close()
            self.reader.close()
            raise
        messages.close()

    def _recorded_intrinsics(self) -> CameraIntrinsics | None:
        info = topics.KITTI_CAMERA_INFO
        if info.name not in self.reader.topics:
            return None
        for _, _, raw in self.reader.messages([info.name]):
            return intrinsics_from_camera_info(self.reader.deserialize(raw, info.type_name))
        return None

    def _truth_items(self) -> list[SourceItem]:
        """Every ground-truth message of the bag (from the start), in stamp order (a few hundred
        bytes each: a 4,500-frame sequence is under a megabyte)."""
        if not self.has_ground_truth:
            return []
        name = topics.GT_POSE.name
        truths = [
            SourceItem(
                None,
                ground_truth=pose_to_stamped(self.reader.deserialize(raw, topics.GT_POSE.type_name)),
                passthrough=(name, raw),
            )
            for _, log_ns, raw in self.reader.messages([name], start_ns=self.start_ns)
        ]
        return sorted(truths, key=lambda item: item.ground_truth.stamp_ns)  # type: ignore[union-attr]

    def items(self) -> Iterator[SourceItem]:
        """The bag in recorded order, except ground truth: the pose of frame k goes out right
        after frame k−1 (at its time), so it is there before frame k, whatever order the
        recorder kept and however a subscriber's executor orders two topics that arrive together."""
        index = 0
        images = ImageFrames(topics.KITTI_IMAGE.name)
        truths = self._truth_items()
        next_truth = 0
        for topic, log_ns, raw in self.reader.messages(start_ns=self.start_ns):
            offset_s = (log_ns - self.start_ns) / 1e9
            if topic.name == topics.GT_POSE.name:
                continue  # sent beside the frames, below
            item = SourceItem(offset_s, passthrough=(topic.name, raw))
            if topic.name == topics.KITTI_IMAGE.name:
                if index == self.max_frames:
                    return
                frame = images.frame(raw, index)
                if frame is None:
                    yield item
                    continue
                # truth up to this frame's stamp not sent yet (frame 0's, or extra poses)
                while next_truth < len(truths) and truths[next_truth].ground_truth.stamp_ns <= frame.stamp_ns:  # type: ignore[union-attr]
                    yield truths[next_truth]._replace(offset_s=offset_s)
                    next_truth += 1
                if index == len(self._frame_log_ns):
                    self._frame_log_ns.append(log_ns)
                yield item._replace(frame=frame)
                index += 1
                # the next frame's truth: the first pose stamped after this frame
                if next_truth < len(truths) and (self.frame_count is None or index < self.frame_count):
                    yield truths[next_truth]._replace(offset_s=offset_s)
                    next_truth += 1
                continue
            yield item

    def frame_again(self, number: int) -> Frame | None:
        """With a reader of its own (the pass reads on another thread), opened on first use:
        50–90 ms, a frame then 2–3 ms. None, logged, when the bag cannot be read any more
        (moved, rewritten)."""
        if not 0 <= number < len(self._frame_log_ns):
            return None
        name = topics.KITTI_IMAGE.name
        with self._again_lock:
            try:
                if self._again_reader is None:
                    self._again_reader = BagReader(self.reader.path)
                reader = self._again_reader
                messages = reader.messages([name], start_ns=self._frame_log_ns[number])
                try:
                    found = next(messages, None)
                finally:
                    messages.close()
                if found is None:
                    return None
                stamp_ns, image = decode_image(found[2])
            except (BagError, OSError, ImageEncodingError) as err:
                log.warning("%s: frame %d cannot be read again: %s", self.name, number, err)
                return None
        return Frame(number, stamp_ns, image)

    def close(self) -> None:
        self.reader.close()
        with self._again_lock:
            if self._again_reader is not None:
                self._again_reader.close()
                self._again_reader = None
