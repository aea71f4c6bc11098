"""The one exception type of the data layer."""


class ParticleDataError(ValueError):
    """Bad particle-track data: a missing field, a wrong shape or dtype, a broken file.

    The message names the file or dataset, the field, what was seen and the fix.
    """
