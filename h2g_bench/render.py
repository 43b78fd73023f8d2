"""Render an executed episode to a video (``h2g-bench render``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from h2g_bench.data.io import Dataset


def render_episode(ds: Dataset, episode_id: str, method: str, out: Path, *, camera: str = "third_person",
                   checkpoint: str | None = None, plan_file: str | None = None, fps: int = 20) -> Path:
    import imageio.v2 as imageio

    from h2g_bench.envs.place import PlaceEnv
    from h2g_bench.plan import GripperPlan
    from h2g_bench.registry import make_method
    from h2g_bench.sim.executor import execute

    ep = ds.load(episode_id)
    if plan_file:
        with np.load(plan_file) as z:
            plan = GripperPlan.from_arrays(z)
    else:
        from h2g_bench.registry import is_privileged

        m = make_method(method, checkpoint)
        demo = ep if is_privileged(m) else ds.demo(episode_id)
        plan = m.plan(demo, rng=np.random.default_rng(0))
    env = PlaceEnv(dataset=ds, render_mode="rgb_array", camera=camera)
    frames: list[np.ndarray] = []
    orig_step = env.step

    def step(action):  # record a frame after every control step
        res = orig_step(action)
        frames.append(env.render())
        return res

    env.step = step  # type: ignore[method-assign]
    try:
        execute(env, plan, ep, seed=0)
    finally:
        env.close()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".gif" or not _has_ffmpeg():
        out = out.with_suffix(".gif") if out.suffix.lower() != ".gif" else out
        imageio.mimsave(out, frames[::2], duration=2 / fps)
    else:
        imageio.mimsave(out, frames, fps=fps)
    return out


def _has_ffmpeg() -> bool:
    try:
        import imageio_ffmpeg  # noqa: F401

        return True
    except ImportError:
        return False
