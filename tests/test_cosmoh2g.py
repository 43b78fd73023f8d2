"""CosmoH2G: network shapes, the training path (overfitting a handful of episodes), plans, checkpoints."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from plan_checks import assert_spans_the_demonstration, pose_contact_offsets

from h2g_bench.geometry import tcp_to_keypoints
from h2g_bench.learning.samples import demo_inputs, gripper_targets
from h2g_bench.methods.cosmoh2g import VARIANTS, CosmoH2G, CosmoH2GConfig, make_config
from h2g_bench.methods.cosmoh2g.model import KeyframeDenoiser, stage2_denoiser
from h2g_bench.registry import CheckpointError, make_method, stale_warning

TINY = dict(yaw_augment=False, keyframe_noise=0.0)
FIXTURES = Path(__file__).resolve().parent / "fixtures"


@pytest.mark.parametrize("rep,dim", [("keypoints", 9), ("matrix", 12), ("quat", 7)])
def test_stage1_shapes_per_representation(rep, dim):
    cfg = make_config("tiny", representation=rep)
    net = KeyframeDenoiser(cfg)
    cond = net.encode(torch.randn(2, 64, 3), torch.rand(2, 64), torch.randn(2, 32, 3))
    assert cond.shape == (2, 2, cfg.dim)
    assert net(torch.randn(2, dim), torch.tensor([1, 500]), cond).shape == (2, dim)


@pytest.mark.parametrize("overrides,out_dim,n_cond", [
    ({}, 6, 6 + 3),  # object, T hand frames, start, end
    ({"use_end_action": False}, 6, 6 + 2),
    ({"stage2": "direct"}, 9, 6 + 3),
    ({"representation": "quat"}, 4, 6 + 3),
    ({"representation": "matrix", "stage2": "direct"}, 12, 6 + 3),
])
def test_stage2_tokens_and_outputs(overrides, out_dim, n_cond):
    cfg = make_config("tiny", **overrides)
    net = stage2_denoiser(cfg)
    key = 9 if cfg.representation == "keypoints" else (12 if cfg.representation == "matrix" else 7)
    T = cfg.n_frames
    cond = net.encode(torch.randn(2, 64, 3), torch.rand(2, 64), torch.randn(2, T, 16, 3), torch.randn(2, key),
                      torch.randn(2, key))
    assert cond.shape == (2, n_cond, cfg.dim)
    assert net(torch.randn(2, T, out_dim), torch.tensor([0, 999]), cond).shape == (2, T, out_dim)


def test_no_contact_map_variant_ignores_the_contact_channel():
    torch.manual_seed(0)
    net = KeyframeDenoiser(make_config("tiny", use_contact_map=False)).eval()
    obj, hand = torch.randn(1, 64, 3), torch.randn(1, 32, 3)
    a = net.encode(obj, torch.zeros(1, 64), hand)
    b = net.encode(obj, torch.ones(1, 64), hand)
    assert torch.equal(a, b)
    full = KeyframeDenoiser(make_config("tiny")).eval()
    assert not torch.equal(full.encode(obj, torch.zeros(1, 64), hand), full.encode(obj, torch.ones(1, 64), hand))


def test_registered_variants_carry_their_ablation_switches():
    assert set(VARIANTS) == {"cosmoh2g", "cosmoh2g-no-contact-map", "cosmoh2g-no-end-action", "cosmoh2g-matrix",
                             "cosmoh2g-quat", "direct"}
    assert VARIANTS["direct"].make_config("tiny").stage2 == "direct"
    assert VARIANTS["cosmoh2g-quat"].make_config("cpu").representation == "quat"
    assert VARIANTS["cosmoh2g-no-end-action"].make_config("paper").use_end_action is False
    assert make_config("paper").dim == 256 and make_config("paper").steps_stage1 == 20000
    with pytest.raises(ValueError, match="representation"):
        make_config("tiny", representation="euler")


def test_a_legacy_single_stage_config_is_not_a_cosmoh2g_config():
    legacy = json.loads((FIXTURES / "legacy_checkpoint_configs" / "dit.json").read_text())["config"]
    with pytest.raises(ValueError, match="another method's"):
        CosmoH2GConfig.from_legacy(legacy)
    with pytest.raises(ValueError, match="unknown"):  # the baselines' switches are gone from CosmoH2G's config
        make_config("tiny", single_stage=True)


def _keyframe_error(m, episodes):
    errs = []
    for ep in episodes:
        inp, tg = demo_inputs(ep, m.config.n_frames), gripper_targets(ep, m.config.n_frames)
        Ws, We = m.keyframes(inp, np.random.default_rng(0), torch.Generator().manual_seed(0), "ddim", 20)
        for W, G in ((Ws, tg.start), (We, tg.end)):
            errs.append(np.linalg.norm(tcp_to_keypoints(W) - tcp_to_keypoints(G), axis=1).mean())
    return float(np.mean(errs))


@pytest.mark.slow
def test_tiny_model_overfits_a_handful_of_episodes(smoke, tmp_path):
    episodes = [smoke.load(i) for i in smoke.episode_ids("train")[:4]]
    # 1,000 Stage I steps: on revision 3's smoke data (more flips) 300 steps left the keyframes 5.6 cm
    # off and the loss at 0.41 of its start; at 1,000 they are 1.8 cm off (revision 2: 0.8 cm). 250
    # Stage II steps: on revision 5's smoke, at one thread, 150 left its loss at 0.338 of its start
    # (0.201 -> 0.068, over the bound below); 250 take it to 0.15.
    m = CosmoH2G(CosmoH2G.make_config("tiny", steps_stage1=1000, steps_stage2=250, lr=2e-3, **TINY))
    before = _keyframe_error(m, episodes)
    m.fit(episodes, workdir=tmp_path, resume=False, progress=False)
    for stage, log in (("stage1", tmp_path / "stage1.log.csv"), ("stage2", tmp_path / "stage2.log.csv")):
        losses = [float(r.split(",")[1]) for r in log.read_text().splitlines()[1:]]
        # each logged value is a 25-step mean; the end is averaged over the last 3 because a
        # diffusion loss at random noise levels still swings by ±20 % between log points
        assert np.mean(losses[-3:]) < losses[0] / 3, (stage, losses[0], losses[-3:])
    after = _keyframe_error(m, episodes)
    # keypoints within a few cm of the targets. float32 training diverges across CPU kernel families:
    # 1.8 cm on the machine type that set this test, 3.6 cm (from 10.0) on another with the same seed
    # and 1 or 2 threads alike, so the bound asks for a halving; an untrained model stays near 10 cm.
    assert after < 0.04 and after < before / 2, (before, after)


@pytest.fixture(scope="module")
def tiny_checkpoint(smoke, tmp_path_factory):
    out = tmp_path_factory.mktemp("ck") / "cosmoh2g-tiny"
    from h2g_bench.learning.fit import fit_method

    fit_method("cosmoh2g", smoke.root, out, preset="tiny", overrides={"steps_stage1": 20, "steps_stage2": 20},
               suite="smoke", progress=False)
    return out


def test_train_writes_a_checkpoint_with_provenance_and_loads_strictly(tiny_checkpoint, smoke):
    prov = json.loads((tiny_checkpoint / "provenance.json").read_text())
    assert prov["dataset_hash"] == smoke.hash and prov["seed"] == 0 and prov["episodes"] == len(smoke.episode_ids("train"))
    for f in ("model.pt", "config.json", "loss.png", "stage1.log.csv", "stage2.log.csv"):
        assert (tiny_checkpoint / f).exists(), f
    m = make_method("cosmoh2g", tiny_checkpoint)
    assert m.checkpoint_hash() == prov["checkpoint_hash"]
    assert prov["split"] == "train" and prov["split_hash"] == smoke.split_hash("train")
    from h2g_bench.numeric_platform import numeric_platform

    assert prov["numeric_platform"] == numeric_platform()  # where the weights' bits were computed
    if numeric_platform().startswith("x86_64-X86_V3-"):  # the reference platform (pinned on AVX-512 too)
        assert prov["torch_cpu_capability"] == "AVX2"
    assert stale_warning(m, smoke) is None


class _Hashes:
    """A dataset as stale_warning sees it: its splits' hashes and its whole-content hash."""

    def __init__(self, hashes: dict[str, str], whole: str = "0" * 64):
        self.hashes, self.hash = hashes, whole

    def splits(self):
        return sorted(self.hashes)

    def split_hash(self, split):
        return self.hashes[split]


