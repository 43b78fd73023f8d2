"""The shared learning pieces: diffusion samplers, encoder, denoiser, action codes, trainer resume."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from h2g_bench.geometry import make_pose, random_rotation
from h2g_bench.learning.diffusion import Diffusion, alphas_cumprod
from h2g_bench.learning.dit import ConditioningMemo, FinalLayer, TokenDenoiser, zero_final
from h2g_bench.learning.point_transformer import PointTransformerEncoder, farthest_point_sample
from h2g_bench.learning.representations import (
    REPRESENTATIONS,
    decode_orientation,
    decode_pose,
    encode_orientation,
    encode_pose,
)
from h2g_bench.learning.trainer import train
from h2g_bench.learning.unet1d import ConditionalUnet1D


def test_cosine_schedule_is_a_valid_noise_schedule():
    a = alphas_cumprod(1000, "cosine")
    assert a.shape == (1000,) and np.all(np.diff(a) < 0) and 0.99 < a[0] < 1 and a[-1] < 1e-4
    with pytest.raises(ValueError, match="unknown noise schedule"):
        alphas_cumprod(10, "bogus")


@pytest.mark.parametrize("sampler,steps", [("ddpm", 500), ("ddpm", 50), ("ddim", 20)])
def test_samplers_recover_the_clean_sample_from_a_perfect_denoiser(sampler, steps):
    d = Diffusion(1000, "cosine")
    x0 = torch.tensor([[0.3, -1.2, 2.0]])
    g = torch.Generator().manual_seed(0)
    out = d.sample(lambda x, t: x0.expand_as(x), (1, 3), sampler=sampler, steps=steps, generator=g)
    assert torch.allclose(out, x0, atol=1e-4)
    assert len(d.timesteps(steps)) == steps and d.timesteps(steps)[0] == 999 and d.timesteps(steps)[-1] == 0


def test_sampling_is_reproducible_from_the_generator():
    d = Diffusion(100)

    def model(x, t):
        return 0.5 * x

    a = d.sample(model, (2, 3), steps=30, generator=torch.Generator().manual_seed(3))
    b = d.sample(model, (2, 3), steps=30, generator=torch.Generator().manual_seed(3))
    c = d.sample(model, (2, 3), steps=30, generator=torch.Generator().manual_seed(4))
    assert torch.equal(a, b) and not torch.equal(a, c)


@pytest.mark.parametrize("sampler", ["ddpm", "ddim"])
def test_a_batched_run_draws_each_samples_noise_as_consecutive_single_runs_would(sampler):
    """sample_many is n sample() calls in one batch: with a row-wise model the rows are equal bit for
    bit, and the generator ends where the n calls leave it (a later draw is unchanged too)."""
    d = Diffusion(100)

    def model(x, t):
        return 0.5 * x + 0.01 * t[:, None, None].float()

    g1, g2 = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    one = [d.sample(model, (1, 4, 3), sampler=sampler, steps=25, generator=g1) for _ in range(3)]
    many = d.sample_many(model, (1, 4, 3), 3, sampler=sampler, steps=25, generator=g2)
    assert many.shape == (3, 4, 3)
    for k in range(3):
        assert torch.equal(many[k : k + 1], one[k])
    assert torch.equal(torch.randn(2, generator=g1), torch.randn(2, generator=g2))


def test_point_transformer_shapes_and_permutation_invariance():
    torch.manual_seed(0)
    enc = PointTransformerEncoder(in_features=1, planes=(16, 32), blocks=(1, 1), out_dim=24, k=8).eval()
    xyz, f = torch.randn(3, 64, 3), torch.rand(3, 64, 1)
    out = enc(xyz, f)
    assert out.shape == (3, 24)
    perm = torch.randperm(64)
    # FPS starts from the farthest point from the centroid, so the result does not depend on order
    assert torch.allclose(enc(xyz[:, perm], f[:, perm]), out, atol=1e-5)
    with pytest.raises(ValueError, match="feature channel"):
        enc(xyz)


def test_farthest_point_sampling_spreads_points():
    xyz = torch.cat([torch.zeros(1, 50, 3), torch.eye(3)[None]], dim=1)  # a cluster and three far points
    idx = farthest_point_sample(xyz, 4)
    assert set(idx[0].tolist()) >= {50, 51, 52}


def test_adaln_zero_blocks_start_as_identity_and_output_zero():
    torch.manual_seed(0)
    den = TokenDenoiser(32, depth=2, heads=4)
    x, t = torch.randn(2, 5, 32), torch.tensor([3, 900])
    h, c = den(x, t)
    assert torch.allclose(h, x)
    fin = zero_final(FinalLayer(32, 9))
    assert torch.equal(fin(h, c), torch.zeros(2, 5, 9)) and fin(h[:, 0], c).shape == (2, 9)


def _random_dit(seed: int) -> torch.nn.ModuleList:
    """A TokenDenoiser and a FinalLayer with every weight random (adaLN-Zero's zeros would hide a wrong
    modulation), in eval mode."""
    torch.manual_seed(seed)
    net = torch.nn.ModuleList([TokenDenoiser(32, depth=2, heads=4), FinalLayer(32, 9)])
    for p in net.parameters():
        torch.nn.init.normal_(p, std=0.3)
    return net.eval()


def _denoise(net: torch.nn.ModuleList, x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    h, c = net[0](x, t)
    return net[1](h[:, -1], c)


def test_inference_reuses_the_timestep_conditioning_with_the_same_bits_and_never_across_a_weight_change():
    net, x = _random_dit(0), torch.randn(2, 5, 32)
    ts = [torch.full((2,), v) for v in (999, 500, 3, 500, 999)]

    def fresh(t):  # the same call on a copy, whose memos start empty: what every call computed before
        return _denoise(copy.deepcopy(net), x, t)

    with torch.no_grad():
        out = [_denoise(net, x, t) for t in ts]
        assert all(torch.equal(o, fresh(t)) for o, t in zip(out, ts))
        assert net[0].t_embed(ts[1]) is net[0].t_embed(ts[3])  # a hit returns the very tensor
        assert len(net[0].blocks[0].memo.entries) == len(net[1].memo.entries) == 3
        # in-place weight changes (an optimiser step, an EMA update) are never answered from the memo
        for w in (net[0].blocks[1].adaLN_modulation[1].weight, net[1].adaLN_modulation[1].bias,
                  net[0].t_embed.mlp[2].weight):
            w.add_(0.1)
            changed = _denoise(net, x, ts[0])
            assert torch.equal(changed, fresh(ts[0])) and not torch.equal(changed, out[0])
            out[0] = changed
        other = _random_dit(1)
        net.load_state_dict(other.state_dict())
        assert torch.equal(_denoise(net, x, ts[1]), _denoise(other, x, ts[1]))
    # with gradients (training) nothing is read from or added to a memo
    n = len(net[0].t_embed.memo.entries)
    net.train()
    _denoise(net, x, ts[2]).sum().backward()
    assert len(net[0].t_embed.memo.entries) == n and net[0].blocks[0].adaLN_modulation[1].weight.grad is not None


def test_the_memo_works_in_inference_mode_as_the_samplers_run_it():
    net, x = _random_dit(2), torch.randn(2, 5, 32)
    ts = [torch.full((2,), v) for v in (999, 3, 999)]
    with torch.no_grad():
        expected = [_denoise(copy.deepcopy(net), x, t) for t in ts]
    with torch.inference_mode():
        got = [_denoise(net, x, t) for t in ts]
        assert net[0].t_embed(ts[0]) is net[0].t_embed(ts[2])
    assert all(torch.equal(a, b) for a, b in zip(got, expected))
    with torch.no_grad():
        net[1].linear.weight.mul_(0.5)
        net[1].adaLN_modulation[1].weight.mul_(0.5)
        expected = _denoise(copy.deepcopy(net), x, ts[0])
    with torch.inference_mode():
        assert torch.equal(_denoise(net, x, ts[0]), expected)


def _block_through_modules(b, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
    """A DiTBlock's arithmetic as its modules compute it (``nn.MultiheadAttention`` choosing its own path)."""
    s_msa, a_msa, g_msa, s_mlp, a_mlp, g_mlp = b.modulation(c)
    h = b.norm1(x) * a_msa + s_msa
    x = x + g_msa * b.attn(h, h, h, need_weights=False)[0]
    return x + g_mlp * b.mlp(b.norm2(x) * a_mlp + s_mlp)


