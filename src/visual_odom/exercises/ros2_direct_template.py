"""Visual 3D Odometry as a plain ROS 2 node — your starting file.

Run it:  visual-odom run ros2_direct_template.py --bag BAG
(or on its own with `python ros2_direct_template.py` beside a `visual-odom serve --bag BAG`).

It receives every frame on /visual_odom/image_raw (bgr8) and the intrinsics on
/visual_odom/camera_info, and publishes its estimate on /webgui/estimated_point stamped like the
frame it belongs to. Ground truth, in bag mode, is on /kitti/gt/pose (BEST_EFFORT).
"""

import numpy as np
import rclpy
from geometry_msgs.msg import PointStamped
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image

from visual_odom.bus import topics


class OdometryNode(Node):
    def __init__(self) -> None:
        super().__init__("student_odometry")
        self.camera_matrix = None
        self.create_subscription(Image, topics.IMAGE_RAW.name, self.on_image, topics.IMAGE_RAW.qos)
        self.create_subscription(
            CameraInfo, topics.CAMERA_INFO.name, self.on_camera_info, topics.CAMERA_INFO.qos
        )
        self.point_pub = self.create_publisher(
            PointStamped, topics.ESTIMATED_POINT.name, topics.ESTIMATED_POINT.qos
        )
        self.debug_pub = self.create_publisher(Image, topics.IMAGE_DEBUG.name, topics.IMAGE_DEBUG.qos)

    def on_camera_info(self, msg: CameraInfo) -> None:
        self.camera_matrix = np.array(msg.k, dtype=np.float64).reshape(3, 3)

    def on_image(self, msg: Image) -> None:
        image = np.frombuffer(msg.data, dtype=np.uint8).reshape(msg.height, msg.step)[:, : msg.width * 3]
        image = image.reshape(msg.height, msg.width, 3)  # bgr8

        # --- your odometry goes here: track features, estimate the motion, integrate it
        position = (0.0, 0.0, 0.0)

        estimate = PointStamped()
        estimate.header.stamp = msg.header.stamp  # pairs the estimate with this frame
        estimate.header.frame_id = topics.WORLD_FRAME_ID
        estimate.point.x, estimate.point.y, estimate.point.z = position
        self.point_pub.publish(estimate)
        self.debug_pub.publish(msg)


def main(args=None) -> None:
    rclpy.init(args=args)
    node = OdometryNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
