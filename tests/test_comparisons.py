"""Paired comparisons and claim verdicts (h2g_bench.comparisons): hand-computed statistics, verdicts on
constructed rows, pairing rules and byte-for-byte determinism. No simulator needed."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from pack_counts import MINI_PACK_COUNTS, MINI_PACK_VIEWPOINTS

from h2g_bench import comparisons as C
from h2g_bench.comparisons import Arm, Claim, Comparison
from h2g_bench.formats import csv_text

SUITE = "t"


def _rows(method: str, success: list[bool], *, split: str = "test", seed: int = 0, ckpt: str = "ck",
          goa: float | list[float | None] = 10.0, ts: float = 0.9, topa: float = 5.0, start: int = 0,
          **fields: list[str]) -> list[dict]:
    """Result rows for episodes ep-<start>… with the given outcomes (file hash = episode id)."""
    goas = goa if isinstance(goa, list) else [goa] * len(success)
    rows = []
    for i, (s, g) in enumerate(zip(success, goas, strict=True)):
        ep = f"ep-{start + i:03d}"
        row = {"method": method, "suite": SUITE, "split": split, "seed": seed, "checkpoint_hash": ckpt,
               "episode_id": ep, "episode_sha256": f"sha-{ep}", "status": "ok", "success": s, "goa_deg": g,
               "ts": ts, "topa_deg": topa, "object_id": f"obj-{start + i:03d}"}
        row.update({k: v[i] for k, v in fields.items()})
        rows.append(row)
    return rows


def _claim(*baselines: str, a: str = "ref", name: str = "c", split: str = "test") -> Claim:
    return Claim(name, 2, "ref beats them", split, "superior", tuple(Comparison(Arm(a), Arm(b)) for b in baselines))


def _quantile(sorted_x: list[float], q: float) -> float:
    """numpy's default ('linear') quantile, written out."""
    pos = q * (len(sorted_x) - 1)
    lo = math.floor(pos)
    hi = min(lo + 1, len(sorted_x) - 1)
    return sorted_x[lo] + (pos - lo) * (sorted_x[hi] - sorted_x[lo])


# ----------------------------------------------------------------------------- statistics
def test_mcnemar_exact_hand_case():
    # b=8, c=2: p = 2 * (C(10,0) + C(10,1) + C(10,2)) / 2^10 = 2 * 56 / 1024
    assert C.mcnemar_exact(8, 2) == 0.109375
    assert C.mcnemar_exact(2, 8) == 0.109375
    assert C.mcnemar_exact(0, 6) == 2 / 64
    assert C.mcnemar_exact(0, 0) == 1.0
    assert C.mcnemar_exact(5, 5) == 1.0  # 2·CDF exceeds 1 at the centre: clipped
    with pytest.raises(ValueError):
        C.mcnemar_exact(-1, 2)


def test_mcnemar_agrees_with_scipy_binomtest():
    stats = pytest.importorskip("scipy.stats")
    for b, c in [(1, 7), (13, 4), (30, 45), (82, 7), (0, 1)]:
        assert C.mcnemar_exact(b, c) == pytest.approx(stats.binomtest(b, b + c, 0.5).pvalue, rel=1e-9)


def test_fisher_exact_hand_cases():
    # Lady tasting tea, [[3, 1], [1, 3]]: weights C(4,x)·C(4,4−x) = 1, 16, 36, 16, 1 of 70; observed 16
    assert C.fisher_exact(3, 1, 1, 3) == pytest.approx(34 / 70, rel=1e-15)
    # [[1, 9], [11, 3]] (R: fisher.test → p = 0.002759)
    assert C.fisher_exact(1, 9, 11, 3) == pytest.approx(0.0027594561852200836, rel=1e-12)
    assert C.fisher_exact(5, 5, 5, 5) == 1.0
    assert C.fisher_exact(0, 0, 0, 0) == 1.0


def test_fisher_exact_agrees_with_scipy():
    stats = pytest.importorskip("scipy.stats")
    for t in [(13, 11, 5, 7), (0, 12, 9, 3), (20, 0, 0, 20), (40, 146, 90, 96)]:
        expected = stats.fisher_exact([[t[0], t[1]], [t[2], t[3]]]).pvalue
        assert C.fisher_exact(*t) == pytest.approx(expected, rel=1e-6)


