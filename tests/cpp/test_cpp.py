"""C++ exercises end to end: the real g++, the wheels' rcl, real bags and videos on the real bus."""

from __future__ import annotations

import json
import os
import re
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import SharedMemoryWatch, run_cli, start_cli, stop_cli, wait_until
from visual_odom.bundled import EXERCISES
from visual_odom.cpp import build_student

pytestmark = pytest.mark.slow


def _tum(path: Path) -> np.ndarray:
    return np.loadtxt(path, ndmin=2)


HAL_RECORDING_FRAMES = r"""
#include <cmath>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>
#include "WebGUI.hpp"
#include "Frequency.hpp"

static std::string rejects(void (*call)()) {
  try { call(); } catch (const std::invalid_argument& err) { return err.what(); }
  return "accepted";
}

static void write_report(const std::vector<long>& seen, const std::vector<std::string>& shapes,
                         bool empty_truth_before_frames) {
  cv::Mat K = WebGUI::get_camera_matrix();
  std::ofstream out("seen.json");
  out.precision(17);
  out << "{\"seen\": [";
  for (size_t i = 0; i < seen.size(); ++i) out << (i ? ", " : "") << seen[i];
  out << "], \"shape\": \"" << shapes.back() << "\", \"K\": [";
  for (int i = 0; i < 9; ++i) out << (i ? ", " : "") << K.at<double>(i / 3, i % 3);
  out << "], \"K_type_ok\": " << (K.type() == CV_64F && K.rows == 3 && K.cols == 3 ? "true" : "false");
  out << ", \"stamp\": " << WebGUI::get_image_stamp();
  out << ", \"empty_before\": " << (empty_truth_before_frames ? "true" : "false");
  out << ", \"rejects\": [\"" << rejects([] { WebGUI::show_estimated_point({1.0, 2.0}); }) << "\", \""
      << rejects([] { WebGUI::show_estimated_point({1.0, NAN, 2.0}); }) << "\", \""
      << rejects([] { WebGUI::show_estimated_pose(cv::Mat::eye(3, 3, CV_64F)); }) << "\", \""
      << rejects([] { WebGUI::show_image(cv::Mat(4, 4, CV_32F, cv::Scalar(2.0))); }) << "\", \""
      << rejects([] { Frequency().tick(-1); }) << "\"]}";
}

void exercise() {
  std::vector<long> seen;
  std::vector<std::string> shapes;
  bool empty_truth_before_frames = WebGUI::get_gt().empty() && WebGUI::get_frame_index() == -1;
  while (true) {
    cv::Mat image = WebGUI::get_image();
    if (image.empty() || (!seen.empty() && WebGUI::get_frame_index() == seen.back())) continue;
    seen.push_back(WebGUI::get_frame_index());
    shapes.push_back(std::to_string(image.rows) + "x" + std::to_string(image.cols) + "x" +
                     std::to_string(image.channels()) + (image.type() == CV_8UC3 ? " CV_8UC3" : " other"));
    std::vector<double> gt = WebGUI::get_gt();
    WebGUI::show_image(image);
    // before the last estimate: the run ends (and stops this process) once every frame has one
    if (seen.size() == 20) write_report(seen, shapes, empty_truth_before_frames);
    WebGUI::show_estimated_point(gt);
  }
}
"""


def test_hal_in_lockstep_gets_every_frame_once_and_pairs_ground_truth(
    kitti_bag: Path, tmp_path: Path
) -> None:
    student = tmp_path / "exercise.cpp"
    student.write_text(HAL_RECORDING_FRAMES)
    result = run_cli("run", student, "--bag", kitti_bag, "--lockstep", "--no-gui", "--out", tmp_path / "out")
    assert result.returncode == 0, result.stdout + result.stderr
    seen = json.loads((tmp_path / "seen.json").read_text())  # written in the file's own folder
    assert seen["seen"] == list(range(20))
    assert seen["shape"] == "376x1241x3 CV_8UC3" and seen["K_type_ok"] and seen["empty_before"]
    np.testing.assert_allclose(seen["K"], [718.856, 0, 607.1928, 0, 718.856, 185.2157, 0, 0, 1])
    too_few, non_finite, not_4x4, float_range, bad_rate = seen["rejects"]
    assert "exactly 3 values" in too_few and "non-finite" in non_finite and "4×4 or 3×4" in not_4x4
    assert "[0, 1]" in float_range and "positive rate" in bad_rate
    summary = json.loads((tmp_path / "out" / "run.json").read_text())
    assert summary["frames_published"] == 20 and summary["frames_with_estimate"] == 20
    estimated, truth = _tum(tmp_path / "out" / "estimated.tum"), _tum(tmp_path / "out" / "groundtruth.tum")
    assert estimated.shape == (20, 8)
    # get_gt() belongs to the frame get_image() returned: estimate == ground truth at every stamp
    np.testing.assert_allclose(estimated[:, :4], truth[:, :4], atol=1e-9)
    assert np.linalg.norm(truth[-1, 1:4]) > 1.0  # the car moved: a stale pairing would show
    assert seen["stamp"] == pytest.approx(truth[-1, 0], abs=1e-6)


