"""Paired comparisons on the same evaluation episodes, and a verdict for each claim of the paper.

Every method runs on the same episodes, so "A beats B" is a question about the episodes on which
the two *disagree*, not about whether two marginal 95% intervals overlap (overlap is a weak,
conservative reading that ignores the pairing). This module tests each claim of the CosmoH2G paper
(Tables 2–8) directly.

Pairing. Rows of A and B are paired by ``(suite, split, episode_id)``, and only when both rows
scored the same file (equal, non-empty ``episode_sha256``) under the same evaluation seed
(``seed`` argument, default 0): a regenerated episode is a different case. Rows without a partner
are counted (``n_unpaired``, both sides together) and left out. A method with rows of several
``checkpoint_hash`` values on that suite/split/seed is represented by the checkpoint with most rows
(ties: the smallest hash) — mixing weights would compare nobody — and the ``note`` column says so.

Values. ``success`` None counts as a failure, ``ts`` None as 0 (the leaderboard's rules: SR, TS
and TOPA average over all trials). GOA exists only where a plan was produced, so rows (pairs) with
a missing GOA are dropped for GOA only and ``GOA_n`` says how many were used; TOPA likewise
(``TOPA_n``), which in practice drops nothing. Rates and their differences are in percentage
points, like the leaderboard's ``SR_pct``.

Statistics (all exact or seeded, so the same rows give byte-identical output):

- paired SR test: exact two-sided McNemar on the discordant counts ``b`` (A succeeded, B failed)
  and ``c``: ``p = min(1, 2·BinomCDF(min(b, c); b + c, ½))``, ``p = 1`` when ``b + c = 0``;
- unpaired SR test (claims comparing *different* episodes, ``paired=False``): Fisher's exact test,
  two-sided (sum of the hypergeometric probabilities not above the observed table's), computed
  with integers so there is no floating tolerance;
- intervals: percentile 95% bootstrap of the difference of means A − B with :data:`N_BOOT`
  resamples — over paired episodes (one index draw resamples both methods) or, unpaired, resampling
  each arm within itself (stratified by arm, each keeping its size). Each interval has its own
  seed, derived with SHA-256 from the claim, the two arms and the metric (never ``hash()``, which
  is salted per process);
- ``p_holm``: Holm–Bonferroni adjustment over the family of all SR tests in one :func:`compare`
  output that were run (the rows whose verdict is not ``not run``).

Verdicts, at two-sided α = :data:`ALPHA`:

- "A beats B" (``kind="superior"``), primary metric SR (the paper's headline): ``reproduced`` if
  SR_A − SR_B > 0 and p < α (McNemar, or Fisher when unpaired); ``contradicted`` if the difference
  is < 0 and p < α; ``inconclusive`` otherwise. ``verdict_holm`` applies the same rule to
  ``p_holm``. Per-metric verdicts (``verdict_GOA``, ``verdict_TS``, ``verdict_TOPA``) come from
  whether the bootstrap interval of A − B excludes 0 on the better side (GOA and TOPA: lower is
  better; TS: higher is better) — ``reproduced`` — or on the worse side — ``contradicted``.
- "A and B do not differ" (``kind="equivalent"``; Table 8's viewpoints): ``contradicted`` if the
  difference is significant (SR: p < α; other metrics: the interval excludes 0); ``reproduced`` if
  the whole 95% interval lies within ±margin (:data:`EQUIVALENCE_MARGINS`; a 95% rather than the
  TOST's 90% interval, so this is conservative); ``inconclusive`` otherwise. Showing that nothing
  differs needs many more episodes than showing that something does: with 20 episodes per
  viewpoint the SR interval is about ±30 points wide, so ``reproduced`` is out of reach there.
- ``not run``: a method has no rows, or fewer than :data:`MIN_EPISODES` paired episodes (unpaired:
  rows in either arm) remain; the statistics are still shown when there are any.
- ``claim_verdict`` combines the rows of one claim ("beats *each* baseline", "*every* viewpoint
  pair"): ``contradicted`` if any row is, ``reproduced`` if all rows are, ``not run`` if all rows
  are, ``inconclusive`` otherwise. Requiring every row is an intersection-union test, so the
  ``reproduced`` side needs no multiplicity correction; the ``contradicted`` side uses the
  unadjusted p like the rows do (see ``verdict_holm`` for the corrected reading).

Columns of :func:`compare` (one row per comparison, in the claims' order): ``n_a``/``n_b`` are the
rows each arm has (after the checkpoint and group selection), ``n_paired`` the episodes both share
(0 for unpaired rows), ``SR_a``/``SR_b`` and every ``*_diff`` are computed on what was compared (the
paired episodes, or each arm's rows), ``b``/``c`` exist for paired rows only, ``test`` names the SR
test (``mcnemar``/``fisher``), ``margin_SR`` is set for equivalence rows.

Unpaired claims treat episodes as independent, although episodes by one demonstrator share that
person's hand (Table 7's children are two people); the intervals are therefore, if anything, too
narrow there. The ``note`` of an unpaired row counts the objects that appear in both arms, because
stratifying by object would only be possible if that were large (on ``mini`` it is 0 for the
demonstrator groups: every object is demonstrated by one group only).
"""

