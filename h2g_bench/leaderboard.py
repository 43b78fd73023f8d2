"""Aggregate result rows into the leaderboard CSV and the paper's Tables 2–8 (Markdown + LaTeX).

Every number carries a 95% interval: Wilson for SR, a seeded percentile bootstrap for the means
(GOA, TS, TOPA), so the files regenerate byte for byte from the same rows. Each CSV row names the
episodes it scored (``episodes_hash``: ids and file contents), so rows are comparable exactly when
that value agrees. Our measured numbers
stand beside the paper's (``resources/paper_tables.csv``, transcribed from the paper); the
real-robot columns of Table 2 are the paper's only and are marked as not measured.

Aggregation rules (DESIGN §7): SR and TOPA average over all trials, failures included (a row whose
plan did not run to its end is never a success; its TOPA is where the object was left); TS is 0 for
a row that executed nothing; GOA averages over the rows that produced a plan (its n is reported).

``seeds.csv`` (and a section of the tables) holds, for every method with rows at several evaluation
seeds, how far each seed lies from the tables' seed on the same cases (:mod:`h2g_bench.seed_spread`);
``training_seeds.csv`` (and a section) the claims re-tested with checkpoints trained with another seed,
rows labelled ``<method>-train-seed<N>`` (:mod:`h2g_bench.training_seeds`).

What is pooled: one CSV row per method, checkpoint hash, evaluation seed, suite and split (and group);
``variants`` says how many (checkpoint, seed) sets a method has on that suite and split, so rows of
retrained weights or other seeds are never averaged together. The paper tables show seed
``TABLE_SEED`` and, where several checkpoints have rows, the one with most rows, marked ‡.
Rows of methods that read the full episode (``privileged``) are marked † everywhere. Rows that
``--resume`` set aside (``*.jsonl.stale``, legacy ``*.stale.jsonl``) are never read; their count
is reported.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from h2g_bench.data.io import atomic_write_bytes, atomic_write_text, split_hash
from h2g_bench.formats import csv_text
from h2g_bench.formats import tex as _tex
from h2g_bench.metrics import bootstrap_mean, wilson_interval
from h2g_bench.scoring import EXECUTED_STATUSES

CSV_COLUMNS = ["method", "suite", "split", "checkpoint_hash", "seed", "variants", "privileged", "group", "n", "n_ok",
               "n_error", "SR_pct", "SR_low", "SR_high", "GOA_deg", "GOA_low", "GOA_high", "GOA_n", "TS", "TS_low",
               "TS_high", "TOPA_deg", "TOPA_low", "TOPA_high", "plan_s_mean", "total_s_mean", "statuses",
               "episodes_hash"]
VARIANT_FIELDS = ("checkpoint_hash", "seed")  # what must agree for rows to be pooled (with method, suite, split)
TABLE_SEED = 0  # the evaluation seed the paper tables show (the CSV has every seed)
PRIVILEGED_MARK = "†"
VARIANT_MARK = "‡"


@dataclass(frozen=True)
class Cell:
    """Where one paper table row comes from in our results."""

    method: str
    split: str = "test"
    group_field: str | None = None
    group: str | None = None


TABLE_TITLES = {
    2: "Table 2 — Comparison to baselines (simulation; real robot from the paper)",
    3: "Table 3 — Single-stage vs two-stage",
    4: "Table 4 — Contact map and ending action",
    5: "Table 5 — Action representation",
    6: "Table 6 — Stage-II strategy",
    7: "Table 7 — Generalisation across demonstrators (hand-scale split)",
    8: "Table 8 — Generalisation across viewpoints (viewpoint split)",
}

TABLE_MAP: dict[tuple[int, str], Cell] = {
    (2, "MimicFunc"): Cell("mimicfunc"),
    (2, "3DFlowAction"): Cell("3dflowaction"),
    (2, "Im2Flow2Act"): Cell("im2flow2act"),
    (2, "Track2Act"): Cell("track2act"),
    (2, "CosmoH2G"): Cell("cosmoh2g"),
    (3, "Denoising Transformer"): Cell("dit"),
    (3, "Diffusion Policy"): Cell("diffusion-policy"),
    (3, "ACT"): Cell("act"),
    (3, "CosmoH2G"): Cell("cosmoh2g"),
    (4, "w/o contact map"): Cell("cosmoh2g-no-contact-map"),
    (4, "w/o ending action"): Cell("cosmoh2g-no-end-action"),
    (4, "CosmoH2G"): Cell("cosmoh2g"),
    (5, "Matrix"): Cell("cosmoh2g-matrix"),
    (5, "Quat"): Cell("cosmoh2g-quat"),
    (5, "Keypoints (CosmoH2G)"): Cell("cosmoh2g"),
    (6, "Direct (pos + ori)"): Cell("direct"),
    (6, "Computed (pos + ori)"): Cell("computed"),
    (6, "Gen. ori + opt. pos (CosmoH2G)"): Cell("cosmoh2g"),
    (7, "Original test set"): Cell("cosmoh2g"),
    (7, "Adult males"): Cell("cosmoh2g", "hand-scale", "demonstrator", "adult_male"),
    (7, "Adult females"): Cell("cosmoh2g", "hand-scale", "demonstrator", "adult_female"),
    (7, "Children"): Cell("cosmoh2g", "hand-scale", "demonstrator", "child"),
    (8, "First-person"): Cell("cosmoh2g", "viewpoint", "viewpoint", "first_person"),
    (8, "Ego. top-down"): Cell("cosmoh2g", "viewpoint", "viewpoint", "ego_topdown"),
    (8, "Third-person"): Cell("cosmoh2g", "viewpoint", "viewpoint", "third_person"),
    (8, "Exo. top-down"): Cell("cosmoh2g", "viewpoint", "viewpoint", "exo_topdown"),
}
# Rows of our own (not in the paper) shown under Table 2: the suite's reference methods.
EXTRA_ROWS = {2: [("Oracle (paired UMI replay; upper bound)", Cell("oracle")),
                  ("Rule-based retargeting (Phantom-style)", Cell("retarget")),
                  ("No-op (the arm holds its home pose; a floor)", Cell("noop"))]}
# The row fields each split is also broken down by (CSV rows with group "field=value"): the two
# generalisation splits by what they vary, the test split by the demonstrated motion, because the
# paper's claim is about complex spatial movement and the suite's motion mix is uneven (docs/data.md).
GROUP_FIELDS: dict[str, tuple[str, ...]] = {"test": ("motion",), "hand-scale": ("demonstrator",),
                                            "viewpoint": ("viewpoint",)}
MOTION_ORDER = ("flip", "in_plane", "transfer")
METRICS = (("GOA_deg", "GOA↓ (°)", 2), ("SR_pct", "SR↑ (%)", 2), ("TS", "TS↑", 4), ("TOPA_deg", "TOPA↓ (°)", 2))


def paper_tables() -> pd.DataFrame:
    with resources.files("h2g_bench.resources").joinpath("paper_tables.csv").open() as f:
        return pd.read_csv(f)


# ----------------------------------------------------------------------------- loading
def run_files(runs: str | Path) -> list[Path]:
    """The run files under ``runs`` (every ``*.jsonl`` except the rows --resume set aside)."""
    from h2g_bench.run_files import is_stale_file

    return [p for p in sorted(Path(runs).rglob("*.jsonl")) if not is_stale_file(p)]


def stale_counts(runs: str | Path) -> tuple[int, int]:
    """(rows, files) set aside by --resume under ``runs``: reported, never aggregated."""
    from h2g_bench.run_files import STALE_SUFFIXES, read_rows

    files = [p for p in sorted(Path(runs).rglob("*")) if p.is_file() and p.name.endswith(STALE_SUFFIXES)]
    return sum(len(read_rows(p)) for p in files), len(files)


def load_rows(runs: str | Path) -> pd.DataFrame:
    """Every result row under ``runs``; a malformed line stops with its file and line (RunFileError)."""
    from h2g_bench.run_files import read_rows

    rows: list[dict[str, Any]] = []
    for path in run_files(runs):
        rows.extend(read_rows(path))
    if not rows:
        return pd.DataFrame()
    df = pd.DataFrame(rows)
    for col, default in (("checkpoint_hash", ""), ("seed", 0)):
        df[col] = df[col].fillna(default) if col in df else default
    if "privileged" not in df:
        df["privileged"] = None  # rows from before it was recorded: unknown (a --resume fills it in)
    # one row per key (a resumed or repeated run keeps its first complete row)
    df = df.drop_duplicates(subset="key", keep="first")
    return df.sort_values(["method", "suite", "split", "episode_id", "seed"]).reset_index(drop=True)


# ----------------------------------------------------------------------------- aggregation
def summarize(g: pd.DataFrame) -> dict[str, Any]:
    n = len(g)
    succ = g["success"].fillna(False).astype(bool)
    sr = wilson_interval(int(succ.sum()), n)
    goa = bootstrap_mean(pd.to_numeric(g["goa_deg"], errors="coerce").to_numpy(float))
    ts = bootstrap_mean(pd.to_numeric(g["ts"], errors="coerce").fillna(0.0).to_numpy(float), seed=1)
    topa = bootstrap_mean(pd.to_numeric(g["topa_deg"], errors="coerce").to_numpy(float), seed=2)
    statuses = g["status"].value_counts().sort_index()

    def r(x: float, d: int) -> float:
        return float(round(x, d)) if np.isfinite(x) else float("nan")

    return {
        "n": n, "n_ok": int((g["status"] == "ok").sum()),
        "n_error": int((~g["status"].isin(EXECUTED_STATUSES)).sum()),  # not executed to the end
        "SR_pct": r(100 * sr.value, 2), "SR_low": r(100 * sr.low, 2), "SR_high": r(100 * sr.high, 2),
        "GOA_deg": r(goa.value, 2), "GOA_low": r(goa.low, 2), "GOA_high": r(goa.high, 2), "GOA_n": goa.n,
        "TS": r(ts.value, 4), "TS_low": r(ts.low, 4), "TS_high": r(ts.high, 4),
        "TOPA_deg": r(topa.value, 2), "TOPA_low": r(topa.low, 2), "TOPA_high": r(topa.high, 2),
        "plan_s_mean": r(pd.to_numeric(g.get("plan_s"), errors="coerce").mean(), 3) if "plan_s" in g else float("nan"),
        "total_s_mean": r(pd.to_numeric(g.get("total_s"), errors="coerce").mean(), 3) if "total_s" in g else float("nan"),
        "statuses": ";".join(f"{k}={v}" for k, v in statuses.items()),
        "episodes_hash": _episodes_hash(g),
    }


def _episodes_hash(g: pd.DataFrame) -> str:
    """Which episodes (ids and file contents) a row of the leaderboard scored: two rows with the same
    value were measured on identical data. Empty for rows that predate episode hashes."""
    if "episode_sha256" not in g or g["episode_sha256"].isna().any():
        return ""
    return split_hash(zip(g["episode_id"], g["episode_sha256"], strict=True))[:16]


def _privileged(g: pd.DataFrame) -> Any:
    vals = g["privileged"] if "privileged" in g else pd.Series([None] * len(g))
    if vals.isna().any():
        return "unknown"
    return bool(vals.astype(bool).any())


def aggregate(df: pd.DataFrame) -> pd.DataFrame:
    out = []
    if df.empty:
        return pd.DataFrame(columns=CSV_COLUMNS)
    df = df.copy()
    for col, default in (("checkpoint_hash", ""), ("seed", 0)):
        df[col] = df[col].fillna(default) if col in df else default
    for (method, suite, split), gm in df.groupby(["method", "suite", "split"], sort=True):
        variants = gm.groupby(list(VARIANT_FIELDS)).ngroups
        for (ck, seed), g in gm.groupby(list(VARIANT_FIELDS), sort=True):
            head = {"method": method, "suite": suite, "split": split, "checkpoint_hash": ck, "seed": int(seed),
                    "variants": variants, "privileged": _privileged(g)}
            out.append({**head, "group": "all", **summarize(g)})
            for field in GROUP_FIELDS.get(split, ()):
                if field not in g:  # rows from before the field was recorded (a resumed run adds it)
                    continue
                for val, gg in g.groupby(field, sort=True):  # rows without a value are in "all" only
                    out.append({**head, "group": f"{field}={val}", **summarize(gg)})
    return pd.DataFrame(out, columns=CSV_COLUMNS)


def _lookup(agg: pd.DataFrame, cell: Cell, suite: str) -> pd.Series | None:
    """The CSV row a table cell shows: seed TABLE_SEED; among several checkpoints, the one with most rows."""
    group = "all" if cell.group_field is None else f"{cell.group_field}={cell.group}"
    m = agg[(agg["method"] == cell.method) & (agg["suite"] == suite) & (agg["split"] == cell.split)
            & (agg["seed"] == TABLE_SEED)]
    if m.empty:
        return None
    totals = m[m["group"] == "all"].sort_values(["n", "checkpoint_hash"], ascending=[False, True])
    ck = totals["checkpoint_hash"].iloc[0] if len(totals) else m["checkpoint_hash"].iloc[0]
    m = m[(m["checkpoint_hash"] == ck) & (m["group"] == group)]
    return None if m.empty else m.iloc[0]


def _display_name(name: str, row: pd.Series | None) -> str:
    """A table's method name with its marks: † privileged, ‡ other checkpoints or seeds also have rows."""
    if row is None:
        return name
    marks = PRIVILEGED_MARK if _marked(row) else ""
    marks += VARIANT_MARK if int(row["variants"]) > 1 else ""
    return f"{name} {marks}" if marks else name