@pytest.mark.parametrize("name", ["template.cpp", "ros2_direct_template.cpp", "reference.cpp"])
def test_bundled_cpp_files_run_on_a_bag_in_lockstep(name: str, kitti_bag: Path, tmp_path: Path) -> None:
    result = run_cli("run", EXERCISES / name, "--bag", kitti_bag, "--lockstep", "--no-gui", "--out", tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
    summary = json.loads((tmp_path / "run.json").read_text())
    assert summary["frames_published"] == 20 and summary["frames_with_estimate"] == 20
    assert summary["lockstep_timeouts"] == 0


@pytest.mark.parametrize("name", ["template.cpp", "ros2_direct_template.cpp", "reference.cpp"])
def test_bundled_cpp_files_run_on_a_video(name: str, video_file: Path, tmp_path: Path) -> None:
    result = run_cli(
        "run", EXERCISES / name, "--video", video_file, "--lockstep", "--no-gui", "--out", tmp_path
    )
    assert result.returncode == 0, result.stdout + result.stderr
    summary = json.loads((tmp_path / "run.json").read_text())
    assert summary["frames_published"] == 40 and summary["frames_with_estimate"] == 40
    assert summary["frames_with_ground_truth"] == 0
    if name == "reference.cpp":
        assert "no ground truth with this input: using --scale unit" in result.stdout


def test_eval_scores_the_cpp_reference_like_a_python_solution(kitti_bag: Path, tmp_path: Path) -> None:
    result = run_cli(
        "eval",
        kitti_bag,
        "--solution",
        EXERCISES / "reference.cpp",
        "--json",
        tmp_path / "m.json",
        "--out",
        tmp_path / "out",
    )
    assert result.returncode == 0, result.stdout + result.stderr
    metrics = json.loads((tmp_path / "m.json").read_text())
    assert metrics["frames_estimated"] == 20
    assert metrics["ate_sim3_rmse_m"] < 0.1  # 20 frames, 14 m of road, ground-truth scale
    assert "ate_sim3_rmse_m" in result.stdout
    (estimated,) = (tmp_path / "out").glob("estimated*.tum")
    quaternions = _tum(estimated)[:, 4:]
    assert np.abs(quaternions[-1, :3]).max() > 1e-3  # it publishes its orientation (show_estimated_pose)


# As tests/runtime/test_frames_ahead.py's HAL student: 30 ms a frame, each frame asked for twice,
# no estimate for frames 3 and 18.
HAL_SEEING_FRAMES = r"""
#include <chrono>
#include <fstream>
#include <thread>
#include <vector>
#include "WebGUI.hpp"

void exercise() {
  std::vector<long> seen, again;
  while (seen.size() < 20) {
    cv::Mat image = WebGUI::get_image();
    if (image.empty() || (!seen.empty() && WebGUI::get_frame_index() == seen.back())) continue;
    seen.push_back(WebGUI::get_frame_index());
    WebGUI::get_image();
    again.push_back(WebGUI::get_frame_index());
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
    std::ofstream out("seen.json");
    out << "{\"seen\": [";
    for (size_t i = 0; i < seen.size(); ++i) out << (i ? ", " : "") << seen[i];
    out << "], \"again\": [";
    for (size_t i = 0; i < again.size(); ++i) out << (i ? ", " : "") << again[i];
    out << "]}";
    out.close();
    if (seen.back() != 3 && seen.back() != 18) WebGUI::show_estimated_point(WebGUI::get_gt());
  }
}
"""


def test_eval_sends_a_cpp_hal_student_its_frames_as_lockstep_shows_them(
    kitti_bag: Path, tmp_path: Path
) -> None:
    student = tmp_path / "exercise.cpp"
    student.write_text(HAL_SEEING_FRAMES)
    result = run_cli(
        "eval", kitti_bag, "--solution", student, "--frame-timeout", "2", "--json", tmp_path / "m.json"
    )
    assert result.returncode == 1, result.stdout + result.stderr  # frames 3 and 18 have no estimate
    seen = json.loads((tmp_path / "seen.json").read_text())
    assert seen["seen"] == list(range(20)) and seen["again"] == seen["seen"]
    metrics = json.loads((tmp_path / "m.json").read_text())
    assert metrics["frames_estimated"] == 18 and metrics["ate_sim3_rmse_m"] < 1e-6  # its own ground truth


EXERCISE_SKELETON = """\
#ifndef USER_NODE
#define USER_NODE

#include "rclcpp/rclcpp.hpp"

class UserNode : public rclcpp::Node
{
public:
  UserNode() : Node("user_node")
  {
    timer_ = create_wall_timer(100ms, std::bind(&UserNode::control_cycle, this));
  }

  void control_cycle()
  {
    RCLCPP_INFO(get_logger(), "control cycle %d", ++cycles_);
  }

private:
  rclcpp::TimerBase::SharedPtr timer_;
  int cycles_ = 0;
};

#endif
"""


def test_the_exercise_text_user_node_skeleton_compiles_and_spins(kitti_bag: Path, tmp_path: Path) -> None:
    student = tmp_path / "user_node.cpp"
    student.write_text(EXERCISE_SKELETON)
    result = run_cli("run", student, "--bag", kitti_bag, "--no-gui")
    assert result.returncode == 0, result.stdout + result.stderr
    assert re.search(r"\[INFO\] \[\d+\.\d{9}\] \[user_node\]: control cycle 5\b", result.stdout), (
        result.stdout
    )


TYPICAL_NODE = r"""
#ifndef USER_NODE
#define USER_NODE
#include <cstdio>
#include <functional>
#include <cv_bridge/cv_bridge.h>
#include <geometry_msgs/msg/point_stamped.hpp>
#include <geometry_msgs/msg/pose_stamped.hpp>
#include <sensor_msgs/msg/camera_info.hpp>
#include <sensor_msgs/msg/image.hpp>
#include "rclcpp/rclcpp.hpp"
using std::placeholders::_1;

class UserNode : public rclcpp::Node {
 public:
  UserNode() : Node("student_odometry") {
    gain_ = declare_parameter<double>("gain", 1.0);
    images_ = create_subscription<sensor_msgs::msg::Image>(
        "/visual_odom/image_raw", 10, std::bind(&UserNode::on_image, this, _1));
    shared_ = create_subscription<sensor_msgs::msg::Image>(
        "/visual_odom/image_raw", rclcpp::QoS(10).reliable(),
        [this](sensor_msgs::msg::Image::ConstSharedPtr msg) {
          cv_bridge::CvImageConstPtr view = cv_bridge::toCvShare(msg, "bgr8");
          if (view->image.type() == CV_8UC3) ++const_shared_;
          cv::Mat gray = cv_bridge::toCvCopy(msg, "mono8")->image;
          if (gray.type() == CV_8UC1 && gray.cols == static_cast<int>(msg->width)) ++gray_;
        });
    truth_ = create_subscription<geometry_msgs::msg::PoseStamped>(
        "/kitti/gt/pose", rclcpp::SensorDataQoS(), std::bind(&UserNode::on_truth, this, _1));
    info_ = create_subscription<sensor_msgs::msg::CameraInfo>(
        "/visual_odom/camera_info", rclcpp::QoS(rclcpp::KeepLast(1)).reliable().transient_local(),
        [this](const sensor_msgs::msg::CameraInfo::SharedPtr msg) { fx_ = msg->k[0]; });
    points_ = create_publisher<geometry_msgs::msg::PointStamped>("/webgui/estimated_point", 10);
    timer_ = create_wall_timer(std::chrono::milliseconds(50), [this]() { ++ticks_; });
    RCLCPP_INFO_STREAM(get_logger(),
                       "node " << get_name() << " up at " << now().seconds() << " gain " << gain_);
  }
  ~UserNode() override {
    std::printf("counts images=%d const_shared=%d gray=%d truth=%d fx=%.3f ticks>0=%d\n",
                images_seen_, const_shared_, gray_, truth_seen_, fx_, ticks_ > 0);
  }

 private:
  void on_image(const sensor_msgs::msg::Image::SharedPtr msg) {
    ++images_seen_;
    geometry_msgs::msg::PointStamped estimate;
    estimate.header.stamp = msg->header.stamp;
    estimate.header.frame_id = "world";
    estimate.point.x = gain_ * images_seen_;
    points_->publish(estimate);
  }
  void on_truth(const geometry_msgs::msg::PoseStamped& msg) { ++truth_seen_; (void)msg; }

  rclcpp::Subscription<sensor_msgs::msg::Image>::SharedPtr images_, shared_;
  rclcpp::Subscription<geometry_msgs::msg::PoseStamped>::SharedPtr truth_;
  rclcpp::Subscription<sensor_msgs::msg::CameraInfo>::SharedPtr info_;
  rclcpp::Publisher<geometry_msgs::msg::PointStamped>::SharedPtr points_;
  rclcpp::TimerBase::SharedPtr timer_;
  double gain_ = 0, fx_ = 0;
  int images_seen_ = 0, const_shared_ = 0, gray_ = 0, truth_seen_ = 0, ticks_ = 0;
};
#endif
"""


def test_a_typical_student_node_gets_every_frame_through_each_callback_form(
    kitti_bag: Path, tmp_path: Path
) -> None:
    student = tmp_path / "node.cpp"
    student.write_text(TYPICAL_NODE)
    result = run_cli(
        "run",
        student,
        "--bag",
        kitti_bag,
        "--lockstep",
        "--no-gui",
        "--out",
        tmp_path / "out",
        "--",
        "--ros-args",
        "-p",
        "gain:=2.5",
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "[student_odometry]: node student_odometry up at" in result.stdout and "gain 2.5" in result.stdout
    counts = re.search(
        r"counts images=(\d+) const_shared=(\d+) gray=(\d+) truth=(\d+) fx=([\d.]+) ticks>0=1", result.stdout
    )
    assert counts is not None, result.stdout
    images, const_shared, gray, truth, fx = counts.groups()
    assert images == const_shared == gray == "20"
    assert int(truth) > 0 and float(fx) == pytest.approx(
        718.856
    )  # BEST_EFFORT ground truth; latched intrinsics
    estimated = _tum(tmp_path / "out" / "estimated.tum")
    np.testing.assert_allclose(estimated[:, 1], 2.5 * np.arange(1, 21))


@pytest.mark.parametrize(
    ("source", "expected"),
    [
        (
            '#include "WebGUI.hpp"\nvoid exercise() {\n  int x = undefined_name;\n}\n',
            r"bad\.cpp:3:11: error: .*undefined_name",
        ),
        (
            '#include "rclcpp/rclcpp.hpp"\nclass UserNode : public rclcpp::Node {\n public:\n'
            '  UserNode() : Node("n") { create_service(); }\n};\n',
            r"bad\.cpp:4:28: error: .*create_service",
        ),
        ("int x = 1;\n", r"defines `void exercise\(\)`"),
    ],
    ids=["undeclared", "outside-the-subset", "no-entry-point"],
)
def test_a_compile_error_headless_is_the_compiler_output_and_exit_1(
    source: str, expected: str, kitti_bag: Path, tmp_path: Path
) -> None:
    student = tmp_path / "bad.cpp"
    student.write_text(source)
    result = run_cli("run", student, "--bag", kitti_bag, "--no-gui", "--out", tmp_path / "out")
    assert result.returncode == 1
    assert re.search(expected, result.stdout + result.stderr), result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("visual-odom: error: "), result.stderr
    assert not (tmp_path / "out").exists()  # nothing ran


def test_with_the_viewer_a_compile_error_goes_to_the_console_and_the_runtime_serves_on(
    kitti_bag: Path, tmp_path: Path
) -> None:
    from visual_odom.runtime.runtime import Runtime
    from visual_odom.sources import open_source

    student = tmp_path / "exercise.cpp"
    student.write_text('#include "WebGUI.hpp"\nvoid exercise() {\n  WebGUI::show_image(42);\n}\n')
    lines: list[str] = []
    runtime = Runtime(open_source(bag=kitti_bag), loop=True, student_path=student)
    runtime.add_console_listener(lines.append)
    try:
        runtime.start()
        assert any(re.search(r"exercise\.cpp:3:\d+: error", line) for line in lines), lines
        assert runtime.student_status().state == "could not start"  # issue 8: a build error is no crash
        assert wait_until(lambda: runtime.source_status().frame_index > 2)  # the source plays on
        student.write_text((EXERCISES / "template.cpp").read_text())  # fixed, then restarted from the page
        runtime.restart_student()
        assert runtime.student_status().state == "running"
        assert wait_until(lambda: bool(runtime.recorder.estimates), timeout=30)
    finally:
        runtime.close()


SEGFAULT = r"""
#include <cstdio>
#include "WebGUI.hpp"
#include "Frequency.hpp"
void exercise() {
  Frequency freq = Frequency();
  long last = -1;
  while (true) {
    cv::Mat image = WebGUI::get_image();
    if (!image.empty() && WebGUI::get_frame_index() != last) {
      last = WebGUI::get_frame_index();
      if (last >= 2) {  // (>=: a loaded machine may skip a frame at 5x rate)
        std::printf("about to crash\n");
        std::fflush(stdout);
        *static_cast<volatile int*>(nullptr) = 1;
      }
      WebGUI::show_estimated_point({0.0, 0.0, 0.0});
    }
    freq.tick();
  }
}
"""


def test_a_segfaulting_student_shows_as_crashed_and_the_runtime_keeps_serving(
    kitti_bag: Path, tmp_path: Path, cpp_build_cache: Path
) -> None:
    student = tmp_path / "crash.cpp"
    student.write_text(SEGFAULT)
    with SharedMemoryWatch(str(cpp_build_cache)) as watch:  # the student runs from the build cache
        result = run_cli(
            "run", student, "--bag", kitti_bag, "--rate", "5", "--no-gui", "--out", tmp_path / "out"
        )
    assert result.returncode == 1
    assert watch.seen and watch.left_behind() == []  # the runtime removed what the crash left
    assert "about to crash" in result.stdout
    assert "crash.cpp crashed (killed by SIGSEGV)" in result.stderr
    assert "the runtime keeps serving" in result.stderr
    summary = json.loads((tmp_path / "out" / "run.json").read_text())
    assert summary["frames_published"] == 20  # the source went on to the end
    # Frames 0 and 1 had estimates; what was still in flight when the process died may be lost.
    assert summary["frames_with_estimate"] <= 2


def test_a_second_build_hits_the_cache_until_the_file_or_its_header_changes(tmp_path: Path) -> None:
    (tmp_path / "helper.hpp").write_text("inline double step() { return 1.0; }\n")
    student = tmp_path / "exercise.cpp"
    student.write_text('#include "WebGUI.hpp"\n#include "helper.hpp"\nvoid exercise() { (void)step(); }\n')
    first = build_student(student, on_line=lambda _: None)
    started = time.monotonic()
    second = build_student(student, on_line=lambda _: None)
    assert not first.cached and second.cached and second.executable == first.executable
    assert time.monotonic() - started < 2.0
    (tmp_path / "helper.hpp").write_text("inline double step() { return 2.0; }\n")
    assert not build_student(student, on_line=lambda _: None).cached  # its own header changed
    student.write_text(student.read_text() + "// edited\n")
    assert not build_student(student, on_line=lambda _: None).cached


def test_a_rerun_of_an_unchanged_file_says_it_used_the_cache(kitti_bag: Path, tmp_path: Path) -> None:
    student = tmp_path / "exercise.cpp"
    student.write_text((EXERCISES / "template.cpp").read_text())
    first = run_cli("run", student, "--bag", kitti_bag, "--no-gui", "--rate", "10")
    second = run_cli("run", student, "--bag", kitti_bag, "--no-gui", "--rate", "10")
    assert first.returncode == second.returncode == 0, first.stdout + second.stdout
    assert re.search(r"compiled exercise\.cpp in \d+\.\d s", first.stdout)
    assert (
        "compiling" not in second.stdout and "exercise.cpp unchanged: using its cached build" in second.stdout
    )


TOPICS_PRINTER = r"""
#include <cstdio>
#include "visual_odom/topics.hpp"
int main() {
  for (const auto& t : visual_odom::topics::ALL) {
    rmw_qos_profile_t q = t.qos().get_rmw_qos_profile();
    std::printf("%s %s %s %s %zu\n", t.name, t.type,
                q.reliability == RMW_QOS_POLICY_RELIABILITY_RELIABLE ? "RELIABLE" : "BEST_EFFORT",
                q.durability == RMW_QOS_POLICY_DURABILITY_TRANSIENT_LOCAL ? "TRANSIENT_LOCAL" : "VOLATILE",
                q.depth);
  }
  std::printf("%s %s %d %g %lld\n", visual_odom::topics::WORLD_FRAME_ID, visual_odom::topics::CAMERA_FRAME_ID,
              visual_odom::topics::DEBUG_IMAGE_WIDTH, visual_odom::topics::LOOP_RATE_PERIOD_S,
              static_cast<long long>(visual_odom::topics::WENT_ON));
}
"""


def test_the_cpp_topics_are_those_of_topics_py(tmp_path: Path) -> None:
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from visual_odom.bus import topics

    student = tmp_path / "topics.cpp"
    student.write_text(TOPICS_PRINTER)
    printed = subprocess.run(
        [build_student(student, on_line=lambda _: None).executable],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.splitlines()
    reliability = {ReliabilityPolicy.RELIABLE: "RELIABLE", ReliabilityPolicy.BEST_EFFORT: "BEST_EFFORT"}
    durability = {DurabilityPolicy.TRANSIENT_LOCAL: "TRANSIENT_LOCAL", DurabilityPolicy.VOLATILE: "VOLATILE"}
    python = [
        f"{t.name} {t.type_name} {reliability[t.qos.reliability]} {durability[t.qos.durability]} "
        f"{t.qos.depth}"
        for t in vars(topics).values()
        if isinstance(t, topics.Topic)
    ]
    assert sorted(printed[:-1]) == sorted(python)
    frames = f"{topics.WORLD_FRAME_ID} {topics.CAMERA_FRAME_ID}"
    assert (
        printed[-1] == f"{frames} {topics.DEBUG_IMAGE_WIDTH} {topics.LOOP_RATE_PERIOD_S:g} {topics.WENT_ON}"
    )


def test_the_viewer_run_of_a_cpp_file_stops_cleanly(
    kitti_bag: Path, tmp_path: Path, cpp_build_cache: Path
) -> None:
    student = tmp_path / "exercise.cpp"
    student.write_text((EXERCISES / "template.cpp").read_text())
    runner = start_cli("run", student, "--bag", kitti_bag, "--loop", "--port", "18470")
    try:
        assert runner.stdout is not None
        assert any(line.startswith("visual-odom viewer: http://127.0.0.1:") for line in runner.stdout)
        assert wait_until(lambda: bool(_binaries_running_from(cpp_build_cache)), timeout=60)
    finally:
        code, _, err = stop_cli(runner)
    assert code == 0, err
    assert _binaries_running_from(cpp_build_cache) == []  # the student's binary stopped with the runtime


def _binaries_running_from(folder: Path) -> list[int]:
    """PIDs of processes whose executable lies under ``folder`` (the build cache)."""
    found = []
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and Path(os.readlink(proc / "exe")).is_relative_to(folder):
                found.append(int(proc.name))
        except OSError:
            pass
    return found


def test_frequency_tick_publishes_the_measured_loop_rate(kitti_bag: Path, tmp_path: Path, ros_node) -> None:  # type: ignore[no-untyped-def]
    from std_msgs.msg import Float32

    rates: list[float] = []
    ros_node.create_subscription(Float32, "/webgui/loop_rate", lambda msg: rates.append(msg.data), 10)
    result = run_cli("run", EXERCISES / "template.cpp", "--bag", kitti_bag, "--no-gui")
    assert result.returncode == 0, result.stdout + result.stderr
    assert wait_until(lambda: len(rates) >= 5)
    assert 40.0 < float(np.median(rates[2:])) <= 51.0  # the template's default 50 Hz
    # at most one message per LOOP_RATE_PERIOD_S (0.2 s), not one per tick: 20 frames at 10 Hz
    # take 2 s and more, so 100 and more ticks
    assert len(rates) < 50


def test_eval_passes_scale_to_the_cpp_files_that_read_it(tmp_path: Path) -> None:
    from visual_odom.evaluation.solutions import declares_option

    assert declares_option(EXERCISES / "reference.cpp", "--scale")  # std::strcmp(argv[i], "--scale")
    assert not declares_option(EXERCISES / "template.cpp", "--scale")
    commented = tmp_path / "commented.cpp"
    commented.write_text('// run with --scale gt\n/* "--scale" */\nvoid exercise() {}\n')
    assert not declares_option(commented, "--scale")
