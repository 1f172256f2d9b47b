"""Trajectory files: TUM (``stamp x y z qx qy qz qw``) and KITTI (12 numbers of a 3×4 ``[R|t]``).

Both hold poses that map points from the camera at a frame into the trajectory's world frame
(here: the optical frame of camera 0 at frame 0, x right, y down, z forward, metres). TUM
stamps are seconds; they are read and written exactly as nanoseconds (no float rounding).
KITTI files have no stamps: line k is frame k.
"""

from __future__ import annotations

from collections.abc import Iterable
from decimal import Decimal, InvalidOperation
from pathlib import Path

import numpy as np

from ..errors import TrajectoryFileError
from ..geometry import quat_xyzw_from_rotation, rotation_from_quat_xyzw
from ..types import StampedPose


def pose_of(position: StampedPose) -> np.ndarray:
    """4×4 pose of a stamped position (its quaternion gives the orientation)."""
    pose = np.eye(4)
    pose[:3, :3] = rotation_from_quat_xyzw(position.quat_xyzw)
    pose[:3, 3] = position.xyz
    return pose


def stamped_pose(stamp_ns: int, pose: np.ndarray) -> StampedPose:
    """The stamped position of a 4×4 (or 3×4) pose."""
    xyz = np.asarray(pose, np.float64)[:3, 3]
    return StampedPose(
        int(stamp_ns), (float(xyz[0]), float(xyz[1]), float(xyz[2])), quat_xyzw_from_rotation(pose[:3, :3])
    )


def _stamp_ns(text: str) -> int:
    stamp = Decimal(text) * 1_000_000_000
    if not stamp.is_finite():
        raise InvalidOperation
    return int(stamp.to_integral_value())


def _format_stamp(stamp_ns: int) -> str:
    seconds, nanoseconds = divmod(int(stamp_ns), 1_000_000_000)
    return f"{seconds}.{nanoseconds:09d}"


def _lines(path: Path) -> list[tuple[int, list[str]]]:
    """(line number, fields) of the lines that are neither blank nor ``#`` comments."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise TrajectoryFileError(f"cannot read {path} ({err}): check the path") from err
    return [
        (n, line.split())
        for n, line in enumerate(text.splitlines(), 1)
        if line.strip() and not line.lstrip().startswith("#")
    ]


def read_tum(path: str | Path) -> list[StampedPose]:
    """The stamped poses of a TUM file, in file order."""
    path = Path(path)
    positions = []
    for number, fields in _lines(path):
        try:
            if len(fields) != 8:
                raise ValueError(f"{len(fields)} fields")
            stamp = _stamp_ns(fields[0])
            x, y, z, qx, qy, qz, qw = (float(f) for f in fields[1:])
            if not np.all(np.isfinite([x, y, z, qx, qy, qz, qw])) or not np.hypot(
                np.hypot(qx, qy), np.hypot(qz, qw)
            ):
                raise ValueError("not finite, or a zero quaternion")
        except (ValueError, InvalidOperation) as err:
            raise TrajectoryFileError(
                f"{path}:{number}: expected 'stamp x y z qx qy qz qw' ({err}); is this a TUM trajectory?"
            ) from err
        positions.append(StampedPose(stamp, (x, y, z), (qx, qy, qz, qw)))
    return positions


def format_tum(positions: Iterable[StampedPose]) -> str:
    """Stamped poses as TUM text (stamps in seconds with nanosecond digits), a line each."""
    return "".join(
        " ".join([_format_stamp(p.stamp_ns), *(repr(float(v)) for v in (*p.xyz, *p.quat_xyzw))]) + "\n"
        for p in positions
    )


def write_tum(path: str | Path, positions: Iterable[StampedPose]) -> None:
    """Write stamped poses as a TUM file."""
    _write(Path(path), format_tum(positions))


def read_kitti(path: str | Path) -> np.ndarray:
    """N×4×4 poses of a KITTI poses file (line k: row-major 3×4 ``[R|t]`` of frame k)."""
    path = Path(path)
    rows = []
    for number, fields in _lines(path):
        try:
            if len(fields) != 12:
                raise ValueError(f"{len(fields)} numbers")
            row = np.array(fields, np.float64)
            if not np.all(np.isfinite(row)):
                raise ValueError("not finite")
        except ValueError as err:
            raise TrajectoryFileError(f"{path}:{number}: expected 12 numbers of a 3×4 [R|t] ({err})") from err
        rows.append(row)
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    if rows:
        poses[:, :3, :] = np.array(rows).reshape(-1, 3, 4)
    return poses


def write_kitti(path: str | Path, poses: np.ndarray) -> None:
    """Write N×4×4 (or N×3×4) poses as a KITTI poses file."""
    poses = np.asarray(poses, np.float64)
    if poses.ndim != 3 or poses.shape[1:] not in ((4, 4), (3, 4)):
        raise TrajectoryFileError(f"KITTI poses are N×4×4 or N×3×4 arrays, not {poses.shape}")
    _write(Path(path), "".join(" ".join(f"{v:.9e}" for v in pose[:3].ravel()) + "\n" for pose in poses))


def _write(path: Path, text: str) -> None:
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as err:
        raise TrajectoryFileError(
            f"cannot write {path} ({err}): check the folder exists and is writable"
        ) from err