def _marked(row: pd.Series) -> bool:
    """Privileged, or not known not to be (rows from before the field existed)."""
    return isinstance(row["privileged"], str) or bool(row["privileged"])


def _footnotes(rows: list[pd.Series | None]) -> list[str]:
    notes = []
    if any(r is not None and _marked(r) and not isinstance(r["privileged"], str) for r in rows):
        notes.append(f"{PRIVILEGED_MARK} privileged: the method reads the full episode (the paired gripper "
                     "trajectory or noise-free truth), not only the demonstration; an upper bound, not a transfer method.")
    if any(r is not None and r["privileged"] == "unknown" for r in rows):
        notes.append(f"{PRIVILEGED_MARK} (unknown) rows from before privileged access was recorded; rerun with --resume.")
    if any(r is not None and int(r["variants"]) > 1 for r in rows):
        notes.append(f"{VARIANT_MARK} rows of other checkpoints or seeds exist for this method; the cell shows seed "
                     f"{TABLE_SEED} and the checkpoint with most rows (see leaderboard.csv for every one).")
    return notes


def _base(key: str) -> str:
    """Column stem of a metric's interval columns: SR_pct → SR (SR_low, SR_high)."""
    return key.replace("_pct", "").replace("_deg", "")


def _fmt(row: pd.Series | None, key: str, digits: int) -> str:
    if row is None:
        return "not run"
    v, lo, hi = row[key], row[f"{_base(key)}_low"], row[f"{_base(key)}_high"]
    if not np.isfinite(v):
        return "–"
    return f"{v:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _paper_value(paper: pd.DataFrame, table: int, row: str, key: str, setting: str = "sim") -> str:
    m = paper[(paper["table"] == table) & (paper["row"] == row) & (paper["setting"] == setting)]
    if m.empty:
        return ""
    v = m.iloc[0][key]
    digits = 4 if key == "TS" else 2
    return f"{float(v):.{digits}f}"


