"""The paper's claims at another *training* seed: every comparison that can be, re-run with the
checkpoints of another seed.

Every shipped checkpoint was trained with seed 0, and at ``mini``'s 121 training episodes the training
seed moves a learned method's SR by as much as the differences the claims table tests (docs/results.md:
up to 10.6 points). A claim between learned methods read from one training seed is a claim about two
checkpoints, not two methods. This module re-tests each claim with other checkpoints of the same
methods, so the tables show which verdicts another training seed keeps.

Convention: rows labelled ``<method>-train-seed<N>`` (``h2g-bench run --label``) come from ``<method>``
trained on the same data and config with ``--seed N``; rows labelled ``<method>`` are the shipped
checkpoint, training seed 0 (``tests/test_committed_rows.py`` checks both against the checkpoints'
provenance). A method whose rows carry no checkpoint (``computed``, ``mimicfunc``, ``3dflowaction``, …)
trains nothing, so its rows stand for every training seed. Everything is at one evaluation seed
(:data:`~h2g_bench.leaderboard.TABLE_SEED`), so the evaluation seed's own noise (``seeds.csv``) is
the same in both columns.

:func:`training_seeds` gives two kinds of rows:

- ``twin``: each ``-train-seed<N>`` method against its shipped checkpoint on the same episodes
  (Δ = seed N − seed 0);
- ``claim``: each comparison of :data:`~h2g_bench.comparisons.CLAIMS` whose learned arms all have
  seed-``N`` rows on the claim's split, with those arms replaced by them, beside the verdict at
  seed 0. The p-values are unadjusted (the family is the seed-0 table's; see its Holm column).
  Comparisons between methods that train nothing are the same at every seed and are left out; a
  comparison with a learned arm that has no seed-``N`` rows is named in the rendering, not guessed.
"""

from __future__ import annotations

import io
import re
from collections.abc import Sequence

import numpy as np
import pandas as pd

from h2g_bench.comparisons import (
    CLAIMS,
    N_BOOT,
    Arm,
    Claim,
    Comparison,
    arm_text,
    compare,
    compare_one,
    interval_text,
    n_text,
    num_text,
    p_text,
    select_arm,
)
from h2g_bench.formats import md_table, tex_table

TWIN = re.compile(r"^(?P<base>.+)-train-seed(?P<seed>[1-9][0-9]*)$")
TRAINING_SEED_COLUMNS = ["row", "suite", "train_seed", "claim", "table", "statement", "split", "method_a", "group_a",
                         "label_a", "method_b", "group_b", "label_b", "paired", "n_a", "n_b", "n_paired", "SR_a",
                         "SR_b", "SR_diff", "SR_diff_low", "SR_diff_high", "b", "c", "p_value", "TOPA_diff", "TOPA_diff_low",
                         "TOPA_diff_high", "verdict", "verdict_train_seed0"]
# the comparison of a twin with its shipped checkpoint, run through compare_one for the same statistics
_TWIN_CLAIM = "training-seed-twin"


def twin_label(method: str, train_seed: int) -> str:
    """The label of ``method``'s rows from its checkpoint trained with ``train_seed`` (0: the method itself)."""
    return method if train_seed == 0 else f"{method}-train-seed{train_seed}"


def twins(df: pd.DataFrame) -> dict[int, set[str]]:
    """Training seed → the methods with rows under its twin label (only where the base method has rows too)."""
    if df.empty or "method" not in df:
        return {}
    labels = set(df["method"].astype(str))
    out: dict[int, set[str]] = {}
    for label in labels:
        m = TWIN.match(label)
        if m and m["base"] in labels:
            out.setdefault(int(m["seed"]), set()).add(m["base"])
    return out


def _learned(df: pd.DataFrame, method: str, suite: str, split: str, seed: int) -> bool:
    """Whether ``method``'s rows there come from a checkpoint (a method without one trains nothing)."""
    rows, _ = select_arm(df, Arm(method), suite, split, seed)
    return bool(len(rows)) and "checkpoint_hash" in rows and bool(str(rows["checkpoint_hash"].iloc[0] or ""))


