"""The rclcpp and cv_bridge subset in one program of its own (its own main()), on the real bus."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from visual_odom.cpp import build_student

PROGRAM = r"""
#include <chrono>
#include <cstdio>
#include <cv_bridge/cv_bridge.h>
#include <std_msgs/msg/string.hpp>
#include "rclcpp/rclcpp.hpp"
using namespace std::chrono_literals;

#define CHECK(cond) std::printf("%s %s\n", (cond) ? "ok" : "FAILED", #cond)

int main(int argc, char** argv) {
  rclcpp::init(argc, argv);
  CHECK(rclcpp::ok());
  auto node = std::make_shared<rclcpp::Node>("subset_probe");
  CHECK(std::string(node->get_name()) == "subset_probe");
  CHECK(node->get_fully_qualified_name() == "/subset_probe");
  CHECK(node->declare_parameter<int>("answer", 1) == 42);  // --ros-args -p answer:=42
  CHECK(node->get_parameter("answer").as_int() == 42);
  CHECK(node->declare_parameter<std::string>("name", "x") == "x");

  std::vector<std::string> got;
  auto sub = node->create_subscription<std_msgs::msg::String>(
      "/subset_chatter", rclcpp::QoS(rclcpp::KeepLast(5)).reliable(),
      [&got](std_msgs::msg::String::UniquePtr msg) { got.push_back(msg->data); });
  auto pub = node->create_publisher<std_msgs::msg::String>("/subset_chatter", 5);
  int ticks = 0;
  auto timer = node->create_wall_timer(20ms, [&ticks](rclcpp::TimerBase& t) {
    if (++ticks == 3) t.cancel();
  });
  rclcpp::executors::SingleThreadedExecutor executor;
  executor.add_node(node);
  auto deadline = std::chrono::steady_clock::now() + 10s;
  while (pub->get_subscription_count() == 0 && std::chrono::steady_clock::now() < deadline) {
    executor.spin_once(10ms);
  }
  CHECK(sub->get_publisher_count() == 1 && node->count_publishers("/subset_chatter") == 1);
  std_msgs::msg::String hello;
  hello.data = "hello";
  pub->publish(hello);
  auto unique = std::make_unique<std_msgs::msg::String>();
  unique->data = "again";
  pub->publish(std::move(unique));
  while (got.size() < 2 && std::chrono::steady_clock::now() < deadline) executor.spin_once();
  CHECK(got.size() == 2 && got[0] == "hello" && got[1] == "again");
  auto until = std::chrono::steady_clock::now() + 200ms;
  while (std::chrono::steady_clock::now() < until) executor.spin_once(10ms);
  CHECK(ticks == 3 && timer->is_canceled());
  CHECK(pub->wait_for_all_acked(std::chrono::milliseconds(1000)));

  rclcpp::Time t(1, 500000000u);
  builtin_interfaces::msg::Time stamp = t;
  CHECK(stamp.sec == 1 && stamp.nanosec == 500000000u && rclcpp::Time(stamp).seconds() == 1.5);
  CHECK((t + rclcpp::Duration(250ms)).nanoseconds() == 1750000000LL);
  CHECK((t - rclcpp::Time(1, 0)).seconds() == 0.5);
  CHECK(node->now().seconds() > 1.7e9);
  rmw_qos_profile_t sensor = rclcpp::SensorDataQoS().get_rmw_qos_profile();
  CHECK(sensor.reliability == RMW_QOS_POLICY_RELIABILITY_BEST_EFFORT && sensor.depth == 5);
  rmw_qos_profile_t latched = rclcpp::QoS(1).transient_local().get_rmw_qos_profile();
  CHECK(latched.durability == RMW_QOS_POLICY_DURABILITY_TRANSIENT_LOCAL && latched.depth == 1);

  cv::Mat bgr(4, 6, CV_8UC3, cv::Scalar(10, 20, 30));
  std_msgs::msg::Header header;
  header.frame_id = "cam";
  sensor_msgs::msg::Image::SharedPtr msg = cv_bridge::CvImage(header, "bgr8", bgr).toImageMsg();
  CHECK(msg->encoding == "bgr8" && msg->width == 6 && msg->height == 4 && msg->step == 18);
  CHECK(msg->header.frame_id == "cam");
  cv::Mat rgb = cv_bridge::toCvCopy(msg, "rgb8")->image;
  CHECK(rgb.at<cv::Vec3b>(0, 0) == cv::Vec3b(30, 20, 10));
  cv::Mat gray = cv_bridge::toCvCopy(*msg, "mono8")->image;
  CHECK(gray.type() == CV_8UC1 && gray.cols == 6);
  cv_bridge::CvImageConstPtr shared = cv_bridge::toCvShare(msg);
  CHECK(shared->image.data == msg->data.data());  // no conversion: the message's own bytes
  bool threw = false;
  try { cv_bridge::toCvCopy(msg, "yuv422"); } catch (const cv_bridge::Exception&) { threw = true; }
  CHECK(threw);

  RCLCPP_INFO(node->get_logger(), "answer %d", 42);
  RCLCPP_WARN_STREAM(node->get_logger(), "stream " << 1.5);
  RCLCPP_DEBUG(node->get_logger(), "hidden");
  for (int i = 0; i < 3; ++i) RCLCPP_INFO_ONCE(node->get_logger(), "once");
  rclcpp::shutdown();
  CHECK(!rclcpp::ok());
  return 0;
}
"""


@pytest.fixture(scope="module")
def program(tmp_path_factory: pytest.TempPathFactory) -> Path:
    source = tmp_path_factory.mktemp("subset") / "subset.cpp"
    source.write_text(PROGRAM)
    return build_student(source, on_line=lambda _: None).executable


def test_every_check_of_the_subset_passes(program: Path) -> None:
    result = subprocess.run(
        [program, "--ros-args", "-p", "answer:=42"], capture_output=True, text=True, timeout=60, check=False
    )
    assert result.returncode == 0, result.stdout + result.stderr
    checks = [line for line in result.stdout.splitlines() if line.startswith(("ok ", "FAILED "))]
    assert len(checks) == 23 and all(line.startswith("ok ") for line in checks), result.stdout


def test_logging_goes_out_in_rclcpp_format(program: Path) -> None:
    result = subprocess.run(
        [program, "--ros-args", "-p", "answer:=42"], capture_output=True, text=True, timeout=60, check=False
    )
    assert "rcl" not in result.stderr  # no complaint from rcl at shutdown
    lines = [line.split("] ", 2) for line in result.stderr.splitlines()]
    assert [(level, rest) for level, _, rest in lines] == [
        ("[INFO", "[subset_probe]: answer 42"),
        ("[WARN", "[subset_probe]: stream 1.5"),
        ("[INFO", "[subset_probe]: once"),
    ]
