"""contact_geometry.io: cache folders by the XDG rule, atomic and content-addressed writes."""

from __future__ import annotations

import hashlib
import os
import threading
from pathlib import Path

import pytest

from contact_geometry.io import atomic_write, cache_dir, content_addressed_file


def test_cache_dir_follows_the_variable_then_xdg_then_home(monkeypatch, tmp_path) -> None:
    monkeypatch.delenv("MY_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir("a/b", env="MY_CACHE") == tmp_path / "xdg" / "a" / "b"
    monkeypatch.setenv("MY_CACHE", str(tmp_path / "explicit"))
    assert cache_dir("a/b", env="MY_CACHE") == tmp_path / "explicit"
    monkeypatch.setenv("MY_CACHE", "")  # empty: unset
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache_dir("pkg", env="MY_CACHE") == Path.home() / ".cache" / "pkg"
    assert not (tmp_path / "xdg").exists()  # nothing is created


def test_atomic_write_creates_folders_and_leaves_no_temporary_files(tmp_path) -> None:
    path = tmp_path / "deep" / "er" / "file.bin"
    assert atomic_write(path, b"\x00\x01") == path and path.read_bytes() == b"\x00\x01"
    atomic_write(path, "text é")
    assert path.read_text(encoding="utf-8") == "text é"
    assert sorted(p.name for p in path.parent.iterdir()) == ["file.bin"]
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask


def test_atomic_write_keeps_the_old_file_when_writing_fails(tmp_path) -> None:
    path = tmp_path / "f.txt"
    atomic_write(path, "old")

    class Boom:
        def __bytes__(self) -> bytes:
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        atomic_write(path, Boom())  # type: ignore[arg-type]
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["f.txt"]


def test_concurrent_writers_never_expose_half_a_file(tmp_path) -> None:
    path = tmp_path / "shared.bin"
    payloads = [bytes([i]) * 2_000_000 for i in range(4)]
    seen: list[bytes] = []
    stop = threading.Event()

    def read() -> None:
        while not stop.is_set():
            if path.exists():
                seen.append(path.read_bytes())

    reader = threading.Thread(target=read)
    reader.start()
    writers = [threading.Thread(target=atomic_write, args=(path, p)) for p in payloads * 3]
    for w in writers:
        w.start()
    for w in writers:
        w.join()
    stop.set()
    reader.join()
    assert seen and all(s in payloads for s in seen)


def test_content_addressed_file_names_carry_the_hash(tmp_path) -> None:
    a = content_addressed_file(tmp_path, "mesh v1", ".obj", stem="cup")
    digest = hashlib.sha1(b"mesh v1").hexdigest()[:16]
    assert a == tmp_path / f"cup_{digest}.obj" and a.read_text() == "mesh v1"
    mtime = a.stat().st_mtime_ns
    assert content_addressed_file(tmp_path, "mesh v1", ".obj", stem="cup") == a and a.stat().st_mtime_ns == mtime
    b = content_addressed_file(tmp_path, b"mesh v2", ".obj")
    assert b.name == hashlib.sha1(b"mesh v2").hexdigest()[:16] + ".obj" and b != a


def test_quiet_stdout_silences_the_file_descriptor_too() -> None:
    import subprocess
    import sys

    code = ("import os\nfrom contact_geometry.io import quiet_stdout\nprint('before', flush=True)\n"
            "with quiet_stdout():\n    print('python')\n    os.write(1, b'c level\\n')\nprint('after')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True).stdout
    assert out.split() == ["before", "after"]
