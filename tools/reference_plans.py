"""Record, then compare, what every learned method does: the plans of its shipped checkpoint, its
presets and what a few steps of tiny training produce. A refactor of the methods' code runs
``record`` on the code before it and ``compare`` on the code after it; every difference is printed.

    python tools/reference_plans.py record /tmp/ref-plans      # on the old code
    python tools/reference_plans.py compare /tmp/ref-plans     # on the new code

Per method, ``record`` writes ``<name>.npz`` (the plan arrays of each smoke test episode, from the
shipped checkpoint with the method's own sampler and with DDIM-10, and the plan of the tiny trained
model) and ``<name>.json`` (checkpoint hash, configs of the three presets, hash of the tiny model).
``compare`` reads configs through the current config class's ``from_legacy`` when it has one, so a
config whose fields were renamed or dropped compares by meaning.

The smoke suite is the tests' (``$H2G_BENCH_TEST_CACHE``, default ``.cache/test-cache``).
"""

from __future__ import annotations

import h2g_bench  # noqa: F401  (first: it pins the reference SIMD kernels before NumPy loads)

# isort: split
import argparse
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
os.environ.setdefault("H2G_BENCH_TEST_CACHE", str(ROOT / ".cache" / "test-cache"))
os.environ.setdefault("H2G_BENCH_CACHE", os.environ["H2G_BENCH_TEST_CACHE"])

from h2g_bench.data.io import Dataset  # noqa: E402
from h2g_bench.registry import available_methods, get_method_class, make_method  # noqa: E402
from h2g_bench.synth.suites import ensure_suite  # noqa: E402

PLAN_ARRAYS = ("poses", "timestamps", "closed", "grasp_pose", "width")
TINY_STEPS = 8  # per network: enough to move every weight, seconds per method


def learned_methods() -> list[str]:
    return [n for n in available_methods() if getattr(get_method_class(n), "learned", False)
            and get_method_class(n).__module__.startswith("h2g_bench.methods.")]


def plan_arrays(m: Any, demo: Any, prefix: str, **kw: Any) -> dict[str, np.ndarray]:
    p = m.plan(demo, rng=np.random.default_rng(0), **kw)
    out = {f"{prefix}/{k}": np.asarray(getattr(p, k)) for k in PLAN_ARRAYS if getattr(p, k) is not None}
    out[f"{prefix}/arm"] = np.asarray(p.arm)
    return out


def tiny_overrides(cls: type) -> dict[str, int]:
    """A few training steps for every network, under whatever the step fields are called."""
    names = {f for f in cls.make_config("tiny").to_json() if f == "steps" or f.startswith("steps_")}
    return dict.fromkeys(names, TINY_STEPS)


def record_method(name: str, smoke: Dataset, episodes: list[str]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    cls = get_method_class(name)
    m = make_method(name)
    arrays: dict[str, np.ndarray] = {}
    for eid in episodes:
        arrays.update(plan_arrays(m, smoke.demo(eid), f"shipped/{eid}"))
        arrays.update(plan_arrays(m, smoke.demo(eid), f"ddim10/{eid}", sampler="ddim", steps=10))
    meta: dict[str, Any] = {"checkpoint_hash": m.checkpoint_hash(), "shipped_config": m.config.to_json(),
                            "presets": {p: cls.make_config(p).to_json() for p in ("cpu", "paper", "tiny")}}
    tiny = cls(cls.make_config("tiny", **tiny_overrides(cls)))
    with tempfile.TemporaryDirectory() as work:
        tiny.fit([smoke.load(i) for i in smoke.episode_ids("train")[:2]], workdir=Path(work), resume=False,
                 progress=False)
    meta["tiny_hash"] = tiny.checkpoint_hash()
    arrays.update(plan_arrays(tiny, smoke.demo(episodes[0]), "tiny"))
    return arrays, meta


def as_current(cls: type, cfg: dict[str, Any]) -> dict[str, Any]:
    """A recorded config read by today's config class (its legacy conversion, where it has one)."""
    conf = cls.config_class
    return (conf.from_legacy(cfg) if hasattr(conf, "from_legacy") else conf.from_json(cfg)).to_json()


def compare_method(name: str, ref: Path, smoke: Dataset) -> list[str]:
    cls = get_method_class(name)
    want = dict(np.load(ref / f"{name}.npz"))
    meta = json.loads((ref / f"{name}.json").read_text())
    episodes = sorted({k.split("/")[1] for k in want if k.startswith("shipped/")})
    got, gmeta = record_method(name, smoke, episodes)
    bad = []
    for k in sorted(set(want) | set(got)):
        if k not in want or k not in got or want[k].shape != got[k].shape or not np.array_equal(want[k], got[k]):
            bad.append(f"{name}: {k} differs")
    for k in ("checkpoint_hash", "tiny_hash"):
        if meta[k] != gmeta[k]:
            bad.append(f"{name}: {k} {meta[k]} -> {gmeta[k]}")
    if as_current(cls, meta["shipped_config"]) != gmeta["shipped_config"]:
        bad.append(f"{name}: shipped config differs")
    for p, cfg in meta["presets"].items():
        if as_current(cls, cfg) != gmeta["presets"][p]:
            bad.append(f"{name}: preset {p} differs: {as_current(cls, cfg)} vs {gmeta['presets'][p]}")
    return bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=("record", "compare"))
    ap.add_argument("dir", type=Path)
    ap.add_argument("--methods", nargs="*", default=None, help="default: every built-in learned method")
    ap.add_argument("--episodes", type=int, default=3, help="smoke test episodes per method")
    a = ap.parse_args(argv)
    smoke = Dataset(ensure_suite("smoke", workers=1, progress=False))
    names = a.methods or learned_methods()
    if a.action == "record":
        a.dir.mkdir(parents=True, exist_ok=True)
        episodes = smoke.episode_ids("test")[: a.episodes]
        for name in names:
            arrays, meta = record_method(name, smoke, episodes)
            np.savez(a.dir / f"{name}.npz", **arrays)
            (a.dir / f"{name}.json").write_text(json.dumps(meta, indent=1, sort_keys=True))
            print(f"{name}: recorded {len(episodes)} episodes, checkpoint {meta['checkpoint_hash']}, "
                  f"tiny {meta['tiny_hash']}", flush=True)
        return 0
    failures = []
    for name in names:
        bad = compare_method(name, a.dir, smoke)
        print(f"{name}: {'identical' if not bad else 'DIFFERS'}", flush=True)
        failures += bad
    for line in failures:
        print("  " + line)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
