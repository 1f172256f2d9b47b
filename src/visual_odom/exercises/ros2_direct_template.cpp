// Visual 3D Odometry as a ROS 2 node (C++) — your starting file.
//
// Run it:  visual-odom run ros2_direct_template.cpp --bag BAG
//
// The runner supplies main(): rclcpp::init, std::make_shared<UserNode>(), spin until the runtime
// stops it. The node receives every frame on /visual_odom/image_raw (bgr8) and the intrinsics on
// /visual_odom/camera_info (TRANSIENT_LOCAL), and publishes its estimate on
// /webgui/estimated_point stamped like the frame it belongs to. Ground truth, in bag mode, is on
// /kitti/gt/pose (BEST_EFFORT). It uses only the real rclcpp and cv_bridge API.
#ifndef USER_NODE
#define USER_NODE

#include <chrono>
#include <cv_bridge/cv_bridge.h>
#include <functional>
#include <geometry_msgs/msg/point_stamped.hpp>
#include <opencv2/opencv.hpp>
#include <sensor_msgs/msg/camera_info.hpp>
#include <sensor_msgs/msg/image.hpp>

#include "rclcpp/rclcpp.hpp"

using namespace std::chrono_literals;
using std::placeholders::_1;

class UserNode : public rclcpp::Node {
 public:
  UserNode() : Node("user_node") {
    image_sub_ = create_subscription<sensor_msgs::msg::Image>(
        "/visual_odom/image_raw", rclcpp::QoS(10).reliable(), std::bind(&UserNode::on_image, this, _1));
    camera_info_sub_ = create_subscription<sensor_msgs::msg::CameraInfo>(
        "/visual_odom/camera_info", rclcpp::QoS(1).reliable().transient_local(),
        [this](sensor_msgs::msg::CameraInfo::ConstSharedPtr msg) {
          K_ = cv::Mat(3, 3, CV_64F);
          for (int i = 0; i < 9; ++i) K_.at<double>(i / 3, i % 3) = msg->k[i];
        });
    point_pub_ = create_publisher<geometry_msgs::msg::PointStamped>("/webgui/estimated_point", 10);
    debug_pub_ = create_publisher<sensor_msgs::msg::Image>("/webgui/image_debug", 10);
    timer_ = create_wall_timer(1000ms, std::bind(&UserNode::control_cycle, this));
  }

 private:
  void on_image(const sensor_msgs::msg::Image::SharedPtr msg) {
    cv::Mat image = cv_bridge::toCvCopy(msg, "bgr8")->image;  // H×W BGR, yours to modify
    ++frames_;

    // --- your odometry goes here: track features, estimate the motion, integrate it
    double x = 0.0, y = 0.0, z = 0.0;

    geometry_msgs::msg::PointStamped estimate;
    estimate.header.stamp = msg->header.stamp;  // pairs the estimate with this frame
    estimate.header.frame_id = "world";
    estimate.point.x = x;
    estimate.point.y = y;
    estimate.point.z = z;
    point_pub_->publish(estimate);
    debug_pub_->publish(*cv_bridge::CvImage(msg->header, "bgr8", image).toImageMsg());
  }

  void control_cycle() { RCLCPP_INFO(get_logger(), "%d frames so far", frames_); }

  rclcpp::Subscription<sensor_msgs::msg::Image>::SharedPtr image_sub_;
  rclcpp::Subscription<sensor_msgs::msg::CameraInfo>::SharedPtr camera_info_sub_;
  rclcpp::Publisher<geometry_msgs::msg::PointStamped>::SharedPtr point_pub_;
  rclcpp::Publisher<sensor_msgs::msg::Image>::SharedPtr debug_pub_;
  rclcpp::TimerBase::SharedPtr timer_;
  cv::Mat K_;
  int frames_ = 0;
};

#endif  // USER_NODE
