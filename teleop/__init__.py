"""Teleoperation of dexterous robot hands from estimated human hand joints."""


class TeleopError(Exception):
    """A user-facing error of the teleop package: its message names the file, key or frame at
    fault. Command-line entry points print it as one line and exit non-zero."""


__all__ = ["TeleopError"]
