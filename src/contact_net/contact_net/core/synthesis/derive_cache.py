"""The cache of derived examples, one memory-mappable file per shard.

``derive`` results of a whole shard are stored once, as one safetensors file in the same flat layout
(fields of :class:`~contact_net.core.example.Example`; strings in the metadata), under
``<cache>/derived/<shard sha256[:24]>-<derive versions hash>.safetensors``. The key is the hash of the
shard's bytes, i.e. of its records, so it is a record-content key at shard granularity; a change of a
generator's ``DERIVE_VERSION`` gives new keys. ``<cache>`` is ``$CONTACT_NET_CACHE``, else
``$XDG_CACHE_HOME/contact_net``, else ``~/.cache/contact_net``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np

from contact_geometry.io import atomic_write
from contact_net.core.example import Example
from contact_net.core.record import Record
from contact_net.core.synthesis.dataset_format import (
    FORMAT,
    FORMAT_VERSION,
    FormatError,
    PackedArrays,
    Shard,
    pack,
    safetensors_bytes,
)
from contact_net.core.synthesis.generators import derive_record, derive_version
from contact_net.core.synthesis.objects import cache_dir

_EXAMPLE_STRINGS = ("object_type", "hand", "source")


def _example_from_arrays(arrays: dict[str, np.ndarray], strings: Sequence[str]) -> Example:
    return Example(**dict(zip(_EXAMPLE_STRINGS, strings)), **arrays)


class DerivedShard:
    """The examples of one shard, memory-mapped from the derived cache (built on first use)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._arrays = PackedArrays(self.path)
        self._strings: list[list[str]] = self._arrays.meta["strings"]

    def __len__(self) -> int:
        return len(self._arrays)

    def __getitem__(self, i: int) -> Example:
        return _example_from_arrays(self._arrays.get(i), self._strings[i])

    def __iter__(self) -> Iterator[Example]:
        return (self[i] for i in range(len(self)))


class DeriveCache:
    """``derive`` results per shard, stored once under ``<cache>/derived`` (see the module docstring)."""

    def __init__(self, directory: str | os.PathLike | None = None,
                 derive_fn: Callable[[Record], Example] = derive_record):
        self.directory = Path(directory) if directory is not None else cache_dir() / "derived"
        self.derive_fn = derive_fn

    def path_for(self, shard: Shard) -> Path:
        versions = sorted({(k, derive_version(k)) for k in set(shard.kinds())}) if len(shard) else []
        vkey = hashlib.sha256(json.dumps(versions).encode()).hexdigest()[:8]
        return self.directory / f"{shard.digest()[:24]}-{vkey}.safetensors"

    def load(self, shard: Shard) -> DerivedShard:
        path = self.path_for(shard)
        if path.exists():
            with contextlib.suppress(FormatError, OSError, ValueError, KeyError):
                derived = DerivedShard(path)
                if len(derived) == len(shard):
                    return derived
        examples = [self.derive_fn(record) for record in shard]
        strings = [[getattr(ex, s) for s in _EXAMPLE_STRINGS] for ex in examples]
        data = safetensors_bytes(pack([ex.arrays() for ex in examples]),
                                 {"format": FORMAT + ".derived", "format_version": FORMAT_VERSION,
                                  "count": len(examples), "strings": strings})
        atomic_write(path, data)
        return DerivedShard(path)
