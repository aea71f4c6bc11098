"""The one exception type of the geometry layer."""


class GeometryError(ValueError):
    """Bad input to a geometry function: wrong shape, non-finite values, degenerate point sets.

    The message names the argument, what was seen and how to fix it.
    """
