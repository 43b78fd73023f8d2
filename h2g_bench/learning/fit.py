"""``h2g-bench train``: one learned method, one preset, one dataset → a checkpoint folder with provenance.

A learned method class provides ``make_config(preset, **overrides)``, ``fit(episodes, workdir=…,
resume=…, progress=…, provenance=…)`` and ``save(path)``. The checkpoint folder gets the weights,
``config.json``, ``provenance.json`` (command, seed, suite, dataset hash, episode count, training
time, git commit), the training log CSV and the loss curve; the resumable optimiser state stays in
``<out>/train_state/`` (ignored by git; delete it once training is done).
"""

from __future__ import annotations

import datetime as _dt
import json
import shlex
import shutil
import sys
from pathlib import Path
from typing import Any

from h2g_bench import __version__
from h2g_bench.data.io import Dataset
from h2g_bench.numeric_platform import numeric_platform
from h2g_bench.vcs import code_commit


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """``key=value`` pairs; values parsed as JSON when they can be (numbers, booleans, lists)."""
    out: dict[str, Any] = {}
    for it in items:
        if "=" not in it:
            raise ValueError(f"--set expects key=value, got '{it}'")
        k, v = it.split("=", 1)
        try:
            out[k.strip()] = json.loads(v)
        except json.JSONDecodeError:
            out[k.strip()] = v
    return out


def command_line(argv: list[str]) -> str:
    """The command a checkpoint records, as a user retypes it: ``h2g-bench …`` whether it ran as the console
    script or as ``python -m h2g_bench.cli`` (the rebuild's comparisons read the arguments, not the path)."""
    entry = Path(argv[0])
    if entry.name == "h2g-bench" or entry.parts[-2:] == ("h2g_bench", "cli.py"):
        return "h2g-bench " + " ".join(shlex.quote(a) for a in argv[1:])
    return " ".join(shlex.quote(a) for a in argv)


def fit_method(method: str, dataset_root: str | Path, out: str | Path, *, preset: str = "cpu",
               overrides: dict[str, Any] | None = None, suite: str = "", split: str = "train", resume: bool = True,
               progress: bool = True, **fit_kwargs: Any) -> dict[str, Any]:
    """``fit_kwargs`` go to the method's ``fit`` (e.g. CosmoH2G's ``stage1_from``)."""
    from h2g_bench.registry import get_method_class

    cls = get_method_class(method)
    if not getattr(cls, "learned", False):
        raise ValueError(f"method '{method}' has nothing to train (it is not a learned method)")
    import torch  # here, not at the top: `h2g-bench run` imports parse_overrides, and a run of a method
    # without networks must not load torch (~2 s)

    cfg = cls.make_config(preset, **(overrides or {}))
    ds = Dataset(dataset_root)
    if split not in ds.splits():
        raise ValueError(f"split '{split}' not in {ds.root} (has: {', '.join(ds.splits())})")
    ids = ds.episode_ids(split)  # flagged episodes are valid paired demonstrations: train on them too
    episodes = [ds.load(i) for i in ids]
    out = Path(out)
    work = out / "train_state"
    prov = {
        "method": method, "preset": preset, "overrides": overrides or {},
        "command": command_line(sys.argv),
        "seed": cfg.seed, "suite": suite, "dataset": ds.name, "dataset_hash": ds.hash, "split": split,
        "split_hash": ds.split_hash(split),
        "episodes": len(episodes), "h2g_bench": __version__, "git_commit": code_commit(),
        # where the weights' bits were computed (h2g_bench.numeric_platform; ATen's kernel family beside it)
        "numeric_platform": numeric_platform(), "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
    m = cls(cfg)
    report = m.fit(episodes, workdir=work, resume=resume, progress=progress, provenance=prov, **fit_kwargs)
    m.save(out)
    for f in work.glob("*.log.csv"):
        shutil.copyfile(f, out / f.name)
    if (work / "loss.png").exists():
        shutil.copyfile(work / "loss.png", out / "loss.png")
    return {"out": str(out), "checkpoint_hash": m.checkpoint_hash(), **report}
