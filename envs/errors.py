"""The envs package's single error type for bad input."""


class ConfigError(ValueError):
    """Bad scenario or wrapper configuration; the message names the key and the value."""
