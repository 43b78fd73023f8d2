"""``LearnedMethod``: the checkpoint folder every learned method shares (save, strict load, hash,
provenance, the shipped default).

A checkpoint folder holds ``model.pt`` (the state dicts of the method's networks, by name, stored
as float16), ``config.json`` (method name + config) and ``provenance.json`` (how it was trained).
Loading is strict: a missing or extra network, a missing or mis-shaped tensor is a
:class:`~h2g_bench.registry.CheckpointError` naming the file. Float16 storage halves what a shipped
checkpoint costs the repository; the rounding (~1e-3 relative) is applied to the live model before
hashing or saving, so a trained model and its reloaded copy plan identically.

Subclasses set ``config_class``, ``checkpoint_dir`` (where ``<name>-cpu-mini`` is shipped) and
implement ``nets()`` and ``make_config(preset, **overrides)``.
"""

from __future__ import annotations

import hashlib
import io
import json
import platform
from pathlib import Path
from typing import Any, ClassVar

import torch

from h2g_bench.data.io import atomic_write_bytes, atomic_write_json
from h2g_bench.registry import BaseMethod, CheckpointError, MethodConfig

MODEL_FILE, CONFIG_FILE, PROVENANCE_FILE = "model.pt", "config.json", "provenance.json"


class LearnedMethod(BaseMethod):
    learned = True
    inference_settings: ClassVar[tuple[str, ...] | None] = ()  # nothing, unless a method lists its own
    default_overrides: ClassVar[dict[str, Any]] = {}  # what a registered variant changes (ablations)
    checkpoint_dir: ClassVar[Path | None] = None

    def __init__(self, config: MethodConfig | None = None):
        super().__init__(config if config is not None else self.make_config("cpu"))
        self.provenance: dict[str, Any] = {}
        self._hash = ""

    @classmethod
    def make_config(cls, preset: str = "cpu", **overrides: Any) -> MethodConfig:  # pragma: no cover
        raise NotImplementedError

    def nets(self) -> dict[str, torch.nn.Module]:  # pragma: no cover
        """The networks whose weights make up the checkpoint, by name."""
        raise NotImplementedError

    # -- weights --------------------------------------------------------------------------
    def state_bytes(self) -> bytes:
        buf = io.BytesIO()
        torch.save({k: {n: (t.half() if t.is_floating_point() else t) for n, t in v.state_dict().items()}
                    for k, v in self.nets().items()}, buf)
        return buf.getvalue()

    def round_to_storage(self) -> None:
        with torch.no_grad():
            for net in self.nets().values():
                for t in net.state_dict().values():
                    if t.is_floating_point():
                        t.copy_(t.half().float())

    def trained(self) -> None:
        """Call after changing weights (training): the hash is recomputed on next use."""
        self._hash = ""

    def checkpoint_hash(self) -> str:
        if not self._hash:
            self.round_to_storage()
            self._hash = hashlib.sha256(self.state_bytes()).hexdigest()[:16]
        return self._hash

    # -- folders --------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        self.round_to_storage()
        data = self.state_bytes()
        atomic_write_bytes(path / MODEL_FILE, data)
        atomic_write_json(path / CONFIG_FILE, {"method": self.name, "config": self.config.to_json()})
        prov = {**self.provenance, "checkpoint_hash": hashlib.sha256(data).hexdigest()[:16],
                "torch": torch.__version__, "python": platform.python_version(), "weights_dtype": "float16"}
        atomic_write_json(path / PROVENANCE_FILE, prov)
        self._hash = prov["checkpoint_hash"]

    @classmethod
    def load(cls, path: str | Path) -> LearnedMethod:
        """Strict load: a checkpoint whose tensors do not match the current model code is an error."""
        path = Path(path)
        for f in (CONFIG_FILE, MODEL_FILE):
            if not (path / f).exists():
                raise CheckpointError(f"{path / f}: missing (a checkpoint folder holds {CONFIG_FILE} and {MODEL_FILE})")
        meta = json.loads((path / CONFIG_FILE).read_text())
        # a config written before the learned methods had their own config classes reads too
        read = getattr(cls.config_class, "from_legacy", cls.config_class.from_json)
        try:
            cfg = read(meta.get("config", {}))
        except (TypeError, ValueError) as e:
            raise CheckpointError(f"{path / CONFIG_FILE} [field 'config']: {e}") from e
        m = cls(cfg)
        data = (path / MODEL_FILE).read_bytes()
        state = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
        nets = m.nets()
        try:
            if set(state) != set(nets):
                raise KeyError(f"networks {sorted(state)} stored, the config needs {sorted(nets)}")
            for k, net in nets.items():
                net.load_state_dict({n: t.float() if t.is_floating_point() else t for n, t in state[k].items()},
                                    strict=True)
                net.eval()
        except (KeyError, RuntimeError) as e:
            raise CheckpointError(f"{path / MODEL_FILE}: does not match the current model code: {e}") from e
        if (path / PROVENANCE_FILE).exists():
            m.provenance = json.loads((path / PROVENANCE_FILE).read_text())
        m._hash = hashlib.sha256(data).hexdigest()[:16]
        return m

    @classmethod
    def shipped_checkpoint(cls) -> Path:
        if cls.checkpoint_dir is None:
            raise CheckpointError(f"'{cls.name}' ships no checkpoint")
        return cls.checkpoint_dir / f"{cls.name}-cpu-mini"

    @classmethod
    def shipped_with_hash(cls, weights: str) -> Path | None:
        """The shipped checkpoint folder of this method whose weights hash to ``weights`` (as rows record
        it), or None: result rows name weights, not folders, and a method ships more than its default
        (a training-seed twin, ``<name>-train-seed1-cpu-mini``; the ablations sharing a folder)."""
        if cls.checkpoint_dir is None or not weights:
            return None
        for prov in sorted(cls.checkpoint_dir.glob(f"*/{PROVENANCE_FILE}")):
            folder = prov.parent
            try:
                same = json.loads(prov.read_text()).get("checkpoint_hash") == weights
                same = same and json.loads((folder / CONFIG_FILE).read_text()).get("method") == cls.name
            except (OSError, ValueError):
                continue
            if same and (folder / MODEL_FILE).exists():
                return folder
        return None

    @classmethod
    def from_defaults(cls, **overrides: Any) -> LearnedMethod:
        """The checkpoint shipped in the repository (trained with the CPU config on ``mini``)."""
        path = cls.shipped_checkpoint()
        if not (path / MODEL_FILE).exists():
            raise CheckpointError(
                f"no checkpoint is shipped for '{cls.name}' (looked in {path}); train one with\n"
                f"  h2g-bench train --method {cls.name} --out {path}\n"
                f"or pass --checkpoint DIR")
        m = cls.load(path)
        if overrides:
            m.config = type(m.config).from_json({**m.config.to_json(), **overrides})
        return m
