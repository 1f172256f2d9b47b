// Reference solution (C++, HAL): the exercise's textbook monocular pipeline in OpenCV —
// Shi-Tomasi corners -> pyramidal Lucas-Kanade -> RANSAC essential matrix -> recoverPose ->
// integration, with the scale of each step taken from the ground truth.
//
//     visual-odom run reference.cpp --bag BAG [-- --scale gt|unit]
//     visual-odom eval BAG --solution reference.cpp
//
// --scale gt    each step as long as the ground truth's (the classroom standard; default)
// --scale unit  each step of length 1 (the exercise text's baseline; also without ground truth)
//
// It defines its own main() (to read --scale); a plain HAL file defines `void exercise()` instead.
#include <cmath>
#include <cstdio>
#include <cstring>
#include <opencv2/opencv.hpp>
#include <string>
#include <vector>

#include "Frequency.hpp"
#include "WebGUI.hpp"

namespace {

constexpr int kMaxCorners = 3000;
constexpr int kMinTracked = 1500;  // fewer tracks than this: detect afresh
constexpr double kMinStep = 0.05;  // metres: below this the car stands still and the step is noise

std::vector<cv::Point2f> detect(const cv::Mat& gray) {
  std::vector<cv::Point2f> corners;
  cv::goodFeaturesToTrack(gray, corners, kMaxCorners, 0.01, 7.0);
  return corners;
}

/// Track `prev_points` from `prev` into `gray` with pyramidal LK; keeps the pairs found.
void track(const cv::Mat& prev, const cv::Mat& gray, std::vector<cv::Point2f>* prev_points,
           std::vector<cv::Point2f>* points) {
  std::vector<uchar> status;
  std::vector<float> error;
  cv::calcOpticalFlowPyrLK(prev, gray, *prev_points, *points, status, error, cv::Size(21, 21), 3,
                           cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01));
  size_t kept = 0;
  for (size_t i = 0; i < status.size(); ++i) {
    const cv::Point2f& p = (*points)[i];
    if (status[i] && p.x >= 0 && p.y >= 0 && p.x < gray.cols && p.y < gray.rows) {
      (*prev_points)[kept] = (*prev_points)[i];
      (*points)[kept] = p;
      ++kept;
    }
  }
  prev_points->resize(kept);
  points->resize(kept);
}

void run(bool gt_scale) {
  cv::Mat K = WebGUI::get_camera_matrix();
  Frequency freq = Frequency();
  cv::Mat R_w = cv::Mat::eye(3, 3, CV_64F), t_w = cv::Mat::zeros(3, 1, CV_64F);  // camera in camera 0's frame
  cv::Mat prev;
  std::vector<cv::Point2f> prev_points;
  std::vector<double> prev_truth;
  int64_t last = -1;
  bool checked_truth = false;
  while (true) {
    cv::Mat image = WebGUI::get_image();
    if (image.empty() || WebGUI::get_frame_index() == last) {
      freq.tick();
      continue;
    }
    last = WebGUI::get_frame_index();
    std::vector<double> truth = WebGUI::get_gt();
    if (!checked_truth) {
      checked_truth = true;
      if (gt_scale && truth.empty()) {
        std::printf("no ground truth with this input: using --scale unit\n");
        gt_scale = false;
      }
    }
    cv::Mat gray;
    cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
    int inliers = 0;
    std::vector<cv::Point2f> points;
    if (!prev.empty() && prev_points.size() >= 8) {
      track(prev, gray, &prev_points, &points);
      if (points.size() >= 8) {
        cv::Mat mask, R, t;
        // Points of this frame first: (R, t) is then this camera's pose in the previous one.
        cv::Mat E = cv::findEssentialMat(points, prev_points, K, cv::RANSAC, 0.999, 1.0, mask);
        if (E.rows == 3 && E.cols == 3) {
          inliers = cv::recoverPose(E, points, prev_points, K, R, t, mask);
          double scale = 1.0;
          if (gt_scale && !truth.empty() && !prev_truth.empty()) {
            scale = std::sqrt(std::pow(truth[0] - prev_truth[0], 2) + std::pow(truth[1] - prev_truth[1], 2) +
                              std::pow(truth[2] - prev_truth[2], 2));
          }
          // Mostly forward motion, as a car's: anything else is a bad estimate (or standing still).
          bool forward = std::abs(t.at<double>(2)) > std::abs(t.at<double>(0)) &&
                         std::abs(t.at<double>(2)) > std::abs(t.at<double>(1));
          if (scale > kMinStep && forward && inliers >= 8) {
            t_w += scale * (R_w * t);
            R_w = R_w * R;
          }
        }
      }
    }
    if (points.size() < static_cast<size_t>(kMinTracked)) points = detect(gray);
    prev = gray;
    prev_points = points;
    if (!truth.empty()) prev_truth = truth;

    cv::Mat pose = cv::Mat::eye(4, 4, CV_64F);
    R_w.copyTo(pose(cv::Rect(0, 0, 3, 3)));
    t_w.copyTo(pose(cv::Rect(3, 0, 1, 3)));
    WebGUI::show_estimated_pose(pose);

    cv::Mat debug = image.clone();
    for (const auto& p : prev_points) cv::circle(debug, p, 2, cv::Scalar(0, 255, 0), -1);
    std::string text = "frame " + std::to_string(last) + "  tracks " + std::to_string(prev_points.size()) +
                       "  inliers " + std::to_string(inliers);
    cv::putText(debug, text, cv::Point(10, 45), cv::FONT_HERSHEY_SIMPLEX, 1.4, cv::Scalar(0, 255, 0), 3);
    WebGUI::show_image(debug);
    freq.tick();
  }
}

}  // namespace

int main(int argc, char** argv) {
  bool gt_scale = true;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--scale") == 0 && i + 1 < argc) {
      std::string scale = argv[++i];
      if (scale == "unit") {
        gt_scale = false;
      } else if (scale != "gt") {
        std::fprintf(stderr, "reference.cpp: --scale takes gt or unit, got %s\n", scale.c_str());
        return 2;
      }
    }
  }
  run(gt_scale);
  return 0;
}
