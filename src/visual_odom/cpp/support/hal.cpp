// The C++ HAL (WebGUI, Frequency): the Python HAL (src/visual_odom/hal.py) over visual_odom's rclcpp.
// Its node lives in a private context spun on a background thread; the callbacks store, never compute.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <deque>
#include <geometry_msgs/msg/point_stamped.hpp>
#include <geometry_msgs/msg/pose_stamped.hpp>
#include <limits>
#include <map>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <sensor_msgs/msg/camera_info.hpp>
#include <sensor_msgs/msg/image.hpp>
#include <set>
#include <std_msgs/msg/float32.hpp>
#include <std_msgs/msg/int64_multi_array.hpp>
#include <string>
#include <thread>
#include <tuple>
#include <utility>

#include "Frequency.hpp"
#include "WebGUI.hpp"
#include "cv_bridge/cv_bridge.h"
#include "rclcpp/rclcpp.hpp"
#include "visual_odom/topics.hpp"

namespace {

namespace topics = visual_odom::topics;
using sensor_msgs::msg::Image;
using Clock = std::chrono::steady_clock;

constexpr auto kGtWait = std::chrono::milliseconds(200);
constexpr auto kCameraInfoWait = std::chrono::seconds(5);
constexpr auto kPollWait = std::chrono::milliseconds(1);
constexpr auto kDeliveryWait = std::chrono::milliseconds(2000);
constexpr auto kMatchWait = std::chrono::seconds(5);
/// Set by the runtime for the student it starts, to the topics it writes (hal.py's RUNTIME_TOPICS_ENV).
constexpr const char* kRuntimeTopicsEnv = "VISUAL_ODOM_RUNTIME_TOPICS";
/// Set by the runtime for a student it paces in lockstep (hal.py's LOCKSTEP_ENV).
constexpr const char* kLockstepEnv = "VISUAL_ODOM_LOCKSTEP";
/// Set by the runtime for a student it may send frames ahead to (hal.py's FRAMES_AHEAD_ENV).
constexpr const char* kFramesAheadEnv = "VISUAL_ODOM_FRAMES_AHEAD";

size_t frames_ahead_from_env() {
  const char* env = std::getenv(kFramesAheadEnv);
  return env == nullptr || *env == '\0' ? 0 : static_cast<size_t>(std::strtoul(env, nullptr, 10));
}
constexpr size_t kTruthKept = 2000;  // as bus/truth.py: far more than frames in flight

int64_t stamp_ns(const builtin_interfaces::msg::Time& t) { return int64_t{t.sec} * 1000000000LL + t.nanosec; }

/// A SIGTERM from the runtime (stop, restart) ends the student's loop at its next HAL call,
/// through exit() so the HAL delivers what was published and frees its DDS participant.
void exit_if_signalled() {
  if (rclcpp::detail::signalled()) std::exit(0);
}

class HalClient {
 public:
  HalClient() : context_(std::make_shared<rclcpp::Context>()) {
    const char* argv[] = {"webgui_hal"};
    context_->init(1, argv);
    node_ = std::make_shared<rclcpp::Node>("webgui_hal", rclcpp::NodeOptions().context(context_));
    image_sub_ = node_->create_subscription<Image>(topics::IMAGE_RAW.name, topics::IMAGE_RAW.qos(),
                                                   [this](Image::SharedPtr m) { on_image(std::move(m)); });
    gt_sub_ = node_->create_subscription<geometry_msgs::msg::PoseStamped>(
        topics::GT_POSE.name, topics::GT_POSE.qos(),
        [this](const geometry_msgs::msg::PoseStamped& m) { on_pose(m); });
    camera_info_sub_ = node_->create_subscription<sensor_msgs::msg::CameraInfo>(
        topics::CAMERA_INFO.name, topics::CAMERA_INFO.qos(),
        [this](const sensor_msgs::msg::CameraInfo& m) { on_camera_info(m); });
    if (frames_ahead_ > 0) {  // only for the runtime's word that it went on without a frame
      frame_number_sub_ = node_->create_subscription<std_msgs::msg::Int64MultiArray>(
          topics::FRAME_NUMBER.name, topics::FRAME_NUMBER.qos(),
          [this](const std_msgs::msg::Int64MultiArray& m) { on_frame_number(m); });
    }
    wait_for_inputs_matched();
    point_pub_ = node_->create_publisher<geometry_msgs::msg::PointStamped>(topics::ESTIMATED_POINT.name,
                                                                          topics::ESTIMATED_POINT.qos());
    pose_pub_ = node_->create_publisher<geometry_msgs::msg::PoseStamped>(topics::ESTIMATED_POSE.name,
                                                                        topics::ESTIMATED_POSE.qos());
    debug_pub_ = node_->create_publisher<Image>(topics::IMAGE_DEBUG.name, topics::IMAGE_DEBUG.qos());
    rate_pub_ = node_->create_publisher<std_msgs::msg::Float32>(topics::LOOP_RATE.name, topics::LOOP_RATE.qos());
    processing_pub_ = node_->create_publisher<std_msgs::msg::Float32>(topics::PROCESSING_TIME.name,
                                                                     topics::PROCESSING_TIME.qos());
    executor_->add_node(node_);
    spin_thread_ = std::thread([this] { executor_->spin(); });
  }

