"""The one exception type of the policy layer."""

from ..errors import ParticleError


class ParticlePolicyError(ParticleError):
    """Bad input to the particle policy: a missing feature, an unknown action label, a wrong
    shape, a checkpoint of another policy type. The message names what was seen and the fix.
    (A :class:`~lerobot_particle.errors.ParticleError`, hence still a ``ValueError``.)"""
