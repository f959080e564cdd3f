"""The training stream: every example once per epoch, valid Examples, seeded and epoch-dependent order,
worker-aware sharding, the derived cache reused on the second epoch, and ``collate``."""

from __future__ import annotations

import numpy as np
import pytest

from contact_net import datagen
from contact_net.core.example import Example
from contact_net.core.synthesis import dataset_format, generators
from contact_net.core.synthesis.loader import ExampleStream, collate

CONFIG = datagen.GenerateConfig(rope=10, rope_per_object=5, deformable_task_size=2, shard_size=2, seed=8)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    import os

    os.environ["CONTACT_NET_CACHE"] = str(tmp_path_factory.getbasetemp() / "contact_net_cache")
    out = tmp_path_factory.mktemp("ds")
    datagen.generate_dataset(CONFIG, out, executor=datagen.SerialExecutor(), progress=False)
    return out


def test_each_example_once_per_epoch(dataset, tmp_path):
    stream = ExampleStream(dataset, seed=1, shuffle_buffer=4, cache_dir=tmp_path)
    assert len(stream) == 10
    first = list(stream)
    assert len(first) == 10 and all(isinstance(ex, Example) for ex in first)
    assert len({ex.source for ex in first}) == 10
    records = dataset_format.Dataset(dataset).records()
    assert {ex.source for ex in first} == {generators.derive_record(r).source for r in records}
    again = [ex.source for ex in ExampleStream(dataset, seed=1, shuffle_buffer=4, cache_dir=tmp_path)]
    assert again == [ex.source for ex in first]  # seeded
    stream.set_epoch(1)
    assert [ex.source for ex in stream] != again  # a new order each epoch
    ordered = [ex.source for ex in ExampleStream(dataset, shuffle=False, cache_dir=tmp_path)]
    assert ordered == [generators.derive_record(r).source for r in dataset_format.Dataset(dataset).records()]


def test_second_epoch_is_served_by_the_cache(dataset, tmp_path):
    calls = []

    def counting(record):
        calls.append(1)
        return generators.derive_record(record)

    stream = ExampleStream(dataset, seed=0, cache_dir=tmp_path / "c", derive_fn=counting)
    a = list(stream)
    assert len(calls) == 10
    stream.set_epoch(1)
    b = list(stream)
    assert len(calls) == 10
    by_source = {ex.source: ex for ex in a}
    for ex in b:
        for name, value in ex.arrays().items():
            assert np.array_equal(value, getattr(by_source[ex.source], name), equal_nan=True)
    assert len(list((tmp_path / "c").glob("*.safetensors"))) == 5


def test_workers_and_ranks_partition_the_shards(dataset):
    stream = ExampleStream(dataset, seed=3, rank=1, world_size=2, cache_dir=False)
    all_names = {e["name"] for e in dataset_format.Dataset(dataset).shard_entries()}
    mine = [stream.assigned_shards(w, 2) for w in range(2)]
    other = ExampleStream(dataset, seed=3, rank=0, world_size=2, cache_dir=False)
    theirs = [other.assigned_shards(w, 2) for w in range(2)]
    parts = [set(p) for p in mine + theirs]
    assert set().union(*parts) == all_names and sum(len(p) for p in parts) == len(all_names)
    with pytest.raises(ValueError, match="rank"):
        ExampleStream(dataset, rank=2, world_size=2)


def test_torch_dataloader_with_workers(dataset, tmp_path):
    from torch.utils.data import DataLoader

    stream = ExampleStream(dataset, seed=2, shuffle_buffer=3, cache_dir=tmp_path)
    loader = DataLoader(stream, batch_size=4, num_workers=2, collate_fn=collate)
    batches = list(loader)
    sources = [s for b in batches for s in b["source"]]
    assert sorted(sources) == sorted({ex.source for ex in ExampleStream(dataset, cache_dir=tmp_path)})
    b = batches[0]
    n = len(b["hand"])
    assert b["points"].shape == (n, 2048, 3) and b["points"].dtype.is_floating_point
    assert b["contact_indices"].shape == (n, 4) and b["physics"].shape == (n, 6)
    assert b["object_type"] == ["rope"] * n and b["hand"] == ["leap_hand"] * n


def test_kind_filter_and_empty(dataset):
    assert len(ExampleStream(dataset, kinds=["rope"], cache_dir=False)) == 10
    with pytest.raises(ValueError, match="no done shards"):
        ExampleStream(dataset, kinds=["cloth"])
    with pytest.raises(ValueError, match="empty"):
        collate([])
