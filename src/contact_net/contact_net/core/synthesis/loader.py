"""Streaming training examples from a generated dataset: a torch ``IterableDataset`` over its shards.

Each epoch visits every done shard of the wanted kinds once, in a seeded random order; shards are dealt
round-robin to (distributed rank × data-loader worker), so every process reads whole shards, memory-mapped,
and no two read the same one. Within a process, examples pass through a seeded shuffle buffer. Examples are
derived through :class:`contact_net.core.synthesis.derive_cache.DeriveCache`: the first epoch derives and stores
each shard, later epochs only memory-map.

    stream = ExampleStream("data/reference", kinds=("rigid", "cloth"), seed=0)
    loader = torch.utils.data.DataLoader(stream, batch_size=32, num_workers=2, collate_fn=collate)
    for epoch in range(10):
        stream.set_epoch(epoch)   # before creating the iterator (workers copy the stream)
        for batch in loader: ...

With fewer shards than processes some processes get none: use shards smaller than a set's count / workers.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

import numpy as np

from contact_net.core.example import Example
from contact_net.core.record import Record
from contact_net.core.synthesis.dataset_format import Dataset
from contact_net.core.synthesis.derive_cache import DeriveCache
from contact_net.core.synthesis.generators import derive_record

try:  # torch is a training dependency; the stream also works as a plain iterable without it
    from torch.utils.data import IterableDataset as _Base
except ImportError:  # pragma: no cover
    _Base = object  # type: ignore[assignment,misc]


class ExampleStream(_Base):  # type: ignore[misc]
    """Examples of a dataset directory, streamed shard by shard (see the module docstring).

    ``kinds``: record kinds to read (None = all); ``shuffle_buffer``: examples held for shuffling (0 or
    ``shuffle=False``: stored order); ``rank``/``world_size``: the distributed process (defaults from the
    ``RANK``/``WORLD_SIZE`` environment); ``cache_dir``: the derived-example cache (None = the default,
    False = derive every time, no cache).
    """

    def __init__(self, dataset_dir: str | os.PathLike, kinds: Iterable[str] | None = None, *, shuffle: bool = True,
                 shuffle_buffer: int = 512, seed: int = 0, rank: int | None = None, world_size: int | None = None,
                 cache_dir: str | os.PathLike | bool | None = None,
                 derive_fn: Callable[[Record], Example] = derive_record):
        super().__init__()
        self.dataset_dir = os.fspath(dataset_dir)
        self.kinds = None if kinds is None else tuple(kinds)
        self.shuffle = shuffle
        self.shuffle_buffer = int(shuffle_buffer)
        self.seed = int(seed)
        self.rank = int(os.environ.get("RANK", 0)) if rank is None else int(rank)
        self.world_size = int(os.environ.get("WORLD_SIZE", 1)) if world_size is None else int(world_size)
        if not 0 <= self.rank < self.world_size:
            raise ValueError(f"rank {self.rank} outside world size {self.world_size}")
        self.cache_dir = cache_dir
        self.derive_fn = derive_fn
        self.epoch = 0
        entries = Dataset(self.dataset_dir).shard_entries(self.kinds)
        if not entries:
            raise ValueError(f"{self.dataset_dir}: no done shards of kinds {self.kinds or 'any'}")
        self._entries = [{"name": e["name"], "kind": e["kind"], "count": int(e["count"])} for e in entries]

    def set_epoch(self, epoch: int) -> None:
        """The epoch seeds the shard order and the shuffle buffer (call before iterating)."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        """Examples in the whole set (all processes together)."""
        return sum(e["count"] for e in self._entries)

    def assigned_shards(self, worker: int = 0, num_workers: int = 1) -> list[str]:
        """The shard names that (this rank, ``worker``) reads in the current epoch, in reading order."""
        order = np.arange(len(self._entries))
        if self.shuffle:
            order = np.random.default_rng([self.seed, self.epoch]).permutation(len(self._entries))
        slot, slots = self.rank * num_workers + worker, self.world_size * num_workers
        return [self._entries[i]["name"] for i in order[slot::slots]]

    def _examples(self, names: Sequence[str]) -> Iterator[Example]:
        dataset = Dataset(self.dataset_dir)
        cache = None
        if self.cache_dir is not False:
            cache = DeriveCache(None if self.cache_dir in (None, True) else self.cache_dir, self.derive_fn)
        for name in names:
            shard = dataset.shard(name)
            if cache is not None:
                yield from cache.load(shard)
            else:
                for record in shard:
                    yield self.derive_fn(record)

    def __iter__(self) -> Iterator[Example]:
        worker, num_workers = 0, 1
        try:
            from torch.utils.data import get_worker_info

            info = get_worker_info()
            if info is not None:
                worker, num_workers = info.id, info.num_workers
        except ImportError:  # pragma: no cover
            pass
        names = self.assigned_shards(worker, num_workers)
        examples = self._examples(names)
        if not self.shuffle or self.shuffle_buffer <= 1:
            yield from examples
            return
        rng = np.random.default_rng([self.seed, self.epoch, self.rank, worker, 1])
        buffer: list[Example] = []
        for example in examples:
            if len(buffer) < self.shuffle_buffer:
                buffer.append(example)
                continue
            j = int(rng.integers(len(buffer)))
            buffer[j], example = example, buffer[j]
            yield example
        rng.shuffle(buffer)  # type: ignore[arg-type]
        yield from buffer


def collate(examples: Sequence[Example]) -> dict[str, Any]:
    """A batch: every array field of :class:`Example` stacked into a tensor (batch first), keyed by field
    name, plus the lists ``hand``, ``object_type`` and ``source``."""
    import torch

    if not examples:
        raise ValueError("collate: empty batch")
    sizes = {ex.num_points for ex in examples}
    if len(sizes) != 1:
        raise ValueError(f"collate: examples have different point counts {sorted(sizes)}")
    batch: dict[str, Any] = {}
    for name in examples[0].arrays():
        batch[name] = torch.from_numpy(np.stack([getattr(ex, name) for ex in examples]))
    batch["hand"] = [ex.hand for ex in examples]
    batch["object_type"] = [ex.object_type for ex in examples]
    batch["source"] = [ex.source for ex in examples]
    return batch
