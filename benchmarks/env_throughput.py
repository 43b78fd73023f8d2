"""Env ``step()`` cost against bare ``mujoco.mj_step`` on the same model and substeps (issue 3), and
the cost of ``reset()`` with and without scene reuse (issue 21).

Prints tables; not a test. Usage: python benchmarks/env_throughput.py [--steps 400] [--dataset DIR]
Both step loops run on one episode's scene, in one process, one after the other (the env's first
step, which pays once-per-process costs, timed apart), so the ratio is meaningful even though
absolute timings vary ±20–30 % on these machines. ``--repeats N`` repeats the whole measurement
and reports every run (report the spread, not one figure). ``--obs-modes`` adds steps/s per
observation mode (state, rgbd 128² and 256², pointcloud) beside bare physics.
``--executor N`` adds the oracle's plans of the first N test episodes through the executor (approach,
grasp, holds, place, settle: a real plan's steps, with the held poses and contacts the moving circle
lacks), env step against bare physics replayed from each step's recorded state.
"""

from __future__ import annotations

import h2g_bench  # noqa: F401  (first: it pins the reference SIMD kernels before NumPy loads)

# isort: split
import argparse
import time

import numpy as np

from h2g_bench.geometry import pose_to_pos_quat


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--dataset", default=None)
    ap.add_argument("--suite", default="smoke")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--obs-modes", action="store_true", help="also: steps/s per observation mode")
    ap.add_argument("--executor", type=int, default=0, metavar="N",
                    help="also: ms per step of the oracle's plans of the first N test episodes")
    args = ap.parse_args()
    for _ in range(args.repeats):
        step_table(args)
    reset_table(args)
    if args.obs_modes:
        obs_mode_table(args)
    if args.executor:
        executor_table(args)


def executor_table(args) -> None:
    """The oracle's plans through the executor (approach, descend, close, follow, open, retreat, settle),
    env step against bare physics on the same work: what a benchmark run pays, beside the moving circle.

    A pass-through wrapper keeps the integration state before each step and the controls the step set
    (untimed) and times only the env's own ``step``; after each episode, bare ``mj_step`` replays every
    step from its recorded state with its controls, so both do the same contacts and solver iterations
    (held poses included, where the env reuses the last IK solve). Reset is excluded from both."""
    import gymnasium as gym
    import mujoco

    from h2g_bench.data.io import Dataset
    from h2g_bench.registry import make_method
    from h2g_bench.sim.executor import execute
    from h2g_bench.synth.suites import ensure_suite

    spec = mujoco.mjtState.mjSTATE_INTEGRATION  # qpos, qvel, act, warm start, ctrl, mocap: all mj_step reads

    class Recorder(gym.Wrapper):
        def __init__(self, env):
            super().__init__(env)
            self.t_env, self.steps = 0.0, []

        def step(self, action):
            sim = self.env.unwrapped.sim
            state = np.empty(mujoco.mj_stateSize(sim.model, spec))
            mujoco.mj_getState(sim.model, sim.data, state, spec)
            t = time.perf_counter()
            out = self.env.step(action)
            self.t_env += time.perf_counter() - t
            self.steps.append((state, sim.data.ctrl.copy()))
            return out

    ds = Dataset(args.dataset or ensure_suite(args.suite, workers=1))
    env = Recorder(gym.make("H2G-Place-v0", dataset=ds.root, max_episode_steps=10**9))
    oracle = make_method("oracle")
    ids = ds.episode_ids("test")[: args.executor]
    execute(env, oracle.plan(ds.load(ids[0]), rng=np.random.default_rng(0)), ids[0], seed=0)  # once-per-process costs
    t_env = t_bare = 0.0
    n = 0
    same = True
    for eid in ids:
        env.t_env, env.steps = 0.0, []
        execute(env, oracle.plan(ds.load(eid), rng=np.random.default_rng(0)), eid, seed=0)
        sim = env.unwrapped.sim
        m, d = sim.model, mujoco.MjData(sim.model)
        for state, ctrl in env.steps:
            mujoco.mj_setState(m, d, state, spec)
            d.ctrl[:] = ctrl
            t = time.perf_counter()
            mujoco.mj_step(m, d, nstep=sim.n_substeps)
            t_bare += time.perf_counter() - t
        same &= bool(np.array_equal(d.qpos, sim.data.qpos))
        t_env += env.t_env
        n += len(env.steps)
    env.close()
    print(f"\noracle plans through the executor ({len(ids)} {args.suite} test episodes, ee_pose, reset excluded)")
    print(f"{'steps':>6s} {'env ms/step':>12s} {'mj_step ms':>11s} {'ratio':>6s} {'same trajectory':>15s}")
    print(f"{n:6d} {1e3 * t_env / n:12.3f} {1e3 * t_bare / n:11.3f} {t_env / t_bare:6.2f} {str(same):>15s}")


