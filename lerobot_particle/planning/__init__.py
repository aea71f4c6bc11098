"""Planning (thesis 4.3.2, 4.4): M candidates -> Mahalanobis selection -> rotation correction
-> rigid poses. Pure numpy on top of :mod:`lerobot_particle.geometry`."""

from .plan import Plan, plan_from_candidates

__all__ = ["Plan", "plan_from_candidates"]
