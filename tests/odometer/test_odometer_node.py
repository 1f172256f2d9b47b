"""``visual-odom odometer`` (``odometer_node``): real rclpy over loopback, real KITTI frames.

One recorded session feeds the fixture's frames, in lockstep, to three odometer nodes at once:
``mono_odometer`` (defaults) and ``odo_params`` (``--ros-args -p``) in this process, ``odo_flags``
(flags and ``--ros-args``) in a child process; the tests then check what each published.
``visual-odom run`` tests run the ROS 2-direct reference as a user would.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import rclpy
from rcl_interfaces.srv import GetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger

from conftest import KITTI_FIXTURE, run_cli, stop_cli, wait_until
from visual_odom.bundled import EXERCISES
from visual_odom.bus import topics
from visual_odom.bus.images import encode_image
from visual_odom.calibration import KITTI_EXERCISE_INTRINSICS
from visual_odom.geometry import rotation_from_quat_xyzw
from visual_odom.odometer import INFO, INFO_KEYS, NODE_NAME, ODOMETRY, POSE, RESET_SERVICE, OdometerNode
from visual_odom.runtime.runtime import camera_info_message
from visual_odom.trajectory.metrics import ate_sim3_rmse_m

REFERENCE_ROS2 = EXERCISES / "reference_ros2.py"
WAIT_S = 30.0

# The session's frames: fixture images 0-9, three black frames (the VO gets lost), images 13-18;
# ~/reset_pose is called on mono_odometer after frame RESET_AFTER.
BLACK = (10, 11, 12)
RESET_AFTER = 15
FRAMES = 19
FLAG_HEIGHT, PARAM_HEIGHT, DEFAULT_HEIGHT = 3.3, 3, 1.65
NODES = (NODE_NAME, "odo_params", "odo_flags")


def _topic(node: str, name: str) -> str:
    """``~/odometry`` of node ``node`` -> ``/node/odometry``."""
    return f"/{node}/{name.removeprefix('~/')}"


SESSION_DOMAIN = 101 + int(os.environ["ROS_DOMAIN_ID"]) % 100
"""The recorded session's nodes live on a domain of their own: the ``visual-odom run`` tests'
runtimes must not hear them."""


def _start_node(*args: str, domain: int | None = None) -> subprocess.Popen[str]:
    """``visual-odom odometer ARGS`` in a child process."""
    env = os.environ.copy()
    if domain is not None:
        env["ROS_DOMAIN_ID"] = str(domain)
    return subprocess.Popen(
        [sys.executable, "-m", "visual_odom.cli", "odometer", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


@dataclass
class Session:
    stamps: list[int]
    odometry: dict[str, dict[int, Any]]
    """node name -> stamp -> nav_msgs/Odometry"""
    poses: dict[str, dict[int, Any]]
    info: dict[str, dict[int, Any]]
    reset: Any
    """The Trigger response of ~/reset_pose."""
    flag_node_parameters: dict[str, Any]
    flag_node_exit: tuple[int, str, str]
    """Return code, stdout, stderr of the child process after SIGTERM."""
    lock: threading.Condition = field(default_factory=threading.Condition)


def _frames() -> list[tuple[int, np.ndarray]]:
    times = np.loadtxt(KITTI_FIXTURE / "times.txt")
    frames = []
    for i in range(FRAMES):
        image = cv2.imread(str(KITTI_FIXTURE / "image_0" / f"{i:06d}.png"), cv2.IMREAD_GRAYSCALE)
        if i in BLACK:
            image = np.zeros_like(image)
        frames.append((1_700_000_000_000_000_000 + round(times[i] * 1e9), image))
    return frames


def _spin(node: Node, context: Context) -> SingleThreadedExecutor:
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    threading.Thread(target=executor.spin, daemon=True).start()
    return executor


def _call(client: Any, request: Any) -> Any:
    assert client.wait_for_service(timeout_sec=WAIT_S), f"no service {client.srv_name}"
    done = threading.Event()
    future = client.call_async(request)
    future.add_done_callback(lambda _: done.set())
    assert done.wait(WAIT_S), f"no answer from {client.srv_name}"
    return future.result()


@pytest.fixture(scope="module")
def session() -> Iterator[Session]:
    child = _start_node(
        "--camera-height",
        str(FLAG_HEIGHT),
        "--ros-args",
        "-r",
        "__node:=odo_flags",
        "-p",
        "camera_height:=9.0",
        "-p",
        "odom_frame_id:=odom_flags",
        domain=SESSION_DOMAIN,
    )
    contexts, executors, nodes = [], [], []
    for args in ([], ["--ros-args", "-p", f"camera_height:={PARAM_HEIGHT}"], []):
        context = Context()
        rclpy.init(context=context, args=["test", *args], domain_id=SESSION_DOMAIN)
        contexts.append(context)
    default = OdometerNode(context=contexts[0])
    with_params = OdometerNode(context=contexts[1], node_name="odo_params")
    probe = rclpy.create_node("odometer_probe", context=contexts[2])
    probe.create_timer(0.05, lambda: None)  # wakes its executor, so entities made later join at once
    for node, context in ((default, contexts[0]), (with_params, contexts[1]), (probe, contexts[2])):
        nodes.append(node)
        executors.append(_spin(node, context))
    try:
        yield _record(probe, child)
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()
        for executor, node, context in zip(executors, nodes, contexts, strict=True):
            executor.shutdown(timeout_sec=2)
            node.destroy_node()
            rclpy.try_shutdown(context=context)


def _record(probe: Node, child: subprocess.Popen[str]) -> Session:
    frames = _frames()
    s = Session(
        [stamp for stamp, _ in frames],
        defaultdict(dict),
        defaultdict(dict),
        defaultdict(dict),
        None,
        {},
        (0, "", ""),
    )

    def keep(store: dict[str, dict[int, Any]], node: str):  # type: ignore[no-untyped-def]
        def callback(msg: Any) -> None:
            with s.lock:
                store[node][msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec] = msg
                s.lock.notify_all()

        return callback

    def keep_info(node: str):  # type: ignore[no-untyped-def]
        def callback(msg: Any) -> None:
            with s.lock:
                s.info[node][int(next(v.value for v in msg.values if v.key == "stamp_ns"))] = msg
                s.lock.notify_all()

        return callback

    subscriptions = []
    for node in NODES:
        subscriptions.append(
            probe.create_subscription(
                ODOMETRY.msg_type, _topic(node, ODOMETRY.name), keep(s.odometry, node), ODOMETRY.qos
            )
        )
        subscriptions.append(
            probe.create_subscription(POSE.msg_type, _topic(node, POSE.name), keep(s.poses, node), POSE.qos)
        )
        subscriptions.append(
            probe.create_subscription(INFO.msg_type, _topic(node, INFO.name), keep_info(node), INFO.qos)
        )
    images = topics.IMAGE_RAW.publisher(probe)
    camera_info = topics.CAMERA_INFO.publisher(probe)
    assert wait_until(
        lambda: (
            images.get_subscription_count() >= len(NODES)
            and all(sub.get_publisher_count() >= 1 for sub in subscriptions)
        ),
        timeout=WAIT_S,
    ), f"the odometer nodes did not come up: {child.poll() is not None and child.communicate()}"

    for i, (stamp, image) in enumerate(frames):
        images.publish(encode_image(image, stamp, topics.CAMERA_FRAME_ID))
        if i == 0:  # after the first frame: a node must hold frames until it has intrinsics
            camera_info.publish(camera_info_message(KITTI_EXERCISE_INTRINSICS))
        with s.lock:
            answered = s.lock.wait_for(
                lambda: all(
                    stamp in s.odometry[n] and stamp in s.info[n] and stamp in s.poses[n] for n in NODES
                ),
                timeout=WAIT_S,
            )
        assert answered, f"frame {i}: no odometry from {[n for n in NODES if stamp not in s.odometry[n]]}"
        if i == RESET_AFTER:
            s.reset = _call(probe.create_client(Trigger, _topic(NODE_NAME, RESET_SERVICE)), Trigger.Request())

    request = GetParameters.Request(names=["camera_height", "odom_frame_id", "scale"])
    values = _call(probe.create_client(GetParameters, "/odo_flags/get_parameters"), request).values
    s.flag_node_parameters = dict(
        zip(
            request.names,
            (values[0].double_value, values[1].string_value, values[2].string_value),
            strict=True,
        )
    )
    s.flag_node_exit = stop_cli(child)
    return s


def _info(msg: Any) -> dict[str, str]:
    return {v.key: v.value for v in msg.values}


def _positions(session: Session, node: str, frames: range) -> np.ndarray:
    p = [session.odometry[node][session.stamps[i]].pose.pose.position for i in frames]
    return np.array([[q.x, q.y, q.z] for q in p])


def test_info_carries_every_key_and_tells_good_frames_from_lost_ones(session: Session) -> None:
    infos = [session.info[NODE_NAME][stamp] for stamp in session.stamps]
    assert all(tuple(_info(msg)) == INFO_KEYS for msg in infos)
    for i in range(1, BLACK[0]):
        values = _info(infos[i])
        assert values["motion_estimate_valid"] == "true" and values["got_lost"] == "false", (i, values)
        assert int(values["num_inliers"]) >= 20 and int(values["num_matches"]) >= int(values["num_inliers"])
        assert float(values["runtime_ms"]) > 0 and infos[i].level == infos[i].OK
    for i in BLACK:
        values = _info(infos[i])
        assert values["got_lost"] == "true" and values["motion_estimate_valid"] == "false", (i, values)
        assert infos[i].level == infos[i].WARN
    recovered = _info(infos[BLACK[-1] + 1])
    assert recovered["got_lost"] == "false" and recovered["keyframe_changed"] == "true"
    assert _info(infos[BLACK[-1] + 2])["motion_estimate_valid"] == "true"


def test_twist_is_the_pose_change_over_the_stamp_difference(session: Session) -> None:
    odometry = session.odometry[NODE_NAME]
    first = odometry[session.stamps[0]].twist.twist
    assert [first.linear.x, first.linear.y, first.linear.z] == [0.0, 0.0, 0.0]
    for i in range(1, BLACK[0]):
        msg, before = odometry[session.stamps[i]], odometry[session.stamps[i - 1]]
        assert msg.header.frame_id == topics.WORLD_FRAME_ID and msg.child_frame_id == topics.CAMERA_FRAME_ID
        v = msg.twist.twist.linear
        dt = (session.stamps[i] - session.stamps[i - 1]) / 1e9
        moved = _positions(session, NODE_NAME, range(i - 1, i + 1))
        assert np.linalg.norm([v.x, v.y, v.z]) * dt == pytest.approx(
            np.linalg.norm(moved[1] - moved[0]), rel=1e-6
        )
        assert 3.0 < v.z < 15.0, (i, v)  # forward (optical z) at a KITTI car's speed, m/s
        w = msg.twist.twist.angular
        assert np.linalg.norm([w.x, w.y, w.z]) < 0.2  # rad/s: the car drives straight here
        assert before.pose.pose.position.z < msg.pose.pose.position.z
    for i in BLACK:
        assert odometry[session.stamps[i]].twist.twist.linear.z == 0.0


def test_reset_pose_brings_the_pose_back_to_the_origin(session: Session) -> None:
    assert session.reset.success
    before = _positions(session, NODE_NAME, range(RESET_AFTER, RESET_AFTER + 1))[0]
    assert np.linalg.norm(before) > 5.0
    after = session.poses[NODE_NAME][session.stamps[RESET_AFTER + 1]].pose
    assert [after.position.x, after.position.y, after.position.z] == [0.0, 0.0, 0.0]
    assert [after.orientation.x, after.orientation.y, after.orientation.z, after.orientation.w] == [
        0.0,
        0.0,
        0.0,
        1.0,
    ]
    moved = _positions(session, NODE_NAME, range(RESET_AFTER + 2, FRAMES))
    assert 0.0 < moved[0][2] < 2.0 and moved[-1][2] > moved[0][2]  # moving forward again, from the origin
    other = _positions(session, "odo_params", range(RESET_AFTER + 1, RESET_AFTER + 2))[0]
    assert np.linalg.norm(other) > 5.0  # only the node that was asked starts over


def test_flags_and_ros_args_set_parameters_and_camera_height_scales_linearly(session: Session) -> None:
    frames = range(BLACK[0])
    default = _positions(session, NODE_NAME, frames)
    assert np.linalg.norm(default[-1]) > 5.0
    # --ros-args -p camera_height:=3 (an integer for a decimal parameter is fine)
    np.testing.assert_allclose(
        _positions(session, "odo_params", frames),
        default * PARAM_HEIGHT / DEFAULT_HEIGHT,
        rtol=1e-6,
        atol=1e-9,
    )
    # --camera-height 3.3 wins over --ros-args -p camera_height:=9.0; the flag is the ROS parameter
    np.testing.assert_allclose(
        _positions(session, "odo_flags", frames), default * FLAG_HEIGHT / DEFAULT_HEIGHT, rtol=1e-6, atol=1e-9
    )
    assert session.flag_node_parameters == {
        "camera_height": FLAG_HEIGHT,
        "odom_frame_id": "odom_flags",
        "scale": "ground",
    }
    assert all(msg.header.frame_id == "odom_flags" for msg in session.odometry["odo_flags"].values())
    assert all(msg.header.frame_id == "odom_flags" for msg in session.poses["odo_flags"].values())


def test_the_node_process_logs_a_lost_episode_once_and_stops_cleanly_on_sigterm(session: Session) -> None:
    code, _, stderr = session.flag_node_exit
    assert code == 0, stderr
    assert stderr.count("lost track") == 1, stderr  # three lost frames, one episode
    assert stderr.count("tracking again") == 1, stderr
    assert "Traceback" not in stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--camera-height", "-1"], "parameter camera_height must be positive, not -1.0"),
        (["--ros-args", "-p", "max_features:=many"], "parameter max_features must be an integer, not 'many'"),
        (["--scale", "metric"], "argument --scale: invalid choice: 'metric'"),
        (["--ros-args", "-p"], "bad --ros-args"),
    ],
    ids=["negative-flag", "wrong-type-ros-arg", "unknown-scale", "malformed-ros-args"],
)
def test_bad_parameters_are_one_line_and_exit_1(args: list[str], message: str) -> None:
    result = _start_node(*args)
    _, err = result.communicate(timeout=WAIT_S)
    assert result.returncode == 1, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("visual-odom: error: "), err
    assert message in lines[0]


@pytest.mark.slow
def test_visual_odom_odometer_hands_its_arguments_to_the_node() -> None:
    result = run_cli("odometer", "--camera-height", "-1", timeout=WAIT_S)
    assert result.returncode == 1 and "parameter camera_height must be positive" in result.stderr, (
        result.stderr
    )
    result = run_cli("odometer", "--help", timeout=WAIT_S)
    assert result.returncode == 0 and "--camera-height" in result.stdout, result.stderr


def _run_reference(
    tmp_path: Path, *source: object, node_args: tuple[str, ...] = ()
) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    out = tmp_path / "out"
    result = run_cli(
        "run",
        REFERENCE_ROS2,
        *source,
        "--lockstep",
        "--no-gui",
        "--out",
        out,
        *(("--", *node_args) if node_args else ()),
    )
    assert result.returncode == 0, result.stdout + result.stderr
    summary = json.loads((out / "run.json").read_text())
    return summary, _tum(out / "estimated.tum"), _tum(out / "groundtruth.tum")


def _tum(path: Path) -> np.ndarray:
    text = path.read_text()
    return np.loadtxt(path, ndmin=2) if text.strip() else np.empty((0, 8))


def test_reference_ros2_with_gt_scale_estimates_every_frame_close_to_the_ground_truth(
    kitti_bag: Path, tmp_path: Path
) -> None:
    summary, estimated, truth = _run_reference(tmp_path, "--bag", kitti_bag, node_args=("--scale", "gt"))
    assert summary["frames_published"] == 20 and summary["frames_with_estimate"] == 20
    assert len(estimated) == len(truth) == 20
    np.testing.assert_array_equal(estimated[:, 0], truth[:, 0])
    assert ate_sim3_rmse_m(estimated[:, 1:4], truth[:, 1:4]) < 0.15
    # gt scale: true lengths, so no alignment is needed for the end point (16 m from the start)
    assert np.linalg.norm(estimated[-1, 1:4] - truth[-1, 1:4]) < 1.0
    # orientations came on /webgui/estimated_pose: the last one within 2° of the truth
    relative = rotation_from_quat_xyzw(estimated[-1, 4:]).T @ rotation_from_quat_xyzw(truth[-1, 4:])
    assert np.degrees(np.arccos(np.clip((np.trace(relative) - 1) / 2, -1, 1))) < 2.0  # the truth turned 2.6°
    assert not np.allclose(estimated[-1, 4:], [0, 0, 0, 1])


def test_reference_ros2_runs_on_video_with_the_runtimes_intrinsics(video_file: Path, tmp_path: Path) -> None:
    summary, estimated, truth = _run_reference(tmp_path, "--video", video_file)
    assert summary["frames_published"] == 40 and summary["frames_with_estimate"] == 40
    assert len(truth) == 0
    forward = estimated[:, 3]
    assert forward[-1] > 10.0 and np.all(np.diff(forward) >= 0)  # ground-plane scale: metres, forward
