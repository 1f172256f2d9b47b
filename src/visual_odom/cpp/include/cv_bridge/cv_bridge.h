// visual_odom's cv_bridge: the subset students use, between sensor_msgs/Image and cv::Mat.
// Encodings: mono8, bgr8, rgb8, bgra8, rgba8, mono16 (and 8UC1, 8UC3, 16UC1 as their aliases).
#ifndef VISUAL_ODOM_CV_BRIDGE_CV_BRIDGE_H_
#define VISUAL_ODOM_CV_BRIDGE_CV_BRIDGE_H_

#include <memory>
#include <opencv2/core.hpp>
#include <sensor_msgs/image_encodings.hpp>
#include <sensor_msgs/msg/image.hpp>
#include <std_msgs/msg/header.hpp>
#include <stdexcept>
#include <string>

namespace cv_bridge {

class Exception : public std::runtime_error {
 public:
  explicit Exception(const std::string& what) : std::runtime_error(what) {}
};

class CvImage;
using CvImagePtr = std::shared_ptr<CvImage>;
using CvImageConstPtr = std::shared_ptr<const CvImage>;

class CvImage {
 public:
  std_msgs::msg::Header header;
  std::string encoding;
  cv::Mat image;

  CvImage() = default;
  CvImage(const std_msgs::msg::Header& header, const std::string& encoding, const cv::Mat& image = cv::Mat())
      : header(header), encoding(encoding), image(image) {}

  /// A new message holding a copy of `image` (which must match `encoding`).
  sensor_msgs::msg::Image::SharedPtr toImageMsg() const;
  void toImageMsg(sensor_msgs::msg::Image& message) const;

 private:
  std::shared_ptr<const void> tracked_object_;  // toCvShare: the message whose data `image` views
  friend CvImageConstPtr toCvShare(const sensor_msgs::msg::Image::ConstSharedPtr&, const std::string&);
};

/// A copy of the message's image, converted to `encoding` ("" keeps the message's own).
CvImagePtr toCvCopy(const sensor_msgs::msg::Image& source, const std::string& encoding = std::string());
CvImagePtr toCvCopy(const sensor_msgs::msg::Image::ConstSharedPtr& source,
                    const std::string& encoding = std::string());
/// The message's data itself when no conversion is needed (read only), else a converted copy.
CvImageConstPtr toCvShare(const sensor_msgs::msg::Image::ConstSharedPtr& source,
                          const std::string& encoding = std::string());

}  // namespace cv_bridge

#endif  // VISUAL_ODOM_CV_BRIDGE_CV_BRIDGE_H_
