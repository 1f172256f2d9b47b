"""A bag's summary in the spirit of ``ros2 bag info``, plus the metadata version and recorded QoS."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

from ..types import ns_to_stamp
from .reader import BagReader


def _time(stamp_ns: int) -> str:
    """Log time as UTC date and as seconds: KITTI bags start at 0, i.e. at the epoch."""
    sec, nanosec = ns_to_stamp(stamp_ns)
    date = datetime.fromtimestamp(sec, tz=UTC).strftime("%Y-%m-%d %H:%M:%S")
    return f"{date}.{nanosec // 1_000_000:03d} UTC ({sec}.{nanosec:09d} s)"


def format_info(path: str | Path) -> str:
    """A multi-line description of the bag at ``path`` (folder, ``.db3`` or ``.mcap``)."""
    with BagReader(path) as bag:
        lines = [
            f"Path:              {bag.path}",
            f"Storage id:        {bag.storage}",
            f"Metadata version:  {bag.version}",
            f"Duration:          {bag.duration_s:.3f} s",
            f"Start:             {_time(bag.start_ns)}",
            f"End:               {_time(bag.end_ns)}",
            f"Messages:          {bag.message_count}",
        ]
        entries = [
            f"Topic: {t.name} | Type: {t.msgtype} | Count: {t.count} | QoS: {t.qos_text}"
            for t in sorted(bag.topics.values(), key=lambda t: t.name)
        ] or ["(no topics)"]
    label = "Topic information: "
    lines += [(label if i == 0 else " " * len(label)) + entry for i, entry in enumerate(entries)]
    return "\n".join(lines)