@pytest.mark.parametrize("mode", ["no_grad", "inference_mode"])
def test_a_blocks_inference_path_gives_the_modules_bits(mode):
    """Samplers run DiTBlock._inference (the attention's fast-path kernel called directly): it must give
    the modules' bits, or every committed row of a DiT-based method would move."""
    net = _random_dit(3)
    ctx = torch.no_grad if mode == "no_grad" else torch.inference_mode
    with ctx():
        for b in net[0].blocks:
            for shape in ((1, 7, 32), (3, 11, 32)):
                x, c = torch.randn(*shape), torch.randn(shape[0], 32)
                assert b._fast_path(x)
                assert torch.equal(b(x, c), _block_through_modules(b, x, c))
        copied = copy.deepcopy(net[0].blocks[0])  # a copy's kernels are its own modules, not the original's
        assert copied._kernels[0] is copied.attn and copied._kernels[1] is copied.mlp[0]
    # where the attention would not take its fast path, the block runs its modules
    odd = TokenDenoiser(30, depth=1, heads=3).eval().blocks[0]
    with torch.no_grad():
        assert not odd._fast_path(torch.randn(1, 4, 30))
    net.train()
    assert not net[0].blocks[0]._fast_path(torch.randn(1, 4, 32))


def test_a_memo_entry_answers_only_its_own_anchor_at_its_version():
    lin, memo = torch.nn.Linear(2, 2).eval(), ConditioningMemo()
    params = (lin.weight, lin.bias)
    a, b = torch.zeros(2), torch.ones(2)
    with torch.no_grad():
        first = memo.get(lin, params, "k", a, lambda: lin(a))
        assert memo.get(lin, params, "k", a, lambda: lin(b)) is first
        # the same key with another anchor (an id reused after the first was freed) is computed afresh
        assert torch.equal(memo.get(lin, params, "k", b, lambda: lin(b)), lin(b))
        b.add_(1.0)  # an in-place edit of the anchor
        assert torch.equal(memo.get(lin, params, "k", b, lambda: lin(b)), lin(torch.full((2,), 2.0)))


