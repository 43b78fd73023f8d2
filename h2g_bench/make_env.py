"""``gym.make("H2G-Place-v0", suite=..., ...)``: a suite name resolved to its dataset, then the env.

This sits above both the env (which only reads the dataset format) and the generator (which builds
suites), so that neither imports the other: ``PlaceEnv`` takes a dataset, and this entry point turns
``suite=`` into one.

Making an env never generates data in the caller's process (a suite takes minutes to an hour, on a
process pool that a vector env's workers would each start): a suite that is not cached yet is an
error at ``gym.make``, naming the command that generates it. A split the dataset lacks is one too.
"""

from __future__ import annotations

from typing import Any

from h2g_bench.data.io import Dataset
from h2g_bench.envs.place import PlaceEnv


def make_place_env(*, dataset: Any = None, suite: str = "mini", data_seed: int = 0, data_revision: int | None = None,
                   split: str = "test", **kwargs: Any) -> PlaceEnv:
    """The env on ``dataset`` (a folder or a Dataset), else on the cached dataset of ``suite``."""
    if dataset is None:
        dataset = Dataset(cached_suite(suite, data_seed, data_revision, split))
    elif not isinstance(dataset, Dataset):
        dataset = Dataset(dataset)
    if kwargs.get("episodes") is None and split not in dataset.splits():
        raise ValueError(f"split '{split}' is not in {dataset.root} (it has: {', '.join(dataset.splits())})")
    # the step limit is Gymnasium's TimeLimit (registered max_episode_steps, or gym.make's own), not a
    # second one inside the env that would cut a longer limit short
    kwargs.setdefault("max_episode_steps", None)
    return PlaceEnv(dataset=dataset, split=split, **kwargs)


def cached_suite(suite: str, data_seed: int = 0, data_revision: int | None = None, split: str | None = None):
    """The folder of a generated suite (for an evaluation ``split`` with the committed eval pack's
    evaluation splits, or the pack alone where the suite is not generated here);
    a clear error with the command to run where neither is here."""
    from h2g_bench.synth.suites import GENERATOR_REVISION, SUITES, eval_dataset, generator_config, suite_root

    if suite not in SUITES:
        raise ValueError(f"unknown suite '{suite}'; known: {', '.join(SUITES)}")
    revision = GENERATOR_REVISION if data_revision is None else data_revision
    generator_config(revision)  # an unknown revision is an error here too
    root = suite_root(suite, data_seed, revision)
    if split is not None:  # for an evaluation split, the committed pack's bytes (suites.served_suite)
        root = eval_dataset(suite, data_seed, revision, split) or root
    if not (root / "dataset.json").exists():
        extra = (f" --data-seed {data_seed}" if data_seed else "") + (
            f" --data-revision {revision}" if data_revision is not None else "")
        raise FileNotFoundError(f"the '{suite}' suite is not generated yet ({root}); run\n"
                                f"  h2g-bench data generate --suite {suite}{extra}\n"
                                "first (or pass dataset=DIR)")
    return root
