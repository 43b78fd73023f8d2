"""Every learned method ships a trained CPU checkpoint for the default suite, and the committed
leaderboard rows were produced by exactly those weights.

This is what lets ``h2g-bench run --method NAME`` work on a fresh machine without training, and
what keeps ``leaderboard/`` honest: a retrained checkpoint without rerun rows fails here.
"""

from __future__ import annotations

import fnmatch
import hashlib
import json
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from committed_runs import pending
from plan_checks import assert_spans_the_demonstration, contact_offsets

from h2g_bench.registry import available_methods, get_method_class

ROOT = Path(__file__).resolve().parent.parent
RUNS = ROOT / "leaderboard" / "runs" / "mini"
LEARNED = [n for n in available_methods() if getattr(get_method_class(n), "learned", False)
           and get_method_class(n).__module__.startswith("h2g_bench.methods.")]  # built-in ones, not plug-ins


def test_the_learned_methods_are_the_papers():
    assert set(LEARNED) == {"cosmoh2g", "cosmoh2g-no-contact-map", "cosmoh2g-no-end-action", "cosmoh2g-matrix",
                            "cosmoh2g-quat", "direct", "dit", "diffusion-policy", "act", "track2act", "im2flow2act"}


@pytest.mark.parametrize("name", LEARNED)
def test_shipped_checkpoint_loads_strictly_and_says_where_it_came_from(name):
    cls = get_method_class(name)
    path = cls.shipped_checkpoint()
    assert (path / "model.pt").exists(), f"{name}: the repository must ship {path}"
    prov = json.loads((path / "provenance.json").read_text())
    m = cls.from_defaults()  # strict load against the current model code
    assert m.checkpoint_hash() == prov["checkpoint_hash"]
    assert prov["suite"] == "mini" and prov["command"].startswith(f"h2g-bench train --method {name} ")
    assert prov["seed"] == m.config.seed and prov["split"] == "train" and len(prov["split_hash"]) == 64
    assert (path / "model.pt").stat().st_size < 20e6


@pytest.mark.parametrize("name", LEARNED)
def test_shipped_checkpoint_files_are_package_data(name):
    cls = get_method_class(name)
    package = sys.modules[cls.__module__].__package__  # the method's package (its class may sit in a module of it)
    globs = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"][package]
    base = Path(cls.checkpoint_dir).parent
    for p in cls.shipped_checkpoint().rglob("*"):
        if p.is_file() and "train_state" not in p.parts:
            rel = p.relative_to(base).as_posix()
            assert any(fnmatch.fnmatch(rel, g) for g in globs), f"{rel} would be left out of the wheel"


@pytest.mark.parametrize("name", LEARNED)
def test_committed_test_rows_come_from_the_shipped_weights(name):
    if pending(name):
        pytest.skip(f"{name}'s revision-4 rows are not committed yet (tests/committed_runs.py)")
    rows_file = RUNS / f"{name}__test__seed0.jsonl"
    assert rows_file.exists(), f"no committed leaderboard run for {name}: h2g-bench run --method {name} --suite mini"
    rows = [json.loads(line) for line in rows_file.read_text().splitlines() if line.strip()]
    path = get_method_class(name).shipped_checkpoint()
    weights = hashlib.sha256((path / "model.pt").read_bytes()).hexdigest()[:16]  # what runs record
    assert json.loads((path / "provenance.json").read_text())["checkpoint_hash"] == weights
    assert {r["checkpoint_hash"] for r in rows} == {weights}
    # scored on exactly the episodes (ids and file contents) the oracle's rows were scored on
    oracle = [json.loads(line) for line in (RUNS / "oracle__test__seed0.jsonl").read_text().splitlines()]
    assert {(r["episode_id"], r["episode_sha256"]) for r in rows} == {(r["episode_id"], r["episode_sha256"])
                                                                    for r in oracle}
    assert len(rows) == len(oracle)
    # a plan that is not finite or raises would be a method_error row
    assert not [r["episode_id"] for r in rows if r["status"] == "method_error"]