def _row(kind: str, suite: str, train_seed: int, claim: Claim, comp: Comparison, at_seed: Comparison,
         res: dict, verdict0: str) -> dict:
    return {"row": kind, "suite": suite, "train_seed": train_seed, "claim": claim.name, "table": claim.table,
            "statement": claim.statement, "split": claim.split, "method_a": comp.a.method, "group_a": comp.a.group,
            "label_a": at_seed.a.method, "method_b": comp.b.method, "group_b": comp.b.group,
            "label_b": at_seed.b.method, **{k: res[k] for k in ("paired", "n_a", "n_b", "n_paired")},
            **{k: res[k] for k in ("SR_a", "SR_b", "SR_diff", "SR_diff_low", "SR_diff_high", "b", "c", "p_value",
                                   "TOPA_diff", "TOPA_diff_low", "TOPA_diff_high", "verdict")},
            "verdict_train_seed0": verdict0}


def missing_twins(df: pd.DataFrame, suite: str, seed: int = 0,
                  claims: Sequence[Claim] = CLAIMS) -> dict[int, dict[str, list[str]]]:
    """Training seed → learned method → the splits (sorted) on which its missing seed-N rows keep a claim
    comparison from being re-run at that seed."""
    out: dict[int, dict[str, list[str]]] = {}
    for n in sorted(twins(df)):
        miss: dict[str, set[str]] = {}
        for claim in claims:
            for comp in claim.comparisons:
                for m in {a.method for a in (comp.a, comp.b)}:
                    if (_learned(df, m, suite, claim.split, seed)
                            and select_arm(df, Arm(twin_label(m, n)), suite, claim.split, seed)[0].empty):
                        miss.setdefault(m, set()).add(claim.split)
        out[n] = {m: sorted(v) for m, v in sorted(miss.items())}
    return out


def training_seeds(df: pd.DataFrame, suite: str, seed: int = 0, claims: Sequence[Claim] = CLAIMS,
                   n_boot: int = N_BOOT, at_seed0: pd.DataFrame | None = None) -> pd.DataFrame:
    """The ``twin`` and ``claim`` rows (module docstring) of ``suite`` at evaluation seed ``seed``;
    ``at_seed0``: :func:`~h2g_bench.comparisons.compare`'s output for the same rows, where already computed."""
    found = twins(df)
    if not found:
        return pd.DataFrame(columns=TRAINING_SEED_COLUMNS)
    seed0 = compare(df, suite, seed, claims, n_boot) if at_seed0 is None else at_seed0
    out = []
    for n in sorted(found):
        for method in sorted(found[n]):
            mine = df[(df["method"] == twin_label(method, n)) & (df["suite"] == suite)]
            for split in sorted(set(mine["split"].astype(str))):
                vs = Comparison(Arm(twin_label(method, n)), Arm(method))
                c = Claim(_TWIN_CLAIM, 0, f"{method}: training seed {n} against seed 0", split, "superior", (vs,))
                res = compare_one(df, c, vs, suite, seed, n_boot)
                if res["n_paired"]:
                    out.append(_row("twin", suite, n, c, Comparison(Arm(method), Arm(method)), vs, res, ""))
        for claim in claims:
            for comp in claim.comparisons:
                learned = {a.method for a in (comp.a, comp.b) if _learned(df, a.method, suite, claim.split, seed)}
                if not learned:
                    continue  # trains nothing: the same at every training seed
                at = Comparison(*(Arm(twin_label(a.method, n) if a.method in learned else a.method, a.field, a.values)
                                  for a in (comp.a, comp.b)))
                if any(select_arm(df, Arm(m), suite, claim.split, seed)[0].empty for m in (at.a.method, at.b.method)):
                    continue
                res = compare_one(df, claim, at, suite, seed, n_boot)
                hit = seed0[(seed0["claim"] == claim.name) & (seed0["method_a"] == comp.a.method)
                            & (seed0["group_a"] == comp.a.group) & (seed0["method_b"] == comp.b.method)
                            & (seed0["group_b"] == comp.b.group)]
                out.append(_row("claim", suite, n, claim, comp, at, res, str(hit["verdict"].iloc[0]) if len(hit) else ""))
    return pd.DataFrame(out, columns=TRAINING_SEED_COLUMNS)


