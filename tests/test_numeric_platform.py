"""The numeric platform that scopes bit-exact claims, and the per-platform goldens built on it."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import warnings

import mujoco
import numpy as np
import platform_goldens
import pytest

from h2g_bench.numeric_platform import blas_core, numeric_platform, simd_level


def test_the_platform_names_the_machine_its_kernels_and_the_versions_that_decide_the_bits():
    key = numeric_platform()
    assert key == f"{platform.machine()}-{simd_level()}-{blas_core()}-numpy{np.__version__}-mujoco{mujoco.__version__}"
    assert blas_core() not in ("none", "unknown") and simd_level() != "unknown"


@pytest.mark.skipif(platform.machine() != "x86_64", reason="OpenBLAS core names are x86's")
def test_other_blas_kernels_are_another_platform():
    """Forcing OpenBLAS's Sandybridge kernels changes the oracle's rows (measured); the key must see it."""
    out = subprocess.run([sys.executable, "-c", "from h2g_bench.numeric_platform import numeric_platform as p; print(p())"],
                         env={**os.environ, "OPENBLAS_CORETYPE": "Sandybridge"}, capture_output=True, text=True,
                         check=True).stdout.strip()
    assert "-Sandybridge-" in out and out != numeric_platform()


def test_a_generated_dataset_records_where_its_bytes_were_computed(smoke):
    made_on = smoke.meta.get("numeric_platform")
    assert made_on is None or made_on.count("-") >= 4  # caches written before the field existed lack it


@pytest.fixture()
def goldens(tmp_path, monkeypatch):
    monkeypatch.setattr(platform_goldens, "PLATFORMS", tmp_path / "platforms")
    monkeypatch.setattr(platform_goldens, "numeric_platform", lambda: "cpu-A")
    source = tmp_path / "committed.txt"
    source.write_text("v1")
    return source


def test_a_platform_without_a_recording_must_reproduce_the_committed_value(goldens):
    platform_goldens.expect_exact("x", {"a": 1.0}, {"a": 1.0}, goldens)
    with pytest.raises(AssertionError, match="cpu-A"):
        platform_goldens.expect_exact("x", {"a": 1.0000001}, {"a": 1.0}, goldens)


def test_a_recording_holds_only_differences_and_is_then_required_bit_for_bit(goldens, monkeypatch):
    monkeypatch.setenv("H2G_RECORD_PLATFORM", "1")
    platform_goldens.expect_exact("same", [1], [1], goldens)
    assert not (platform_goldens.PLATFORMS / "cpu-A.json").exists()  # nothing differs: nothing recorded
    platform_goldens.expect_exact("x", {"a": 2.5}, {"a": 1.0}, goldens)
    monkeypatch.delenv("H2G_RECORD_PLATFORM")
    platform_goldens.expect_exact("x", {"a": 2.5}, {"a": 1.0}, goldens)
    with pytest.raises(AssertionError, match="recording"):
        platform_goldens.expect_exact("x", {"a": 1.0}, {"a": 1.0}, goldens)  # the committed value is not this platform's
    monkeypatch.setattr(platform_goldens, "numeric_platform", lambda: "cpu-B")
    with pytest.raises(AssertionError):
        platform_goldens.expect_exact("x", {"a": 2.5}, {"a": 1.0}, goldens)  # another platform's recording is not ours


def test_a_recording_of_an_older_artefact_falls_back_to_the_platform_independent_check(goldens, monkeypatch):
    monkeypatch.setenv("H2G_RECORD_PLATFORM", "1")
    platform_goldens.expect_exact("x", {"a": 2.5}, {"a": 1.0}, goldens)
    monkeypatch.delenv("H2G_RECORD_PLATFORM")
    goldens.write_text("v2")  # the committed artefact was rebuilt on another platform

    def weak(fresh, committed):
        assert sorted(fresh) == sorted(committed)

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        platform_goldens.expect_exact("x", {"a": 3.0}, {"a": 1.0}, goldens, weak=weak)
    assert any("re-record" in str(w.message) for w in caught)
    with pytest.raises(AssertionError):
        platform_goldens.expect_exact("x", {"b": 3.0}, {"a": 1.0}, goldens, weak=weak)


def test_an_artefact_computed_on_another_platform_is_checked_only_platform_independently_there(goldens):
    """Rows record their numeric platform: where this one differs and has no recording, nobody knows the
    exact values, so the weak check runs (and warns); on the artefact's own platform the bits are required."""

    def weak(fresh, committed):
        assert sorted(fresh) == sorted(committed)

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        platform_goldens.expect_exact("x", {"a": 3.0}, {"a": 1.0}, goldens, weak=weak, committed_platform="cpu-B")
    assert any("computed on cpu-B" in str(w.message) for w in caught)
    with pytest.raises(AssertionError):  # the weak check still runs
        platform_goldens.expect_exact("x", {"b": 3.0}, {"a": 1.0}, goldens, weak=weak, committed_platform="cpu-B")
    with pytest.raises(AssertionError, match="cpu-A"):  # computed here: exact
        platform_goldens.expect_exact("x", {"a": 3.0}, {"a": 1.0}, goldens, weak=weak, committed_platform="cpu-A")


