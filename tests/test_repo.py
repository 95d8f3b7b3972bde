"""The repository is self-contained: no file refers to paths outside it (the design lives in
docs/design.md, cited as "docs/design.md section N")."""

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SKIP_DIRS = {".git", ".venv", "__pycache__", ".pytest_cache", ".ruff_cache"}

# Built by concatenation so that this file does not contain what it looks for.
NEEDLES = ("../" + "shared", "shared" + " folder", "shared/" + "DESIGN", "/" + "work/")
BARE_CITATION = re.compile(r"\b" + "DESIGN" + r"(?:\.md)?`?,? section")


def repo_files() -> list[Path]:
    """Tracked files (git ls-files), or every file outside SKIP_DIRS where git is not
    available."""
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                             check=True).stdout
        files = [ROOT / name for name in out.decode().split("\0") if name]
    except (OSError, subprocess.CalledProcessError):
        files = [p for p in ROOT.rglob("*")
                 if not SKIP_DIRS & set(p.relative_to(ROOT).parts)]
    return [p for p in files if p.is_file()]


def text_of(path: Path) -> str | None:
    data = path.read_bytes()
    if b"\0" in data[:8192]:
        return None                      # binary (checkpoints, images)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


def test_no_file_refers_outside_the_repository():
    offending = []
    for path in repo_files():
        text = text_of(path)
        if text is None:
            continue
        for number, line in enumerate(text.splitlines(), 1):
            found = [n for n in NEEDLES if n in line]
            if BARE_CITATION.search(line):
                found.append("bare DESIGN citation (write 'docs/design.md section N')")
            if found:
                offending.append(f"{path.relative_to(ROOT)}:{number}: {', '.join(found)}: "
                                 f"{line.strip()[:120]}")
    assert not offending, "references outside the repository:\n" + "\n".join(offending)


def test_the_design_is_in_the_repository_and_numbered():
    design = (ROOT / "docs" / "design.md").read_text()
    numbers = [int(n) for n in re.findall(r"^## (\d+)\. ", design, re.MULTILINE)]
    assert numbers == list(range(1, len(numbers) + 1)) and len(numbers) >= 11
    cited = set()
    for path in repo_files():
        text = text_of(path)
        if text is not None:
            cited |= {int(n) for n in re.findall(r"docs/design\.md,? section (\d+)", text)}
    assert cited <= set(numbers), f"citations of missing sections: {sorted(cited - set(numbers))}"
