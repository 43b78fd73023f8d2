"""Every exception type the package defines survives pickle, so a worker process's error reaches the
parent intact: an exception that cannot be unpickled kills the pool's result thread and the run hangs
(it did, with ``DatasetError(path, field, message)``).

The classes are found by importing every module of the package, so a new exception type fails
:func:`test_exception_round_trips_through_pickle` until it is given sample constructor arguments in
:data:`SAMPLES` (key: ``"<module>.<ClassName>"``, value: the positional arguments of a typical
``raise``), and a renamed or removed one fails :func:`test_every_sample_names_an_exception_class`.
"""

from __future__ import annotations

import importlib
import inspect
import pickle
import pkgutil

import pytest

# h2g_bench.envs and h2g_bench.methods are installed from the top-level envs/ and methods/ folders
# (setuptools package-dir), so they are not below h2g_bench.__path__ and are walked on their own.
PACKAGES = ("h2g_bench", "h2g_bench.envs", "h2g_bench.methods")

SAMPLES: dict[str, tuple] = {
    "h2g_bench._gl.RenderBackendError": ("No headless OpenGL backend found",),
    "h2g_bench.cli.CLIError": ("unknown suite 'x'; known: smoke, mini",),
    "h2g_bench.synth.generator.Rejected": ("pair similarity 0.512 below 0.6",),
    "h2g_bench.sim.executor._WouldDraw": (),
    "h2g_bench.data.schema.DatasetError": ("/data/episodes/a.npz", "hand_points", "expected shape (*, *, 3)"),
    "h2g_bench.plan.PlanError": ("poses contain 3 non-finite values",),
    "h2g_bench.process_pool.WorkerStartupError": ("workers died before their first task",),
    "h2g_bench.registry.CheckpointError": ("ck/model.pt: does not match the current model code",),
    "h2g_bench.registry.SettingsError": ("--set n_frames: not an inference-time setting of 'cosmoh2g'",),
    "h2g_bench.registry.UnknownMethodError": ("unknown method 'nope'; known: oracle, retarget",),
    "h2g_bench.run_files.RunFileError": ("runs/smoke/oracle__test__seed0.jsonl", 7, "not a JSON object"),
    "h2g_bench.run_files.RunLockedError": ("runs/smoke/oracle__test__seed0.jsonl is locked by pid 123",),
    "h2g_bench.runner.EpisodeTimeout": ("episode test-000-00 ran past --timeout 12 s",),
    "h2g_bench.runner.RunExistsError": ("runs/smoke/oracle__test__seed0.jsonl exists; pass --resume",),
    "h2g_bench.data.meshes.MeshError": ("objects/a/mesh.obj: mesh file not found",),
    "h2g_bench.render.VideoFormatError": ("v.mp4: writing .mp4 needs ffmpeg: pip install 'h2g-bench[video]'",),
    "h2g_bench.synth.user_objects.ObjectLibraryError": ("objects.csv, row 3: units 'inch' is not one of m, cm, mm",),
    "h2g_bench.results_site.SiteError": ("no result rows of suite 'mini' under runs; run `h2g-bench run` first",),
    "h2g_bench.episode_viewer.ViewerError": ("the 3-D viewer needs plotly: pip install 'h2g-bench[viewer]'",),
}


def _modules() -> list[str]:
    names = []
    for pkg in PACKAGES:
        root = importlib.import_module(pkg)
        names.append(pkg)
        names += [m.name for m in pkgutil.walk_packages(root.__path__, f"{pkg}.")]
    return sorted(set(names))


def exception_classes() -> dict[str, type[BaseException]]:
    """``"<module>.<name>"`` → every BaseException subclass defined (not merely imported) in the package."""
    found: dict[str, type[BaseException]] = {}
    for name in _modules():
        module = importlib.import_module(name)  # an import error fails collection: every module must import
        for obj in vars(module).values():
            if inspect.isclass(obj) and issubclass(obj, BaseException) and obj.__module__ == name:
                found[f"{name}.{obj.__qualname__}"] = obj
    return found


CLASSES = exception_classes()


def _state(e: BaseException) -> tuple:
    """What a round trip must keep: the type, the message, the args and every attribute."""
    return type(e), str(e), e.args, vars(e)


def test_the_walk_finds_the_known_exception_types():
    # guards the walk itself: if it found nothing (a broken PACKAGES), every other test would pass vacuously
    assert {"h2g_bench.data.schema.DatasetError", "h2g_bench.plan.PlanError", "h2g_bench.data.meshes.MeshError",
            "h2g_bench.runner.EpisodeTimeout"} <= set(CLASSES)


@pytest.mark.parametrize("name", sorted(CLASSES))
def test_exception_round_trips_through_pickle(name):
    if name not in SAMPLES:
        pytest.fail(f"{name} has no entry in SAMPLES of {__file__}: add one, "
                    f"'{name}': (<the positional arguments of a typical raise>,)")
    e = CLASSES[name](*SAMPLES[name])
    e.add_note("raised in a worker")  # state added after construction must survive as well
    for protocol in (pickle.DEFAULT_PROTOCOL, pickle.HIGHEST_PROTOCOL):
        back = pickle.loads(pickle.dumps(e, protocol=protocol))
        assert _state(back) == _state(e), (name, protocol)


def test_every_sample_names_an_exception_class():
    assert not sorted(set(SAMPLES) - set(CLASSES)), "SAMPLES entries whose class no longer exists: remove or rename"


def test_a_dataset_error_keeps_its_file_and_field_across_processes(tmp_path):
    # the case that hung runs: raised in a worker process, re-raised here with its attributes
    import concurrent.futures
    import multiprocessing

    from h2g_bench.data.io import Dataset
    from h2g_bench.data.schema import DatasetError

    with concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        with pytest.raises(DatasetError) as info:
            pool.submit(Dataset, tmp_path).result(timeout=120)  # no dataset.json there
    e = info.value
    assert (e.path, e.field) == (str(tmp_path / "dataset.json"), None)
    assert e.message.startswith("dataset.json not found") and str(e) == f"{e.path}: {e.message}"
