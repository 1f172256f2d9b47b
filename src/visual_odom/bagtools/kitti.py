"""A KITTI odometry sequence as a ROS 2 bag that Humble's ``ros2 bag play`` accepts.

Input: the KITTI odometry layout of one sequence: ``image_0/NNNNNN.png`` (left gray camera),
``times.txt`` (seconds since the sequence start, one line a frame), ``poses.txt`` (one row-major
3×4 ``[R|t]`` a frame) and ``calib.txt`` (its ``P0:`` line).

Output, per frame k, all three stamped alike:

- ``topics.KITTI_CAMERA_INFO``: CameraInfo with ``k = P0[:, :3]``, ``p = P0``, ``r = I``,
  ``plumb_bob`` with zero ``d`` (the images are rectified), width/height of the PNG.
- ``topics.KITTI_IMAGE``: the PNG as a mono8 Image, frame_id ``topics.CAMERA_FRAME_ID``.
- ``topics.GT_POSE``: the ground truth as a PoseStamped (convention below).

Both camera topics are recorded as offered RELIABLE, KEEP_LAST 10 (what a recorder sees from a
default publisher), the ground truth as BEST_EFFORT, KEEP_LAST 10, as KITTI bags have it.

Ground-truth convention: the PoseStamped of frame k is KITTI's pose ``[R|t]`` of frame k, which
maps points from camera 0 at frame k into camera 0 at frame 0. Position is ``t`` and orientation
is ``R`` as a unit quaternion (x, y, z, w; w >= 0), both in the optical frame of camera 0 at
frame 0 (x right, y down, z forward, metres), frame_id ``topics.WORLD_FRAME_ID``.

Stamps: frame k is stamped ``round(times.txt[k] * 1e9)`` ns with no offset, so frame 0 is at
t = 0 (the epoch); the header stamps and the bag's log times are the same values.

Bag format: sqlite3, metadata version 5 with the offered QoS as a YAML string and no type hashes,
as Humble writes it. rosbags' Writer only writes versions 8 and 9, so the bag is written as
version 8 (whose QoS string already has Humble's form) and its metadata then rewritten as version
5. The ``.db3`` keeps rosbags' schema 4: Humble reads its topics and messages and ignores the
extra ``message_definitions`` table and ``type_description_hash`` column.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
from collections.abc import Callable
from contextlib import closing
from io import StringIO
from pathlib import Path
from typing import Any, cast

import cv2
import numpy as np
from rclpy.qos import QoSProfile
from rosbags.interfaces import Connection
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from ruamel.yaml import YAML

from ..bus import topics
from ..bus.images import encode_image
from ..calibration import read_kitti_projection
from ..errors import BagError, CalibrationError, KittiError, TrajectoryFileError
from ..geometry import quat_xyzw_from_rotation
from ..trajectory.files import read_kitti
from ._typestore import TYPESTORE, header
from .reader import bag_qos

HUMBLE_METADATA_VERSION = 5

_CameraInfo = TYPESTORE.types["sensor_msgs/msg/CameraInfo"]
_RegionOfInterest = TYPESTORE.types["sensor_msgs/msg/RegionOfInterest"]
_PoseStamped = TYPESTORE.types["geometry_msgs/msg/PoseStamped"]
_Pose = TYPESTORE.types["geometry_msgs/msg/Pose"]
_Point = TYPESTORE.types["geometry_msgs/msg/Point"]
_Quaternion = TYPESTORE.types["geometry_msgs/msg/Quaternion"]


def read_kitti_times(path: str | Path) -> np.ndarray:
    """(N,) frame times in seconds since the start of the sequence."""
    path = Path(path)
    try:
        times = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except (OSError, ValueError) as err:
        raise KittiError(f"cannot read {path} ({err}); restore it from the KITTI odometry data") from err
    if times.shape[0] == 0 or times.shape[1] != 1:
        raise KittiError(
            f"{path} has {times.shape[0]} rows of {times.shape[1]} numbers, expected one time a line; "
            "restore it from the KITTI odometry data"
        )
    return times[:, 0]


def _read_poses(path: Path) -> np.ndarray:
    """(N, 3, 4) poses ``[R|t]``: camera 0 at frame k -> camera 0 at frame 0 (metres)."""
    try:
        poses = read_kitti(path)
    except TrajectoryFileError as err:
        raise KittiError(f"{err}; restore it from the KITTI odometry data") from err
    if len(poses) == 0:
        raise KittiError(f"{path} holds no poses; restore it from the KITTI odometry data")
    return poses[:, :3, :]


def _camera_info(p0: np.ndarray, width: int, height: int, stamp_ns: int) -> bytes:
    msg = _CameraInfo(
        header=cast(Any, header(stamp_ns, topics.CAMERA_FRAME_ID)),
        height=height,
        width=width,
        distortion_model="plumb_bob",
        d=np.zeros(5),
        k=np.ascontiguousarray(p0[:, :3]).reshape(9),
        r=np.eye(3).reshape(9),
        p=p0.reshape(12),
        binning_x=0,
        binning_y=0,
        roi=_RegionOfInterest(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
    )
    return bytes(TYPESTORE.serialize_cdr(msg, topics.KITTI_CAMERA_INFO.type_name))


def _pose(pose: np.ndarray, stamp_ns: int) -> bytes:
    x, y, z = (float(v) for v in pose[:, 3])
    qx, qy, qz, qw = quat_xyzw_from_rotation(pose[:, :3])
    msg = _PoseStamped(
        header=cast(Any, header(stamp_ns, topics.WORLD_FRAME_ID)),
        pose=_Pose(position=_Point(x=x, y=y, z=z), orientation=_Quaternion(x=qx, y=qy, z=qz, w=qw)),
    )
    return bytes(TYPESTORE.serialize_cdr(msg, topics.GT_POSE.type_name))


def _read_sequence(seq: Path) -> tuple[list[Path], np.ndarray, np.ndarray, np.ndarray]:
    """(PNG paths, times, poses, P0) of a sequence folder, checked to describe the same frames."""
    image_dir = seq / "image_0"
    if not image_dir.is_dir():
        raise KittiError(
            f"{seq} has no image_0/ folder; pass a KITTI odometry sequence folder "
            "(image_0/, times.txt, poses.txt, calib.txt)"
        )
    images = sorted(image_dir.glob("*.png"))
    times = read_kitti_times(seq / "times.txt")
    poses = _read_poses(seq / "poses.txt")
    if not len(images) == len(times) == len(poses):
        raise KittiError(
            f"{seq}: image_0/ has {len(images)} PNGs, times.txt {len(times)} lines and poses.txt "
            f"{len(poses)} lines; they must describe the same frames, one line a frame"
        )
    try:
        p0 = read_kitti_projection(seq / "calib.txt")
    except CalibrationError as err:
        raise KittiError(f"KITTI sequence {seq}: {err}") from err
    return images, times, poses, p0


def _read_png(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise KittiError(f"cannot decode {path}; restore the image from the KITTI odometry data")
    return image


def _yaml_text(document: object) -> str:
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    stream = StringIO()
    yaml.dump(document, stream)
    return stream.getvalue()


def _rewrite_as_humble(bag: Path) -> None:
    """Turn rosbags' version-8 metadata into version 5, in metadata.yaml and in the ``.db3``.

    Versions 6 to 8 only add ``custom_data``, ``ros_distro`` and ``type_description_hash``,
    which Humble's metadata has not; version 8's QoS string is already Humble's.
    """
    metapath = bag / "metadata.yaml"
    document = YAML(typ="safe").load(metapath.read_text())
    info = document["rosbag2_bagfile_information"]
    info["version"] = HUMBLE_METADATA_VERSION
    info.pop("custom_data", None)
    info.pop("ros_distro", None)
    for topic in info["topics_with_message_count"]:
        topic["topic_metadata"].pop("type_description_hash", None)
    metapath.write_text(_yaml_text(document))
    # rosbags (like rosbag2 since Iron) keeps a copy in the .db3's metadata table: keep it equal.
    with closing(sqlite3.connect(bag / info["relative_file_paths"][0])) as db, db:
        db.execute(
            "UPDATE metadata SET metadata_version = ?, metadata = ?",
            (HUMBLE_METADATA_VERSION, _yaml_text(info).strip()),
        )


def kitti_to_bag(
    seq_dir: str | Path,
    out_bag: str | Path,
    frames: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Convert a KITTI odometry sequence (its first ``frames`` frames, if given) into a bag;
    ``progress(done, total)`` is called after each frame.

    Returns the bag folder ``out_bag``, which must not exist yet; on an error nothing is left
    behind. ``frames`` beyond the sequence's length converts the whole sequence. The bag is
    written into a hidden sibling folder and renamed at the end, so a conversion killed on the
    way (SIGKILL) leaves no half bag under ``out_bag`` for the next command to refuse.
    """
    seq, out = Path(seq_dir), Path(out_bag)
    if frames is not None and frames <= 0:
        raise KittiError(f"frames must be a positive number of frames, not {frames}")
    if out.exists():
        raise BagError(f"{out} exists already; remove it or choose another output folder")
    images, times, poses, p0 = _read_sequence(seq)
    count = len(images) if frames is None else min(frames, len(images))
    partial = out.parent / f".{out.name}.partial-{os.getpid()}"
    try:
        shutil.rmtree(partial, ignore_errors=True)
        _write_bag(partial, images[:count], times[:count], poses[:count], p0, progress=progress)
        _rewrite_as_humble(partial)
        _name_files_after(partial, out.name)
        partial.rename(out)
    except (WriterError, OSError, sqlite3.Error) as err:
        shutil.rmtree(partial, ignore_errors=True)
        raise BagError(
            f"cannot write bag {out}: {str(err).replace(str(partial), str(out))}; check the output folder"
        ) from err
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    return out


