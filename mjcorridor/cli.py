"""What every command-line tool of the project shares: bad input gets one line on stderr,
``error: ...``, and exit status 2, never a traceback.

    parser = cli.ArgumentParser(description=...)
    ...
    if __name__ == "__main__":
        cli.run(main)            # main(argv=None) parses with the parser above
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

USAGE_ERRORS = (ValueError, FileNotFoundError, FileExistsError, IsADirectoryError,
                NotADirectoryError, PermissionError)
"""Exceptions that mean the user's input was bad (raised with a one-line message)."""


def fail(message: str) -> NoReturn:
    """Print ``error: message`` (first line only) to stderr and exit with status 2."""
    lines = str(message).strip().splitlines() or ["unknown error"]
    print(f"error: {lines[0]}", file=sys.stderr)
    raise SystemExit(2)


class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """The description (a module docstring) and epilog as written, and each option's default
    once: not where the help already says what the default is, nor for a default of None
    (the help says what leaving the option out does)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if "default" in text.lower() or action.default is None:
            return text
        return super()._get_help_string(action)


class ArgumentParser(argparse.ArgumentParser):
    """argparse, but a bad argument prints one ``error:`` line (not the usage block)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        kwargs.setdefault("allow_abbrev", False)   # --seed is not a prefix of --seeds
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        fail(f"{message} (see {self.prog} --help)")


def _number(kind: type, text: str, low: float, strict: bool):
    try:
        value = kind(text)
    except ValueError:
        what = "an integer" if kind is int else "a number"
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
    if not (value > low if strict else value >= low):   # NaN fails both
        raise argparse.ArgumentTypeError(f"must be {'>' if strict else '>='} {low:g}, got {text}")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    return _number(int, text, 1, strict=False)


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    return _number(int, text, 0, strict=False)


def positive_float(text: str) -> float:
    """argparse type: a number > 0."""
    return _number(float, text, 0.0, strict=True)


def non_negative_float(text: str) -> float:
    """argparse type: a number >= 0."""
    return _number(float, text, 0.0, strict=False)


GL_OFFSCREEN = ("egl", "osmesa")
"""MUJOCO_GL values that render without a display."""
GL_WINDOW = ("glfw", "glx", "enable", "enabled", "on", "true", "1")
"""MUJOCO_GL values that draw through a window system (an X or Wayland display)."""
GL_OFF = ("disable", "disabled", "off", "false", "0")
"""MUJOCO_GL values that turn MuJoCo's rendering off."""


def unknown_gl() -> str | None:
    """Why the environment's MUJOCO_GL cannot work, if it names no backend MuJoCo knows
    (MuJoCo would raise at import, deep inside whichever module imports it first)."""
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if chosen and chosen not in (*GL_OFFSCREEN, *GL_WINDOW, *GL_OFF):
        return (f"MUJOCO_GL={chosen} is not a GL backend MuJoCo knows (use egl or osmesa "
                f"off-screen, glfw with a display)")
    return None


CLOSED_PIPE_STATUS = 141
"""Exit status when the reader of stdout is gone (128 + SIGPIPE, as a shell reports it)."""


def run(main: Callable[..., object], argv: list[str] | None = None) -> None:
    """Call main(argv); a usage error (USAGE_ERRORS) becomes one ``error:`` line, exit 2 (so
    does a MUJOCO_GL that names no backend, before anything runs); a
    reader that closed its end of the pipe (``... | head -1``) ends it quietly, with
    CLOSED_PIPE_STATUS and no traceback."""
    if (why := unknown_gl()) is not None:
        fail(why)
    try:
        try:
            main(argv)
        except USAGE_ERRORS as err:
            fail(str(err))
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            raise SystemExit(130) from None
        finally:
            sys.stdout.flush()        # a closed pipe shows when the last output is written
    except BrokenPipeError:
        # Python would flush stdout again at exit and report the same error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        raise SystemExit(CLOSED_PIPE_STATUS) from None


def absent(path: str | Path) -> str:
    """Why an existing file was not found at `path`: "does not exist" or "is a directory,
    not a file" (for the one-line errors of the readers)."""
    return "is a directory, not a file" if Path(path).is_dir() else "does not exist"


def writable_file(path: Path, option: str, suffix: str) -> None:
    """Refuse, before any work, an output file that cannot be written: a wrong suffix, a
    directory, or a place where no file can be made (ValueError naming `option`). Makes the
    parent folders; an existing file is left as it is."""
    if path.suffix.lower() != suffix:
        raise ValueError(f"{option} must be a {suffix} file, got {path}")
    if path.is_dir():
        raise ValueError(f"{option} {path} is a directory, not a {suffix} file")
    existed = path.exists()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("ab"):
            pass
    except OSError as err:
        raise ValueError(f"cannot write {option} {path}: {err.strerror or err}") from None
    if not existed:
        path.unlink()


SAFETY_HELP = ("the safety filter the policy flies through (docs/safety.md): none; cbf, the "
               "smallest change of each UAV's acceleration that keeps its barrier "
               "constraints (pairs, walls, obstacles); rta, a monitor that hands a UAV "
               "about to lose separation to a recovery controller until it is clear")
"""The --safety option's help, shared by every command that flies a policy."""


def add_safety(parser: argparse.ArgumentParser) -> None:
    """--safety none|cbf|rta (default none): EnvConfig.safety's mode for the run."""
    from .config import SAFETY_MODES

    parser.add_argument("--safety", choices=SAFETY_MODES, default="none", help=SAFETY_HELP)
