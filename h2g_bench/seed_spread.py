"""How far another evaluation seed moves a method's numbers: the noise floor under every comparison.

A run's seed decides every random draw of an episode that is not in its data: a diffusion method's
sampling noise, a CVAE's latent, the executor's IK restarts. Re-running a stochastic method with
another seed on the same cases gives other successes, so a difference between two methods (or two
settings of one) means something only where it is larger than what re-seeding one of them does.
The leaderboard's intervals are over cases at one seed; this module measures the other axis.

For every method, suite, split and checkpoint with rows at two or more evaluation seeds, on the
episodes that every one of those seeds scored from the same file (``episode_sha256``), one row per
seed holds its SR and TOPA and, against the reference seed (the tables' seed,
:data:`~h2g_bench.leaderboard.TABLE_SEED`, else the smallest), the paired differences: the
discordant episodes ``b`` (this seed succeeded, the reference failed) and ``c``, the exact McNemar
p, and percentile-bootstrap intervals of ΔSR and ΔTOPA over episodes. ``SR_seeds_sd`` is the
sample standard deviation of SR over the seeds (the reference row carries it). Everything is exact
or seeded (:func:`~h2g_bench.comparisons.stable_seed`), so the same rows give the same file.

:func:`seed_averaged` gives a method's per-episode metrics averaged over several seeds, for a
comparison whose seed noise should average out rather than widen its interval.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np
import pandas as pd

from h2g_bench.comparisons import METRICS, Arm, paired_bootstrap_diff, select_arm, stable_seed
from h2g_bench.comparisons import _sr_test as sr_test
from h2g_bench.comparisons import _values as metric_values
from h2g_bench.formats import md_table, tex_table

SEED_COLUMNS = ["method", "suite", "split", "checkpoint_hash", "seed", "reference_seed", "n_seeds", "n_paired",
                "SR_pct", "TOPA_deg", "SR_diff", "SR_diff_low", "SR_diff_high", "b", "c", "p_value",
                "TOPA_diff", "TOPA_diff_low", "TOPA_diff_high", "SR_seeds_mean", "SR_seeds_sd"]
_SR, _TOPA = (next(m for m in METRICS if m.key == k) for k in ("SR", "TOPA"))


def _seeds(df: pd.DataFrame, method: str, suite: str, split: str) -> list[int]:
    m = df[(df["method"] == method) & (df["suite"] == suite) & (df["split"] == split)]
    return sorted(int(s) for s in pd.to_numeric(m["seed"], errors="coerce").dropna().unique())


def common_episodes(arms: Sequence[pd.DataFrame]) -> list[pd.DataFrame]:
    """Each seed's rows cut to the episodes every seed scored from the same file (a present, equal
    ``episode_sha256``: a regenerated episode is another case), sorted by episode id."""
    def keys(rows: pd.DataFrame) -> set[tuple[str, str]]:
        if "episode_sha256" not in rows:
            return set()
        return {(e, h) for e, h in zip(rows["episode_id"], rows["episode_sha256"]) if isinstance(h, str) and h}

    common = set.intersection(*(keys(a) for a in arms))
    return [a[[(e, h) in common for e, h in zip(a["episode_id"], a.get("episode_sha256", a["episode_id"]))]]
            .sort_values("episode_id", kind="stable").reset_index(drop=True) for a in arms]


def seed_arms(df: pd.DataFrame, method: str, suite: str, split: str,
              seeds: Sequence[int] | None = None) -> tuple[list[int], list[pd.DataFrame]]:
    """(seeds, their rows) of one method on the same episodes, one checkpoint (the one with most rows
    at each seed, as the tables choose; seeds whose choice differs from the first seed's are dropped)."""
    seeds = list(seeds) if seeds is not None else _seeds(df, method, suite, split)
    arms, used, ck = [], [], None
    for s in seeds:
        rows, _ = select_arm(df, Arm(method), suite, split, s)
        if rows.empty:
            continue
        this = str(rows["checkpoint_hash"].iloc[0]) if "checkpoint_hash" in rows else ""
        if ck is None:
            ck = this
        elif this != ck:
            continue
        arms.append(rows)
        used.append(s)
    return used, (common_episodes(arms) if arms else [])


def seed_averaged(df: pd.DataFrame, method: str, suite: str, split: str,
                  seeds: Sequence[int]) -> pd.DataFrame:
    """Per episode (the ones every listed seed scored), SR (points, 0–100), TS and TOPA averaged over
    ``seeds``; columns ``episode_id``, ``episode_sha256``, ``SR``, ``TS``, ``TOPA``, ``n_seeds``. Missing a
    seed gives an empty frame: an average over fewer seeds than asked would not be the same estimate."""
    used, arms = seed_arms(df, method, suite, split, seeds)
    if used != list(seeds) or not arms or arms[0].empty:
        return pd.DataFrame(columns=["episode_id", "episode_sha256", "SR", "TS", "TOPA", "n_seeds"])
    out = pd.DataFrame({"episode_id": arms[0]["episode_id"], "episode_sha256": arms[0]["episode_sha256"]})
    for m in METRICS:
        if m.key != "GOA":  # GOA exists only where a plan was made: these three every row has
            out[m.key] = np.mean([metric_values(a, m) for a in arms], axis=0)
    out["n_seeds"] = len(used)
    return out


def seed_spread(df: pd.DataFrame, reference_seed: int = 0) -> pd.DataFrame:
    """One row per (method, suite, split, seed) of every method with rows at two or more seeds."""
    if df.empty or "seed" not in df:
        return pd.DataFrame(columns=SEED_COLUMNS)
    out = []
    for (method, suite, split), _ in df.groupby(["method", "suite", "split"], sort=True):
        seeds, arms = seed_arms(df, method, suite, split)
        if len(seeds) < 2 or arms[0].empty:
            continue
        ref_i = seeds.index(reference_seed) if reference_seed in seeds else 0
        ref = arms[ref_i]
        sr = np.array([metric_values(a, _SR).mean() for a in arms])
        ck = str(ref["checkpoint_hash"].iloc[0]) if "checkpoint_hash" in ref else ""
        for s, rows, sr_s in zip(seeds, arms, sr):
            row = {"method": method, "suite": suite, "split": split, "checkpoint_hash": ck, "seed": s,
                   "reference_seed": seeds[ref_i], "n_seeds": len(seeds), "n_paired": len(rows), "SR_pct": sr_s,
                   "TOPA_deg": float(np.nanmean(metric_values(rows, _TOPA)))}
            for metric in (_SR, _TOPA):
                xa, xb = metric_values(rows, metric), metric_values(ref, metric)
                keep = np.isfinite(xa) & np.isfinite(xb)
                est = paired_bootstrap_diff(xa[keep], xb[keep],
                                            seed=stable_seed("seed spread", method, suite, split, s, metric.key))
                row[f"{metric.key}_diff"], row[f"{metric.key}_diff_low"], row[f"{metric.key}_diff_high"] = (
                    est.value, est.low, est.high)
            b, c, row["p_value"], _ = sr_test(metric_values(rows, _SR), metric_values(ref, _SR), True)
            row["b"], row["c"] = int(b), int(c)
            row["SR_seeds_mean"] = float(sr.mean())
            row["SR_seeds_sd"] = float(sr.std(ddof=1))
            out.append(row)
    return pd.DataFrame(out, columns=SEED_COLUMNS)


def render_seed_spread(spread: pd.DataFrame) -> tuple[str, str]:
    """(Markdown, LaTeX) of the seed spread: each seed against the reference, paired over episodes."""
    if spread.empty:
        return "", ""
    title = "Evaluation-seed spread: the same checkpoint and cases re-run with another seed"
    md = io.StringIO()
    md.write(f"## {title}\n\n")
    md.write("Each seed against the reference seed on the same episodes: Δ = this seed − the reference (paired "
             "bootstrap 95% intervals over episodes), b / c = episodes only this seed / only the reference "
             "solved, p = exact McNemar. A difference between two methods that is no larger than these is "
             "not one that another seed would keep.\n\n")
    head = ["Method", "split", "seed", "n", "SR↑ (%)", "ΔSR (points)", "b / c", "p", "TOPA↓ (°)", "ΔTOPA (°)",
            "SR over seeds: mean ± sd"]
    lines = []
    for _, r in spread.iterrows():
        ref = int(r["seed"]) == int(r["reference_seed"])
        lines.append([str(r["method"]), str(r["split"]), f"{int(r['seed'])}{' (ref.)' if ref else ''}",
                      str(int(r["n_paired"])), f"{r['SR_pct']:.2f}",
                      "—" if ref else f"{r['SR_diff']:+.2f} [{r['SR_diff_low']:+.2f}, {r['SR_diff_high']:+.2f}]",
                      "—" if ref else f"{int(r['b'])} / {int(r['c'])}", "—" if ref else f"{r['p_value']:.3g}",
                      f"{r['TOPA_deg']:.2f}",
                      "—" if ref else f"{r['TOPA_diff']:+.2f} [{r['TOPA_diff_low']:+.2f}, {r['TOPA_diff_high']:+.2f}]",
                      f"{r['SR_seeds_mean']:.2f} ± {r['SR_seeds_sd']:.2f} ({int(r['n_seeds'])} seeds)" if ref else ""])
    md.write(md_table(head, lines) + "\n")
    return md.getvalue(), tex_table(title, head, lines, "l l r r c c c c c c l")