def test_holm_hand_case():
    # sorted 0.005·4 = 0.02, 0.01·3 = 0.03, 0.03·2 = 0.06, 0.04·1 = 0.04 → raised to 0.06 (monotone)
    out = C.holm([0.01, 0.04, 0.03, 0.005])
    np.testing.assert_allclose(out, [0.03, 0.06, 0.06, 0.02], rtol=1e-12)
    out = C.holm([0.5, float("nan"), 0.2])  # NaN is outside the family (m = 2)
    assert np.isnan(out[1])
    np.testing.assert_allclose(out[[0, 2]], [0.5, 0.4], rtol=1e-12)
    np.testing.assert_allclose(C.holm([0.6, 0.7]), [1.0, 1.0])  # clipped at 1


def test_paired_bootstrap_matches_brute_force_on_hand_case():
    # 20 episodes: 8 only A succeeds (b), 2 only B (c), 5 both, 5 neither → ΔSR = (8 − 2)/20 = 30 points
    a = np.array([1] * 8 + [0] * 2 + [1] * 5 + [0] * 5) * 100.0
    b = np.array([0] * 8 + [1] * 2 + [1] * 5 + [0] * 5) * 100.0
    est = C.paired_bootstrap_diff(a, b, n_boot=4000, seed=123)
    assert est.value == pytest.approx(30.0) and est.n == 20
    assert est.low < 30.0 < est.high
    rng = np.random.default_rng(123)
    idx = rng.integers(0, 20, size=(4000, 20))
    d = [float(x - y) for x, y in zip(a, b)]
    means = sorted(sum(d[j] for j in row) / 20 for row in idx.tolist())
    assert est.low == pytest.approx(_quantile(means, 0.025), abs=1e-9)
    assert est.high == pytest.approx(_quantile(means, 0.975), abs=1e-9)
    # the normal approximation: sd(d) = sqrt(5000 − 30²) → half-width 1.96 · 64.03 / sqrt(20) ≈ 28
    assert (est.high - est.low) / 2 == pytest.approx(1.96 * math.sqrt(4100 / 20), rel=0.2)


def test_paired_bootstrap_uses_the_pairing():
    """Two methods that differ on 2 of 100 episodes: the paired interval is narrow, an unpaired one is not."""
    a = np.array([1.0] * 50 + [0.0] * 50)
    b = a.copy()
    b[:2] = 0.0
    paired = C.paired_bootstrap_diff(a, b, n_boot=2000, seed=1)
    unpaired = C.unpaired_bootstrap_diff(a, b, n_boot=2000, seed=1)
    assert paired.value == pytest.approx(0.02) and unpaired.value == pytest.approx(0.02)
    assert paired.high - paired.low < 0.07
    assert unpaired.high - unpaired.low > 0.2


def test_unpaired_bootstrap_resamples_each_arm_within_itself():
    a = np.array([0.0, 1.0, 1.0, 1.0, 0.0, 1.0])
    b = np.array([0.0, 0.0, 1.0, 0.0])
    est = C.unpaired_bootstrap_diff(a, b, n_boot=500, seed=7)
    rng = np.random.default_rng(7)
    ia = rng.integers(0, len(a), size=(500, len(a)))
    ib = rng.integers(0, len(b), size=(500, len(b)))
    diffs = sorted(sum(a[j] for j in ra) / len(a) - sum(b[j] for j in rb) / len(b)
                   for ra, rb in zip(ia.tolist(), ib.tolist()))
    assert est.value == pytest.approx(4 / 6 - 1 / 4)
    assert est.low == pytest.approx(_quantile(diffs, 0.025), abs=1e-12)
    assert est.high == pytest.approx(_quantile(diffs, 0.975), abs=1e-12)
    assert est.n == 10


def test_stable_seed_is_sha256_not_hash():
    assert C.stable_seed("claim", "a", 3) == int.from_bytes(hashlib.sha256(b"claim|a|3").digest()[:8], "big")


