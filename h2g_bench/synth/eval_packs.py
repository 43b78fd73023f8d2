"""Committed evaluation splits: one test set for everyone, without generating it.

A suite's evaluation splits (``test``, ``hand-scale``, ``viewpoint``) with their object meshes can be
committed to the repository as an *eval pack* (``data/eval/<suite>-<revision tag>-seed<seed>/``, a
dataset folder holding only those splits, its episode files the generator's own bytes). Evaluating
on an evaluation split then needs no generation: ``h2g-bench run`` and ``gym.make`` use the pack when
the suite is not generated here (``synth.suites.eval_dataset``). Two users scoring the pack score the same
bytes; a suite generated here is compared with the pack and a difference is reported
(:func:`compare_with_pack`), never silently taken for the committed test set.

Integrity: the pack's ``content_hash`` (manifest and meshes; each episode's sha256 is in the
manifest, and evaluation checks every file against it) must equal the hash recorded in
:data:`PACK_HASHES` — a pack edited or replaced without changing the code is refused. Its
``dataset.json`` also records the full suite's content hash and the hashes of every split
(``train`` included), so a checkpoint's staleness check works on the pack too.

``python tools/pack_eval_splits.py --suite mini`` writes a pack from the generated suite and prints the
line to add to :data:`PACK_HASHES`.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from h2g_bench.data.io import Dataset, atomic_write_json, dataset_hash, split_hash, write_manifest
from h2g_bench.data.schema import DatasetError

EVAL_SPLITS = ("test", "hand-scale", "viewpoint")
# Expected content hash of every committed pack (its folder name → hash).
PACK_HASHES: dict[str, str] = {
    # the smoke suite's (tests and quick trials), on revisions 3, 4 and 5
    "smoke-g3-seed0": "02c8f5c6c7a551955a9cb638f01e19c7b34d5dab38dfc0a4a5b47fc264013be1",
    "smoke-g4-seed0": "437032101bbbdeaf3da5d01ded2e12d7ddd03915b16cfa7ebfd542157c636ea6",
    "smoke-g5-seed0": "27cd39bf2343d6fc398513fbb9393ea05257afba4167b1b716ca839e9d86b95f",
    # the default suite's, revision 4 (its evaluation splits: 302 cases)
    "mini-g4-seed0": "2661943b197ba50157af4d8b28c8576dd6ed48310e27cbd9f535f28e41b8d33f",
    # revision 5 (listed 2026-12-21; served with --data-revision 5, the default's after its rebuild)
    "mini-g5-seed0": "80d6301433526b205cd3db2f0729a5685b7d4395d5a63ed172e0971c3cdc1b09",
}


# For a suite with no committed pack yet: the evaluation episodes its committed leaderboard rows
# (leaderboard/runs/<suite>) scored, as data.io.split_hash over (episode_id, episode_sha256) of the
# unflagged episodes (a run skips flagged ones). A suite generated elsewhere than on the rows' numeric
# platform has other bytes (h2g_bench.numeric_platform); without this, its rows would sit beside the
# leaderboard's as if they scored the same test set.
SCORED_SPLITS: dict[str, dict[str, str]] = {
    "mini-g3-seed0": {"test": "7133e3aa852dd9af4e31d3d5c4de1ea0d48b302754bad9539f863726ab5fa098",
                      "hand-scale": "dfbe0089ea727a61ec5fc225380d35fd40a280007b6d606a3160c23c1975c029",
                      "viewpoint": "3f75a7a816fbac4e2bbdcbbb7331a800916646d29b111aeda01a393d33043ddb"},
}


def scored_split_hash(ds: Dataset, split: str) -> str:
    """The identity of the episodes a run of ``split`` scores (flagged ones excluded), as rows give it."""
    return split_hash((i, ds.rows[i]["sha256"]) for i in ds.episode_ids(split, include_flagged=False))


def packs_dir() -> Path:
    """``data/eval`` of the source tree (or ``$H2G_BENCH_EVAL_PACKS``); a wheel install has none."""
    env = os.environ.get("H2G_BENCH_EVAL_PACKS")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "data" / "eval"


def copy_episodes(src: Dataset, rows: list[dict], out: Path, objects: list[str] | None = None) -> None:
    """The episode files of ``rows`` (byte for byte) and the folders of their objects (or of ``objects``),
    from ``src`` into ``out``."""
    for r in rows:
        dst = out / r["file"]
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src.episode_path(r["episode_id"]), dst)
    for obj in sorted({r["object_id"] for r in rows} if objects is None else objects):
        shutil.copytree(src.mesh_path(obj).parent, out / "objects" / obj, dirs_exist_ok=True)


def _platform(meta: dict) -> str:
    return str(meta.get("numeric_platform", "an unrecorded platform"))


def write_pack(source: str | Path, out: str | Path) -> str:
    """Copy the evaluation splits of the dataset at ``source`` (episode files byte for byte, their
    object meshes) into a pack folder ``out``; return the pack's content hash."""
    src = Dataset(source)
    out = Path(out)
    if out.exists():
        shutil.rmtree(out)
    rows = [r for r in src.rows.values() if r["split"] in EVAL_SPLITS]
    if not rows:
        raise DatasetError(src.root / "manifest.csv", "split", f"no episodes of {', '.join(EVAL_SPLITS)}")
    copy_episodes(src, rows, out)
    write_manifest(out / "manifest.csv", rows)
    meta = {k: v for k, v in src.meta.items() if k not in ("content_hash", "counts")}
    meta.update(eval_pack=True, source_content_hash=src.hash,
                split_hashes={s: src.split_hash(s) for s in src.splits()},
                counts={s: len(src.episode_ids(s)) for s in EVAL_SPLITS},
                content_hash=dataset_hash(out))  # manifest and meshes; dataset.json is not part of it
    atomic_write_json(out / "dataset.json", meta)
    return meta["content_hash"]


