"""The env's per-step fast paths (issue 21) keep the arithmetic: each is compared, bit for bit, with
the computation it short-cuts, so a committed row cannot move because a step got cheaper."""

import gymnasium as gym
import mujoco
import numpy as np

from h2g_bench import geometry as G
from h2g_bench.plan import umi_plan


def test_one_quaternion_gives_the_bits_of_the_batched_conversion():
    rng = np.random.default_rng(0)
    # unit-ish and badly scaled quaternions (the single path inlines normalize's norm: a summation order
    # that differs from NumPy's disagrees in the last bit for ~15 % of these), a zero one and tiny ones
    q = np.concatenate([rng.normal(size=(2000, 4)), rng.normal(size=(2000, 4)) * 10.0 ** rng.uniform(-4, 3, (2000, 4)),
                        [[1, 0, 0, 0], [0, 0, 0, 1], [1e-9, 0, 0, 0], [-3, 2, 0, 0], [0, 0, 0, 0], [1e-13, 0, 0, 0]]])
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


def test_observations_read_from_the_physics_arrays_equal_the_poses_they_short_cut(smoke_root, smoke):
    """Arm joints are read through slices and TCP/object poses straight from MuJoCo's arrays; each
    equals, bit for bit, the gather and the 4×4 pose it replaced."""
    from h2g_bench.envs.place import _pos_quat

    e = gym.make("H2G-Place-v0", dataset=smoke_root, control_mode="joint_pos")
    obs, _ = e.reset(seed=0, options={"episode": smoke.episode_ids("test")[0]})
    sim = e.unwrapped.sim
    q = np.concatenate([obs["left_qpos"], [0.3], obs["right_qpos"], [0.7]])
    q[:6] += 0.2
    obs, *_ = e.step(q)
    for arm in ("left", "right"):
        assert isinstance(sim._qpos_at[arm], slice)  # the R1 Lite's arm joints are consecutive
        assert obs[f"{arm}_qpos"].tobytes() == sim.data.qpos[sim.qadr[arm]].tobytes()
        assert obs[f"{arm}_qvel"].tobytes() == sim.data.qvel[sim.dadr[arm]].tobytes()
        assert obs[f"{arm}_tcp_pose"].tobytes() == _pos_quat(sim.tcp_pose(arm)).tobytes()
        assert sim.data.ctrl[sim.act[arm]].tobytes() == q[(0 if arm == "left" else 7):][:6].tobytes()
    assert obs["object_pose"].tobytes() == _pos_quat(sim.object_pose()).tobytes()
    obs["left_qpos"][0] = 99.0  # a copy: the physics does not move
    assert sim.data.qpos[sim.qadr["left"][0]] != 99.0
    e.close()


def test_address_runs_become_slices_and_others_stay_gathers():
    from h2g_bench.sim.simulation import _as_slice

    assert _as_slice(np.array([7, 8, 9])) == slice(7, 10)
    for idx in (np.array([7, 9, 10]), np.array([3, 2, 1]), np.array([5, 5])):
        assert _as_slice(idx) is idx


def test_the_gripper_command_is_clipped_as_np_clip_clips_it(smoke_root):
    from h2g_bench.grippers import G1_FINGER_RANGE
    from h2g_bench.sim.simulation import Simulation

    sim = Simulation()
    for g in (-3.0, -0.0, 0.0, 1e-300, 0.25, 0.5, 1.0, 1.0 + 1e-16, 7.5):
        sim.set_gripper("left", g)
        assert sim.data.ctrl[sim.grip_act["left"]] == float(np.clip(g, 0.0, 1.0)) * G1_FINGER_RANGE


def test_a_solve_that_starts_where_the_last_converged_skips_only_a_forward_kinematics():
    """The last converged solve's TCP pose is reused when the next starts from its answer (every moving
    ee_pose step): that solve returns what a cold one returns, bit for bit."""
    from h2g_bench.sim.kinematics import arm_kinematics

    kin = arm_kinematics("right")
    rng = np.random.default_rng(3)
    q = kin.q_home.copy()
    for _ in range(40):
        T = kin.fk(q)
        T[:3, 3] += rng.normal(scale=0.01, size=3)
        a = kin.ik(T, q, restarts=0, max_iters=60)  # may reuse the previous solve's pose
        kin._last_fk = None
        b = kin.ik(T, q, restarts=0, max_iters=60)
        assert (a.q.tobytes(), a.success, a.pos_err, a.rot_err, a.iterations) == (
            b.q.tobytes(), b.success, b.pos_err, b.rot_err, b.iterations)
        assert a.success
        q = a.q
        assert kin._last_fk is not None and kin._last_fk[0] == q.tobytes()
