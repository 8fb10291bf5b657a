"""The predictor package's single error type for bad input."""


class PredictorError(ValueError):
    """Bad input to the predictor (weights file, trajectory data, settings); the message names it."""
