"""The case counts of each listed revision's committed `mini` pack, shared by the tests that check them.

Empty cases are objects that could not perform their cases' motions in any of the 60 takes, left empty
rather than filled with another motion (docs/data.md): revision 4 test-001 (1 of 8) and test-024 (5 of 8);
revision 5 the same two and test-032 (6 of 7). Revisions before 4 fill every case of the paper's sizes
(186 / 36 / 80, 20 per viewpoint).
"""

MINI_PACK_COUNTS = {4: {"test": 179, "hand-scale": 35, "viewpoint": 78},
                    5: {"test": 180, "hand-scale": 35, "viewpoint": 76}}
# the viewpoint split's cases per viewpoint, sorted
MINI_PACK_VIEWPOINTS = {4: [19, 19, 20, 20], 5: [19, 19, 19, 19]}
PAPER_COUNTS = {"test": 186, "hand-scale": 36, "viewpoint": 80}