def _name_files_after(bag: Path, name: str) -> None:
    """rosbags names the ``.db3`` after the folder it writes: give it the final folder's name."""
    metapath = bag / "metadata.yaml"
    document = YAML(typ="safe").load(metapath.read_text())
    info = document["rosbag2_bagfile_information"]
    renamed = []
    for relative in info["relative_file_paths"]:
        new = relative.replace(bag.name, name, 1) if relative.startswith(bag.name) else relative
        if new != relative:
            (bag / relative).rename(bag / new)
        renamed.append(new)
    info["relative_file_paths"] = renamed
    for file in info.get("files", []):
        if file["path"].startswith(bag.name):
            file["path"] = file["path"].replace(bag.name, name, 1)
    metapath.write_text(_yaml_text(document))
    with closing(sqlite3.connect(bag / renamed[0])) as db, db:
        db.execute("UPDATE metadata SET metadata = ?", (_yaml_text(info).strip(),))


def _write_bag(
    out: Path,
    images: list[Path],
    times: np.ndarray,
    poses: np.ndarray,
    p0: np.ndarray,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> None:
    with Writer(out, version=8, storage_plugin=StoragePlugin.SQLITE3) as writer:

        def connect(topic: topics.Topic, offered: QoSProfile) -> Connection:
            return writer.add_connection(
                topic.name,
                topic.type_name,
                typestore=TYPESTORE,
                offered_qos_profiles=[bag_qos(offered)],
            )

        info_conn = connect(topics.KITTI_CAMERA_INFO, topics.RELIABLE_10)
        image_conn = connect(topics.KITTI_IMAGE, topics.RELIABLE_10)
        pose_conn = connect(topics.GT_POSE, topics.BEST_EFFORT_10)
        for done, (png, t, pose) in enumerate(zip(images, times, poses, strict=True), 1):
            stamp_ns = round(float(t) * 1e9)
            image = _read_png(png)
            height, width = image.shape
            writer.write(info_conn, stamp_ns, _camera_info(p0, width, height, stamp_ns))
            writer.write(image_conn, stamp_ns, encode_image(image, stamp_ns, topics.CAMERA_FRAME_ID))
            writer.write(pose_conn, stamp_ns, _pose(pose, stamp_ns))
            if progress is not None:
                progress(done, len(images))