  /// Deliver what was published, stop spinning, free the participant (at exit).
  void close() {
    if (closed_) return;
    closed_ = true;
    if (!rclcpp::detail::signalled()) {  // stopped by the runtime (SIGTERM): nothing to deliver
      point_pub_->wait_for_all_acked(kDeliveryWait);
      pose_pub_->wait_for_all_acked(kDeliveryWait);
      processing_pub_->wait_for_all_acked(kDeliveryWait);
    }
    executor_->cancel();
    if (spin_thread_.joinable()) spin_thread_.join();
    executor_.reset();
    image_sub_.reset();
    gt_sub_.reset();
    camera_info_sub_.reset();
    frame_number_sub_.reset();
    point_pub_.reset();
    pose_pub_.reset();
    debug_pub_.reset();
    rate_pub_.reset();
    processing_pub_.reset();
    node_.reset();
    context_->shutdown("HAL closed");
    context_.reset();  // the last reference: finalised, which frees the DDS participant
  }

  /// Lockstep's half of the runtime's handshake (as hal.py): our readers of the topics the runtime
  /// writes (VISUAL_ODOM_LOCKSTEP) match its writers before our writers exist; the runtime sends
  /// the first frame once it matched our estimate writer. A BEST_EFFORT reader that has not
  /// matched yet would drop frame 0's ground truth.
  void wait_for_inputs_matched() {
    const char* env = std::getenv(kRuntimeTopicsEnv);
    if (env == nullptr || *env == '\0') return;
    std::string written = std::string(",") + env + ",";
    std::vector<rclcpp::SubscriptionBase*> inputs;
    for (rclcpp::SubscriptionBase* s : {static_cast<rclcpp::SubscriptionBase*>(image_sub_.get()),
                                        static_cast<rclcpp::SubscriptionBase*>(gt_sub_.get()),
                                        static_cast<rclcpp::SubscriptionBase*>(camera_info_sub_.get())}) {
      if (written.find(std::string(",") + s->get_topic_name() + ",") != std::string::npos) inputs.push_back(s);
    }
    auto deadline = Clock::now() + kMatchWait;
    while (Clock::now() < deadline) {
      bool all = true;
      for (auto* s : inputs) all = all && s->get_publisher_count() >= 1;
      if (all) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));  // rcl has no event for a matched writer
    }
  }

  /// Until a frame arrives that get_image() has not returned yet, or `timeout` (lockstep's tick).
  void wait_for_new_frame(std::chrono::duration<double> timeout) {
    std::unique_lock<std::mutex> lock(mutex_);
    changed_.wait_for(lock, timeout, [this] { return has_next_frame(); });
  }

  // --- bus callbacks: store, never compute
  void on_image(Image::SharedPtr message) {
    std::lock_guard<std::mutex> lock(mutex_);
    frames_.emplace_back(received_++, std::move(message));
    if (frames_.size() > frames_ahead_ + 2) frames_.pop_front();  // the current one and those ahead
    changed_.notify_all();
  }

  void on_pose(const geometry_msgs::msg::PoseStamped& message) {
    std::lock_guard<std::mutex> lock(mutex_);
    int64_t stamp = stamp_ns(message.header.stamp);
    const auto& p = message.pose.position;
    if (truth_.emplace(stamp, std::vector<double>{p.x, p.y, p.z}).second) truth_order_.push_back(stamp);
    while (truth_order_.size() > kTruthKept) {
      truth_.erase(truth_order_.front());
      truth_order_.pop_front();
    }
    changed_.notify_all();
  }

  /// [stamp, k] before each frame, [stamp, k, WENT_ON] when lockstep went on without its estimate.
  void on_frame_number(const std_msgs::msg::Int64MultiArray& message) {
    if (message.data.size() < 2) return;
    std::lock_guard<std::mutex> lock(mutex_);
    if (message.data.size() == 3 && message.data[2] == topics::WENT_ON) {
      went_on_.insert(message.data[0]);
      changed_.notify_all();
    } else if (message.data[1] == 0) {  // a new pass: its stamps may be the last one's
      went_on_.clear();
    }
  }

  void on_camera_info(const sensor_msgs::msg::CameraInfo& message) {
    std::lock_guard<std::mutex> lock(mutex_);
    camera_matrix_ = cv::Mat(3, 3, CV_64F);
    for (int i = 0; i < 9; ++i) camera_matrix_.at<double>(i / 3, i % 3) = message.k[static_cast<size_t>(i)];
    changed_.notify_all();
  }

  // --- the HAL
  cv::Mat get_image() {
    exit_if_signalled();
    Image::SharedPtr message;
    int64_t index;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      // Nothing new yet: wait a moment for it (as the Python HAL), so a loop polling get_image()
      // gets the next frame as soon as it arrives.
      changed_.wait_for(lock, kPollWait, [this] { return has_next_frame(); });
      if (frames_.empty()) return cv::Mat();
      std::tie(index, message) = next_frame();
    }
    cv::Mat image = cv_bridge::toCvCopy(*message, "bgr8")->image;
    std::lock_guard<std::mutex> lock(mutex_);
    if (index != returned_index_) returned_at_ = Clock::now();
    returned_index_ = index;
    returned_stamp_ns_ = stamp_ns(message->header.stamp);
    return image;
  }

  int64_t frame_index() {
    std::lock_guard<std::mutex> lock(mutex_);
    return returned_index_;
  }

  double frame_stamp() {
    std::lock_guard<std::mutex> lock(mutex_);
    return returned_stamp_ns_ ? static_cast<double>(*returned_stamp_ns_) / 1e9
                              : std::numeric_limits<double>::quiet_NaN();
  }

  std::vector<double> get_ground_truth() {
    std::unique_lock<std::mutex> lock(mutex_);
    if (!returned_stamp_ns_) return {};
    int64_t stamp = *returned_stamp_ns_;
    lock.unlock();
    // matched, or in the graph (which may learn of the writer after it matched: hal.py's _is_published)
    bool has_ground_truth = gt_sub_->get_publisher_count() > 0 || node_->count_publishers(topics::GT_POSE.name) > 0;
    lock.lock();
    if (has_ground_truth || !truth_.empty()) {  // its pose comes on another topic and may trail the image
      wait(lock, kGtWait, [&] { return truth_.count(stamp) > 0; });
    }
    auto found = truth_.find(stamp);
    return found == truth_.end() ? std::vector<double>{} : found->second;
  }

  cv::Mat camera_matrix() {
    std::unique_lock<std::mutex> lock(mutex_);
    if (!wait(lock, kCameraInfoWait, [this] { return !camera_matrix_.empty(); })) {
      throw std::runtime_error(std::string("no camera intrinsics on ") + topics::CAMERA_INFO.name +
                               ": start your file with `visual-odom run` (or run `visual-odom serve`) so the "
                               "runtime publishes them");
    }
    return camera_matrix_.clone();
  }

  void show_image(const cv::Mat& image) {
    cv::Mat display = as_display_image(image);
    if (debug_pub_->get_subscription_count() == 0) return;  // 1.4 MB nobody would read: skip it
    if (display.cols > topics::DEBUG_IMAGE_WIDTH) {  // the viewer shows none wider
      double factor = double(topics::DEBUG_IMAGE_WIDTH) / display.cols;
      int height = std::max(1, static_cast<int>(std::lround(display.rows * factor)));
      cv::Mat scaled;
      cv::resize(display, scaled, cv::Size(topics::DEBUG_IMAGE_WIDTH, height), 0, 0, cv::INTER_LINEAR);
      display = scaled;
    }
    std_msgs::msg::Header header;
    header.stamp = stamp_message();
    header.frame_id = topics::CAMERA_FRAME_ID;
    debug_pub_->publish(*cv_bridge::CvImage(header, display.channels() == 1 ? "mono8" : "bgr8", display).toImageMsg());
  }

  void show_estimated_point(const std::vector<double>& point) {
    if (point.size() != 3) {
      throw std::invalid_argument("show_estimated_point takes exactly 3 values {x, y, z}, got " +
                                  std::to_string(point.size()));
    }
    for (double v : point) {
      if (!std::isfinite(v)) {
        throw std::invalid_argument("show_estimated_point got a non-finite value {" + std::to_string(point[0]) +
                                    ", " + std::to_string(point[1]) + ", " + std::to_string(point[2]) +
                                    "}; check your pose integration");
      }
    }
    geometry_msgs::msg::PointStamped message;
    message.header.stamp = stamp_message();
    message.header.frame_id = topics::WORLD_FRAME_ID;
    message.point.x = point[0];
    message.point.y = point[1];
    message.point.z = point[2];
    point_pub_->publish(message);
    std::optional<Clock::time_point> returned_at;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      returned_at.swap(returned_at_);
      answered_index_ = returned_index_;
      changed_.notify_all();
    }
    if (returned_at) {  // the first estimate of this frame
      std_msgs::msg::Float32 ms;
      ms.data = std::chrono::duration<float, std::milli>(Clock::now() - *returned_at).count();
      processing_pub_->publish(ms);
    }
  }

  /// Orientation first, on its own topic; then the point that pairs and paces the frame.
  void show_estimated_pose(const cv::Mat& pose) {
    if (!((pose.rows == 4 || pose.rows == 3) && pose.cols == 4 && pose.channels() == 1)) {
      throw std::invalid_argument("show_estimated_pose takes a 4×4 or 3×4 [R|t] matrix, got " +
                                  std::to_string(pose.rows) + "×" + std::to_string(pose.cols) + "×" +
                                  std::to_string(pose.channels()));
    }
    cv::Mat m;
    pose.convertTo(m, CV_64F);
    if (!cv::checkRange(m)) {
      throw std::invalid_argument("show_estimated_pose got a non-finite value; check your pose integration");
    }
    cv::Mat r = m(cv::Rect(0, 0, 3, 3));
    if (cv::norm(r * r.t(), cv::Mat::eye(3, 3, CV_64F), cv::NORM_INF) > 1e-3 || cv::determinant(r) <= 0) {
      throw std::invalid_argument("show_estimated_pose: the left 3×3 block is not a rotation matrix");
    }
    geometry_msgs::msg::PoseStamped message;
    message.header.stamp = stamp_message();
    message.header.frame_id = topics::WORLD_FRAME_ID;
    message.pose.position.x = m.at<double>(0, 3);
    message.pose.position.y = m.at<double>(1, 3);
    message.pose.position.z = m.at<double>(2, 3);
    quaternion(r, &message.pose.orientation);
    pose_pub_->publish(message);
    show_estimated_point({m.at<double>(0, 3), m.at<double>(1, 3), m.at<double>(2, 3)});
  }

  /// At most once per topics::LOOP_RATE_PERIOD_S (as Python's HAL).
  void publish_loop_rate(double rate_hz) {
    auto now = std::chrono::steady_clock::now();
    auto period = std::chrono::duration<double>(topics::LOOP_RATE_PERIOD_S);
    if (rate_published_at_ && now - *rate_published_at_ < period) return;
    rate_published_at_ = now;
    std_msgs::msg::Float32 message;
    message.data = static_cast<float>(rate_hz);
    rate_pub_->publish(message);
  }

 private:
  /// get_image() would return a frame it has not returned yet (under mutex_).
  bool has_next_frame() const { return !frames_.empty() && next_frame().first != returned_index_; }

  /// The frame get_image() returns now (under mutex_, one received): as hal.py's _next_frame, the
  /// newest, or with frames sent ahead what lockstep without them would show.
  std::pair<int64_t, Image::SharedPtr> next_frame() const {
    if (frames_ahead_ == 0) return frames_.back();
    const std::pair<int64_t, Image::SharedPtr>* current = nullptr;
    const std::pair<int64_t, Image::SharedPtr>* first_later = nullptr;
    for (const auto& frame : frames_) {
      if (frame.first == returned_index_) current = &frame;
      if (frame.first > returned_index_ && first_later == nullptr) first_later = &frame;
    }
    bool went_on = returned_stamp_ns_ && went_on_.count(*returned_stamp_ns_) > 0;
    bool moved_on = answered_index_ == returned_index_ || went_on;
    if (first_later != nullptr && (moved_on || current == nullptr)) return *first_later;
    return current != nullptr ? *current : frames_.back();
  }

  /// Wait for `ready` up to `timeout`, in slices that notice a SIGTERM (then exit, lock released:
  /// the bus thread that close() joins may need it).
  template <class Predicate>
  bool wait(std::unique_lock<std::mutex>& lock, std::chrono::milliseconds timeout, Predicate ready) {
    auto end = Clock::now() + timeout;
    while (!ready()) {
      if (rclcpp::detail::signalled()) {
        lock.unlock();
        std::exit(0);
      }
      auto now = Clock::now();
      if (now >= end) return false;
      changed_.wait_for(lock, std::min<Clock::duration>(end - now, std::chrono::milliseconds(50)));
    }
    return true;
  }

  /// The stamp of the frame get_image() last returned (now, before the first).
  builtin_interfaces::msg::Time stamp_message() {
    std::lock_guard<std::mutex> lock(mutex_);
    return returned_stamp_ns_ ? rclcpp::Time(*returned_stamp_ns_) : rclcpp::Clock().now();
  }

  static cv::Mat as_display_image(const cv::Mat& image) {
    if (image.empty()) throw std::invalid_argument("show_image got an empty image");
    int channels = image.channels();
    if (image.dims != 2 || (channels != 1 && channels != 3)) {
      throw std::invalid_argument("show_image takes a gray (1 channel) or BGR (3 channel) image, got " +
                                  std::to_string(channels) + " channels");
    }
    if (image.depth() == CV_8U) return image;
    if (image.depth() == CV_32F || image.depth() == CV_64F) {
      double low = 0, high = 0;
      bool finite = cv::checkRange(image);
      if (finite) cv::minMaxLoc(image.reshape(1), &low, &high);
      if (!finite || low < 0.0 || high > 1.0) {
        throw std::invalid_argument(
            "show_image takes float images with values in [0, 1]; scale yours or convert to CV_8U");
      }
      cv::Mat converted;
      image.convertTo(converted, CV_8U, 255.0, 0.5);
      return converted;
    }
    throw std::invalid_argument("show_image takes CV_8U images, or CV_32F/CV_64F ones in [0, 1]");
  }

  static void quaternion(const cv::Mat& r, geometry_msgs::msg::Quaternion* q) {
    auto R = [&](int i, int j) { return r.at<double>(i, j); };
    double trace = R(0, 0) + R(1, 1) + R(2, 2);
    if (trace > 0) {
      double s = 2.0 * std::sqrt(trace + 1.0);
      q->w = 0.25 * s;
      q->x = (R(2, 1) - R(1, 2)) / s;
      q->y = (R(0, 2) - R(2, 0)) / s;
      q->z = (R(1, 0) - R(0, 1)) / s;
    } else if (R(0, 0) > R(1, 1) && R(0, 0) > R(2, 2)) {
      double s = 2.0 * std::sqrt(1.0 + R(0, 0) - R(1, 1) - R(2, 2));
      q->w = (R(2, 1) - R(1, 2)) / s;
      q->x = 0.25 * s;
      q->y = (R(0, 1) + R(1, 0)) / s;
      q->z = (R(0, 2) + R(2, 0)) / s;
    } else if (R(1, 1) > R(2, 2)) {
      double s = 2.0 * std::sqrt(1.0 + R(1, 1) - R(0, 0) - R(2, 2));
      q->w = (R(0, 2) - R(2, 0)) / s;
      q->x = (R(0, 1) + R(1, 0)) / s;
      q->y = 0.25 * s;
      q->z = (R(1, 2) + R(2, 1)) / s;
    } else {
      double s = 2.0 * std::sqrt(1.0 + R(2, 2) - R(0, 0) - R(1, 1));
      q->w = (R(1, 0) - R(0, 1)) / s;
      q->x = (R(0, 2) + R(2, 0)) / s;
      q->y = (R(1, 2) + R(2, 1)) / s;
      q->z = 0.25 * s;
    }
  }

  rclcpp::Context::SharedPtr context_;
  rclcpp::Node::SharedPtr node_;
  std::unique_ptr<rclcpp::executors::SingleThreadedExecutor> executor_ =
      std::make_unique<rclcpp::executors::SingleThreadedExecutor>();
  std::thread spin_thread_;
  rclcpp::Subscription<Image>::SharedPtr image_sub_;
  rclcpp::Subscription<geometry_msgs::msg::PoseStamped>::SharedPtr gt_sub_;
  rclcpp::Subscription<sensor_msgs::msg::CameraInfo>::SharedPtr camera_info_sub_;
  rclcpp::Subscription<std_msgs::msg::Int64MultiArray>::SharedPtr frame_number_sub_;
  rclcpp::Publisher<geometry_msgs::msg::PointStamped>::SharedPtr point_pub_;
  rclcpp::Publisher<geometry_msgs::msg::PoseStamped>::SharedPtr pose_pub_;
  rclcpp::Publisher<Image>::SharedPtr debug_pub_;
  rclcpp::Publisher<std_msgs::msg::Float32>::SharedPtr rate_pub_;
  rclcpp::Publisher<std_msgs::msg::Float32>::SharedPtr processing_pub_;
  std::optional<std::chrono::steady_clock::time_point> rate_published_at_;  // the ticking thread only

  std::mutex mutex_;
  std::condition_variable changed_;
  const size_t frames_ahead_ = frames_ahead_from_env();
  std::deque<std::pair<int64_t, Image::SharedPtr>> frames_;  ///< (index, message): the newest received
  int64_t received_ = 0;
  int64_t returned_index_ = -1;
  int64_t answered_index_ = -1;  ///< the frame returned last when an estimate last went out
  std::set<int64_t> went_on_;    ///< stamps of this pass's frames lockstep went on without
  std::optional<int64_t> returned_stamp_ns_;
  std::optional<Clock::time_point> returned_at_;  ///< when get_image() returned a new frame
  std::map<int64_t, std::vector<double>> truth_;
  std::deque<int64_t> truth_order_;
  cv::Mat camera_matrix_;
  bool closed_ = false;
};

