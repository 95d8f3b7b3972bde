"""The shipped policies, found by name from any directory: ``resolve("transrl-4")``.

The files are ``assets/policies/*.pt`` of the repository; an installed wheel carries them as
package data in ``mjcorridor/_policies/`` (pyproject.toml maps the one folder to the other),
so a name works in a checkout and after ``pip install .`` alike. ``fitting(config)`` reads
each file's observation layout to name the shipped policies that fly an env; everything
else imports nothing but pathlib.
"""

from __future__ import annotations

import functools
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
INSTALLED = PACKAGE / "_policies"
"""Where an installed wheel holds the shipped policies."""
CHECKOUT = PACKAGE.parent / "assets" / "policies"
"""Where a checkout of the repository (an editable install) holds them."""
SUFFIX = ".pt"


def policy_dir() -> Path:
    """The folder of the shipped policy files (that of the wheel where installed)."""
    return INSTALLED if INSTALLED.is_dir() else CHECKOUT


def names() -> tuple[str, ...]:
    """The shipped policies' names (file names without .pt), sorted."""
    folder = policy_dir()
    return tuple(sorted(p.stem for p in folder.glob(f"*{SUFFIX}"))) if folder.is_dir() else ()


def is_name(text: str | Path) -> bool:
    """Whether `text` reads as a policy name rather than a path: no folder, no suffix."""
    text = str(text)
    return bool(text) and "/" not in text and "\\" not in text and not Path(text).suffix


def path_of(name: str) -> Path:
    """The file of the shipped policy `name` (case-insensitive: "TransRL-4" is transrl-4);
    ValueError listing the shipped names in one line for any other name."""
    known = {n.lower(): n for n in names()}
    if str(name).lower() not in known:
        raise ValueError(f"unknown policy {str(name)!r}: not a file, nor a shipped policy "
                         f"({', '.join(known.values()) or 'none shipped'})")
    return policy_dir() / f"{known[str(name).lower()]}{SUFFIX}"


def resolve(policy: str | Path) -> Path:
    """A policy file: `policy` itself where it is a file or reads as a path (a missing file
    is the reader's error), else the shipped policy of that name (ValueError listing the
    names)."""
    if Path(policy).is_file() or not is_name(policy):
        return Path(policy)
    return path_of(str(policy))


def existing(policy: str | Path) -> Path:
    """resolve(policy), which must be a file: FileNotFoundError (a missing or folder path)
    or ValueError (an unknown name), one line each, naming it."""
    path = resolve(policy)
    if not path.is_file():
        why = "is a directory, not a file" if path.is_dir() else "does not exist"
        raise FileNotFoundError(f"policy file {path} {why}")
    return path


@functools.cache
def _layout(path: Path, stamp: tuple[int, int]) -> dict | None:
    """The observation layout a shipped TransRL file records, None for another kind (a
    BenchMARL policy file). Read weights-only, as every shipped file is; the checkpoint
    loader's checks are not needed for the package's own files, and it resolves names
    here (imports flow one way). (stamp, the file's mtime and size, is in the cache key: a
    rewritten file is read again.)"""
    import torch

    saved = torch.load(path, map_location="cpu", weights_only=True)
    return saved.get("layout") if isinstance(saved, dict) else None


def layouts() -> dict[str, dict]:
    """{name: observation layout} of the shipped TransRL policies, read from their files."""
    found = {}
    for name in names():
        path = policy_dir() / f"{name}{SUFFIX}"
        info = path.stat()
        layout = _layout(path, (info.st_mtime_ns, info.st_size))
        if layout is not None:
            found[name] = layout
    return found


def fitting(config) -> tuple[str, ...]:
    """The shipped TransRL policies whose observation layout fits `config` (an EnvConfig):
    those that fly its env as they were trained."""
    from .observations import check_layout

    fit = []
    for name, layout in layouts().items():
        try:
            check_layout(layout, config)
        except ValueError:
            continue
        fit.append(name)
    return tuple(fit)
