"""Visual baseline (thesis 5.3 comparison): LeRobot's own policies trained on robot demonstrations.

:mod:`.record` records scripted, varied Franka pours as a camera-based LeRobotDataset.
"""

from .record import (
    BASELINE_CONFIGURATIONS,
    RecordConfig,
    RobotDemoError,
    record_robot_demos,
)

__all__ = ["BASELINE_CONFIGURATIONS", "RecordConfig", "RobotDemoError", "record_robot_demos"]