def obs_mode_table(args) -> None:
    """Env steps/s per observation mode (joint_pos control, so IK is not in the figure), one process
    with OMP_NUM_THREADS as set, beside bare physics on the same model."""
    import gymnasium as gym
    import mujoco

    from h2g_bench.data.io import Dataset
    from h2g_bench.synth.suites import ensure_suite

    ds = Dataset(args.dataset or ensure_suite(args.suite, workers=1))
    ep = ds.episode_ids("test")[0]
    n = max(10, args.steps // 10)
    print(f"\n{'obs mode':10s} {'cameras':>7s} {'size':>9s} {'steps/s':>8s} {'bare physics steps/s':>21s}")
    for mode, size in (("state", None), ("rgbd", (128, 128)), ("rgbd", (256, 256)), ("pointcloud", (128, 128))):
        kw = {} if size is None else {"sensor_size": size}
        env = gym.make("H2G-Place-v0", dataset=ds.root, control_mode="joint_pos", obs_mode=mode, **kw)
        obs, _ = env.reset(seed=0, options={"episode": ep})
        q = np.concatenate([obs["left_qpos"], [1.0], obs["right_qpos"], [1.0]])
        env.step(q)  # the first step creates the renderers
        t = time.perf_counter()
        for _ in range(n):
            env.step(q)
        rate = n / (time.perf_counter() - t)
        sim = env.unwrapped.sim
        d = mujoco.MjData(sim.model)
        d.qpos[:], d.ctrl[:] = sim.data.qpos, sim.data.ctrl
        t = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(sim.model, d, nstep=sim.n_substeps)
        bare = n / (time.perf_counter() - t)
        cams = len(env.unwrapped.sensor_cameras) if mode != "state" else 0
        print(f"{mode:10s} {cams:7d} {'-' if size is None else f'{size[0]}x{size[1]}':>9s} {rate:8.1f} {bare:21.1f}")
        env.close()


def reset_table(args) -> None:
    """reset() per episode: every scene compiled afresh (scene_cache=0) against reuse (the default),
    over the test split's episodes in id order (episodes of one object are neighbours)."""
    from h2g_bench.data.io import Dataset
    from h2g_bench.envs.place import SCENE_CACHE, PlaceEnv
    from h2g_bench.synth.suites import ensure_suite

    ds = Dataset(args.dataset or ensure_suite(args.suite, workers=1))
    eps = [ds.load(e) for e in ds.episode_ids("test")]
    print(f"\n{'scene cache':>11s} {'episodes':>8s} {'first of object ms':>19s} {'others ms':>10s}")
    for cache in (0, SCENE_CACHE):
        env = PlaceEnv(dataset=ds, scene_cache=cache)
        first, other, seen = [], [], set()
        for ep in eps:
            t = time.perf_counter()
            env.reset(seed=0, options={"episode": ep})
            (other if ep.object_id in seen else first).append(1e3 * (time.perf_counter() - t))
            seen.add(ep.object_id)
        print(f"{cache:11d} {len(eps):8d} {np.median(first):19.1f} {np.median(other) if other else float('nan'):10.1f}")


BLOCK = 50  # env steps per interleaved block (step_table)


def step_table(args) -> None:
    import gymnasium as gym
    import mujoco

    from h2g_bench.data.io import Dataset
    from h2g_bench.synth.suites import ensure_suite

    ds = Dataset(args.dataset or ensure_suite(args.suite, workers=1))
    ep = ds.episode_ids("test")[0]
    rows = []
    for mode in ("ee_pose", "joint_pos"):
        env = gym.make("H2G-Place-v0", dataset=ds.root, control_mode=mode, max_episode_steps=10**9)
        obs, _ = env.reset(seed=0, options={"episode": ep})
        base = env.unwrapped
        sim = base.sim
        if mode == "ee_pose":
            T = sim.tcp_pose(base.arm)
            actions = []
            for i in range(args.steps):  # a slow circle: IK warm-starts like a real plan
                Ti = T.copy()
                Ti[:3, 3] += 0.03 * np.array([np.cos(i / 20) - 1, np.sin(i / 20), 0])
                actions.append(np.concatenate([pose_to_pos_quat(Ti), [1.0]]))
        else:
            q = np.concatenate([obs["left_qpos"], [1.0], obs["right_qpos"], [1.0]])
            actions = [q + 0.05 * np.sin(i / 20) * np.r_[np.ones(6), 0, np.ones(6), 0] for i in range(args.steps)]
        # the first step pays once-per-process costs (the arm's IK model, gymnasium's passive checker),
        # 40-50 ms here: timed apart, so that the ratio is the per-step cost every later step pays
        t = time.perf_counter()
        env.step(actions[0])
        t_first = time.perf_counter() - t
        # Bare physics doing the same work: from the same state, with the controls the env set at each
        # step, so the same contacts and solver iterations (before 2026-12-20 this benchmark compared the
        # env's moving arm with a static arm from a cold start, a cheaper workload, and the ratio was
        # inflated). The two run interleaved in blocks of BLOCK steps, each block replayed right after
        # the env ran it, so that these machines' clock drift (±20-30 %) lands on both alike.
        m, d = sim.model, mujoco.MjData(sim.model)
        spec = mujoco.mjtState.mjSTATE_INTEGRATION  # qpos, qvel, act, warm start, ctrl, mocap: all mj_step reads
        state = np.empty(mujoco.mj_stateSize(m, spec))
        ctrls = np.empty((BLOCK, m.nu))
        t_env = t_bare = 0.0
        same = True
        for k in range(0, len(actions), BLOCK):
            block = actions[k : k + BLOCK]
            mujoco.mj_getState(m, sim.data, state, spec)
            t = time.perf_counter()
            for i, a in enumerate(block):
                env.step(a)
                ctrls[i] = sim.data.ctrl  # charged to the env (a copy of nu floats)
            t_env += time.perf_counter() - t
            mujoco.mj_setState(m, d, state, spec)
            t = time.perf_counter()
            for c in ctrls[: len(block)]:
                d.ctrl[:] = c
                mujoco.mj_step(m, d, nstep=sim.n_substeps)
            t_bare += time.perf_counter() - t
            same &= bool(np.array_equal(d.qpos, sim.data.qpos))
        rows.append((mode, args.steps, sim.n_substeps, t_env / args.steps * 1e3, t_bare / args.steps * 1e3,
                     t_env / t_bare, t_first * 1e3, same))
        env.close()
    print(f"{'control mode':12s} {'steps':>6s} {'substeps':>8s} {'env ms/step':>12s} {'mj_step ms':>11s} {'ratio':>6s}"
          f" {'first step ms':>14s} {'same trajectory':>15s}")
    for r in rows:
        print(f"{r[0]:12s} {r[1]:6d} {r[2]:8d} {r[3]:12.3f} {r[4]:11.3f} {r[5]:6.2f} {r[6]:14.1f} {str(r[7]):>15s}")


if __name__ == "__main__":
    main()