@pytest.mark.parametrize("rep", REPRESENTATIONS)
def test_action_codes_round_trip_and_noisy_codes_decode_to_proper_rotations(rep):
    rng = np.random.default_rng(1)
    T = np.stack([make_pose(R, rng.normal(size=3)) for R in random_rotation(rng, 8)])
    origin = np.array([0.4, 0.0, 0.75])
    assert np.allclose(decode_pose(encode_pose(T, rep, origin, 10.0), rep, origin, 10.0), T, atol=1e-9)
    R = T[:, :3, :3]
    assert np.allclose(decode_orientation(encode_orientation(R, rep, 10.0), rep, 10.0), R, atol=1e-9)
    noisy = encode_pose(T, rep, origin, 10.0) + rng.normal(scale=0.3, size=(8, encode_pose(T, rep, origin, 1).shape[-1]))
    dets = np.linalg.det(decode_pose(noisy, rep, origin, 10.0)[:, :3, :3])
    assert np.allclose(dets, 1.0)


def _toy_problem(dropout: float = 0.0):
    """A small regression; ``dropout`` > 0 makes training draw from torch's global generator."""
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(2, 16), torch.nn.Tanh(), torch.nn.Dropout(dropout), torch.nn.Linear(16, 1))

    def loss(step, rng, gen):
        x = torch.as_tensor(rng.normal(size=(32, 2)), dtype=torch.float32)
        return torch.mean((net(x)[:, 0] - (x[:, 0] - 2 * x[:, 1])) ** 2)

    return net, loss


# dropout: ACT and Im2Flow2Act train with it, and its draws come from torch's global generator,
# which the resume state must carry (the per-step generators do not cover it)
@pytest.mark.parametrize("dropout", [0.0, 0.1])
def test_training_loss_falls_and_resume_reproduces_an_uninterrupted_run(tmp_path, dropout):
    net, loss = _toy_problem(dropout)
    ema_full, res = train(net, loss, steps=40, lr=1e-2, seed=5, workdir=tmp_path / "a", name="toy",
                          checkpoint_every=20, log_every=10, progress=False)
    assert res.log[-1]["loss"] < 0.5 * res.log[0]["loss"]
    full = [p.detach().clone() for p in net.parameters()]

    net2, loss2 = _toy_problem(dropout)
    train(net2, loss2, steps=20, lr=1e-2, seed=5, workdir=tmp_path / "b", name="toy", checkpoint_every=20,
          log_every=10, progress=False)
    assert not all(torch.equal(a, b) for a, b in zip(full, net2.parameters()))  # half-way is not the end
    torch.manual_seed(123)  # whatever the global generator did in between (a fresh process)
    net3, loss3 = _toy_problem(dropout)  # a fresh process would rebuild the module, then resume
    ema3, res3 = train(net3, loss3, steps=40, lr=1e-2, seed=5, workdir=tmp_path / "b", name="toy",
                       checkpoint_every=20, log_every=10, progress=False)
    assert res3.steps == 40 and len(res3.log) == 4
    for a, b in zip(full, net3.parameters()):
        assert torch.equal(a, b)  # bit-exact: the same draws in the same order
    for a, b in zip(ema_full.parameters(), ema3.parameters()):
        assert torch.equal(a, b)
    assert (tmp_path / "b" / "toy.log.csv").read_text().count("\n") == 5
    assert torch.load(tmp_path / "b" / "toy.state.pt", weights_only=True)["step"] == 40  # safe to read