# ----------------------------------------------------------------------------- verdicts on constructed rows
def _verdict_frame() -> pd.DataFrame:
    n = 30
    ref = [i < 20 for i in range(n)]  # 20 / 30
    worse = [i < 5 for i in range(n)]  # b = 15, c = 0
    better = [True] * n  # b = 0, c = 10
    similar = [(i < 20) != (i in (0, 1, 25, 26)) for i in range(n)]  # b = 2, c = 2
    return pd.DataFrame(_rows("ref", ref) + _rows("worse", worse, goa=20.0, ts=0.5, topa=30.0)
                        + _rows("better", better) + _rows("similar", similar))


def test_claim_reproduced_contradicted_inconclusive():
    comp = C.compare(_verdict_frame(), SUITE, claims=[_claim("worse", "better", "similar")], n_boot=2000)
    by = comp.set_index("method_b")
    assert (by.loc["worse", "b"], by.loc["worse", "c"]) == (15, 0)
    assert by.loc["worse", "p_value"] == 2 / 2**15
    assert by.loc["worse", "SR_diff"] == pytest.approx(50.0)
    assert by.loc["worse", "verdict"] == "reproduced"
    assert by.loc["better", "p_value"] == 2 / 2**10
    assert by.loc["better", "verdict"] == "contradicted"
    assert by.loc["similar", "p_value"] == 1.0
    assert by.loc["similar", "verdict"] == "inconclusive"
    # GOA and TOPA lower is better, TS higher: ref is better than `worse` on all three
    assert by.loc["worse", "GOA_diff"] == pytest.approx(-10.0)
    assert list(by.loc["worse", ["verdict_GOA", "verdict_TS", "verdict_TOPA"]]) == ["reproduced"] * 3
    assert by.loc["better", "verdict_GOA"] == "inconclusive"  # equal values: the interval is [0, 0]
    assert set(comp["claim_verdict"]) == {"contradicted"}  # "beats each" fails once one is contradicted
    assert (comp["n_paired"] == 30).all() and (comp["n_unpaired"] == 0).all() and comp["paired"].all()


def test_holm_column_is_over_the_family_and_can_change_the_verdict():
    comp = C.compare(_verdict_frame(), SUITE, claims=[_claim("worse", "better", "similar")], n_boot=200)
    np.testing.assert_allclose(comp["p_holm"], C.holm(comp["p_value"].to_numpy()))
    by = comp.set_index("method_b")
    assert by.loc["better", "p_holm"] == pytest.approx(2 * 2 / 2**10)
    # a raw p under α (b=10, c=2: p = 0.0386) that does not survive Holm: second smallest of three, ×2
    df = _verdict_frame()
    edge = [i < 10 or i in (25, 26) for i in range(30)]  # ref (i < 20) only: 10..19; edge only: 25, 26
    df = pd.concat([df, pd.DataFrame(_rows("edge", edge))])
    comp = C.compare(df, SUITE, claims=[_claim("worse", "edge", "similar")], n_boot=200).set_index("method_b")
    assert (comp.loc["edge", "b"], comp.loc["edge", "c"]) == (10, 2)
    assert comp.loc["edge", "verdict"] == "reproduced"
    assert comp.loc["edge", "p_holm"] == pytest.approx(2 * C.mcnemar_exact(10, 2))
    assert comp.loc["edge", "verdict_holm"] == "inconclusive"


def test_rows_of_different_episode_files_are_not_paired():
    a = _rows("ref", [True] * 30)
    b = _rows("worse", [False] * 30)
    for row in b[:6]:  # regenerated episodes: B scored other files
        row["episode_sha256"] = "other"
    b = b[:-2] + _rows("worse", [False] * 2, start=100)  # and two episodes A never saw
    comp = C.compare(pd.DataFrame(a + b), SUITE, claims=[_claim("worse")], n_boot=200).iloc[0]
    assert comp["n_a"] == 30 and comp["n_b"] == 30
    assert comp["n_paired"] == 22
    assert comp["n_unpaired"] == 16  # 8 of A + 8 of B
    assert comp["b"] == 22 and comp["c"] == 0
    assert "16 rows without a partner" in comp["note"]


