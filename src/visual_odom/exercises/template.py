"""Visual 3D Odometry — your starting file.

Run it:  visual-odom run template.py --bag BAG   (or --video FILE)

Coordinates: camera 0's optical frame at frame 0 (x right, y down, z forward, metres), the
frame of WebGUI.getGT(). The loop runs at 50 Hz and frames come at 10 Hz: getFrameIndex()
tells a new frame from one you already processed.
"""

import Frequency
import WebGUI

K = WebGUI.getCameraMatrix()  # 3×3 intrinsics of the input camera
last_frame = -1

while True:
    image = WebGUI.getImage()
    if image is not None and WebGUI.getFrameIndex() != last_frame:
        last_frame = WebGUI.getFrameIndex()

        # --- your odometry goes here: track features, estimate the motion, integrate it
        position = [0.0, 0.0, 0.0]

        WebGUI.showImage(image)
        WebGUI.showEstimatedPoint(position)
    Frequency.tick()
