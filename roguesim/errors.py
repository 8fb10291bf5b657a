"""The roguesim application's single error type for bad input."""


class RoguesimError(ValueError):
    """Bad command-line input or dataset files; the message names the file, column or value."""