# The farthest (m) any smoke test episode's planned grasp lay from the true hand contact centre at
# the grasp frame, measured with the shipped weights (DDIM, 10 steps, rng 0; smoke revision 4's
# committed evaluation splits, torch 2.13.0 CPU, an AVX-512 EPYC pinned to the AVX2 kernels:
# h2g_bench.numeric_platform). The test allows 1.5 times as much: loose for sampling noise, tight
# enough that a decoding or frame error (poses off by decimetres, or at the origin) fails. The spread
# is the methods' own: the weak single-stage baselines grasp far from the object, and the keypoint-code
# CosmoH2G models (cosmoh2g and the no-end-action / direct ablations that reuse its Stage I, and
# no-contact-map, trained apart) place test-000-00's grasp (a pinch, rotated 134°) 16-17 cm off while
# their other four plans lie 4-21 mm off: the CPU-sized model's miss on one episode, not a frame error
# (the quaternion code's model lies 16 mm off there).
GRASP_OFFSET_M = {
    "cosmoh2g": 0.1605, "cosmoh2g-matrix": 0.1099, "cosmoh2g-no-contact-map": 0.1608,
    "cosmoh2g-no-end-action": 0.1605, "cosmoh2g-quat": 0.0918, "direct": 0.1685, "dit": 0.0226,
    "track2act": 0.0296, "act": 0.0557, "im2flow2act": 0.4768, "diffusion-policy": 0.5926,
}


def test_every_learned_method_has_a_measured_grasp_offset():
    assert set(GRASP_OFFSET_M) == set(LEARNED)


@pytest.mark.slow
@pytest.mark.parametrize("name", LEARNED)
def test_shipped_checkpoint_plans_every_smoke_test_episode(smoke, name):
    m = get_method_class(name).from_defaults()
    offsets = {}
    for eid in smoke.episode_ids("test"):
        p = m.plan(smoke.demo(eid), rng=np.random.default_rng(0), sampler="ddim", steps=10).validate()
        ep = smoke.load(eid)
        assert_spans_the_demonstration(p, ep)
        offsets[eid] = contact_offsets(p, ep)[0]
    assert max(offsets.values()) <= 1.5 * GRASP_OFFSET_M[name], offsets


@pytest.mark.parametrize("name", LEARNED)
def test_every_preset_configures_and_the_small_ones_build(name):
    cls = get_method_class(name)
    for preset in ("tiny", "cpu", "paper"):
        cfg = cls.make_config(preset)
        assert cfg.preset == preset
        if preset != "paper":  # the paper sizes are for a GPU; configuring them is the check here
            m = cls(cfg)
            assert sum(p.numel() for net in m.nets().values() for p in net.parameters()) > 0
    with pytest.raises(ValueError, match="unknown"):
        cls.make_config("cpu", no_such_field=1)


def test_every_shipped_folder_is_found_by_the_weights_its_rows_record():
    """Rows name weights, not folders: the results site replays a row of a training-seed twin from the
    folder holding those weights, and of no other method's folder beside it (direct, the ablations)."""
    folders = sorted(p.parent for p in ROOT.glob("methods/*/checkpoints/*/provenance.json"))
    assert any("-train-seed" in f.name for f in folders)
    for folder in folders:
        weights = json.loads((folder / "provenance.json").read_text())["checkpoint_hash"]
        owner = json.loads((folder / "config.json").read_text())["method"]
        assert get_method_class(owner).shipped_with_hash(weights) == folder
        for other in ("cosmoh2g", "direct"):
            if other != owner:
                assert get_method_class(other).shipped_with_hash(weights) is None, (other, folder)
    assert get_method_class("cosmoh2g").shipped_with_hash("0" * 16) is None
    assert get_method_class("cosmoh2g").shipped_with_hash("") is None
