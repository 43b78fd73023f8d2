"""``h2g-bench report``: the results as a static HTML site (no server; open ``index.html``).

One page from the same rows the leaderboard CSV and the paper tables come from (``leaderboard``):
every evaluated split's leaderboard, sortable by any column, each metric with its 95 % interval;
the breakdowns (by motion, object category, demonstrator, viewpoint); plots; the paper's Tables 2–8
beside ours (the Markdown of ``tables.md``); and per method a small gallery of rendered episodes, a
success and a failure, each replayed with its row's seeds and settings (``render.render_replay``) and
captioned with what the replay measured beside what the row recorded.

Templating is Jinja2, the paper tables go through Python-Markdown and the plots are Matplotlib SVGs
(the ``site`` extra); sorting is a few lines of script in the page, which also honours
``index.html#sort=<table>:<column>:<asc|desc>`` so a test (or a link) can ask for an order.
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from h2g_bench.data.io import atomic_write_bytes, atomic_write_text
from h2g_bench.leaderboard import METRICS, _base, aggregate, load_rows, render_tables, summarize

SITE_EXTRA = "pip install 'h2g-bench[site]'  (Jinja2 and Markdown)"
BREAKDOWNS = (("test", "motion"), ("test", "category"), ("hand-scale", "demonstrator"), ("viewpoint", "viewpoint"))
GALLERY_SPLIT = "test"


class SiteError(RuntimeError):
    """The site cannot be built as asked (missing rows, a missing optional package); says what to do."""


@dataclass
class GalleryItem:
    method: str
    episode_id: str
    video: str  # path relative to the site folder
    row: dict[str, Any]
    replay: dict[str, Any] = field(default_factory=dict)

    @property
    def agrees(self) -> bool:
        """The replay reached the row's outcome (success and status)."""
        return bool(self.replay.get("success")) == bool(self.row.get("success")) and (
            self.replay.get("status", self.row.get("status")) == self.row.get("status"))


def _cell(row: pd.Series, key: str, digits: int) -> dict[str, Any]:
    v = float(row[key])
    base = _base(key)
    lo, hi = float(row[f"{base}_low"]), float(row[f"{base}_high"])
    if not np.isfinite(v):
        return {"text": "–", "sort": ""}
    return {"text": f"{v:.{digits}f}", "ci": f"[{lo:.{digits}f}, {hi:.{digits}f}]", "sort": f"{v:.6g}"}


def leaderboard_tables(agg: pd.DataFrame, suite: str, group: str = "all") -> list[dict[str, Any]]:
    """One table per split: a row per method (and checkpoint/seed variant) with its metrics."""
    out = []
    sub = agg[(agg["suite"] == suite) & (agg["group"] == group)]
    for split in sorted(sub["split"].unique(), key=lambda s: (s != "test", s)):
        rows = []
        for _, r in sub[sub["split"] == split].sort_values("SR_pct", ascending=False).iterrows():
            rows.append({
                "method": r["method"], "privileged": bool(r["privileged"]) if not isinstance(r["privileged"], str)
                else True, "seed": int(r["seed"]), "checkpoint": r["checkpoint_hash"] or "—", "n": int(r["n"]),
                "metrics": [_cell(r, key, digits) for key, _, digits in METRICS],
                "plan_s": {"text": f"{r['plan_s_mean']:.2f}", "sort": f"{r['plan_s_mean']:.6g}"}
                if np.isfinite(r["plan_s_mean"]) else {"text": "–", "sort": ""},
                "statuses": r["statuses"],
            })
        out.append({"id": f"lb-{split}", "split": split, "rows": rows})
    return out


def breakdown_tables(df: pd.DataFrame, suite: str) -> list[dict[str, Any]]:
    """SR [interval] (n) per method and per value of a field: by motion and object category on the
    test split, by demonstrator on hand-scale, by viewpoint on viewpoint."""
    out = []
    for split, fld in BREAKDOWNS:
        g = df[(df["suite"] == suite) & (df["split"] == split)]
        if g.empty or fld not in g:
            continue
        values = sorted(str(v) for v in g[fld].dropna().unique())
        rows = []
        for method, gm in g.groupby("method", sort=True):
            cells = []
            for v in values:
                gv = gm[gm[fld].astype(str) == v]
                if gv.empty:
                    cells.append({"text": "–", "sort": ""})
                    continue
                s = summarize(gv)
                cells.append({"text": f"{s['SR_pct']:.1f}", "ci": f"[{s['SR_low']:.1f}, {s['SR_high']:.1f}] n={s['n']}",
                              "sort": f"{s['SR_pct']:.6g}"})
            rows.append({"method": method, "cells": cells})
        out.append({"id": f"bd-{split}-{fld}", "split": split, "field": fld, "columns": values, "rows": rows})
    return out