def test_only_rows_of_the_requested_seed_are_compared():
    df = pd.DataFrame(_rows("ref", [True] * 12) + _rows("worse", [False] * 12)
                      + _rows("ref", [False] * 12, seed=1) + _rows("worse", [True] * 12, seed=1))
    claims = [_claim("worse")]
    assert C.compare(df, SUITE, claims=claims, n_boot=100).iloc[0]["verdict"] == "reproduced"
    assert C.compare(df, SUITE, seed=1, claims=claims, n_boot=100).iloc[0]["verdict"] == "contradicted"


def test_the_checkpoint_with_most_rows_is_used_and_noted():
    df = pd.DataFrame(_rows("ref", [True] * 20, ckpt="bbb") + _rows("ref", [False] * 12, ckpt="aaa", start=20)
                      + _rows("worse", [False] * 32))
    row = C.compare(df, SUITE, claims=[_claim("worse")], n_boot=100).iloc[0]
    assert row["n_a"] == 20 and row["SR_a"] == 100.0
    assert "used bbb (20 rows), ignored aaa (12)" in row["note"]
    # a tie goes to the smallest hash
    df = pd.DataFrame(_rows("ref", [True] * 12, ckpt="bbb") + _rows("ref", [False] * 12, ckpt="aaa", start=12)
                      + _rows("worse", [False] * 24))
    row = C.compare(df, SUITE, claims=[_claim("worse")], n_boot=100).iloc[0]
    assert row["SR_a"] == 0.0 and "used aaa" in row["note"]


def test_missing_values_follow_the_aggregation_rules():
    goa: list[float | None] = [None] * 4 + [10.0] * 16
    a = _rows("ref", [None] * 5 + [True] * 15, goa=goa)  # None success is a failure
    b = _rows("worse", [False] * 20, goa=20.0)
    for row in b:
        row["ts"] = None  # TS None counts as 0
    row = C.compare(pd.DataFrame(a + b), SUITE, claims=[_claim("worse")], n_boot=200).iloc[0]
    assert row["SR_a"] == 75.0 and (row["b"], row["c"]) == (15, 0)
    assert row["GOA_n"] == 16 and row["GOA_diff"] == pytest.approx(-10.0)
    assert row["TS_diff"] == pytest.approx(0.9)
    assert row["TOPA_n"] == 20


def test_missing_method_and_too_few_episodes_are_not_run():
    df = pd.DataFrame(_rows("ref", [True] * 30) + _rows("worse", [False] * 9))
    comp = C.compare(df, SUITE, claims=[_claim("worse", "absent")], n_boot=100).set_index("method_b")
    assert comp.loc["worse", "n_paired"] == 9
    assert comp.loc["worse", "verdict"] == "not run"  # b = 9, c = 0 would otherwise be significant
    assert comp.loc["worse", "p_value"] == C.mcnemar_exact(9, 0)  # statistics still shown
    assert comp.loc["absent", "verdict"] == "not run" and "absent: no rows" in comp.loc["absent", "note"]
    assert np.isnan(comp["p_holm"]).all()  # nothing that was not run enters the Holm family
    assert set(comp["claim_verdict"]) == {"not run"}


def test_empty_frame_gives_not_run_for_every_claim_and_renders():
    comp = C.compare(pd.DataFrame(), "mini", n_boot=50)
    assert len(comp) == sum(len(c.comparisons) for c in C.CLAIMS)
    assert list(comp.columns) == C.COMPARISON_COLUMNS
    assert set(comp["verdict"]) == {"not run"} and set(comp["claim_verdict"]) == {"not run"}
    md, tex = C.render_claims(comp, "mini")
    assert md.startswith("## Claims of the paper, tested on the same episodes\n")
    assert "\\toprule" in tex and "\\bottomrule" in tex
    md, _ = C.render_claims(C.compare(pd.DataFrame(), "mini", claims=[]), "mini")
    assert md.startswith("## Claims of the paper")


