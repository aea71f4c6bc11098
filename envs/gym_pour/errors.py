"""The one exception type of gym_pour."""


class PourEnvError(ValueError):
    """Bad input to a gym_pour environment or builder (action, variant, configuration, option).

    The message names the offending field, the value seen and the valid options.
    """
