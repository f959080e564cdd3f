"""The on-disk format: records → shard → records is bit-identical, bytes are deterministic, checksums catch
damage, the manifest round-trips, and the derived-example cache is reused."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contact_net.core.example import MAX_CONTACTS, N_POINTS, Example, physics_vector
from contact_net.core.record import Record
from contact_net.core.synthesis import dataset_format, derive_cache


def _records(n: int = 7, seed: int = 0) -> list[Record]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        arrays = {
            "nodes": rng.integers(-32768, 32767, size=(int(rng.integers(1, 40)), 3), dtype=np.int16),
            "forces": rng.normal(size=(int(rng.integers(0, 5)), 3)).astype(np.float32),  # may be empty
            "wrench": rng.normal(size=6).astype(np.float64),
            "flags": rng.integers(0, 2, size=4).astype(np.uint8),
            "half": rng.normal(size=(2, 2, 2)).astype(np.float16),
        }
        if i % 3 == 0:
            del arrays["flags"]  # an array some records lack
        if i % 2:
            arrays["special"] = np.array([np.nan, np.inf, -0.0, 1e-40], dtype=np.float32)  # exact bits kept
        out.append(Record(kind="cloth" if i % 2 else "rigid",
                          meta={"seed": int(i), "recipe": {"shape": "square", "w": 0.25 + i}, "ok": True,
                                "list": [1, 2.5, None], "text": "ü"},
                          arrays=arrays))
    return out


def _bits(a: np.ndarray) -> tuple:
    return a.dtype.str, a.shape, a.tobytes()


def test_round_trip_is_bit_identical(tmp_path):
    records = _records()
    files = dataset_format.write_shard(tmp_path, "cloth-00000", records)
    back = dataset_format.read_shard(tmp_path, "cloth-00000")
    assert len(back) == len(records)
    for a, b in zip(records, back):
        assert (a.kind, json.dumps(a.meta, sort_keys=True)) == (b.kind, json.dumps(b.meta, sort_keys=True))
        assert sorted(a.arrays) == sorted(b.arrays)
        for name in a.arrays:
            assert _bits(a.arrays[name]) == _bits(b.arrays[name]), name
    for name, info in files.items():
        assert dataset_format.sha256_file(tmp_path / name) == info["sha256"]
        assert (tmp_path / name).stat().st_size == info["bytes"]


def test_shard_bytes_depend_only_on_records(tmp_path):
    records = _records(5, seed=3)
    a = dataset_format.write_shard(tmp_path / "a", "rope-00000", records)
    shuffled = [Record(r.kind, dict(reversed(list(r.meta.items()))), dict(reversed(list(r.arrays.items()))))
                for r in records]
    b = dataset_format.write_shard(tmp_path / "b", "rope-00000", shuffled)
    assert a == b


def test_shard_is_memory_mapped_and_lazy(tmp_path):
    records = _records(4)
    dataset_format.write_shard(tmp_path, "x-00000", records)
    shard = dataset_format.Shard(tmp_path, "x-00000")
    assert len(shard) == 4 and shard.kinds() == [r.kind for r in records]
    r2 = shard[2]
    assert _bits(r2.arrays["nodes"]) == _bits(records[2].arrays["nodes"])
    assert "flags" not in shard[0].arrays and "flags" in shard[1].arrays


def test_inconsistent_arrays_are_refused(tmp_path):
    bad = [Record("rigid", {}, {"a": np.zeros(3, np.float32)}),
           Record("rigid", {}, {"a": np.zeros((1, 3), np.float32)})]
    with pytest.raises(dataset_format.FormatError, match="ndim"):
        dataset_format.write_shard(tmp_path, "bad", bad)
    with pytest.raises(dataset_format.FormatError, match="reserved"):
        dataset_format.write_shard(tmp_path, "bad", [Record("rigid", {}, {"a.index": np.zeros(1)})])


def _dataset(tmp_path, records):
    files = dataset_format.write_shard(tmp_path / dataset_format.SHARD_DIR, "cloth-00000", records)
    manifest = {"format": dataset_format.FORMAT, "format_version": dataset_format.FORMAT_VERSION, "seed": 0,
                "config": {},
                "tasks": [{"kind": "cloth", "seed": 1, "count": len(records)}],
                "shards": [{"name": "cloth-00000", "kind": "cloth", "tasks": [0, 1], "status": "done",
                            "count": len(records), "files": files, "stats": {"attempted": 9, "kept": len(records)}}],
                "stats": {}}
    dataset_format.write_manifest(tmp_path, manifest)
    return manifest


def test_manifest_round_trip_and_checksums(tmp_path):
    records = _records(3)
    manifest = _dataset(tmp_path, records)
    loaded = dataset_format.load_manifest(tmp_path)
    assert loaded == json.loads(json.dumps(manifest))
    ds = dataset_format.Dataset(tmp_path)
    assert ds.counts() == {"cloth": 3} and len(ds) == 3 and ds.verify() == []
    assert len(list(ds.records())) == 3
    # Damage one byte of the arrays file: the checksum catches it.
    path = tmp_path / dataset_format.SHARD_DIR / "cloth-00000.safetensors"
    data = bytearray(path.read_bytes())
    data[-1] ^= 0xFF
    path.write_bytes(bytes(data))
    assert ds.verify() == ["cloth-00000"]
    assert not dataset_format.verify_shard(tmp_path, loaded["shards"][0])


def test_foreign_directory_is_refused(tmp_path):
    with pytest.raises(dataset_format.FormatError, match="manifest"):
        dataset_format.Dataset(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps({"format": "something else"}))
    with pytest.raises(dataset_format.FormatError, match="format"):
        dataset_format.Dataset(tmp_path)


def _fake_example(record: Record) -> Example:
    n = N_POINTS
    rng = np.random.default_rng(record.meta["seed"])
    idx = np.full(MAX_CONTACTS, -1, np.int32)
    idx[0] = 5
    return Example(
        object_type="cloth", hand="kg3_gripper", points=rng.normal(size=(n, 3)).astype(np.float32),
        normals=np.tile(np.float32([0, 0, 1]), (n, 1)), region_id=np.full(n, -1, np.int16),
        region_mask=np.ones(n, np.uint8), motion=np.zeros((n, 3), np.float32), physics=physics_vector(friction=0.5),
        contact_indices=idx, contact_forces=np.zeros((MAX_CONTACTS, 3), np.float32),
        heatmap=rng.random(n).astype(np.float32), forcemap=np.zeros((n, 3), np.float32),
        source=f"fake:{record.meta['seed']}")


def test_derive_cache_is_built_once_and_exact(tmp_path, monkeypatch):
    monkeypatch.setattr(derive_cache, "derive_version", lambda kind: "test-1")
    records = _records(3)
    _dataset(tmp_path / "ds", records)
    shard = dataset_format.Dataset(tmp_path / "ds").shard("cloth-00000")
    calls = []

    def derive(record):
        calls.append(record.meta["seed"])
        return _fake_example(record)

    cache = derive_cache.DeriveCache(tmp_path / "cache", derive)
    first = list(cache.load(shard))
    assert len(calls) == 3
    second = list(derive_cache.DeriveCache(tmp_path / "cache", derive).load(shard))
    assert len(calls) == 3  # served from the cache file
    for a, b, r in zip(first, second, records):
        ref = _fake_example(r)
        for name, value in ref.arrays().items():
            assert _bits(getattr(a, name)) == _bits(value) == _bits(getattr(b, name))
        assert (b.object_type, b.hand, b.source) == (ref.object_type, ref.hand, ref.source)
    assert len(list((tmp_path / "cache").glob("*.safetensors"))) == 1
