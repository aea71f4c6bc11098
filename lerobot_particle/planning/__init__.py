"""Planning (thesis 4.3.2, 4.4): M candidates -> Mahalanobis selection -> rotation correction
-> rigid poses -> execution poses -> (optional) kinematic feasibility for an arm -> actions.
Numpy on top of :mod:`lerobot_particle.geometry`; the arm's kinematics through pytorch-kinematics."""

from .actions import displacement_actions, relative_pose_actions, world_displacements
from .feasibility import TrackIK, tool_offset_from_observation, track_ik
from .kinematics import (
    KNOWN_ARMS,
    ArmKinematics,
    description_path,
    forward_kinematics,
    get_arm,
    joint_positions,
    load_arm,
    tool_pose_and_jacobian,
)
from .plan import Feasibility, Plan, PlanResult, plan_from_candidates
from .planner import ArmState, Planner, PlannerConfig

__all__ = ["KNOWN_ARMS", "ArmKinematics", "ArmState", "Feasibility", "Plan", "PlanResult", "Planner", "PlannerConfig",
           "TrackIK", "description_path", "displacement_actions", "forward_kinematics", "get_arm", "joint_positions", "load_arm",
           "plan_from_candidates",
           "relative_pose_actions", "tool_offset_from_observation", "tool_pose_and_jacobian", "track_ik",
           "world_displacements"]
