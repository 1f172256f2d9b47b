"""Reference solution (ROS 2-direct): the project's odometry node, run like a student's node file.

    visual-odom run reference_ros2.py --bag BAG [-- --scale gt|ground|unit]
    visual-odom eval BAG --solution reference_ros2.py

The node is ``visual_odom.odometer.OdometerNode`` (what ``visual-odom odometer`` runs): it
subscribes /visual_odom/image_raw and /visual_odom/camera_info and publishes its estimate on
/webgui/estimated_pose and /webgui/estimated_point, stamped like the frame it belongs to.
Arguments after ``--`` are the node's flags (``--scale``, ``--camera-height``, ... see
``visual-odom odometer --help``); ``--scale ground`` is the default, ``gt`` uses /kitti/gt/pose.
"""

import sys

from visual_odom.cli import main

if __name__ == "__main__":
    sys.exit(main(["odometer", *sys.argv[1:]]))
