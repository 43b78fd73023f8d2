"""Each shipped checkpoint's training, re-timed alone (issue 21 item 5): samples/s per stage on this
machine now, beside what its provenance recorded, and what the whole rebuild's training would take.

Prints a Markdown table; not a test. Usage:
    python benchmarks/training_throughput.py [--steps 60] [--jobs 2] [--only NAME ...]

Why: a checkpoint's recorded ``samples_per_s`` is what the machine gave while it was trained, and the
revision-5 rebuild trained two checkpoints at a time with evaluation runs beside them, so its figures
mix the network's cost with the contention. Here every checkpoint's own training command (from its
``provenance.json``: the same method, preset, dataset and overrides) runs for ``--steps`` steps per stage
into a temporary folder, one at a time, on one thread (``OMP_NUM_THREADS=1``, as the rebuild's
``--train-jobs 2`` trains), so each rate is the network's alone. The predicted seconds are the shipped
config's steps × batch over that rate; the rebuild's training is those seconds list-scheduled,
longest first, on ``--jobs`` parallel one-thread jobs (a Stage-II-only ablation that reuses CosmoH2G's
Stage I trains only its Stage II), each job slowed by the measured parallel efficiency: the first
checkpoint's short training run alone and as ``--jobs`` copies at once (they share memory bandwidth and
caches). The Stage-I dependency is not scheduled, so the figure is a little low.
"""

from __future__ import annotations

import argparse
import heapq
import json
import os
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STEP_FIELDS = {"stage1": "steps_stage1", "stage2": "steps_stage2"}  # two-stage configs; one-stage: "steps"


def shipped() -> list[Path]:
    """Every shipped checkpoint folder (one per trained model, the Im2Flow2Act 2-D-flow twin included)."""
    return sorted(p.parent for p in ROOT.glob("methods/*/checkpoints/*/provenance.json"))


def short_command(prov: dict, config: dict, steps: int, out: str) -> list[str]:
    """The checkpoint's own training command, cut to ``steps`` steps per stage it trains, into ``out``."""
    args = shlex.split(prov["command"])
    if args[:2] != ["h2g-bench", "train"]:
        raise ValueError(f"not a training command: {prov['command']!r}")
    args = args[2:]
    if "--out" in args:
        i = args.index("--out")
        del args[i : i + 2]
    reuses_stage1 = "--stage1-from" in args
    if "steps_stage2" in config:
        fields = ["steps_stage2"] if reuses_stage1 else ["steps_stage1", "steps_stage2"]
    else:
        fields = ["steps"]
    sets = [x for f in fields for x in ("--set", f"{f}={steps}")]
    return [sys.executable, "-m", "h2g_bench.cli", "train", *args, *sets, "--out", out, "--no-resume", "--quiet"]


def provenance(ck: Path) -> tuple[dict, dict]:
    """A checkpoint's provenance and training config."""
    return json.loads((ck / "provenance.json").read_text()), json.loads((ck / "config.json").read_text())["config"]


def short_trainings(ck: Path, steps: int, copies: int = 1) -> list[dict]:
    """The stages' records (samples/s, …) of ``copies`` short trainings of ``ck`` run at once."""
    prov, config = provenance(ck)
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    with tempfile.TemporaryDirectory() as d:
        procs = [subprocess.Popen(short_command(prov, config, steps, str(Path(d) / f"{ck.name}-{i}")), cwd=ROOT,
                                  env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                 for i in range(copies)]
        out = [p.communicate() for p in procs]
    for p, (_, err) in zip(procs, out):
        if p.returncode != 0:
            raise RuntimeError(f"{ck.name}: training failed:\n{err[-2000:]}")
    return [json.loads(o)["stages"] for o, _ in out]


def measure(ck: Path, steps: int) -> dict:
    """One checkpoint's stages: recorded and re-timed samples/s, and the predicted seconds alone."""
    prov, config = provenance(ck)
    batch = int(config["batch_size"])
    (now,) = short_trainings(ck, steps)
    stages = {}
    for name, rec in prov["train"]["stages"].items():
        if "from" in rec or name not in now:  # a reused Stage I is not trained again
            continue
        full_steps = int(config.get(STEP_FIELDS.get(name, "steps"), config.get("steps", rec["steps"])))
        rate = float(now[name]["samples_per_s"])
        stages[name] = {"recorded_rate": float(rec["samples_per_s"]), "recorded_s": float(rec["seconds"]),
                        "rate": rate, "predicted_s": full_steps * batch / rate}
    return {"checkpoint": ck.name, "stages": stages}


def parallel_efficiency(ck: Path, steps: int, jobs: int) -> float:
    """Each of ``jobs`` copies' Stage II samples/s, run at once, over one copy's alone: what a core
    gives a training job while the other cores train too (memory bandwidth and caches are shared)."""
    (alone,) = short_trainings(ck, steps)
    together = short_trainings(ck, steps, jobs)
    stage = "stage2" if "stage2" in alone else next(k for k, v in alone.items() if "from" not in v)
    return sum(t[stage]["samples_per_s"] for t in together) / jobs / alone[stage]["samples_per_s"]


def schedule(seconds: list[float], jobs: int) -> float:
    """Makespan of the jobs run longest first on ``jobs`` parallel workers (the rebuild's order)."""
    free = [0.0] * jobs
    for s in sorted(seconds, reverse=True):
        heapq.heapreplace(free, free[0] + s)
    return max(free)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=60, help="steps per stage of each short training")
    ap.add_argument("--jobs", type=int, default=2, help="parallel one-thread trainings in the rebuild")
    ap.add_argument("--only", nargs="*", default=None, help="checkpoint folder names (default: all)")
    a = ap.parse_args()
    cks = [c for c in shipped() if a.only is None or c.name in a.only]
    print("| checkpoint | stage | recorded samples/s | alone now | recorded s | predicted s alone |")
    print("|---|---|---:|---:|---:|---:|")
    recorded, predicted = [], []
    for ck in cks:
        m = measure(ck, a.steps)
        rec = sum(s["recorded_s"] for s in m["stages"].values())
        pred = sum(s["predicted_s"] for s in m["stages"].values())
        recorded.append(rec)
        predicted.append(pred)
        for name, s in m["stages"].items():
            print(f"| {m['checkpoint']} | {name} | {s['recorded_rate']:.1f} | {s['rate']:.1f} | {s['recorded_s']:.0f} "
                  f"| {s['predicted_s']:.0f} |", flush=True)
    eff = parallel_efficiency(cks[0], a.steps, a.jobs) if a.jobs > 1 else 1.0
    print(f"\n{len(cks)} checkpoints: recorded {sum(recorded):.0f} s of training in all, predicted alone "
          f"{sum(predicted):.0f} s. {a.jobs} one-thread jobs at once each ran at {eff:.2f}× its rate alone "
          f"({cks[0].name}), so on {a.jobs} parallel jobs, longest first: about "
          f"{schedule(predicted, a.jobs) / eff / 60:.0f} min (the recorded seconds so scheduled: "
          f"{schedule(recorded, a.jobs) / 60:.0f} min)")


if __name__ == "__main__":
    main()
