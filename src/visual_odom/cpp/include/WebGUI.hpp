// The exercise's HAL for C++: `#include "WebGUI.hpp"`. A thin client of the runtime's ROS 2 topics
// (its own node, "webgui_hal", in your process), with the Python HAL's semantics.
//
// Coordinates: camera 0's optical frame at frame 0 (x right, y down, z forward, metres).
// The loop runs faster (50 Hz) than frames arrive (10 Hz): compare get_frame_index() with the
// last one you processed to skip repeats.
#ifndef VISUAL_ODOM_WEBGUI_HPP_
#define VISUAL_ODOM_WEBGUI_HPP_

#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

namespace WebGUI {

/// The newest frame, a BGR CV_8UC3 copy at native size (yours to modify); empty before the first.
cv::Mat get_image();
/// Number of the frame get_image() last returned (0, 1, 2, … in arrival order; -1 before any).
int64_t get_frame_index();
/// Header stamp, in seconds, of the frame get_image() last returned (NaN before any).
double get_image_stamp();
/// {x, y, z} ground truth of the frame get_image() last returned; empty without ground truth (video).
std::vector<double> get_gt();
/// The 3×3 CV_64F camera matrix K of the input frames (waits up to 5 s for the runtime's camera_info).
cv::Mat get_camera_matrix();
/// Show a gray (CV_8UC1) or BGR (CV_8UC3) image, or a float one (CV_32F/CV_64F, 1 or 3 channels)
/// with values in [0, 1], as the debug image.
void show_image(const cv::Mat& image);
/// Your estimate {x, y, z} for the frame get_image() last returned (std::invalid_argument if not 3
/// finite numbers).
void show_estimated_point(const std::vector<double>& point);
/// Your estimate as a 4×4 (or 3×4) [R|t], the camera's pose in camera 0's frame, for the frame
/// get_image() last returned: its position counts as show_estimated_point, its orientation lets
/// `eval` report rotation errors (an addition to the exercise API).
void show_estimated_pose(const cv::Mat& pose);

}  // namespace WebGUI

#endif  // VISUAL_ODOM_WEBGUI_HPP_