def committed_pack(name: str) -> Path | None:
    """The committed pack ``name``, verified against :data:`PACK_HASHES`; None when there is none."""
    root = packs_dir() / name
    if not (root / "dataset.json").exists():
        return None
    expected = PACK_HASHES.get(name)
    if expected is None:
        raise DatasetError(root, None, f"eval pack '{name}' is not listed in h2g_bench.synth.eval_packs.PACK_HASHES; "
                                       "a pack is used only with the hash the code expects")
    actual = dataset_hash(root)
    recorded = json.loads((root / "dataset.json").read_text()).get("content_hash")
    if actual != expected or recorded != expected:
        raise DatasetError(root, "content_hash", f"eval pack '{name}' hashes to {actual[:16]}… (recorded "
                                                 f"{str(recorded)[:16]}…), the code expects {expected[:16]}…: "
                                                 "it was changed; restore it with git")
    return root


def with_committed_eval_splits(root: str | Path, name: str, out: str | Path) -> Path:
    """The dataset at ``root`` with its evaluation splits replaced by the committed pack ``name``'s bytes,
    written to ``out`` (reused while both inputs are unchanged); ``root`` itself where they already agree
    or there is no pack.

    Why: on another numeric platform a regenerated suite's test episodes are other bytes, so anything
    measured on them (a threshold, a score) is measured on another test set. Training on the splits
    generated here and evaluating on the committed ones is what the benchmark means on every machine.
    """
    pack = committed_pack(name)
    src = Dataset(root)
    if pack is None:
        return src.root
    packed = Dataset(pack)
    if all(s in src.splits() and src.split_hash(s) == packed.split_hash(s) for s in EVAL_SPLITS):
        return src.root
    out = Path(out)
    stamp = {"generated": src.hash, "pack": packed.hash}
    if (out / "dataset.json").exists() and json.loads((out / "dataset.json").read_text()).get("overlay_of") == stamp:
        return out
    tmp = out.with_name(out.name + ".tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    keep = [r for r in src.rows.values() if r["split"] not in EVAL_SPLITS]
    copy_episodes(src, keep, tmp)
    copy_episodes(packed, list(packed.rows.values()), tmp)
    rows = keep + list(packed.rows.values())
    write_manifest(tmp / "manifest.csv", rows)
    meta = {**src.meta, "overlay_of": stamp,
            "counts": {**src.meta.get("counts", {}), **{s: len(packed.episode_ids(s)) for s in EVAL_SPLITS},
                       "episodes": len(rows)},
            "content_hash": dataset_hash(tmp)}
    atomic_write_json(tmp / "dataset.json", meta)
    if out.exists():
        shutil.rmtree(out)
    tmp.rename(out)
    return out


def compare_with_pack(root: str | Path, name: str, splits: tuple[str, ...] = EVAL_SPLITS) -> list[str]:
    """For a suite generated here: those of ``splits`` whose episodes differ from the committed pack
    ``name`` (another CPU or library version can change the bytes), as lines to report; without a
    pack, those that differ from what the committed leaderboard scored (:data:`SCORED_SPLITS`)."""
    pack = committed_pack(name)
    here = Dataset(root)
    present = [s for s in splits if s in EVAL_SPLITS and s in here.splits()]
    if pack is None:
        scored = SCORED_SPLITS.get(name, {})
        got = {s: scored_split_hash(here, s) for s in present if s in scored}
        return [f"the '{s}' split generated here (on {_platform(here.meta)}) is not the one the committed "
                f"leaderboard scored ({scored[s][:12]}…, here {h[:12]}…); rows on the two are not comparable — "
                "this machine computes other bits (docs/design.md, 'Bit for bit, on which machines')"
                for s, h in got.items() if h != scored[s]]
    pack_meta = json.loads((pack / "dataset.json").read_text())
    committed = pack_meta["split_hashes"]
    where = f"generated here on {_platform(here.meta)}, the pack on {_platform(pack_meta)}"
    return [f"the '{s}' split generated here (hash {here.split_hash(s)[:12]}…) differs from the committed one "
            f"({committed.get(s, '')[:12]}…, {pack}; {where}); results on the two are not comparable — the "
            "committed split is the benchmark's test set"
            for s in present if here.split_hash(s) != committed.get(s)]


__all__ = ["EVAL_SPLITS", "PACK_HASHES", "SCORED_SPLITS", "committed_pack", "compare_with_pack", "copy_episodes",
           "packs_dir", "scored_split_hash", "with_committed_eval_splits", "write_pack"]
