"""What every command-line tool of the project shares: bad input gets one line on stderr,
``error: ...``, and exit status 2, never a traceback.

    parser = cli.ArgumentParser(description=...)
    ...
    if __name__ == "__main__":
        cli.run(main)            # main(argv=None) parses with the parser above
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import NoReturn

USAGE_ERRORS = (ValueError, FileNotFoundError, IsADirectoryError, NotADirectoryError,
                PermissionError)
"""Exceptions that mean the user's input was bad (raised with a one-line message)."""


def fail(message: str) -> NoReturn:
    """Print ``error: message`` (first line only) to stderr and exit with status 2."""
    lines = str(message).strip().splitlines() or ["unknown error"]
    print(f"error: {lines[0]}", file=sys.stderr)
    raise SystemExit(2)


class ArgumentParser(argparse.ArgumentParser):
    """argparse, but a bad argument prints one ``error:`` line (not the usage block)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", argparse.ArgumentDefaultsHelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        fail(f"{message} (see {self.prog} --help)")


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def run(main: Callable[..., object], argv: list[str] | None = None) -> None:
    """Call main(argv); a usage error (USAGE_ERRORS) becomes one ``error:`` line, exit 2."""
    try:
        main(argv)
    except USAGE_ERRORS as err:
        fail(str(err))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        raise SystemExit(130) from None
