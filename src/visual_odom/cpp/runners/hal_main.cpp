// Runner of a HAL exercise: the student's file (VISUAL_ODOM_STUDENT_FILE) defines `void exercise()`;
// this supplies main(). rclcpp is initialised, as importing WebGUI does in Python.
#include <cstdio>
#include <exception>

#include "rclcpp/rclcpp.hpp"

// As the exercise's own runner: the skeleton writes `create_wall_timer(100ms, ...)` as it is.
using namespace std::chrono_literals;  // NOLINT

#include VISUAL_ODOM_STUDENT_FILE

int main(int argc, char** argv) {
  std::setvbuf(stdout, nullptr, _IOLBF, 0);  // line by line to the runtime's console
  try {
    rclcpp::init(argc, argv);
    exercise();
  } catch (const std::exception& err) {
    std::fflush(stdout);
    std::fprintf(stderr, "exercise() ended with an uncaught exception: %s\n", err.what());
    rclcpp::shutdown();
    return 1;
  }
  rclcpp::shutdown();
  return 0;
}