def _svg(fig) -> str:
    buf = io.StringIO()
    fig.savefig(buf, format="svg", metadata={"Date": None})
    import matplotlib.pyplot as plt

    plt.close(fig)
    text = buf.getvalue()
    return text[text.index("<svg"):]  # inline: drop the XML prolog and doctype


def plots(agg: pd.DataFrame, df: pd.DataFrame, suite: str) -> list[dict[str, str]]:
    """SVG plots: every metric with intervals per method on the test split; SR per motion."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = []
    test = agg[(agg["suite"] == suite) & (agg["split"] == "test") & (agg["group"] == "all")]
    test = test.sort_values("SR_pct", ascending=False).drop_duplicates("method")
    if not test.empty:
        fig, axes = plt.subplots(1, 4, figsize=(15, 4))
        for ax, (key, label, _) in zip(axes, METRICS):
            base = _base(key)
            v = test[key].to_numpy(float)
            err = [v - test[f"{base}_low"].to_numpy(float), test[f"{base}_high"].to_numpy(float) - v]
            ax.bar(range(len(v)), v, yerr=err, capsize=2, color="#4c72b0")
            ax.set_xticks(range(len(v)), test["method"], rotation=60, ha="right", fontsize=7)
            ax.set_title(label, fontsize=10)
        fig.suptitle(f"suite {suite}, test split, 95 % intervals", fontsize=10)
        fig.tight_layout()
        out.append({"title": "Metrics on the test split", "svg": _svg(fig)})
    g = df[(df["suite"] == suite) & (df["split"] == "test")]
    if not g.empty and "motion" in g:
        methods = list(test["method"]) or sorted(g["method"].unique())
        motions = sorted(g["motion"].dropna().unique())
        fig, ax = plt.subplots(figsize=(15, 3.6))
        width = 0.8 / max(1, len(motions))
        for k, mo in enumerate(motions):
            vals = []
            for m in methods:
                gm = g[(g["method"] == m) & (g["motion"] == mo)]
                vals.append(100 * gm["success"].fillna(False).astype(bool).mean() if len(gm) else np.nan)
            ax.bar(np.arange(len(methods)) + k * width, vals, width, label=mo)
        ax.set_xticks(np.arange(len(methods)) + 0.4 - width / 2, methods, rotation=60, ha="right", fontsize=7)
        ax.set_ylabel("SR (%)")
        ax.legend(fontsize=8)
        fig.tight_layout()
        out.append({"title": "SR by demonstrated motion (test split)", "svg": _svg(fig)})
    return out


def _registered(label: str) -> str | None:
    """The registered method a row's name belongs to: itself, or for a labelled run (``cosmoh2g-ddim10``:
    the method with inference settings) the longest registered name it starts with."""
    from h2g_bench.registry import available_methods

    names = available_methods()
    if label in names:
        return label
    cands = [n for n in names if label.startswith(n + "-")]
    return max(cands, key=len) if cands else None


def _pick_examples(g: pd.DataFrame, per_method: int) -> list[dict[str, Any]]:
    """Up to ``per_method`` rows: alternately a success and a failure, in episode order."""
    g = g.sort_values("episode_id")
    succ = [r for _, r in g[g["success"].fillna(False).astype(bool)].iterrows()]
    fail = [r for _, r in g[~g["success"].fillna(False).astype(bool)].iterrows()]
    picked: list[dict[str, Any]] = []
    while len(picked) < per_method and (succ or fail):
        for pool in (succ, fail):
            if pool and len(picked) < per_method:
                picked.append(pool.pop(0).to_dict())
    return picked


def gallery(df: pd.DataFrame, suite: str, out: Path, dataset: Any, per_method: int, camera: str,
            progress: bool = True) -> tuple[list[GalleryItem], list[str]]:
    """Rendered episodes per method (test split), each replayed as its row ran; reuses a video already
    in ``out`` for the same row (method, weights, settings, episode, seed). Returns the items and notes
    on what was left out and why."""
    from tqdm import tqdm

    from h2g_bench.registry import get_method_class, make_method
    from h2g_bench.render import has_ffmpeg, render_replay
    from h2g_bench.runner import checkpoint_hash_of

    ext = ".mp4" if has_ffmpeg() else ".gif"
    items, notes = [], []
    g_all = df[(df["suite"] == suite) & (df["split"] == GALLERY_SPLIT)]
    jobs = []
    for method, g in g_all.groupby("method", sort=True):
        name = _registered(str(method))
        if name is None:
            notes.append(f"{method}: no installed method of that name; no gallery")
            continue
        for row in _pick_examples(g, per_method):
            if row["episode_id"] not in dataset.rows:
                notes.append(f"{method}: episode {row['episode_id']} is not in {dataset.root}; left out")
                continue
            jobs.append((method, name, row))
    weights: dict[tuple[str, str], str] = {}
    for method, name, row in tqdm(jobs, desc="rendering the gallery", unit="episode", disable=not progress):
        settings = row.get("settings") if isinstance(row.get("settings"), dict) else {}
        key = (name, json.dumps(settings, sort_keys=True))
        if key not in weights:
            weights[key] = checkpoint_hash_of(make_method(name, **settings))
        checkpoint = None
        if (row.get("checkpoint_hash") or "") != weights[key]:
            # rows of other shipped weights (a training-seed twin) replay from the folder that holds them
            find = getattr(get_method_class(name), "shipped_with_hash", None)
            checkpoint = find(row.get("checkpoint_hash") or "") if find else None
            if checkpoint is None:
                notes.append(f"{method}: the rows come from weights {row.get('checkpoint_hash')!r}, the installed "
                             f"method has {weights[key]!r} and ships no checkpoint with those; no gallery")
                continue
        ident = json.dumps([method, row.get("checkpoint_hash"), settings, row["episode_id"], int(row["seed"])])
        rel = f"gallery/{method}/{row['episode_id']}-{hashlib.sha256(ident.encode()).hexdigest()[:8]}{ext}"
        meta_path = out / (rel + ".json")
        if meta_path.exists() and (out / rel).exists():
            replay = json.loads(meta_path.read_text())
        else:
            _, replay = render_replay(dataset, row["episode_id"], name, out / rel, camera=camera,
                                      checkpoint=None if checkpoint is None else str(checkpoint),
                                      seed=int(row["seed"]), settings=settings)
            replay = {k: v for k, v in replay.items() if isinstance(v, (bool, int, float, str))}
            atomic_write_text(meta_path, json.dumps(replay, sort_keys=True))
        items.append(GalleryItem(str(method), row["episode_id"], rel, row, replay))
    return items, notes


def write_site(runs: str | Path, out: str | Path, *, suite: str = "mini", dataset: Any = None, gallery_per_method: int = 2,
               camera: str = "third_person", progress: bool = True) -> Path:
    """Build the site into ``out`` and return its ``index.html``. ``dataset`` (a Dataset of ``suite``) is
    needed for the gallery only; without it, or with ``gallery_per_method=0``, there is none."""
    try:
        import jinja2
        import markdown
    except ImportError as e:
        raise SiteError(f"h2g-bench report needs {e.name}: {SITE_EXTRA}") from e
    out = Path(out)
    df = load_rows(runs)
    if df.empty or suite not in set(df["suite"]):
        raise SiteError(f"no result rows of suite '{suite}' under {runs}; run `h2g-bench run --method NAME` first")
    agg = aggregate(df)
    tables_md, _ = render_tables(agg, suite)
    items, notes = ([], ["no gallery (--gallery 0)"]) if gallery_per_method <= 0 else (
        ([], ["no gallery: the suite's dataset is not available here (generate it, or pass --dataset)"])
        if dataset is None else gallery(df, suite, out, dataset, gallery_per_method, camera, progress))
    by_method: dict[str, list[GalleryItem]] = {}
    for it in items:
        by_method.setdefault(it.method, []).append(it)
    # the templates' folder beside this module (as for the stylesheet below)
    templates = Path(__file__).parent / "resources" / "site"
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(templates),
                             autoescape=jinja2.select_autoescape(["html", "j2"]), undefined=jinja2.StrictUndefined)
    from h2g_bench import __version__
    from h2g_bench.vcs import code_commit

    html = env.get_template("index.html.j2").render(
        suite=suite, version=__version__, commit=code_commit(), n_rows=len(df),
        metrics=[label for _, label, _ in METRICS],
        leaderboards=leaderboard_tables(agg, suite), breakdowns=breakdown_tables(df, suite),
        plots=plots(agg, df, suite), paper_tables=markdown.markdown(tables_md, extensions=["tables"]),
        gallery=by_method, gallery_notes=notes)
    atomic_write_text(out / "index.html", html)
    css = (templates / "style.css").read_bytes()
    atomic_write_bytes(out / "style.css", css)
    return out / "index.html"


__all__ = ["SiteError", "breakdown_tables", "gallery", "leaderboard_tables", "plots", "write_site"]
