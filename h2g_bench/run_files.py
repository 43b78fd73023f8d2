"""Run files: one JSON object per line, appended whole, read strictly, written by one run at a time.

A run file ``runs/<suite>/<name>__<split>__seed<S>.jsonl`` is the only record of hours of
evaluation, so reading it never guesses:

* a torn **last** line (a writer killed mid-line: the file does not end in a newline) is dropped and
  repaired on ``--resume``; any other line that is not a JSON object (undecodable, ``null``,
  ``[1, 2]``, invalid UTF-8) is a :class:`RunFileError` naming the file and the line — silently
  skipping it would shrink n without a word;
* :func:`append_row` checks that every byte reached the file (a full disk must not leave a half row
  counted as written) and cuts a partial write back off;
* :func:`run_lock` holds ``<run>.jsonl.lock`` (``flock``: released when the process dies, however it
  dies) so two runs cannot interleave rows in one file;
* rows ``--resume`` sets aside (other episode contents, other weights, other settings) go to
  ``<run>.jsonl.stale``, a name no reader of results picks up (:data:`STALE_SUFFIXES` also covers the
  ``.stale.jsonl`` files of earlier versions).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

STALE_SUFFIX = ".stale"  # appended to the run file's name: runs/mini/x__test__seed0.jsonl.stale
STALE_SUFFIXES = (".jsonl.stale", ".stale.jsonl")  # current and legacy names of set-aside rows


class RunFileError(ValueError):
    """A run file has a line that is not a complete JSON object (not the torn last line)."""

    def __init__(self, path: Any, line: int, message: str):
        self.path, self.line, self.message = str(path), int(line), message
        super().__init__(f"{self.path}:{self.line}: {message} (fix or delete that line, then rerun)")

    def __reduce__(self):
        return type(self), (self.path, self.line, self.message), self.__dict__


class RunLockedError(RuntimeError):
    """Another run is writing the same run file."""


def is_stale_file(path: Path) -> bool:
    return path.name.endswith(STALE_SUFFIXES)


def stale_path(path: Path) -> Path:
    return path.with_name(path.name + STALE_SUFFIX)


def read_rows(path: Path) -> list[dict[str, Any]]:
    """Every row of a run file; a torn last line is ignored, any other bad line raises RunFileError."""
    rows, _torn = read_rows_and_tail(path)
    return rows


def read_rows_and_tail(path: Path) -> tuple[list[dict[str, Any]], bool]:
    """(rows, whether a torn last line was dropped)."""
    path = Path(path)
    if not path.exists():
        return [], False
    data = path.read_bytes()
    lines = data.split(b"\n")
    torn_tail = not data.endswith(b"\n") and bool(data)
    rows: list[dict[str, Any]] = []
    torn = False
    for i, raw in enumerate(lines, start=1):
        if not raw.strip():
            continue
        last = i == len(lines)  # only the unterminated remainder after the final newline
        try:
            text = raw.decode("utf-8")
            row = json.loads(text)
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            if last and torn_tail:
                torn = True
                continue
            what = "invalid UTF-8" if isinstance(e, UnicodeDecodeError) else f"not valid JSON ({e.msg})"
            raise RunFileError(path, i, what) from None
        if not isinstance(row, dict):
            raise RunFileError(path, i, f"a row must be a JSON object, got {type(row).__name__}")
        rows.append(row)
    return rows, torn


def encode_row(row: dict[str, Any]) -> bytes:
    return (json.dumps(row, sort_keys=True) + "\n").encode()


def append_row(path: Path, row: dict[str, Any]) -> None:
    """Append one complete line and fsync it; on a short write, cut the file back and raise OSError."""
    data = encode_row(row)
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        start = os.fstat(fd).st_size
        try:
            written = 0
            while written < len(data):
                n = os.write(fd, data[written:])
                if n <= 0:
                    raise OSError(errno.ENOSPC, f"wrote {written} of {len(data)} bytes of a row", str(path))
                written += n
            os.fsync(fd)
        except OSError:
            with contextlib.suppress(OSError):
                os.ftruncate(fd, start)  # no half row left behind to be read as data
            raise
    finally:
        os.close(fd)


def rewrite_rows(path: Path, rows: list[dict[str, Any]]) -> None:
    """Replace a run file with exactly ``rows`` (atomic)."""
    from h2g_bench.data.io import atomic_write_bytes

    atomic_write_bytes(path, b"".join(encode_row(r) for r in rows))


def set_aside(path: Path, rows: list[dict[str, Any]]) -> Path:
    """Append rows to the run's stale file (kept, never read as results)."""
    target = stale_path(path)
    for r in rows:
        append_row(target, r)
    return target


@contextlib.contextmanager
def run_lock(path: Path) -> Iterator[None]:
    """Hold ``<run>.lock`` for the duration; refuse with the holder's pid when another run has it."""
    lock = path.with_name(path.name + ".lock")
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
            raise RunLockedError(f"{path} is being written by another h2g-bench run (pid {holder}; lock file {lock}); "
                                 "wait for it to finish or stop it") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        try:
            yield
        finally:
            with contextlib.suppress(OSError):
                os.ftruncate(fd, 0)
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)
