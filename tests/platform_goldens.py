"""Per-platform expectations for the bit-exact tests (why: ``h2g_bench.numeric_platform``).

The committed artefacts (``leaderboard/runs``, ``tests/fixtures/mini-sample``, the ``smoke`` pack) were
computed on one numeric platform; another CPU family computes other bits from the same code and seed.
A bit-exact test therefore asks :func:`expect_exact` for what *this* platform must reproduce:

- the platform's own recording in ``tests/fixtures/platforms/<platform>.json``, when one exists and was
  made from the committed artefact as it is now (its sha256 is stored beside the values);
- else the committed value itself, exactly (the recording platform, or one not measured yet) — unless the
  artefact names the platform it was computed on and that is another one: then only ``weak``, with a
  warning (nobody has measured what this platform computes).

A recording made from an older artefact is stale (the artefact was rebuilt elsewhere): the test then
checks only ``weak`` — what every platform must agree on, e.g. which episodes a run scored — and warns
that the platform needs re-recording. Record with ``H2G_RECORD_PLATFORM=1 make test-fast`` (plus the
slow tests named in the failure) on a machine of that platform; it stores a value only where the
platform differs from the committed one, and never asserts.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

from h2g_bench.numeric_platform import numeric_platform

PLATFORMS = Path(__file__).parent / "fixtures" / "platforms"


def recording() -> bool:
    return os.environ.get("H2G_RECORD_PLATFORM") == "1"


def _file(platform: str) -> Path:
    return PLATFORMS / f"{platform}.json"


def _load(platform: str) -> dict[str, Any]:
    f = _file(platform)
    return json.loads(f.read_text()) if f.exists() else {}


def _digest(source: Path) -> str:
    return hashlib.sha256(source.read_bytes()).hexdigest()


def expect_exact(name: str, fresh: Any, committed: Any, source: Path,
                 weak: Callable[[Any, Any], None] | None = None, committed_platform: str | None = None) -> None:
    """Assert that ``fresh`` (computed now) is what this platform computes for ``name``.

    ``committed`` is the value as committed (derived from the file ``source``); ``weak(fresh, committed)``
    asserts what must hold on every platform. JSON round-trips floats exactly, so recorded rows compare
    bit for bit. ``committed_platform``: where the artefact says it was computed (rows and datasets record
    it from revision 4 on). On another platform with no recording the exact values are unknown, so only
    ``weak`` is asserted, with a warning; an artefact that does not say is required exactly (the
    behaviour before artefacts recorded their platform).
    """
    fresh = json.loads(json.dumps(fresh))  # the form a recording has (tuples → lists, int keys → str)
    committed = json.loads(json.dumps(committed))
    platform, digest = numeric_platform(), _digest(source)
    if recording():
        if weak is not None:
            weak(fresh, committed)
        data = _load(platform)
        if fresh == committed:
            data.pop(name, None)
        else:
            repo = Path(__file__).resolve().parent.parent
            shown = source.resolve().relative_to(repo) if source.resolve().is_relative_to(repo) else source
            data[name] = {"source": str(shown), "sha256": digest, "value": fresh}
        PLATFORMS.mkdir(parents=True, exist_ok=True)
        if data:
            _file(platform).write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
        elif _file(platform).exists():
            _file(platform).unlink()
        return
    rec = _load(platform).get(name)
    if rec is None and committed_platform not in (None, platform) and fresh != committed:
        warnings.warn(f"{name}: computed on {committed_platform}; this platform ({platform}) has no recording, so "
                      "only the platform-independent checks ran (record it: tests/platform_goldens.py)", stacklevel=2)
        if weak is not None:
            weak(fresh, committed)
    elif rec is None:
        assert fresh == committed, (
            f"{name}: this platform ({platform}) computes other values than the committed ones and has no "
            f"recording in {_file(platform)}; if only the platform differs, record it (tests/platform_goldens.py)",
            _diff(fresh, committed))
    elif rec["sha256"] == digest:
        assert fresh == rec["value"], (f"{name}: differs from this platform's recording ({_file(platform)})",
                                       _diff(fresh, rec["value"]))
    else:
        warnings.warn(f"{name}: the recording for {platform} was made from an older {rec['source']}; only the "
                      "platform-independent checks ran (re-record on this platform)", stacklevel=2)
        if weak is not None:
            weak(fresh, committed)


def _diff(a: Any, b: Any) -> Any:
    """A short account of where two JSON values differ (the first few keys)."""
    if isinstance(a, dict) and isinstance(b, dict):
        keys = [k for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
        return {k: _diff(a.get(k), b.get(k)) for k in keys[:4]}
    return (a, b)