def render_tables(agg: pd.DataFrame, suite: str) -> tuple[str, str]:
    """(Markdown, LaTeX) of Tables 2–8: ours [95% CI] beside the paper's value."""
    paper = paper_tables()
    md = io.StringIO()
    tex = io.StringIO()
    md.write(f"# h2g-bench results vs the CosmoH2G paper (suite `{suite}`)\n\n")
    md.write("Ours: mean [95% interval] (Wilson for SR, bootstrap for means) measured by this suite in MuJoCo; "
             "paper: the published simulation numbers. `not run`: no rows for that method yet.\n\n")
    tex.write("% Generated by `h2g-bench leaderboard`; requires \\usepackage{booktabs}\n")
    for table in sorted(TABLE_TITLES):
        rows = [(r, TABLE_MAP[(table, r)]) for r in paper[paper["table"] == table]["row"].drop_duplicates()]
        rows += EXTRA_ROWS.get(table, [])
        md.write(f"## {TABLE_TITLES[table]}\n\n")
        head = ["Method", "n"] + [f"{label} ours" for _, label, _ in METRICS] + [f"{label} paper" for _, label, _ in METRICS]
        if table == 2:
            head += ["real robot (paper; not measured): GOA / SR / TS / TOPA"]
        md.write("| " + " | ".join(head) + " |\n|" + "---|" * len(head) + "\n")
        tex.write(f"\n\\begin{{table}}[t]\\centering\\small\n\\caption{{{_tex(TABLE_TITLES[table])}}}\n")
        tex.write("\\begin{tabular}{l r " + "c" * (2 * len(METRICS)) + "}\n\\toprule\n")
        tex.write("Method & $n$ & " + " & ".join(f"{_tex(lbl)} ours" for _, lbl, _ in METRICS) + " & "
                  + " & ".join(f"{_tex(lbl)} paper" for _, lbl, _ in METRICS) + " \\\\\n\\midrule\n")
        shown = []
        for name, cell in rows:
            ours = _lookup(agg, cell, suite)
            shown.append(ours)
            n = "0" if ours is None else str(int(ours["n"]))
            cells = [_fmt(ours, k, d) for k, _, d in METRICS]
            pap = [_paper_value(paper, table, name, k) for k, _, _ in METRICS]
            pap = [p if p else "—" for p in pap]
            line = [_display_name(name, ours), n] + cells + pap
            if table == 2:
                real = [_paper_value(paper, table, name, k, "real") for k, _, _ in METRICS]
                line.append(" / ".join(real) if any(real) else "—")
            md.write("| " + " | ".join(line) + " |\n")
            tex.write(" & ".join(_tex(x) for x in line[: 2 + 2 * len(METRICS)]) + " \\\\\n")
        _write_footnotes(_footnotes(shown), md, tex)
    _render_motion_table(agg, suite, md, tex)
    return md.getvalue(), tex.getvalue()