from __future__ import annotations

import hashlib
import io
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import combinations
from typing import Any, Literal

import numpy as np
import pandas as pd

from h2g_bench.data.schema import VIEWPOINTS
from h2g_bench.formats import md_table, tex
from h2g_bench.metrics import Estimate

ALPHA = 0.05
LEVEL = 0.95
N_BOOT = 10_000
# Fewer paired episodes than this and a verdict would rest on a handful of cases: "not run".
MIN_EPISODES = 10
# Equivalence margins for "viewpoints do not matter" (A − B, in the metric's unit; SR in points).
# Each is the largest spread between two viewpoints in the paper's own Table 8 (SR 90 vs 75 %, GOA
# 9.58 vs 6.21°, TS 0.9681 vs 0.9032, TOPA 19.17 vs 10.49°, rounded up): the paper reads those
# differences as "viewpoint does not matter", so a smaller margin would hold us to a stricter claim
# than the paper's, and a larger one would call differences the paper would notice negligible.
EQUIVALENCE_MARGINS: dict[str, float] = {"SR": 15.0, "GOA": 3.4, "TS": 0.065, "TOPA": 8.7}
# Resampled indices are drawn in blocks of at most this many elements (memory stays ~32 MB).
_BLOCK_ELEMENTS = 1 << 22
_PAIR_KEYS = ["suite", "split", "episode_id"]
_REQUIRED = ("method", "suite", "split", "seed", "episode_id", "success")

Kind = Literal["superior", "equivalent"]
REPRODUCED, CONTRADICTED, INCONCLUSIVE, NOT_RUN = "reproduced", "contradicted", "inconclusive", "not run"


# ----------------------------------------------------------------------------- claims (data)
@dataclass(frozen=True)
class Arm:
    """One side of a comparison: a method's rows, optionally only those whose ``field`` is in ``values``."""

    method: str
    field: str | None = None
    values: tuple[str, ...] = ()

    @property
    def group(self) -> str:
        """The subset as text (empty for all rows), e.g. ``demonstrator=adult_male/adult_female``
        (no ``|``, which would split a Markdown table cell)."""
        return "" if self.field is None else f"{self.field}={'/'.join(self.values)}"

    @property
    def label(self) -> str:
        return self.method if self.field is None else f"{self.method} [{self.group}]"


@dataclass(frozen=True)
class Comparison:
    """A against B; for ``superior`` claims A is the side the paper says is better."""

    a: Arm
    b: Arm


@dataclass(frozen=True)
class Claim:
    """A statement of the paper and the comparisons that test it."""

    name: str  # stable identifier; also seeds the bootstrap, so renaming a claim changes its intervals
    table: int
    statement: str
    split: str
    kind: Kind
    comparisons: tuple[Comparison, ...]
    paired: bool = True  # False: the arms are different episodes (Fisher + unpaired bootstrap)


def _beats(a: str, *baselines: str) -> tuple[Comparison, ...]:
    return tuple(Comparison(Arm(a), Arm(b)) for b in baselines)


