"""The on-disk format of a generated set: a manifest and sharded records.

A dataset directory holds what is needed to rebuild every training example anywhere (small records) and
nothing that can be recomputed (clouds, normals, heatmaps: see :mod:`contact_net.core.record` and each
generator's ``derive``). ``src/contact_net/DATASET.md`` is the user-level description.

Layout
------
::

    DIR/manifest.json                      what was asked for and what is done (below)
    DIR/shards/<kind>-<NNNNN>.safetensors  the arrays of the shard's records (memory-mappable)
    DIR/shards/<kind>-<NNNNN>.jsonl.gz     one line per record: {"kind": ..., "meta": {...}}, same order
    DIR/card.md, card.json, card/*.png     the dataset card (contact_net dataset DIR --card)

Arrays file (safetensors: an 8-byte header length, a JSON header, then raw little-endian tensors; numpy
memory-maps each tensor). For every array name ``a`` that any record of the shard has:

- ``a``: the concatenation of every record's ``a``, flattened, in ``a``'s dtype;
- ``a.index``: int32 (records, 2 + ndim), row i = ``[start, stop, *shape]`` of record i's elements in
  ``a`` (``start = -1``: record i has no ``a``). Every record's ``a`` has the same ndim.

Its metadata has one key, ``contact_net``: JSON ``{"format": ..., "format_version": 1, "count": n}``.
Tensors are written sorted by name and gzip without a time stamp, so a shard's bytes (and its sha256) are
a function of its records alone: a resumed run and an uninterrupted one give identical files.

Manifest (``manifest.json``)
----------------------------
``format``, ``format_version``; ``generator`` (package version, ``git describe`` where available, the
derive version of each kind); ``seed``; ``config`` (the generation request); ``tasks`` (every generator
task, in order; a task is deterministic given itself); ``plan_sha256`` (hash of config + tasks: a re-run
resumes only the same plan); ``shards`` (per shard: name, kind, task range ``[first, stop)``, ``status``
``"done"`` or ``"pending"``, record count, per file bytes and sha256, the generator counters, elapsed
seconds); ``stats`` (counters summed per kind over done shards). Written atomically after every shard.

The cache of derived examples is :mod:`contact_net.core.synthesis.derive_cache`; the generators that write and
derive records by kind are :mod:`contact_net.core.synthesis.generators`.
"""

from __future__ import annotations

import gzip
import hashlib
import io
import json
import os
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from contact_geometry.io import atomic_write
from contact_net.core.record import Record

FORMAT = "contact_net.dataset"
FORMAT_VERSION = 1
SHARD_DIR = "shards"
MANIFEST = "manifest.json"
_META_KEY = "contact_net"


class FormatError(ValueError):
    """A dataset directory or shard that does not follow this format."""


# ---------------------------------------------------------------------------------------------------------------
# Packing many small array dicts into flat tensors
# ---------------------------------------------------------------------------------------------------------------