def test_a_checkpoint_is_stale_only_when_its_training_split_changed(tiny_checkpoint, smoke):
    m = make_method("cosmoh2g", tiny_checkpoint)
    same_train = {s: smoke.split_hash(s) for s in smoke.splits()} | {"test": "1" * 64}  # eval cases added
    assert stale_warning(m, _Hashes(same_train)) is None
    assert "stale" in stale_warning(m, _Hashes(same_train | {"train": "2" * 64}))
    assert "stale" in stale_warning(m, _Hashes({"test": "1" * 64}))  # no training split at all
    m.provenance = {k: v for k, v in m.provenance.items() if k != "split_hash"}  # an older checkpoint
    assert stale_warning(m, _Hashes(same_train, whole=smoke.hash)) is None
    assert "stale" in stale_warning(m, _Hashes(same_train))


def test_checkpoint_that_does_not_match_the_code_is_an_error(tiny_checkpoint, tmp_path):
    bad = tmp_path / "bad"
    shutil.copytree(tiny_checkpoint, bad)
    cfg = json.loads((bad / "config.json").read_text())
    cfg["config"]["dim"] = 48  # the weights are for dim 32
    (bad / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match="does not match the current model code"):
        CosmoH2G.load(bad)
    (bad / "model.pt").unlink()
    with pytest.raises(CheckpointError, match="model.pt"):
        CosmoH2G.load(bad)


