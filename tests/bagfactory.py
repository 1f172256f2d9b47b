"""Bags and KITTI folders for tests, written in tmp_path with rosbags' own Writer."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Literal

from rosbags.interfaces import Qos
from rosbags.rosbag2 import StoragePlugin, Writer

from visual_odom.bagtools._typestore import TYPESTORE
from visual_odom.bagtools.reader import bag_qos
from visual_odom.bus import topics

POSE_TOPIC = topics.GT_POSE.name
POSE_TYPE = topics.GT_POSE.type_name
TEXT_TOPIC = "/chatter"
TEXT_TYPE = "std_msgs/msg/String"
START_NS = 1_700_000_000_000_000_000
STEP_NS = 100_000_000
BEST_EFFORT = bag_qos(topics.BEST_EFFORT_10)


def pose_stamp_ns(k: int) -> int:
    return START_NS + k * STEP_NS


def write_bag(
    path: Path,
    *,
    version: Literal[8, 9] = 9,
    storage: StoragePlugin = StoragePlugin.SQLITE3,
    pose_qos: tuple[Qos, ...] = (BEST_EFFORT,),
    count: int = 3,
) -> Path:
    """A Jazzy-style bag: ``count`` PoseStamped (z = k) at ``pose_stamp_ns(k)`` on POSE_TOPIC and
    one String halfway through on TEXT_TOPIC (recorded with no QoS)."""
    types = TYPESTORE.types
    with Writer(path, version=version, storage_plugin=storage) as writer:
        pose_conn = writer.add_connection(
            POSE_TOPIC, POSE_TYPE, typestore=TYPESTORE, offered_qos_profiles=pose_qos
        )
        text_conn = writer.add_connection(TEXT_TOPIC, TEXT_TYPE, typestore=TYPESTORE)
        for k in range(count):
            sec, nanosec = divmod(pose_stamp_ns(k), 1_000_000_000)
            msg = types[POSE_TYPE](
                header=types["std_msgs/msg/Header"](
                    stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
                    frame_id=topics.WORLD_FRAME_ID,
                ),
                pose=types["geometry_msgs/msg/Pose"](
                    position=types["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=float(k)),
                    orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                ),
            )
            writer.write(pose_conn, pose_stamp_ns(k), TYPESTORE.serialize_cdr(msg, POSE_TYPE))
        text = types[TEXT_TYPE](data="hello")
        writer.write(text_conn, pose_stamp_ns(count // 2) + 1, TYPESTORE.serialize_cdr(text, TEXT_TYPE))
    return path


def storage_file(bag: Path) -> Path:
    """The single .db3 or .mcap file of a bag folder."""
    (found,) = [p for p in bag.iterdir() if p.suffix in {".db3", ".mcap"}]
    return found


def copy_sequence(source: Path, dest: Path, frames: int) -> Path:
    """The first ``frames`` frames of a KITTI sequence folder, as a folder of their own."""
    (dest / "image_0").mkdir(parents=True)
    for k in range(frames):
        name = f"{k:06d}.png"
        shutil.copyfile(source / "image_0" / name, dest / "image_0" / name)
    for name in ("times.txt", "poses.txt"):
        lines = (source / name).read_text().splitlines()[:frames]
        (dest / name).write_text("\n".join(lines) + "\n")
    shutil.copyfile(source / "calib.txt", dest / "calib.txt")
    return dest
