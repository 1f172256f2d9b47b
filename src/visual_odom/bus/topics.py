"""Every ROS 2 topic of the exercise: its name, message type and QoS, defined once.

The names are those of the exercise text. Input topics come from a KITTI bag (or a live
``visual-odom play``); output topics are what the runtime and the student publish.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy.callback_groups import CallbackGroup
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSCompatibility,
    QoSProfile,
    ReliabilityPolicy,
    qos_check_compatible,
)
from rclpy.subscription import Subscription
from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from std_msgs.msg import Float32, Int64MultiArray

_qos: Callable[..., QoSProfile] = QoSProfile
"""rclpy's QoSProfile, typed (its constructor has no annotations)."""

RELIABLE_10 = _qos(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)
"""rclpy's default QoS: what the exercise's output topics use."""

BEST_EFFORT_10 = _qos(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
"""Ground truth as KITTI bags record it. A BEST_EFFORT subscriber also receives from RELIABLE
publishers, so input subscriptions use it to accept either."""

LATCHED_1 = _qos(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""For values that change rarely (camera info): a late subscriber still gets the last one."""


class Topic(NamedTuple):
    name: str
    msg_type: Any
    """The rclpy message class."""
    qos: QoSProfile
    """The QoS that publishers offer and subscribers request."""

    @property
    def type_name(self) -> str:
        """The ROS type name, e.g. ``sensor_msgs/msg/Image`` (as bags and rosbags name it)."""
        module = self.msg_type.__module__.split(".")[0]
        return f"{module}/msg/{self.msg_type.__name__}"

    def publisher(self, node: Node, *, qos_warnings: bool = False) -> Publisher:
        """A publisher of this topic with its QoS (so no call site spells a QoS);
        ``qos_warnings``: see ``subscription``."""
        events = PublisherEventCallbacks(use_default_callbacks=qos_warnings)
        return node.create_publisher(self.msg_type, self.name, self.qos, event_callbacks=events)

    def subscription(
        self,
        node: Node,
        callback: Callable[[Any], None],
        *,
        raw: bool = False,
        callback_group: CallbackGroup | None = None,
        newest_only: bool = False,
        qos_warnings: bool = False,
    ) -> Subscription:
        """A subscription to this topic with its QoS; ``raw``: the callback gets CDR bytes;
        ``newest_only``: a history of one message (a display, which bounds what a publisher of
        huge messages can make the middleware hold for us); ``qos_warnings``: rclpy's default
        handlers that log an incompatible QoS or type. Off for the runtime, HAL and viewer, whose
        QoS are these: the runtime looks for mismatched nodes in the graph instead
        (``qos_mismatches``); on for a node without a runtime beside it (the odometer). Each
        handler is a waitable that rclpy's Python executor walks on every wake; without them its
        CPU per message halved (0.51 → 0.27 ms)."""
        qos = self.qos
        if newest_only:
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=1,
                reliability=qos.reliability,
                durability=qos.durability,
            )
        events = SubscriptionEventCallbacks(use_default_callbacks=qos_warnings)
        return node.create_subscription(
            self.msg_type,
            self.name,
            callback,
            qos,
            raw=raw,
            callback_group=callback_group,
            event_callbacks=events,
        )


class QosMismatch(NamedTuple):
    """Another node's endpoint on one of our topics whose QoS cannot match ours."""

    node: str
    topic: str
    publishes: bool
    """True: it publishes what we read; False: it reads what we publish."""
    reason: str
    """rclpy's words, e.g. ``Best effort publisher and reliable subscription``."""


_ROS_OWN = ("/parameter_events", "/rosout")
"""Topics every rclpy node makes: not the exercise's to check."""


def qos_mismatches(node: Node) -> list[QosMismatch]:
    """Other nodes' publishers and subscriptions on ``node``'s topics that exchange nothing with
    ours: ``qos_check_compatible`` finds an error (not a mere warning). Read from the graph, both
    sides (our own endpoints as discovered too: rclpy's profile of its own publisher spells the
    default deadline differently and read as a mismatch), so it also finds nodes whose client
    library says nothing of it (the C++ subset has no QoS events) while our own topics carry no
    event handlers (``Topic.subscription``)."""
    own = (node.get_name(), node.get_namespace())
    names = {p.topic_name for p in node.publishers} | {s.topic_name for s in node.subscriptions}
    names -= set(_ROS_OWN)
    found: list[QosMismatch] = []
    for topic in sorted(names):
        readers = node.get_subscriptions_info_by_topic(topic)
        for writer in node.get_publishers_info_by_topic(topic):
            we_write = (writer.node_name, writer.node_namespace) == own
            for reader in readers:
                if we_write == ((reader.node_name, reader.node_namespace) == own):
                    continue  # a pair of theirs, or of ours: not what we exchange
                compatibility, reason = qos_check_compatible(writer.qos_profile, reader.qos_profile)
                if compatibility == QoSCompatibility.ERROR:
                    peer = reader if we_write else writer
                    name = f"{peer.node_namespace.rstrip('/')}/{peer.node_name}"
                    words = "; ".join(
                        part.strip().removeprefix("ERROR: ") for part in reason.split(";") if part.strip()
                    )
                    found.append(QosMismatch(name, topic, not we_write, words))
    return found


# Input: a KITTI bag as recorded, or whatever is published live on these names.
KITTI_IMAGE = Topic("/kitti/camera/gray/left/image_raw", Image, BEST_EFFORT_10)
KITTI_CAMERA_INFO = Topic("/kitti/camera/gray/left/camera_info", CameraInfo, BEST_EFFORT_10)
GT_POSE = Topic("/kitti/gt/pose", PoseStamped, BEST_EFFORT_10)

# Output of the runtime: every input frame as bgr8, whatever the source; the intrinsics.
IMAGE_RAW = Topic("/visual_odom/image_raw", Image, RELIABLE_10)
CAMERA_INFO = Topic("/visual_odom/camera_info", CameraInfo, LATCHED_1)
FRAME_NUMBER = Topic("/visual_odom/frame_number", Int64MultiArray, RELIABLE_10)
"""``data = [stamp_ns, k]``: the frame stamped ``stamp_ns`` is frame ``k`` of the source's current
pass (0 after a rewind). Sent just before that frame on ``IMAGE_RAW``; the HAL's getFrameIndex().
``data = [stamp_ns, k, WENT_ON]``: lockstep went on without that frame's estimate (its timeout), so
a HAL that hands frames out in order moves on from it (see ``hal.FRAMES_AHEAD_ENV``)."""
WENT_ON = 1

# Output of the student, for the viewer and the recorder.
ESTIMATED_POINT = Topic("/webgui/estimated_point", PointStamped, RELIABLE_10)
ESTIMATED_POSE = Topic("/webgui/estimated_pose", PoseStamped, RELIABLE_10)
"""Optional: the estimate's orientation too (``WebGUI.showEstimatedPose``), for rotation errors."""
IMAGE_DEBUG = Topic("/webgui/image_debug", Image, RELIABLE_10)
DEBUG_IMAGE_WIDTH = 640
"""The HALs scale debug images down to this width before they go on the bus: the viewer shows
(and keeps for its timeline) none wider, and a full KITTI frame is 4× the bytes to send and to
take back, which cost the viewer's process more than drawing it."""
POINTS = Topic("/webgui/points", PointCloud2, RELIABLE_10)
"""Optional: 3D points in the estimates' frame (``WebGUI.showPoints``), drawn by the viewer."""
LOOP_RATE = Topic("/webgui/loop_rate", Float32, RELIABLE_10)
"""The student's loop rate in Hz, as ``Frequency.tick`` measures it (smoothed)."""
LOOP_RATE_PERIOD_S = 0.2
"""The HALs publish the loop rate at most this often: a smoothed figure for people, not one
message for every tick of a 300 Hz lockstep loop for the viewer to take."""
PROCESSING_TIME = Topic("/webgui/processing_ms", Float32, RELIABLE_10)
"""Per estimate: ms from ``getImage()`` returning the frame to its estimate, as the HAL measures it."""

WORLD_FRAME_ID = "world"
"""frame_id of ground truth and estimates: camera 0's optical frame at frame 0."""
CAMERA_FRAME_ID = "camera_gray_left"