def _motion_methods() -> list[tuple[str, str]]:
    """(display name, method) in the tables' order, each method once under its first name."""
    seen: dict[str, str] = {}
    for table in sorted(TABLE_TITLES):
        rows = [(name, cell) for (t, name), cell in TABLE_MAP.items() if t == table] + EXTRA_ROWS.get(table, [])
        for name, cell in rows:
            if cell.split == "test" and cell.group_field is None:
                seen.setdefault(cell.method, name)
    return [(name, method) for method, name in seen.items()]


def _render_motion_table(agg: pd.DataFrame, suite: str, md: io.StringIO, tex: io.StringIO) -> None:
    """Test-split SR and GOA per demonstrated motion (ours only: the paper gives no such breakdown)."""
    test = agg[(agg["suite"] == suite) & (agg["split"] == "test") & agg["group"].str.startswith("motion=")]
    if test.empty:
        return
    found = sorted(test["group"].str.removeprefix("motion=").unique(),
                   key=lambda m: (MOTION_ORDER.index(m) if m in MOTION_ORDER else len(MOTION_ORDER), m))
    title = "By demonstrated motion — test split (ours; the paper reports no per-motion numbers)"
    md.write(f"## {title}\n\n")
    md.write("SR↑ (%) and GOA↓ (°) with 95% intervals over the test cases of each motion; n: cases. Few cases "
             "give wide intervals: read them before reading a ranking.\n\n")
    head = ["Method"] + [f"{m} {x}" for m in found for x in ("n", "SR↑ (%)", "GOA↓ (°)")]
    md.write("| " + " | ".join(head) + " |\n|" + "---|" * len(head) + "\n")
    tex.write(f"\n\\begin{{table}}[t]\\centering\\small\n\\caption{{{_tex(title)}}}\n")
    tex.write("\\begin{tabular}{l " + "rcc" * len(found) + "}\n\\toprule\n")
    tex.write(" & ".join(_tex(h) for h in head) + " \\\\\n\\midrule\n")
    shown = []
    for name, method in _motion_methods():
        total = _lookup(agg, Cell(method, "test"), suite)
        line = [_display_name(name, total)]
        for m in found:
            row = _lookup(agg, Cell(method, "test", "motion", m), suite)
            line += ["0" if row is None else str(int(row["n"])), _fmt(row, "SR_pct", 2), _fmt(row, "GOA_deg", 2)]
        if all(x == "not run" for x in line[2::3]):
            continue
        shown.append(total)
        md.write("| " + " | ".join(line) + " |\n")
        tex.write(" & ".join(_tex(x) for x in line) + " \\\\\n")
    _write_footnotes(_footnotes(shown), md, tex)


