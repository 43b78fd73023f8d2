"""The claims at another training seed (h2g_bench.training_seeds): which arms are swapped for their
retrained twins, which comparisons are left out and why, hand-counted statistics, and the section in
the leaderboard. Constructed rows; no simulator."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from h2g_bench.comparisons import Arm, Claim, Comparison, compare
from h2g_bench.training_seeds import missing_twins, render_training_seeds, training_seeds, twin_label, twins

SUITE = "t"
N = 20


def _rows(method: str, solved: range | list[int], *, ckpt: str, seed: int = 0, split: str = "test") -> list[dict]:
    return [{"method": method, "suite": SUITE, "split": split, "seed": seed, "checkpoint_hash": ckpt,
             "episode_id": f"ep-{i:03d}", "episode_sha256": f"sha-{i:03d}", "status": "ok", "success": i in solved,
             "goa_deg": 10.0, "ts": 0.9, "topa_deg": 5.0, "object_id": f"obj-{i:03d}",
             "key": f"{method}|{ckpt}|{SUITE}|{split}|ep-{i:03d}|{seed}"} for i in range(N)]


# "a" is the claimed-better method; "b" learned with a twin, "c" learned without one, "free" trains nothing
CLAIMS = (Claim("a-beats-all", 2, "a beats each", "test", "superior",
                tuple(Comparison(Arm("a"), Arm(x)) for x in ("b", "c", "free"))),
          Claim("free-vs-free", 3, "free twice", "test", "superior", (Comparison(Arm("free"), Arm("free")),)))


def _frame() -> pd.DataFrame:
    return pd.DataFrame(
        _rows("a", range(0, 10), ckpt="a0") + _rows(twin_label("a", 1), range(0, 14), ckpt="a1")
        + _rows("b", range(0, 6), ckpt="b0") + _rows("b-train-seed1", range(0, 16), ckpt="b1")
        + _rows("c", range(0, 2), ckpt="c0") + _rows("free", range(0, 4), ckpt=""))


def test_twins_are_named_by_label_and_need_their_base():
    df = pd.concat([_frame(), pd.DataFrame(_rows("orphan-train-seed2", range(3), ckpt="o2"))])
    assert twins(df) == {1: {"a", "b"}}
    assert twin_label("a", 0) == "a" and twin_label("a", 3) == "a-train-seed3"


def test_learned_arms_take_their_twins_and_untrained_ones_stand_for_every_seed():
    out = training_seeds(_frame(), SUITE, claims=CLAIMS, n_boot=200)
    claims = out[out["row"] == "claim"].set_index("method_b")
    # a vs c cannot be re-run (c has no seed-1 checkpoint); free vs free is the same at every seed
    assert sorted(claims.index) == ["b", "free"]
    assert (claims.loc["b", "label_a"], claims.loc["b", "label_b"]) == ("a-train-seed1", "b-train-seed1")
    assert (claims.loc["free", "label_a"], claims.loc["free", "label_b"]) == ("a-train-seed1", "free")
    # hand-counted: a at seed 1 solves 0–13 (70 %), b at seed 1 0–15 (80 %): b = 0, c = 2
    row = claims.loc["b"]
    assert (row["SR_a"], row["SR_b"], row["SR_diff"]) == (70.0, 80.0, pytest.approx(-10.0))
    assert (row["b"], row["c"]) == (0, 2) and row["p_value"] == pytest.approx(0.5)
    assert row["verdict"] == "inconclusive"
    # at seed 0, a (0–9) beats b (0–5) by 4 discordant episodes only: the seed-0 column is compare()'s
    seed0 = compare(_frame(), SUITE, claims=CLAIMS, n_boot=200).set_index("method_b")
    assert row["verdict_train_seed0"] == seed0.loc["b", "verdict"]
    assert claims.loc["free", "SR_a"] == 70.0 and claims.loc["free", "SR_b"] == 20.0
    assert claims.loc["free", "verdict"] == "reproduced"  # b = 10, c = 0: p = 2 / 1024
    assert missing_twins(_frame(), SUITE, claims=CLAIMS) == {1: {"c": ["test"]}}


def test_each_twin_against_its_shipped_checkpoint():
    out = training_seeds(_frame(), SUITE, claims=CLAIMS, n_boot=200)
    tw = out[out["row"] == "twin"].set_index("label_a")
    assert sorted(tw.index) == ["a-train-seed1", "b-train-seed1"]
    assert (tw.loc["a-train-seed1", "SR_a"], tw.loc["a-train-seed1", "SR_b"]) == (70.0, 50.0)
    assert (tw.loc["b-train-seed1", "b"], tw.loc["b-train-seed1", "c"]) == (10, 0)
    assert set(tw["label_b"]) == {"a", "b"} and set(tw["train_seed"]) == {1}


def test_a_claim_split_without_twin_rows_is_named_not_guessed():
    claims = (Claim("groups", 7, "a on its own split", "hand-scale", "superior", (Comparison(Arm("a"), Arm("free")),)),)
    df = pd.concat([_frame(), pd.DataFrame(_rows("a", range(5), ckpt="a0", split="hand-scale")
                                           + _rows("free", range(2), ckpt="", split="hand-scale"))])
    out = training_seeds(df, SUITE, claims=claims, n_boot=200)
    assert out[out["row"] == "claim"].empty
    assert missing_twins(df, SUITE, claims=claims) == {1: {"a": ["hand-scale"]}}
    md, _ = render_training_seeds(out, missing_twins(df, SUITE, claims=claims))
    assert "`a` (hand-scale)" in md


def test_a_claim_between_groups_of_one_method_counts_each_group_and_tests_unpaired():
    """Tables 7 and 8 compare groups of one method's episodes (adults against children): at another
    training seed the twin's groups are compared, with each group's episode count and Fisher's test."""
    claims = (Claim("groups", 7, "adults beat children", "test", "superior",
                    (Comparison(Arm("a", "who", ("adult",)), Arm("a", "who", ("child",))),), paired=False),)
    df = _frame()
    df["who"] = ["adult" if int(e[-3:]) < 12 else "child" for e in df["episode_id"]]
    out = training_seeds(df, SUITE, claims=claims, n_boot=200)
    row = out[out["row"] == "claim"].iloc[0]
    # the twin a-train-seed1 solves 0–13: all 12 adults (0–11), 2 of the 8 children
    assert (row["label_a"], row["label_b"], bool(row["paired"])) == ("a-train-seed1", "a-train-seed1", False)
    assert (row["n_a"], row["n_b"], row["n_paired"]) == (12, 8, 0)
    assert (row["SR_a"], row["SR_b"]) == (100.0, 25.0)
    assert row["p_value"] == pytest.approx(0.0007224, rel=1e-3)  # Fisher's exact, two-sided: 12/12 against 2/8
    md, _ = render_training_seeds(out)
    assert "| 7 | a-train-seed1 [who=adult] | a-train-seed1 [who=child] | 1 | 12 / 8 |" in md


def test_no_twins_no_rows_and_no_section():
    df = _frame()
    df = df[~df["method"].str.contains("train-seed")]
    out = training_seeds(df, SUITE, claims=CLAIMS, n_boot=200)
    assert out.empty and render_training_seeds(out) == ("", "")


def test_the_leaderboard_writes_the_section_and_its_csv(tmp_path):
    from h2g_bench.leaderboard import write_leaderboard

    runs = tmp_path / "runs" / SUITE
    runs.mkdir(parents=True)
    for method, rows in _frame().groupby("method"):
        (runs / f"{method}__test__seed0.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows.to_dict("records")))
    written = write_leaderboard(tmp_path / "runs", tmp_path / "out", plots=False)
    csv = pd.read_csv(written["training_seeds"])
    assert set(csv["row"]) == {"twin"}  # the real claims name methods these rows do not have
    md = (tmp_path / "out" / "tables.md").read_text()
    assert "## Another training seed" in md and "| b-train-seed1 | test | 1 | 20 |" in md
