"""The learned baselines (dit, diffusion-policy, act, track2act, im2flow2act): their own configs and
the conversion of the shared config format of before issue 20, checkpoint round trips, the
training path (overfitting a handful of episodes), and what each network sees."""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from plan_checks import assert_spans_the_demonstration

from h2g_bench.geometry import tcp_to_keypoints
from h2g_bench.learning.config import LEGACY_FIELDS
from h2g_bench.learning.samples import demo_inputs, gripper_targets
from h2g_bench.registry import CheckpointError, get_method_class

ROOT = Path(__file__).resolve().parent.parent
LEGACY = ROOT / "tests" / "fixtures" / "legacy_checkpoint_configs"  # the shipped config.json files before issue 20
SINGLE_STAGE = ["dit", "diffusion-policy", "act", "track2act", "im2flow2act"]
LEARNED = sorted(p.stem for p in LEGACY.glob("*.json"))
TINY = dict(yaw_augment=False)


def _convert_tool():
    spec = importlib.util.spec_from_file_location("convert", ROOT / "tools" / "convert_checkpoint_configs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("name", LEARNED)
def test_a_legacy_config_converts_to_the_shipped_one_and_loads_strictly(name, tmp_path):
    cls = get_method_class(name)
    legacy = json.loads((LEGACY / f"{name}.json").read_text())
    # the legacy format predates Im2Flow2Act's 3-D flow (revision 4): it describes the 2-D-flow model
    folder = cls.shipped_checkpoint()
    if name == "im2flow2act":
        folder = folder.with_name("im2flow2act-2d-cpu-mini")
    shipped = json.loads((folder / "config.json").read_text())
    assert set(legacy["config"]) <= LEGACY_FIELDS and legacy["method"] == shipped["method"] == name
    # the shipped file was converted by tools/convert_checkpoint_configs.py: the conversion is that file
    assert cls.config_class.from_legacy(legacy["config"]).to_json() == shipped["config"]
    assert cls.config_class.from_legacy(shipped["config"]).to_json() == shipped["config"]  # a current one as it is
    # a user's own old checkpoint folder loads as it is, with the weights' hash unchanged
    old = tmp_path / "old"
    shutil.copytree(folder, old)
    (old / "config.json").write_text(json.dumps(legacy))
    assert cls.load(old).checkpoint_hash() == cls.load(folder).checkpoint_hash()
    convert = _convert_tool().main
    assert convert(["--check", str(old)]) == 1
    assert convert([str(old)]) == 0 and convert(["--check", str(old)]) == 0
    assert json.loads((old / "config.json").read_text()) == shipped


@pytest.mark.parametrize("name", SINGLE_STAGE)
def test_a_legacy_config_of_another_method_is_refused(name):
    conf = get_method_class(name).config_class
    two_stage = json.loads((LEGACY / "cosmoh2g.json").read_text())["config"]
    with pytest.raises(ValueError, match="another method's"):
        conf.from_legacy(two_stage)
    other = "act" if name != "act" else "dit"
    with pytest.raises(ValueError, match="another method's"):
        conf.from_legacy(json.loads((LEGACY / f"{other}.json").read_text())["config"])
    with pytest.raises(ValueError, match="no_such_field"):  # a field in neither format stays an error
        conf.from_legacy({**json.loads((LEGACY / f"{name}.json").read_text())["config"], "no_such_field": 1})


@pytest.mark.parametrize("name", SINGLE_STAGE)
def test_single_stage_baselines_have_no_keyframe_stage_and_round_trip(smoke, tmp_path, name):
    cls = get_method_class(name)
    cfg = cls.make_config("tiny", steps=5)
    assert not hasattr(cfg, "single_stage") and not hasattr(cfg, "stage2") and not hasattr(cfg, "steps_stage1")
    m = cls(cfg)
    assert set(m.nets()) == {"stage2"} and not hasattr(m, "stage1") and getattr(m.model, "key_in", None) is None
    if name == "diffusion-policy":
        assert cfg.prediction == "epsilon" and cfg.diffusion_steps == 100 and cfg.sample_steps == 100
        assert cls.make_config("paper").unet_dims == [256, 512, 1024]
    m.fit([smoke.load(i) for i in smoke.episode_ids("train")[:2]], workdir=tmp_path / "w", progress=False)
    m.save(tmp_path / "ck")
    m2 = cls.load(tmp_path / "ck")
    assert m2.checkpoint_hash() == m.checkpoint_hash()
    # the loaded weights behave as the saved ones (save rounds the live model to its float16 storage,
    # so the two plan bit-identically), over the demonstrated manipulation window
    eid = smoke.episode_ids("test")[0]
    p, q = (k.plan(smoke.demo(eid), rng=np.random.default_rng(0), steps=10).validate() for k in (m, m2))
    np.testing.assert_array_equal(q.poses, p.poses)
    assert_spans_the_demonstration(q, smoke.load(eid))


@pytest.mark.parametrize("name", SINGLE_STAGE)
def test_only_the_diffusion_baselines_have_inference_settings(name):
    cls = get_method_class(name)
    diffusion = name in ("dit", "diffusion-policy", "im2flow2act")
    assert cls.inference_settings == (("sampler", "sample_steps") if diffusion else ())
    assert all(hasattr(cls.make_config("cpu"), f) for f in cls.inference_settings)


def _sequence_error(m, episodes):
    """Mean keypoint distance (m) of the generated sequence to the paired gripper sequence."""
    errs = []
    for ep in episodes:
        inp, tg = demo_inputs(ep, m.config.n_frames), gripper_targets(ep, m.config.n_frames)
        P = m.sequence(inp, np.random.default_rng(0), torch.Generator().manual_seed(0), "ddim", 20)
        errs.append(np.linalg.norm(tcp_to_keypoints(P) - tcp_to_keypoints(tg.seq), axis=-1).mean())
    return float(np.mean(errs))


@pytest.mark.slow
@pytest.mark.parametrize("name", SINGLE_STAGE)
def test_single_stage_baselines_overfit_a_handful_of_episodes(smoke, tmp_path, name):
    cls = get_method_class(name)
    episodes = [smoke.load(i) for i in smoke.episode_ids("train")[:4]]
    # DP's ε objective needs thousands of steps to fall far; with x₀ the same network overfits in
    # seconds (the ε sampler is checked exactly in test_learning with a perfect noise predictor)
    extra = {"diffusion-policy": {"prediction": "sample", "unet_dims": [32, 64]},
             "im2flow2act": {"prediction": "sample", "unet_dims": [32, 64]},
             "track2act": {"prior_noise": 0.0}}.get(name, {})
    m = cls(cls.make_config("tiny", steps=250, lr=2e-3, **TINY, **extra))
    before = _sequence_error(m, episodes)
    m.fit(episodes, workdir=tmp_path, resume=False, progress=False)
    losses = [float(r.split(",")[1]) for r in (tmp_path / "stage2.log.csv").read_text().splitlines()[1:]]
    assert losses[-1] < losses[0] / 3, (losses[0], losses[-1])
    after = _sequence_error(m, episodes)
    assert after < before / 2, (before, after)


def test_track2act_starts_from_the_retargeted_plan_and_learns_a_residual(smoke):
    from h2g_bench.methods.track2act import Track2Act, initial_actions

    m = Track2Act(Track2Act.make_config("tiny"))
    # "none of the baselines takes a contact map as input": its object encoder has no contact channel
    assert not hasattr(m.config, "use_contact_map") and not m.model.use_contact
    inp = demo_inputs(smoke.demo(smoke.episode_ids("test")[0]), m.config.n_frames)
    P = m.sequence(inp, np.random.default_rng(0), torch.Generator().manual_seed(0))
    # the residual head starts at zero: the untrained model returns the retargeted initial actions
    assert np.allclose(tcp_to_keypoints(P), tcp_to_keypoints(initial_actions(inp, m.config.n_frames)), atol=1e-5)


def test_im2flow2act_sees_the_observed_2d_flow_and_nothing_of_the_hand(smoke):
    from h2g_bench.methods.im2flow2act import FlowPolicy, Im2Flow2Act

    m = Im2Flow2Act(Im2Flow2Act.make_config("tiny"))
    assert isinstance(m.model, FlowPolicy) and m.config.prediction == "epsilon" and m.config.sample_steps == 16
    with pytest.raises(ValueError, match="yaw_augment"):
        Im2Flow2Act.make_config("tiny", yaw_augment=True)
    demo = smoke.demo(smoke.episode_ids("test")[0])

    def cond(d):
        args, _ = m.sample_arrays(demo_inputs(d, m.config.n_frames), np.random.default_rng(0), np.eye(3))
        return m.model.eval().encode(*(torch.as_tensor(a, dtype=torch.float32)[None] for a in args))

    base = cond(demo)
    demo.arrays["hand_points"] = demo.arrays["hand_points"] + 0.05  # the hand is not an input
    assert torch.equal(cond(demo), base)
    demo.arrays["object_tracks_2d"] = demo.arrays["object_tracks_2d"] + 40.0  # the flow is
    assert not torch.allclose(cond(demo), base)


def test_a_checkpoint_of_another_method_does_not_load(tmp_path):
    bad = tmp_path / "bad"
    shutil.copytree(get_method_class("dit").shipped_checkpoint(), bad)
    with pytest.raises(CheckpointError, match="another method's"):
        (bad / "config.json").write_text((LEGACY / "cosmoh2g.json").read_text())
        get_method_class("dit").load(bad)


def _with_depth(ep_or_demo, ep):
    """Give a revision-3 episode's Demo (or the episode) depth readings: the true depth of each track's
    point, NaN where the tracker reports it hidden (as revision 4's camera gives none off the object)."""
    from h2g_bench.geometry import transform_points
    from h2g_bench.sim.cameras import project

    ids = ep.arrays["object_track_ids"]
    z = np.stack([project(transform_points(T, ep.arrays["object_points"][ids]), ep.arrays["camera_K"],
                          ep.arrays["camera_T_world_cam"])[1] for T in ep.truth["object_poses"]])
    ep_or_demo.arrays["object_tracks_depth"] = np.where(ep.arrays["track_visibility"], z, np.nan)
    return ep_or_demo


def test_im2flow2act_3d_flow_reads_the_depth_readings_and_needs_an_rgbd_capture(smoke, tmp_path):
    from h2g_bench.methods.im2flow2act import Im2Flow2Act

    m = Im2Flow2Act(Im2Flow2Act.make_config("tiny", flow="3d", steps=2))
    eid = smoke.episode_ids("test")[0]
    mono = smoke.demo(eid)
    del mono.arrays["object_tracks_depth"]  # a capture without depth, as revisions <= 3 have
    with pytest.raises(ValueError, match="RGB-D"):
        m.plan(mono, rng=np.random.default_rng(0))
    demo = _with_depth(smoke.demo(eid), smoke.load(eid))

    def cond(d):
        args, _ = m.sample_arrays(demo_inputs(d, m.config.n_frames), np.random.default_rng(0), np.eye(3))
        assert len(args) == 5
        return m.model.eval().encode(*(torch.as_tensor(a, dtype=torch.float32)[None] for a in args))

    base = cond(demo)
    demo.arrays["object_tracks_depth"] = demo.arrays["object_tracks_depth"] + 0.05  # the depth is an input
    assert not torch.allclose(cond(demo), base)
    train = [_with_depth(smoke.load(i), smoke.load(i)) for i in smoke.episode_ids("train")[:2]]
    m.fit(train, workdir=tmp_path / "fit", resume=False, progress=False)
    plan = m.plan(demo, rng=np.random.default_rng(0))
    assert np.all(np.isfinite(plan.poses))
    with pytest.raises(ValueError, match="flow"):
        Im2Flow2Act.make_config("tiny", flow="4d")