def _write_footnotes(notes: list[str], md: io.StringIO, tex: io.StringIO) -> None:
    """Close a table: its marks explained under it (Markdown) and in its LaTeX footer."""
    md.write("\n" + "".join(f"{n}\n\n" for n in notes) if notes else "\n")
    tex.write("\\bottomrule\n\\end{tabular}\n")
    for n in notes:
        tex.write(f"\\par\\footnotesize {_tex(n)}\n")
    tex.write("\\end{table}\n")


def write_leaderboard(runs: str | Path, out: str | Path, suite: str | None = None, plots: bool = True) -> dict[str, Path]:
    out = Path(out)
    df = load_rows(runs)
    if df.empty:
        raise FileNotFoundError(f"no result rows (*.jsonl) under {runs}; run `h2g-bench run --method NAME` first")
    from h2g_bench.comparisons import compare, render_claims
    from h2g_bench.seed_spread import render_seed_spread, seed_spread
    from h2g_bench.training_seeds import missing_twins, render_training_seeds, training_seeds

    agg = aggregate(df)
    suites = sorted(agg["suite"].unique()) if suite is None else [suite]
    written: dict[str, Path] = {}
    atomic_write_text(out / "leaderboard.csv", csv_text(agg))
    written["csv"] = out / "leaderboard.csv"
    comps = {s: compare(df, s, seed=TABLE_SEED) for s in suites}
    atomic_write_text(out / "comparisons.csv", csv_text(pd.concat(comps.values(), ignore_index=True)))
    written["comparisons"] = out / "comparisons.csv"
    spread = seed_spread(df, reference_seed=TABLE_SEED)
    atomic_write_text(out / "seeds.csv", csv_text(spread))
    written["seeds"] = out / "seeds.csv"
    retrained = {s: training_seeds(df, s, TABLE_SEED, at_seed0=comps[s]) for s in suites}
    atomic_write_text(out / "training_seeds.csv", csv_text(pd.concat(retrained.values(), ignore_index=True)))
    written["training_seeds"] = out / "training_seeds.csv"
    for s in suites:
        md, tex = render_tables(agg, s)
        claims_md, claims_tex = render_claims(comps[s], s)
        md, tex = md + "\n" + claims_md, tex + "\n" + claims_tex
        seeds_md, seeds_tex = render_seed_spread(spread[spread["suite"] == s])
        if seeds_md:
            md, tex = md + "\n" + seeds_md, tex + seeds_tex
        train_md, train_tex = render_training_seeds(retrained[s], missing_twins(df, s, TABLE_SEED))
        if train_md:
            md, tex = md + "\n" + train_md, tex + train_tex
        suffix = "" if len(suites) == 1 else f"_{s}"
        atomic_write_text(out / f"tables{suffix}.md", md)
        atomic_write_text(out / f"tables{suffix}.tex", tex)
        written[f"md{suffix}"] = out / f"tables{suffix}.md"
        written[f"tex{suffix}"] = out / f"tables{suffix}.tex"
        if plots:
            written.update(write_plots(agg, s, out))
    return written


