"""The runs of the rebuild (``tools/rebuild_results.py``) that the committed leaderboard does not hold yet.

A rebuild may span sittings (the revision-4 one did: issue 19 item 7). Rows of two datasets must never
pool into one leaderboard, so a run not yet re-executed has its old rows removed and is listed here;
its table lines read "not run" until ``python tools/rebuild_results.py --only runs`` adds it (it
resumes). The tests that need every run skip exactly these and fail on any other gap; empty the set
when the rows are committed. Empty: every run of the revision-5 rebuild is committed.
"""

NOT_YET_REBUILT: frozenset[str] = frozenset()


def pending(label: str, split: str = "test") -> bool:
    return f"{label}__{split}" in NOT_YET_REBUILT
