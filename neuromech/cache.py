"""On-disk cache entries (the compiled kernels of :mod:`neuromech.kernel`, the rate tables of
:mod:`estimation.surrogate`): written atomically, verified before use, rebuilt when damaged.

An entry ``NAME`` lives in the cache folder (:func:`neuromech.kernel.cache_dir`) with a sidecar
``NAME.sha256`` holding its size and SHA-256. :func:`get_or_build`:

* verifies the entry against its sidecar before it is loaded (a truncated shared library loaded
  with ``dlopen`` kills the process with "Bus error", every run after, until someone deletes it);
* builds a missing or damaged entry under an exclusive lock (``NAME.lock``, ``flock``): in a
  temporary folder in the cache folder, then a rename over ``NAME`` and one over the sidecar, so
  that a reader sees a whole entry or none and two processes building the same entry at once
  leave one good entry (the second finds it built when it gets the lock);
* says so in one line on stderr when it rebuilds a damaged entry (not a missing one, nor one
  without a sidecar: written by an older version, it is rebuilt quietly).
"""
from __future__ import annotations

import fcntl
import hashlib
import json
import os
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, TypeVar

T = TypeVar("T")


def sidecar(path: Path) -> Path:
    """The file beside ``path`` that records its size and SHA-256."""
    return path.with_name(path.name + ".sha256")


def file_sha256(path) -> str:
    """The SHA-256 of a file's bytes (hex), read in 1 MiB blocks."""
    return _digest(Path(path))[1]


def _digest(path: Path) -> tuple[int, str]:
    h = hashlib.sha256()
    n = 0
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
            n += len(block)
    return n, h.hexdigest()


def problem(path: Path) -> str | None:
    """What is wrong with the entry ``path`` ("missing", "unverified" (no sidecar), a size or
    checksum mismatch, ...), or None when it matches its sidecar."""
    if not path.exists():
        return "missing"
    if not sidecar(path).exists():
        return "unverified"   # e.g. written before checksums were recorded: rebuilt quietly
    try:
        meta = json.loads(sidecar(path).read_text(encoding="utf-8"))
        size, digest = int(meta["size"]), str(meta["sha256"])
    except (OSError, ValueError, KeyError, TypeError):
        return f"no valid {sidecar(path).name}"
    try:
        have_size, have_digest = _digest(path)
    except OSError as e:
        return f"unreadable ({e.strerror or e})"
    if have_size != size:
        return f"{have_size} bytes, {size} recorded"
    if have_digest != digest:
        return "SHA-256 differs from the recorded one"
    return None


def publish(tmp: Path, path: Path) -> None:
    """Move the finished file ``tmp`` (in the same folder tree as ``path``) to ``path`` and record
    its size and SHA-256 beside it; each file lands by an atomic rename."""
    size, digest = _digest(tmp)
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    fd, side_tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".sha256")
    try:
        os.fchmod(fd, 0o644)   # readable as the entry is (mkstemp's 0600 would hide it from others)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump({"size": size, "sha256": digest}, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        os.replace(side_tmp, sidecar(path))
    finally:
        if os.path.exists(side_tmp):
            os.unlink(side_tmp)


@contextmanager
def locked(path: Path):
    """An exclusive lock on the entry ``path`` (``flock`` on ``path.lock``), across processes."""
    with open(path.with_name(path.name + ".lock"), "a+") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def warn(path: Path, why: str) -> None:
    print(f"neuromech: warning: cache entry {path} is damaged ({why}): rebuilding it", file=sys.stderr)


def get_or_build(path: Path, build: Callable[[Path], None], load: Callable[[Path], T]) -> T:
    """``load(path)`` of a verified entry; a missing or damaged one is first made by ``build(tmp)``
    (which writes the entry's bytes to the file ``tmp``) under the entry's lock and published."""
    if problem(path) is None:
        return load(path)
    with locked(path):
        why = problem(path)   # another process may have built it while this one waited
        if why is not None:
            if why not in ("missing", "unverified"):
                warn(path, why)
            with tempfile.TemporaryDirectory(dir=path.parent, prefix=".tmp-") as tmp:
                out = Path(tmp) / path.name
                build(out)
                publish(out, path)
        return load(path)
