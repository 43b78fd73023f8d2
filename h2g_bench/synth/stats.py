"""Dataset statistics: counts, category mix, pair similarity and rotation range (paper Fig. 2)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

from h2g_bench.data.io import Dataset, atomic_write_bytes
from h2g_bench.synth.objects import CATEGORY_SHARES

ROTATION_BINS = np.arange(0, 200, 20)  # degrees; the last bin, 160–180°, also holds 180° exactly


def dataset_stats(ds: Dataset) -> tuple[str, dict[str, Any]]:
    rows = list(ds.rows.values())
    objects = {r["object_id"]: r["category"] for r in rows}
    n_obj = len(objects)
    cat = {c: sum(1 for v in objects.values() if v == c) for c in CATEGORY_SHARES}
    sim = np.array([float(r["pair_similarity"]) for r in rows])
    rot = np.array([float(r["rotation_deg"]) for r in rows])
    splits = {s: sum(1 for r in rows if r["split"] == s) for s in sorted({r["split"] for r in rows})}
    grasp = {}
    for r in rows:
        grasp[r["grasp_type"]] = grasp.get(r["grasp_type"], 0) + 1
    stats = {
        "episodes": len(rows), "objects": n_obj, "splits": splits,
        "flagged": sum(1 for r in rows if r["flagged"] == "1"),
        "category_pct": {c: round(100 * cat[c] / max(n_obj, 1), 2) for c in cat},
        "category_pct_paper": {c: round(100 * v, 2) for c, v in CATEGORY_SHARES.items()},
        "pair_similarity": {"mean": float(sim.mean()), "median": float(np.median(sim)), "min": float(sim.min()),
                            "paper_mean": 0.957, "paper_median": 0.958} if len(sim) else {},
        "rotation_deg": {"mean": float(rot.mean()), "median": float(np.median(rot)),
                         "share_over_90": float(np.mean(rot > 90))} if len(rot) else {},
        "grasp_types": dict(sorted(grasp.items())),
        **_task_stats(ds, rows),
        "rejections": ds.meta.get("rejections", {}),
        "planned": _planned(ds),
    }
    lines = [f"dataset {ds.name} ({ds.root})", f"  episodes {len(rows)}, objects {n_obj}, splits {splits}",
             f"  flagged (oracle replay failed, training only): {stats['flagged']}",
             *([("  slots filled (episodes / planned): " + ", ".join(
                 f"{k} {splits.get(k, 0)}/{v}" for k, v in stats["planned"].items()))] if stats["planned"] else []),
             "  categories (ours vs paper, % of objects): " + ", ".join(
                 f"{c} {stats['category_pct'][c]:.1f}/{stats['category_pct_paper'][c]:.1f}" for c in cat)]
    if len(sim):
        lines.append(f"  pair similarity: mean {sim.mean():.4f}, median {np.median(sim):.4f} (paper 0.957 / 0.958)")
        hist, edges = np.histogram(sim, bins=np.linspace(0.9, 1.0, 11))
        lines.append("  similarity histogram: " + " ".join(f"{e:.2f}:{h}" for e, h in zip(edges[:-1], hist)))
    if len(rot):
        hist, edges = np.histogram(rot, bins=ROTATION_BINS)
        lines.append(f"  object rotation start→end (deg): mean {rot.mean():.1f}, median {np.median(rot):.1f}")
        lines.append("  rotation histogram: " + " ".join(f"{int(e)}-{int(e) + 20}:{h}" for e, h in zip(edges[:-1], hist)))
        for motion, h in stats["rotation_histogram_by_motion"].items():
            lines.append(f"  rotation histogram, {motion}: "
                         + " ".join(f"{int(e)}-{int(e) + 20}:{n}" for e, n in zip(ROTATION_BINS[:-1], h)))
    lines.append(f"  grasp types: {stats['grasp_types']}")
    for split, mix in stats["motion_pct"].items():
        lines.append(f"  motions, {split}: " + ", ".join(f"{k} {v:.1f} %" for k, v in mix.items()))
    for split, d in stats["displacement_m"].items():
        lines.append(f"  start→target displacement, {split}: min {d['min']:.3f}, median {d['median']:.3f}, "
                     f"max {d['max']:.3f} m; within the success radius {d['radius']:.3f} m (a no-op passes): "
                     f"{d['within_radius']} of {d['n']}")
    return "\n".join(lines), stats


def _task_stats(ds: Dataset, rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per split: % of episodes per demonstrated motion (flips are the paper's subject), and how far each
    target lies from the start (the object origin, as SR measures it) with how many lie within the
    success radius, where doing nothing succeeds. Reads three members of each episode file."""
    import json

    from h2g_bench.metrics import SR_FRACTION, TABLE_WIDTH

    radius = SR_FRACTION * TABLE_WIDTH
    dist: dict[str, list[float]] = {}
    motions: dict[str, list[str]] = {}
    rotation: dict[str, list[float]] = {}
    for r in rows:
        with np.load(ds.episode_path(r["episode_id"])) as z:
            # the true poses (revision 4 stores the Demo's tracked ones beside them)
            end, start = (z[f"truth/{k}"] if f"truth/{k}" in z.files else z[k]
                          for k in ("object_pose_end", "object_pose_start"))
            d = float(np.linalg.norm(end[:3, 3] - start[:3, 3]))
            extra = json.loads(str(z["__extra__"].reshape(-1)[0])) if "__extra__" in z.files else {}
        dist.setdefault(r["split"], []).append(d)
        motions.setdefault(r["split"], []).append(str(extra.get("motion", "recorded")))
        rotation.setdefault(str(extra.get("motion", "recorded")), []).append(float(r["rotation_deg"]))
    return {
        # per motion, episodes per 20° of object rotation start → end (0–20°, …, 160–180°): how far a
        # flip really turns the object (paper Fig. 2's rotation range)
        "rotation_histogram_by_motion": {m: np.histogram(v, bins=ROTATION_BINS)[0].tolist()
                                         for m, v in sorted(rotation.items())},
        "motion_pct": {s: {m: round(100 * v.count(m) / len(v), 2) for m in sorted(set(v))}
                       for s, v in sorted(motions.items())},
        "displacement_m": {s: {"n": len(v), "min": float(np.min(v)), "median": float(np.median(v)),
                               "max": float(np.max(v)), "radius": radius,
                               "within_radius": int(np.sum(np.asarray(v) <= radius))}
                           for s, v in sorted(dist.items())},
    }


def _planned(ds: Dataset) -> dict[str, int]:
    """Planned cases per split for a generated suite (empty for imported data)."""
    from h2g_bench.synth.suites import SUITES, plan_units

    suite, seed = ds.meta.get("suite"), (ds.meta.get("generator") or {}).get("seed")
    if suite not in SUITES or seed is None:
        return {}
    planned: dict[str, int] = {}
    for u in plan_units(SUITES[suite], int(seed)):
        for slot in u.slots:
            planned[slot.split] = planned.get(slot.split, 0) + 1
    return dict(sorted(planned.items()))


def write_stats_png(ds: Dataset, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(ds.rows.values())
    sim = [float(r["pair_similarity"]) for r in rows]
    rot = [float(r["rotation_deg"]) for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    ax[0].hist(sim, bins=np.linspace(0.9, 1.0, 21), color="#4c72b0")
    ax[0].axvline(0.957, color="k", ls="--", label="paper mean 0.957")
    ax[0].set_title("pair trajectory similarity (retained pairs)")
    ax[0].legend()
    ax[1].hist(rot, bins=np.arange(0, 190, 10), color="#dd8452")
    ax[1].set_title("object rotation, start → end (deg)")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
