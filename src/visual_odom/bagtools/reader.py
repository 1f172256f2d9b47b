"""Read ROS 2 bags (sqlite3 or MCAP, metadata version 4 to 9) with rosbags.

Humble writes metadata version 5 with the offered QoS as a YAML string and no message
definitions in the ``.db3``; Jazzy writes version 8 or 9 with both. rosbags reads all of them;
this module adds the bag-folder lookup, rclpy QoS profiles and one-line ``BagError`` messages.
"""

from __future__ import annotations

from collections.abc import Generator, Iterable
from pathlib import Path
from types import TracebackType
from typing import NamedTuple

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import ReaderError
from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

from ..bus.topics import RELIABLE_10
from ..errors import BagError
from ._typestore import TYPESTORE

STORAGE_SUFFIXES = (".db3", ".mcap")


class BagTopic(NamedTuple):
    """One topic of a bag, as recorded."""

    name: str
    msgtype: str
    """ROS type name, e.g. ``sensor_msgs/msg/Image``."""
    count: int  # type: ignore[assignment]  # the agreed name; it hides tuple.count
    qos: QoSProfile
    """The first offered profile recorded for the topic (rclpy's default RELIABLE, KEEP_LAST 10
    if none was): what a player offers when it republishes the topic."""
    qos_text: str
    """``qos`` in short, e.g. ``BEST_EFFORT, VOLATILE, KEEP_LAST 10``."""


def profile_from_bag(recorded: Qos | None) -> QoSProfile:
    """The rclpy profile that republishes a topic with its recorded offer.

    Like ``ros2 bag play``, only history, depth, reliability and durability are taken over:
    recorders store deadlines and lease durations as DDS "infinite" values that do not
    round-trip through rclpy, and a recorded liveliness would oblige the player to assert it.
    Humble records history UNKNOWN with depth 0 (discovery does not carry them): those, and any
    other UNKNOWN policy, fall back to rclpy's default, so the profile is always publishable.
    """
    if recorded is None:
        return RELIABLE_10
    history, depth = RELIABLE_10.history, RELIABLE_10.depth
    if recorded.history == QosHistory.KEEP_ALL or (
        recorded.history == QosHistory.KEEP_LAST and recorded.depth > 0
    ):
        history, depth = HistoryPolicy[recorded.history.name], recorded.depth
    reliability = RELIABLE_10.reliability
    if recorded.reliability != QosReliability.UNKNOWN:
        reliability = ReliabilityPolicy[recorded.reliability.name]
    durability = RELIABLE_10.durability
    if recorded.durability != QosDurability.UNKNOWN:
        durability = DurabilityPolicy[recorded.durability.name]
    return QoSProfile(history=history, depth=depth, reliability=reliability, durability=durability)