def render_training_seeds(rows: pd.DataFrame,
                          missing: dict[int, dict[str, list[str]]] | None = None) -> tuple[str, str]:
    """(Markdown, LaTeX) of :func:`training_seeds`' rows; ``missing``: :func:`missing_twins`."""
    if rows.empty:
        return "", ""
    title = "Another training seed: each checkpoint retrained with another seed, and the claims with it"
    md = io.StringIO()
    md.write(f"## {title}\n\n")
    md.write("Rows labelled `<method>-train-seed<N>` come from the same method, data and config trained with "
             "`--seed N`; the shipped checkpoints are seed 0. Same episodes, same evaluation seed. Methods "
             "without a checkpoint train nothing and stand for every training seed. Δ = A − B; b / c = "
             "episodes only A / only B solved; p = exact McNemar, unadjusted (between groups of one method, "
             "Tables 7 and 8: n = episodes of A / of B, Fisher's exact test).\n\n")
    twin_rows = rows[rows["row"] == "twin"]
    head_t = ["Method", "split", "training seed", "n", "SR seed N (%)", "SR seed 0 (%)", "ΔSR (points)", "b / c",
              "p", "ΔTOPA (°)"]
    lines_t = [[str(r["label_a"]), str(r["split"]), str(int(r["train_seed"])), str(int(r["n_paired"])),
                num_text(r["SR_a"]), num_text(r["SR_b"]), interval_text(r, "SR", 1), f"{int(r['b'])} / {int(r['c'])}",
                p_text(r["p_value"]), interval_text(r, "TOPA", 1)] for _, r in twin_rows.iterrows()]
    claim_rows = rows[rows["row"] == "claim"]
    head_c = ["Table", "A", "B", "training seed", "n", "SR A (%)", "SR B (%)", "ΔSR (points)", "b / c", "p",
              "verdict at seed N", "verdict at seed 0"]
    lines_c = [[str(int(r["table"])), arm_text(str(r["label_a"]), str(r["group_a"])),
                arm_text(str(r["label_b"]), str(r["group_b"])), str(int(r["train_seed"])), n_text(r),
                num_text(r["SR_a"]), num_text(r["SR_b"]), interval_text(r, "SR", 1),
                f"{int(r['b'])} / {int(r['c'])}" if np.isfinite(r["b"]) else "–", p_text(r["p_value"]),
                str(r["verdict"]), str(r["verdict_train_seed0"])] for _, r in claim_rows.iterrows()]
    for head, lines in ((head_t, lines_t), (head_c, lines_c)):
        if lines:
            md.write(md_table(head, lines) + "\n")
    for n, methods in sorted((missing or {}).items()):
        if methods:
            which = ", ".join(f"`{m}` ({' and '.join(splits)})" for m, splits in methods.items())
            md.write(f"Not re-run at training seed {n}: the comparisons with {which}, which have no rows there "
                     "from a checkpoint of that seed.\n\n")
    latex = "".join(tex_table(caption, head, lines, cols, size="scriptsize", fit=True) for head, lines, cols, caption in (
        (head_t, lines_t, "l l r r r r c c r c", "Another training seed: each checkpoint against the shipped one"),
        (head_c, lines_c, "r l l r r r r c c r l l", "The claims at another training seed")) if lines)
    return md.getvalue(), latex


__all__ = ["TRAINING_SEED_COLUMNS", "missing_twins", "render_training_seeds", "training_seeds", "twin_label", "twins"]
