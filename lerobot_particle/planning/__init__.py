"""Planning (thesis 4.3.2, 4.4): M candidates -> Mahalanobis selection -> rotation correction
-> rigid poses -> (optional) kinematic feasibility for an arm. Pure numpy on top of
:mod:`lerobot_particle.geometry`."""

from .feasibility import TrackIK, tool_offset_from_observation, track_ik
from .kinematics import ARMS, ArmKinematics, forward_kinematics, get_arm, tool_pose_and_jacobian
from .plan import Plan, plan_from_candidates

__all__ = ["ARMS", "ArmKinematics", "Plan", "TrackIK", "forward_kinematics", "get_arm", "plan_from_candidates",
           "tool_offset_from_observation", "tool_pose_and_jacobian", "track_ik"]
