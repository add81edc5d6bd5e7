"""The runner of every teleop command line (``python -m teleop.<module>``).

A teleop command fails on its own errors (``TeleopError``) and on the estimator's it calls into
(a checkpoint, a recording's depth, an object file: ``EstimatorError``); both are user-facing.
``run`` prints either as one line on stderr and exits 1, Ctrl-C exits 130
(``estimator.cli.run``).
"""

from __future__ import annotations

from collections.abc import Callable

from estimator import cli
from estimator.errors import EstimatorError
from teleop import TeleopError

ERRORS = (TeleopError, EstimatorError)  # what a teleop command reports as one line


def run(main: Callable[[list[str] | None], int | None], argv: list[str] | None = None) -> int:
    """Run a teleop command's ``main``: ``estimator.cli.run`` with ``ERRORS``."""
    return cli.run(main, argv, errors=ERRORS)


__all__ = ["ERRORS", "run"]
