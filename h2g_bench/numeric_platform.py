"""Which floating-point platform this process computes on: the scope of every bit-for-bit claim.

The suite's numbers are deterministic for a seed, but "the same bytes" holds only on the same numeric
platform. OpenBLAS (inside NumPy and SciPy) picks its kernels when it loads, by the CPU (``Haswell``
for AVX2, ``SkylakeX`` for AVX-512, …), and those kernels sum in different orders; NumPy likewise
picks SIMD loops by the CPU (``X86_V3`` = AVX2/FMA, ``X86_V4`` = AVX-512). The generator and the
contact simulation are chaotic enough that one last-bit difference moves a grasp choice or a contact.
Measured on 2026-12-18 with the locked versions on an AVX2-only AMD EPYC: forcing OpenBLAS's
``Sandybridge`` kernels (``OPENBLAS_CORETYPE``) instead of its ``Haswell`` ones changes the oracle's
rows on the 9 test episodes of ``tests/fixtures/mini-sample``; and against the committed rows and the
``smoke`` pack (made on the machines of sessions 1–13) this machine differs in every re-executed
oracle row and in every split hash it regenerates.

That is why the evaluation splits are committed as packs (one set of bytes for everyone), why the
versions are locked (``constraints.txt``), why generated datasets record this string, and why the
bit-exact tests compare with the committed artefact or with this platform's recording of it
(``tests/platform_goldens.py``, ``tests/fixtures/platforms/``).
"""

from __future__ import annotations

import functools
import platform


@functools.lru_cache(maxsize=1)
def simd_level() -> str:
    """The most capable SIMD target NumPy dispatches to here (``"baseline"`` when it dispatches to none)."""
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:  # a NumPy without the private module: the platform is then only the machine
        return "unknown"
    found = [t for t in __cpu_dispatch__ if __cpu_features__.get(t)]
    return found[-1] if found else "baseline"


@functools.lru_cache(maxsize=1)
def blas_core() -> str:
    """The kernel family OpenBLAS chose for NumPy here (``"Haswell"``, ``"SkylakeX"``, …)."""
    import numpy  # noqa: F401  (loads NumPy's BLAS, so that threadpoolctl can see it)
    from threadpoolctl import threadpool_info

    blas = [lib for lib in threadpool_info() if lib.get("internal_api") == "openblas"]
    blas.sort(key=lambda lib: "numpy.libs" not in lib.get("filepath", ""))  # NumPy's own copy first
    return str(blas[0].get("architecture") or "unknown") if blas else "none"


@functools.lru_cache(maxsize=1)
def numeric_platform() -> str:
    """``machine-SIMD-BLAS`` plus the versions that decide floating-point results, e.g.
    ``x86_64-X86_V3-Haswell-numpy2.4.6-mujoco4.0.1``: processes with the same string compute the same
    bits for the same seed (what the tests' per-platform hashes rely on)."""
    import mujoco
    import numpy

    return (f"{platform.machine()}-{simd_level()}-{blas_core()}-numpy{numpy.__version__}"
            f"-mujoco{mujoco.__version__}")
