"""What every command-line entry point of the package shares: one-line errors."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from estimator.errors import EstimatorError


class ArgumentParser(argparse.ArgumentParser):
    """An argparse parser whose usage errors are one line: ``prog: error: message``."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def run(
    main: Callable[[list[str] | None], int | None],
    argv: list[str] | None = None,
    errors: tuple[type[Exception], ...] = (EstimatorError,),
) -> int:
    """Run ``main``; one of ``errors`` (by default ``EstimatorError``) becomes one line on
    stderr and exit status 1, Ctrl-C exit status 130 (whatever was finished is kept by the
    commands themselves)."""
    try:
        return int(main(argv) or 0)
    except errors as e:
        print(f"error: {one_line(str(e))}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def one_line(text: str) -> str:
    """``text`` with line breaks and other control characters escaped (``\\n``, ``\\x1b``), so
    that a message quoting a file's contents or names prints as one line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


__all__ = ["ArgumentParser", "one_line", "positive_int", "run"]