def write_plots(agg: pd.DataFrame, suite: str, out: Path) -> dict[str, Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    test = agg[(agg["suite"] == suite) & (agg["split"] == "test") & (agg["group"] == "all")].sort_values("method")
    if test.empty:
        return {}
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.8))
    for ax, (key, label, _) in zip(axes, METRICS):
        base = _base(key)
        v = test[key].to_numpy(float)
        lo = v - test[f"{base}_low"].to_numpy(float)
        hi = test[f"{base}_high"].to_numpy(float) - v
        ax.bar(range(len(v)), v, yerr=[lo, hi], capsize=3, color="#4c72b0")
        ax.set_xticks(range(len(v)), test["method"], rotation=45, ha="right", fontsize=8)
        ax.set_title(label)
    fig.suptitle(f"h2g-bench, suite {suite}, test split (95% intervals)")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
    plt.close(fig)
    path = out / f"metrics_{suite}.png"
    atomic_write_bytes(path, buf.getvalue())
    return {f"png_{suite}": path}


def summary_table(rows: list[dict[str, Any]]) -> str:
    """A terse text table for the end of `h2g-bench run`."""
    # the same order as the leaderboard, so the bootstrap intervals do not depend on worker timing
    df = pd.DataFrame(rows).sort_values("episode_id").reset_index(drop=True)
    s = summarize(df)
    return (f"n={s['n']} (ok {s['n_ok']}, not executed to the end {s['n_error']}: {s['statuses']})\n"
            f"  SR   {s['SR_pct']:.2f}%  [{s['SR_low']:.2f}, {s['SR_high']:.2f}]\n"
            f"  GOA  {s['GOA_deg']:.2f}°  [{s['GOA_low']:.2f}, {s['GOA_high']:.2f}]  (n={s['GOA_n']})\n"
            f"  TS   {s['TS']:.4f}  [{s['TS_low']:.4f}, {s['TS_high']:.4f}]\n"
            f"  TOPA {s['TOPA_deg']:.2f}°  [{s['TOPA_low']:.2f}, {s['TOPA_high']:.2f}]")