# ----------------------------------------------------------------------------- unpaired and equivalence claims
def test_unpaired_claim_uses_fisher_and_group_fields():
    adults = ["adult_male", "adult_female"] * 10
    df = pd.DataFrame(_rows("m", [i < 18 for i in range(20)], split="hand-scale", demonstrator=adults)
                      + _rows("m", [i < 3 for i in range(12)], split="hand-scale", start=20,
                              demonstrator=["child"] * 12))
    claim = Claim("kids", 7, "adults beat children", "hand-scale", "superior",
                  (Comparison(Arm("m", "demonstrator", ("adult_male", "adult_female")),
                              Arm("m", "demonstrator", ("child",))),), paired=False)
    row = C.compare(df, SUITE, claims=[claim], n_boot=2000).iloc[0]
    assert not row["paired"] and row["test"] == "fisher"
    assert (row["n_a"], row["n_b"], row["n_paired"]) == (20, 12, 0)
    assert row["group_a"] == "demonstrator=adult_male/adult_female"
    assert row["SR_diff"] == pytest.approx(90.0 - 25.0)
    assert row["p_value"] == C.fisher_exact(18, 2, 3, 9)
    assert np.isnan(row["b"]) and row["verdict"] == "reproduced"
    assert "0 objects in both arms" in row["note"]


def _viewpoint_frame(rates: dict[str, float], n: int) -> pd.DataFrame:
    rows, start = [], 0
    for vp, rate in rates.items():
        k = round(rate * n)
        rows += _rows("m", [i < k for i in range(n)], split="viewpoint", start=start, viewpoint=[vp] * n)
        start += n
    return pd.DataFrame(rows)


def _equivalence_claim(values: tuple[str, ...]) -> Claim:
    from itertools import combinations

    return Claim("vp", 8, "viewpoint does not matter", "viewpoint", "equivalent",
                 tuple(Comparison(Arm("m", "viewpoint", (v,)), Arm("m", "viewpoint", (w,)))
                       for v, w in combinations(values, 2)), paired=False)


def test_equivalence_reproduced_contradicted_inconclusive():
    claim = _equivalence_claim(("p", "q", "r"))
    # 400 episodes each at 50 %: every interval is about ±7 points, inside the ±15-point margin
    comp = C.compare(_viewpoint_frame({"p": 0.5, "q": 0.5, "r": 0.5}, 400), SUITE, claims=[claim], n_boot=2000)
    assert set(comp["verdict"]) == {"reproduced"} and set(comp["claim_verdict"]) == {"reproduced"}
    assert (comp["SR_diff_high"] < C.EQUIVALENCE_MARGINS["SR"]).all()
    # one viewpoint far worse: its pairs differ significantly → the claim is contradicted
    comp = C.compare(_viewpoint_frame({"p": 0.5, "q": 0.5, "r": 0.9}, 400), SUITE, claims=[claim], n_boot=2000)
    assert list(comp["verdict"]) == ["reproduced", "contradicted", "contradicted"]
    assert set(comp["claim_verdict"]) == {"contradicted"}
    # 20 episodes each, equal rates: no difference, but far too few to show there is none
    comp = C.compare(_viewpoint_frame({"p": 0.5, "q": 0.5, "r": 0.5}, 20), SUITE, claims=[claim], n_boot=2000)
    assert set(comp["verdict"]) == {"inconclusive"} and (comp["SR_diff_high"] > 15).all()


def test_verdict_rule_functions():
    assert C.sr_verdict("superior", 5.0, 0.01, 1.0, 9.0, True) == "reproduced"
    assert C.sr_verdict("superior", -5.0, 0.01, -9.0, -1.0, True) == "contradicted"
    assert C.sr_verdict("superior", 5.0, 0.05, 1.0, 9.0, True) == "inconclusive"  # p < α is strict
    assert C.sr_verdict("superior", 5.0, 0.01, 1.0, 9.0, False) == "not run"
    assert C.sr_verdict("equivalent", 1.0, 0.5, -14.9, 14.9, True) == "reproduced"
    assert C.sr_verdict("equivalent", 1.0, 0.5, -15.1, 14.9, True) == "inconclusive"
    assert C.sr_verdict("equivalent", 20.0, 0.01, 5.0, 30.0, True) == "contradicted"
    est = C.Estimate(-3.0, -5.0, -1.0, 50)
    assert C.metric_verdict("superior", est, True, True, 1.0) == "reproduced"  # lower is better
    assert C.metric_verdict("superior", est, False, True, 1.0) == "contradicted"
    assert C.metric_verdict("equivalent", est, True, True, 10.0) == "contradicted"
    assert C.metric_verdict("equivalent", C.Estimate(0.0, -2.0, 2.0, 50), True, True, 3.0) == "reproduced"
    assert C.combine_verdicts(["reproduced", "inconclusive"]) == "inconclusive"
    assert C.combine_verdicts(["reproduced", "reproduced"]) == "reproduced"
    assert C.combine_verdicts(["not run", "not run"]) == "not run"


