"""Choose MuJoCo's headless OpenGL backend before mujoco is imported.

EGL (Mesa llvmpipe or a GPU driver) is preferred, OSMesa is the fallback. The choice only sets
``MUJOCO_GL`` when the user has not; rendering code calls :func:`require_gl` to turn a missing
backend into an actionable message instead of MuJoCo's "an OpenGL platform library has not been
loaded".
"""

from __future__ import annotations

import ctypes.util
import os

_CANDIDATES = (("egl", ("EGL",)), ("osmesa", ("OSMesa",)))


def _available(libs: tuple[str, ...]) -> bool:
    return all(ctypes.util.find_library(lib) is not None for lib in libs)


def select_gl_backend() -> str | None:
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    if os.environ.get("DISPLAY"):
        return None  # a real display: let MuJoCo use GLFW
    for name, libs in _CANDIDATES:
        if _available(libs):
            os.environ["MUJOCO_GL"] = name
            os.environ.setdefault("PYOPENGL_PLATFORM", name)
            return name
    # No backend: physics still works; only rendering will fail (with require_gl's message).
    os.environ["MUJOCO_GL"] = "disabled"
    return None


class RenderBackendError(RuntimeError):
    pass


def require_gl() -> str:
    backend = os.environ.get("MUJOCO_GL", "")
    if backend in ("", "disabled"):
        raise RenderBackendError(
            "No headless OpenGL backend found for MuJoCo rendering. Install one of: "
            "`apt-get install -y libegl1 libgl1` (EGL, preferred) or `apt-get install -y libosmesa6` "
            "(OSMesa), then rerun; or set MUJOCO_GL explicitly."
        )
    return backend
