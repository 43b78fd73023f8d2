"""The runs of the rebuild (``tools/rebuild_results.py``) that the committed leaderboard does not hold yet.

The revision-4 rebuild (issue 19 item 7) spans two sittings: every checkpoint was retrained and the
runs below were not yet executed when the default moved to revision 4. Their revision-3 rows were
removed rather than kept (rows of two datasets must never pool into one leaderboard), so their table
lines read "not run" until ``python tools/rebuild_results.py --only runs`` adds them (it resumes).
The tests that need every run skip exactly these and fail on any other gap; empty this set when the
rows are committed.
"""

NOT_YET_REBUILT: frozenset[str] = frozenset({
    # Tables 4-6: the ablations (DDPM-500, about 12 min each on 2 cores)
    "cosmoh2g-no-end-action__test", "direct__test", "cosmoh2g-no-contact-map__test", "cosmoh2g-matrix__test",
    "cosmoh2g-quat__test",
    # the samplers beside the paper's (the same checkpoints)
    "cosmoh2g-ddim50__test", "cosmoh2g-ddim10__test", "im2flow2act-ddpm50__test",
    # what depth gave the track-based baselines (issue 19 item 4)
    "3dflowaction-mono__test",
})


def pending(label: str, split: str = "test") -> bool:
    return f"{label}__{split}" in NOT_YET_REBUILT