def test_a_resumed_training_reports_the_time_and_loss_of_the_whole_training(tmp_path):
    """A report's samples/s must not credit a resumed run with the steps of the runs before it, and a
    run resumed at its end (nothing left to train) still reports the training's final loss."""
    import time

    net, loss = _toy_problem()

    def slow_loss(step, rng, gen):
        time.sleep(0.005)
        return loss(step, rng, gen)

    _, first = train(net, slow_loss, steps=20, lr=1e-2, seed=5, workdir=tmp_path, name="toy", checkpoint_every=20,
                     log_every=10, progress=False)
    net2, loss2 = _toy_problem()
    _, second = train(net2, loss2, steps=40, lr=1e-2, seed=5, workdir=tmp_path, name="toy", checkpoint_every=20,
                      log_every=10, progress=False)
    assert second.seconds > first.seconds >= 20 * 0.005
    times = [r["seconds"] for r in second.log]
    assert times == sorted(times) and times[1] == first.log[-1]["seconds"]
    net3, loss3 = _toy_problem()
    _, done = train(net3, loss3, steps=40, lr=1e-2, seed=5, workdir=tmp_path, name="toy", progress=False)
    assert done.final_loss == second.final_loss and done.seconds >= second.log[-1]["seconds"]


class _Payload:
    """What an unsafe pickle could carry: loading it must not construct it."""

    def __reduce__(self):
        return (print, ("executed",))


@pytest.mark.parametrize("state,match", [
    ({"module": {}, "payload": _Payload()}, "not a resume state this h2g-bench reads safely"),
    ({"module": {}, "step": 3, "log": []}, "format 1"),  # before the RNG state was saved
])
def test_a_resume_state_that_is_unsafe_or_old_is_refused_naming_the_file(tmp_path, capsys, state, match):
    from h2g_bench.registry import CheckpointError

    torch.save(state, tmp_path / "toy.state.pt")
    net, loss = _toy_problem()
    with pytest.raises(CheckpointError, match=match) as e:
        train(net, loss, steps=5, lr=1e-2, seed=5, workdir=tmp_path, name="toy", progress=False)
    assert str(tmp_path / "toy.state.pt") in str(e.value) and "--no-resume" in str(e.value)
    assert "executed" not in capsys.readouterr().out


def test_conditional_unet_shapes_film_and_horizon_check():
    torch.manual_seed(0)
    u = ConditionalUnet1D(9, global_cond_dim=8, step_embed_dim=16, down_dims=(16, 32, 64)).eval()
    x, t = torch.randn(2, 12, 9), torch.tensor([3, 70])
    c = torch.randn(2, 8)
    y = u(x, t, c)
    assert y.shape == (2, 12, 9)
    assert not torch.allclose(u(x, t, c + 1.0), y)  # the global condition reaches the output (FiLM)
    with pytest.raises(ValueError, match="divisible"):
        u(torch.randn(2, 10, 9), t, c)


def test_epsilon_prediction_sampler_recovers_the_sample_from_a_perfect_noise_predictor():
    d = Diffusion(100, "cosine", prediction="epsilon")
    x0 = torch.tensor([[0.5, -0.25]])

    def eps(x, t):  # the exact ε given x_t and the known x₀
        a = torch.as_tensor(d.abar[t.numpy()], dtype=torch.float32)[:, None]
        return (x - a.sqrt() * x0) / (1 - a).sqrt()

    out = d.sample(eps, (1, 2), steps=100, generator=torch.Generator().manual_seed(0))
    assert torch.allclose(out, x0, atol=1e-3)
