"""The project's error classes: one base, one subclass per concern.

Every message says what the user should do; the CLI prints it as one line and exits 1.
"""


class VisualOdomError(Exception):
    """Base of every error this project raises on purpose."""


class BagError(VisualOdomError):
    """A bag cannot be found, read, or lacks what the command needs."""


class VideoError(VisualOdomError):
    """A video file cannot be opened or holds no frames."""


class CalibrationError(VisualOdomError):
    """A calibration file cannot be read."""


class ImageEncodingError(VisualOdomError):
    """An image message has an encoding or layout this project cannot decode."""


class HalError(VisualOdomError):
    """The HAL cannot answer: the runtime is not running or has not published what is asked."""


class StudentCodeError(VisualOdomError):
    """The student's file is missing or cannot be compiled."""


class KittiError(VisualOdomError):
    """A KITTI odometry folder is incomplete or malformed."""


class OdometryError(VisualOdomError):
    """The odometry was given an image or a parameter it cannot use."""


class TrajectoryFileError(VisualOdomError):
    """A trajectory file cannot be read or written."""


class OdometerParameterError(VisualOdomError):
    """A parameter or flag of the odometer node has a value it cannot use."""
