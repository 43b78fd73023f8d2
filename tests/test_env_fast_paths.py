"""The env's per-step fast paths (issue 21) keep the arithmetic: each is compared, bit for bit, with
the computation it short-cuts, so a committed row cannot move because a step got cheaper."""

import gymnasium as gym
import mujoco
import numpy as np

from h2g_bench import geometry as G
from h2g_bench.plan import umi_plan


def test_one_quaternion_gives_the_bits_of_the_batched_conversion():
    rng = np.random.default_rng(0)
    q = np.concatenate([rng.normal(size=(2000, 4)), [[1, 0, 0, 0], [0, 0, 0, 1], [1e-9, 0, 0, 0], [-3, 2, 0, 0]]])
    batched = G.quat_to_matrix(q)
    for qi, Ri in zip(q, batched):
        assert G.quat_to_matrix(qi).tobytes() == Ri.tobytes()


def test_the_pose_observation_is_mujocos_quaternion_with_a_non_negative_w():
    from h2g_bench.envs.place import _pos_quat

    rng = np.random.default_rng(1)
    for q in rng.normal(size=(200, 4)):
        T = G.make_pose(G.quat_to_matrix(q), rng.normal(size=3))
        ref = np.empty(4)
        mujoco.mju_mat2Quat(ref, np.ascontiguousarray(T[:3, :3]).reshape(9))
        ref = -ref if ref[0] < 0 else ref
        assert _pos_quat(T).tobytes() == np.concatenate([T[:3, 3], ref]).tobytes()


def test_a_held_pose_reuses_the_ik_answer_only_where_solving_again_gives_the_same_bits(smoke_root, smoke):
    """The oracle's plan holds its pose while closing, opening and settling. One env reuses the last IK
    answer there; the other is made to solve every step. Every observation, reward and IK error agrees."""
    from h2g_bench.sim.executor import execute

    ep = smoke.load(smoke.episode_ids("test")[0])
    runs, reused = [], []
    for forget in (False, True):
        e = gym.make("H2G-Place-v0", dataset=smoke_root)
        base, step, seen = e.unwrapped, e.unwrapped.step, []

        def recording_step(action, base=base, step=step, seen=seen, forget=forget):
            if forget:
                base._ik_last.clear()
            last = dict(base._ik_last)
            out = step(action)
            if not forget:
                reused.append(any(base._ik_last[a][1] is v[1] for a, v in last.items() if a in base._ik_last))
            seen.append(out)
            return out

        base.step = recording_step
        execute(e, umi_plan(ep), ep, seed=0)
        e.close()
        runs.append(seen)
    assert sum(reused) >= 20, "the oracle's hold phases should reuse IK answers"
    assert len(runs[0]) == len(runs[1])
    for (o1, r1, *_, i1), (o2, r2, *_, i2) in zip(*runs):
        assert r1 == r2 and i1["ik_pos_err"] == i2["ik_pos_err"] and i1["ik_failure"] == i2["ik_failure"]
        assert all(o1[k].tobytes() == o2[k].tobytes() for k in o1)


def test_the_poses_read_once_per_step_are_read_only_and_follow_the_physics(smoke_root, smoke):
    e = gym.make("H2G-Place-v0", dataset=smoke_root, control_mode="joint_pos")
    obs, _ = e.reset(seed=0, options={"episode": smoke.episode_ids("test")[0]})
    base = e.unwrapped
    T = base._pose_now(base.arm)
    assert not T.flags.writeable
    q = np.concatenate([obs["left_qpos"], [1.0], obs["right_qpos"], [1.0]])
    q[:6] += 0.2
    q[7:13] += 0.2
    obs2, *_ = e.step(q)
    assert np.array_equal(base._pose_now(base.arm), base.sim.tcp_pose(base.arm))
    assert not np.array_equal(base._pose_now(base.arm), T)  # a new step, a new reading
    assert np.array_equal(obs2[f"{base.arm}_tcp_pose"][:3], base.sim.tcp_pose(base.arm)[:3, 3])
    e.close()
