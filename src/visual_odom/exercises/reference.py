"""Reference solution (HAL): the project's monocular odometry, with a swappable scale policy.

    visual-odom run reference.py --bag BAG [-- --scale gt|ground|unit] [--detector shi-tomasi|fast]
    visual-odom eval BAG                       # runs this file in lockstep and prints metrics

--scale gt      per-frame scale from the ground truth (the classroom standard; default)
--scale ground  metric scale from the road plane and the camera height (nothing of the truth)
--scale unit    every motion has length 1 (the exercise text's baseline)
Without ground truth (video), gt falls back to unit.
--detector      shi-tomasi (default, as the exercise text teaches) or fast corners
--no-points     do not show the points triangulated at each keyframe (WebGUI.showPoints)
"""

import argparse

import cv2

import Frequency
import WebGUI
from visual_odom.odometry import (
    DETECTOR_NAMES,
    SCALE_NAMES,
    GroundPlaneParams,
    MotionTracker,
    OdometryParams,
    TrajectoryEstimator,
    scale_policy,
)

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--scale", choices=SCALE_NAMES, default="gt")
parser.add_argument("--detector", choices=DETECTOR_NAMES, default="shi-tomasi")
parser.add_argument("--no-points", dest="points", action="store_false", help="do not show 3D points")
parser.add_argument("--camera-height", type=float, default=1.65, help="metres above the road (KITTI: 1.65)")
parser.add_argument("--camera-pitch", type=float, default=0.0, help="downward tilt, radians")
args = parser.parse_args()


class KnownPositions(dict):
    """Odometry frame -> ground-truth xyz, as it arrives with each frame. A frame whose pose the
    bag lacks has no truth: it stands at the nearest frame that has one (so its motion gets no
    scale from the truth) instead of raising KeyError."""

    def __missing__(self, frame):
        if not self:
            raise KeyError(frame)
        return self[min(self, key=lambda known: (abs(known - frame), known))]


true_positions = KnownPositions()
ground = GroundPlaneParams(args.camera_height, args.camera_pitch)
odometer = None
frame, last, lost = 0, -1, False

while True:
    image = WebGUI.getImage()
    if image is not None and WebGUI.getFrameIndex() != last:
        last = WebGUI.getFrameIndex()
        truth = WebGUI.getGT()
        if odometer is None:
            scale = args.scale
            if scale == "gt" and truth is None:
                print("no ground truth with this input: using --scale unit")
                scale = "unit"
            tracker = MotionTracker(WebGUI.getCameraMatrix(), OdometryParams(detector=args.detector))
            policy = scale_policy(scale, true_positions_m=true_positions, ground=ground)
            odometer = TrajectoryEstimator(tracker, policy)
        if truth is not None:
            true_positions[frame] = truth
        motion, pose = odometer.process(image)
        frame += 1
        if motion.got_lost and not lost:
            tracks = f"{motion.num_matches} tracks, {motion.num_inliers} inliers"
            print(f"lost track at frame {last} ({tracks}); restarting there")
        lost = motion.got_lost
        if args.points and motion.motion_estimate_valid:
            WebGUI.showPoints(odometer.points_m())  # before the pose: the pose paces lockstep
        WebGUI.showEstimatedPose(pose)
        debug = image.copy()
        counts = f"tracks {motion.num_matches}  inliers {motion.num_inliers}"
        text = f"frame {last}  {counts}  {motion.runtime_ms:.1f} ms"
        colour = (0, 0, 255) if lost else (0, 255, 0)
        cv2.putText(debug, text, (10, 45), cv2.FONT_HERSHEY_SIMPLEX, 1.4, colour, 3)
        WebGUI.showImage(debug)
    Frequency.tick()
