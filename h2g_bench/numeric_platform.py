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
import os
import platform
import sys
import warnings

# The reference numeric platform: x86-64 with AVX2/FMA (NumPy's X86_V3, OpenBLAS's Haswell kernels).
# The committed eval packs and the recordings in tests/fixtures/platforms were computed on it, and so is
# everything rebuilt from revision 4 on (revision 3's rows are older machines': see the module doc).
# On an AVX-512 CPU the libraries would pick wider kernels that sum in another order, so importing
# h2g_bench asks each of them for the AVX2 code path instead (pin_reference_simd). Each variable is the
# library's own documented switch, read once when the library loads:
REFERENCE_SIMD_ENV: dict[str, str] = {
    # NumPy >= 2: its SIMD loops above X86_V3 are not dispatched to (numpy/_core/src/common/npy_cpu_dispatch)
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    # OpenBLAS (NumPy's and SciPy's copies): the Haswell (AVX2) kernels whatever the CPU
    "OPENBLAS_CORETYPE": "Haswell",
    # PyTorch's ATen kernels: the AVX2 build of each vectorised op
    "ATEN_CPU_CAPABILITY": "avx2",
    # MKL (PyTorch's BLAS on x86-64): no instruction set above AVX2. Not MKL_CBWR: its reproducible mode
    # may take other paths than an AVX2 machine's default, whose results the committed artefacts hold
    "MKL_ENABLE_INSTRUCTIONS": "AVX2",
    # oneDNN (PyTorch's convolutions): no instruction set above AVX2
    "ONEDNN_MAX_CPU_ISA": "AVX2",
    "DNNL_MAX_CPU_ISA": "AVX2",
}
NATIVE_SIMD_OPT_OUT = "H2G_BENCH_NATIVE_SIMD"


def pin_reference_simd() -> list[str]:
    """Ask NumPy, OpenBLAS, PyTorch, MKL and oneDNN for the reference (AVX2) kernels; the variables set.

    Why: measured on 2026-12-20 on an AVX-512 AMD EPYC with the locked versions, unpinned, the
    libraries ran AVX-512 kernels (``x86_64-AVX512_ICL-SkylakeX-…``) and the committed artefacts'
    bits were not reproduced; pinned, the process reports the reference platform string and
    reproduces every NumPy/SciPy/MuJoCo-side artefact (generated datasets, the oracle's, ``computed``'s
    and ``retarget``'s rows) bit for bit. The networks are only as close as the tests' tolerances: with
    ATen on its AVX2 kernels, one chaotic CosmoH2G-matrix plan still took another branch than the AVX2
    machine's (``tests/test_shipped_checkpoints.py``), so torch-side bits are not claimed. Only the
    variables a user has not set are set (a user's choice wins), and ``H2G_BENCH_NATIVE_SIMD=1``
    disables the pin for speed experiments (results then carry their own ``numeric_platform``).
    Effective only before NumPy (and PyTorch) are loaded: importing ``h2g_bench`` first, as its
    entry points and the tests do, guarantees it; otherwise a warning says the pin came too late.
    On a CPU without AVX-512 the variables change nothing (the kernels chosen are the same).
    """
    if os.environ.get(NATIVE_SIMD_OPT_OUT, "") not in ("", "0"):
        return []
    set_now = [k for k in REFERENCE_SIMD_ENV if k not in os.environ]
    for k in set_now:
        os.environ[k] = REFERENCE_SIMD_ENV[k]
    late = [m for m in ("numpy", "torch") if m in sys.modules]
    if late and set_now and _loaded_above_reference():
        warnings.warn(f"h2g_bench was imported after {' and '.join(late)}: the reference SIMD pin "
                      f"({', '.join(set_now)}) cannot apply to them in this process, so results on an "
                      "AVX-512 CPU may differ from the committed ones in the last bits (import h2g_bench "
                      "first, or set the variables in the environment)", RuntimeWarning, stacklevel=3)
    return set_now


def _loaded_above_reference() -> bool:
    """Whether an already-loaded NumPy dispatches above the reference (only then does a late pin matter)."""
    try:
        from numpy._core._multiarray_umath import __cpu_features__
    except ImportError:
        return False
    return bool(__cpu_features__.get("X86_V4"))  # False where NPY_DISABLE_CPU_FEATURES removed it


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
