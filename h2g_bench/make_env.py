"""``gym.make("H2G-Place-v0", suite=..., ...)``: a suite name resolved to its dataset, then the env.

This sits above both the env (which only reads the dataset format) and the generator (which builds
suites), so that neither imports the other: ``PlaceEnv`` takes a dataset, and this entry point turns
``suite=`` into one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from h2g_bench.envs.place import PlaceEnv


def make_place_env(*, dataset: Any = None, suite: str = "mini", **kwargs: Any) -> PlaceEnv:
    """The env on ``dataset`` (a folder or a Dataset), else on the cached dataset of ``suite``."""
    if dataset is None:
        from h2g_bench.synth.suites import ensure_suite

        dataset = Path(ensure_suite(suite))
    return PlaceEnv(dataset=dataset, **kwargs)
