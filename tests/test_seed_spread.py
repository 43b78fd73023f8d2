"""The evaluation-seed spread (h2g_bench.seed_spread): hand-counted statistics on constructed rows, the
pairing rules (same file, one checkpoint), seed averaging, and its place in the leaderboard. No simulator."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from h2g_bench.formats import csv_text
from h2g_bench.seed_spread import seed_averaged, seed_spread

SUITE = "t"


def _rows(method: str, success: list[bool], *, seed: int, ckpt: str = "ck", topa: list[float] | None = None,
          sha: dict[int, str] | None = None) -> list[dict]:
    rows = []
    for i, s in enumerate(success):
        ep = f"ep-{i:03d}"
        rows.append({"method": method, "suite": SUITE, "split": "test", "seed": seed, "checkpoint_hash": ckpt,
                     "episode_id": ep, "episode_sha256": (sha or {}).get(i, f"sha-{ep}"), "status": "ok",
                     "success": s, "goa_deg": 10.0, "ts": 0.9, "topa_deg": 5.0 if topa is None else topa[i],
                     "key": f"{method}|{ckpt}|{SUITE}|test|{ep}|{seed}", "object_id": f"obj-{i:03d}"})
    return rows


def _seed_pair() -> tuple[list[bool], list[bool]]:
    # 20 episodes: seed 0 solves 0–9; seed 1 solves 2–13 (b = 4 only seed 1: 10–13; c = 2 only seed 0: 0, 1)
    s0 = [i < 10 for i in range(20)]
    s1 = [2 <= i < 14 for i in range(20)]
    return s0, s1


def test_each_seed_against_the_reference_hand_counted():
    s0, s1 = _seed_pair()
    topa1 = [5.0 + (1.0 if i % 2 else 0.0) for i in range(20)]  # seed 1 is 0.5° worse on average
    df = pd.DataFrame(_rows("m", s0, seed=0) + _rows("m", s1, seed=1, topa=topa1))
    sp = seed_spread(df).set_index("seed")
    assert list(sp.index) == [0, 1]
    ref, other = sp.loc[0], sp.loc[1]
    assert ref["SR_pct"] == 50.0 and other["SR_pct"] == 60.0
    assert (other["b"], other["c"]) == (4, 2) and (ref["b"], ref["c"]) == (0, 0)
    assert other["p_value"] == pytest.approx(2 * (1 + 6 + 15) / 64)  # exact McNemar, b + c = 6, min = 2
    assert other["SR_diff"] == pytest.approx(10.0) and other["SR_diff_low"] < 10.0 < other["SR_diff_high"]
    assert other["TOPA_diff"] == pytest.approx(0.5)
    assert ref["SR_diff"] == 0.0 and ref["SR_diff_low"] == ref["SR_diff_high"] == 0.0
    assert ref["SR_seeds_mean"] == pytest.approx(55.0)
    assert ref["SR_seeds_sd"] == pytest.approx(np.std([50.0, 60.0], ddof=1))
    assert set(sp["n_paired"]) == {20} and set(sp["n_seeds"]) == {2} and set(sp["reference_seed"]) == {0}


def test_only_methods_with_several_seeds_get_rows():
    s0, s1 = _seed_pair()
    df = pd.DataFrame(_rows("m", s0, seed=0) + _rows("m", s1, seed=1) + _rows("single", s0, seed=0))
    assert set(seed_spread(df)["method"]) == {"m"}
    assert seed_spread(pd.DataFrame(_rows("single", s0, seed=0))).empty


def test_a_regenerated_episode_is_not_paired_and_another_checkpoint_is_not_a_seed():
    s0, s1 = _seed_pair()
    # seed 1 scored a different file for episodes 0 and 1 (a regenerated case): those two drop out
    df = pd.DataFrame(_rows("m", s0, seed=0) + _rows("m", s1, seed=1, sha={0: "other", 1: "other"}))
    sp = seed_spread(df).set_index("seed")
    assert set(sp["n_paired"]) == {18}
    assert (sp.loc[1, "b"], sp.loc[1, "c"]) == (4, 0)
    # rows of retrained weights at seed 1 are not the same method re-seeded
    df = pd.DataFrame(_rows("m", s0, seed=0) + _rows("m", s1, seed=1, ckpt="retrained"))
    assert seed_spread(df).empty


def test_the_reference_is_the_tables_seed_where_present_else_the_smallest():
    s0, s1 = _seed_pair()
    df = pd.DataFrame(_rows("m", s1, seed=3) + _rows("m", s0, seed=5))
    sp = seed_spread(df).set_index("seed")
    assert set(sp["reference_seed"]) == {3}
    assert (sp.loc[5, "b"], sp.loc[5, "c"]) == (2, 4)


def test_seed_averaged_means_each_episode_over_its_seeds_and_needs_every_seed():
    s0, s1 = _seed_pair()
    df = pd.DataFrame(_rows("m", s0, seed=0) + _rows("m", s1, seed=1))
    avg = seed_averaged(df, "m", SUITE, "test", [0, 1])
    assert list(avg["episode_id"]) == [f"ep-{i:03d}" for i in range(20)]
    expected = [50.0 * (a + b) for a, b in zip(s0, s1)]
    assert avg["SR"].tolist() == expected and set(avg["n_seeds"]) == {2}
    assert seed_averaged(df, "m", SUITE, "test", [0, 1, 2]).empty  # seed 2 has no rows


def test_the_spread_is_the_same_file_whatever_the_row_order():
    s0, s1 = _seed_pair()
    df = pd.DataFrame(_rows("m", s0, seed=0) + _rows("m", s1, seed=1))
    a = csv_text(seed_spread(df))
    b = csv_text(seed_spread(df.sample(frac=1.0, random_state=3).reset_index(drop=True)))
    assert a == b


def test_the_leaderboard_writes_the_spread_and_its_table_section(tmp_path):
    from h2g_bench.leaderboard import write_leaderboard

    s0, s1 = _seed_pair()
    runs = tmp_path / "runs" / SUITE
    runs.mkdir(parents=True)
    for seed, succ in ((0, s0), (1, s1)):
        (runs / f"m__test__seed{seed}.jsonl").write_text(
            "".join(json.dumps(r) + "\n" for r in _rows("m", succ, seed=seed)))
    written = write_leaderboard(tmp_path / "runs", tmp_path / "out", plots=False)
    spread = pd.read_csv(written["seeds"])
    assert list(spread["seed"]) == [0, 1] and list(spread["b"]) == [0, 4]
    md = written["md"].read_text()
    assert "Evaluation-seed spread" in md and "| m | test | 1 | 20 | 60.00 | +10.00 [" in md
    # one seed only: the CSV has its header and no rows, the tables no section
    (runs / "m__test__seed1.jsonl").unlink()
    written = write_leaderboard(tmp_path / "runs", tmp_path / "out", plots=False)
    assert pd.read_csv(written["seeds"]).empty and "Evaluation-seed spread" not in written["md"].read_text()
