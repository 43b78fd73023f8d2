"""h2g-bench: a benchmark suite for hand-to-gripper transfer on a simulated Galaxea R1 Lite.

Importing the package pins NumPy, OpenBLAS and PyTorch to the reference AVX2 kernels (so an AVX-512
machine computes the committed bits; ``numeric_platform.pin_reference_simd``), picks a headless
OpenGL backend for MuJoCo (before mujoco is imported anywhere) and registers
the Gymnasium environments (``gym.make("H2G-Place-v0")``).
"""

from __future__ import annotations

from h2g_bench.numeric_platform import pin_reference_simd

pin_reference_simd()  # first: the libraries read it when they load (numeric_platform's docstring says why)

from h2g_bench._gl import select_gl_backend  # noqa: E402

select_gl_backend()

__version__ = "0.1.0"


def _register() -> None:
    from h2g_bench.envs import register_envs

    register_envs()


_register()
