"""The transfer-method API (DESIGN §5): protocol, base class, registry and plug-in discovery.

A method is a class with a ``name`` and ``plan(demo, rng) -> GripperPlan``; learned methods also
implement ``fit``, ``save`` and ``load``. Built-in methods register with :func:`register_method`;
third-party packages expose theirs through the entry-point group ``h2g_bench.methods``::

    [project.entry-points."h2g_bench.methods"]
    my-method = "my_pkg.method:MyMethod"

and ``h2g-bench run --method my-method`` finds them without a fork.
"""

from __future__ import annotations

import importlib
import json
from dataclasses import asdict, dataclass, fields, is_dataclass
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from h2g_bench.data.schema import Demo
from h2g_bench.plan import GripperPlan

ENTRY_POINT_GROUP = "h2g_bench.methods"

# Built-in methods by name, with the module that registers each: resolving one imports only its module,
# so a run of `oracle` or `noop` (and its workers) never loads torch (~2 s a process, and ~1 s more at
# its exit). tests/test_registry.py checks that each module registers exactly the names listed here.
BUILTIN_METHODS: dict[str, str] = {
    "oracle": "h2g_bench.methods.oracle", "retarget": "h2g_bench.methods.retarget",
    "computed": "h2g_bench.methods.computed", "mimicfunc": "h2g_bench.methods.mimicfunc",
    "3dflowaction": "h2g_bench.methods.flowaction3d",
    **{name: "h2g_bench.methods.cosmoh2g" for name in ("cosmoh2g", "cosmoh2g-matrix", "cosmoh2g-no-contact-map",
                                                        "cosmoh2g-no-end-action", "cosmoh2g-quat", "direct")},
    "dit": "h2g_bench.methods.dit", "diffusion-policy": "h2g_bench.methods.diffusion_policy",
    "act": "h2g_bench.methods.act", "track2act": "h2g_bench.methods.track2act",
    "im2flow2act": "h2g_bench.methods.im2flow2act", "noop": "h2g_bench.methods.noop",
    "oracle-tracker": "h2g_bench.methods.oracle_tracker",
}
BUILTIN_MODULES = tuple(dict.fromkeys(BUILTIN_METHODS.values()))


@runtime_checkable
class TransferMethod(Protocol):
    name: str

    def plan(self, demo: Demo, *, rng: np.random.Generator) -> GripperPlan: ...


@dataclass
class MethodConfig:
    """Base class of per-method configs; serialised as JSON next to checkpoints."""

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict[str, Any]):
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"{cls.__name__}: unknown config field(s) {sorted(unknown)}")
        return cls(**d)


class BaseMethod:
    """Convenience base: a config dataclass, no-op fit, JSON save/load of the config."""

    name: ClassVar[str] = ""
    config_class: ClassVar[type[MethodConfig]] = MethodConfig
    learned: ClassVar[bool] = False
    # True: the method is handed a private copy of the full Episode (paired gripper trajectory and
    # truth) instead of the Demo. Recorded in every row and marked in every table; only `oracle` and
    # `oracle-tracker` ship so.
    privileged: ClassVar[bool] = False
    # The config fields `run --set` may change. None: every field (a non-learned method has no weights
    # the setting could contradict); a learned method lists the inference-time ones (sampler, steps):
    # changing `n_frames` or `representation` on trained weights measures a model that was never trained.
    inference_settings: ClassVar[tuple[str, ...] | None] = None

    def __init__(self, config: MethodConfig | None = None):
        self.config = config if config is not None else self.config_class()

    def fit(self, train: Any, *, config: Any = None, progress: bool = True) -> None:
        if self.learned:
            raise NotImplementedError(f"{self.name} must implement fit()")

    def save(self, path: str | Path) -> None:
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        cfg = self.config.to_json() if is_dataclass(self.config) else {}
        (path / "config.json").write_text(json.dumps({"method": self.name, "config": cfg}, indent=2))

    @classmethod
    def load(cls, path: str | Path) -> BaseMethod:
        d = json.loads((Path(path) / "config.json").read_text())
        return cls(cls.config_class.from_json(d.get("config", {})))

    def checkpoint_hash(self) -> str:
        return ""

    def plan(self, demo: Demo, *, rng: np.random.Generator) -> GripperPlan:  # pragma: no cover
        raise NotImplementedError


class BasePolicy(BaseMethod):
    """A closed-loop method: it sees the demonstration once and then acts on every observation.

    ``h2g-bench run --method NAME`` runs it over a split like a planning method (same rows, same
    leaderboard, resumable, fault-isolated): ``reset(demo, rng=...)`` before each episode (a
    privileged policy gets the Episode), then ``act(obs)`` at every control step until the episode
    ends (the object leaves the table, or ``H2G-Place-v0``'s 600 steps). The env is made with the
    policy's ``control_mode`` and ``obs_mode`` and never shows the target (``privileged_target`` is
    the policy's ``privileged``). After ``reset`` the policy may set ``arm`` ("left" / "right"; default
    "auto": the arm on the object's side). GOA is that of the grasp the policy executed.
    """

    closed_loop: ClassVar[bool] = True
    control_mode: ClassVar[str] = "ee_delta_pose"
    obs_mode: ClassVar[str] = "state"
    arm: str = "auto"

    def reset(self, demo: Any, *, rng: np.random.Generator) -> None:  # pragma: no cover
        raise NotImplementedError

    def act(self, obs: dict[str, Any]) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def plan(self, demo: Demo, *, rng: np.random.Generator) -> GripperPlan:
        raise TypeError(f"{self.name} is a closed-loop policy: it acts on observations (reset/act), it does not plan")


