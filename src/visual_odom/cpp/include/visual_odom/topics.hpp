// The exercise's topics for C++: the same names and QoS as src/visual_odom/bus/topics.py (a test
// compares the two). The HAL uses these; a ROS 2-direct node may spell them out itself.
#ifndef VISUAL_ODOM_TOPICS_HPP_
#define VISUAL_ODOM_TOPICS_HPP_

#include "rclcpp/rclcpp.hpp"

namespace visual_odom::topics {

/// rclpy's default QoS: the exercise's output topics.
inline rclcpp::QoS reliable_10() { return rclcpp::QoS(10).reliable(); }
/// Ground truth as KITTI bags record it; a BEST_EFFORT reader takes RELIABLE writers too.
inline rclcpp::QoS best_effort_10() { return rclcpp::QoS(10).best_effort(); }
/// Camera info: a late subscriber still gets the last one.
inline rclcpp::QoS latched_1() { return rclcpp::QoS(1).reliable().transient_local(); }

struct Topic {
  const char* name;
  const char* type;
  rclcpp::QoS (*qos)();
};

inline const Topic KITTI_IMAGE{"/kitti/camera/gray/left/image_raw", "sensor_msgs/msg/Image", best_effort_10};
inline const Topic KITTI_CAMERA_INFO{"/kitti/camera/gray/left/camera_info", "sensor_msgs/msg/CameraInfo", best_effort_10};
inline const Topic GT_POSE{"/kitti/gt/pose", "geometry_msgs/msg/PoseStamped", best_effort_10};
inline const Topic IMAGE_RAW{"/visual_odom/image_raw", "sensor_msgs/msg/Image", reliable_10};
inline const Topic CAMERA_INFO{"/visual_odom/camera_info", "sensor_msgs/msg/CameraInfo", latched_1};
/// data = [stamp_ns, k]: frame k of the source's pass (Python's getFrameIndex; the C++ HAL's
/// get_frame_index still counts the frames this process received).
inline const Topic FRAME_NUMBER{"/visual_odom/frame_number", "std_msgs/msg/Int64MultiArray", reliable_10};
/// FRAME_NUMBER's third value: lockstep went on without that frame's estimate (topics.py's WENT_ON).
constexpr int64_t WENT_ON = 1;
inline const Topic ESTIMATED_POINT{"/webgui/estimated_point", "geometry_msgs/msg/PointStamped", reliable_10};
inline const Topic ESTIMATED_POSE{"/webgui/estimated_pose", "geometry_msgs/msg/PoseStamped", reliable_10};
inline const Topic IMAGE_DEBUG{"/webgui/image_debug", "sensor_msgs/msg/Image", reliable_10};
/// 3D points (WebGUI.showPoints in Python; the C++ HAL has no show_points yet).
inline const Topic POINTS{"/webgui/points", "sensor_msgs/msg/PointCloud2", reliable_10};
inline const Topic LOOP_RATE{"/webgui/loop_rate", "std_msgs/msg/Float32", reliable_10};
inline const Topic PROCESSING_TIME{"/webgui/processing_ms", "std_msgs/msg/Float32", reliable_10};

inline const Topic ALL[] = {KITTI_IMAGE,     KITTI_CAMERA_INFO, GT_POSE,     IMAGE_RAW, CAMERA_INFO,
                            FRAME_NUMBER,    ESTIMATED_POINT,   ESTIMATED_POSE, IMAGE_DEBUG, POINTS,
                            LOOP_RATE,       PROCESSING_TIME};

/// frame_id of ground truth and estimates: camera 0's optical frame at frame 0.
inline constexpr const char* WORLD_FRAME_ID = "world";
inline constexpr const char* CAMERA_FRAME_ID = "camera_gray_left";
/// The HALs publish the loop rate at most this often (seconds).
inline constexpr double LOOP_RATE_PERIOD_S = 0.2;
/// show_image scales debug images down to this width before they go on the bus (as Python's HAL).
inline constexpr int DEBUG_IMAGE_WIDTH = 640;

}  // namespace visual_odom::topics

#endif  // VISUAL_ODOM_TOPICS_HPP_
