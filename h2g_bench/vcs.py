"""Which code produced a result: the git commit recorded in result rows and checkpoint provenance."""

from __future__ import annotations

import functools
import subprocess
from pathlib import Path

# What counts as the code. Results (leaderboard/runs) and shipped weights (methods/*/checkpoints) are
# tracked too, but a rebuild rewrites them file by file: counting them would mark every row and every
# checkpoint after the first as produced by edited code. Weights have their own checkpoint_hash.
CODE_PATHS = (":(top)h2g_bench", ":(top)methods", ":(top)envs", ":(top)pyproject.toml",
              ":(top,exclude,glob)methods/*/checkpoints/**")


@functools.lru_cache(maxsize=1)
def code_commit() -> str:
    """Short commit of the installed source tree, ``+dirty`` when its code differs from it.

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
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", *CODE_PATHS],
                               capture_output=True, text=True, timeout=5, cwd=here).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    sha = commit.stdout.strip()
    return f"{sha}+dirty" if sha and dirty else sha
