"""Which code produced a result: the git commit recorded in result rows and checkpoint provenance."""

from __future__ import annotations

import functools
import subprocess
from pathlib import Path


@functools.lru_cache(maxsize=1)
def code_commit() -> str:
    """Short commit of the installed source tree, ``+dirty`` when tracked files differ from it.

    Empty when the package does not run from a git checkout (a wheel install). Cached: a process
    scores many rows with the same code, and asking git once per row would dominate small runs.
    """
    return commit_of(Path(__file__).resolve().parent)


def commit_of(here: Path) -> str:
    """``code_commit`` for the checkout that holds ``here``."""
    try:
        commit = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True,
                                timeout=5, cwd=here)
        if commit.returncode != 0:
            return ""
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, timeout=5, cwd=here).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    sha = commit.stdout.strip()
    return f"{sha}+dirty" if sha and dirty else sha