def is_closed_loop(method: Any) -> bool:
    return bool(getattr(method, "closed_loop", False))


_REGISTRY: dict[str, type] = {}
_DISCOVERED = False


class CheckpointError(ValueError):
    """A checkpoint folder is missing, incomplete or does not match the current model code."""


def stale_warning(method: Any, dataset: Any) -> str | None:
    """A message when a learned method's checkpoint was trained on other data than ``dataset`` holds.

    Compared is the training split itself (``split_hash`` in the provenance), so a dataset whose
    evaluation splits grew is not mistaken for new training data; checkpoints without it fall back to
    the whole dataset's hash.
    """
    prov = getattr(method, "provenance", None) or {}
    if prov.get("split_hash") and prov.get("split"):
        # an eval pack holds no training split but records its hash (synth.eval_packs)
        known = (*dataset.splits(), *getattr(dataset, "meta", {}).get("split_hashes", {}))
        here = dataset.split_hash(prov["split"]) if prov["split"] in known else ""
        if here != prov["split_hash"]:
            return (f"the '{method.name}' checkpoint was trained on a '{prov['split']}' split with hash "
                    f"{prov['split_hash'][:12]}…, this dataset's is {(here or 'missing')[:12]}…: the checkpoint is "
                    f"stale; retrain with `h2g-bench train --method {method.name}`")
        return None
    trained_on = prov.get("dataset_hash")
    if trained_on and dataset.hash and trained_on != dataset.hash:
        return (f"the '{method.name}' checkpoint was trained on dataset {trained_on[:12]}…, this dataset is "
                f"{dataset.hash[:12]}…: the checkpoint is stale; retrain with `h2g-bench train --method {method.name}`")
    return None


class UnknownMethodError(KeyError):
    def __str__(self) -> str:
        return str(self.args[0])


def register_method(name: str):
    """Class decorator: make a method available as ``name``."""

    def deco(cls):
        if name in _REGISTRY and _REGISTRY[name] is not cls:
            raise ValueError(f"method name '{name}' is already registered by {_REGISTRY[name].__module__}")
        cls.name = name
        _REGISTRY[name] = cls
        return cls

    return deco


def discover(force: bool = False) -> dict[str, type]:
    """Import built-in methods and load every ``h2g_bench.methods`` entry point."""
    global _DISCOVERED
    if _DISCOVERED and not force:
        return dict(_REGISTRY)
    for mod in BUILTIN_MODULES:
        importlib.import_module(mod)
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in _REGISTRY:
            continue
        try:
            obj = ep.load()
        except Exception as e:  # a broken plug-in must not break the suite
            import warnings

            warnings.warn(f"could not load method plug-in '{ep.name}' ({ep.value}): {e}", stacklevel=2)
            continue
        if ep.name not in _REGISTRY:
            obj.name = getattr(obj, "name", "") or ep.name
            _REGISTRY[ep.name] = obj
    _DISCOVERED = True
    return dict(_REGISTRY)


def available_methods() -> list[str]:
    return sorted(discover())


def get_method_class(name: str) -> type:
    """A registered name, or ``package.module:Class`` for a method that is not registered at all."""
    if ":" in name:
        mod, _, attr = name.partition(":")
        try:
            return getattr(importlib.import_module(mod), attr)
        except (ImportError, AttributeError) as e:
            raise UnknownMethodError(f"cannot import method '{name}': {e}") from e
    if name in BUILTIN_METHODS and name not in _REGISTRY:  # a built-in: its own module only
        importlib.import_module(BUILTIN_METHODS[name])
    if name in _REGISTRY:  # built-ins are registered first, so a plug-in cannot shadow one (as in discover)
        return _REGISTRY[name]
    methods = discover()
    if name not in methods:
        raise UnknownMethodError(f"unknown method '{name}'; known methods: {', '.join(sorted(methods))}")
    return methods[name]


def is_privileged(method: Any) -> bool:
    """Whether a method (class or instance) reads the full Episode. ``needs_episode`` is the older
    spelling of the same declaration and counts too: a plug-in cannot opt out of being marked."""
    return bool(getattr(method, "privileged", False) or getattr(method, "needs_episode", False))


class SettingsError(ValueError):
    """``--set`` names a field the method does not declare as an inference-time setting."""


def check_settings(cls: type, overrides: dict[str, Any]) -> None:
    allowed = getattr(cls, "inference_settings", None)
    if allowed is None or not overrides:
        return
    bad = sorted(set(overrides) - set(allowed))
    if bad:
        name = getattr(cls, "name", "") or cls.__name__
        raise SettingsError(
            f"{', '.join(bad)} {'is' if len(bad) == 1 else 'are'} not an inference-time setting of '{name}' "
            f"(changing it on trained weights measures a model that was never trained; retrain with "
            f"`h2g-bench train --set ...`); settings: {', '.join(allowed) or 'none'}")


def make_method(name: str, checkpoint: str | Path | None = None, **overrides: Any):
    cls = get_method_class(name)
    check_settings(cls, overrides)
    if checkpoint is not None:
        m = cls.load(checkpoint)
        if overrides:  # inference-time settings (sampler, steps) on top of the stored config
            m.config = type(m.config).from_json({**m.config.to_json(), **overrides})
        return m
    if hasattr(cls, "from_defaults"):
        return cls.from_defaults(**overrides)
    cfg_cls = getattr(cls, "config_class", None)
    if cfg_cls is not None and overrides:
        return cls(cfg_cls(**overrides))
    return cls()
