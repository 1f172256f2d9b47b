// visual_odom's cv_bridge subset: sensor_msgs/Image <-> cv::Mat with the common 8-bit encodings.
#include "cv_bridge/cv_bridge.h"

#include <opencv2/imgproc.hpp>

namespace cv_bridge {
namespace {

int cv_type(const std::string& encoding) {
  if (encoding == "mono8" || encoding == "8UC1") return CV_8UC1;
  if (encoding == "bgr8" || encoding == "rgb8" || encoding == "8UC3") return CV_8UC3;
  if (encoding == "bgra8" || encoding == "rgba8" || encoding == "8UC4") return CV_8UC4;
  if (encoding == "mono16" || encoding == "16UC1") return CV_16UC1;
  throw Exception("cv_bridge: unsupported encoding '" + encoding +
                  "' (visual_odom's subset: mono8, bgr8, rgb8, bgra8, rgba8, mono16, 8UC1, 8UC3, 8UC4, 16UC1)");
}

/// The colour layout an encoding stands for, for conversions: "" when it has none (8UC3, mono16).
std::string layout(const std::string& encoding) {
  if (encoding == "mono8" || encoding == "8UC1") return "mono";
  if (encoding == "bgr8" || encoding == "rgb8" || encoding == "bgra8" || encoding == "rgba8") return encoding;
  return "";
}

cv::Mat view(const sensor_msgs::msg::Image& message) {
  int type = cv_type(message.encoding);
  size_t row = static_cast<size_t>(message.width) * CV_ELEM_SIZE(type);
  if (message.step < row || message.data.size() < static_cast<size_t>(message.step) * message.height) {
    throw Exception("cv_bridge: image message smaller than its height × step");
  }
  return cv::Mat(static_cast<int>(message.height), static_cast<int>(message.width), type,
                 const_cast<uint8_t*>(message.data.data()), message.step);
}

cv::Mat convert(const cv::Mat& source, const std::string& from, const std::string& to) {
  if (to.empty() || to == from) return source;
  std::string a = layout(from), b = layout(to);
  if (cv_type(from) == cv_type(to) && (a.empty() || b.empty())) return source;  // 8UC3 <-> bgr8: same bytes
  static const struct { const char* from; const char* to; int code; } kCodes[] = {
      {"mono", "bgr8", cv::COLOR_GRAY2BGR},    {"mono", "rgb8", cv::COLOR_GRAY2RGB},
      {"mono", "bgra8", cv::COLOR_GRAY2BGRA},  {"mono", "rgba8", cv::COLOR_GRAY2RGBA},
      {"bgr8", "mono", cv::COLOR_BGR2GRAY},    {"rgb8", "mono", cv::COLOR_RGB2GRAY},
      {"bgra8", "mono", cv::COLOR_BGRA2GRAY},  {"rgba8", "mono", cv::COLOR_RGBA2GRAY},
      {"bgr8", "rgb8", cv::COLOR_BGR2RGB},     {"rgb8", "bgr8", cv::COLOR_RGB2BGR},
      {"bgr8", "bgra8", cv::COLOR_BGR2BGRA},   {"bgr8", "rgba8", cv::COLOR_BGR2RGBA},
      {"rgb8", "bgra8", cv::COLOR_RGB2BGRA},   {"rgb8", "rgba8", cv::COLOR_RGB2RGBA},
      {"bgra8", "bgr8", cv::COLOR_BGRA2BGR},   {"rgba8", "bgr8", cv::COLOR_RGBA2BGR},
      {"bgra8", "rgb8", cv::COLOR_BGRA2RGB},   {"rgba8", "rgb8", cv::COLOR_RGBA2RGB},
      {"bgra8", "rgba8", cv::COLOR_BGRA2RGBA}, {"rgba8", "bgra8", cv::COLOR_RGBA2BGRA},
  };
  for (const auto& c : kCodes) {
    if (a == c.from && b == c.to) {
      cv::Mat out;
      cv::cvtColor(source, out, c.code);
      return out;
    }
  }
  if (a == b && !a.empty()) return source;  // mono8 <-> 8UC1
  throw Exception("cv_bridge: cannot convert '" + from + "' to '" + to + "'");
}

}  // namespace

sensor_msgs::msg::Image::SharedPtr CvImage::toImageMsg() const {
  auto message = std::make_shared<sensor_msgs::msg::Image>();
  toImageMsg(*message);
  return message;
}

void CvImage::toImageMsg(sensor_msgs::msg::Image& message) const {
  if (image.type() != cv_type(encoding)) {
    throw Exception("cv_bridge: the image's type does not match encoding '" + encoding + "'");
  }
  cv::Mat continuous = image.isContinuous() ? image : image.clone();
  message.header = header;
  message.height = static_cast<uint32_t>(image.rows);
  message.width = static_cast<uint32_t>(image.cols);
  message.encoding = encoding;
  message.is_bigendian = 0;
  message.step = static_cast<uint32_t>(image.cols * image.elemSize());
  const uint8_t* begin = continuous.ptr<uint8_t>();
  message.data.assign(begin, begin + static_cast<size_t>(message.step) * message.height);
}

CvImagePtr toCvCopy(const sensor_msgs::msg::Image& source, const std::string& encoding) {
  auto out = std::make_shared<CvImage>();
  out->header = source.header;
  out->encoding = encoding.empty() ? source.encoding : encoding;
  cv::Mat converted = convert(view(source), source.encoding, encoding);
  out->image = converted.data == source.data.data() ? converted.clone() : converted;
  return out;
}

CvImagePtr toCvCopy(const sensor_msgs::msg::Image::ConstSharedPtr& source, const std::string& encoding) {
  return toCvCopy(*source, encoding);
}

CvImageConstPtr toCvShare(const sensor_msgs::msg::Image::ConstSharedPtr& source, const std::string& encoding) {
  auto out = std::make_shared<CvImage>();
  out->header = source->header;
  out->encoding = encoding.empty() ? source->encoding : encoding;
  out->image = convert(view(*source), source->encoding, encoding);
  out->tracked_object_ = source;
  return out;
}

}  // namespace cv_bridge
