"""h2g-bench: a benchmark suite for hand-to-gripper transfer on a simulated Galaxea R1 Lite.

Importing the package picks a headless OpenGL backend for MuJoCo (before mujoco is imported
anywhere) and registers the Gymnasium environments (``gym.make("H2G-Place-v0")``).
"""

from __future__ import annotations

from h2g_bench._gl import select_gl_backend

select_gl_backend()

__version__ = "0.1.0"


def _register() -> None:
    from h2g_bench.envs import register_envs

    register_envs()


_register()
