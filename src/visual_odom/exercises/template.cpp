// Visual 3D Odometry — your starting file (C++, HAL).
//
// Run it:  visual-odom run template.cpp --bag BAG   (or --video FILE)
//
// Coordinates: camera 0's optical frame at frame 0 (x right, y down, z forward, metres), the
// frame of WebGUI::get_gt(). The loop runs at 50 Hz and frames come at 10 Hz:
// get_frame_index() tells a new frame from one you already processed.
#include <opencv2/opencv.hpp>
#include <vector>

#include "Frequency.hpp"
#include "WebGUI.hpp"

void exercise() {
  cv::Mat K = WebGUI::get_camera_matrix();  // 3×3 CV_64F intrinsics of the input camera
  int64_t last_frame = -1;
  Frequency freq = Frequency();
  while (true) {
    cv::Mat image = WebGUI::get_image();
    if (!image.empty() && WebGUI::get_frame_index() != last_frame) {
      last_frame = WebGUI::get_frame_index();

      // --- your odometry goes here: track features, estimate the motion, integrate it
      std::vector<double> position{0.0, 0.0, 0.0};

      WebGUI::show_image(image);
      WebGUI::show_estimated_point(position);
    }
    freq.tick();
  }
}
