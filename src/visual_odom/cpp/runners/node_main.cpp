// Runner of a ROS 2-direct exercise: the student's file (VISUAL_ODOM_STUDENT_FILE) defines
// `class UserNode : public rclcpp::Node`; this supplies main(): init, make the node, spin until the
// runtime stops it (SIGTERM) or the node calls rclcpp::shutdown().
#include <cstdio>
#include <exception>
#include <memory>

#include "rclcpp/rclcpp.hpp"

// As the exercise's own runner: the skeleton writes `create_wall_timer(100ms, ...)` as it is.
using namespace std::chrono_literals;  // NOLINT

#include VISUAL_ODOM_STUDENT_FILE

int main(int argc, char** argv) {
  std::setvbuf(stdout, nullptr, _IOLBF, 0);  // line by line to the runtime's console
  try {
    rclcpp::init(argc, argv);
    auto node = std::make_shared<UserNode>();
    rclcpp::spin(node);
  } catch (const std::exception& err) {
    std::fflush(stdout);
    std::fprintf(stderr, "UserNode ended with an uncaught exception: %s\n", err.what());
    rclcpp::shutdown();
    return 1;
  }
  rclcpp::shutdown();
  return 0;
}
