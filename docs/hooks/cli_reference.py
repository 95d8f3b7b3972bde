"""MkDocs hooks: the command-line reference from every ``--help``, and the repository's pictures.

The pictures of ``assets/media/`` and ``results/`` are served as ``repo/<path>`` (pages link
them as ``../repo/results/fig6.png`` and so on), so they are not copied into ``docs/``.

``docs/reference/cli.md`` holds the marker line below; the hook replaces it with one section per
``mjcorridor`` command of ``COMMANDS``, each its own ``--help`` output (run from the repository root
with this interpreter, ``COLUMNS=100``), so the page cannot drift from the code. A command that
fails fails the build with its error.
"""

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from mkdocs.structure.files import File

from mjcorridor.commands import COMMANDS as SUBCOMMANDS

ROOT = Path(__file__).resolve().parents[2]
PICTURES = ("assets/media/*.png", "results/*.png", "results/*/*.png", "results/*/*/*.png")
MARKER = "<!-- cli-reference: generated from every command's --help at build time -->"

EXTRA = (("benchmarl", "fig6"), ("benchmarl", "export"), ("scene", "build"), ("scene", "check"),
         ("scene", "regen"), ("scene", "view"))
"""Sub-subcommands with their own --help."""
COMMANDS = [[name] for name in SUBCOMMANDS if name != "view"] + [list(c) for c in EXTRA]
"""Every ``mjcorridor`` subcommand (``view`` is ``scene view``, listed once) and EXTRA."""


def help_text(command: list[str]) -> str:
    """The ``--help`` output of ``mjcorridor COMMAND`` (run as ``python -m mjcorridor``); a
    RuntimeError naming it if it fails."""
    env = {**os.environ, "COLUMNS": "100", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    out = subprocess.run([sys.executable, "-m", "mjcorridor", *command, "--help"], cwd=ROOT,
                         env=env, capture_output=True, text=True, timeout=300)
    if out.returncode != 0:
        raise RuntimeError(f"mjcorridor {' '.join(command)} --help failed: "
                           f"{out.stderr.strip().splitlines()[-1:]}")
    return out.stdout.rstrip()


def reference() -> str:
    """The generated Markdown: a section and a text block per command."""
    with ThreadPoolExecutor(max_workers=2) as pool:
        helps = list(pool.map(help_text, COMMANDS))
    sections = [f"## `mjcorridor {' '.join(c)}`\n\n```text\n{h}\n```\n"
                for c, h in zip(COMMANDS, helps, strict=True)]
    return "\n".join(sections)


def on_page_markdown(markdown: str, page, **kwargs) -> str:
    """Fill the CLI reference page's marker with the commands' help (other pages unchanged)."""
    if MARKER not in markdown:
        return markdown
    return markdown.replace(MARKER, reference())


def on_files(files, config, **kwargs):
    """Add the repository's pictures to the site as ``repo/<path>``."""
    for pattern in PICTURES:
        for path in sorted(ROOT.glob(pattern)):
            rel = path.relative_to(ROOT).as_posix()
            files.append(File.generated(config, f"repo/{rel}", abs_src_path=str(path)))
    return files