HalClient* g_client = nullptr;
std::mutex g_client_mutex;

void close_client() {
  if (g_client != nullptr) g_client->close();
}

/// The process's HAL client, created on first use.
HalClient& client() {
  std::lock_guard<std::mutex> lock(g_client_mutex);
  if (g_client == nullptr) {
    rclcpp::detail::install_signal_handlers();
    g_client = new HalClient();  // lives until exit; close() runs from atexit
    std::atexit(close_client);
  }
  return *g_client;
}

}  // namespace

namespace WebGUI {
cv::Mat get_image() { return client().get_image(); }
int64_t get_frame_index() { return client().frame_index(); }
double get_image_stamp() { return client().frame_stamp(); }
std::vector<double> get_gt() { return client().get_ground_truth(); }
cv::Mat get_camera_matrix() { return client().camera_matrix(); }
void show_image(const cv::Mat& image) { client().show_image(image); }
void show_estimated_point(const std::vector<double>& point) { client().show_estimated_point(point); }
void show_estimated_pose(const cv::Mat& pose) { client().show_estimated_pose(pose); }
}  // namespace WebGUI

void Frequency::tick(double ideal_rate) {
  if (!(ideal_rate > 0) || !std::isfinite(ideal_rate)) {
    throw std::invalid_argument("Frequency::tick takes a positive rate in Hz, got " + std::to_string(ideal_rate));
  }
  exit_if_signalled();
  auto now = Clock::now();
  if (last_) {
    auto period = std::chrono::duration<double>(1.0 / ideal_rate);
    auto remaining = period - (now - *last_);
    static const bool lockstep = std::getenv(kLockstepEnv) != nullptr && *std::getenv(kLockstepEnv) != '\0';
    if (remaining.count() > 0 && lockstep) {
      client().wait_for_new_frame(remaining);  // paced by the runtime: the next frame ends the wait
    } else if (remaining.count() > 0) {
      std::this_thread::sleep_for(remaining);
    }
    now = Clock::now();
    double instant = 1.0 / std::max(std::chrono::duration<double>(now - *last_).count(), 1e-6);
    rate_hz_ = rate_hz_ == 0.0 ? instant : 0.9 * rate_hz_ + 0.1 * instant;
  }
  last_ = now;
  client().publish_loop_rate(rate_hz_);
  exit_if_signalled();
}