CLAIMS: tuple[Claim, ...] = (
    Claim("cosmoh2g-beats-baselines", 2, "CosmoH2G beats each baseline", "test", "superior",
          _beats("cosmoh2g", "mimicfunc", "3dflowaction", "im2flow2act", "track2act")),
    Claim("two-stage-beats-single-stage", 3, "Two-stage (CosmoH2G) beats single-stage", "test", "superior",
          _beats("cosmoh2g", "dit", "diffusion-policy", "act")),
    Claim("contact-map-and-ending-action-help", 4, "The contact map and the ending action help", "test", "superior",
          _beats("cosmoh2g", "cosmoh2g-no-contact-map", "cosmoh2g-no-end-action")),
    Claim("keypoints-beat-matrix-and-quaternion", 5, "Keypoints beat matrix and quaternion", "test", "superior",
          _beats("cosmoh2g", "cosmoh2g-matrix", "cosmoh2g-quat")),
    Claim("generated-orientation-beats-direct-and-computed", 6,
          "Generated orientation + optimised position beats Direct and Computed", "test", "superior",
          _beats("cosmoh2g", "direct", "computed")),
    Claim("children-hands-degrade", 7, "Children's hands degrade CosmoH2G (adults beat children)", "hand-scale",
          "superior", (Comparison(Arm("cosmoh2g", "demonstrator", ("adult_male", "adult_female")),
                                  Arm("cosmoh2g", "demonstrator", ("child",))),), paired=False),
    Claim("viewpoints-do-not-matter", 8, "The viewpoint does not matter", "viewpoint", "equivalent",
          tuple(Comparison(Arm("cosmoh2g", "viewpoint", (v,)), Arm("cosmoh2g", "viewpoint", (w,)))
                for v, w in combinations(VIEWPOINTS, 2)), paired=False),
)


@dataclass(frozen=True)
class Metric:
    key: str  # column stem of the output (SR_diff, GOA_diff, …)
    column: str  # result-row field
    lower_is_better: bool
    scale: float = 1.0  # SR: success × 100 → points


METRICS: tuple[Metric, ...] = (Metric("SR", "success", False, 100.0), Metric("GOA", "goa_deg", True),
                               Metric("TS", "ts", False), Metric("TOPA", "topa_deg", True))

COMPARISON_COLUMNS = [
    "claim", "table", "statement", "kind", "suite", "split", "seed", "method_a", "group_a", "method_b", "group_b",
    "paired", "n_a", "n_b", "n_paired", "n_unpaired", "SR_a", "SR_b", "SR_diff", "SR_diff_low", "SR_diff_high",
    "b", "c", "test", "p_value", "p_holm",
    "GOA_diff", "GOA_diff_low", "GOA_diff_high", "GOA_n", "TS_diff", "TS_diff_low", "TS_diff_high",
    "TOPA_diff", "TOPA_diff_low", "TOPA_diff_high", "TOPA_n", "margin_SR",
    "verdict", "verdict_holm", "verdict_GOA", "verdict_TS", "verdict_TOPA", "claim_verdict", "note",
]


# ----------------------------------------------------------------------------- statistics
def mcnemar_exact(b: int, c: int) -> float:
    """Exact two-sided McNemar p-value from the discordant counts (a binomial test of b vs b + c at ½)."""
    if b < 0 or c < 0:
        raise ValueError(f"discordant counts must be non-negative, got b={b}, c={c}")
    n = b + c
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(b, c) + 1))
    return min(1.0, 2 * tail / 2**n)  # int / int is correctly rounded, even for large n


def fisher_exact(a: int, b: int, c: int, d: int) -> float:
    """Two-sided Fisher exact p-value of the 2×2 table [[a, b], [c, d]] (rows: arms; columns: success, failure).

    The p-value sums the probabilities of every table with the observed margins that is no more
    likely than the observed one; the comparison is made on exact integer weights, so tables of
    equal probability are never split by rounding."""
    if min(a, b, c, d) < 0:
        raise ValueError(f"counts must be non-negative, got {(a, b, c, d)}")
    row1, col1 = a + b, a + c
    total = a + b + c + d
    if total == 0:
        return 1.0

    def weight(x: int) -> int:
        return math.comb(col1, x) * math.comb(total - col1, row1 - x)

    observed = weight(a)
    lo, hi = max(0, row1 + col1 - total), min(row1, col1)
    tail = sum(w for w in (weight(x) for x in range(lo, hi + 1)) if w <= observed)
    return min(1.0, tail / math.comb(total, row1))


def holm(p: Sequence[float]) -> np.ndarray:
    """Holm–Bonferroni adjusted p-values (same order as ``p``); NaN entries are not in the family."""
    p = np.asarray(p, dtype=float)
    out = np.full(p.shape, np.nan)
    idx = np.flatnonzero(np.isfinite(p))
    m = len(idx)
    if m == 0:
        return out
    order = idx[np.argsort(p[idx], kind="stable")]
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        out[i] = running
    return out


