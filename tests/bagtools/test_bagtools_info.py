from __future__ import annotations

from pathlib import Path

import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

from bagfactory import POSE_TOPIC, POSE_TYPE, TEXT_TOPIC, TEXT_TYPE, storage_file, write_bag
from visual_odom.bagtools import format_info
from visual_odom.errors import BagError


def test_info_lists_topics_types_counts_and_qos(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bag", version=9, storage=StoragePlugin.MCAP)
    text = format_info(storage_file(bag))
    assert f"Path:              {bag.resolve()}" in text
    assert "Storage id:        mcap" in text
    assert "Metadata version:  9" in text
    assert "Duration:          0.200 s" in text
    assert "Start:             2023-11-14 22:13:20.000 UTC (1700000000.000000000 s)" in text
    assert "End:               2023-11-14 22:13:20.200 UTC (1700000000.200000000 s)" in text
    assert "Messages:          4" in text
    assert (
        f"Topic information: Topic: {TEXT_TOPIC} | Type: {TEXT_TYPE} | Count: 1 | "
        "QoS: RELIABLE, VOLATILE, KEEP_LAST 10 (none recorded)"
    ) in text
    assert (
        f"Topic: {POSE_TOPIC} | Type: {POSE_TYPE} | Count: 3 | QoS: BEST_EFFORT, VOLATILE, KEEP_LAST 10"
        in text
    )


def test_info_of_an_empty_bag(tmp_path: Path) -> None:
    with Writer(tmp_path / "bag", version=9):
        pass
    text = format_info(tmp_path / "bag")
    assert "Messages:          0" in text
    assert "Duration:          0.000 s" in text
    assert "Topic information: (no topics)" in text


def test_info_of_a_missing_bag(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="does not exist"):
        format_info(tmp_path / "nope")
