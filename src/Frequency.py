"""The exercise's Frequency module: ``Frequency.tick()`` paces the student's loop."""

from visual_odom import hal as _hal

_hal.init_rclpy()
_timer = _hal.LoopTimer()


def tick(ideal_rate: float = 50) -> None:
    """Sleep the rest of the period since the previous tick; the measured rate goes to the viewer."""
    _hal.client().publish_loop_rate(_timer.tick(ideal_rate))