def test_every_row_names_the_platform_it_was_computed_on_and_it_is_not_part_of_the_result(smoke, tmp_path):
    from h2g_bench.numeric_platform import numeric_platform
    from h2g_bench.runner import CIRCUMSTANCE_FIELDS, RunSpec, run

    spec = RunSpec(method="noop", suite="smoke", split="test", seed=0, dataset_root=str(smoke.root))
    _, rows = run(spec, episodes=smoke.episode_ids("test")[:1], out=tmp_path, progress=False)
    assert rows[0]["numeric_platform"] == numeric_platform()
    assert "numeric_platform" in CIRCUMSTANCE_FIELDS


def _fresh(code: str, **env: str) -> str:
    from h2g_bench.numeric_platform import REFERENCE_SIMD_ENV

    base = {k: v for k, v in os.environ.items() if k not in REFERENCE_SIMD_ENV}
    base.pop("H2G_BENCH_NATIVE_SIMD", None)
    return subprocess.run([sys.executable, "-c", code], env={**base, **env}, capture_output=True, text=True,
                          check=True).stdout.strip()


def _cpu_has_avx2() -> bool:
    from numpy._core._multiarray_umath import __cpu_features__

    return bool(__cpu_features__.get("AVX2") and __cpu_features__.get("FMA3"))


@pytest.mark.skipif(platform.machine() != "x86_64" or not _cpu_has_avx2(), reason="the reference is x86-64 AVX2")
def test_importing_the_package_first_computes_on_the_reference_kernels_whatever_the_cpu():
    """On an AVX-512 CPU unpinned NumPy dispatches X86_V4/AVX512_ICL loops, OpenBLAS SkylakeX kernels
    and ATen AVX512 ones: other bits than every committed artefact's. Importing h2g_bench first pins
    all three to the AVX2 path, in the process and in the workers it spawns (they inherit the variables)."""
    out = _fresh("import h2g_bench, torch; from h2g_bench.numeric_platform import simd_level, blas_core;"
                 "print(simd_level(), blas_core(), torch.backends.cpu.get_cpu_capability())")
    assert out.split() == ["X86_V3", "Haswell", "AVX2"]


def test_the_pin_keeps_a_users_value_and_can_be_turned_off():
    code = "import os, h2g_bench; print(os.environ.get('OPENBLAS_CORETYPE'), os.environ.get('ATEN_CPU_CAPABILITY'))"
    assert _fresh(code, OPENBLAS_CORETYPE="Sandybridge").split() == ["Sandybridge", "avx2"]
    assert _fresh(code, H2G_BENCH_NATIVE_SIMD="1").split() == ["None", "None"]


def test_a_pin_that_comes_after_numpy_warns_only_where_numpy_already_runs_wider_kernels():
    code = ("import warnings; warnings.simplefilter('error'); import numpy\n"
            "try:\n    import h2g_bench; print('quiet')\nexcept RuntimeWarning as e:\n    print('warned')")
    # a fresh process without the variables shows the CPU's own dispatch
    native_wide = _fresh("import numpy._core._multiarray_umath as m; print(bool(m.__cpu_features__.get('X86_V4')))")
    assert _fresh(code) == ("warned" if native_wide == "True" else "quiet")
    assert _fresh(code, NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL AVX512_SPR") == "quiet"