def bag_qos(profile: QoSProfile) -> Qos:
    """The rosbags offered-QoS record of an rclpy profile (the inverse of ``profile_from_bag``)."""

    def time(duration: Duration) -> QosTime:
        return QosTime(*divmod(duration.nanoseconds, 1_000_000_000))

    return Qos(
        history=QosHistory[profile.history.name],
        depth=profile.depth,
        reliability=QosReliability[profile.reliability.name],
        durability=QosDurability[profile.durability.name],
        deadline=time(profile.deadline),
        lifespan=time(profile.lifespan),
        liveliness=QosLiveliness[profile.liveliness.name],
        liveliness_lease_duration=time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


def qos_text(profile: QoSProfile) -> str:
    history = profile.history.name
    if profile.history == HistoryPolicy.KEEP_LAST:
        history += f" {profile.depth}"
    return f"{profile.reliability.name}, {profile.durability.name}, {history}"


def bag_folder(path: str | Path) -> Path:
    """The folder of a bag given as that folder or as one of its storage files."""
    path = Path(path).expanduser()
    if not path.exists():
        raise BagError(f"bag {path} does not exist; pass a bag folder or its .db3/.mcap file")
    if path.is_file():
        if path.suffix not in STORAGE_SUFFIXES:
            raise BagError(f"{path} is not a ROS 2 bag file; pass a bag folder or its .db3/.mcap file")
        path = path.parent
    if not (path / "metadata.yaml").is_file():
        raise BagError(
            f"{path} has no metadata.yaml, so it is not a ROS 2 bag folder; pass the folder "
            "that the recorder wrote (with metadata.yaml and its .db3/.mcap files)"
        )
    return path.resolve()


class BagReader:
    """An open ROS 2 bag: its topics, time span and messages in log-time order.

    Messages come as raw CDR bytes so that a player can republish them untouched;
    ``deserialize`` turns one into a rosbags message object when its content is needed.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = bag_folder(path)
        self.storage, self.version = self._read_metadata()
        # Humble bags carry no message definitions: rosbags then uses these (identical) ones.
        self._reader = AnyReader([self.path], default_typestore=TYPESTORE)
        try:
            self._reader.open()
        except (AnyReaderError, ReaderError) as err:
            raise BagError(
                f"cannot read bag {self.path}: {err}; check that the recording is complete and "
                "not corrupt (re-record or re-convert it)"
            ) from err
        self._open = True
        self._connections = self._reader.connections[:]
        self.topics = self._collect_topics()
        self.message_count = self._reader.message_count
        if self.message_count:
            # rosbags' end_time lies 1 ns after the last message.
            self.start_ns, self.end_ns = self._reader.start_time, self._reader.end_time - 1
        else:
            self.start_ns = self.end_ns = 0
        self.duration_s = (self.end_ns - self.start_ns) / 1e9

    def _read_metadata(self) -> tuple[str, int]:
        metapath = self.path / "metadata.yaml"
        try:
            info = YAML(typ="safe").load(metapath.read_text())["rosbag2_bagfile_information"]
            return str(info["storage_identifier"]), int(info["version"])
        except (OSError, YAMLError, KeyError, TypeError, ValueError) as err:
            raise BagError(
                f"cannot read {metapath} ({type(err).__name__}: {err}); the bag's metadata is "
                "damaged: restore it or re-record the bag"
            ) from err

    def _collect_topics(self) -> dict[str, BagTopic]:
        topics: dict[str, BagTopic] = {}
        for conn in self._connections:
            known = topics.get(conn.topic)
            if known is None:
                ext = conn.ext
                offered = ext.offered_qos_profiles if isinstance(ext, ConnectionExtRosbag2) else []
                profile = profile_from_bag(offered[0] if offered else None)
                text = qos_text(profile) if offered else f"{qos_text(profile)} (none recorded)"
                topics[conn.topic] = BagTopic(conn.topic, conn.msgtype, conn.msgcount, profile, text)
            elif known.msgtype != conn.msgtype:
                raise BagError(
                    f"topic {conn.topic} in bag {self.path} is recorded with two types "
                    f"({known.msgtype}, {conn.msgtype}); this project reads one type per topic: "
                    "re-record it with one publisher type"
                )
            else:
                topics[conn.topic] = known._replace(count=known.count + conn.msgcount)
        return topics

    def _missing(self, name: str) -> BagError:
        have = ", ".join(sorted(self.topics)) or "no topics"
        return BagError(f"bag {self.path} has no topic {name} (it has: {have}); pick a bag that records it")

    def require_topic(self, name: str, msgtype: str) -> BagTopic:
        """The topic ``name``, which must be of type ``msgtype``."""
        topic = self.topics.get(name)
        if topic is None:
            raise self._missing(name)
        if topic.msgtype != msgtype:
            raise BagError(
                f"topic {name} in bag {self.path} is {topic.msgtype}, not {msgtype}; "
                f"record {msgtype} on {name}"
            )
        return topic

    def messages(
        self, topics: Iterable[str] | None = None, start_ns: int | None = None
    ) -> Generator[tuple[BagTopic, int, bytes], None, None]:
        """(topic, log time in ns, raw CDR bytes) in log-time order, from ``start_ns`` on.

        ``topics=None`` reads every topic; a name the bag lacks is a ``BagError``, raised here
        rather than at the first ``next``.
        """
        connections = self._connections
        if topics is not None:
            names = set(topics)
            if missing := sorted(names - self.topics.keys()):
                raise self._missing(missing[0])
            connections = [conn for conn in self._connections if conn.topic in names]
        return self._iter_messages(connections, start_ns)

    def _iter_messages(
        self, connections: list[Connection], start_ns: int | None
    ) -> Generator[tuple[BagTopic, int, bytes], None, None]:
        try:
            for conn, log_ns, raw in self._reader.messages(connections, start=start_ns):
                yield self.topics[conn.topic], log_ns, raw
        except (AnyReaderError, ReaderError) as err:
            raise BagError(
                f"cannot read messages of bag {self.path}: {err}; re-record or re-convert it"
            ) from err

    def deserialize(self, raw: bytes, msgtype: str) -> object:
        """A rosbags message object from raw CDR bytes of ``msgtype``."""
        try:
            return self._reader.deserialize(raw, msgtype)
        except (AnyReaderError, KeyError) as err:
            raise BagError(
                f"cannot decode a {msgtype} message from bag {self.path} ({err}); "
                "decode each topic with the type the bag records for it"
            ) from err

    def close(self) -> None:
        """Close the bag; closing twice is harmless."""
        if self._open:
            self._open = False
            self._reader.close()

    def __enter__(self) -> BagReader:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