def stable_seed(*parts: object) -> int:
    """A seed from text, identical in every process and Python version (unlike the salted ``hash()``)."""
    digest = hashlib.sha256("|".join(str(p) for p in parts).encode()).digest()
    return int.from_bytes(digest[:8], "big")


def _resampled_means(x: np.ndarray, n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """Means of ``n_boot`` resamples (with replacement, each of len(x)) of ``x``; drawn in blocks."""
    n = len(x)
    rows = max(1, _BLOCK_ELEMENTS // n)
    out = np.empty(n_boot)
    for start in range(0, n_boot, rows):
        k = min(rows, n_boot - start)
        out[start:start + k] = x[rng.integers(0, n, size=(k, n))].mean(axis=1)
    return out


def _percentile(value: float, draws: np.ndarray, n: int, level: float) -> Estimate:
    a = (1 - level) / 2
    return Estimate(value, float(np.quantile(draws, a)), float(np.quantile(draws, 1 - a)), n)


def paired_bootstrap_diff(a: np.ndarray, b: np.ndarray, n_boot: int = N_BOOT, seed: int = 0,
                          level: float = LEVEL) -> Estimate:
    """Percentile interval of mean(a − b) over paired observations: one index draw resamples both,
    so what the two have in common (an episode's difficulty) cancels."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"paired samples need equal shapes, got {a.shape} and {b.shape}")
    d = a - b
    if len(d) == 0:
        return Estimate(float("nan"), float("nan"), float("nan"), 0)
    value = float(d.mean())
    if len(d) == 1:
        return Estimate(value, value, value, 1)
    return _percentile(value, _resampled_means(d, n_boot, np.random.default_rng(seed)), len(d), level)


def unpaired_bootstrap_diff(a: np.ndarray, b: np.ndarray, n_boot: int = N_BOOT, seed: int = 0,
                            level: float = LEVEL) -> Estimate:
    """Percentile interval of mean(a) − mean(b) for independent samples, each resampled within itself
    (stratified by arm: both keep their sizes). ``n`` of the result is len(a) + len(b)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n = len(a) + len(b)
    if len(a) == 0 or len(b) == 0:
        return Estimate(float("nan"), float("nan"), float("nan"), n)
    rng = np.random.default_rng(seed)
    draws = _resampled_means(a, n_boot, rng) - _resampled_means(b, n_boot, rng)
    return _percentile(float(a.mean() - b.mean()), draws, n, level)


# ----------------------------------------------------------------------------- verdict rules
def sr_verdict(kind: Kind, diff: float, p: float, low: float, high: float, enough: bool,
               margin: float = EQUIVALENCE_MARGINS["SR"], alpha: float = ALPHA) -> str:
    """The SR verdict of one row (rules in the module docstring)."""
    if not enough or not np.isfinite(p):
        return NOT_RUN
    if kind == "superior":
        if p < alpha and diff != 0:
            return REPRODUCED if diff > 0 else CONTRADICTED
        return INCONCLUSIVE
    if p < alpha:
        return CONTRADICTED
    return REPRODUCED if -margin <= low and high <= margin else INCONCLUSIVE


def metric_verdict(kind: Kind, est: Estimate, lower_is_better: bool, enough: bool, margin: float) -> str:
    """A secondary metric's verdict from its bootstrap interval of A − B."""
    if not enough or not (np.isfinite(est.low) and np.isfinite(est.high)):
        return NOT_RUN
    if kind == "superior":
        better_low, better_high = (-est.high, -est.low) if lower_is_better else (est.low, est.high)
        if better_low > 0:
            return REPRODUCED
        return CONTRADICTED if better_high < 0 else INCONCLUSIVE
    if est.low > 0 or est.high < 0:
        return CONTRADICTED
    return REPRODUCED if -margin <= est.low and est.high <= margin else INCONCLUSIVE


def combine_verdicts(verdicts: Sequence[str]) -> str:
    """One verdict for a claim made of several comparisons ("beats each", "every pair")."""
    v = list(verdicts)
    if not v or all(x == NOT_RUN for x in v):
        return NOT_RUN
    if CONTRADICTED in v:
        return CONTRADICTED
    return REPRODUCED if all(x == REPRODUCED for x in v) else INCONCLUSIVE


# ----------------------------------------------------------------------------- row selection
def _values(rows: pd.DataFrame, metric: Metric) -> np.ndarray:
    """A metric's per-row values under the aggregation rules (success None → fail, TS None → 0)."""
    if metric.key == "SR":
        return rows["success"].fillna(False).astype(bool).to_numpy(float) * metric.scale
    if metric.column not in rows:
        return np.full(len(rows), np.nan)
    x = pd.to_numeric(rows[metric.column], errors="coerce")
    if metric.key == "TS":
        x = x.fillna(0.0)
    return x.to_numpy(float) * metric.scale


def select_arm(df: pd.DataFrame, arm: Arm, suite: str, split: str, seed: int) -> tuple[pd.DataFrame, list[str]]:
    """The rows of one arm, one per episode, sorted by episode id (so the input's order never matters),
    from a single checkpoint, and notes on what was chosen or dropped."""
    if df.empty or any(c not in df for c in _REQUIRED):
        return pd.DataFrame(columns=list(_REQUIRED)), [f"{arm.method}: no rows"]
    m = df[(df["method"] == arm.method) & (df["suite"] == suite) & (df["split"] == split)
           & (pd.to_numeric(df["seed"], errors="coerce") == seed)]
    notes: list[str] = []
    if m.empty:
        return m, [f"{arm.method}: no rows on {suite}/{split} seed {seed}"]
    ckpt = m["checkpoint_hash"].fillna("").astype(str) if "checkpoint_hash" in m else pd.Series("", index=m.index)
    counts = ckpt.value_counts()
    if len(counts) > 1:
        chosen, n_chosen = min(counts.items(), key=lambda kv: (-kv[1], kv[0]))
        others = ", ".join(f"{h or '(none)'} ({n})" for h, n in sorted(counts.items()) if h != chosen)
        notes.append(f"{arm.method}: {len(counts)} checkpoints; used {chosen or '(none)'} ({n_chosen} rows), "
                     f"ignored {others}")
        m = m[ckpt == chosen]
    if arm.field is not None:
        if arm.field not in m:
            return m.iloc[0:0], [*notes, f"{arm.method}: rows have no field {arm.field}"]
        m = m[m[arm.field].isin(arm.values)]
    m = m.sort_values("episode_id", kind="stable")
    dup = int(m["episode_id"].duplicated().sum())
    if dup:
        notes.append(f"{arm.method}: {dup} repeated episode rows dropped (first kept)")
        m = m.drop_duplicates("episode_id", keep="first")
    return m.reset_index(drop=True), notes


def pair_rows(a: pd.DataFrame, b: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame, int]:
    """Rows of A and B aligned episode by episode, only where both scored the same file
    (equal, present ``episode_sha256``), and how many rows of either side had no such partner."""
    if a.empty or b.empty or "episode_sha256" not in a or "episode_sha256" not in b:
        return a.iloc[0:0], b.iloc[0:0], len(a) + len(b)
    left = a.reset_index(drop=True).assign(_ia=lambda x: np.arange(len(x)))
    right = b.reset_index(drop=True).assign(_ib=lambda x: np.arange(len(x)))
    m = left[[*_PAIR_KEYS, "episode_sha256", "_ia"]].merge(
        right[[*_PAIR_KEYS, "episode_sha256", "_ib"]], on=_PAIR_KEYS, suffixes=("_a", "_b"))
    ok = m["episode_sha256_a"].notna() & (m["episode_sha256_a"] == m["episode_sha256_b"])
    m = m[ok].sort_values(_PAIR_KEYS, kind="stable")
    n = len(m)
    return left.iloc[m["_ia"].to_numpy()], right.iloc[m["_ib"].to_numpy()], len(a) + len(b) - 2 * n


# ----------------------------------------------------------------------------- one comparison
def _metric_stats(metric: Metric, xa: np.ndarray, xb: np.ndarray, paired: bool, n_boot: int,
                  seed: int) -> Estimate:
    """The A − B estimate of one metric; missing values dropped (pairwise when paired)."""
    if paired:
        keep = np.isfinite(xa) & np.isfinite(xb)
        return paired_bootstrap_diff(xa[keep], xb[keep], n_boot=n_boot, seed=seed)
    return unpaired_bootstrap_diff(xa[np.isfinite(xa)], xb[np.isfinite(xb)], n_boot=n_boot, seed=seed)


def _sr_test(sa: np.ndarray, sb: np.ndarray, paired: bool) -> tuple[float, float, float, str]:
    """(b, c, p, test name) for the SR difference; b and c only exist for paired rows."""
    if len(sa) == 0 or len(sb) == 0:
        return float("nan"), float("nan"), float("nan"), ""
    ya, yb = sa > 0, sb > 0
    if paired:
        b, c = int((ya & ~yb).sum()), int((~ya & yb).sum())
        return float(b), float(c), mcnemar_exact(b, c), "mcnemar"
    ka, kb = int(ya.sum()), int(yb.sum())
    return float("nan"), float("nan"), fisher_exact(ka, len(ya) - ka, kb, len(yb) - kb), "fisher"


def _shared_objects(a: pd.DataFrame, b: pd.DataFrame) -> int:
    if "object_id" not in a or "object_id" not in b:
        return 0
    return len(set(a["object_id"].dropna()) & set(b["object_id"].dropna()))


def compare_one(df: pd.DataFrame, claim: Claim, comp: Comparison, suite: str, seed: int = 0,
                n_boot: int = N_BOOT) -> dict[str, Any]:
    """One output row: the comparison's counts, SR test, four A − B intervals and verdicts
    (``p_holm``, ``verdict_holm`` and ``claim_verdict`` need the whole family: :func:`compare`)."""
    rows_a, notes_a = select_arm(df, comp.a, suite, claim.split, seed)
    rows_b, notes_b = select_arm(df, comp.b, suite, claim.split, seed)
    notes = notes_a + [n for n in notes_b if n not in notes_a]
    if claim.paired:
        use_a, use_b, n_unpaired = pair_rows(rows_a, rows_b)
        n_used = len(use_a)
        enough = n_used >= MIN_EPISODES
        if n_unpaired and not rows_a.empty and not rows_b.empty:
            notes.append(f"{n_unpaired} rows without a partner (other episode, file or seed)")
    else:
        use_a, use_b, n_unpaired = rows_a, rows_b, 0
        n_used = 0
        enough = min(len(rows_a), len(rows_b)) >= MIN_EPISODES
        if not rows_a.empty and not rows_b.empty:
            notes.append(f"unpaired; {_shared_objects(rows_a, rows_b)} objects in both arms")
    if not enough and not rows_a.empty and not rows_b.empty:
        notes.append(f"fewer than {MIN_EPISODES} episodes to compare")
    row: dict[str, Any] = {
        "claim": claim.name, "table": claim.table, "statement": claim.statement, "kind": claim.kind, "suite": suite,
        "split": claim.split, "seed": seed, "method_a": comp.a.method, "group_a": comp.a.group,
        "method_b": comp.b.method, "group_b": comp.b.group, "paired": claim.paired, "n_a": len(rows_a),
        "n_b": len(rows_b), "n_paired": n_used, "n_unpaired": n_unpaired,
        "margin_SR": EQUIVALENCE_MARGINS["SR"] if claim.kind == "equivalent" else float("nan"),
    }
    verdicts: dict[str, str] = {}
    for metric in METRICS:
        xa, xb = _values(use_a, metric), _values(use_b, metric)
        est = _metric_stats(metric, xa, xb, claim.paired, n_boot,
                            stable_seed(claim.name, comp.a.label, comp.b.label, metric.key))
        row[f"{metric.key}_diff"], row[f"{metric.key}_diff_low"], row[f"{metric.key}_diff_high"] = (
            est.value, est.low, est.high)
        if metric.key == "SR":
            row["SR_a"] = float(xa.mean()) if len(xa) else float("nan")
            row["SR_b"] = float(xb.mean()) if len(xb) else float("nan")
            row["b"], row["c"], row["p_value"], row["test"] = _sr_test(xa, xb, claim.paired)
            verdicts["verdict"] = sr_verdict(claim.kind, est.value, row["p_value"], est.low, est.high, enough)
        else:
            if metric.key in ("GOA", "TOPA"):
                row[f"{metric.key}_n"] = est.n
            verdicts[f"verdict_{metric.key}"] = metric_verdict(claim.kind, est, metric.lower_is_better, enough,
                                                               EQUIVALENCE_MARGINS[metric.key])
    row.update(verdicts)
    row["note"] = "; ".join(notes)
    return row


# ----------------------------------------------------------------------------- the whole family
def compare(df: pd.DataFrame, suite: str, seed: int = 0, claims: Sequence[Claim] = CLAIMS,
            n_boot: int = N_BOOT) -> pd.DataFrame:
    """One row per (claim, A, B) on ``suite`` at evaluation seed ``seed``, in the claims' order, with
    the Holm-adjusted p over all SR tests that ran and each claim's combined verdict."""
    out = pd.DataFrame([compare_one(df, claim, comp, suite, seed, n_boot)
                        for claim in claims for comp in claim.comparisons])
    if out.empty:
        return pd.DataFrame(columns=COMPARISON_COLUMNS)
    ran = out["verdict"] != NOT_RUN
    out["p_holm"] = holm(out["p_value"].where(ran, np.nan).to_numpy(float))
    out["verdict_holm"] = [
        sr_verdict(k, d, p, lo, hi, r) for k, d, p, lo, hi, r in
        zip(out["kind"], out["SR_diff"], out["p_holm"], out["SR_diff_low"], out["SR_diff_high"], ran)]
    out["claim_verdict"] = out.groupby("claim", sort=False)["verdict"].transform(lambda v: combine_verdicts(list(v)))
    for col in ("n_a", "n_b", "n_paired", "n_unpaired", "GOA_n", "TOPA_n", "table", "seed"):
        out[col] = out[col].astype(int)
    return out[COMPARISON_COLUMNS]


# ----------------------------------------------------------------------------- rendering
_BETTER = {"GOA": "lower", "TS": "higher", "TOPA": "lower"}


# The text of a comparison's cells, shared by the claims table and the training-seed section
# (h2g_bench.training_seeds), which shows the same statistics of other rows.
def num_text(x: float, digits: int = 1) -> str:
    return f"{x:.{digits}f}" if np.isfinite(x) else "–"


def interval_text(row: pd.Series, key: str, digits: int) -> str:
    """``key``'s A − B difference and 95% interval, e.g. ``+4.4 [-3.3, +12.2]``."""
    v, lo, hi = row[f"{key}_diff"], row[f"{key}_diff_low"], row[f"{key}_diff_high"]
    if not np.isfinite(v):
        return "–"
    return f"{v:+.{digits}f} [{lo:+.{digits}f}, {hi:+.{digits}f}]"


def p_text(x: float) -> str:
    if not np.isfinite(x):
        return "–"
    return f"{x:.2g}" if x < 0.001 else f"{x:.3f}"


def arm_text(method: str, group: str) -> str:
    return method if not group else f"{method} [{group}]"


def n_text(row: pd.Series) -> str:
    """Paired: the episodes both arms ran; unpaired (groups of one method, Tables 7 and 8): each arm's."""
    return str(int(row["n_paired"])) if row["paired"] else f"{int(row['n_a'])} / {int(row['n_b'])}"


def _sr_verdict_text(row: pd.Series) -> str:
    """The SR verdict, and the Holm-corrected one where it differs (a verdict that rests on one of many tests)."""
    if row["verdict_holm"] == row["verdict"]:
        return row["verdict"]
    return f"{row['verdict']} (Holm: {row['verdict_holm']})"


def _row_cells(row: pd.Series) -> list[str]:
    """The cells of one comparison, shared by the Markdown and the LaTeX table."""
    bc = f"{int(row['b'])} / {int(row['c'])}" if np.isfinite(row["b"]) else "–"
    return [f"{row['table']}", arm_text(row["method_a"], row["group_a"]), arm_text(row["method_b"], row["group_b"]),
            "paired" if row["paired"] else "unpaired", n_text(row), num_text(row["SR_a"]), num_text(row["SR_b"]),
            interval_text(row, "SR", 1), bc, f"{row['test'] or '–'} {p_text(row['p_value'])}", p_text(row["p_holm"]),
            _sr_verdict_text(row), interval_text(row, "GOA", 2), interval_text(row, "TS", 3),
            interval_text(row, "TOPA", 2),
            f"{row['verdict_GOA']} / {row['verdict_TS']} / {row['verdict_TOPA']}"]


_HEAD = ["Table", "A", "B", "pairing", "n", "SR A (%)", "SR B (%)", "ΔSR [95%] (points)", "b / c", "test p",
         "p Holm", "SR verdict", "ΔGOA [95%] (°)", "ΔTS [95%]", "ΔTOPA [95%] (°)", "GOA / TS / TOPA verdicts"]


def render_claims(comp: pd.DataFrame, suite: str) -> tuple[str, str]:
    """(Markdown, LaTeX) of the claims' verdicts."""
    return _markdown(comp, suite), _latex(comp, suite, tex)


def _claim_summary(comp: pd.DataFrame) -> list[tuple[int, str, str, str]]:
    """(table, statement, claim verdict, how its rows voted) per claim, in output order."""
    out = []
    for _name, g in comp.groupby("claim", sort=False):
        counts = g["verdict"].value_counts()
        votes = ", ".join(f"{counts[v]} {v}" for v in (REPRODUCED, CONTRADICTED, INCONCLUSIVE, NOT_RUN) if v in counts)
        out.append((int(g["table"].iloc[0]), g["statement"].iloc[0], g["claim_verdict"].iloc[0], votes))
    return out


def _markdown(comp: pd.DataFrame, suite: str) -> str:
    md = io.StringIO()
    md.write("## Claims of the paper, tested on the same episodes\n\n")
    seeds = sorted({int(s) for s in comp["seed"]}) if len(comp) else []
    md.write(f"Suite `{suite}`, evaluation seed {', '.join(map(str, seeds)) or '–'}. Δ = A − B. Paired rows "
             "compare two methods episode by episode (same episode file, same seed): SR by the exact McNemar "
             "test on the discordant episodes (b: only A succeeded, c: only B), the means by a paired bootstrap. "
             "Unpaired rows compare different episodes: Fisher's exact test and a bootstrap within each arm. "
             f"Verdicts at two-sided α = {ALPHA}: *reproduced* — the paper's direction and p < α; *contradicted* "
             "— the opposite direction and p < α; *inconclusive* — neither; *not run* — a method has no rows or "
             f"fewer than {MIN_EPISODES} episodes remain. GOA and TOPA: lower is better; TS: higher; their "
             "verdicts ask whether the 95% interval excludes 0. \"The viewpoint does not matter\" is reproduced "
             f"only if every pairwise 95% interval lies within ±{EQUIVALENCE_MARGINS['SR']:g} SR points (the "
             "largest viewpoint spread in the paper's own Table 8; GOA, TS and TOPA likewise within that table's "
             "spread of each) and contradicted if any pair differs significantly. p Holm: Holm–Bonferroni over "
             "all SR tests below.\n\n")
    md.write("| Table | Claim | Verdict | Comparisons |\n|---|---|---|---|\n")
    for table, statement, verdict, votes in _claim_summary(comp):
        md.write(f"| {table} | {statement} | **{verdict}** | {votes} |\n")
    md.write("\n" + md_table(["#", *_HEAD], [[str(i + 1), *_row_cells(row)] for i, (_, row) in enumerate(comp.iterrows())]))
    notes = [(i + 1, r["note"]) for i, (_, r) in enumerate(comp.iterrows()) if r["note"]]
    if notes:
        md.write("\nNotes (by row #):\n\n")
        for i, note in notes:
            md.write(f"{i}. {note}\n")
    md.write("\n")
    return md.getvalue()


_TEX_HEAD = ["Tab.", "A", "B", "pairing", "$n$", "SR A", "SR B", "$\\Delta$SR [95\\%]", "$b$ / $c$", "$p$",
             "$p_\\mathrm{Holm}$", "verdict", "$\\Delta$GOA", "$\\Delta$TS", "$\\Delta$TOPA", "GOA / TS / TOPA"]


def _latex(comp: pd.DataFrame, suite: str, escape: Callable[[str], str]) -> str:
    tex = io.StringIO()
    tex.write("% Generated by h2g_bench.comparisons; requires \\usepackage{booktabs} and \\usepackage{graphicx}\n")
    tex.write("\n\\begin{table}[t]\\centering\\scriptsize\n")
    tex.write(f"\\caption{{{escape(f'Claims of the paper, tested on the same episodes (suite {suite})')}}}\n")
    # sixteen columns: scaled to the text width, or they run off the page
    tex.write("\\resizebox{\\linewidth}{!}{%\n\\begin{tabular}{r l l l r r r c c l r l c c c l}\n\\toprule\n")
    tex.write(" & ".join(_TEX_HEAD) + " \\\\\n\\midrule\n")
    for _, row in comp.iterrows():
        tex.write(" & ".join(escape(c) for c in _row_cells(row)) + " \\\\\n")
    tex.write("\\bottomrule\n\\end{tabular}}\n\\end{table}\n")
    return tex.getvalue()
