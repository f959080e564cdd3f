"""Files the stack writes for itself: where caches live, and writes that readers never see half done.

- :func:`cache_dir`: ``$<env>`` when that variable is set, else ``$XDG_CACHE_HOME/<name>``, else
  ``~/.cache/<name>`` (the XDG base-directory rule). Each package binds its own name and variable once.
- :func:`atomic_write`: through a temporary file in the target's folder and a rename, so that concurrent
  readers (other workers, other processes building the same asset) see all of a file or none of it;
- :func:`content_addressed_file`: an asset written once under a name that carries the hash of its bytes (a
  reader that caches by file name, as pybullet does for meshes, can never get stale geometry);
- :func:`quiet_stdout`: file descriptor 1 sent to ``/dev/null`` for a while (what C++ libraries print there, such
  as pybullet's ``Nodes: 125`` on every soft-body load, bypasses ``sys.stdout``).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_write", "cache_dir", "content_addressed_file", "quiet_stdout"]


def cache_dir(name: str, env: str | None = None) -> Path:
    """The cache folder ``name`` (may contain ``/``): ``$env`` if set and not empty, else under
    ``$XDG_CACHE_HOME`` or ``~/.cache``. Not created here."""
    if env and os.environ.get(env):
        return Path(os.environ[env])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / name


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike, data: bytes | str) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` atomically; the folder is created if needed. The file gets the
    usual permissions (``0o666`` less the umask; a cache is meant to be shared), not ``mkstemp``'s ``0o600``.
    Returns the path."""
    path = Path(path)
    payload = data.encode() if isinstance(data, str) else bytes(data)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(payload)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def content_addressed_file(directory: str | os.PathLike, data: bytes | str, suffix: str, stem: str = "") -> Path:
    """``<directory>/<stem>_<hash><suffix>`` (``<hash><suffix>`` without a stem; hash: 16 hex digits of SHA-1 of
    the bytes), written by :func:`atomic_write` unless it exists. Returns its path."""
    payload = data.encode() if isinstance(data, str) else bytes(data)
    digest = hashlib.sha1(payload).hexdigest()[:16]
    path = Path(directory) / (f"{stem}_{digest}{suffix}" if stem else f"{digest}{suffix}")
    if not path.exists():
        atomic_write(path, payload)
    return path


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence file descriptor 1 (C/C++ prints included) inside the ``with`` block; no-op without a real stdout."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no real stdout: nothing to silence
        yield
        return
    try:
        with open(os.devnull, "wb") as devnull:
            os.dup2(devnull.fileno(), 1)
        yield
    finally:
        sys.stdout.flush()  # what Python printed inside the block goes where the block sent it
        os.dup2(saved, 1)
        os.close(saved)
