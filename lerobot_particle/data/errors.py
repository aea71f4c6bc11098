"""The one exception type of the data layer."""

from ..errors import ParticleError


class ParticleDataError(ParticleError):
    """Bad particle-track data: a missing field, a wrong shape or dtype, a broken file.

    The message names the file or dataset, the field, what was seen and the fix.
    (A :class:`~lerobot_particle.errors.ParticleError`, hence still a ``ValueError``.)
    """
