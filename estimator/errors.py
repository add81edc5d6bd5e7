"""The one error type of the estimator package."""


class EstimatorError(Exception):
    """A user-facing error: its message names the file, key, frame or argument at fault.

    Command-line entry points print it as one line and exit non-zero.
    """
