"""The one exception type of the geometry layer."""

from ..errors import ParticleError


class GeometryError(ParticleError):
    """Bad input to a geometry function: wrong shape, non-finite values, degenerate point sets.

    The message names the argument, what was seen and how to fix it.
    (A :class:`~lerobot_particle.errors.ParticleError`, hence still a ``ValueError``.)
    """