@pytest.mark.parametrize("sampler", ["ddpm", "ddim"])
def test_plans_follow_the_demonstrated_contact_and_are_reproducible(tiny_checkpoint, smoke, sampler, monkeypatch):
    # The positions come from the hand's contact centres (Eqs. 3-4), so even this barely trained model
    # grasps and releases near where the hand did. Eq. 5 then moves the frames the arm cannot reach in
    # the orientation the network chose toward a reachable pose, by as much as it takes (λ_reg = 0.01),
    # so the bounds hold on the positions before Eq. 5, and the final plan keeps them on every frame
    # Eq. 5 left alone. Measured on revision 5's smoke test split (5 cases, 20 steps, one torch thread as
    # in CI): grasp 2.8-18.1 mm with either sampler; release before Eq. 5 19-36 mm, except test-000-00
    # with ddpm at 59 mm (at two threads 19 mm: the end orientation, which Eq. 3's alignment follows, is
    # the barely trained network's). After Eq. 5 the trained `mini` checkpoint's release on test-000-01
    # is 143 mm (23 mm before). Bounds: grasp 45 mm (0.6 of the R1 Lite's 78 mm finger length: further
    # off, the jaws close beside the demonstrated contact), every release within the finger length, and
    # the median release within 45 mm.
    from h2g_bench.methods.common import position

    seen = []
    solve = position.optimize_ik_feasibility

    def recorded(poses, arm, **kw):
        r = solve(poses, arm, **kw)
        seen.append((np.array(poses), r))
        return r

    monkeypatch.setattr(position, "optimize_ik_feasibility", recorded)
    m = CosmoH2G.load(tiny_checkpoint)
    releases = []
    for eid in smoke.episode_ids("test"):
        demo, ep = smoke.demo(eid), smoke.load(eid)
        p = m.plan(demo, rng=np.random.default_rng(1), sampler=sampler, steps=20).validate()
        before, eq5 = seen[-1]
        assert_spans_the_demonstration(p, ep)
        grasp, release = pose_contact_offsets(before[0], before[-1], ep)
        assert grasp < 0.045 and release < 0.078, (eid, grasp, release)
        releases.append(release)
        assert np.allclose(p.poses[~eq5.moved], before[~eq5.moved], atol=1e-9), eid
        assert p.arm in ("left", "right")
        if eid == smoke.episode_ids("test")[0]:
            q = m.plan(demo, rng=np.random.default_rng(1), sampler=sampler, steps=20).validate()
            assert np.array_equal(p.poses, q.poses)
    assert np.median(releases) < 0.045, releases


def test_an_ablation_without_a_shipped_checkpoint_says_how_to_train_it(monkeypatch, tmp_path):
    monkeypatch.setattr(VARIANTS["cosmoh2g-quat"], "checkpoint_dir", tmp_path)
    with pytest.raises(CheckpointError, match="h2g-bench train --method cosmoh2g-quat"):
        make_method("cosmoh2g-quat")


def test_batched_keyframes_are_the_sequential_ones_to_the_last_bits_and_leave_the_streams_alike(tiny_checkpoint, smoke):
    """batch_keyframes (issue 21): Stage I's start and end in one batched run consume the numpy and torch
    streams exactly as the two runs one after the other, so only the batch-2 arithmetic differs."""
    m = CosmoH2G.load(tiny_checkpoint)
    demo = smoke.demo(smoke.episode_ids("test")[0])
    out = {}
    for batched in (False, True):
        m.config = type(m.config).from_json({**m.config.to_json(), "batch_keyframes": batched})
        inp, gen = m.plan_inputs(demo, np.random.default_rng(3))
        rng = np.random.default_rng(4)
        Ws, We = m.keyframes(inp, rng, gen, "ddpm", 20)
        out[batched] = (Ws, We, rng.random(), torch.randn(3, generator=gen))
    for a, b in zip(out[False][:2], out[True][:2]):
        assert np.abs(a - b).max() < 1e-5
    assert out[False][2] == out[True][2] and torch.equal(out[False][3], out[True][3])
    with pytest.raises(Exception, match="not an inference-time"):
        make_method("cosmoh2g", tiny_checkpoint, use_contact_map=False)
    assert make_method("cosmoh2g", tiny_checkpoint, batch_keyframes=True).config.batch_keyframes is True


def test_a_checkpoint_records_the_command_a_user_retypes_however_it_was_invoked():
    """The rebuild compares a retrained checkpoint's command with the shipped one's argument by argument, so
    ``python -m h2g_bench.cli`` must record what the console script records."""
    from h2g_bench.learning.fit import command_line

    args = ["train", "--method", "act", "--out", "a b", "--seed", "1"]
    expected = "h2g-bench train --method act --out 'a b' --seed 1"
    assert command_line(["/venv/bin/h2g-bench", *args]) == expected
    assert command_line(["/repo/h2g_bench/cli.py", *args]) == expected
    assert command_line(["/x/other.py", *args]) == "/x/other.py train --method act --out 'a b' --seed 1"
