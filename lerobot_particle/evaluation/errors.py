"""Typed errors of the evaluation (grid-eval, experiments, baseline-eval, results page)."""

from __future__ import annotations

from ..errors import ParticleError


class EvaluationError(ParticleError):
    """Bad input to an evaluation: a trial count, worker count, configuration name, policy
    override, ... The command line prints it on one line and exits 2.
    (A :class:`~lerobot_particle.errors.ParticleError`, hence still a ``ValueError``.)"""