# ----------------------------------------------------------------------------- determinism and output
def test_output_is_byte_identical_and_independent_of_row_order():
    vp = _viewpoint_frame({"p": 0.4, "q": 0.6}, 25).assign(method="ref")
    df = pd.concat([_verdict_frame(), vp.assign(episode_id=vp["episode_id"] + "v")], ignore_index=True)
    unpaired = Claim("vp", 8, "p and q alike", "viewpoint", "equivalent",
                     (Comparison(Arm("ref", "viewpoint", ("p",)), Arm("ref", "viewpoint", ("q",))),), paired=False)
    claims = [_claim("worse", "better", "similar"), unpaired]
    first = C.compare(df, SUITE, claims=claims, n_boot=500)
    again = C.compare(df, SUITE, claims=claims, n_boot=500)
    shuffled = C.compare(df.sample(frac=1.0, random_state=3), SUITE, claims=claims, n_boot=500)
    text = csv_text(first)
    assert text == csv_text(again) == csv_text(shuffled)
    assert text.splitlines()[0] == ",".join(C.COMPARISON_COLUMNS)
    md = C.render_claims(first, SUITE)
    assert md == C.render_claims(again, SUITE) == C.render_claims(shuffled, SUITE)
    # the interval seeds come from the claim: another claim name gives other (still valid) draws
    renamed = C.compare(df, SUITE, claims=[_claim("worse", "better", "similar", name="other")], n_boot=500)
    bounds = [c for c in C.COMPARISON_COLUMNS if c.endswith(("_low", "_high"))]
    assert not renamed[bounds].equals(first[bounds].iloc[:3])


def test_render_escapes_latex_and_shows_every_row():
    frame = _verdict_frame().replace({"method": {"worse": "worse_x"}})
    comp = C.compare(frame, SUITE, claims=[_claim("worse_x", "better", "similar")], n_boot=200)
    md, tex = C.render_claims(comp, SUITE)
    assert "worse\\_x" in tex and "worse_x" not in tex.replace("worse\\_x", "")  # LaTeX-escaped
    assert "reproduced" in tex and "contradicted" in tex
    table_rows = [line for line in md.splitlines() if line.startswith("| ") and "paired" in line]
    assert len(table_rows) == 3
    assert "| ref beats them | **contradicted** | 1 reproduced, 1 contradicted, 1 inconclusive |" in md


def test_committed_rows_pair_every_test_episode():
    runs = Path(__file__).resolve().parent.parent / "leaderboard" / "runs"
    from committed_runs import pending

    from h2g_bench.leaderboard import load_rows
    from h2g_bench.synth.suites import GENERATOR_REVISION

    comp = C.compare(load_rows(runs), "mini", n_boot=100)
    missing = comp.apply(lambda r: pending(r["method_a"], r["split"]) or pending(r["method_b"], r["split"]), axis=1)
    assert (comp.loc[missing, "verdict"] == "not run").all()
    comp = comp[~missing]
    test = comp[comp["split"] == "test"]
    assert len(test) == 13 - int(missing.sum()) and (test["n_unpaired"] == 0).all()
    assert (test["n_paired"] == MINI_PACK_COUNTS[GENERATOR_REVISION]["test"]).all()  # the default suite's
    assert "not run" not in set(comp["verdict"])
    vp = comp.loc[comp["split"] == "viewpoint", ["n_a", "n_b"]]
    assert vp.isin(MINI_PACK_VIEWPOINTS[GENERATOR_REVISION]).all().all()  # the cases of each viewpoint