def pack(items: Sequence[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Flat tensors + ``.index`` tables for a list of array dicts (the layout in the module docstring)."""
    names = sorted({name for item in items for name in item})
    out: dict[str, np.ndarray] = {}
    for name in names:
        if name.endswith(".index"):
            raise FormatError(f"array name {name!r}: the suffix .index is reserved")
        present = [np.asarray(item[name]) for item in items if name in item]
        ndims = {a.ndim for a in present}
        dtypes = {a.dtype.str for a in present}
        if len(ndims) != 1 or len(dtypes) != 1:
            raise FormatError(f"array {name!r}: records disagree on ndim {ndims} or dtype {dtypes}")
        ndim = ndims.pop()
        index = np.zeros((len(items), 2 + ndim), dtype=np.int32)
        parts, start = [], 0
        for i, item in enumerate(items):
            if name not in item:
                index[i, :2] = -1
                continue
            a = np.ascontiguousarray(item[name])
            if start + a.size > np.iinfo(np.int32).max:
                raise FormatError(f"array {name!r}: too many elements for one shard's int32 index")
            index[i] = [start, start + a.size, *a.shape]
            parts.append(a.reshape(-1))
            start += a.size
        out[name] = np.concatenate(parts) if parts else np.zeros(0, dtype=present[0].dtype)
        out[f"{name}.index"] = index
    return out


class PackedArrays:
    """Read side of :func:`pack` over a safetensors file, memory-mapped: ``get(i)`` copies record i's arrays."""

    def __init__(self, path: Path):
        from safetensors import safe_open

        self.path = Path(path)
        self._file = safe_open(str(self.path), framework="numpy")
        meta = (self._file.metadata() or {}).get(_META_KEY)
        if meta is None:
            raise FormatError(f"{self.path}: not a contact_net safetensors file (no {_META_KEY!r} metadata)")
        self.meta: dict[str, Any] = json.loads(meta)
        keys = set(self._file.keys())
        self.names = sorted(k for k in keys if not k.endswith(".index") and f"{k}.index" in keys)
        self._index = {name: self._file.get_tensor(f"{name}.index") for name in self.names}
        self._flat = {name: self._file.get_slice(name) for name in self.names}
        self._dtype = {name: np.dtype(_ST_DTYPES[self._flat[name].get_dtype()]) for name in self.names}
        self.count = int(self.meta.get("count", 0))

    def __len__(self) -> int:
        return self.count

    def get(self, i: int) -> dict[str, np.ndarray]:
        out = {}
        for name in self.names:
            row = self._index[name][i]
            start, stop = int(row[0]), int(row[1])
            if start < 0:
                continue
            shape = tuple(int(s) for s in row[2:])
            if stop == start:
                out[name] = np.zeros(shape, dtype=self._dtype[name])
            else:
                out[name] = np.asarray(self._flat[name][start:stop]).reshape(shape)
        return out


_ST_DTYPES = {"F16": "<f2", "F32": "<f4", "F64": "<f8", "I8": "i1", "I16": "<i2", "I32": "<i4", "I64": "<i8",
              "U8": "u1", "U16": "<u2", "U32": "<u4", "U64": "<u8", "BOOL": "?"}


def safetensors_bytes(tensors: dict[str, np.ndarray], meta: dict[str, Any]) -> bytes:
    from safetensors.numpy import save

    # Sorted tensors and a single metadata key: safetensors' output is then byte-for-byte deterministic.
    ordered = {k: np.ascontiguousarray(tensors[k]) for k in sorted(tensors)}
    return save(ordered, metadata={_META_KEY: json.dumps(meta, sort_keys=True)})


def _gzip_bytes(text: str) -> bytes:
    buf = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", fileobj=buf, mtime=0, compresslevel=6) as f:
        f.write(text.encode())
    return buf.getvalue()


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# ---------------------------------------------------------------------------------------------------------------
# Shards of records
# ---------------------------------------------------------------------------------------------------------------


def _json_default(value: Any) -> Any:
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"record meta: {type(value).__name__} is not JSON-able")


def shard_files(name: str) -> tuple[str, str]:
    return f"{name}.safetensors", f"{name}.jsonl.gz"


def write_shard(directory: Path, name: str, records: Sequence[Record]) -> dict[str, Any]:
    """Write the shard ``name`` under ``directory`` (atomically) and return its files' bytes and sha256."""
    directory = Path(directory)
    arrays_name, meta_name = shard_files(name)
    arrays = safetensors_bytes(pack([r.arrays for r in records]),
                               {"format": FORMAT, "format_version": FORMAT_VERSION, "count": len(records)})
    lines = "".join(json.dumps({"kind": r.kind, "meta": r.meta}, sort_keys=True, separators=(",", ":"),
                               default=_json_default) + "\n" for r in records)
    meta = _gzip_bytes(lines)
    atomic_write(directory / arrays_name, arrays)
    atomic_write(directory / meta_name, meta)
    return {
        arrays_name: {"bytes": len(arrays), "sha256": hashlib.sha256(arrays).hexdigest()},
        meta_name: {"bytes": len(meta), "sha256": hashlib.sha256(meta).hexdigest()},
    }


class Shard:
    """One shard, opened lazily: ``len(shard)``, ``shard[i] -> Record``, iteration in stored order."""

    def __init__(self, directory: Path, name: str):
        self.directory, self.name = Path(directory), name
        arrays_name, meta_name = shard_files(name)
        self.arrays_path, self.meta_path = self.directory / arrays_name, self.directory / meta_name
        with gzip.open(self.meta_path, "rt") as f:
            self._lines = [json.loads(line) for line in f if line.strip()]
        self._arrays = PackedArrays(self.arrays_path)
        if len(self._arrays) != len(self._lines):
            raise FormatError(f"shard {name}: {len(self._arrays)} array rows but {len(self._lines)} meta lines")

    def __len__(self) -> int:
        return len(self._lines)

    def __getitem__(self, i: int) -> Record:
        line = self._lines[i]
        return Record(kind=line["kind"], meta=line["meta"], arrays=self._arrays.get(i))

    def __iter__(self) -> Iterator[Record]:
        return (self[i] for i in range(len(self)))

    def kinds(self) -> list[str]:
        return [line["kind"] for line in self._lines]

    def metas(self) -> list[dict[str, Any]]:
        return [line["meta"] for line in self._lines]

    def digest(self) -> str:
        """sha256 of the shard's two files (the derived-cache key)."""
        h = hashlib.sha256()
        h.update(sha256_file(self.arrays_path).encode())
        h.update(sha256_file(self.meta_path).encode())
        return h.hexdigest()


def read_shard(directory: Path, name: str) -> list[Record]:
    return list(Shard(directory, name))


# ---------------------------------------------------------------------------------------------------------------
# Manifest and dataset
# ---------------------------------------------------------------------------------------------------------------


def load_manifest(directory: Path) -> dict[str, Any]:
    path = Path(directory) / MANIFEST
    if not path.exists():
        raise FormatError(f"{directory}: no {MANIFEST} (not a generated dataset)")
    manifest = json.loads(path.read_text())
    if manifest.get("format") != FORMAT:
        raise FormatError(f"{path}: format {manifest.get('format')!r}, expected {FORMAT!r}")
    if int(manifest.get("format_version", 0)) > FORMAT_VERSION:
        raise FormatError(f"{path}: format version {manifest['format_version']} is newer than {FORMAT_VERSION}")
    return manifest


def write_manifest(directory: Path, manifest: dict[str, Any]) -> None:
    """Write ``manifest.json`` atomically; one line per task and per shard keeps a large one readable."""
    parts = []
    for key in sorted(manifest):
        value = manifest[key]
        if key in ("tasks", "shards") and isinstance(value, list) and value:
            inner = ",\n  ".join(json.dumps(v, sort_keys=True, separators=(",", ":"), default=_json_default)
                                 for v in value)
            parts.append(f" {json.dumps(key)}: [\n  {inner}\n ]")
        else:
            parts.append(f" {json.dumps(key)}: {json.dumps(value, sort_keys=True, default=_json_default)}")
    atomic_write(Path(directory) / MANIFEST, ("{\n" + ",\n".join(parts) + "\n}\n").encode())


def verify_shard(directory: Path, entry: dict[str, Any]) -> bool:
    """Whether a manifest shard entry is done and its files exist with the recorded sha256."""
    if entry.get("status") != "done":
        return False
    shard_dir = Path(directory) / SHARD_DIR
    for file_name, info in entry.get("files", {}).items():
        path = shard_dir / file_name
        if not path.exists() or path.stat().st_size != info["bytes"] or sha256_file(path) != info["sha256"]:
            return False
    return bool(entry.get("files"))


class Dataset:
    """A generated dataset directory: its manifest and its done shards."""

    def __init__(self, directory: str | os.PathLike):
        self.directory = Path(directory)
        self.manifest = load_manifest(self.directory)

    @property
    def shard_dir(self) -> Path:
        return self.directory / SHARD_DIR

    def shard_entries(self, kinds: Iterable[str] | None = None) -> list[dict[str, Any]]:
        wanted = None if kinds is None else set(kinds)
        return [e for e in self.manifest.get("shards", [])
                if e.get("status") == "done" and (wanted is None or e["kind"] in wanted)]

    def shard(self, entry: dict[str, Any] | str) -> Shard:
        return Shard(self.shard_dir, entry if isinstance(entry, str) else entry["name"])

    def records(self, kinds: Iterable[str] | None = None) -> Iterator[Record]:
        for entry in self.shard_entries(kinds):
            yield from self.shard(entry)

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for entry in self.shard_entries():
            out[entry["kind"]] = out.get(entry["kind"], 0) + int(entry["count"])
        return out

    def __len__(self) -> int:
        return sum(self.counts().values())

    def verify(self) -> list[str]:
        """Names of done shards whose files are missing or do not match their checksums."""
        return [e["name"] for e in self.shard_entries() if not verify_shard(self.directory, e)]
